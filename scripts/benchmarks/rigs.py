"""Rig kinds an artist brings: accepted, and how well the model fits, per kind (the committed sample capture).

Each kind is made from the shipped template in a fresh scene by a builder
(:data:`KINDS`, shared with ``tests/blender/test_product_rigs.py``), then
Check Template, Build, Apply and Reset run through the operators in a child
Python with the bpy wheel. Per kind (``sections > rigs > <kind>``):

* ``accepted``: Build succeeded (else ``message`` holds the refusal);
* ``diff_px``: the model contour Diff (§6.3.2, ``core.truth_measures``), goal ≤ 1.0 px;
* ``flipped_faces``: faces of the result whose normal turned against the
  template's (the template as fitted, i.e. after units, facing and pose
  normalisation), goal 0;
* ``max_edge_ratio``: the largest edge-length ratio result/template divided
  by the median ratio (a spike measure, free of the person's size), goal ≤ 3;
* ``bone_length_err_pct``: the largest relative error of the refit rig's
  limb lengths (upper arms, forearms, thighs, shins) against the simulator's
  true joints, goal within 10 %;
* ``restored``: Reset gave back the rig's exact content digest.

Beside the kinds, ``shipped_on_population``: the shipped template through the
core pipeline on every evaluation participant it models, the worst
participant's flipped faces, edge ratio and limb length error, the mean Diff.

Run alone: ``python scripts/benchmarks/rigs.py [kind ...]`` prints the JSON rows.
"""
from __future__ import annotations

import json
import os
import pathlib
import sys

REPO = pathlib.Path(__file__).resolve().parents[2]
#: The row of the shipped template on the evaluation population (worst participant; Diff the mean).
POPULATION_ROW = "shipped_on_population"
GOALS = {"diff_px": 1.0, "flipped_faces": 0, "max_edge_ratio": 3.0, "bone_length_err_pct": 10.0}
LIMBS = {"upper arm": ("Shoulder", "Elbow"), "forearm": ("Elbow", "Wrist"), "thigh": ("Hip", "Knee"),
         "shin": ("Knee", "Ankle")}


# --------------------------------------------------------------------------------------------------
# builders: each changes the shipped template (body, rig) in place into one rig kind


def untag(body, rig):
    """A user's own rig: no HumanModel tags, bone rules or joint mapping."""
    for o in (body, rig):
        for k in list(o.keys()):
            if k.startswith("humanmodel_"):
                del o[k]


def rename(table: dict, right_of, prefix: str = ""):
    """A builder renaming the shipped bones (left-side table, mirrored by ``right_of``) and untagging."""
    def build(body, rig):
        names = dict(table)
        names.update({k[:-2] + "_r": right_of(v) for k, v in table.items() if k.endswith("_l")})
        for bone in list(rig.data.bones):
            bone.name = prefix + names.get(bone.name, bone.name)
        untag(body, rig)
    return build


MIXAMO = {"pelvis": "Hips", "spine_02": "Spine1", "neck_01": "Neck", "head": "Head", "upperarm_l": "LeftArm",
          "lowerarm_l": "LeftForeArm", "hand_l": "LeftHand", "middle_01_l": "LeftHandMiddle1",
          "thigh_l": "LeftUpLeg", "calf_l": "LeftLeg", "foot_l": "LeftFoot", "ball_l": "LeftToeBase"}
RIGIFY = {"pelvis": "spine", "spine_02": "spine.002", "neck_01": "spine.004", "head": "spine.006",
          "upperarm_l": "upper_arm.L", "lowerarm_l": "forearm.L", "hand_l": "hand.L", "middle_01_l": "f_middle.01.L",
          "thigh_l": "thigh.L", "calf_l": "shin.L", "foot_l": "foot.L", "ball_l": "toe.L"}


def _right_rigify(name: str) -> str:
    return name.replace(".L", ".R")


def centimetres(body, rig):
    """As FBX imports are: mesh and bones in centimetres, the rig object scaled 0.01."""
    import bpy

    from humanmodel_addon.blender import armature_io, mesh_io

    mesh_io.write_vertices(body.data, mesh_io.read_vertices(body.data) * 100.0)
    bones = armature_io.read_bones(body, rig)
    armature_io.write_rest(rig, list(bones["names"]), bones["heads_local"] * 100.0, bones["tails_local"] * 100.0)
    rig.scale = (0.01, 0.01, 0.01)
    bpy.context.view_layer.update()


def facing_plus_y(body, rig):
    import bpy

    rig.rotation_euler = (0.0, 0.0, 3.141592653589793)
    bpy.context.view_layer.update()


def modifier_applied(kind: str, **settings):
    """A builder applying a Decimate / Subdivision modifier (vertex groups carried over by Blender)."""
    def build(body, rig):
        import bpy

        vl = bpy.context.view_layer
        vl.objects.active = body
        m = body.modifiers.new("Topology", kind)
        for k, v in settings.items():
            setattr(m, k, v)
        bpy.ops.object.modifier_move_to_index(modifier=m.name, index=0)
        bpy.ops.object.modifier_apply(modifier=m.name)
    return build


def voxel_remeshed(body, rig):
    """The body remeshed by voxels (Blender's Remesh modifier, 15 mm voxels, applied: a new topology) and its
    weights transferred from the original (a Data Transfer modifier, nearest face interpolated), as an artist
    re-weights a remeshed copy; the template's custom properties (its bone rules among them) stay on the
    objects."""
    import bpy

    vl = bpy.context.view_layer
    source = body.copy()
    source.data = body.data.copy()
    bpy.context.scene.collection.objects.link(source)
    vl.objects.active = body
    while body.data.shape_keys is not None:  # modifiers cannot be applied to a mesh with shape keys
        body.shape_key_remove(body.data.shape_keys.key_blocks[-1])
    m = body.modifiers.new("Remesh", "REMESH")
    m.mode, m.voxel_size = "VOXEL", 0.015
    bpy.ops.object.modifier_move_to_index(modifier=m.name, index=0)
    bpy.ops.object.modifier_apply(modifier=m.name)
    names = [g.name for g in body.vertex_groups]
    body.vertex_groups.clear()
    for name in names:
        body.vertex_groups.new(name=name)
    m = body.modifiers.new("Weights", "DATA_TRANSFER")
    m.object, m.use_vert_data = source, True
    m.data_types_verts = {"VGROUP_WEIGHTS"}
    m.vert_mapping = "POLYINTERP_NEAREST"
    m.layers_vgroup_select_src, m.layers_vgroup_select_dst = "ALL", "NAME"
    bpy.ops.object.modifier_move_to_index(modifier=m.name, index=0)
    bpy.ops.object.modifier_apply(modifier=m.name)
    bpy.data.objects.remove(source)
    vl.update()


def pose_as_rest(body, rig, turns: dict) -> None:
    """Pose bones (name -> f(rest matrix, pose bone) giving the armature-space pose matrix), then make that the
    rest pose as an artist does: apply the Armature modifier to the mesh, Apply Pose as Rest Pose, add the
    modifier back."""
    import bpy
    from mathutils import Matrix

    for name, turn in turns.items():
        pb = rig.pose.bones[name]
        pb.matrix = turn(Matrix(rig.data.bones[name].matrix_local), pb)
        bpy.context.view_layer.update()
    vl = bpy.context.view_layer
    vl.objects.active = body
    mod = next(m for m in body.modifiers if m.type == "ARMATURE")
    bpy.ops.object.modifier_apply(modifier=mod.name)
    vl.objects.active = rig
    bpy.ops.object.mode_set(mode="POSE")
    bpy.ops.pose.select_all(action="SELECT")
    bpy.ops.pose.armature_apply(selected=False)
    bpy.ops.object.mode_set(mode="OBJECT")
    body.modifiers.new("Armature", "ARMATURE").object = rig
    vl.objects.active = body


def turn_towards(direction_of):
    """A pose turn bringing a bone's direction onto ``direction_of(pose_bone)`` about its head."""
    from mathutils import Matrix, Vector

    def turn(rest, pb):
        head = rest.to_translation()
        q = Vector(rest.col[1][:3]).rotation_difference(Vector(direction_of(pb)))
        return Matrix.Translation(head) @ q.to_matrix().to_4x4() @ Matrix.Translation(-head) @ rest
    return turn


def straight_elbows(body, rig):
    def upper(side):
        return lambda pb: (rig.pose.bones[f"upperarm_{side}"].tail - rig.pose.bones[f"upperarm_{side}"].head)
    pose_as_rest(body, rig, {f"lowerarm_{s}": turn_towards(upper(s)) for s in ("l", "r")})


def t_pose(body, rig):
    pose_as_rest(body, rig, {f"upperarm_{s}": turn_towards(lambda pb, x=x: (x, 0.0, 0.0))
                             for s, x in (("l", 1.0), ("r", -1.0))})
    straight_elbows(body, rig)


def materials_two_uv_maps(body, rig):
    """A mesh with its own materials on alternate faces, editing one UV map and rendering another."""
    import bpy
    import numpy as np

    mesh = body.data
    for name in ("Skin", "Eyes"):
        mesh.materials.append(bpy.data.materials.new(name))
    mesh.polygons.foreach_set("material_index", (np.arange(len(mesh.polygons)) % 2).astype(np.int32))
    mesh.uv_layers.new(name="Bake").active_render = True
    mesh.uv_layers.active_index = 0


def primitive_mannequin(body, rig):
    """The shipped rig with its body replaced by primitives (cylinders along the limbs, torso and neck, a sphere for
    the head, boxes for the hands and feet, overlapping) joined into one mesh and weighted With Automatic Weights."""
    import bpy
    from mathutils import Vector

    bones = rig.data.bones
    parts = []

    def cylinder(a, b, radius):
        a, b = Vector(a), Vector(b)
        bpy.ops.mesh.primitive_cylinder_add(vertices=16, radius=radius, depth=(b - a).length, location=(a + b) / 2)
        o = bpy.context.active_object
        o.rotation_mode = "QUATERNION"
        o.rotation_quaternion = Vector((0, 0, 1)).rotation_difference(b - a)
        parts.append(o)

    for side in ("l", "r"):
        for name, radius in (("upperarm", 0.045), ("lowerarm", 0.035), ("thigh", 0.06), ("calf", 0.045)):
            bone = bones[f"{name}_{side}"]
            cylinder(bone.head_local, bone.tail_local, radius)
        for name, size in (("hand", 0.05), ("foot", 0.06)):
            bone = bones[f"{name}_{side}"]
            bpy.ops.mesh.primitive_cube_add(size=size, location=(bone.head_local + bone.tail_local) / 2)
            parts.append(bpy.context.active_object)
    # the torso from just below the hips (so the thighs start inside it) to the neck; the neck up to the head,
    # whose sphere sits on it: the parts overlap as an artist's mannequin's do, one piece seen from the front
    hips = min(bones["thigh_l"].head_local.z, bones["thigh_r"].head_local.z) - 0.04
    pelvis = bones["pelvis"].head_local
    cylinder((pelvis.x, pelvis.y, hips), bones["neck_01"].head_local, 0.14)
    head = bones["head"]
    cylinder(bones["neck_01"].head_local, head.head_local, 0.05)
    bpy.ops.mesh.primitive_uv_sphere_add(segments=16, ring_count=8, radius=0.1,
                                         location=head.head_local + Vector((0.0, 0.0, 0.08)))
    parts.append(bpy.context.active_object)
    for o in bpy.context.view_layer.objects:
        o.select_set(o in parts)
    bpy.context.view_layer.objects.active = parts[0]
    bpy.ops.object.join()
    man = bpy.context.active_object
    bpy.ops.object.transform_apply(location=True, rotation=True, scale=True)
    man.name = "Mannequin"
    sub = man.modifiers.new("Density", "SUBSURF")  # rings along the limbs, as a modelled mannequin has
    sub.subdivision_type, sub.levels = "SIMPLE", 2
    bpy.ops.object.modifier_apply(modifier=sub.name)
    bpy.data.objects.remove(body)
    bpy.context.view_layer.update()
    for o in list(bpy.context.scene.objects):
        o.select_set(o == man or o == rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.parent_set(type="ARMATURE_AUTO")
    bpy.context.view_layer.objects.active = man
    bpy.context.scene.humanmodel.template_body = man
    return man


def vertex_order(seed: int):
    """A builder: the shipped mesh with its vertices in another order (Blender's Sort Mesh Elements, Randomize,
    ``seed``) and untagged: the same mesh as far as a user can see, numbered otherwise, so none of the shipped
    template's prepared data (anchors, encoding) is found for it and all of it is made on the first build."""
    def builder(body, rig):
        import bpy

        for o in list(bpy.context.view_layer.objects):
            o.select_set(o == body)
        bpy.context.view_layer.objects.active = body
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.mesh.select_all(action="SELECT")
        bpy.ops.mesh.sort_elements(type="RANDOMIZE", elements={"VERT"}, seed=seed)
        bpy.ops.object.mode_set(mode="OBJECT")
        untag(body, rig)
        return body
    return builder


KINDS = {
    "shipped": lambda body, rig: None,
    "mixamo": rename({k: "mixamorig:" + v for k, v in MIXAMO.items()}, lambda v: v.replace("Left", "Right")),
    "rigify_metarig": rename(RIGIFY, _right_rigify),
    "rigify_def": rename({k: "DEF-" + v for k, v in RIGIFY.items()}, _right_rigify),
    "ue_mannequin": untag,  # the game_engine names are the UE mannequin's
    "centimetres": centimetres,
    "facing_plus_y": facing_plus_y,
    "straight_elbow_a_pose": straight_elbows,
    "t_pose": t_pose,
    "decimated": modifier_applied("DECIMATE", ratio=0.5),
    "subdivided": modifier_applied("SUBSURF", levels=1),
    "voxel_remeshed": voxel_remeshed,
    "primitive_mannequin": primitive_mannequin,
    "shipped_vertex_order_1": vertex_order(1),
    "materials_two_uv_maps": materials_two_uv_maps,
}


# --------------------------------------------------------------------------------------------------
# measures (pure)


def edge_ratio_and_flips(template, result_vertices) -> tuple:
    """(largest edge-length ratio result/template over the median ratio, faces whose normal turned around)."""
    from humanmodel_addon.core.raster import quads_to_triangles
    from humanmodel_addon.core.untangle import regularity

    return regularity(template.vertices, result_vertices,
                      quads_to_triangles(template.face_vertex_counts, template.face_vertices))


def bone_length_error_pct(template, result, truth, capture) -> float:
    """Largest relative error (%) of the refit rig's limb lengths against the true joints'."""
    import numpy as np

    from humanmodel_addon.core import truth_measures
    from humanmodel_addon.core.skeleton import JOINT_NAMES

    rig = truth_measures.rig_joints_camera(template, result)  # placed in the camera: metres
    true = truth_measures.truth_joints_camera(truth, capture)
    worst = 0.0
    for a, b in LIMBS.values():
        for side in ("Left", "Right"):
            i, j = JOINT_NAMES.index(a + side), JOINT_NAMES.index(b + side)
            lt = np.linalg.norm(true[j] - true[i])
            worst = max(worst, abs(np.linalg.norm(rig[j] - rig[i]) - lt) / lt * 100.0)
    return float(worst)


def shipped_on_population(ctx) -> dict:
    """The shipped template on every evaluation participant (core pipeline, no texture): the worst flipped-face
    count, edge ratio and limb length error, the mean Diff, over the participants the pipeline models."""
    import numpy as np

    from benchmarks.population import participants
    from humanmodel_addon.core import pipeline, truth_measures
    from humanmodel_addon.core.errors import HumanModelError

    prepared = pipeline.prepare_template(cache_dir=REPO / ".cache" / "encodings")
    rows = []
    for capture, truth in participants(ctx):
        try:
            result = pipeline.run(capture, prepared, texture=False)
        except HumanModelError:
            continue  # refused (the pose gate, the segmentation): the refusals section counts these
        ratio, flipped = edge_ratio_and_flips(prepared.template, result.vertices)
        m = truth_measures.measure(prepared.template, result, result.capture, truth)
        rows.append((flipped, ratio, bone_length_error_pct(prepared.template, result, truth, result.capture),
                     m.get("model_contour_diff_px", float("nan"))))
    if not rows:
        return {"accepted": False, "message": "no participant was modelled"}
    a = np.asarray(rows, np.float64)
    return {"accepted": True, "participants": len(rows), "of": len(participants(ctx)),
            "flipped_faces": int(a[:, 0].max()), "max_edge_ratio": float(a[:, 1].max()),
            "bone_length_err_pct": float(a[:, 2].max()), "bone_length_err_pct_median": float(np.median(a[:, 2])),
            "diff_px": float(np.nanmean(a[:, 3])), "diff_px_max": float(np.nanmax(a[:, 3])),
            "note": f"{len(rows)} of {len(participants(ctx))} evaluation participants modelled; worst shown, "
                    f"Diff the mean (max {np.nanmax(a[:, 3]):.2f} px)"}


# --------------------------------------------------------------------------------------------------
# one kind through the operators (bpy)


def fresh_kind(kind: str):
    """A fresh scene holding the shipped template turned into ``kind``; returns (body, rig)."""
    import bpy

    from humanmodel_addon.blender import template_io

    bpy.ops.wm.read_homefile(use_empty=True)
    assert bpy.ops.humanmodel.add_template() == {"FINISHED"}
    (body,) = template_io.find_tagged(bpy.context.scene.objects, template_io.ROLE_BODY)
    (rig,) = template_io.find_tagged(bpy.context.scene.objects, template_io.ROLE_RIG)
    body = KINDS[kind](body, rig) or body  # a builder may replace the body
    bpy.context.scene.humanmodel.template_body = body
    bpy.context.scene.humanmodel.params.texture_size = 64
    return body, rig


def measure_kind(kind: str) -> dict:
    """Check, Build, Apply, Reset on one kind; the row of ``sections > rigs > kind``."""
    import bpy

    from humanmodel_addon.blender import runtime, template_io
    from humanmodel_addon.core.capture_formats import SAMPLE_CAPTURE
    from humanmodel_addon.core import truth_measures

    body, rig = fresh_kind(kind)
    digest = template_io.content_digest(body, rig)
    row: dict = {"accepted": False}
    try:
        bpy.ops.humanmodel.check_template()
    except RuntimeError:
        pass  # the build below says the same
    row["check"] = [f"{level}: {text}" for level, text in runtime.state(bpy.context.scene).check]
    try:
        assert bpy.ops.humanmodel.load_sample() == {"FINISHED"}
        assert bpy.ops.humanmodel.build() == {"FINISHED"}
    except RuntimeError as err:
        row["message"] = str(err).strip()
        return row
    st = runtime.state(bpy.context.scene)
    row["accepted"] = True
    template = st.scene_template.template
    truth = truth_measures.load_truth_if_any(SAMPLE_CAPTURE)
    m = truth_measures.measure(template, st.result, st.capture, truth)
    row["diff_px"] = m.get("model_contour_diff_px", float("nan"))
    row["max_edge_ratio"], row["flipped_faces"] = edge_ratio_and_flips(template, st.result.vertices)
    row["bone_length_err_pct"] = bone_length_error_pct(template, st.result, truth, st.capture)
    row["warnings"] = list(st.scene_template.user.warnings)
    try:
        assert bpy.ops.humanmodel.apply() == {"FINISHED"}
        assert bpy.ops.humanmodel.reset() == {"FINISHED"}
        row["restored"] = template_io.content_digest(body, rig) == digest
    except RuntimeError as err:
        row["restored"] = False
        row["message"] = str(err).strip()
    return row


def _child_main(kinds) -> None:
    os.environ.setdefault("HUMANMODEL_CACHE_DIR", str(REPO / ".cache" / "encodings"))
    sys.path.insert(0, str(REPO))
    import logging

    logging.disable(logging.CRITICAL)
    import humanmodel_addon

    humanmodel_addon.register()
    for kind in kinds or KINDS:
        try:
            row = measure_kind(kind)
        except Exception as err:  # a broken kind is reported, the others still run
            row = {"accepted": False, "message": f"{type(err).__name__}: {err}"}
        print("HUMANMODEL_RIG " + json.dumps({"kind": kind, **row}, default=float), flush=True)
    os._exit(0)  # the bpy wheel can hang in its exit handlers once an add-on is registered


def run(ctx):
    from benchmarks.apply_faults import child_lines
    from benchmarks.common import Section, md_table

    rows = {}
    for line in child_lines(pathlib.Path(__file__), "HUMANMODEL_RIG ", timeout_s=3600):
        r = json.loads(line)
        rows[r.pop("kind")] = r
    rows[POPULATION_ROW] = shipped_on_population(ctx)
    header = ["kind", "accepted", "diff px", "flipped", "max edge ratio", "bone length err %", "restored", "note"]
    table = [[k, "yes" if r["accepted"] else "NO", r.get("diff_px", "-"), r.get("flipped_faces", "-"),
              r.get("max_edge_ratio", "-"), r.get("bone_length_err_pct", "-"), r.get("restored", "-"),
              (r.get("message") or r.get("note") or "; ".join(r.get("warnings", [])))[:80]] for k, r in rows.items()]
    md = (f"Goals: Diff ≤ {GOALS['diff_px']} px, 0 flipped faces, edge ratio ≤ {GOALS['max_edge_ratio']}, "
          f"limb lengths within {GOALS['bone_length_err_pct']:.0f} %.\n\n" + md_table(header, table))
    return Section(name="rigs", rows=rows, markdown=md)


if __name__ == "__main__":
    _child_main(sys.argv[1:])
