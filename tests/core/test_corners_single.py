"""The adapted IStraw of §5.3.1.3: exactly one corner on a resampled contour path."""
import numpy as np
import pytest

from humanmodel_addon.core.corners import SingleCornerParams, find_single_corner
from humanmodel_addon.core.errors import HumanModelError


def resampled_path(vertices, step=3.0):
    """A path through vertices resampled every ``step`` px (§5.3.1.1); returns points, vertex indices."""
    pts, idx = [np.asarray(vertices[0], float)], [0]
    for a, b in zip(vertices[:-1], vertices[1:]):
        a, b = np.asarray(a, float), np.asarray(b, float)
        n = max(1, int(round(np.linalg.norm(b - a) / step)))
        pts.extend(a + np.linspace(0, 1, n + 1)[1:, None] * (b - a))
        idx.append(len(pts) - 1)
    return np.asarray(pts), idx


def test_corners_single_corner_of_noisy_l_with_folds():
    rng = np.random.default_rng(11)
    # An armpit-like L: down the arm, then along the side; a cloth fold (a small
    # bump) on each leg.
    pts, idx = resampled_path([(0, 0), (0, 150), (4, 156), (0, 162), (0, 240), (120, 240),
                               (126, 236), (132, 240), (260, 240)])
    pts = pts + rng.normal(0, 0.4, pts.shape)
    corner = idx[4]
    found = find_single_corner(pts)
    assert abs(found - corner) <= 1


@pytest.mark.parametrize("seed", range(5))
def test_corners_single_corner_random_folds(seed):
    rng = np.random.default_rng(seed)
    angle = rng.uniform(50, 85)  # armpits are sharper than 90° (§5.3.1.3)
    d = np.array([np.sin(np.radians(angle)), -np.cos(np.radians(angle))])  # interior angle
    apex = np.array([100.0, 300.0])
    start = apex + np.array([0.0, -300.0])
    end = apex + 300 * d
    arm, _ = resampled_path([tuple(start), tuple(apex)])
    side, _ = resampled_path([tuple(apex), tuple(end)])
    pts = np.vstack([arm, side[1:]])
    corner = len(arm) - 1
    # Folds: small smooth bumps on each leg, away from the corner.
    for centre in (rng.integers(20, corner - 25), corner + rng.integers(25, len(side) - 20)):
        k = np.arange(len(pts))
        bump = 4.0 * np.exp(-((k - centre) / 2.0) ** 2)
        normal = np.array([1.0, 0.0]) if centre < corner else np.array([-d[1], d[0]])
        pts = pts + bump[:, None] * normal
    pts = pts + rng.normal(0, 0.3, pts.shape)
    assert abs(find_single_corner(pts) - corner) <= 2


def test_corners_single_corner_no_candidate_raises():
    line, _ = resampled_path([(0, 0), (0, 300)])
    with pytest.raises(HumanModelError, match="no corner candidate"):
        find_single_corner(line)


def test_corners_single_corner_input_checks():
    with pytest.raises(HumanModelError, match="at least 7"):
        find_single_corner(np.zeros((5, 2)) + np.arange(5)[:, None])
    with pytest.raises(HumanModelError, match="finite"):
        find_single_corner([[0, 0], [1, np.inf]] * 5)
    with pytest.raises(HumanModelError, match="zero length"):
        find_single_corner(np.ones((20, 2)))


def test_corners_single_corner_threshold_sequence_is_monotone():
    # With a smaller step the fold still goes first: the answer is stable.
    pts, idx = resampled_path([(0, 0), (0, 150), (5, 156), (0, 162), (0, 240), (200, 240)])
    a = find_single_corner(pts)
    b = find_single_corner(pts, params=SingleCornerParams(threshold_step=0.001))
    assert abs(a - idx[4]) <= 1 and a == b
