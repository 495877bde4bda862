"""Ground truth: the :class:`Truth` record, and its geometry from the true alpha (the sub-pixel 0.5 contour,
armpits and crotch).

The contour is the 0.5 iso-line of the alpha matte under bilinear
interpolation between pixel centres (marching squares, saddles resolved by the
cell's mean), so every contour point lies on a grid edge where the linear
interpolation of alpha is exactly 0.5. It is the outer boundary of the largest
component, ordered as the project's contours are (``core/contour.py``): from
the head toward the image's right first (the person's LEFT side), a positive
shoelace sum in (x, y-down) pixels, closed (the last point connects to the
first; the first point is not repeated).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import HumanModelError


@dataclasses.dataclass(frozen=True)
class Truth:
    """Ground truth of one simulated capture (``core/simulator.py`` lists its units and frames)."""

    alpha: np.ndarray
    contour: np.ndarray
    vertices_camera: np.ndarray
    joints: np.ndarray
    surface_color: np.ndarray
    corners: dict
    participant: dict


def iso_contour(alpha: np.ndarray, *, level: float = 0.5) -> np.ndarray:
    """The outer ``level`` iso-line of an alpha matte.

    Parameters
    ----------
    alpha : (H, W) float
    level : float

    Returns
    -------
    (K, 2) float64
        (x, y) pixels (pixel centres at integers), closed loop with positive
        shoelace sum, starting at its topmost point (leftmost among ties).
    """
    a = np.asarray(alpha, np.float64)
    if a.ndim != 2:
        raise HumanModelError(f"iso_contour: expected an (H, W) alpha, got {a.shape}")
    f = np.pad(a - level, 1, constant_values=-1.0)  # outside is background: every loop closes
    H, W = f.shape
    inside = f > 0
    # Crossing points: horizontal edges (y, x)-(y, x+1) and vertical edges (y, x)-(y+1, x).
    hx = inside[:, :-1] != inside[:, 1:]
    vx = inside[:-1, :] != inside[1:, :]
    hid = np.full(hx.shape, -1, np.int64)
    vid = np.full(vx.shape, -1, np.int64)
    hy, hxx = np.nonzero(hx)
    vy, vxx = np.nonzero(vx)
    hid[hy, hxx] = np.arange(len(hy))
    vid[vy, vxx] = len(hy) + np.arange(len(vy))
    th = f[hy, hxx] / (f[hy, hxx] - f[hy, hxx + 1])
    tv = f[vy, vxx] / (f[vy, vxx] - f[vy + 1, vxx])
    pts = np.concatenate([np.stack([hxx + th, hy], 1), np.stack([vxx, vy + tv], 1)]).astype(np.float64) - 1.0
    if len(pts) == 0:
        raise HumanModelError(f"iso_contour: alpha never crosses {level}")
    # Cells (y, x) with corners tl (y, x), tr (y, x+1), br (y+1, x+1), bl (y+1, x); edges top, right, bottom, left.
    tl, tr = inside[:-1, :-1], inside[:-1, 1:]
    bl, br = inside[1:, :-1], inside[1:, 1:]
    e_top, e_bot = hid[:-1, :], hid[1:, :]
    e_left, e_right = vid[:, :-1], vid[:, 1:]
    code = tl * 8 + tr * 4 + br * 2 + bl * 1
    centre = (f[:-1, :-1] + f[:-1, 1:] + f[1:, :-1] + f[1:, 1:]) > 0
    # Per cell code, segments (a, b) listed with the inside on the left of a -> b; they are linked
    # b -> a, so the inside is on the right walking in (x, y-down) pixels: the outer loop runs
    # clockwise on screen (positive shoelace sum) and holes run the other way.
    table = {  # code -> list of (edge a, edge b)
        1: [("B", "L")], 2: [("R", "B")], 3: [("R", "L")], 4: [("T", "R")], 6: [("T", "B")],
        7: [("T", "L")], 8: [("L", "T")], 9: [("B", "T")], 11: [("R", "T")], 12: [("L", "R")],
        13: [("B", "R")], 14: [("L", "B")],
    }
    edges = {"T": e_top, "R": e_right, "B": e_bot, "L": e_left}
    nxt = np.full(len(pts), -1, np.int64)
    for c, segs in table.items():
        m = code == c
        for a_, b_ in segs:
            nxt[edges[b_][m]] = edges[a_][m]
    # Saddles: code 5 (tr and bl inside) separated pairs as codes 4 and 1, joined as codes 7 and 13; code 10
    # (tl and br inside) separated as codes 8 and 2, joined as codes 11 and 14.
    for c, (sep, joined) in {5: ([("T", "R"), ("B", "L")], [("T", "L"), ("B", "R")]),
                             10: ([("L", "T"), ("R", "B")], [("R", "T"), ("L", "B")])}.items():
        for use_joined, segs in ((False, sep), (True, joined)):
            m = (code == c) & (centre == use_joined)
            for a_, b_ in segs:
                nxt[edges[b_][m]] = edges[a_][m]
    # Walk the loops; keep the one enclosing the largest area.
    seen = np.zeros(len(pts), bool)
    best, best_area = None, 0.0
    for start in range(len(pts)):
        if seen[start] or nxt[start] < 0:
            continue
        loop = [start]
        seen[start] = True
        j = nxt[start]
        while j != start and j >= 0 and not seen[j]:
            loop.append(j)
            seen[j] = True
            j = nxt[j]
        p = pts[loop]
        area = 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
        if area > best_area:
            best, best_area = p, area
    if best is None:
        raise HumanModelError("iso_contour: found no outer loop")
    top = np.lexsort((best[:, 0], best[:, 1]))[0]
    return np.roll(best, -top, axis=0)


def start_at_head(contour: np.ndarray, head_xy) -> np.ndarray:
    """Roll a closed contour to start at its topmost point within 20 px of the head's column."""
    x0 = float(head_xy[0])
    band = np.abs(contour[:, 0] - x0) <= 20.0
    cand = np.flatnonzero(band) if band.any() else np.arange(len(contour))
    top = cand[np.argmin(contour[cand, 1])]
    return np.roll(contour, -int(top), axis=0)


def corner_points(contour: np.ndarray, joints_xy: dict) -> dict:
    """Armpits and crotch on a contour, from the projected hands and feet.

    Walking the contour from the head toward the person's left: left hand ->
    (left armpit) -> left foot -> (crotch) -> right foot -> (right armpit) ->
    right hand. Each corner is the highest (smallest y) contour point between
    the two extremities that bracket it.

    Parameters
    ----------
    contour : (K, 2) float64
        Ordered as :func:`iso_contour` / :func:`start_at_head` give.
    joints_xy : dict
        (x, y) pixels of ``HandLeft``, ``FootLeft``, ``FootRight``, ``HandRight``.

    Returns
    -------
    dict
        ``{"armpit_left"|"crotch"|"armpit_right": {"index": int, "xy": [x, y]}}``.
    """
    def nearest(name):
        d = np.linalg.norm(contour - np.asarray(joints_xy[name], np.float64), axis=1)
        return int(np.argmin(d))

    hl, fl, fr, hr = (nearest(n) for n in ("HandLeft", "FootLeft", "FootRight", "HandRight"))
    if not hl < fl < fr < hr:
        raise HumanModelError(f"corner_points: extremities out of order along the contour "
                              f"(hand_l {hl}, foot_l {fl}, foot_r {fr}, hand_r {hr})")
    out = {}
    for name, (a, b) in {"armpit_left": (hl, fl), "crotch": (fl, fr), "armpit_right": (fr, hr)}.items():
        k = a + int(np.argmin(contour[a:b + 1, 1]))
        out[name] = {"index": k, "xy": [float(contour[k, 0]), float(contour[k, 1])]}
    return out
