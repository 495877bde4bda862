"""The person's pixels from depth alone, for sources without body tracking (open drivers, recordings).

The Kinect SDK labels the tracked person's depth pixels; libfreenect, TUM RGB-D
and fakenect recordings do not. For one person standing in front of the sensor
on a floor (the capture setting of §6.1), the person is found in the depth
image: the floor plane is fitted (RANSAC over the lower image rows, a plane
roughly perpendicular to the image's vertical) and removed, the remaining
pixels are split wherever depth jumps, and the person is the large region
nearest the sensor that stands tall in the image.

Frames: depth image ``[row, column]``, millimetres (0 = none); 3D points in
the depth camera frame (OpenCV axes, metres).
"""
from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from .capture import Capture
from .errors import HumanModelError


@dataclasses.dataclass(frozen=True)
class PersonMaskParams:
    """How the person is separated from the room.

    Attributes
    ----------
    depth_range_m : (float, float)
        Where a person can stand (the Kinect v1's 0.8–4 m).
    depth_jump_m : float
        Neighbouring pixels further apart in depth than this belong to different surfaces.
    floor_band_m : float
        Points this close to the fitted floor plane are floor.
    floor_rows_fraction : float
        The floor is looked for in this lower fraction of the image.
    min_height_fraction : float
        The person's region spans at least this fraction of the image height.
    ransac_iterations : int
    seed : int
    """

    depth_range_m: tuple = (0.8, 4.0)
    depth_jump_m: float = 0.05
    floor_band_m: float = 0.03
    floor_rows_fraction: float = 0.35
    min_height_fraction: float = 0.4
    ransac_iterations: int = 200
    seed: int = 0


def _points(depth_m: np.ndarray, fx, fy, cx, cy) -> np.ndarray:
    h, w = depth_m.shape
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    return np.stack([(xs - cx) * depth_m / fx, (ys - cy) * depth_m / fy, depth_m], axis=-1)


def floor_plane(points: np.ndarray, valid: np.ndarray, params: PersonMaskParams) -> tuple | None:
    """RANSAC plane ``n·p + d = 0`` of the floor in the lower rows, or None when there is none.

    The normal must be within 30° of the camera's vertical (its y axis), so a wall
    or the person is never taken for the floor.
    """
    h = points.shape[0]
    rows = slice(int(h * (1 - params.floor_rows_fraction)), h)
    cand = points[rows][valid[rows]]
    if len(cand) < 100:
        return None
    rng = np.random.default_rng(params.seed)
    best, best_count = None, 0
    for _ in range(params.ransac_iterations):
        a, b, c = cand[rng.choice(len(cand), 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-9:
            continue
        n = n / norm
        if abs(n[1]) < np.cos(np.radians(30)):
            continue
        d = -float(n @ a)
        count = int(np.sum(np.abs(cand @ n + d) < params.floor_band_m))
        if count > best_count:
            best, best_count = (n, d), count
    if best is None or best_count < 0.05 * len(cand):
        return None
    return best


def estimate_body_mask(capture: Capture, *, params: PersonMaskParams = PersonMaskParams()) -> np.ndarray:
    """The person's depth pixels, (h, w) bool over the depth image.

    Raises
    ------
    HumanModelError
        No depth intrinsics, or no region that looks like a standing person.
    """
    if capture.calibration is None:
        raise HumanModelError("finding the person in the depth image needs the depth camera's intrinsics "
                              "(the capture's calibration)")
    k = capture.calibration.depth
    z = capture.depth.astype(np.float64) / 1000.0
    lo, hi = params.depth_range_m
    valid = (z >= lo) & (z <= hi)
    pts = _points(z, k.fx, k.fy, k.cx, k.cy)
    plane = floor_plane(pts, valid, params)
    if plane is not None:
        n, d = plane
        valid &= np.abs(pts @ n + d) >= params.floor_band_m
    # Split the image where depth jumps: a pixel joins its right/lower neighbour only on a smooth surface.
    zz = np.where(valid, z, np.nan)
    smooth = np.ones_like(valid)
    with np.errstate(invalid="ignore"):
        smooth[:, :-1] &= ~(np.abs(np.diff(zz, axis=1)) > params.depth_jump_m)
        smooth[:-1, :] &= ~(np.abs(np.diff(zz, axis=0)) > params.depth_jump_m)
    core = valid & smooth
    count, labels, stats, _ = cv2.connectedComponentsWithStats(core.astype(np.uint8), connectivity=4)
    h = z.shape[0]
    best, best_depth = None, np.inf
    for lab in range(1, count):
        if stats[lab, cv2.CC_STAT_HEIGHT] < params.min_height_fraction * h:
            continue
        if stats[lab, cv2.CC_STAT_TOP] == 0 and stats[lab, cv2.CC_STAT_HEIGHT] >= h - 1:
            continue  # a wall spanning the whole frame, not a person inside it
        med = float(np.median(z[labels == lab]))
        if med < best_depth:
            best, best_depth = lab, med
    if best is None:
        raise HumanModelError("no standing person found in the depth image; expected one person 0.8-4 m from "
                              "the sensor, fully in view")
    mask = labels == best
    # the jump-split pixels along the person's own edge go back to the person
    grown = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    near = valid & grown & (np.abs(np.where(valid, z, 0) - best_depth) < 0.5)
    return mask | near


def with_estimated_body_mask(capture: Capture, *, params: PersonMaskParams = PersonMaskParams()) -> Capture:
    """The capture with a body mask from depth when it has none."""
    if capture.body_index is not None:
        return capture
    return dataclasses.replace(capture, body_index=estimate_body_mask(capture, params=params))
