"""Joints fitted to the silhouette: the outline corrects the skeleton's hands, feet and head."""
import dataclasses

import cv2
import numpy as np
import pytest

from humanmodel_addon.core import pipeline, reshaping
from humanmodel_addon.core.contour_joints import (LIMB_MIDDLES, PART_JOINTS, ContourJointsParams,
                                                  fit_contour_joints, part_outlines)
from humanmodel_addon.core.segmentation import segment_contour
from humanmodel_addon.core.skeleton import JOINT_NAMES


@pytest.fixture(scope="module")
def scene(prepared, template_capture):
    """The template seen by its own camera: placed joints, vertices and the segmented outline."""
    capture, contour = template_capture
    t = prepared.template
    joints = capture.joints.positions
    placed = prepared.anchors.camera.to_camera(t.vertices)
    k = capture.calibration.color
    jxy = np.column_stack([k.fx * joints[:, 0] / joints[:, 2] + k.cx, k.fy * joints[:, 1] / joints[:, 2] + k.cy])
    seg = segment_contour(contour, {n: jxy[i] for i, n in enumerate(JOINT_NAMES)})
    return placed, joints, seg, k


def _fit(prepared, scene, sensor, **options):
    placed, joints, seg, k = scene
    return fit_contour_joints(placed, prepared.anchors.end_sets, joints, sensor, seg, k,
                              params=ContourJointsParams(**options))


def test_every_end_part_has_an_outline(scene):
    _, _, seg, _ = scene
    outlines = part_outlines(seg)
    assert set(outlines) == set(PART_JOINTS)
    assert all(len(v) >= 10 for v in outlines.values()), {p: len(v) for p, v in outlines.items()}


def test_exact_sensor_joints_stay_put(prepared, scene):
    placed, joints, seg, k = scene
    fit = _fit(prepared, scene, joints)
    px = 2.5 / k.fx
    for part, shift in fit.part_shifts.items():
        assert np.linalg.norm(shift) < 1.5 * px, (part, np.linalg.norm(shift) / px)
    assert not fit.warnings


def test_the_outline_corrects_displaced_hand_foot_and_head_joints(prepared, scene):
    placed, joints, seg, k = scene
    rng = np.random.default_rng(3)
    sensor = joints.copy()
    # the placed template stays where it is; the sensor's end joints are off by 3-5 cm
    offsets = {}
    for part, names in PART_JOINTS.items():
        off = np.append(rng.uniform(0.03, 0.05, 2) * rng.choice([-1, 1], 2), 0.0)
        offsets[part] = off
        for n in names:
            sensor[JOINT_NAMES.index(n)] += off
    fit = _fit(prepared, scene, sensor)
    px = 2.5 / k.fx
    for part, names in PART_JOINTS.items():
        for n in names:
            i = JOINT_NAMES.index(n)
            # back on the template's joint (the outline is the template's), not the sensor's
            assert np.linalg.norm(fit.joints_cam[i, :2] - joints[i, :2]) < 1.5 * px, n
            assert np.linalg.norm(sensor[i, :2] - joints[i, :2]) > 6 * px


def test_depth_still_comes_from_the_sensor(prepared, scene):
    placed, joints, seg, k = scene
    sensor = joints.copy()
    i = JOINT_NAMES.index("AnkleLeft")
    sensor[i, 2] += 0.05
    fit = _fit(prepared, scene, sensor)
    assert fit.part_shifts["foot_l"][2] == pytest.approx(0.05)
    assert fit.joints_cam[i, 2] == pytest.approx(joints[i, 2] + 0.05)


def test_a_part_too_far_from_its_outline_keeps_the_sensor_joint(prepared, scene):
    placed, joints, seg, k = scene
    moved = placed.copy()
    vids = prepared.anchors.end_sets["hand_l"]
    moved[vids, 0] += 0.3  # the placed hand 30 cm away from the outline
    fit = fit_contour_joints(moved, prepared.anchors.end_sets, joints, joints, seg, k)
    assert "hand_l" not in fit.part_shifts
    assert any("left hand" in w and "from the placed template" in w for w in fit.warnings)
    i = JOINT_NAMES.index("WristLeft")
    np.testing.assert_array_equal(fit.joints_cam[i], joints[i])


def test_untracked_knee_follows_the_templates_proportion(prepared, scene):
    placed, joints, seg, k = scene
    sensor = joints.copy()
    for mid in LIMB_MIDDLES:
        sensor[JOINT_NAMES.index(mid)] = np.nan
    fit = _fit(prepared, scene, sensor)
    for mid in LIMB_MIDDLES:
        i = JOINT_NAMES.index(mid)
        # the limb's ends barely moved, so the proportional joint is the template's
        assert np.linalg.norm(fit.joints_cam[i] - joints[i]) < 0.01, mid


def test_untracked_joints_stay_untracked(prepared, scene):
    placed, joints, seg, k = scene
    sensor = joints.copy()
    i = JOINT_NAMES.index("HipLeft")
    sensor[i] = np.nan
    fit = _fit(prepared, scene, sensor)
    assert np.all(np.isnan(fit.joints_cam[i]))


def test_reshaping_places_end_parts_by_the_outline(prepared, template_capture):
    capture, contour = template_capture
    off = dataclasses.replace(pipeline.PipelineParams(),
                              reshape=reshaping.ReshapeParams(contour_joints=False))
    wrong = capture.joints.positions.copy()
    for n in PART_JOINTS["foot_r"]:
        wrong[JOINT_NAMES.index(n), 1] += 0.04  # the sensor's right foot 4 cm low
    bad = dataclasses.replace(capture, joints=dataclasses.replace(capture.joints, positions=wrong))
    t = prepared.template
    foot = prepared.anchors.end_sets["foot_r"]
    with_fit = pipeline.run(bad, prepared, contour=contour, texture=False)
    without = pipeline.run(bad, prepared, params=off, contour=contour, texture=False)
    true_cam = prepared.anchors.camera.to_camera(t.vertices[foot])

    def foot_error(result):  # in the camera, where the outline and the sensor disagree
        return np.linalg.norm(result.reshape.placement.apply(result.vertices[foot]) - true_cam, axis=1).mean()

    err_fit, err_off = foot_error(with_fit), foot_error(without)
    assert err_off > 0.03 and err_fit < 0.01, (err_off, err_fit)
    assert with_fit.reshape.contour_joints is not None and without.reshape.contour_joints is None


def _filled(points: np.ndarray, shape) -> np.ndarray:
    """(H, W) bool: the closed outline ``points`` ((K, 2) pixels) filled, as a body mask."""
    mask = np.zeros(shape, np.uint8)
    cv2.fillPoly(mask, [np.rint(points).astype(np.int32)], 1)
    return mask.astype(bool)


def _shortened_left_hand(seg, k):
    """The segmentation with the left hand's outline ending half-way to its tip; (segmentation, metres lost)."""
    from humanmodel_addon.core.contour_joints import PART_GAPS, _tip_direction

    m = len(seg.points)
    a, b = int(seg.paths[PART_GAPS["hand_l"]][-1]), int(seg.paths[PART_GAPS["hand_l"] + 1][0])
    outline_idx = np.arange(a + 1, b) if b > a else np.concatenate([np.arange(a + 1, m), np.arange(0, b)])
    d = _tip_direction("hand_l", seg.points[outline_idx], seg)
    cut = 0.5 * (seg.points[a] + seg.points[b])
    along = seg.points[outline_idx] @ d
    limit = cut @ d + 0.5 * (along.max() - cut @ d)   # the hand's outline ends half-way to its tip
    points = seg.points.copy()
    beyond = outline_idx[along > limit]
    points[beyond] -= np.outer(points[beyond] @ d - limit, d)
    return dataclasses.replace(seg, points=points), float(along.max() - limit) / k.fx


def test_a_hand_cut_short_by_the_silhouette_stays_at_its_wrist_along_its_length(prepared, scene):
    """The silhouette loses fingertips (skin-coloured backgrounds): the outline's tip is then not the hand's, and
    the sensor's body mask, which goes on past it, says so."""
    placed, joints, seg, k = scene
    cut_seg, lost = _shortened_left_hand(seg, k)
    lost_m = lost * joints[JOINT_NAMES.index("WristLeft"), 2]
    body = _filled(seg.points, (k.height, k.width))  # the sensor saw the whole hand
    fit = fit_contour_joints(placed, prepared.anchors.end_sets, joints, joints, cut_seg, k, person_mask=body)
    naive = fit_contour_joints(placed, prepared.anchors.end_sets, joints, joints, cut_seg, k)
    assert any("left hand" in w and "cut short" in w for w in fit.warnings), fit.warnings
    px = 2.5 / k.fx
    assert np.linalg.norm(fit.part_shifts["hand_l"]) < 1.5 * px, np.linalg.norm(fit.part_shifts["hand_l"]) / px
    # without the body mask the outline is taken as whole: the hand is pulled back by what the silhouette lost
    assert np.linalg.norm(naive.part_shifts["hand_l"]) > 0.8 * lost_m and not naive.warnings
    assert "hand_r" in fit.part_shifts and not any("right hand" in w for w in fit.warnings)


def test_a_short_hand_is_not_taken_for_a_cut_one(prepared, scene):
    """A hand shorter than the template's, whole in the silhouette and in the body mask: its outline places it."""
    placed, joints, seg, k = scene
    short_seg, lost = _shortened_left_hand(seg, k)
    lost_m = lost * joints[JOINT_NAMES.index("WristLeft"), 2]
    body = _filled(short_seg.points, (k.height, k.width))  # the sensor's mask ends where the outline does
    fit = fit_contour_joints(placed, prepared.anchors.end_sets, joints, joints, short_seg, k, person_mask=body)
    assert not fit.warnings, fit.warnings
    assert np.linalg.norm(fit.part_shifts["hand_l"]) > 0.8 * lost_m


def test_mask_reach_beyond_follows_the_mask_past_the_tip_and_stops_at_a_gap():
    from humanmodel_addon.core.contour_joints import mask_reach_beyond

    mask = np.zeros((60, 80), bool)
    mask[20:31, 10:41] = True      # a bar along +x from x = 10 to 40, y = 20 to 30
    mask[20:31, 46:60] = True      # another part of the body, 5 px further on
    d = np.array([1.0, 0.0])
    centre = 25.0                   # across d is (-d_y, d_x) = (0, 1): the bar's middle row
    assert mask_reach_beyond(mask, 30.0, centre, 4.0, d, limit=50.0) == pytest.approx(10.0)
    assert mask_reach_beyond(mask, 30.0, centre, 4.0, d, limit=50.0, gap=6.0) == pytest.approx(29.0)
    assert mask_reach_beyond(mask, 30.0, centre, 4.0, d, limit=5.0) == pytest.approx(5.0)
    assert mask_reach_beyond(mask, 40.0, centre, 4.0, d, limit=50.0) == 0.0   # the mask stops at the tip
    assert mask_reach_beyond(mask, 30.0, 45.0, 4.0, d, limit=50.0) == 0.0    # nothing within the tip's width
    # the same bar turned: the direction, not the axes, is what counts
    assert mask_reach_beyond(mask.T.copy(), 30.0, -centre, 4.0, np.array([0.0, 1.0]), limit=50.0) == \
        pytest.approx(10.0)


def test_the_sample_captures_whole_hands_are_not_taken_for_cut_ones(prepared):
    """The sample's hands are shorter than the template's but whole (its truth says so): no "cut short" warning."""
    from humanmodel_addon.core.capture_formats import SAMPLE_CAPTURE
    from humanmodel_addon.core.capture import load_capture

    result = pipeline.run(load_capture(SAMPLE_CAPTURE), prepared, texture=False)
    assert not any("cut short" in w for w in result.warnings), result.warnings
    assert set(result.reshape.contour_joints.part_shifts) >= {"hand_l", "hand_r"}
