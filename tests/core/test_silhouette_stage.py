"""The silhouette stage end to end on a small synthetic capture: rough mask + eq. 5.1, outputs, failure modes."""
import dataclasses

import cv2
import numpy as np
import pytest

from humanmodel_addon.core.capture import TRACKED, Calibration, Capture, Intrinsics, Joints
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.rough_mask import check_person_in_color_view, rough_mask
from humanmodel_addon.core.silhouette import SilhouetteParams, extract_silhouette
from humanmodel_addon.core.skeleton import JOINT_NAMES

W, H = 160, 120
F_PX = 120.0


def _calibration():
    intr = Intrinsics(F_PX, F_PX, W / 2, H / 2, W, H)
    return Calibration(color=intr, depth=intr, rotation=np.eye(3), translation=np.zeros(3))


def _draw_person(canvas, cx, scale, value=255):
    s = scale
    cv2.circle(canvas, (int(cx), int(20 * s)), int(8 * s), value, -1)
    cv2.rectangle(canvas, (int(cx - 12 * s), int(28 * s)), (int(cx + 12 * s), int(65 * s)), value, -1)
    cv2.line(canvas, (int(cx - 11 * s), int(32 * s)), (int(cx - 30 * s), int(60 * s)), value, int(6 * s))
    cv2.line(canvas, (int(cx + 11 * s), int(32 * s)), (int(cx + 30 * s), int(60 * s)), value, int(6 * s))
    cv2.line(canvas, (int(cx - 6 * s), int(65 * s)), (int(cx - 12 * s), int(100 * s)), value, int(8 * s))
    cv2.line(canvas, (int(cx + 6 * s), int(65 * s)), (int(cx + 12 * s), int(100 * s)), value, int(8 * s))


def _capture(seed=0, *, people=(80.0,), shift=2, body_override=None, z=2.0):
    rng = np.random.default_rng(seed)
    ss = 4
    canvas = np.zeros((H * ss, W * ss), np.uint8)
    for cx in people:
        _draw_person(canvas, cx * ss, ss)
    alpha = cv2.resize(canvas.astype(np.float32) / 255, (W, H), interpolation=cv2.INTER_AREA)
    yy, xx = np.mgrid[0:H, 0:W]
    fg = np.array([200.0, 70.0, 50.0]) + 15 * np.sin(yy / 5.0)[..., None] + rng.normal(0, 4, (H, W, 3))
    bg = np.array([50.0, 110.0, 170.0]) + 25 * np.cos(xx / 9.0)[..., None] + rng.normal(0, 4, (H, W, 3))
    color = np.clip(np.rint(alpha[..., None] * fg + (1 - alpha[..., None]) * bg), 0, 255).astype(np.uint8)
    true = alpha >= 0.5
    body = np.zeros_like(true)
    body[:, shift:] = true[:, :W - shift]  # the Kinect's mask lands to the right
    if body_override is not None:
        body = body_override
    depth = np.where(body, z * 1000, 3500).astype(np.uint16)
    cal = _calibration()
    head = np.array([(people[0] - W / 2) / F_PX * z, (20 - H / 2) / F_PX * z, z])
    pos = np.tile(head, (len(JOINT_NAMES), 1))
    joints = Joints(pos, np.full(len(JOINT_NAMES), TRACKED, np.int8))
    return Capture(color=color, depth=depth, body_index=body, joints=joints, calibration=cal), alpha


def _contour_pixels(mask):
    cs, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return max(cs, key=cv2.contourArea).reshape(-1, 2).astype(float)


def test_silhouette_end_to_end_contour_near_truth_and_deterministic():
    cap, alpha = _capture()
    s = extract_silhouette(cap, seed=1)
    true = _contour_pixels(alpha >= 0.5)
    d = np.min(np.linalg.norm(s.contour[:, None, :] - true[None, :, :], axis=2), axis=1)
    assert d.mean() < 0.75
    # the contour follows the colour edge better than the shifted raw mask
    raw = _contour_pixels(cap.body_index)
    d_raw = np.min(np.linalg.norm(raw[:, None, :] - true[None, :, :], axis=2), axis=1)
    assert d.mean() < d_raw.mean()
    assert s.trimap.dtype == np.uint8 and set(np.unique(s.trimap)) == {0, 128, 255}
    assert s.alpha.dtype == np.float32 and s.alpha.shape == (H, W)
    assert s.contour.shape == s.normals.shape and s.contour.dtype == np.float64
    assert set(s.timings) == {"rough_mask", "trimap", "matting", "postprocess"}
    assert abs(s.contour[0, 0] - 80) <= 2 and s.contour[0, 1] == s.contour[:, 1].min()
    s2 = extract_silhouette(cap, seed=1)
    np.testing.assert_array_equal(s.alpha, s2.alpha)
    np.testing.assert_array_equal(s.contour, s2.contour)


def test_silhouette_estimated_shift_recovers_a_known_offset():
    cap, _ = _capture(shift=3)
    r = rough_mask(cap, estimate_shift=True)
    assert r.shift_left == pytest.approx(3.0, abs=0.75)
    assert r.shift_right == pytest.approx(3.0, abs=0.75)


def test_silhouette_one_sides_lookalike_background_does_not_pull_its_shift_away():
    # the background beside the person's left third takes the person's colour for 6 px: that side's own best
    # fit is a background edge far out; chosen together, the two sides stay within eq. 5.1's r of each other
    cap, alpha = _capture(shift=3)
    true = alpha >= 0.5
    color = cap.color.copy()
    cols = np.nonzero(true.any(axis=0))[0]
    for y in range(H):
        xs = np.nonzero(true[y])[0]
        if len(xs) and xs[0] < cols[0] + (cols[-1] - cols[0]) / 3:
            color[y, max(0, xs[0] - 6):xs[0]] = color[y, xs[0] + 1]
    cap = dataclasses.replace(cap, color=color)
    alone = rough_mask(cap, estimate_shift=True, max_side_difference=100.0, max_row_shift=0.0)
    assert abs(alone.shift_left - alone.shift_right) > 8
    r = rough_mask(cap, estimate_shift=True)
    assert r.shift_left == pytest.approx(3.0, abs=0.75)
    assert r.shift_right == pytest.approx(3.0, abs=0.75)


def test_silhouette_shift_at_the_search_limit_is_a_calibration_error():
    # a wrong calibration puts the mask 25 px off: the best fit is at the 10 px limit, never silently used
    cap, _ = _capture(shift=25)
    with pytest.raises(HumanModelError, match=r"colour and depth do not line up: .* beyond the 10 px the "
                                              r"shift search corrects; check the calibration"):
        rough_mask(cap, estimate_shift=True)
    with pytest.raises(HumanModelError, match="colour and depth do not line up"):
        extract_silhouette(cap, seed=1)


def test_silhouette_eq51_shift_with_fixed_r():
    cap, _ = _capture(shift=0)
    r = rough_mask(cap, r=4.0, estimate_shift=False)
    cols = np.nonzero(r.mapped.any(axis=0))[0]
    new = np.nonzero(r.mask.any(axis=0))[0]
    # eq. 5.1: shift r/2 at j_min and 3r/2 at j_max, to the left
    assert r.shift_left == pytest.approx(2.0) and r.shift_right == pytest.approx(6.0)
    assert new[0] == cols[0] - 2 and new[-1] == cols[-1] - 6


def test_silhouette_identity_calibration_and_per_pixel_map_agree():
    cap, _ = _capture(shift=0)
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    cap2 = dataclasses.replace(cap, calibration=None, depth_to_color=np.stack([xx, yy], -1))
    a = rough_mask(cap, estimate_shift=False, r=0.0)
    b = rough_mask(cap2, estimate_shift=False, r=0.0)
    np.testing.assert_array_equal(a.mapped, cap.body_index)
    np.testing.assert_array_equal(a.mapped, b.mapped)
    np.testing.assert_allclose(a.depth[cap.body_index], 2.0, atol=1e-6)


def test_silhouette_background_without_depth_stays_background():
    cap, _ = _capture(shift=0)
    no_bg = np.where(cap.body_index, cap.depth, 0).astype(np.uint16)  # wall out of range
    r = rough_mask(dataclasses.replace(cap, depth=no_bg), estimate_shift=False, r=0.0)
    np.testing.assert_array_equal(r.mapped, cap.body_index)
    assert np.all(np.isnan(r.depth[~cap.body_index]))


def test_silhouette_error_no_person():
    cap, _ = _capture(body_override=np.zeros((H, W), bool))
    with pytest.raises(HumanModelError, match="no person"):
        extract_silhouette(cap)
    with pytest.raises(HumanModelError, match="no person"):
        extract_silhouette(dataclasses.replace(cap, body_index=None))


def test_silhouette_error_person_touching_border():
    cap, _ = _capture(people=(30.0,))  # the left arm runs off the image
    with pytest.raises(HumanModelError, match="border"):
        extract_silhouette(cap)


def test_silhouette_error_more_than_one_person():
    cap, _ = _capture(people=(45.0, 115.0))
    with pytest.raises(HumanModelError, match="more than one person"):
        extract_silhouette(cap, params=SilhouetteParams())


def test_silhouette_error_trimap_without_known_foreground():
    thin = np.zeros((H, W), bool)
    thin[20:100, 78:82] = True  # a person thinner than the trimap window
    cap, _ = _capture(body_override=thin)
    with pytest.raises(HumanModelError, match="no known foreground"):
        extract_silhouette(cap, params=SilhouetteParams(estimate_shift=False))  # the sliver fits no colour edge


def _hand_over_matching_background():
    """The person's left hand (image right) painted in the background's colours: colour cannot see it, depth can."""
    cap, alpha = _capture(shift=0)
    hand = np.zeros((H, W), np.uint8)
    cv2.circle(hand, (80 + 34, 64), 7, 1, -1)
    hand = hand.astype(bool) & ~cap.body_index
    rng = np.random.default_rng(7)
    yy, xx = np.mgrid[0:H, 0:W]
    bg = np.array([50.0, 110.0, 170.0]) + 25 * np.cos(xx / 9.0)[..., None] + rng.normal(0, 4, (H, W, 3))
    color = cap.color.copy()
    color[hand] = np.clip(np.rint(bg[hand]), 0, 255).astype(np.uint8)
    body = cap.body_index | hand
    depth = np.where(body, 2000, 3500).astype(np.uint16)
    z = 2.0
    pos = cap.joints.positions.copy()
    pos[JOINT_NAMES.index("HandLeft")] = [(113 - W / 2) / F_PX * z, (63 - H / 2) / F_PX * z, z]
    pos[JOINT_NAMES.index("WristLeft")] = [(108 - W / 2) / F_PX * z, (58 - H / 2) / F_PX * z, z]
    joints = Joints(pos, cap.joints.states)
    return dataclasses.replace(cap, color=color, body_index=body, depth=depth, joints=joints), hand


def test_silhouette_keeps_a_hand_the_depth_sees_and_says_so(monkeypatch):
    from humanmodel_addon.core import silhouette as stage

    cap, hand = _hand_over_matching_background()
    real = stage.global_sampling_matting

    def colour_blind_matting(color, trimap, depth, **kwargs):
        # the matte a skin-coloured background gives: the hand (which colour cannot see) cut off at the wrist
        matte = real(color, trimap, depth, **kwargs)
        cut = cv2.dilate(hand.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        return dataclasses.replace(matte, alpha=np.where(cut, 0.0, matte.alpha).astype(np.float32))

    monkeypatch.setattr(stage, "global_sampling_matting", colour_blind_matting)
    core = cv2.erode(hand.astype(np.uint8), np.ones((3, 3), np.uint8), iterations=2).astype(bool)
    cut = extract_silhouette(cap, params=SilhouetteParams(keep_depth_parts=False), seed=1)
    assert not cut.mask[core].any(), "the colour-blind matte loses the hand (the case this guards)"
    kept = extract_silhouette(cap, seed=1)
    assert kept.mask[core].all()
    assert any(w.startswith("the colour matte cut off part of the left hand although the depth shows it")
               for w in kept.warnings), kept.warnings
    monkeypatch.undo()
    # where colour and depth agree, nothing is said and the outline barely moves
    plain, _ = _capture(shift=0)
    s = extract_silhouette(plain, seed=1)
    assert s.warnings == ()
    colour_only = extract_silhouette(plain, params=SilhouetteParams(keep_depth_parts=False), seed=1).mask
    assert (s.mask != colour_only).sum() <= 0.002 * colour_only.sum()


def test_silhouette_a_hand_shorter_than_the_skeleton_predicts_is_named():
    from humanmodel_addon.core.silhouette import short_part_warnings

    joints = {"ElbowLeft": np.array([40.0, 50.0]), "WristLeft": np.array([80.0, 50.0])}  # a 40 px forearm
    arm = np.zeros((100, 160), bool)
    arm[46:55, 40:86] = True  # ends 5 px past the wrist: about 30 px of hand (0.74 x 40) are missing
    warnings = short_part_warnings(arm, joints)
    assert len(warnings) == 1 and warnings[0].startswith("the left hand looks too short in the silhouette: it "
                                                         "reaches 5 px beyond the WristLeft joint where the skeleton "
                                                         "predicts about 30 px; fingers may be cut off")
    arm[46:55, 86:112] = True  # a whole hand
    assert short_part_warnings(arm, joints) == []


def test_silhouette_a_person_cut_by_the_depth_images_border_is_refused_though_inside_the_colour_image():
    # the depth camera's view ends at the person's left arm; mapped into colour the cut arm lands inside
    cap, _ = _capture(shift=0)
    body = cap.body_index.copy()
    cols = np.nonzero(body.any(axis=0))[0]
    body[:, cols[-1] - 8:] = False
    body[:, W - 1] = body[:, cols[-1] - 9]  # the cut: the mask runs onto the depth image's right edge
    depth = np.where(body, 2000, 3500).astype(np.uint16)
    cal = dataclasses.replace(cap.calibration, depth=Intrinsics(F_PX, F_PX, W / 2 + 40, H / 2, W, H))
    cut = dataclasses.replace(cap, body_index=body, depth=depth, calibration=cal)
    for check in (extract_silhouette, check_person_in_color_view):  # the pipeline's first check says it too
        with pytest.raises(HumanModelError, match=r"the person touches the right border of the depth image: part "
                                                  r"of them is out of the sensor's view"):
            check(cut)


def test_silhouette_most_of_the_person_mapping_outside_the_colour_image_blames_the_calibration():
    cap, _ = _capture(shift=0)
    c = cap.calibration.color
    # the intrinsics of a colour mode twice the size, reported for this image
    wrong = dataclasses.replace(cap.calibration, color=Intrinsics(2 * c.fx, 2 * c.fy, 2 * c.cx, 2 * c.cy, W, H))
    with pytest.raises(HumanModelError, match=r"reaches beyond the color image's border: \d+% of the person's depth "
                                              r"pixels map outside the 160x120 color image .* colour and depth do "
                                              r"not line up: check the calibration"):
        extract_silhouette(dataclasses.replace(cap, calibration=wrong))
    with pytest.raises(HumanModelError, match="the person touches the image border"):
        extract_silhouette(_capture(people=(30.0,))[0])  # a real person at the edge keeps its message


def test_silhouette_rough_mask_grows_over_fingers_its_depth_measures():
    from humanmodel_addon.core.silhouette import grow_along_depth

    mask = np.zeros((40, 60), bool)
    mask[15:22, 5:30] = True  # forearm and palm
    depth = np.full(mask.shape, 3.5, np.float32)  # the wall
    depth[mask] = 2.0
    depth[16:20, 30:40] = 2.03  # fingers: measured, not in the body index
    depth[16:20, 34] = np.nan  # with a column of no data across them
    depth[10:30, 42:50] = 2.6  # a pole half a metre behind, not touching the fingers
    depth[25:30, 25:35] = np.nan  # no data
    region = np.zeros(mask.shape, np.int32)
    region[5:35, 20:55] = 1
    grown = grow_along_depth(mask, depth, region, tolerance_m=0.1, steps=20)
    assert grown[16:20, 30:40].all()  # the fingers joined
    assert not grown[10:30, 42:50].any() and not grown[25:30, 25:35].any()
    assert (grown & ~mask).sum() == 40
    # at most two pixels out per step, and only inside the hand's region
    assert grow_along_depth(mask, depth, region, tolerance_m=0.1, steps=1)[16:20, 30:40].sum() == 8
    region[:, 30:] = 0
    np.testing.assert_array_equal(grow_along_depth(mask, depth, region, tolerance_m=0.1, steps=20), mask)


def test_silhouette_keeps_a_finger_the_depth_sees_in_the_background_colours():
    # a 5 px finger from the hand, painted in the background's colours and measured by depth: too thin for
    # the 2-pixel certain core everywhere else, kept by the hands' 1-pixel core
    cap, hand = _hand_over_matching_background()
    finger = np.zeros((H, W), np.uint8)
    cv2.line(finger, (114, 70), (114, 80), 1, 5)
    finger = finger.astype(bool) & ~cap.body_index
    rng = np.random.default_rng(8)
    xx = np.mgrid[0:H, 0:W][1]
    bg = np.array([50.0, 110.0, 170.0]) + 25 * np.cos(xx / 9.0)[..., None] + rng.normal(0, 4, (H, W, 3))
    color = cap.color.copy()
    color[finger] = np.clip(np.rint(bg[finger]), 0, 255).astype(np.uint8)
    body = cap.body_index | finger
    cap = dataclasses.replace(cap, color=color, body_index=body, depth=np.where(body, 2000, 3500).astype(np.uint16))
    kept = extract_silhouette(cap, seed=1)
    assert kept.mask[finger].mean() > 0.95
    # without the hands' core (and without putting lost pieces back) the matte loses much of it
    lost = extract_silhouette(cap, params=SilhouetteParams(hand_floor_core_px=0, lost_part_px=10 ** 6), seed=1)
    assert lost.mask[finger].mean() < 0.8


def test_silhouette_rough_mask_rows_shift_like_its_columns():
    # the body index lands 3 px low and 2 px right of the colour image's person (a colour camera off along both
    # axes): the row shift is estimated like eq. 5.1's column shift, and the head and the feet meet the colour
    cap, alpha = _capture(shift=2)
    true = alpha >= 0.5
    body = np.zeros_like(true)
    body[3:, 2:] = true[:-3, :-2]
    cap = dataclasses.replace(cap, body_index=body, depth=np.where(body, 2000, 3500).astype(np.uint16))
    r = rough_mask(cap)
    assert r.row_shift_line[0] == pytest.approx(3.0, abs=0.75) and abs(r.row_shift_line[1]) < 0.02
    assert r.shift_left == pytest.approx(2.0, abs=0.75) and r.shift_right == pytest.approx(2.0, abs=0.75)
    rows, true_rows = np.nonzero(r.mask.any(axis=1))[0], np.nonzero(true.any(axis=1))[0]
    assert abs(rows[0] - true_rows[0]) <= 1 and abs(rows[-1] - true_rows[-1]) <= 1
    # without the row estimate the mask keeps its 3 px
    fixed = rough_mask(cap, max_row_shift=0.0)
    assert fixed.row_shift_line == (0.0, 0.0)
    assert np.nonzero(fixed.mask.any(axis=1))[0][-1] - true_rows[-1] >= 2
    # the silhouette's projected joints move with the mask
    s = extract_silhouette(cap, seed=1)
    assert s.contour[:, 1].max() == pytest.approx(true_rows[-1], abs=1.5)
