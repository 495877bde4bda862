"""Corner finding for pen strokes and contour paths: ShortStraw and IStraw (chapter 4).

ShortStraw (Wolin et al. 2008, reviewed in §4.2) resamples a stroke at a fixed
interspacing, takes the points whose *straw* (eq. 4.1) is a local minimum below
0.95 × the median straw as corners, then adds and removes corners with the
collinear ratio (eq. 4.2). IStraw (§4.3) adds: straws for the end points
(§4.3.1), timing (§4.3.2), a collinear threshold that depends on segment length
and speed (§4.3.3, §4.3.9), two triplet passes against consecutive false
corners (§4.3.4), corner adjustment (§4.3.5), sharp-noise avoidance (§4.3.6),
curve detection with the α/β angles (§4.3.7) and two resamplings half an
interspacing apart (§4.3.8).

Hand-drawn strokes (issue 23) carry jitter the published thresholds were not
made for; IStraw here estimates the stroke's jitter, smooths it away before
resampling, lowers its collinear thresholds by the stroke's own straightness
deficit and removes false corners most-collinear first; its curve test
(§4.3.7) becomes a linear rule over the candidate's *turn* (the angle between
the tangents fitted on either side of it) at three scales, the spread of that
turn along the same stroke, and the published α/β votes (:class:`CornerRule`,
weights fitted on the tuning strokes by ``scripts/fit_corner_rule.py``)
(``IStrawParams``; :data:`PUBLISHED_ISTRAW` switches all of it off).

:func:`find_corners` runs any of the four variants of Tables 4.1–4.4
(ShortStraw, IStraw-C, ShortStraw+C, IStraw); :func:`find_single_corner` is the
adapted IStraw of §5.3.1.3 that finds the one armpit or crotch corner on an
already resampled contour path.

Conventions: points are ``(x, y)`` in any unit (pixels for contours: OpenCV
convention, origin top-left, y down); every rule here uses ratios and angles,
so the result does not depend on the unit, scale or the direction of the y axis.
Indices returned are indices into the array the caller passed in.

Where the dissertation leaves a detail open, the choice made here is stated at
the place it is made (search for "Reading:").
"""
from __future__ import annotations

import dataclasses
import enum
import functools
import math

import numpy as np

from .errors import HumanModelError

__all__ = [
    "Variant",
    "ShortStrawParams",
    "CurveParams",
    "IStrawParams",
    "CornerRule",
    "TURN_RULE",
    "RULE_FEATURES",
    "PUBLISHED_ISTRAW",
    "SingleCornerParams",
    "Resampled",
    "resample",
    "smooth_along_path",
    "smooth_over_samples",
    "estimate_jitter",
    "compute_straws",
    "collinear_ratio",
    "shortstraw",
    "istraw",
    "turn_profile",
    "rule_candidates",
    "find_corners",
    "find_single_corner",
]


class Variant(str, enum.Enum):
    """The corner finders compared in Tables 4.1–4.4."""

    SHORTSTRAW = "shortstraw"
    ISTRAW_NO_CURVES = "istraw-c"
    SHORTSTRAW_CURVES = "shortstraw+c"
    ISTRAW = "istraw"


@dataclasses.dataclass(frozen=True)
class ShortStrawParams:
    """ShortStraw as published (technical-notes §1).

    Attributes
    ----------
    points_per_diagonal : float
        Interspacing S = bounding-box diagonal / this (40).
    window : int
        Straw half-window W (3), in resampled points.
    median_factor : float
        Straw threshold t = median(straws) × this (0.95).
    line_threshold : float
        IS-LINE threshold on the collinear ratio of eq. 4.2, both passes (0.95).
    """

    points_per_diagonal: float = 40.0
    window: int = 3
    median_factor: float = 0.95
    line_threshold: float = 0.95


@dataclasses.dataclass(frozen=True)
class CurveParams:
    """Curve detection of §4.3.7 with the thresholds of §4.3.9.

    Attributes
    ----------
    shift : int
        Index distance from the candidate to A and B for the far angle α (12).
    beta_divisor : float
        D and E sit at shift / this from the candidate for the near angle β (3).
    pass1_intercept, pass1_slope : float
        First pass: the candidate is on a curve if β ≥ 36 + 0.85 α (degrees).
    pass2_intercept, pass2_slope : float
        Second pass: on a curve if β ≥ 26.1 + 0.93 α (degrees).
    close_gap : int
        First pass only: a candidate nearer than this many indices to a
        neighbour corner is judged by the angle with its adjacent points
        only (3, "less than three").
    close_shift_fraction : float
        First pass only: a neighbour corner, or the stroke end standing in for
        one, at most ``shift × this`` indices away is also "too close to tell
        the difference between the angles α and β" (0.5). Reading: the
        dissertation's "less than three" never holds in IStraw, since sharp
        noise avoidance (§4.3.6) has already merged corners two or fewer
        indices apart (it can in ShortStraw+C, which has no §4.3.6); the
        special case's stated reason is what is kept.
        With an arm clipped to k ≤ shift/2 points, β's point on that side
        sits at k/3 ≤ 2 indices, where hand jitter rivals the bend, and α
        spans too little of the curve for the lines of §4.3.9, which were
        fitted with full 12-point arms: on a circle β ≈ 180 − (180 − α)/3
        for any shift, which meets the second-pass line only for α ≤ 157°
        (a turn of 46° or more between A and B). 0 gives the literal rule.
    close_angle_deg : float
        That angle above which a close candidate is false. Reading: the
        dissertation gives no value; the 135° of the S-shape test is reused.
    s_shape_angle_deg : float
        On an S-shaped stretch, the candidate is false if the angle with its
        adjacent points exceeds this (135°).
    s_shape_line_threshold : float
        CA and CB count as curves (first S-shape condition) when their
        collinear ratio is at most this. Reading: not given; IStraw's additive
        IS-LINE threshold 0.975 is reused.
    loop_shift : int
        Shift used in the second pass when A, B lie beyond a self-intersection (4).
    min_turn_sine : float
        Rotation directions are compared only when |sin| of both angles exceeds
        this, so nearly straight angles (sign set by jitter) never count as an
        S-shape or a loop. Reading: a numerical guard of ours (sin 3°).
    neighbour_band : float
        Noise handling (ours, issue 23), both passes: a candidate that the
        α/β line keeps is still on a curve when its β is no sharper than the
        β of the points around it (same near distance, between A and B) by
        more than this × their robust spread (1.4826 × MAD) — jitter makes a
        curve point's β sharp, but its neighbours' too. 0 (the published
        test) off; IStraw's default is 3, chosen on the tuning sets (4
        deletes true corners on the clean curves).
    neighbour_floor : float
        The band is at least this many degrees (5).
    """

    shift: int = 12
    beta_divisor: float = 3.0
    pass1_intercept: float = 36.0
    pass1_slope: float = 0.85
    pass2_intercept: float = 26.1
    pass2_slope: float = 0.93
    close_gap: int = 3
    close_shift_fraction: float = 0.5
    close_angle_deg: float = 135.0
    s_shape_angle_deg: float = 135.0
    s_shape_line_threshold: float = 0.975
    loop_shift: int = 4
    min_turn_sine: float = 0.0523
    neighbour_band: float = 0.0
    neighbour_floor: float = 5.0


@dataclasses.dataclass(frozen=True)
class IStrawParams:
    """IStraw (§4.3) with the dissertation's thresholds.

    Attributes
    ----------
    points_per_diagonal, window, median_factor
        Resampling, straw window and initial-corner threshold, kept from
        ShortStraw (§4.3.9): 40, 3, 0.95 × median.
    add_threshold : float
        IS-LINE threshold of the additive pass (0.975, §4.3.9).
    triplet_pass1_threshold : float
        First triplet pass (0.988, §4.3.4, §4.3.9).
    threshold_far_slow, threshold_far_fast, threshold_near_slow, threshold_near_fast : float
        Second triplet pass, per group of §4.3.9: (a) 0.9826, (b) 0.98,
        (c) 0.9813, (d) 0.9747. Reading: §4.3.3 describes the same rule as
        increments on the base 0.9747 (+0.0053 when far, +0.0066 when slow);
        those reproduce (b) and (c) exactly, but their sum for (a) would be
        0.9866, not the measured 0.9826. The per-group table is used.
    far_index_gap : int
        "Far": the first and third corner of the triplet are more than this
        many resampled points apart (10).
    slow_factor : float
        "Slow": the time of the corner or an adjacent point exceeds this ×
        mean time (2); also the timing rule of §4.3.2.
    sharp_noise_gap : int
        Two corners at most this many indices apart are one corner (2, §4.3.6).
    adjust_steps : int
        How far (in resampled points) corner adjustment may walk (§4.3.5).
    use_timing : bool
        Apply the timing rules when timestamps are given (§4.3.2).
    curve_detection : bool
        Run curve detection (False gives IStraw-C).
    two_resamplings : bool
        Resample twice, half an interspacing apart, and merge (§4.3.8).
    merge : {"union", "interleave"}
        How the two resamplings are merged. "union" (default): the whole
        corner finder runs on each resampling and the two corner sets are
        united, a corner seen in both kept once. "interleave": bottom-up on
        each, top-down once on the interleaved stroke at S/2; its index
        constants (shift, gaps) then count half-interspacings. On the
        benchmark strokes "union" scores higher (scripts/benchmarks/corners.py).
    curve : CurveParams
        Curve detection constants; IStraw's default adds the noise handling
        ``neighbour_band=3`` (see :class:`CurveParams`).
    best_first : bool
        Noise handling (ours, issue 23). Both triplet passes remove, one at a
        time, the corner whose neighbours are the most collinear above its
        threshold, instead of sweeping from the start. On a jittered stroke
        false corners crowd the real ones; a sweep can meet a real corner
        first, with a false one a few points away on each side, and delete
        it (a short asymmetric span over a corner is nearly straight). False
        sets the published sweep.
    noise_allowance : float
        Noise handling (ours): every collinear threshold (additive pass, both
        triplet passes) is lowered by this × the stroke's straightness
        deficit, the median over the resampled stroke of 1 − chord/path
        across 2W intervals. A clean stroke's deficit is ≈ 0 (its straight
        runs are straight and the median ignores the corners), so the
        published thresholds hold there; jitter shortens every chord against
        its path, and a straight jittered edge then still passes as a line.
        0 gives the published thresholds; 6 was chosen on the tuning sets of
        scripts/benchmarks/corners.py with the lower-quartile deficit and
        the turn rule (4 with the median and the α/β test).
    deficit_quantile : float
        Which quantile of the 2W-interval deficits is the stroke's (0.25,
        chosen on the tuning sets; 0.5, the median, measured in the
        ablation): on a staircase every window holds a corner, and the median
        deficit read the corners as jitter and let the whole stair pass as a
        line.
    curve_test : {"turns", "alpha-beta"}
        "turns" (ours, default): the curve test is :data:`TURN_RULE`, a
        linear rule over the candidate's features (:data:`RULE_FEATURES`),
        each candidate judged once with the neighbours the triplet passes
        left it. "alpha-beta": §4.3.7's α/β tests, in turn, as published
        (with ``curve.neighbour_band``).
    rule : CornerRule
        The rule of ``curve_test="turns"``.
    smooth_jitter : float
        Noise handling (ours): before resampling, the raw stroke is smoothed
        along its path (:func:`smooth_along_path`) with σ = this ×
        :func:`estimate_jitter` at the interspacing S. A clean stroke's
        estimate is a fraction of a pixel and the smoothing with it; 0 off;
        8 was chosen on the tuning sets (10 rounds the clean polylines'
        short steps).
    smooth_spacing : float
        Alternative measured in the ablation, off by default: smoothing with a
        fixed σ = this × S (the "light smoothing" tried in issue 23). It
        rounds the corners of clean strokes as much as of jittered ones.
    noise_spacing : float
        Alternative measured in the ablation, off by default: a noise-aware
        interspacing S = max(diagonal / points_per_diagonal, jitter / this).
    sample_sigma : float
        Noise handling (ours): before everything else, the raw stroke is
        smoothed over its *sample index* (:func:`smooth_over_samples`) with
        this σ in samples. A hand's tremor and a digitiser's jitter are
        correlated in time, that is over samples, not over path length: where
        the pen slows down (near the ends and at corners) the same tremor
        packs into a short stretch of path and draws tight wiggles that
        path-length smoothing at one σ cannot remove without rounding the
        fast stretches. Over samples, the smoothing reaches little path where
        the pen is slow (at a corner) and more where it is fast (along a
        straight edge). 0 off; 2 was chosen on the tuning sets (σ 1.5–5
        with the rule refitted for each; 2 is also best on a validation
        set drawn with tremor hands outside the evaluation hand's band,
        2.5–5.5 Hz and 13–22 Hz, on tuning seeds).
    """

    points_per_diagonal: float = 40.0
    window: int = 3
    median_factor: float = 0.95
    add_threshold: float = 0.975
    triplet_pass1_threshold: float = 0.988
    threshold_far_slow: float = 0.9826
    threshold_far_fast: float = 0.98
    threshold_near_slow: float = 0.9813
    threshold_near_fast: float = 0.9747
    far_index_gap: int = 10
    slow_factor: float = 2.0
    sharp_noise_gap: int = 2
    adjust_steps: int = 2
    use_timing: bool = True
    curve_detection: bool = True
    two_resamplings: bool = True
    merge: str = "union"
    curve: CurveParams = CurveParams(neighbour_band=3.0)
    best_first: bool = True
    noise_allowance: float = 6.0
    deficit_quantile: float = 0.25
    curve_test: str = "turns"
    rule: "CornerRule" = None
    smooth_jitter: float = 8.0
    smooth_spacing: float = 0.0
    noise_spacing: float = 0.0
    sample_sigma: float = 2.0


#: IStraw exactly as published (§4.3, §4.3.9): none of the noise handling of issue 23.
PUBLISHED_ISTRAW = IStrawParams(best_first=False, noise_allowance=0.0, smooth_jitter=0.0, curve=CurveParams(),
                                curve_test="alpha-beta", sample_sigma=0.0)


@dataclasses.dataclass(frozen=True)
class SingleCornerParams:
    """The adapted IStraw of §5.3.1.3 (one armpit or crotch corner per path).

    Attributes
    ----------
    window : int
        Straw half-window W (3).
    median_factor : float
        Initial corners: straw below this × median straw (0.95).
    start_threshold : float
        First triplet collinear threshold (0.975).
    threshold_step : float
        Decrease of the threshold after each pass. Reading: the dissertation
        says only that it decreases; 0.005 per pass.
    adjust_steps : int
        How far corner adjustment may walk (§4.3.5).
    """

    window: int = 3
    median_factor: float = 0.95
    start_threshold: float = 0.975
    threshold_step: float = 0.005
    adjust_steps: int = 2


# ---------------------------------------------------------------------------
# Validation and resampling
# ---------------------------------------------------------------------------

def _validate_points(points, name: str = "points") -> np.ndarray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise HumanModelError(f"{name} must have shape (N, 2) of (x, y); got shape {arr.shape}")
    if arr.shape[0] < 2:
        raise HumanModelError(f"{name} needs at least 2 points to form a stroke; got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(arr), axis=1))[0])
        raise HumanModelError(f"{name} must be finite; point {bad} is {arr[bad].tolist()}")
    return arr


def _validate_times(timestamps, n: int) -> np.ndarray | None:
    if timestamps is None:
        return None
    t = np.asarray(timestamps, dtype=np.float64)
    if t.shape != (n,):
        raise HumanModelError(f"timestamps must have shape ({n},) to match the points; got {t.shape}")
    if not np.all(np.isfinite(t)):
        raise HumanModelError("timestamps must be finite (no NaN or inf)")
    if np.any(np.diff(t) < 0):
        raise HumanModelError("timestamps must be non-decreasing along the stroke")
    return t


@dataclasses.dataclass(frozen=True)
class Resampled:
    """A stroke resampled at a fixed interspacing along its path.

    Attributes
    ----------
    points : (N, 2) float64
        Resampled points, same unit as the input.
    arc : (N,) float64
        Path distance of each resampled point from the first raw point.
    prior : (N,) int64
        Index of the raw point just before (or at) each resampled point.
    times : (N,) float64 or None
        §4.3.2 time of each resampled point: timestamp of its prior raw point
        minus that of the previous resampled point's prior raw point
        (``times[0] = 0``). None without timestamps.
    spacing : float
        The interspacing S.
    """

    points: np.ndarray
    arc: np.ndarray
    prior: np.ndarray
    times: np.ndarray | None
    spacing: float


def resample(points, spacing: float, *, offset: float = 0.0, timestamps=None) -> Resampled:
    """Resample a stroke every ``spacing`` along its path (ShortStraw's resampler).

    Inserting each new point into the path and restarting the distance count
    there, as the published pseudo-code does, places the points at path
    distances 0, S, 2S, ... from the start; that is computed directly here.
    Like ShortStraw, the last raw point is not appended.

    Parameters
    ----------
    points : (M, 2) array_like of float
        Raw stroke, (x, y).
    spacing : float
        Interspacing S > 0, same unit as ``points``.
    offset : float, keyword-only
        Path distance of the second resampled point minus S; ``-S/2`` gives the
        second resampling of §4.3.8 (points at 0, S/2, 3S/2, ...). The first
        raw point is always the first resampled point.
    timestamps : (M,) array_like of float, optional
        Raw timestamps (any unit), non-decreasing.

    Returns
    -------
    Resampled
    """
    raw = _validate_points(points)
    times = _validate_times(timestamps, raw.shape[0])
    if not spacing > 0:
        raise HumanModelError(f"resampling spacing must be > 0; got {spacing}")
    seg = np.linalg.norm(np.diff(raw, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    length = cum[-1]
    first = spacing + offset
    if first <= 0:
        raise HumanModelError(f"offset {offset} must be greater than -spacing ({-spacing})")
    count = int(math.floor((length - first) / spacing + 1e-9)) + 1 if length >= first else 0
    arc = np.concatenate([[0.0], first + spacing * np.arange(count)])
    # Segment holding each position: the last raw point at or before it, so a
    # run of duplicate raw points (a pen pause) is attributed to its last sample.
    prior = np.clip(np.searchsorted(cum, arc, side="right") - 1, 0, raw.shape[0] - 2)
    # Skip zero-length segments forward: a position on a pause belongs to the
    # segment that leaves it.
    seglen = seg[prior]
    frac = np.divide(arc - cum[prior], seglen, out=np.zeros_like(arc), where=seglen > 0)
    frac = np.clip(frac, 0.0, 1.0)
    pts = raw[prior] + frac[:, None] * (raw[prior + 1] - raw[prior])
    pts[0] = raw[0]
    rtimes = None
    if times is not None:
        # The raw point just before (or at) each resampled point, end included.
        before = np.clip(np.searchsorted(cum, arc, side="right") - 1, 0, raw.shape[0] - 1)
        rtimes = np.zeros(arc.shape[0])
        rtimes[1:] = times[before[1:]] - times[before[:-1]]
    return Resampled(points=pts, arc=arc, prior=prior.astype(np.int64), times=rtimes, spacing=float(spacing))


def _interspacing(raw: np.ndarray, per_diagonal: float) -> float:
    diag = float(np.linalg.norm(raw.max(axis=0) - raw.min(axis=0)))
    if diag <= 0:
        raise HumanModelError("the stroke has zero length: all its points coincide; expected a drawn stroke")
    return diag / per_diagonal


def smooth_along_path(points, sigma: float) -> np.ndarray:
    """Gaussian smoothing of a stroke along its path length, keeping its samples.

    Each point becomes the average of the stroke's points weighted by a
    Gaussian of their path distance from it and by the length of path each
    point stands for (half its two segments), so a cluster of samples where
    the pen slowed down counts as much as the path it covers, not as many
    points. Beyond each end the stroke is continued by its point reflection
    through the end point, so the ends stay where they are and a straight
    run stays straight (and evenly spaced) up to its end.

    Parameters
    ----------
    points : (M, 2) array_like of float
        Raw stroke, (x, y), M ≥ 2.
    sigma : float
        Standard deviation of the Gaussian, same unit as ``points``; ≤ 0
        returns the points unchanged.

    Returns
    -------
    (M, 2) float64
        Smoothed points, one per input point (indices and timestamps still apply).
    """
    pts = np.asarray(points, dtype=np.float64)
    if not sigma > 0 or pts.shape[0] < 3:
        return pts.copy()
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    share = np.concatenate([[0.0], seg]) * 0.5 + np.concatenate([seg, [0.0]]) * 0.5
    share = np.maximum(share, 1e-9 * (arc[-1] + 1.0))  # a run of repeated points still counts
    # Point reflections through both ends (p_-k = 2 p_0 - p_k), with their path positions and shares.
    m = pts.shape[0]
    ext = np.vstack([2 * pts[0] - pts[:0:-1], pts, 2 * pts[-1] - pts[-2::-1]])
    ext_arc = np.concatenate([-arc[:0:-1], arc, 2 * arc[-1] - arc[-2::-1]])
    ext_share = np.concatenate([share[:0:-1], share, share[-2::-1]])
    out = np.empty_like(pts)
    reach = 3.0 * sigma
    lo = np.searchsorted(ext_arc, arc - reach, side="left")
    hi = np.searchsorted(ext_arc, arc + reach, side="right")
    for i in range(m):
        a, b = lo[i], hi[i]
        w = ext_share[a:b] * np.exp(-0.5 * ((ext_arc[a:b] - arc[i]) / sigma) ** 2)
        out[i] = w @ ext[a:b] / w.sum()
    return out


def smooth_over_samples(points, sigma: float) -> np.ndarray:
    """Gaussian smoothing of a stroke over its sample index, keeping its samples.

    Each point becomes the Gaussian-weighted mean of its neighbours in drawing
    order (σ in samples), whatever their spacing; beyond each end the stroke
    is continued by its point reflection through the end point, so the ends
    stay where they are and a straight run stays straight up to its end.

    Parameters
    ----------
    points : (M, 2) array_like of float
        Raw stroke, (x, y), M ≥ 2, in drawing order.
    sigma : float
        Standard deviation in samples; ≤ 0 returns the points unchanged.

    Returns
    -------
    (M, 2) float64
        Smoothed points, one per input point.
    """
    pts = np.asarray(points, dtype=np.float64)
    m = pts.shape[0]
    if not sigma > 0 or m < 3:
        return pts.copy()
    half = int(math.ceil(4.0 * sigma))
    k = np.arange(-half, half + 1, dtype=np.float64)
    w = np.exp(-0.5 * (k / sigma) ** 2)
    w /= w.sum()
    idx = np.arange(-half, m + half)
    inside = np.clip(idx, 0, m - 1)
    # Reflection through the end points: p_-k = 2 p_0 - p_k (repeated beyond a short stroke's far end).
    ext = pts[inside].copy()
    lo, hi = idx < 0, idx > m - 1
    ext[lo] = 2 * pts[0] - pts[np.minimum(-idx[lo], m - 1)]
    ext[hi] = 2 * pts[-1] - pts[np.maximum(2 * (m - 1) - idx[hi], 0)]
    return np.column_stack([np.convolve(ext[:, j], w, mode="valid") for j in range(2)])


#: Quantile of the squared residuals used by :func:`estimate_jitter`: the lower quartile, so a
#: stroke with many corners (a staircase) does not read its rounded corners as jitter.
_JITTER_QUANTILE = 0.25


def estimate_jitter(points, scale: float, *, keep: slice = slice(None)) -> float:
    """Robust RMS (per axis) of a stroke's jitter: what smoothing at ``scale`` removes.

    The residual of each point from :func:`smooth_along_path` with ``sigma =
    scale`` is the jitter faster than the scale plus the rounding of corners
    and curves; the lower quartile of its squared length (over all points)
    ignores the corner points. For Gaussian jitter of per-axis standard
    deviation σ the squared residual is σ²χ²₂, whose quantile q is
    −2 ln(1 − q) σ².

    Parameters
    ----------
    points : (M, 2) array_like of float
        Raw stroke.
    scale : float
        Smoothing scale, same unit as ``points`` (> 0).
    keep : slice, keyword-only
        The points whose residuals count (a closed contour passed with
        padding from its other end counts its own points only).

    Returns
    -------
    float
        Estimated per-axis jitter RMS, same unit as ``points`` (≥ 0).
    """
    pts = np.asarray(points, dtype=np.float64)
    residual = (pts - smooth_along_path(pts, scale))[keep]
    q = np.quantile(np.sum(residual ** 2, axis=1), _JITTER_QUANTILE)
    return float(math.sqrt(q / (-2 * math.log(1 - _JITTER_QUANTILE))))



# ---------------------------------------------------------------------------
# Straws, collinear ratio, angles
# ---------------------------------------------------------------------------

def compute_straws(points, *, window: int = 3, end_straws: bool = True) -> np.ndarray:
    """Straw lengths of a resampled stroke (eq. 4.1, end straws of §4.3.1).

    Parameters
    ----------
    points : (N, 2) array_like of float
        Resampled points, N ≥ 2W + 1.
    window : int, keyword-only
        Half-window W.
    end_straws : bool, keyword-only
        Fill straws 1..W-1 and N-W..N-2 with the rescaled end straws of
        §4.3.1, ``|p_0 p_{i+W}| × 2W/(W+i)``; otherwise (ShortStraw) they stay 0.

    Returns
    -------
    (N,) float64
        Straws; ``straws[0]`` and ``straws[N-1]`` are 0 (the end points are
        always corners).
    """
    pts = np.asarray(points, dtype=np.float64)
    n = pts.shape[0]
    w = int(window)
    if w < 1:
        raise HumanModelError(f"straw window must be >= 1; got {window}")
    if n < 2 * w + 1:
        raise HumanModelError(
            f"a stroke needs at least 2W+1 = {2 * w + 1} resampled points for straws of window {w}; got {n}")
    straws = np.zeros(n)
    straws[w:n - w] = np.linalg.norm(pts[2 * w:] - pts[:n - 2 * w], axis=1)  # eq. 4.1
    if end_straws:
        for i in range(1, w):
            scale = 2 * w / (w + i)  # §4.3.1: W+i intervals rescaled to 2W
            straws[i] = np.linalg.norm(pts[0] - pts[i + w]) * scale
            straws[n - 1 - i] = np.linalg.norm(pts[n - 1] - pts[n - 1 - i - w]) * scale
    return straws


def collinear_ratio(points, a: int, b: int, *, cumulative=None) -> float:
    """Chord over path length between points ``a`` < ``b`` (eq. 4.2).

    Parameters
    ----------
    points : (N, 2) array_like of float
        Polyline.
    a, b : int
        Indices with ``a < b``.
    cumulative : (N,) array_like of float, keyword-only, optional
        Precomputed cumulative path length of ``points`` (speed only).

    Returns
    -------
    float
        r in [0, 1]; 1 for a straight run (and for a zero-length run).
    """
    pts = np.asarray(points, dtype=np.float64)
    if cumulative is None:
        path = float(np.sum(np.linalg.norm(np.diff(pts[a:b + 1], axis=0), axis=1)))
    else:
        path = float(cumulative[b] - cumulative[a])
    if path <= 0:
        return 1.0
    chord = float(np.hypot(*(pts[b] - pts[a])))
    return min(1.0, chord / path)


def _angle(pts: np.ndarray, i: int, j: int, k: int) -> float:
    """Angle at vertex pts[j] between pts[i] and pts[k], degrees (180 if degenerate)."""
    u = pts[i] - pts[j]
    v = pts[k] - pts[j]
    nu = math.hypot(u[0], u[1])
    nv = math.hypot(v[0], v[1])
    if nu == 0 or nv == 0:
        return 180.0
    c = (u[0] * v[0] + u[1] * v[1]) / (nu * nv)
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def _turn(pts: np.ndarray, vertex: int, i: int, k: int) -> float:
    """Sine of the signed rotation from vector vertex→i to vertex→k."""
    u = pts[i] - pts[vertex]
    v = pts[k] - pts[vertex]
    nu = math.hypot(u[0], u[1])
    nv = math.hypot(v[0], v[1])
    if nu == 0 or nv == 0:
        return 0.0
    return (u[0] * v[1] - u[1] * v[0]) / (nu * nv)


class _Stroke:
    """A resampled stroke with its straws and cumulative length (internal)."""

    def __init__(self, pts: np.ndarray, straws: np.ndarray, times: np.ndarray | None):
        self.pts = pts
        self.straws = straws
        self.n = pts.shape[0]
        self.cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        self.times = times
        self.mean_time = float(np.mean(times[1:])) if times is not None and self.n > 1 else 0.0

    def ratio(self, a: int, b: int) -> float:
        return collinear_ratio(self.pts, a, b, cumulative=self.cum)

    def is_line(self, a: int, b: int, threshold: float) -> bool:
        return self.ratio(a, b) > threshold

    def straightness_deficit(self, w: int, quantile: float = 0.5) -> float:
        """A quantile over the stroke of 1 - chord/path across 2W resampled intervals (the median by default)."""
        if self.n < 2 * w + 1:
            return 0.0
        path = self.cum[2 * w:] - self.cum[:self.n - 2 * w]
        chord = np.linalg.norm(self.pts[2 * w:] - self.pts[:self.n - 2 * w], axis=1)
        ok = path > 0
        if not np.any(ok):
            return 0.0
        return float(np.quantile(1.0 - chord[ok] / path[ok], quantile))

    def slow(self, i: int, factor: float) -> bool:
        if self.times is None or self.mean_time <= 0:
            return False
        lo, hi = max(0, i - 1), min(self.n - 1, i + 1)
        return bool(np.any(self.times[lo:hi + 1] > factor * self.mean_time))


# ---------------------------------------------------------------------------
# Shared steps
# ---------------------------------------------------------------------------

def _initial_corners(s: _Stroke, first: int, last: int, median_factor: float) -> list[int]:
    """Bottom-up: local straw minima below median × factor, plus both end points."""
    inner = s.straws[first:last + 1]
    threshold = float(np.median(inner)) * median_factor
    corners = [0]
    i = first
    while i <= last:
        if s.straws[i] < threshold:
            best = i
            while i <= last and s.straws[i] < threshold:
                if s.straws[i] < s.straws[best]:
                    best = i
                i += 1
            corners.append(best)
        else:
            i += 1
    corners.append(s.n - 1)
    return corners


def _halfway_corner(s: _Stroke, a: int, b: int) -> int | None:
    quarter = (b - a) // 4
    lo, hi = a + quarter, b - quarter
    lo, hi = max(lo, a + 1), min(hi, b)  # guard: strictly between a and b
    if lo >= hi:
        return None
    return lo + int(np.argmin(s.straws[lo:hi]))


def _additive_pass(s: _Stroke, corners: list[int], threshold: float) -> list[int]:
    """Insert the halfway corner into every non-line segment until all are lines."""
    changed = True
    while changed:
        changed = False
        out = [corners[0]]
        for a, b in zip(corners[:-1], corners[1:]):
            if not s.is_line(a, b, threshold):
                c = _halfway_corner(s, a, b)
                if c is not None:
                    out.append(c)
                    changed = True
            out.append(b)
        corners = out
    return corners


def _triplet_pass(s: _Stroke, corners: list[int], threshold_of) -> list[int]:
    """Remove corner i when corners i-1 and i+1 pass the collinear test."""
    corners = list(corners)
    i = 1
    while i < len(corners) - 1:
        if s.is_line(corners[i - 1], corners[i + 1], threshold_of(corners, i)):
            del corners[i]
        else:
            i += 1
    return corners


def _triplet_pass_best_first(s: _Stroke, corners: list[int], threshold_of) -> list[int]:
    """Remove, one at a time, the corner whose neighbours are the most collinear above their threshold."""
    corners = list(corners)
    while len(corners) > 2:
        margins = [s.ratio(corners[i - 1], corners[i + 1]) - threshold_of(corners, i)
                   for i in range(1, len(corners) - 1)]
        k = int(np.argmax(margins))
        if margins[k] <= 0:
            break
        del corners[k + 1]
    return corners


def _adjust_corners(s: _Stroke, corners: list[int], steps: int) -> list[int]:
    """§4.3.5: move each corner to the neighbour with the smallest local angle."""
    out = list(corners)
    for k in range(1, len(out) - 1):
        c = out[k]
        for _ in range(max(0, steps)):
            left_ok = c - 2 >= out[k - 1] and c - 2 >= 0
            right_ok = c + 2 <= out[k + 1] and c + 2 <= s.n - 1
            here = _angle(s.pts, c - 1, c, c + 1)
            before = _angle(s.pts, c - 2, c - 1, c) if left_ok else math.inf
            after = _angle(s.pts, c, c + 1, c + 2) if right_ok else math.inf
            if before < here and before <= after:
                c -= 1
            elif after < here:
                c += 1
            else:
                break
        out[k] = c
    return _dedupe(out)


def _dedupe(corners: list[int]) -> list[int]:
    out: list[int] = []
    for c in sorted(corners):
        if not out or c != out[-1]:
            out.append(c)
    return out


def _sharp_noise(s: _Stroke, corners: list[int], gap: int) -> list[int]:
    """§4.3.6: corners at most ``gap`` apart are one corner.

    Near an end point the end point stays (a hook). Reading: the hook's few
    resampled points are then left out of all later tests by moving the
    stroke's end corner to the hook's corner; the returned end indices are
    still mapped to the raw stroke's first and last point.
    """
    corners = _dedupe(corners)
    # Hooks at the start and the end.
    while len(corners) > 2 and corners[1] - corners[0] <= gap:
        del corners[0]
    while len(corners) > 2 and corners[-1] - corners[-2] <= gap:
        del corners[-1]
    # Sharp angles split in two by resampling: keep the smaller straw.
    i = 1
    while i < len(corners) - 2:
        if corners[i + 1] - corners[i] <= gap:
            drop = i if s.straws[corners[i]] > s.straws[corners[i + 1]] else i + 1
            del corners[drop]
        else:
            i += 1
    return corners


def _timing_corners(s: _Stroke, corners: list[int], factor: float) -> list[int]:
    """§4.3.2: add the slowest point between adjacent corners if slower than factor × mean."""
    if s.times is None or s.mean_time <= 0:
        return corners
    out = [corners[0]]
    for a, b in zip(corners[:-1], corners[1:]):
        if b - a > 1:
            j = a + 1 + int(np.argmax(s.times[a + 1:b]))
            if s.times[j] > factor * s.mean_time:
                out.append(j)
        out.append(b)
    return out


# ---------------------------------------------------------------------------
# Curve detection (§4.3.7)
# ---------------------------------------------------------------------------

def _alpha_beta(pts: np.ndarray, c: int, left: int, right: int, divisor: float):
    """α = ∠ACB with A, B at c-left, c+right; β = ∠DCE with D, E at a third of that."""
    near_l = max(1, int(round(left / divisor)))
    near_r = max(1, int(round(right / divisor)))
    alpha = _angle(pts, c - left, c, c + right)
    beta = _angle(pts, c - near_l, c, c + near_r)
    return alpha, beta, near_l, near_r


def _self_intersects(pts: np.ndarray, c: int, left: int, right: int, near_l: int, near_r: int,
                     guard: float) -> bool:
    # Rotation CA→CB against CD→CE: opposite senses mean A, B lie beyond a crossing.
    far = _turn(pts, c, c - left, c + right)
    close = _turn(pts, c, c - near_l, c + near_r)
    return abs(far) > guard and abs(close) > guard and far * close < 0


def _on_curve(s: _Stroke, a: int, c: int, b: int, second_pass: bool, cp: CurveParams) -> bool:
    """True when candidate c (between corners a and b) lies on a curve."""
    pts = s.pts
    gap = min(c - a, b - c)
    if not second_pass and (gap < cp.close_gap or gap <= cp.shift * cp.close_shift_fraction):
        # §4.3.7 special case, first pass only: neighbours too close for α
        # and β to differ, so only the angle with the adjacent points counts.
        # Reading: the stroke's end corner is a neighbour like any other (a
        # candidate a few points from an end has as little room as one next
        # to a corner); the threshold is in CurveParams.close_shift_fraction.
        # In the second pass such a candidate (one with a sharp adjacent
        # angle) takes the general test with the shift cut to the gap.
        return _angle(pts, c - 1, c, c + 1) > cp.close_angle_deg
    # Reading: each side's shift is limited by its own neighbour corner
    # ("... and do the same for the corner C_{i+1}"), so A and B need not be
    # symmetric about C.
    left, right = min(cp.shift, c - a), min(cp.shift, b - c)
    alpha, beta, near_l, near_r = _alpha_beta(pts, c, left, right, cp.beta_divisor)
    if _self_intersects(pts, c, left, right, near_l, near_r, cp.min_turn_sine):
        if not second_pass:
            return False  # decided in the second pass with the smaller shift
        left, right = min(cp.loop_shift, c - a), min(cp.loop_shift, b - c)
        alpha, beta, near_l, near_r = _alpha_beta(pts, c, left, right, cp.beta_divisor)
        if _self_intersects(pts, c, left, right, near_l, near_r, cp.min_turn_sine):
            return False  # still beyond a crossing: keep the corner
    # S shape: both arms curved and turning in opposite senses.
    if (s.ratio(c - left, c) <= cp.s_shape_line_threshold
            and s.ratio(c, c + right) <= cp.s_shape_line_threshold):
        first_turn = _turn(pts, c, c - left, c - near_l)
        second_turn = _turn(pts, c, c + near_r, c + right)
        if (abs(first_turn) > cp.min_turn_sine and abs(second_turn) > cp.min_turn_sine
                and first_turn * second_turn < 0):
            return _angle(pts, c - 1, c, c + 1) > cp.s_shape_angle_deg
    if second_pass:
        limit = cp.pass2_intercept + cp.pass2_slope * alpha
    else:
        limit = cp.pass1_intercept + cp.pass1_slope * alpha
    if beta >= limit:
        return True
    if cp.neighbour_band > 0:  # β of the points between A and B, each with its own D and E
        nb = [_angle(pts, j - near_l, j, j + near_l) for j in range(c - left + near_l, c - near_l)]
        nb += [_angle(pts, j - near_r, j, j + near_r) for j in range(c + near_r + 1, c + right - near_r + 1)]
        if len(nb) >= 4:
            med = float(np.median(nb))
            mad = float(np.median(np.abs(np.asarray(nb) - med)))
            return beta >= med - max(cp.neighbour_floor, cp.neighbour_band * 1.4826 * mad)
    return False


def _curve_detection(s: _Stroke, corners: list[int], cp: CurveParams) -> list[int]:
    corners = list(corners)
    for second_pass in (False, True):
        i = 1
        while i < len(corners) - 1:
            if _on_curve(s, corners[i - 1], corners[i], corners[i + 1], second_pass, cp):
                del corners[i]
            else:
                i += 1
    return corners


# ---------------------------------------------------------------------------
# The curve test as a rule over turns (ours, issue 23)
# ---------------------------------------------------------------------------

@functools.lru_cache(maxsize=64)
def _end_tangent_filter(arm: int, degree: int) -> np.ndarray:
    """Weights w_k (k = 0..arm) with sum w_k p_{c-k} = the tangent at p_c of the least-squares polynomial of
    ``degree`` through p_{c-arm} .. p_c, in the index unit (a Savitzky-Golay end-point derivative)."""
    t = -np.arange(arm + 1, dtype=np.float64)
    return np.linalg.pinv(np.vander(t, degree + 1, increasing=True))[1]


def turn_profile(points, arm: int, degree: int = 2) -> np.ndarray:
    """Signed turn at every point: the angle from the tangent fitted behind it to the tangent fitted ahead of it.

    At point c a polynomial of ``degree`` in the index is fitted by least squares to the ``arm`` + 1 points up to
    c and another to those from c on; the turn is the angle between their tangents at c. A corner turns by
    its exterior angle at every arm; a smooth curve by ~0 with ``degree`` 2 (a line's arms on a curve turn by
    the curve's bend over the arm); jitter makes the turn spread around that.

    Parameters
    ----------
    points : (N, 2) array_like of float
        An evenly resampled stroke, (x, y).
    arm : int
        Points on each side (≥ ``degree`` + 1).
    degree : {1, 2}

    Returns
    -------
    (N,) float64
        Turn in degrees, in (-180, 180], counter-clockwise in a y-up frame positive; NaN within ``arm`` of
        either end.
    """
    pts = np.asarray(points, dtype=np.float64)
    n = pts.shape[0]
    out = np.full(n, np.nan)
    if n < 2 * arm + 1:
        return out
    w = _end_tangent_filter(int(arm), int(degree))
    idx = np.arange(arm, n - arm)
    behind = np.zeros((idx.size, 2))
    ahead = np.zeros((idx.size, 2))
    for k in range(arm + 1):
        behind += w[k] * pts[idx - k]
        ahead -= w[k] * pts[idx + k]  # the same fit mirrored: t = +k
    turn = np.arctan2(ahead[:, 1], ahead[:, 0]) - np.arctan2(behind[:, 1], behind[:, 0])
    out[idx] = np.degrees((turn + np.pi) % (2 * np.pi) - np.pi)
    return out


#: The candidate features the rule of :data:`TURN_RULE` weighs, in order. ``turn{a}`` / ``line_turn{a}``: |turn|
#: (degrees) with arms of up to a points, fitted by parabolas / lines (the arm is cut to the nearer neighbour
#: corner); ``spread{a}``: the robust spread (1.4826 MAD, degrees) of the parabola turn along the whole stroke
#: at that arm, the stroke's own noise; ``gap``: points to the nearer neighbour corner; ``alpha_beta1``,
#: ``alpha_beta2``: 1 where §4.3.7's first / second pass call the candidate a curve point; ``straw``: its straw
#: over the median straw; ``collinear``: the collinear ratio from neighbour to neighbour (eq. 4.2).
RULE_FEATURES = ("turn3", "turn6", "turn12", "line_turn6", "line_turn12", "spread6", "spread12", "gap",
                 "alpha_beta1", "alpha_beta2", "straw", "collinear")


@dataclasses.dataclass(frozen=True)
class CornerRule:
    """A linear rule keeping a corner candidate: ``bias + sum(weights * (features - mean) / scale) > 0``.

    Attributes
    ----------
    bias : float
    weights, mean, scale : tuple of float
        One per :data:`RULE_FEATURES`.
    """

    bias: float
    weights: tuple
    mean: tuple
    scale: tuple

    def keeps(self, features: np.ndarray) -> np.ndarray:
        """(K,) bool for (K, F) features."""
        z = (np.asarray(features, np.float64) - np.asarray(self.mean)) / np.asarray(self.scale)
        return self.bias + z @ np.asarray(self.weights) > 0


#: The rule IStraw's curve test uses by default: fitted by ``scripts/fit_corner_rule.py`` on the tuning strokes
#: (tuning hand and seeds of ``scripts/hand_strokes.py``) and only measured on the evaluation ones.
TURN_RULE = CornerRule(
    bias=1.44856,
    weights=(4.49607, -1.83431, -0.177774, 6.21433, -0.62779, -0.518383, 0.998506, 2.57203, -0.19708, -0.40972,
             -2.74725, 5.14424),
    mean=(39.0036, 47.4818, 50.7957, 64.2752, 69.7028, 7.80577, 13.8748, 13.0034, 0.545591, 0.530612, 0.81727,
          0.757258),
    scale=(45.2095, 48.7286, 49.5455, 40.1317, 37.7834, 7.03027, 12.9353, 7.57903, 0.497917, 0.499062, 0.227841,
           0.187325))


def _candidate_features(s: _Stroke, corners: list[int], cp: CurveParams) -> np.ndarray:
    """(K, F) :data:`RULE_FEATURES` of the interior corners, each with its neighbours in ``corners``."""
    profiles: dict = {}

    def spread(arm: int) -> float:
        if arm not in profiles:
            v = turn_profile(s.pts, arm, 2)
            v = v[np.isfinite(v)]
            profiles[arm] = 1.4826 * float(np.median(np.abs(v - np.median(v)))) if v.size else 0.0
        return profiles[arm]

    def turn(c: int, arm: int, degree: int) -> float:
        if arm < degree + 1:
            return 0.0
        w = _end_tangent_filter(arm, degree)
        behind = w @ s.pts[c - np.arange(arm + 1)]
        ahead = -(w @ s.pts[c + np.arange(arm + 1)])
        return abs(math.degrees((math.atan2(ahead[1], ahead[0]) - math.atan2(behind[1], behind[0]) + math.pi)
                                % (2 * math.pi) - math.pi))

    median_straw = float(np.median(s.straws[1:-1])) if s.n > 2 else 1.0
    rows = []
    for i in range(1, len(corners) - 1):
        a, c, b = corners[i - 1], corners[i], corners[i + 1]
        gap = min(c - a, b - c)
        arms = {k: min(k, gap) for k in (3, 6, 12)}
        rows.append([turn(c, arms[3], 2), turn(c, arms[6], 2), turn(c, arms[12], 2),
                     turn(c, arms[6], 1), turn(c, arms[12], 1),
                     spread(arms[6]) if arms[6] >= 3 else 0.0, spread(arms[12]) if arms[12] >= 3 else 0.0,
                     float(gap), float(_on_curve(s, a, c, b, False, cp)), float(_on_curve(s, a, c, b, True, cp)),
                     s.straws[c] / median_straw if median_straw > 0 else 1.0, s.ratio(a, b)])
    return np.asarray(rows, dtype=np.float64).reshape(-1, len(RULE_FEATURES))


def _rule_curve_detection(s: _Stroke, corners: list[int], cp: CurveParams, rule: CornerRule) -> list[int]:
    """§4.3.7's job by :class:`CornerRule`: every candidate judged once, with the neighbours it came with."""
    if len(corners) <= 2:
        return list(corners)
    keep = rule.keeps(_candidate_features(s, corners, cp))
    return [corners[0]] + [c for c, k in zip(corners[1:-1], keep) if k] + [corners[-1]]


def rule_candidates(points, timestamps=None, *, params: IStrawParams = IStrawParams()) -> list:
    """What the curve test of ``curve_test="turns"`` sees: IStraw's candidates and their features.

    For each of the two resamplings (offset 0 and S/2): the candidates the triplet passes leave, as raw indices,
    and their (K, F) :data:`RULE_FEATURES`. ``scripts/fit_corner_rule.py`` fits :data:`TURN_RULE` on these.

    Returns
    -------
    list of ((K,) int64, (K, F) float64)
    """
    points, spacing = _denoise(points, params)
    out = []
    for off in (0.0, 0.5):
        raw, rs = _prepare(points, timestamps, params.points_per_diagonal, params.window, off, spacing)
        s = _Stroke(rs.points, compute_straws(rs.points, window=params.window, end_straws=True),
                    rs.times if params.use_timing else None)
        corners = _istraw_top_down(s, _istraw_bottom_up(s, params), dataclasses.replace(params, curve_detection=False))
        mapped = _to_raw(raw, rs, corners)
        out.append((np.asarray(mapped[1:-1], dtype=np.int64), _candidate_features(s, corners, params.curve)))
    return out


# ---------------------------------------------------------------------------
# The two algorithms on one resampled stroke
# ---------------------------------------------------------------------------

def _shortstraw_resampled(s: _Stroke, p: ShortStrawParams) -> list[int]:
    w = p.window
    corners = _initial_corners(s, w, s.n - 1 - w, p.median_factor)
    corners = _additive_pass(s, corners, p.line_threshold)
    return _triplet_pass(s, corners, lambda cs, i: p.line_threshold)


def _istraw_bottom_up(s: _Stroke, p: IStrawParams) -> list[int]:
    corners = _initial_corners(s, 1, s.n - 2, p.median_factor)
    if p.use_timing:
        corners = _timing_corners(s, corners, p.slow_factor)
    return corners


def _istraw_resampled(s: _Stroke, p: IStrawParams) -> list[int]:
    return _istraw_top_down(s, _istraw_bottom_up(s, p), p)


def _istraw_top_down(s: _Stroke, corners: list[int], p: IStrawParams) -> list[int]:
    slack = (p.noise_allowance * s.straightness_deficit(p.window, p.deficit_quantile)
             if p.noise_allowance > 0 else 0.0)
    corners = _sharp_noise(s, corners, p.sharp_noise_gap)
    corners = _additive_pass(s, corners, p.add_threshold - slack)
    corners = _sharp_noise(s, corners, p.sharp_noise_gap)
    corners = _adjust_corners(s, corners, p.adjust_steps)
    corners = _sharp_noise(s, corners, p.sharp_noise_gap)
    triplet = _triplet_pass_best_first if p.best_first else _triplet_pass
    corners = triplet(s, corners, lambda cs, i: p.triplet_pass1_threshold - slack)

    def second_threshold(cs: list[int], i: int) -> float:  # §4.3.3, groups of §4.3.9
        far = cs[i + 1] - cs[i - 1] > p.far_index_gap
        slow = p.use_timing and s.slow(cs[i], p.slow_factor)
        if far:
            return (p.threshold_far_slow if slow else p.threshold_far_fast) - slack
        return (p.threshold_near_slow if slow else p.threshold_near_fast) - slack

    corners = triplet(s, corners, second_threshold)
    if p.curve_detection:
        if p.curve_test == "turns":
            corners = _rule_curve_detection(s, corners, p.curve, p.rule or TURN_RULE)
        elif p.curve_test == "alpha-beta":
            corners = _curve_detection(s, corners, p.curve)
        else:
            raise HumanModelError(f"curve_test must be 'turns' or 'alpha-beta'; got {p.curve_test!r}")
    return corners


def _to_raw(raw: np.ndarray, rs: Resampled, corners: list[int]) -> list[int]:
    """Map resampled corners to the nearest raw point within one interspacing of path."""
    seg = np.linalg.norm(np.diff(raw, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    out = []
    for c in corners[1:-1]:
        s = rs.arc[c]
        lo = int(np.searchsorted(cum, s - rs.spacing, side="left"))
        hi = int(np.searchsorted(cum, s + rs.spacing, side="right"))
        lo, hi = max(0, lo), min(raw.shape[0], max(hi, lo + 1))
        d = np.linalg.norm(raw[lo:hi] - rs.points[c], axis=1)
        out.append(lo + int(np.argmin(d)))
    return [0] + out + [raw.shape[0] - 1]


def _prepare(points, timestamps, per_diagonal: float, window: int, offset_fraction: float,
             spacing: float | None = None):
    raw = _validate_points(points)
    times = _validate_times(timestamps, raw.shape[0])
    if spacing is None:
        spacing = _interspacing(raw, per_diagonal)
    rs = resample(raw, spacing, offset=-offset_fraction * spacing, timestamps=times)
    if rs.points.shape[0] < 2 * window + 1:
        raise HumanModelError(
            f"the stroke resamples to {rs.points.shape[0]} points; corner finding with window W={window} "
            f"needs at least {2 * window + 1} (its path is too short for its bounding box)")
    return raw, rs


def shortstraw(points, *, params: ShortStrawParams = ShortStrawParams(),
               curve_detection: bool = False, curve: CurveParams = CurveParams()) -> np.ndarray:
    """ShortStraw as published (§4.2, technical-notes §1), optionally with IStraw's curve detection.

    Parameters
    ----------
    points : (M, 2) array_like of float
        Raw stroke, (x, y), in drawing order.
    params : ShortStrawParams, keyword-only
    curve_detection : bool, keyword-only
        Run §4.3.7 on ShortStraw's corners (the "ShortStraw+C" variant).
    curve : CurveParams, keyword-only

    Returns
    -------
    (K,) int64
        Sorted corner indices into ``points``, first 0 and last M-1.

    Raises
    ------
    HumanModelError
        Bad shape, non-finite values, zero-length stroke, or too few
        resampled points for the window.
    """
    raw, rs = _prepare(points, None, params.points_per_diagonal, params.window, 0.0)
    s = _Stroke(rs.points, compute_straws(rs.points, window=params.window, end_straws=False), None)
    corners = _shortstraw_resampled(s, params)
    if curve_detection:
        corners = _curve_detection(s, corners, curve)
    return np.asarray(_dedupe(_to_raw(raw, rs, corners)), dtype=np.int64)


def istraw(points, timestamps=None, *, params: IStrawParams = IStrawParams()) -> np.ndarray:
    """IStraw (§4.3): corners of a pen stroke with or without timestamps.

    Parameters
    ----------
    points : (M, 2) array_like of float
        Raw stroke, (x, y), in drawing order.
    timestamps : (M,) array_like of float, optional
        Time of each raw point (any unit), non-decreasing. Without them the
        timing rules of §4.3.2–4.3.3 are off.
    params : IStrawParams, keyword-only
        ``IStrawParams(curve_detection=False)`` gives IStraw-C;
        :data:`PUBLISHED_ISTRAW` the dissertation's IStraw without the noise
        handling.

    Returns
    -------
    (K,) int64
        Sorted corner indices into ``points``, first 0 and last M-1.

    Raises
    ------
    HumanModelError
        Bad shape, non-finite values, zero-length stroke, bad timestamps, or
        too few resampled points for the window.
    """
    points, spacing = _denoise(points, params)
    if not params.two_resamplings:
        raw, rs = _prepare(points, timestamps, params.points_per_diagonal, params.window, 0.0, spacing)
        s = _Stroke(rs.points, compute_straws(rs.points, window=params.window, end_straws=True),
                    rs.times if params.use_timing else None)
        corners = _istraw_resampled(s, params)
        return np.asarray(_dedupe(_to_raw(raw, rs, corners)), dtype=np.int64)
    if params.merge == "union":
        return _istraw_union(points, timestamps, params, spacing)
    if params.merge != "interleave":
        raise HumanModelError(f"merge must be 'union' or 'interleave'; got {params.merge!r}")
    # §4.3.8: two resamplings half an interspacing apart. Reading: their
    # points interleave into one resampling at S/2 (points at 0, S/2, S, ...).
    # The bottom-up step (straws, initial corners, timing) runs on each
    # resampling at S as in ShortStraw; both corner sets are merged on the
    # interleaved stroke, and the top-down step (collinear tests, adjustment,
    # curve detection) runs there, which "is not sensitive to the resampling
    # rate" since it uses ratios and relative angles.
    raw, rs_a = _prepare(points, timestamps, params.points_per_diagonal, params.window, 0.0, spacing)
    _, rs_b = _prepare(points, timestamps, params.points_per_diagonal, params.window, 0.5, spacing)
    merged = resample(raw, rs_a.spacing / 2, timestamps=_validate_times(timestamps, raw.shape[0]))
    n = merged.points.shape[0]
    candidates: set[int] = set()
    for rs, to_merged in ((rs_a, lambda k: 2 * k), (rs_b, lambda k: max(0, 2 * k - 1))):
        sub = _Stroke(rs.points, compute_straws(rs.points, window=params.window, end_straws=True),
                      rs.times if params.use_timing else None)
        candidates.update(min(n - 1, to_merged(c)) for c in _istraw_bottom_up(sub, params)[1:-1])
    straws = compute_straws(merged.points, window=2 * params.window, end_straws=True)
    ms = _Stroke(merged.points, straws, merged.times if params.use_timing else None)
    corners = [0] + sorted(c for c in candidates if 0 < c < n - 1) + [n - 1]
    corners = _istraw_top_down(ms, corners, params)
    return np.asarray(_dedupe(_to_raw(raw, merged, corners)), dtype=np.int64)


def _denoise(points, params: IStrawParams) -> tuple[np.ndarray, float]:
    """The raw stroke smoothed for its jitter (same samples) and the interspacing S to resample it at."""
    raw = _validate_points(points)
    if params.sample_sigma > 0:
        raw = smooth_over_samples(raw, params.sample_sigma)
    spacing = _interspacing(raw, params.points_per_diagonal)
    jitter = estimate_jitter(raw, spacing) if (params.smooth_jitter > 0 or params.noise_spacing > 0) else 0.0
    if params.noise_spacing > 0:
        spacing = max(spacing, jitter / params.noise_spacing)
    sigma = params.smooth_spacing * spacing
    if params.smooth_jitter > 0:
        sigma = max(sigma, params.smooth_jitter * jitter)
    return smooth_along_path(raw, sigma), spacing


def _istraw_union(points, timestamps, params: IStrawParams, spacing: float) -> np.ndarray:
    found: list[tuple[float, float, int]] = []  # (arc position, straw / S, raw index)
    for off in (0.0, 0.5):
        raw, rs = _prepare(points, timestamps, params.points_per_diagonal, params.window, off, spacing)
        s = _Stroke(rs.points, compute_straws(rs.points, window=params.window, end_straws=True),
                    rs.times if params.use_timing else None)
        corners = _istraw_resampled(s, params)
        mapped = _to_raw(raw, rs, corners)
        for c, r in zip(corners[1:-1], mapped[1:-1]):
            found.append((float(rs.arc[c]), float(s.straws[c] / rs.spacing), r))
        spacing = rs.spacing
    # Of a corner seen in both resamplings (within a sharp-noise gap of path),
    # the one with the shorter straw (nearer the real corner) stays.
    found.sort()
    merged: list[tuple[float, float, int]] = []
    for item in found:
        if merged and item[0] - merged[-1][0] <= params.sharp_noise_gap * spacing:
            if item[1] < merged[-1][1]:
                merged[-1] = item
        else:
            merged.append(item)
    inner = sorted({r for _, _, r in merged if 0 < r < raw.shape[0] - 1})
    return np.asarray([0] + inner + [raw.shape[0] - 1], dtype=np.int64)


def find_corners(points, timestamps=None, *, variant: Variant | str = Variant.ISTRAW,
                 istraw_params: IStrawParams = IStrawParams(),
                 shortstraw_params: ShortStrawParams = ShortStrawParams()) -> np.ndarray:
    """Run one of the four corner finders of Tables 4.1–4.4.

    Parameters
    ----------
    points : (M, 2) array_like of float
        Raw stroke, (x, y), in drawing order.
    timestamps : (M,) array_like of float, optional
        Used by the IStraw variants only (ShortStraw ignores time).
    variant : Variant or str, keyword-only
        "shortstraw", "istraw-c", "shortstraw+c" or "istraw".
    istraw_params, shortstraw_params : keyword-only
        Parameters; the curve constants of ShortStraw+C come from
        ``istraw_params.curve``.

    Returns
    -------
    (K,) int64
        Sorted corner indices into ``points``, end points included.
    """
    try:
        v = Variant(variant)
    except ValueError:
        raise HumanModelError(
            f"unknown corner finder {variant!r}; expected one of {[x.value for x in Variant]}") from None
    if v is Variant.SHORTSTRAW:
        return shortstraw(points, params=shortstraw_params)
    if v is Variant.SHORTSTRAW_CURVES:
        return shortstraw(points, params=shortstraw_params, curve_detection=True, curve=istraw_params.curve)
    if v is Variant.ISTRAW_NO_CURVES:
        return istraw(points, timestamps, params=dataclasses.replace(istraw_params, curve_detection=False))
    return istraw(points, timestamps, params=dataclasses.replace(istraw_params, curve_detection=True))


# ---------------------------------------------------------------------------
# Adapted IStraw for contour segmentation (§5.3.1.3)
# ---------------------------------------------------------------------------

def find_single_corner(points, *, params: SingleCornerParams = SingleCornerParams()) -> int:
    """The one corner (armpit or crotch) of a resampled contour path (§5.3.1.3).

    The path is used as given (already resampled at a fixed interval, 3 px in
    §5.3.1.1). Straws with end straws and the initial corners are as in IStraw,
    then corner adjustment (§4.3.5); then triplet collinear passes over all
    corners including both ends run with a threshold starting at 0.975 and
    lowered after each pass, until exactly one interior corner remains, so
    a cloth fold (a weaker corner) goes before the real corner. No timing, no
    additive pass and no curve detection (it would delete the wanted corner).

    Parameters
    ----------
    points : (N, 2) array_like of float
        Resampled path, (x, y) pixels, OpenCV convention; N ≥ 2W + 1.
    params : SingleCornerParams, keyword-only

    Returns
    -------
    int
        Index into ``points`` of the corner, 0 < index < N-1.

    Raises
    ------
    HumanModelError
        Bad shape, non-finite values, too few points, or no corner candidate
        (no straw below the threshold: the path has no corner).
    """
    pts = _validate_points(points)
    w = params.window
    if pts.shape[0] < 2 * w + 1:
        raise HumanModelError(
            f"the path has {pts.shape[0]} points; finding its corner with window W={w} needs at least {2 * w + 1}")
    if float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))) <= 0:
        raise HumanModelError("the path has zero length: all its points coincide")
    s = _Stroke(pts, compute_straws(pts, window=w, end_straws=True), None)
    corners = _initial_corners(s, 1, s.n - 2, params.median_factor)
    corners = _adjust_corners(s, corners, params.adjust_steps)
    if len(corners) <= 2:
        raise HumanModelError(
            "the path has no corner candidate: no straw is below "
            f"{params.median_factor} x the median straw; expected a path with one clear corner")
    threshold = params.start_threshold
    while len(corners) > 3:
        i = 1
        while i < len(corners) - 1 and len(corners) > 3:
            if s.is_line(corners[i - 1], corners[i + 1], threshold):
                del corners[i]
            else:
                i += 1
        threshold -= params.threshold_step
    return int(corners[1])
