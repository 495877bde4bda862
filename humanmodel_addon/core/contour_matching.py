"""Contour matching: an HMM per path, solved by Viterbi (dissertation §3.4, after Kraevoy et al.).

Hidden states are the anchors of one set (ordered along the template's
silhouette), observations the contour points of the matching path (ordered
along the participant's contour). Emission (eq. 3.7) rewards proximity and
agreeing normals; transition (eq. 3.8) rewards consecutive contour points going
to anchors spaced as the points are (continuity). The state sequence is
monotone (an anchor path never runs backward), starts at the set's first anchor
and ends at its last, since the segmentation has already put the path's ends
on corresponding body landmarks. A post-process keeps, for each anchor, only
its most probable contour point (one-to-one, by emission).

Normalisation (so that σ_P = 0.5, σ_N = 1, σ_C = 0.05 mean what they meant)
------------------------------------------------------------------------------
- Proximity ``d_P = (p_x - v_x)^2 + (p_y - v_y)^2`` is taken in units of the
  contour's *resampling interval* (3 px at the reference distance, §5.3.1.1),
  the same length the continuity term's spacings are measured in. With
  σ_P = 0.5 an offset of one interval costs e^-2 and of three intervals e^-162:
  the same order as eq. 3.8's cost of a mis-spaced step (σ_C = 0.05 makes a
  step of the wrong length cost hundreds), so neither term drowns the other.
  Measured on the simulator (make bench), this normalisation gives a model
  contour about 30% closer to the truth than normalising by the template's
  shoulder width in the image (``proximity_unit="shoulder"``), where the
  continuity term alone decides and anchors slide along the contour.
- Normal difference ``d_N = n_p · n_v`` is scale-free (unit normals; the
  contour normal lifted to 3D with z = 0, the mesh normal in camera space), so
  eq. 3.7's ``(d_N - 1)`` is 0 for agreeing and -2 for opposite normals.
- Continuity ``d_C = |v_i - v_{i-1}|^2 / |p_i - p_{i-1}|^2`` is a ratio of
  image-plane spacings (anchors as projected), so it is scale-free as printed.

All log-probabilities; Viterbi is vectorised over states (a banded transition
of width ``max_skip + 1``).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .errors import HumanModelError


@dataclasses.dataclass(frozen=True)
class MatchingParams:
    """Eq. 3.7–3.8 constants and the HMM's structure.

    Attributes
    ----------
    sigma_p, sigma_n, sigma_c : float
        σ_P = 0.5, σ_N = 1, σ_C = 0.05 (§3.4.2).
    max_skip : int
        Largest anchor step between consecutive contour points (the band of
        the transition matrix); larger steps are impossible.
    pin_ends : bool
        Start at the first anchor and end at the last (the segmentation's path
        ends are landmarks). False for a free start and end.
    pin_part_ends : bool
        With ``pin_ends``, also pin the path ends that are an end part's cut
        (the neck, wrists and ankles) rather than a corner (armpits, crotch).
        The segmentation cuts a part off by a half-disk about a sensor joint,
        whose edge runs nearly along the shoulders' and ankles' outline, so
        where that cut falls on the participant and on the template differs by
        centimetres (up to 10 cm on the committed sample's left shoulder and
        right ankle): pinned, the template's first anchors were squeezed onto
        the participant's first contour points, which stretched the mesh
        between them and the rigid end part (the spikes and flipped faces of
        issue 20) and pulled the shoulder joint down the arm. False (the
        default) lets the HMM start and end such a path at whichever anchors
        fit; the anchors left over keep the offset of their nearest matched
        neighbour (:func:`anchor_targets_2d`).
    proximity_unit : {"interval", "shoulder"}
        The length that normalises ``d_P`` (see the module docstring):
        the contour's resampling interval, or the template's shoulder width
        in the image.
    proximity_scale : float
        Multiplier of that unit.
    """

    sigma_p: float = 0.5
    sigma_n: float = 1.0
    sigma_c: float = 0.05
    max_skip: int = 6
    pin_ends: bool = True
    pin_part_ends: bool = False
    proximity_unit: str = "interval"
    proximity_scale: float = 1.0


@dataclasses.dataclass(frozen=True)
class PathMatch:
    """The match of one anchor set to one contour path.

    Attributes
    ----------
    states : (m,) int64
        Viterbi state (anchor position in the set) of every contour point.
    point_of_anchor : (n,) int64
        After the one-to-one post-process, the contour point index (into the
        path) of each anchor; -1 where the anchor kept no point.
    log_probability : float
        Log-probability of the Viterbi path.
    """

    states: np.ndarray
    point_of_anchor: np.ndarray
    log_probability: float


def log_emission(points: np.ndarray, point_normals: np.ndarray, anchors: np.ndarray, anchor_normals: np.ndarray,
                 unit: float, params: MatchingParams = MatchingParams()) -> np.ndarray:
    """Eq. 3.7 in log space, (m, n): contour point j emitted by anchor i.

    Parameters
    ----------
    points : (m, 2) float64
        Contour points, pixels.
    point_normals : (m, 2) float64
        Unit outward contour normals.
    anchors : (n, 2) float64
        Projected anchors, pixels.
    anchor_normals : (n, 3) or (n, 2) float64
        Mesh normals at the anchors in camera space (only x and y matter, since
        the contour normal has z = 0).
    unit : float
        Pixels per normalised unit (the template's shoulder width in the image).
    """
    d = (points[:, None, :] - anchors[None, :, :]) / unit
    d_p = np.einsum("mnk,mnk->mn", d, d)
    d_n = point_normals @ np.asarray(anchor_normals)[:, :2].T
    return -0.5 * (d_p / params.sigma_p) ** 2 - 0.5 * ((d_n - 1.0) / params.sigma_n) ** 2


def log_transition(anchors: np.ndarray, step_lengths: np.ndarray, params: MatchingParams = MatchingParams()
                   ) -> np.ndarray:
    """Eq. 3.8 in log space for every banded move: (m - 1, n, max_skip + 1).

    Entry ``[t, i, s]`` is the log-probability of going from anchor ``i`` at
    contour point ``t`` to anchor ``i + s`` at point ``t + 1``;
    ``d_C = |v_{i+s} - v_i|^2 / |p_{t+1} - p_t|^2``. Moves past the last
    anchor are ``-inf``.
    """
    n = len(anchors)
    k = params.max_skip + 1
    gaps = np.full((n, k), np.nan)
    for s in range(k):
        if s < n:
            gaps[: n - s, s] = np.sum((anchors[s:] - anchors[: n - s]) ** 2, axis=1)
    denom = np.maximum(step_lengths ** 2, 1e-12)[:, None, None]
    d_c = gaps[None, :, :] / denom
    out = -0.5 * ((d_c - 1.0) / params.sigma_c) ** 2
    return np.where(np.isnan(out), -np.inf, out)


def viterbi(log_e: np.ndarray, log_t: np.ndarray, *, pin_ends: bool = True, pin_start: bool | None = None,
            pin_end: bool | None = None) -> tuple[np.ndarray, float]:
    """Most likely monotone state sequence.

    Parameters
    ----------
    log_e : (m, n) float64
        Log emissions.
    log_t : (m - 1, n, k) float64
        Banded log transitions (state i to i + s, s < k).
    pin_ends : bool
        Start in state 0 and end in state n - 1.
    pin_start, pin_end : bool, optional
        Pin only one end (each defaults to ``pin_ends``).

    Returns
    -------
    states : (m,) int64
    log_probability : float
    """
    m, n = log_e.shape
    k = log_t.shape[2] if m > 1 else 1
    pin_start = pin_ends if pin_start is None else pin_start
    pin_end = pin_ends if pin_end is None else pin_end
    score = np.full(n, -np.inf)
    if pin_start:
        score[0] = log_e[0, 0]
    else:
        score = log_e[0].copy()
    back = np.zeros((m, n), np.int64)
    for t in range(1, m):
        # candidate[s, j]: arrive at j from j - s
        cand = np.full((k, n), -np.inf)
        for s in range(k):
            if s < n:
                cand[s, s:] = score[: n - s] + log_t[t - 1, : n - s, s]
        best = np.argmax(cand, axis=0)
        score = cand[best, np.arange(n)] + log_e[t]
        back[t] = np.arange(n) - best
    end = n - 1 if pin_end else int(np.argmax(score))
    if not np.isfinite(score[end]):
        raise HumanModelError(f"no monotone match of {m} contour points to {n} anchors exists; expected at least "
                              "as many points as anchors and steps within the transition band")
    states = np.empty(m, np.int64)
    states[-1] = end
    for t in range(m - 1, 0, -1):
        states[t - 1] = back[t, states[t]]
    return states, float(score[end])


def one_to_one(states: np.ndarray, log_e: np.ndarray) -> np.ndarray:
    """Keep, for each anchor, its contour point of highest emission (the post-process of §3.4.2).

    Returns
    -------
    (n,) int64
        Point index per anchor, -1 where no point chose it.
    """
    n = log_e.shape[1]
    out = np.full(n, -1, np.int64)
    e = log_e[np.arange(len(states)), states]
    order = np.lexsort((-e, states))  # by anchor, best emission first (ties: earliest point)
    first = np.ones(len(order), bool)
    first[1:] = states[order][1:] != states[order][:-1]
    out[states[order][first]] = order[first]
    return out


def match_path(points: np.ndarray, point_normals: np.ndarray, anchors: np.ndarray, anchor_normals: np.ndarray,
               *, unit: float, params: MatchingParams = MatchingParams(),
               corner_ends: tuple[bool, bool] = (True, True)) -> PathMatch:
    """Match one ordered contour path to one ordered anchor set (§3.4).

    ``corner_ends`` says which of the path's (start, end) is a corner (armpit,
    crotch); the others are end-part cuts, pinned only with
    ``params.pin_part_ends`` (see :class:`MatchingParams`). Use
    :func:`path_corner_ends` for the segmentation's eight paths.

    Raises
    ------
    HumanModelError
        Fewer contour points than anchors (§5.3.1.1), or no feasible match.
    """
    m, n = len(points), len(anchors)
    if n == 0:
        raise HumanModelError("an anchor set is empty; expected at least one anchor per path")
    if m < n:
        raise HumanModelError(f"{m} contour points cannot match {n} anchors one to one; expected at least as many "
                              "points as anchors")
    if unit <= 0:
        raise HumanModelError(f"the normalisation unit must be positive pixels, got {unit}")
    log_e = log_emission(points, point_normals, anchors, anchor_normals, unit, params)
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    log_t = log_transition(anchors, steps, params)
    pin = [params.pin_ends and (corner or params.pin_part_ends) for corner in corner_ends]
    states, logp = viterbi(log_e, log_t, pin_start=pin[0], pin_end=pin[1])
    return PathMatch(states=states, point_of_anchor=one_to_one(states, log_e), log_probability=logp)


def resample_path(points: np.ndarray, normals: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """``count`` points evenly spaced along an open path, with interpolated unit normals.

    Returns
    -------
    points : (count, 2) float64
    normals : (count, 2) float64
    """
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.linspace(0.0, arc[-1], count)
    pts = np.stack([np.interp(s, arc, points[:, c]) for c in range(2)], axis=1)
    nrm = np.stack([np.interp(s, arc, normals[:, c]) for c in range(2)], axis=1)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    return pts, nrm


def match_spacing_path(points: np.ndarray, normals: np.ndarray, anchors: np.ndarray) -> tuple:
    """Resample a contour path at the spacing of its (projected) anchors, never to fewer points than anchors.

    Eq. 3.8's continuity (σ_C = 0.05 on the ratio of squared spacings)
    expects one contour step per anchor step: with anchors ~1.5-2 contour
    intervals apart (the template's silhouette vertices are spaced by its
    mesh), matching the 3-px points directly would make every isometric
    match cost hundreds per step and leave the choice to the penalty's
    artefacts. The path keeps its shape (it is resampled along its own
    arc length), only the sample spacing changes.
    """
    if len(anchors) < 2:
        return points, normals
    anchor_len = float(np.sum(np.linalg.norm(np.diff(anchors, axis=0), axis=1)))
    path_len = float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))
    spacing = anchor_len / (len(anchors) - 1)
    count = max(len(anchors), int(round(path_len / max(spacing, 1e-9))) + 1)
    return resample_path(points, normals, count)


def path_corner_ends(path_name: str) -> tuple[bool, bool]:
    """Whether a segmentation path (``segmentation.PATH_NAMES``) starts / ends at a corner (armpit or crotch)."""
    start, end = path_name.split("_to_")
    return tuple(any(c in part for c in ("armpit", "crotch")) for part in (start, end))


def anchor_targets_2d(points: np.ndarray, match: PathMatch, anchors: np.ndarray | None = None, *,
                      outline: np.ndarray | None = None) -> np.ndarray:
    """Image target of every anchor of the set: its matched point, or for an anchor
    that kept no point, the contour interpolated between its matched neighbours.

    Parameters
    ----------
    points : (m, 2) float64
        The path's contour points, pixels.
    match : PathMatch
    anchors : (n, 2) float64, optional
        The projected anchors. Given, the anchors before the first matched one
        and after the last (left over by a free path end) move by the image
        offset of that nearest matched anchor, so they keep their spacing
        instead of all landing on the end point.
    outline : (K, 2) float64, optional
        The participant's whole contour (all paths and the end parts): with
        ``anchors``, those left-over anchors then go to its point nearest
        that offset position, so they stay on the outline (beyond the path's
        end they land on the neck, wrist or ankle the path was cut from).

    Returns
    -------
    (n, 2) float64
    """
    n = len(match.point_of_anchor)
    matched = np.flatnonzero(match.point_of_anchor >= 0)
    # the contour parameter (point index) of matched anchors, interpolated for the rest
    param = np.interp(np.arange(n), matched, match.point_of_anchor[matched].astype(np.float64))
    lo = np.floor(param).astype(np.int64)
    hi = np.minimum(lo + 1, len(points) - 1)
    f = (param - lo)[:, None]
    out = (1 - f) * points[lo] + f * points[hi]
    if anchors is not None and len(matched):
        anchors = np.asarray(anchors, np.float64)
        first, last = matched[0], matched[-1]
        out[:first] = anchors[:first] + (out[first] - anchors[first])
        out[last + 1:] = anchors[last + 1:] + (out[last] - anchors[last])
        if outline is not None and (first > 0 or last < n - 1):
            from scipy.spatial import cKDTree

            left = np.r_[np.arange(first), np.arange(last + 1, n)]
            _, nearest = cKDTree(np.asarray(outline, np.float64)).query(out[left])
            out[left] = np.asarray(outline, np.float64)[nearest]
    return out
