"""Hand-drawn strokes (issue 23): the generator's properties and the corner finders on jittered shapes."""
import dataclasses

import numpy as np
import pytest

import hand_strokes as H


def test_hand_strokes_are_reproducible_and_well_formed():
    for kind in H.KINDS:
        a = H.make_hand_dataset(kind, count=8, seed=H.TUNING_SEEDS[0])
        b = H.make_hand_dataset(kind, count=8, seed=H.TUNING_SEEDS[0])
        for s, t in zip(a, b):
            np.testing.assert_array_equal(s.points, t.points)
            assert s.corners[0] == 0 and s.corners[-1] == len(s.points) - 1
            assert np.all(np.diff(s.corners) > 0)
            if s.times is not None:
                assert s.times.shape == (len(s.points),) and np.all(np.diff(s.times) >= 0)
            diag = np.linalg.norm(np.ptp(s.points, axis=0))
            assert 40 < diag < 560  # 50-500 px designed, plus jitter, hooks and overshoot


def test_hand_strokes_closed_shapes_have_their_corners():
    strokes = H.make_hand_dataset("closed", count=60, seed=H.TUNING_SEEDS[1])
    vertices = {"triangle": 3, "square": 4, "rectangle": 4, "diamond": 4, "circle": 0, "oval": 0}
    for s in strokes:
        inner = len(s.corners) - 2
        n = vertices[s.shape]
        # Started at a vertex: the start is an end, the other vertices are corners; started
        # mid-edge: every vertex is a corner.
        assert inner in ((n - 1, n) if n else (0,)), (s.shape, inner)
    # Some closures overshoot the start and some stop short of it.
    gaps = [np.linalg.norm(s.points[-1] - s.points[0]) / np.linalg.norm(np.ptp(s.points, axis=0))
            for s in strokes]
    assert max(gaps) > 0.01


def test_hand_strokes_mix_timestamps_integer_pixels_and_uneven_sampling():
    strokes = H.make_hand_dataset("polyline", count=40, seed=H.TUNING_SEEDS[2])
    timed = [s.times is not None for s in strokes]
    assert 0 < sum(timed) < len(strokes)
    integer = [np.all(s.points == np.round(s.points)) for s in strokes]
    assert 0 < sum(integer) < len(strokes)
    dt = np.concatenate([np.diff(s.times) for s in strokes if s.times is not None])
    assert dt.max() > 1.5 * np.median(dt)  # dropped samples and clock jitter


def test_hand_strokes_jitter_in_the_asked_range():
    # Straight lines drawn by each hand: the residual from the ideal line is 0.5-2 px RMS
    # (over the strokes: one short stroke sees only part of a tremor's beat).
    line = [np.column_stack([np.linspace(0, 1, 2000), np.zeros(2000)])]
    for model in (H.TUNING_HAND, H.EVALUATION_HAND):
        model = dataclasses.replace(model, integer_share=0.0, hook_rate=0.0)
        rng = np.random.default_rng(3)
        squares = []
        for _ in range(12):
            s = H.draw_hand_stroke(line, rng, model, size=400.0, rotation=0.0)
            squares.append(np.mean((s.points[:, 1] - 20.0) ** 2))
        rms = float(np.sqrt(np.mean(squares)))
        assert 0.5 < rms < 2.0, (model.name, rms)


def test_hand_strokes_keep_tuning_and_evaluation_apart():
    assert not set(H.TUNING_SEEDS) & set(H.EVALUATION_SEEDS)
    assert H.TUNING_HAND.spectrum != H.EVALUATION_HAND.spectrum
    with pytest.raises(ValueError, match="tuning seed"):
        H.make_hand_dataset("closed", count=2, seed=H.TUNING_SEEDS[0], model=H.EVALUATION_HAND)
    with pytest.raises(ValueError, match="evaluation seed"):
        H.make_hand_dataset("closed", count=2, seed=H.EVALUATION_SEEDS[0], model=H.TUNING_HAND)
    with pytest.raises(ValueError, match="neither"):
        H.make_hand_dataset("closed", count=2, seed=7)
    tune = H.make_hand_dataset("closed", count=3, seed=H.TUNING_SEEDS[0])
    ev = H.make_hand_dataset("closed", count=3, seed=H.EVALUATION_SEEDS[0])
    assert all(a.points.shape != b.points.shape or not np.allclose(a.points, b.points) for a, b in zip(tune, ev))


def test_jitter_contour_keeps_point_order_and_adds_the_asked_rms():
    th = np.linspace(0, 2 * np.pi, 800, endpoint=False)
    contour = np.column_stack([200 + 100 * np.cos(th), 200 + 150 * np.sin(th)])
    for model in (H.TUNING_HAND, H.EVALUATION_HAND):
        out = H.jitter_contour(contour, np.random.default_rng(1), model, rms_px=1.5)
        assert out.shape == contour.shape
        rms = float(np.sqrt(np.mean(np.sum((out - contour) ** 2, axis=1) / 2)))
        assert 0.9 < rms < 2.1


# --- the corner finders on jittered strokes -----------------------------------

from humanmodel_addon.core import corners as C  # noqa: E402
from humanmodel_addon.core.errors import HumanModelError  # noqa: E402
from humanmodel_addon.core.evaluation_corners import match_corners  # noqa: E402

SHAKY = dataclasses.replace(H.TUNING_HAND, jitter_px=(1.5, 1.5), hook_rate=0.0, integer_share=1.0)


def _square_from_mid_edge():
    from stroke_data import _line
    v = [(0.5, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0), (0.45, 0.0)]
    return [_line(a, b) for a, b in zip(v[:-1], v[1:])]


def _circle_with_gap():
    from stroke_data import _arc
    return [_arc((0.0, 0.0), 1.0, 0.0, 345.0)]


@pytest.mark.parametrize("seed", range(5))
def test_a_jittered_square_yields_its_four_corners(seed):
    s = H.draw_hand_stroke(_square_from_mid_edge(), np.random.default_rng(seed), SHAKY, size=250.0,
                           rotation=0.1)
    found = C.istraw(s.points, s.times)
    assert len(found) == 6  # the 4 corners and both ends
    assert match_corners(s.points, found, s.corners, arc=s.arc).correct


@pytest.mark.parametrize("seed", range(5))
def test_a_jittered_circle_yields_no_corner(seed):
    s = H.draw_hand_stroke(_circle_with_gap(), np.random.default_rng(seed), SHAKY, size=250.0, rotation=0.3)
    assert len(C.istraw(s.points, s.times)) == 2


def test_published_istraw_fails_where_the_noise_handling_holds():
    rng = np.random.default_rng(11)
    strokes = [H.draw_hand_stroke(_square_from_mid_edge(), rng, SHAKY, size=120.0, rotation=0.1) for _ in range(6)]
    ok = [match_corners(s.points, C.istraw(s.points, s.times), s.corners, arc=s.arc).correct for s in strokes]
    published = [match_corners(s.points, C.istraw(s.points, s.times, params=C.PUBLISHED_ISTRAW), s.corners,
                               arc=s.arc).correct for s in strokes]
    assert sum(ok) > sum(published)


def test_jitter_estimate_grows_with_the_jitter_and_is_small_on_a_clean_stroke():
    from stroke_data import _line
    line = [_line((0, 0), (1, 0)), _line((1, 0), (1, 1))]
    estimates = []
    for rms in (0.5, 1.0, 2.0):
        model = dataclasses.replace(SHAKY, jitter_px=(rms, rms), integer_share=0.0)
        s = H.draw_hand_stroke(line, np.random.default_rng(4), model, size=300.0, rotation=0.0)
        estimates.append(C.estimate_jitter(s.points, 300.0 / 40))
    assert estimates[0] < estimates[1] < estimates[2]
    clean = np.vstack([np.column_stack([np.linspace(0, 200, 400), np.zeros(400)]),
                       np.column_stack([np.full(400, 200.0), np.linspace(0.5, 200, 400)])])
    assert C.estimate_jitter(clean, 283 / 40) < 0.05


def test_smoothing_along_the_path_keeps_samples_and_straight_lines():
    rng = np.random.default_rng(2)
    x = np.sort(rng.uniform(0, 100, 300))
    pts = np.column_stack([x, 0.5 * x + rng.normal(0, 1.0, 300)])
    out = C.smooth_along_path(pts, 3.0)
    assert out.shape == pts.shape
    resid = lambda p: np.std(p[20:-20, 1] - 0.5 * p[20:-20, 0])  # noqa: E731
    assert resid(out) < 0.5 * resid(pts)
    np.testing.assert_array_equal(C.smooth_along_path(pts, 0.0), pts)


def test_smoothing_over_samples_keeps_ends_and_lines_and_removes_time_correlated_tremor():
    # A straight line drawn at a varying speed (dense samples where the pen is slow) stays the same line.
    t = np.linspace(0.0, 1.0, 400)
    x = 300.0 * (t - 0.15 * np.sin(2 * np.pi * t) / (2 * np.pi))  # slow at both ends
    line = np.column_stack([x, 0.5 * x])
    out = C.smooth_over_samples(line, 2.0)
    assert out.shape == line.shape
    np.testing.assert_allclose(out[:, 1], 0.5 * out[:, 0], atol=1e-9)
    np.testing.assert_allclose(out[[0, -1]], line[[0, -1]], atol=1e-9)
    np.testing.assert_array_equal(C.smooth_over_samples(line, 0.0), line)
    # Tremor of a period of 6 samples across the line is mostly removed, where the pen is slow or fast.
    wobble = line + np.column_stack([np.zeros(400), 1.5 * np.sin(2 * np.pi * np.arange(400) / 6.0)])
    resid = lambda p: np.std(p[20:-20, 1] - 0.5 * line[20:-20, 0])  # noqa: E731
    assert resid(C.smooth_over_samples(wobble, 2.0)) < 0.2 * resid(wobble)


def test_match_corners_along_a_given_arc():
    pts = np.column_stack([np.arange(10.0), np.zeros(10)])
    arc = np.arange(10.0) * 0.1  # the designed path is short: every point within 0.05 * 9 of its neighbours
    assert not match_corners(pts, [0, 5, 9], [0, 4, 9]).correct
    assert match_corners(pts, [0, 5, 9], [0, 4, 9], arc=arc).correct
    from humanmodel_addon.core.errors import HumanModelError
    with pytest.raises(HumanModelError, match="arc"):
        match_corners(pts, [0, 9], [0, 9], arc=arc[::-1])


def _evenly(points, n):
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.linspace(0, arc[-1], n)
    return np.column_stack([np.interp(s, arc, points[:, 0]), np.interp(s, arc, points[:, 1])])


def test_turn_profile_sees_a_corner_at_every_arm_and_no_turn_on_a_circle():
    corner = _evenly(np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]]), 81)  # the corner at index 40
    for arm in (3, 6, 12):
        for degree in (1, 2):
            turn = C.turn_profile(corner, arm, degree)
            assert abs(abs(turn[40]) - 90.0) < 1e-6 and np.all(np.isnan(turn[:arm]))
            assert np.nanmax(np.abs(np.delete(turn, range(40 - arm, 41 + arm)))) < 1e-6  # straight arms
    t = np.linspace(0, 2 * np.pi, 121)
    circle = np.column_stack([100 * np.cos(t), 100 * np.sin(t)])  # 3 degrees between points
    assert np.nanmax(np.abs(C.turn_profile(circle, 6, 2))) < 0.5  # a third-order remainder
    line_turn = np.nanmedian(np.abs(C.turn_profile(circle, 6, 1)))
    assert abs(line_turn - 6 * 3.0) < 1.0  # a line's arms turn by the bend between their middles


def test_corner_rule_and_its_candidates():
    rule = C.CornerRule(bias=-1.0, weights=(2.0, 0.0), mean=(0.0, 5.0), scale=(1.0, 2.0))
    assert rule.keeps(np.array([[1.0, 0.0], [0.2, 9.0]])).tolist() == [True, False]
    s = H.draw_hand_stroke(_square_from_mid_edge(), np.random.default_rng(3), SHAKY, size=250.0, rotation=0.1)
    found = C.rule_candidates(s.points, s.times)
    assert len(found) == 2  # both resamplings
    for raw, features in found:
        assert features.shape == (len(raw), len(C.RULE_FEATURES)) and np.all(np.isfinite(features))
        assert np.all((raw > 0) & (raw < len(s.points) - 1))
    with pytest.raises(HumanModelError, match="curve_test"):
        C.istraw(s.points, params=C.IStrawParams(curve_test="angles"))


def test_the_turn_rule_keeps_a_line_to_arc_corner_the_alpha_beta_test_deletes():
    """A P: the pen runs up a straight stem and turns 90 degrees into the bowl (issue 23's curve test)."""
    from stroke_data import CURVE_SHAPES

    rng = np.random.default_rng(5)
    strokes = [H.draw_hand_stroke(CURVE_SHAPES["P"](), rng, SHAKY, size=300.0) for _ in range(6)]
    turns = [match_corners(s.points, C.istraw(s.points, s.times), s.corners, arc=s.arc).correct for s in strokes]
    alpha_beta = [match_corners(s.points, C.istraw(s.points, s.times, params=C.IStrawParams(curve_test="alpha-beta")),
                                s.corners, arc=s.arc).correct for s in strokes]
    assert sum(turns) > sum(alpha_beta)


def test_the_rule_is_fitted_by_the_script(tmp_path):
    import fit_corner_rule

    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 2))
    y = (x[:, 0] - 0.5 * x[:, 1] > 0.2).astype(float)
    rule = fit_corner_rule.fit_logistic(x, y, penalty=1e-3)
    assert np.mean(rule.keeps(x) == (y > 0)) > 0.97
