"""From the alpha matte to the ordered contour of the person (dissertation §5.2.2.3).

The alpha map is smoothed with the normalised 2D Gaussian of eq. 5.2 over a
disk of radius 5 (``sigma = 1.7607``; the normalisation ``A`` comes out at
0.0522, the dissertation's value, for the disk ``dx^2 + dy^2 <= 25``),
thresholded at 127 (on the 0..255 scale), and the outer contour of the person
is traced with OpenCV.

Order and orientation
---------------------
The contour starts at the head: the topmost contour point within a column band
around the projected Head joint (or the topmost point of the whole contour when
no head position is known). It then runs towards the image's right first,
i.e. down the person's LEFT side (a person facing the camera has their left on
the image's right): head -> left shoulder -> left wrist -> left ankle -> right
ankle -> right wrist -> head. In (x, y) pixels with y down that is a positive
shoelace sum (clockwise as seen on screen).

Normals are rough outward unit normals from the central difference of the
contour ``normal_step`` points either side: for a tangent ``(tx, ty)`` in this
orientation the outward normal is ``(ty, -tx)``.
"""
from __future__ import annotations

from typing import Optional

import cv2
import numpy as np

from .errors import HumanModelError


def smoothing_kernel(*, radius: int = 5, sigma: float = 1.7607) -> np.ndarray:
    """The eq. 5.2 weights over the disk of ``radius``, normalised to sum 1.

    Returns
    -------
    (2 radius + 1, 2 radius + 1) float64
        ``A exp(-(dx^2 + dy^2) / (2 sigma^2))`` for ``dx^2 + dy^2 <= radius^2``,
        0 outside the disk; ``A`` (the centre weight) makes the sum 1.
    """
    if radius < 0 or sigma <= 0:
        raise HumanModelError(f"smoothing needs radius >= 0 and sigma > 0, got radius={radius}, sigma={sigma}")
    dy, dx = np.mgrid[-radius:radius + 1, -radius:radius + 1].astype(np.float64)
    r2 = dx * dx + dy * dy
    k = np.where(r2 <= radius * radius, np.exp(-r2 / (2.0 * sigma * sigma)), 0.0)  # eq. 5.2
    return k / k.sum()


def smooth_alpha(alpha: np.ndarray, *, radius: int = 5, sigma: float = 1.7607) -> np.ndarray:
    """Alpha smoothed with :func:`smoothing_kernel`; (H, W) float32, borders replicated."""
    k = smoothing_kernel(radius=radius, sigma=sigma).astype(np.float32)
    return cv2.filter2D(alpha.astype(np.float32), cv2.CV_32F, k, borderType=cv2.BORDER_REPLICATE)


def threshold_alpha(alpha: np.ndarray, *, threshold: int = 127) -> np.ndarray:
    """Foreground where ``255 * alpha > threshold`` (the dissertation's 127 on 0..255); (H, W) bool."""
    return alpha * 255.0 > threshold


def outer_contour(mask: np.ndarray) -> np.ndarray:
    """Outer contour of the largest 8-connected component, as OpenCV traces it.

    Parameters
    ----------
    mask : (H, W) bool

    Returns
    -------
    (K, 2) float64
        ``(x, y)`` centres of the boundary pixels of the component, each
        8-connected to the next, closed (the last links to the first).

    Raises
    ------
    HumanModelError
        An empty mask or a component too small to have an outline.
    """
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise HumanModelError("no person left after thresholding the alpha matte; expected a foreground region")
    best = max(contours, key=cv2.contourArea)
    if len(best) < 3:
        raise HumanModelError(f"the thresholded person is only {len(best)} pixel(s); expected a silhouette")
    return best.reshape(-1, 2).astype(np.float64)


def signed_area(points: np.ndarray) -> float:
    """Shoelace sum / 2 of a closed polygon in (x, y) pixels, y down: > 0 = clockwise on screen."""
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def head_start_index(points: np.ndarray, *, head_xy: Optional[np.ndarray] = None,
                     head_halfwidth: float = 20.0) -> int:
    """Index of the contour's start: the topmost point near the head.

    Parameters
    ----------
    points : (K, 2) float64
        ``(x, y)`` pixels.
    head_xy : (2,) float or None
        Projected Head joint; None = the topmost point of the whole contour.
    head_halfwidth : float
        Half width (pixels) of the column band around ``head_xy`` searched for
        the topmost point (raised hands outside it are ignored).

    Returns
    -------
    int
        Among the topmost candidates, the one nearest the head's column (or
        the middle of the top run when there is no head).
    """
    x, y = points[:, 0], points[:, 1]
    cand = np.arange(len(points))
    if head_xy is not None:
        band = np.nonzero(np.abs(x - head_xy[0]) <= head_halfwidth)[0]
        if len(band):
            cand = band
    top = cand[y[cand] == y[cand].min()]
    centre = head_xy[0] if head_xy is not None else 0.5 * (x[top].min() + x[top].max())
    return int(top[np.argmin(np.abs(x[top] - centre))])


def order_contour(points: np.ndarray, *, head_xy: Optional[np.ndarray] = None,
                  head_halfwidth: float = 20.0) -> np.ndarray:
    """Orient the closed contour head -> image right first (positive shoelace) and start it at the head.

    Returns
    -------
    (K, 2) float64
        The same points, rolled and possibly reversed.
    """
    if signed_area(points) < 0:
        points = points[::-1]
    start = head_start_index(points, head_xy=head_xy, head_halfwidth=head_halfwidth)
    return np.roll(points, -start, axis=0).copy()


def contour_normals(points: np.ndarray, *, step: int = 2) -> np.ndarray:
    """Rough outward unit normals of a closed contour oriented as :func:`order_contour` leaves it.

    Parameters
    ----------
    points : (K, 2) float64
    step : int
        The tangent at ``i`` is ``points[i + step] - points[i - step]`` (cyclic).

    Returns
    -------
    (K, 2) float64
        Unit vectors ``(ty, -tx) / |t|``.
    """
    t = np.roll(points, -step, axis=0) - np.roll(points, step, axis=0)
    n = np.stack([t[:, 1], -t[:, 0]], axis=1)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    # a spike (the contour folding back on itself) has no tangent; fall back to a wider one
    bad = length[:, 0] < 1e-9
    if bad.any():
        t2 = np.roll(points, -2 * step - 1, axis=0) - np.roll(points, 2 * step + 1, axis=0)
        n[bad] = np.stack([t2[bad, 1], -t2[bad, 0]], axis=1)
        length = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.maximum(length, 1e-12)


def refine_subpixel(points: np.ndarray, normals: np.ndarray, alpha: np.ndarray, *, level: float = 127.0 / 255.0,
                    reach: float = 1.5, step: float = 0.125) -> np.ndarray:
    """Move each contour point along its normal to where the smoothed alpha crosses ``level``.

    Parameters
    ----------
    points, normals : (K, 2) float64
    alpha : (H, W) float32
        Smoothed alpha.
    reach : float
        Farthest move in pixels; points without a crossing within it stay.
    step : float
        Sampling step along the normal, pixels (linear interpolation between).

    Returns
    -------
    (K, 2) float64
    """
    ts = np.arange(-reach, reach + 1e-9, step)
    samples = points[:, None, :] + ts[None, :, None] * normals[:, None, :]
    mx = samples[..., 0].astype(np.float32)
    my = samples[..., 1].astype(np.float32)
    vals = cv2.remap(alpha.astype(np.float32), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE) - level
    # a crossing between ts[m] and ts[m+1] (alpha falls outward); take the one nearest t = 0
    s0, s1 = vals[:, :-1], vals[:, 1:]
    cross = (s0 >= 0) & (s1 < 0)
    frac = s0 / np.where(cross, s0 - s1, 1.0)
    tc = ts[:-1][None, :] + frac * step
    dist = np.where(cross, np.abs(tc), np.inf)
    m = np.argmin(dist, axis=1)
    rows = np.arange(len(points))
    ok = np.isfinite(dist[rows, m])
    t = np.where(ok, tc[rows, m], 0.0)
    return points + t[:, None] * normals
