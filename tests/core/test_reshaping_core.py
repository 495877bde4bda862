"""Reshaping (§5.2): a participant identical to the template gives back the template."""
import dataclasses

import numpy as np
import pytest

from humanmodel_addon.core import pipeline, reshaping
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.evaluation import model_contour_diff, model_coverage
from humanmodel_addon.core.raster import quads_to_triangles
from humanmodel_addon.core.skeleton import JOINT_NAMES


def test_the_template_as_participant_gives_back_the_template(prepared, template_capture):
    capture, contour = template_capture
    result = pipeline.run(capture, prepared, contour=contour, texture=False)
    t = prepared.template
    moved = np.linalg.norm(result.vertices - t.vertices, axis=1)
    px = 2.5 / capture.calibration.color.fx  # metres per pixel at the template's distance
    anchors = prepared.anchors
    # a head, hand or foot is placed by its outline's tip: within the contour's own precision
    for part, vids in anchors.end_sets.items():
        assert np.median(moved[vids]) < 1.5 * px, (part, np.median(moved[vids]) / px)
    # an edge anchor lands on a contour sample (at the anchors' spacing) next to where it was
    assert np.median(moved[anchors.edge_indices]) < 2 * px, np.median(moved[anchors.edge_indices]) / px
    assert moved.mean() < 1.5 * px, moved.mean() / px
    assert abs(result.reshape.placement.scale - 1) < 1e-6
    tris = quads_to_triangles(t.face_vertex_counts, t.face_vertices)
    cov = model_coverage(result.reshape.placement.apply(result.vertices), tris, capture.calibration.color)
    assert model_contour_diff(cov, contour)["diff"] < 0.6


def test_the_rig_follows_the_reshaped_body(prepared, template_capture):
    capture, contour = template_capture
    result = pipeline.run(capture, prepared, contour=contour, texture=False)
    # the bone rules follow the (nearly unchanged) body: within the 3 cm rig tolerance
    assert np.linalg.norm(result.bone_heads - prepared.template.bone_heads, axis=1).max() < 0.03


def test_kraevoy_baseline_runs_on_the_same_input(prepared, template_capture):
    capture, contour = template_capture
    params = pipeline.PipelineParams(reshape=reshaping.ReshapeParams(mode="kraevoy"))
    result = pipeline.run(capture, prepared, contour=contour, params=params, texture=False)
    assert result.reshape.segmentation is None and len(result.reshape.target_xy) == 1


def test_missing_skeleton_is_a_clear_error(prepared, template_capture):
    capture, contour = template_capture
    # no skeleton, and nothing to estimate one from (no body mask; the outline is given, so none is looked for):
    # the reshaping's own requirement answers, naming the piece, the stage and the capture
    no_skeleton = dataclasses.replace(capture, joints=None, body_index=None)
    with pytest.raises(HumanModelError, match=r"^reshaping needs a tracked skeleton; this capture \(.+\) has none$"):
        pipeline.run(no_skeleton, prepared, contour=contour, texture=False)


def test_unknown_mode_is_refused():
    with pytest.raises(HumanModelError, match="mode"):
        reshaping.ReshapeParams(mode="magic")


def test_limb_guide_puts_the_limb_joints_on_the_participants(prepared):
    t = prepared.template
    placement = reshaping.Placement(scale=1.0, rotation=np.eye(3), translation=np.zeros(3))
    same = reshaping.limb_guide_transforms(t, t.joint_positions(), placement)
    np.testing.assert_allclose(same, np.tile(np.eye(4), (len(t.bone_names), 1, 1)), atol=1e-9)
    joints = t.joint_positions().copy()
    for name, offset in (("ElbowLeft", [0.02, 0.0, -0.03]), ("WristLeft", [0.05, 0.01, -0.06]),
                         ("KneeRight", [0.0, 0.0, -0.04]), ("AnkleRight", [-0.01, 0.0, -0.08])):
        joints[JOINT_NAMES.index(name)] += offset
    tr = reshaping.limb_guide_transforms(t, joints, placement)
    for bone, joint in (("lowerarm_l", "ElbowLeft"), ("hand_l", "WristLeft"), ("calf_r", "KneeRight"),
                        ("foot_r", "AnkleRight")):
        b = t.bone_index(bone)
        moved_head = tr[b, :3, :3] @ t.bone_heads[b] + tr[b, :3, 3]
        np.testing.assert_allclose(moved_head, joints[JOINT_NAMES.index(joint)], atol=1e-9)
    # each limb bone is stretched to the participant's length: the template's far joint, carried by
    # the upper bone's transform, lands on the participant's far joint (no gap or overlap at a knee)
    rest = t.joint_positions()
    for bone, far in (("upperarm_l", "ElbowLeft"), ("lowerarm_l", "WristLeft"), ("thigh_r", "KneeRight"),
                      ("calf_r", "AnkleRight")):
        b, j = t.bone_index(bone), JOINT_NAMES.index(far)
        np.testing.assert_allclose(tr[b, :3, :3] @ rest[j] + tr[b, :3, 3], joints[j], atol=1e-9)


def test_a_capture_without_skeleton_gets_an_estimated_one(prepared):
    from humanmodel_addon.core import simulator

    capture, truth = simulator.simulate_participant(7, params=simulator.SimulatorParams(supersample=1))
    result = pipeline.run(dataclasses.replace(capture, joints=None), prepared, texture=False)
    assert any("estimated" in w for w in result.warnings)
    assert result.vertices.shape == prepared.template.vertices.shape



def test_the_hands_turn_with_the_participants_forearms(prepared):
    """A participant whose arm hangs at another angle than the template's: the hand takes its forearm's turn."""
    from humanmodel_addon.core.template import pose_transforms, skin

    t, anchors = prepared.template, prepared.anchors
    rest = t.joint_positions()

    def turn(axis_hint, about, deg):  # a rotation about an axis across the bone (no twist the joints cannot see)
        axis = np.cross(about, axis_hint)
        axis /= np.linalg.norm(axis)
        c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
        kx = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        return np.eye(3) + s * kx + (1 - c) * kx @ kx

    j = {n: rest[JOINT_NAMES.index(n)] for n in ("ShoulderLeft", "ElbowLeft", "WristLeft")}
    upper = turn([0, 1.0, 0], j["ElbowLeft"] - j["ShoulderLeft"], 25.0)
    fore = turn([0, 1.0, 0], upper @ (j["WristLeft"] - j["ElbowLeft"]), 30.0)
    transforms = pose_transforms(t, {"upperarm_l": upper, "lowerarm_l": upper.T @ fore @ upper})
    posed = skin(t, transforms)
    joints = reshaping._posed_joints(t, transforms)
    placement = reshaping.Placement(scale=1.0, rotation=np.eye(3), translation=np.zeros(3))
    parts, placed_joints = t.vertices.copy(), rest.copy()
    reshaping._turn_hands(t, anchors, joints, placement, parts, placed_joints)
    hand = anchors.end_sets["hand_l"]
    np.testing.assert_allclose(parts[hand], posed[hand], atol=1e-6)
    np.testing.assert_allclose(placed_joints[JOINT_NAMES.index("HandLeft")], joints[JOINT_NAMES.index("HandLeft")],
                               atol=1e-6)
    # the right arm kept the template's pose: its hand did not move
    np.testing.assert_allclose(parts[anchors.end_sets["hand_r"]], t.vertices[anchors.end_sets["hand_r"]], atol=1e-9)
    # translated only (§5.2.1), the fingers would be centimetres off
    shifted = t.vertices[hand] + (joints[JOINT_NAMES.index("WristLeft")] - j["WristLeft"])
    assert np.linalg.norm(shifted - posed[hand], axis=1).mean() > 0.02
