"""Pose matching (§5.2.2): bone ranges from the template's initial pose, tracked skeletons compared with them."""
import math

import numpy as np
import pytest

from humanmodel_addon.core.capture import INFERRED, NOT_TRACKED, TRACKED, Joints
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.pose import (TRACKED_BONES, PoseParams, camera_to_upright, frontal_angles,
                                        match_pose, pose_ranges, swing_limbs, template_pose_ranges,
                                        upright_to_camera)
from humanmodel_addon.core.skeleton import JOINT_NAMES


def _in_camera(upright_joints, *, camera=(0.0, -2.5, 0.9), pitch_deg=0.0, noise=0.0, seed=0):
    """Template-frame joints seen by a camera at ``camera`` (template frame), as Joints."""
    rel = np.asarray(upright_joints) - np.asarray(camera)
    cam = upright_to_camera(rel, pitch_deg=pitch_deg)
    if noise:
        cam = cam + np.random.default_rng(seed).normal(0, noise, cam.shape)
    return Joints(positions=cam, states=np.full(len(JOINT_NAMES), TRACKED, np.int8))


def test_pose_ranges_agree_with_the_template_metadata(template, ranges):
    meta = template.metadata["initial_pose"]
    by_name = {r.name: r for r in ranges}
    for bone, angles in meta.items():
        assert by_name[bone].center_deg == pytest.approx(angles["abduction_deg"], abs=0.05), bone
    assert by_name["spine"].center_deg == pytest.approx(0.0, abs=1.0)
    # the pose tolerance plus each bone's allowance for 3 cm joint error: shorter bones get more
    assert all(r.tolerance_deg > 15.0 for r in ranges)
    assert by_name["lowerarm_l"].tolerance_deg > by_name["upperarm_l"].tolerance_deg > by_name["thigh_l"].tolerance_deg
    exact = {r.name: r.tolerance_deg for r in template_pose_ranges(template, params=PoseParams(joint_error_m=0.0))}
    assert set(exact.values()) == {15.0}


def test_pose_frame_conversion_round_trips_and_maps_axes():
    rng = np.random.default_rng(1)
    p = rng.normal(size=(7, 3))
    for pitch in (0.0, 12.5, -27.0):
        assert np.allclose(camera_to_upright(upright_to_camera(p, pitch_deg=pitch), pitch_deg=pitch), p)
    # level camera: image right (+x) is the person's left (+X), image down (+y) is -Z, forward (+z) is +Y
    assert np.allclose(camera_to_upright(np.eye(3)), [[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    # a camera pitched down by 10 degrees looks partly along "down": gravity gains a +z (forward) part
    down_cam = upright_to_camera(np.array([[0.0, 0.0, -1.0]]), pitch_deg=10.0)[0]
    assert np.allclose(down_cam, [0.0, math.cos(math.radians(10)), math.sin(math.radians(10))])


def test_pose_template_own_joints_match_from_any_tilt(template, ranges):
    for pitch in (0.0, 8.0, -15.0):
        m = match_pose(_in_camera(template.joint_positions(), pitch_deg=pitch), ranges, pitch_deg=pitch)
        assert m.matched, (pitch, m.message)
        assert m.worst is None and m.message == ""
        assert max(abs(e) for e in m.errors.values()) < 1e-6


def test_pose_matches_with_kinect_jitter_and_a_small_turn(template, ranges):
    j = template.joint_positions()
    yaw = math.radians(5.0)
    rot = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    m = match_pose(_in_camera(j @ rot.T, noise=0.015, seed=3), ranges)
    assert m.matched, m.message


def test_pose_raised_or_lowered_arms_do_not_match(template, ranges):
    j = template.joint_positions()
    raised = match_pose(_in_camera(swing_limbs(j, {"upperarm_l": 45.0})), ranges)
    assert not raised.matched
    assert raised.worst in ("upperarm_l", "lowerarm_l")
    assert raised.errors["upperarm_l"] == pytest.approx(45.0, abs=1e-6)
    assert "lower your left arm" in raised.message
    down = match_pose(_in_camera(swing_limbs(j, {"upperarm_r": -35.0, "lowerarm_r": -10.0})), ranges)
    assert not down.matched and down.worst == "upperarm_r"   # the whole arm hangs down: the hint names the arm
    assert "raise your right arm" in down.message
    # the forearm alone turned down across the body
    across = match_pose(_in_camera(swing_limbs(j, {"lowerarm_r": -45.0})), ranges)
    assert not across.matched and across.worst == "lowerarm_r" and "raise your right forearm" in across.message
    # both arms straight up
    up = match_pose(_in_camera(swing_limbs(j, {"upperarm_l": 130.0, "upperarm_r": 130.0})), ranges)
    assert not up.matched


def test_pose_tolerance_edge(template):
    j = template.joint_positions()
    ranges = pose_ranges(j, params=PoseParams(tolerance_deg=10.0, joint_error_m=0.0))
    assert match_pose(_in_camera(swing_limbs(j, {"thigh_l": 9.5})), ranges).matched
    m = match_pose(_in_camera(swing_limbs(j, {"thigh_l": 10.5})), ranges)
    assert not m.matched and m.worst == "thigh_l" and "bring in your left leg" in m.message


def test_pose_mirror_side_conventions(template, ranges):
    # the person's left is on the image's right (camera +x)
    j = swing_limbs(template.joint_positions(), {"upperarm_l": 30.0})
    cam = _in_camera(j)
    assert cam.position("ElbowLeft")[0] > cam.position("ElbowRight")[0]
    assert match_pose(cam, ranges).worst == "upperarm_l"
    # the mirror image of that person, with left and right relabelled, raises the right arm
    swap = [JOINT_NAMES.index(n.replace("Left", "#").replace("Right", "Left").replace("#", "Right"))
            for n in JOINT_NAMES]
    mirrored = Joints(positions=(cam.positions * [-1, 1, 1])[swap], states=cam.states)
    assert match_pose(mirrored, ranges).worst == "upperarm_r"
    # a mirrored skeleton left unrelabelled (the Kinect SDK's mirrored skeleton space) matches nothing
    wrong = match_pose(Joints(positions=_in_camera(template.joint_positions()).positions * [-1, 1, 1],
                              states=cam.states), ranges)
    assert not wrong.matched


def test_pose_untracked_or_missing_joints(template, ranges):
    cam = _in_camera(template.joint_positions())
    states = cam.states.copy()
    states[JOINT_NAMES.index("WristLeft")] = NOT_TRACKED
    pos = cam.positions.copy()
    pos[JOINT_NAMES.index("WristLeft")] = np.nan
    m = match_pose(Joints(positions=pos, states=states), ranges)
    assert not m.matched and m.missing == ("WristLeft",) and "WristLeft (not tracked)" in m.message
    assert math.isnan(m.angles["lowerarm_l"]) and m.worst == "lowerarm_l"
    states[JOINT_NAMES.index("WristLeft")] = INFERRED
    inferred = Joints(positions=cam.positions, states=states)
    assert match_pose(inferred, ranges).matched
    assert not match_pose(inferred, ranges, params=PoseParams(accept_inferred=False)).matched
    nobody = match_pose(None, ranges)
    assert not nobody.matched and "nobody" in nobody.message


def test_pose_bone_pointing_at_camera_is_not_measurable(template, ranges):
    j = template.joint_positions().copy()
    e, w = JOINT_NAMES.index("ElbowLeft"), JOINT_NAMES.index("WristLeft")
    j[w] = j[e] + [0.001, -0.25, 0.0]  # forearm straight toward the camera (-Y)
    j[JOINT_NAMES.index("HandLeft")] = j[w] + [0.0, -0.05, 0.0]
    m = match_pose(_in_camera(j), ranges)
    assert not m.matched and m.worst == "lowerarm_l" and "points at the camera" in m.message


def test_pose_params_validation():
    with pytest.raises(HumanModelError, match="tolerance"):
        PoseParams(tolerance_deg=0.0)
    with pytest.raises(HumanModelError, match="unknown tracked bones"):
        PoseParams(bones=("tail",))
    with pytest.raises(HumanModelError, match="degenerate"):
        pose_ranges(np.zeros((20, 3)))
    with pytest.raises(HumanModelError, match="upright"):
        frontal_angles(np.zeros((20, 3)), upright=False)
    assert set(TRACKED_BONES) >= {"upperarm_l", "calf_r", "spine"}


@pytest.mark.parametrize("seed", [0, 1, 3])
def test_pose_simulated_participants_match(template, ranges, seed):
    # the simulator's participants stand in their own A-pose with noisy joints: the matcher accepts them
    from humanmodel_addon.core.simulator import SimulatorParams, simulate_participant

    capture, truth = simulate_participant(seed, params=SimulatorParams(supersample=1), template=template)
    pitch = truth.participant["camera"]["placement"]["pitch_deg"]
    m = match_pose(capture.joints, ranges, pitch_deg=pitch)
    assert m.matched, m.message


def test_a_straight_elbow_matches_but_a_forearm_pointing_up_does_not(template, ranges):
    # People told to hold the template's pose keep their elbows anywhere from straight to its bend: a forearm in
    # line with its upper arm is accepted whatever the template's elbow; one raised far above it is not.
    j = template.joint_positions()
    upper = frontal_angles(j)["upperarm_l"]
    lower = frontal_angles(j)["lowerarm_l"]
    straight = swing_limbs(j, {"lowerarm_l": upper - lower - 25.0, "upperarm_l": -12.0})
    a = frontal_angles(straight)
    assert abs(a["lowerarm_l"] - a["upperarm_l"]) > 24.0 and abs(a["lowerarm_l"] - lower) > 40.0
    assert match_pose(_in_camera(straight), ranges).matched
    raised = match_pose(_in_camera(swing_limbs(j, {"lowerarm_l": 60.0})), ranges)
    assert not raised.matched and raised.worst == "lowerarm_l" and "lower your left forearm" in raised.message


def test_every_limb_out_of_its_range_is_named(template, ranges):
    """Both arms hang down: the message names both, the worst first, so one retake can fix the pose."""
    j = template.joint_positions()
    down = match_pose(_in_camera(swing_limbs(j, {"upperarm_l": -40.0, "upperarm_r": -30.0})), ranges)
    assert not down.matched and down.worst == "upperarm_l"
    assert down.message.startswith("raise your left arm by about 40°")
    assert "; also raise your right arm by about 30°" in down.message
    assert "forearm" not in down.message   # each forearm went down with its own arm
