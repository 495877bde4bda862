"""Corner finding (chapter 4): straws, collinear ratio, ShortStraw, IStraw and its special cases."""
import math

import numpy as np
import pytest

from humanmodel_addon.core import corners as C
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.evaluation_corners import corner_accuracy, match_corners


def dense_polyline(vertices, step=0.5):
    """Raw stroke through vertices, sampled every ~step; returns points and vertex indices."""
    pts, idx = [np.asarray(vertices[0], float)], [0]
    for a, b in zip(vertices[:-1], vertices[1:]):
        a, b = np.asarray(a, float), np.asarray(b, float)
        n = max(1, int(round(np.linalg.norm(b - a) / step)))
        t = np.linspace(0, 1, n + 1)[1:, None]
        pts.extend(a + t * (b - a))
        idx.append(len(pts) - 1)
    return np.asarray(pts), idx


def arc_points(radius, start_deg, end_deg, step=0.5, center=(0.0, 0.0)):
    n = int(abs(math.radians(end_deg - start_deg)) * radius / step) + 1
    th = np.radians(np.linspace(start_deg, end_deg, n))
    return np.column_stack([center[0] + radius * np.cos(th), center[1] + radius * np.sin(th)])


def assert_corners_match(points, found, truth):
    m = match_corners(points, found, truth)
    assert m.correct, f"found {list(found)} expected {list(truth)}: {m}"


# --- straws and eq. 4.2 ------------------------------------------------------

def test_corners_straws_interior_and_four_end_straws():
    pts = np.column_stack([np.arange(12.0), np.zeros(12)])  # straight, unit spacing
    s = C.compute_straws(pts, window=3, end_straws=True)
    assert s[0] == 0 and s[-1] == 0
    np.testing.assert_allclose(s[3:9], 6.0)  # eq. 4.1: |p_{i-3} p_{i+3}|
    # §4.3.1: |p0 p_{i+W}| * 2W/(W+i): on a line every rescaled straw is 2W intervals.
    np.testing.assert_allclose(s[[1, 2, 9, 10]], 6.0)
    bent = pts.copy()
    bent[6:, 1] = np.arange(6.0)  # a corner at index 5
    sb = C.compute_straws(bent, window=3, end_straws=True)
    assert sb[1] == pytest.approx(np.linalg.norm(bent[0] - bent[4]) * 6 / 4)
    assert sb[2] == pytest.approx(np.linalg.norm(bent[0] - bent[5]) * 6 / 5)
    assert sb[10] == pytest.approx(np.linalg.norm(bent[11] - bent[7]) * 6 / 4)
    assert sb[9] == pytest.approx(np.linalg.norm(bent[11] - bent[6]) * 6 / 5)
    plain = C.compute_straws(bent, window=3, end_straws=False)
    assert np.all(plain[[1, 2, 9, 10]] == 0)


def test_corners_straws_need_2w_plus_1_points():
    with pytest.raises(HumanModelError, match="2W\\+1"):
        C.compute_straws(np.zeros((6, 2)), window=3)


def test_corners_collinear_ratio_eq_4_2():
    pts = np.array([[0, 0], [3, 0], [3, 4]], float)
    assert C.collinear_ratio(pts, 0, 2) == pytest.approx(5 / 7)
    assert C.collinear_ratio(pts, 0, 1) == pytest.approx(1.0)
    quarter = arc_points(10, 0, 90, step=0.01)
    expected = (10 * math.sqrt(2)) / (10 * math.pi / 2)
    assert C.collinear_ratio(quarter, 0, len(quarter) - 1) == pytest.approx(expected, rel=1e-4)


def test_corners_resample_spacing_and_times():
    pts, _ = dense_polyline([(0, 0), (10, 0)], step=1.0)
    t = np.arange(len(pts), dtype=float)
    rs = C.resample(pts, 2.5, timestamps=t)
    np.testing.assert_allclose(rs.arc, [0, 2.5, 5, 7.5, 10])
    np.testing.assert_allclose(rs.points[:, 0], rs.arc)
    # §4.3.2: time = timestamp of the prior raw point minus that of the previous one's.
    np.testing.assert_allclose(rs.times, [0, 2, 3, 2, 3])
    half = C.resample(pts, 2.5, offset=-1.25)
    np.testing.assert_allclose(half.arc, [0, 1.25, 3.75, 6.25, 8.75])


# --- errors ------------------------------------------------------------------

@pytest.mark.parametrize("variant", [v.value for v in C.Variant])
def test_corners_errors_are_clear(variant):
    with pytest.raises(HumanModelError, match="finite"):
        C.find_corners([[0, 0], [np.nan, 1], [2, 2]], variant=variant)
    with pytest.raises(HumanModelError, match="zero length"):
        C.find_corners(np.ones((20, 2)), variant=variant)
    with pytest.raises(HumanModelError, match="shape"):
        C.find_corners(np.zeros((5, 3)), variant=variant)
    with pytest.raises(HumanModelError, match="at least 2"):
        C.find_corners([[0, 0]], variant=variant)
    # A scribble folded on itself: a long path in a tiny box still resamples fine,
    # but a path shorter than 2W+1 interspacings of its own box cannot exist; the
    # window check is reached through an extreme points_per_diagonal.
    with pytest.raises(HumanModelError, match="needs at least 7"):
        C.istraw([[0, 0], [1, 0]], params=C.IStrawParams(points_per_diagonal=3))


def test_corners_bad_timestamps_and_variant():
    pts, _ = dense_polyline([(0, 0), (50, 0), (50, 50)])
    with pytest.raises(HumanModelError, match="shape"):
        C.istraw(pts, np.arange(3.0))
    with pytest.raises(HumanModelError, match="non-decreasing"):
        C.istraw(pts, -np.arange(len(pts), dtype=float))
    with pytest.raises(HumanModelError, match="unknown corner finder"):
        C.find_corners(pts, variant="sezgin")


# --- behaviour ------------------------------------------------------------------

@pytest.mark.parametrize("variant", [v.value for v in C.Variant])
def test_corners_clean_square_four_corners_and_end_points(variant):
    pts, idx = dense_polyline([(0, 0), (100, 0), (100, 100), (0, 100), (0, 3)])
    found = C.find_corners(pts, variant=variant)
    assert found[0] == 0 and found[-1] == len(pts) - 1
    assert_corners_match(pts, found, idx)
    assert len(found) == 5  # start (a corner), 3 more corners, end 3 px from the start


@pytest.mark.parametrize("merge", ["union", "interleave"])
def test_corners_merge_readings_find_the_square(merge):
    pts, idx = dense_polyline([(0, 0), (100, 0), (100, 100), (0, 100)])
    assert_corners_match(pts, C.istraw(pts, params=C.IStrawParams(merge=merge)), idx)


def test_corners_circle_gives_only_end_points():
    rng = np.random.default_rng(3)
    pts = arc_points(100, 100, 440, step=1.0) + rng.normal(0, 0.2, (1, 2))
    found = C.istraw(pts)
    np.testing.assert_array_equal(found, [0, len(pts) - 1])
    # Without curve detection the circle is cut into pieces (Table 4.3's IStraw-C row).
    assert len(C.istraw(pts, params=C.IStrawParams(curve_detection=False))) > 2


def test_corners_hooked_line_loses_its_hook():
    hook = np.array([[-4.0, 3.0], [-2.0, 1.5]])
    line, _ = dense_polyline([(0, 0), (200, 0)])
    end_hook = np.array([[201.5, 2.0], [202.5, 4.5], [203.0, 7.0]])
    pts = np.vstack([hook, line, end_hook])
    np.testing.assert_array_equal(C.istraw(pts), [0, len(pts) - 1])


def test_corners_timing_adds_a_corner_geometry_misses():
    # A shallow 24° bend (collinear ratio cos 12° = 0.978): straws (0.95 x median)
    # and the additive pass (0.975) both miss it; the triplet passes would keep it.
    bend = (100 + 100 * math.cos(math.radians(24)), 100 * math.sin(math.radians(24)))
    pts, idx = dense_polyline([(0, 0), (100, 0), bend], step=1.0)
    times = np.arange(len(pts), dtype=float) * 0.01
    np.testing.assert_array_equal(C.istraw(pts, times), [0, len(pts) - 1])  # steady pen
    # The pen pauses at the bend (§4.3.2): the slow point becomes a corner.
    paused = times.copy()
    paused[idx[1] + 1:] += 0.5
    found = C.istraw(pts, paused)
    assert_corners_match(pts, found, idx)
    np.testing.assert_array_equal(C.istraw(pts), [0, len(pts) - 1])  # no timestamps


def test_corners_s_curve_has_no_interior_corner():
    top = arc_points(50, 90, -90, step=0.5)
    bottom = arc_points(50, 90, 270, step=0.5, center=(0, -100))[1:]
    pts = np.vstack([top, bottom])
    np.testing.assert_array_equal(C.istraw(pts), [0, len(pts) - 1])


def test_corners_loop_with_self_intersection_has_no_interior_corner():
    t = np.linspace(-math.pi, math.pi, 1500)
    pts = np.column_stack([t - 2.2 * np.sin(t), -2.2 * np.cos(t)]) * 40
    np.testing.assert_array_equal(C.istraw(pts), [0, len(pts) - 1])


def test_corners_self_intersection_test_detects_the_crossing():
    # C on the far side of a small loop: A and B lie beyond the crossing.
    t = np.linspace(-math.pi, math.pi, 81)
    pts = np.column_stack([t - 2.2 * np.sin(t), -2.2 * np.cos(t)]) * 40
    c = 40  # the loop's apex
    assert C._self_intersects(pts, c, 30, 30, 4, 4, 0.05)
    assert not C._self_intersects(pts, c, 4, 4, 1, 1, 0.05)


def test_corners_s_shape_rule_removes_the_inflection():
    top = arc_points(50, 90, -90, step=4.0)
    bottom = arc_points(50, 90, 270, step=4.0, center=(0, -100))[1:]
    pts = np.vstack([top, bottom])
    s = C._Stroke(pts, C.compute_straws(pts), None)
    c = len(top) - 1  # the inflection point
    assert C._on_curve(s, 0, c, len(pts) - 1, True, C.CurveParams())
    # A real corner with the same arms is kept.
    v, _ = dense_polyline([(0, 0), (80, 0), (80, 80)], step=4.0)
    sv = C._Stroke(v, C.compute_straws(v), None)
    assert not C._on_curve(sv, 0, 20, len(v) - 1, True, C.CurveParams())


def test_corners_arc_meets_line_keeps_the_junction():
    arc = arc_points(100, 180, 300, step=0.5)
    end = arc[-1]
    line, _ = dense_polyline([tuple(end), (end[0], end[1] + 160)])
    pts = np.vstack([arc, line[1:]])
    assert_corners_match(pts, C.istraw(pts), [0, len(arc) - 1, len(pts) - 1])


def test_corners_invariant_to_scale_and_rotation():
    pts, idx = dense_polyline([(0, 0), (60, 0), (60, 40), (120, 40)], step=0.4)
    base = C.istraw(pts)
    th = 0.7
    rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    np.testing.assert_array_equal(C.istraw(3.0 * pts @ rot.T + 17.0), base)


# --- metrics -------------------------------------------------------------------

def test_corners_metrics_match_one_to_one_within_tolerance():
    pts, idx = dense_polyline([(0, 0), (100, 0), (100, 100)], step=1.0)
    diag = math.hypot(100, 100)
    assert match_corners(pts, idx, idx).correct
    near = [0, idx[1] + int(0.04 * diag), idx[2]]
    assert match_corners(pts, near, idx).correct
    far = [0, idx[1] + int(0.06 * diag), idx[2]]
    m = match_corners(pts, far, idx)
    assert (m.false_positives, m.false_negatives) == (1, 1)
    double = [0, idx[1] - 1, idx[1] + 1, idx[2]]
    m2 = match_corners(pts, double, idx)
    assert (m2.matched, m2.false_positives, m2.false_negatives) == (3, 1, 0)
    acc = corner_accuracy([m, m2, match_corners(pts, idx, idx)])
    assert acc.true_corners == 9 and acc.false_strokes == 2
    assert acc.correct_corners_accuracy == pytest.approx(8 / 9)
    assert acc.all_or_nothing_accuracy == pytest.approx(1 / 3)
    with pytest.raises(HumanModelError):
        corner_accuracy([])


def test_corners_generated_strokes_are_consistent():
    import stroke_data

    for kind in ("polyline", "curve"):
        a = stroke_data.make_dataset(kind, count=12, seed=5)
        b = stroke_data.make_dataset(kind, count=12, seed=5)
        for s, t in zip(a, b):
            np.testing.assert_array_equal(s.points, t.points)
            assert s.corners[0] == 0 and s.corners[-1] == len(s.points) - 1
            assert np.all(np.diff(s.times) >= 0) and np.all(np.diff(s.corners) > 0)
