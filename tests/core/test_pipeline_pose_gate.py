"""The pose gate at the start of the pipeline, and refusals worded about the capture (issue 19)."""
import dataclasses

import numpy as np
import pytest

from humanmodel_addon.core import pipeline
from humanmodel_addon.core.capture import Joints
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.evaluation import refusal_clarity
from humanmodel_addon.core.pose import swing_limbs
from humanmodel_addon.core.segmentation import PATH_NAMES, segment_contour
from humanmodel_addon.core.skeleton import JOINT_NAMES


def _posed(capture, prepared, swings):
    """The template capture with its skeleton moved: limbs swung sideways (degrees, + = away from the body)."""
    cam = prepared.anchors.camera
    moved = swing_limbs(prepared.template.joint_positions(), swings)
    joints = Joints(positions=cam.to_camera(moved), states=capture.joints.states.copy())
    return dataclasses.replace(capture, joints=joints)


def _no_internal_names(message):
    assert not any(name in message for name in PATH_NAMES), message
    assert "path " not in message and "resampled" not in message, message


def test_pose_gate_refuses_arms_down_with_the_live_capture_hint(prepared, template_capture):
    capture, contour = template_capture
    arms_down = _posed(capture, prepared, {"upperarm_l": -40.0, "upperarm_r": -40.0})
    with pytest.raises(HumanModelError) as err:
        pipeline.run(arms_down, prepared, contour=contour, texture=False)
    message = str(err.value)
    assert "is not in the template's pose" in message
    assert "raise your left arm by about 40°" in message or "raise your right arm by about 40°" in message
    _no_internal_names(message)
    assert refusal_clarity(err.value) == (True, ""), message   # no bone identifiers either


def test_a_person_beyond_the_color_image_is_refused_before_the_pose(prepared, template_capture):
    # cut by the border (or a calibration that maps the person off the image): the skeleton is half guessed,
    # so the capture is refused for being out of view, not for the pose that skeleton shows
    capture, _ = template_capture
    body = np.zeros_like(capture.body_index)
    h, w = body.shape
    body[h // 8:-h // 8, w // 3:-w // 3] = True
    cal = capture.calibration
    off = dataclasses.replace(cal, color=dataclasses.replace(cal.color, cx=cal.color.cx + 0.5 * cal.color.width))
    arms_down = _posed(capture, prepared, {"upperarm_l": -40.0, "upperarm_r": -40.0})
    cut = dataclasses.replace(arms_down, body_index=body, calibration=off)
    with pytest.raises(HumanModelError, match="reaches beyond the color image's border") as err:
        pipeline.run(cut, prepared, texture=False)
    assert "calibration" in str(err.value) and refusal_clarity(err.value) == (True, "")
    in_view = dataclasses.replace(arms_down, body_index=body)
    with pytest.raises(HumanModelError, match="is not in the template's pose"):
        pipeline.run(in_view, prepared, texture=False)


def test_pose_gate_refuses_hands_together_at_the_chest(prepared, template_capture):
    capture, contour = template_capture
    clasped = _posed(capture, prepared, {"upperarm_l": -30.0, "upperarm_r": -30.0,
                                         "lowerarm_l": -120.0, "lowerarm_r": -120.0})
    with pytest.raises(HumanModelError, match=r"not in the template.s pose, .*: raise your (left|right) (fore)?arm"):
        pipeline.check_pose(clasped, prepared.template)


def test_pose_gate_passes_the_template_pose_and_can_be_turned_off(prepared, template_capture):
    capture, _ = template_capture
    pipeline.check_pose(capture, prepared.template)  # the template's own pose
    slightly = _posed(capture, prepared, {"upperarm_l": 8.0, "thigh_r": -4.0})
    pipeline.check_pose(slightly, prepared.template)
    no_skeleton = dataclasses.replace(capture, joints=None)
    pipeline.check_pose(no_skeleton, prepared.template)  # estimated later, in the template's pose


def test_segmentation_refusals_speak_of_the_outline_not_of_paths(prepared, template_capture):
    capture, contour = template_capture
    cam = prepared.anchors.camera
    xy, _ = cam.project(prepared.template.joint_positions())
    joints_xy = {n: xy[i] for i, n in enumerate(JOINT_NAMES)}
    # a skeleton whose left hand is at the hip (arm down) against an outline with the arm held out:
    # between that "hand" and the foot the outline has no armpit
    arm_down = dict(joints_xy, WristLeft=joints_xy["HipLeft"] + [30, 0], HandLeft=joints_xy["HipLeft"] + [30, 20])
    with pytest.raises(HumanModelError) as err:
        segment_contour(contour, arm_down)
    message = str(err.value)
    _no_internal_names(message)
    assert message.startswith("no left armpit was found on the outline of the left side, from the left hand to "
                              "the left foot: the left arm seems to touch the body")
    assert "capture again in the pose the template shows" in message


def test_a_person_cut_by_the_depth_image_border_is_refused_as_such(prepared, template_capture):
    # made in memory (not loaded, so not validated on loading): the pose stage's first check refuses it
    capture, _ = template_capture
    body = np.zeros_like(capture.body_index)
    h, w = body.shape
    body[h // 8:, w // 3:-w // 3] = True          # down to the image's bottom edge
    arms_down = _posed(capture, prepared, {"upperarm_l": -40.0, "upperarm_r": -40.0})
    with pytest.raises(HumanModelError, match="touches the bottom border of the depth image.*whole person in view") as err:
        pipeline.run(dataclasses.replace(arms_down, body_index=body), prepared, texture=False)
    assert refusal_clarity(err.value) == (True, ""), str(err.value)
