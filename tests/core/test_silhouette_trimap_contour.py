"""Trimap (§5.2.2.2) and post-process (§5.2.2.3).

Band width, holes and islands, the eq. 5.2 kernel, contour order and normals.
"""
import cv2
import numpy as np
import pytest

from humanmodel_addon.core import contour as ct
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.rough_mask import clean_person
from humanmodel_addon.core.trimap import BACKGROUND, FOREGROUND, UNKNOWN, boundary_samples, make_trimap


@pytest.mark.parametrize("w", [3, 7, 9])
def test_silhouette_trimap_band_width(w):
    mask = np.zeros((80, 100), bool)
    mask[20:60, 30:70] = True
    tri = make_trimap(mask, window=w)
    row = tri[40]
    # left edge pixel is column 30: unknown from 30 - w//2 to 30 + w//2, i.e. w pixels
    unknown_cols = np.nonzero(row == UNKNOWN)[0]
    left = unknown_cols[unknown_cols < 50]
    right = unknown_cols[unknown_cols >= 50]
    assert list(left) == list(range(30 - w // 2, 30 + w // 2 + 1))
    assert list(right) == list(range(69 - w // 2, 69 + w // 2 + 1))
    assert np.all(row[:30 - w // 2] == BACKGROUND) and row[50] == FOREGROUND
    col = tri[:, 50]
    assert np.count_nonzero(col == UNKNOWN) == 2 * w
    assert set(np.unique(tri)) == {BACKGROUND, UNKNOWN, FOREGROUND}


def test_silhouette_trimap_wider_band_outward_near_the_tips():
    mask = np.zeros((80, 100), bool)
    mask[20:60, 30:70] = True
    near_tip = np.zeros_like(mask)
    near_tip[30:50, 60:100] = True  # around the "hand" on the right
    tri = make_trimap(mask, window=7, wide=near_tip, wide_window=15)
    plain = make_trimap(mask, window=7)
    row = tri[40]
    assert list(np.nonzero(row[50:] == UNKNOWN)[0] + 50) == list(range(66, 77))  # 3 px in, 7 px out
    assert np.array_equal(tri[:, :50], plain[:, :50])  # elsewhere the dissertation's band
    assert np.array_equal(tri[mask], plain[mask])  # known foreground stays known
    with pytest.raises(HumanModelError, match="odd"):
        make_trimap(mask, window=7, wide=near_tip, wide_window=14)


def test_silhouette_trimap_rejects_even_window():
    with pytest.raises(HumanModelError, match="odd"):
        make_trimap(np.ones((5, 5), bool), window=6)


def test_silhouette_holes_and_islands_leave_no_unknown_deep_inside():
    mask = np.zeros((120, 120), bool)
    mask[20:100, 30:90] = True
    mask[58:61, 58:61] = False  # a depth-noise hole deep in the body
    mask[5:7, 5:7] = True  # an island far out in the background
    mask[40:44, 105:108] = True
    cleaned = clean_person(mask, second_person_fraction=0.2, max_hole_fraction=0.02)
    tri = make_trimap(cleaned, window=7)
    assert tri[59, 59] == FOREGROUND
    assert np.all(tri[0:15, 0:15] == BACKGROUND) and np.all(tri[35:50, 100:115] == BACKGROUND)
    # only the outline's band is unknown: the same trimap as the body without hole or islands
    plain = np.zeros_like(mask)
    plain[20:100, 30:90] = True
    np.testing.assert_array_equal(tri, make_trimap(plain, window=7))


def test_silhouette_large_hole_is_kept():
    mask = np.zeros((120, 120), bool)
    mask[20:100, 30:90] = True
    mask[40:80, 50:70] = False  # an arm on the hip: real background
    cleaned = clean_person(mask, second_person_fraction=0.2, max_hole_fraction=0.02)
    assert not cleaned[60, 60]


def test_silhouette_boundary_samples_touch_the_band():
    mask = np.zeros((60, 60), bool)
    mask[15:45, 15:45] = True
    tri = make_trimap(mask, window=5)
    fg, bg = boundary_samples(tri)
    unknown = tri == UNKNOWN
    near = cv2.dilate(unknown.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    assert np.all(near[fg]) and np.all(tri[fg] == FOREGROUND)
    assert np.all(near[bg]) and np.all(tri[bg] == BACKGROUND)
    assert fg.sum() == 4 * (30 - 2 * 3) - 4  # the square ring just inside the band
    with pytest.raises(HumanModelError, match="no unknown"):
        boundary_samples(np.full((10, 10), FOREGROUND, np.uint8))


def test_silhouette_smoothing_kernel_sums_to_one_and_matches_A():
    k = ct.smoothing_kernel()
    assert k.shape == (11, 11)
    assert k.sum() == pytest.approx(1.0)
    assert k[5, 5] == pytest.approx(0.0522, abs=5e-5)  # the dissertation's A
    np.testing.assert_allclose(k, k.T)
    np.testing.assert_allclose(k, k[::-1, ::-1])
    assert k[0, 0] == 0.0 and k[5, 0] > 0.0  # a disk of radius 5
    # eq. 5.2 ratio between two weights
    s = 1.7607
    assert k[5, 7] / k[5, 5] == pytest.approx(np.exp(-4 / (2 * s * s)))
    flat = np.full((30, 40), 0.3, np.float32)
    np.testing.assert_allclose(ct.smooth_alpha(flat), flat, atol=1e-6)


def _person_mask(h=200, w=200, raised_hand=False):
    m = np.zeros((h, w), np.uint8)
    cv2.circle(m, (100, 40), 15, 1, -1)  # head
    cv2.rectangle(m, (80, 55), (120, 130), 1, -1)  # torso
    cv2.line(m, (82, 60), (40, 110), 1, 9)  # arm on the image's left (person's right)
    if raised_hand:
        cv2.line(m, (118, 60), (150, 10), 1, 9)  # arm raised above the head
    else:
        cv2.line(m, (118, 60), (160, 110), 1, 9)  # arm on the image's right (person's left)
    cv2.line(m, (90, 130), (75, 185), 1, 11)
    cv2.line(m, (110, 130), (125, 185), 1, 11)
    return m.astype(bool)


@pytest.mark.parametrize("reverse", [False, True])
def test_silhouette_contour_starts_at_head_and_runs_down_persons_left_first(reverse):
    mask = _person_mask()
    pts = ct.outer_contour(mask)
    if reverse:
        pts = pts[::-1]
    pts = ct.order_contour(pts, head_xy=np.array([100.0, 40.0]), head_halfwidth=12.0)
    assert pts[0, 1] == pts[:, 1].min() and abs(pts[0, 0] - 100) <= 1
    assert ct.signed_area(pts) > 0
    steps = np.abs(np.diff(np.vstack([pts, pts[:1]]), axis=0)).max(axis=1)
    assert np.all(steps <= 1)  # 8-connected, closed
    i_right = int(np.argmax(pts[:, 0]))  # person's left wrist
    i_left = int(np.argmin(pts[:, 0]))  # person's right wrist
    i_bottom = int(np.argmax(pts[:, 1]))  # an ankle
    assert i_right < i_bottom < i_left


def test_silhouette_contour_head_joint_beats_raised_hand():
    mask = _person_mask(raised_hand=True)
    pts = ct.order_contour(ct.outer_contour(mask), head_xy=np.array([100.0, 40.0]), head_halfwidth=12.0)
    assert abs(pts[0, 0] - 100) <= 1 and pts[0, 1] == 25
    no_head = ct.order_contour(ct.outer_contour(mask))
    assert no_head[0, 1] == no_head[:, 1].min() and no_head[0, 0] > 130  # the hand is topmost


def test_silhouette_normals_point_outward():
    mask = np.zeros((100, 100), np.uint8)
    cv2.circle(mask, (50, 50), 30, 1, -1)
    pts = ct.order_contour(ct.outer_contour(mask.astype(bool)))
    n = ct.contour_normals(pts)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)
    radial = (pts - 50.0) / np.linalg.norm(pts - 50.0, axis=1, keepdims=True)
    assert np.all((n * radial).sum(axis=1) > 0.8)


def test_silhouette_threshold_is_127():
    a = np.array([[126.0, 127.0, 128.0]], np.float32) / 255.0
    np.testing.assert_array_equal(ct.threshold_alpha(a), [[False, False, True]])


def _distance_to(contour, xy):
    return float(np.min(np.linalg.norm(contour - np.asarray(xy, float), axis=1)))


def test_silhouette_thin_slit_and_thin_tip_survive_the_eq52_smoothing():
    from humanmodel_addon.core.silhouette import SilhouetteParams, contour_from_alpha

    alpha = np.zeros((90, 80), np.float32)
    alpha[15:75, 15:60] = 1.0
    alpha[15:40, 35:37] = 0.0  # a 2 px slit 25 px deep (the gap between an arm and the body)
    alpha[75:86, 25:27] = 1.0  # a 2 px tip 11 px long (a finger)
    plain = SilhouetteParams(thin_part_px=0)
    _, mask0, c0, _ = contour_from_alpha(alpha, params=plain)
    # eq. 5.2 alone closes the slit and shortens the tip
    assert _distance_to(c0, (35.5, 38)) > 5 and _distance_to(c0, (25.5, 85)) > 3
    _, mask, c, _ = contour_from_alpha(alpha)
    assert _distance_to(c, (35.5, 38)) < 1.5 and _distance_to(c, (25.5, 85)) < 1.5
    assert not mask[20:38, 35:37].any() and mask[76:85, 25:27].all()
    # one person still, and the rest of the outline is eq. 5.2's
    assert cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)[0] == 2
    away = np.ones(mask.shape, bool)
    away[10:45, 30:42] = False
    away[70:90, 20:32] = False
    np.testing.assert_array_equal(mask[away], mask0[away])


def test_silhouette_shallow_notches_keep_the_eq52_outline():
    from humanmodel_addon.core.silhouette import thin_parts_from_matte

    mask = np.zeros((40, 40), bool)
    mask[10:30, 10:30] = True
    fine = mask.astype(np.float32)
    fine[10:12, 20] = 0.0  # a notch 2 px deep
    fine[30:32, 15] = 1.0  # a bump 2 px out
    np.testing.assert_array_equal(thin_parts_from_matte(mask, fine, level=0.5, min_depth_px=3), mask)
    tips = np.zeros_like(mask)
    fine[30:36, 15] = 1.0  # a tip 6 px out: taken, but only where tips may grow
    assert thin_parts_from_matte(mask, fine, level=0.5, min_depth_px=3)[30:36, 15].all()
    np.testing.assert_array_equal(thin_parts_from_matte(mask, fine, level=0.5, min_depth_px=3, tips=tips), mask)
