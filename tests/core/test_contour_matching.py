"""HMM contour matching (§3.4): Viterbi against brute force, one-to-one, identity."""
import itertools

import numpy as np
import pytest

from humanmodel_addon.core.contour_matching import (
    MatchingParams, anchor_targets_2d, log_emission, log_transition, match_path, one_to_one, viterbi)
from humanmodel_addon.core.errors import HumanModelError


def _brute_force(log_e, log_t, pin_ends):
    m, n = log_e.shape
    k = log_t.shape[2]
    best, best_seq = -np.inf, None
    for seq in itertools.product(range(n), repeat=m):
        if pin_ends and (seq[0] != 0 or seq[-1] != n - 1):
            continue
        steps = np.diff(seq)
        if np.any(steps < 0) or np.any(steps >= k):
            continue
        score = sum(log_e[t, s] for t, s in enumerate(seq))
        score += sum(log_t[t, seq[t], seq[t + 1] - seq[t]] for t in range(m - 1))
        if score > best:
            best, best_seq = score, seq
    return np.array(best_seq), best


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("pin_ends", [True, False])
def test_viterbi_equals_brute_force(seed, pin_ends):
    rng = np.random.default_rng(seed)
    m, n, k = 6, 4, 3
    log_e = rng.normal(size=(m, n))
    log_t = rng.normal(size=(m - 1, n, k))
    for s in range(k):
        log_t[:, n - s:, s] = -np.inf  # moves past the last anchor
    states, logp = viterbi(log_e, log_t, pin_ends=pin_ends)
    ref_states, ref_logp = _brute_force(log_e, log_t, pin_ends)
    assert logp == pytest.approx(ref_logp)
    np.testing.assert_array_equal(states, ref_states)


def _arc(n, radius=100.0, spread=np.pi / 2, centre=(300.0, 200.0)):
    t = np.linspace(0, spread, n)
    pts = np.stack([centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)], axis=1)
    normals = np.stack([np.cos(t), np.sin(t)], axis=1)
    return pts, normals


def test_identical_anchors_and_points_match_themselves():
    pts, nrm = _arc(40)
    match = match_path(pts, nrm, pts, np.hstack([nrm, np.zeros((40, 1))]), unit=80.0)
    np.testing.assert_array_equal(match.point_of_anchor, np.arange(40))
    np.testing.assert_allclose(anchor_targets_2d(pts, match), pts)


def test_one_to_one_leaves_no_anchor_with_two_points():
    pts, nrm = _arc(90)
    anchors, anrm = _arc(30, radius=95.0)
    match = match_path(pts, nrm, anchors, anrm, unit=80.0)
    kept = match.point_of_anchor[match.point_of_anchor >= 0]
    assert len(kept) == len(set(kept.tolist()))
    assert np.all(np.diff(match.states) >= 0), "the state sequence is monotone"
    assert match.states[0] == 0 and match.states[-1] == 29
    targets = anchor_targets_2d(pts, match)
    # every target lies on the participant's arc (radius 100)
    assert np.allclose(np.linalg.norm(targets - [300.0, 200.0], axis=1), 100.0, atol=0.2)


def test_one_to_one_keeps_highest_emission():
    states = np.array([0, 0, 1, 1, 1, 2])
    log_e = np.array([[-3, 0, 0], [-1, 0, 0], [0, -5, 0], [0, -2, 0], [0, -4, 0], [0, 0, -1.0]])
    np.testing.assert_array_equal(one_to_one(states, log_e), [1, 3, 5])


def test_emission_prefers_near_points_with_agreeing_normals():
    p = np.array([[0.0, 0.0]])
    n = np.array([[1.0, 0.0]])
    anchors = np.array([[5.0, 0.0], [5.0, 0.0], [60.0, 0.0]])
    normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    e = log_emission(p, n, anchors, normals, unit=50.0)[0]
    assert e[0] > e[1] and e[0] > e[2]


def test_transition_rewards_matching_spacing():
    anchors = np.array([[0.0, 0.0], [3.0, 0.0], [6.0, 0.0]])
    lt = log_transition(anchors, np.array([3.0]), MatchingParams(max_skip=2))
    assert lt[0, 0, 1] == pytest.approx(0.0)
    assert lt[0, 0, 1] > lt[0, 0, 0] and lt[0, 0, 1] > lt[0, 0, 2]
    assert lt[0, 2, 1] == -np.inf


def test_fewer_points_than_anchors_is_a_clear_error():
    pts, nrm = _arc(5)
    with pytest.raises(HumanModelError, match="at least as many"):
        match_path(pts, nrm, *_arc(8), unit=50.0)


def test_path_corner_ends_names_the_armpits_and_crotch():
    from humanmodel_addon.core.contour_matching import path_corner_ends
    from humanmodel_addon.core.segmentation import PATH_NAMES

    ends = {name: path_corner_ends(name) for name in PATH_NAMES}
    assert ends["neck_to_left_wrist"] == (False, False)
    assert ends["left_wrist_to_left_armpit"] == (False, True)
    assert ends["left_ankle_to_crotch"] == (False, True)
    assert ends["crotch_to_right_ankle"] == (True, False)
    assert ends["right_wrist_to_neck"] == (False, False)


def test_a_path_cut_short_at_an_end_part_leaves_the_extra_anchors_their_spacing():
    # the participant's path starts 5 anchors' worth further along (its head/foot cut fell further in):
    # pinned, the first anchors pile onto the first contour points; free, they keep their spacing
    pts, nrm = _arc(121)
    anchors, anrm = pts[::2], np.hstack([nrm[::2], np.zeros((61, 1))])
    cut, cut_n = pts[10:], nrm[10:]
    pinned = match_path(cut, cut_n, anchors, anrm, unit=3.0, params=MatchingParams(pin_part_ends=True),
                        corner_ends=(False, True))
    free = match_path(cut, cut_n, anchors, anrm, unit=3.0, corner_ends=(False, True))
    assert pinned.states[0] == 0
    assert free.states[0] > 0 and free.states[-1] == 60, "the part end is free, the corner end stays pinned"
    t_free = anchor_targets_2d(cut, free, anchors, outline=pts)
    t_pinned = anchor_targets_2d(cut, pinned)
    spacing = np.linalg.norm(anchors[1] - anchors[0])
    assert np.linalg.norm(np.diff(t_pinned, axis=0), axis=1).min() < 0.6 * spacing  # squeezed
    np.testing.assert_allclose(t_free, anchors, atol=0.3 * spacing)  # every anchor where it belongs, on the outline
