"""Skeleton estimate from the body mask and depth (issue 11): simulated participants against their true joints."""
from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from humanmodel_addon.core import simulator
from humanmodel_addon.core.capture import INFERRED, TRACKED
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.skeleton import JOINT_NAMES
from humanmodel_addon.core.skeleton_estimate import GEOMETRY_JOINTS, estimate_joints, with_estimated_skeleton

#: Tolerances on these simulated participants (template shape, fast settings): every joint within
#: 12 cm of the truth and the median within 5 cm, the issue's goals for the benchmark population.
MAX_JOINT_ERROR_M = 0.12
MEDIAN_ERROR_M = 0.05

SEEDS = (3, 11)


@functools.lru_cache(maxsize=None)
def _participant(seed):
    return simulator.simulate_participant(seed, params=simulator.SimulatorParams(supersample=1))


@pytest.mark.parametrize("seed", SEEDS)
def test_skeleton_estimate_within_tolerance_of_truth(seed):
    capture, truth = _participant(seed)
    joints = estimate_joints(dataclasses.replace(capture, joints=None))
    err = np.linalg.norm(joints.positions - truth.joints, axis=1)
    worst = JOINT_NAMES[int(np.argmax(err))]
    assert err.max() <= MAX_JOINT_ERROR_M, f"{worst} is {100 * err.max():.1f} cm off"
    assert np.median(err) <= MEDIAN_ERROR_M


@pytest.mark.parametrize("seed", SEEDS)
def test_skeleton_estimate_left_is_image_right(seed):
    capture, _ = _participant(seed)
    p = estimate_joints(capture).positions
    for part in ("Shoulder", "Elbow", "Wrist", "Hand", "Hip", "Knee", "Ankle", "Foot"):
        left, right = p[JOINT_NAMES.index(part + "Left")], p[JOINT_NAMES.index(part + "Right")]
        assert left[0] > right[0], part  # the person's left appears on the image's right (camera +x)
    head, hip = p[JOINT_NAMES.index("Head")], p[JOINT_NAMES.index("HipCenter")]
    assert head[1] < hip[1]  # camera y points down


def test_skeleton_estimate_states():
    capture, _ = _participant(SEEDS[0])
    joints = estimate_joints(capture)
    assert set(joints.names_with_state(TRACKED)) == set(GEOMETRY_JOINTS)
    assert joints.state("ShoulderLeft") == INFERRED and joints.state("HipCenter") == INFERRED
    assert np.all(np.isfinite(joints.positions))


def test_skeleton_estimate_mirrored_capture_mirrors_joints():
    # Flipping the depth image and mask about the principal point's column mirrors the person: the
    # estimate of the mirrored capture is the mirrored estimate, within a few centimetres.
    capture, _ = _participant(SEEDS[1])
    k = capture.calibration.depth
    w = capture.depth.shape[1]
    assert abs(k.cx - (w - 1) / 2) < 40  # the flip about the image centre is near a flip about cx
    flipped = dataclasses.replace(capture, depth=np.ascontiguousarray(capture.depth[:, ::-1]),
                                  body_index=np.ascontiguousarray(capture.body_index[:, ::-1]), joints=None)
    a = estimate_joints(capture).positions
    b = estimate_joints(flipped).positions
    # Undo the flip: a pixel column u goes to w - 1 - u, so x = (u - cx) z / fx goes to (w - 1 - 2 cx) z / fx - x.
    b_back = b.copy()
    b_back[:, 0] = (w - 1 - 2 * k.cx) * b[:, 2] / k.fx - b[:, 0]
    swap = [JOINT_NAMES.index(n.replace("Left", "#").replace("Right", "Left").replace("#", "Right"))
            for n in JOINT_NAMES]
    assert np.median(np.linalg.norm(b_back[swap] - a, axis=1)) < 0.03


def test_skeleton_estimate_without_body_mask_says_so():
    capture, _ = _participant(SEEDS[0])
    with pytest.raises(HumanModelError, match="no body mask"):
        estimate_joints(dataclasses.replace(capture, body_index=None))
    empty = np.zeros_like(capture.body_index)
    with pytest.raises(HumanModelError, match="body mask has 0"):
        estimate_joints(dataclasses.replace(capture, body_index=empty))


def test_skeleton_estimate_refuses_arms_against_the_body():
    # Cut the arms away beyond the trunk: what is left is not the initial pose.
    capture, truth = _participant(SEEDS[0])
    k = capture.calibration.depth
    u = lambda name: k.fx * truth.joints[JOINT_NAMES.index(name), 0] / truth.joints[JOINT_NAMES.index(name), 2] + k.cx  # noqa: E731
    mask = capture.body_index.copy()
    cols = np.arange(mask.shape[1])
    rows = np.arange(mask.shape[0])
    hip_row = k.fy * truth.joints[0, 1] / truth.joints[0, 2] + k.cy
    upper = rows[:, None] < hip_row + 20
    mask &= ~(upper & ((cols[None] > u("ShoulderLeft")) | (cols[None] < u("ShoulderRight"))))
    with pytest.raises(HumanModelError, match="initial pose"):
        estimate_joints(dataclasses.replace(capture, body_index=mask))


def test_with_estimated_skeleton_keeps_or_replaces():
    capture, _ = _participant(SEEDS[0])
    assert with_estimated_skeleton(capture) is capture
    bare = dataclasses.replace(capture, joints=None)
    filled = with_estimated_skeleton(bare)
    assert filled.joints is not None and bare.joints is None
    assert np.array_equal(filled.depth, capture.depth) and filled.color is capture.color
    forced = with_estimated_skeleton(capture, force=True)
    assert np.allclose(forced.joints.positions, filled.joints.positions)
