"""Joint depths re-measured on the depth image: a sensor joint's wrong z comes back to the body."""
import dataclasses

import numpy as np
import pytest

from humanmodel_addon.core.capture import NOT_TRACKED
from humanmodel_addon.core.depth_joints import DEPTH_JOINTS, joint_depth_offsets
from humanmodel_addon.core.raster import quads_to_triangles, rasterize
from humanmodel_addon.core.skeleton import JOINT_NAMES


@pytest.fixture(scope="module")
def seen(prepared, template_capture):
    """The template capture with the depth camera's real view of the template and its person mask."""
    capture, _ = template_capture
    t, cam = prepared.template, prepared.anchors.camera
    xy, z = cam.project(t.vertices)
    raster = rasterize(xy, z, quads_to_triangles(t.face_vertex_counts, t.face_vertices),
                       width=cam.width, height=cam.height)
    depth = np.where(raster.covered, np.rint(1000 * raster.depth), 0).astype(np.uint16)
    capture = dataclasses.replace(capture, depth=depth, body_index=raster.covered)
    return capture, cam.to_camera(t.vertices), cam.to_camera(t.joint_positions())


def test_exact_joints_barely_move(seen):
    capture, placed, joints = seen
    dz = joint_depth_offsets(capture, placed, joints)
    assert set(dz) == set(DEPTH_JOINTS)
    assert max(abs(v) for v in dz.values()) < 0.01, dz


def test_a_joint_reported_too_far_is_brought_back(seen):
    capture, placed, joints = seen
    rng = np.random.default_rng(5)
    wrong = capture.joints.positions.copy()
    offsets = {n: rng.uniform(0.02, 0.05) * rng.choice([-1, 1]) for n in DEPTH_JOINTS}
    for n, off in offsets.items():
        wrong[JOINT_NAMES.index(n), 2] += off
    bad = dataclasses.replace(capture, joints=dataclasses.replace(capture.joints, positions=wrong))
    exact = joint_depth_offsets(capture, placed, joints)
    dz = joint_depth_offsets(bad, placed, joints)
    for n, off in offsets.items():
        # the measured surface does not move with the sensor's error: the offset cancels it
        assert dz[n] == pytest.approx(exact[n] - off, abs=0.005), n


def test_without_a_person_mask_nothing_is_measured(seen):
    capture, placed, joints = seen
    assert joint_depth_offsets(dataclasses.replace(capture, body_index=np.zeros_like(capture.body_index)),
                               placed, joints) == {}


def test_a_window_off_the_person_is_refused(seen):
    capture, placed, joints = seen
    wrong = capture.joints.positions.copy()
    i = JOINT_NAMES.index("KneeLeft")
    wrong[i, 0] += 0.5  # half a metre to the side: the window sees no person pixels
    bad = dataclasses.replace(capture, joints=dataclasses.replace(capture.joints, positions=wrong))
    assert "KneeLeft" not in joint_depth_offsets(bad, placed, joints)


def test_untracked_joints_are_skipped(seen):
    capture, placed, joints = seen
    states = capture.joints.states.copy()
    states[JOINT_NAMES.index("AnkleRight")] = NOT_TRACKED
    bad = dataclasses.replace(capture, joints=dataclasses.replace(capture.joints, states=states))
    assert "AnkleRight" not in joint_depth_offsets(bad, placed, joints)
