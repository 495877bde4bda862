"""The shipped template inside Blender: mesh, rig, weights, pose behaviour, stored rules."""
import json

import bpy
import numpy as np

from humanmodel_addon.blender import mesh_io, template_io
from humanmodel_addon.core.skeleton import JOINT_NAMES
from humanmodel_addon.core.template import evaluate_rules


def _weights(body):
    n = len(body.data.vertices)
    sums = np.zeros(n)
    for v in body.data.vertices:
        for g in v.groups:
            sums[v.index] += g.weight
    return sums


def test_counts_and_names(template_objects):
    body, rig = template_objects
    assert len(body.data.vertices) == 13380
    assert len(rig.data.bones) == 53
    bone_names = {b.name for b in rig.data.bones}
    assert body.vertex_groups and {g.name for g in body.vertex_groups} <= bone_names
    assert body.data.uv_layers.active is not None
    assert body.parent == rig
    (mod,) = [m for m in body.modifiers if m.type == "ARMATURE"]
    assert mod.object == rig


def test_every_vertex_weights_sum_to_one(template_objects):
    body, _ = template_objects
    sums = _weights(body)
    assert np.all(np.abs(sums - 1) <= 1e-4)


def test_template_units_and_orientation(template_objects):
    body, _ = template_objects
    co = mesh_io.read_vertices(body.data)
    assert abs(co[:, 2].min()) < 1e-6 and 1.5 < co[:, 2].max() < 1.9


def test_rotating_a_bone_moves_its_group_only(template_objects):
    body, rig = template_objects
    rest = mesh_io.read_evaluated_vertices(body)
    pb = rig.pose.bones["lowerarm_l"]
    pb.rotation_mode = "XYZ"
    pb.rotation_euler = (0.8, 0.0, 0.0)
    posed = mesh_io.read_evaluated_vertices(body)
    moved = np.linalg.norm(posed - rest, axis=1)
    group = body.vertex_groups["hand_l"].index
    hand = [v.index for v in body.data.vertices if any(g.group == group and g.weight > 0.5 for g in v.groups)]
    assert hand and moved[hand].min() > 0.02
    far = rest[:, 0] < -0.2  # the right arm, far from the left forearm
    assert moved[far].max() < 1e-6


def test_rig_recomputed_from_rules_matches_built_rig(template_objects):
    body, rig = template_objects
    bones, offsets, indices, weights = template_io.rules_from_object(body)
    ends = evaluate_rules(offsets, indices, weights, mesh_io.read_vertices(body.data))
    for b, name in enumerate(bones):
        bone = rig.data.bones[name]
        assert np.abs(ends[2 * b] - np.array(bone.head_local)).max() <= 1e-5, name
        assert np.abs(ends[2 * b + 1] - np.array(bone.tail_local)).max() <= 1e-5, name


def test_kinect_joints_mapped_to_bones(template_objects):
    _, rig = template_objects
    mapping = json.loads(rig[template_io.PROP_KINECT])
    assert set(mapping) == set(JOINT_NAMES)
    assert all(bone in rig.data.bones for bone, _ in mapping.values())
    pose = json.loads(rig[template_io.PROP_POSE])
    assert {"upperarm_l", "upperarm_r", "thigh_l", "thigh_r"} <= set(pose)


def test_add_template_refused_in_edit_mode(template_objects):
    body, _ = template_objects
    bpy.context.view_layer.objects.active = body
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        assert not bpy.ops.humanmodel.add_template.poll()
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")


def test_panel_registered(addon):
    assert hasattr(bpy.types, "HUMANMODEL_PT_main")
