"""Reshaping (§5.2): a participant identical to the template gives back the template."""
import numpy as np
import pytest

from humanmodel_addon.core import pipeline, reshaping
from humanmodel_addon.core.anchors import silhouette_contour
from humanmodel_addon.core.capture import TRACKED, Calibration, Capture, Intrinsics, Joints
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.evaluation import model_contour_diff, model_coverage
from humanmodel_addon.core.raster import quads_to_triangles
from humanmodel_addon.core.skeleton import JOINT_NAMES


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    return pipeline.prepare_template(cache_dir=pipeline.SHIPPED_TEMPLATE.parents[1] / ".cache" / "encodings")


def _template_capture(prepared):
    """A capture of the template itself, seen by the anchors' front camera (depth and color frames equal)."""
    t, cam = prepared.template, prepared.anchors.camera
    k = cam.matrix
    intr = Intrinsics(fx=k[0, 0], fy=k[1, 1], cx=k[0, 2], cy=k[1, 2], width=cam.width, height=cam.height)
    cal = Calibration(color=intr, depth=intr, rotation=np.eye(3), translation=np.zeros(3))
    joints = Joints(positions=cam.to_camera(t.joint_positions()), states=np.full(len(JOINT_NAMES), TRACKED, np.int8))
    color = np.zeros((cam.height, cam.width, 3), np.uint8)
    depth = np.full((cam.height, cam.width), 2500, np.uint16)
    capture = Capture(color=color, depth=depth, body_index=np.zeros((cam.height, cam.width), bool),
                      joints=joints, calibration=cal, device="test")
    jxy, _ = cam.project(t.joint_positions())
    contour = silhouette_contour(t, t.vertices, cam, {n: jxy[i] for i, n in enumerate(JOINT_NAMES)})
    return capture, contour


def test_the_template_as_participant_gives_back_the_template(prepared):
    capture, contour = _template_capture(prepared)
    result = pipeline.run(capture, prepared, contour=contour, texture=False)
    t = prepared.template
    moved = np.linalg.norm(result.vertices - t.vertices, axis=1)
    # anchors sit within 1 px (≈ 5 mm at 2.5 m) of the rasterised contour they are matched to
    assert np.median(moved) < 0.002 and moved.mean() < 0.003, (np.median(moved), moved.mean())
    assert abs(result.reshape.placement.scale - 1) < 1e-6
    tris = quads_to_triangles(t.face_vertex_counts, t.face_vertices)
    cov = model_coverage(result.reshape.placement.apply(result.vertices), tris, capture.calibration.color)
    assert model_contour_diff(cov, contour)["diff"] < 0.6


def test_the_rig_follows_the_reshaped_body(prepared):
    capture, contour = _template_capture(prepared)
    result = pipeline.run(capture, prepared, contour=contour, texture=False)
    # the bone rules follow the (nearly unchanged) body: within the 3 cm rig tolerance
    assert np.linalg.norm(result.bone_heads - prepared.template.bone_heads, axis=1).max() < 0.03


def test_kraevoy_baseline_runs_on_the_same_input(prepared):
    capture, contour = _template_capture(prepared)
    params = pipeline.PipelineParams(reshape=reshaping.ReshapeParams(mode="kraevoy"))
    result = pipeline.run(capture, prepared, contour=contour, params=params, texture=False)
    assert result.reshape.segmentation is None and len(result.reshape.target_xy) == 1


def test_missing_skeleton_is_a_clear_error(prepared):
    capture, contour = _template_capture(prepared)
    import dataclasses

    no_joints = dataclasses.replace(capture, joints=None)
    with pytest.raises(HumanModelError, match="skeleton"):
        pipeline.run(no_joints, prepared, contour=contour, texture=False)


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


def test_a_capture_without_skeleton_gets_an_estimated_one(prepared):
    import dataclasses

    from humanmodel_addon.core import simulator

    capture, truth = simulator.simulate_participant(7, params=simulator.SimulatorParams(supersample=1))
    result = pipeline.run(dataclasses.replace(capture, joints=None), prepared, texture=False)
    assert any("estimated" in w for w in result.warnings)
    assert result.vertices.shape == prepared.template.vertices.shape
