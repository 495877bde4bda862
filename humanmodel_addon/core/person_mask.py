"""The person's pixels from depth alone, for sources without body tracking (open drivers, recordings).

The Kinect SDK labels the tracked person's depth pixels; libfreenect, TUM RGB-D
and fakenect recordings do not. For one person standing in front of the sensor
on a floor (the capture setting of §6.1), the person is found in the depth
image: the floor plane is fitted (RANSAC over the lower image rows, a plane
roughly perpendicular to the image's vertical) and removed, the remaining
pixels are split wherever depth jumps, and each region is measured in metres.
The person is a region clear of the image's top and side edges (poles, door
frames and walls run into them), of a person's height and width, not a solid
block (furniture), standing on the floor; the skeleton chooses among several
when there is one, else the nearest (a second person stands further back).

Frames: depth image ``[row, column]``, millimetres (0 = none); 3D points in
the depth camera frame (OpenCV axes, metres).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional

import cv2
import numpy as np

from .camera import back_project, project_points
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
    height_range_m, width_range_m : (float, float)
        A person's extent in 3D, along the floor's normal and across it
        (0.8-2.5 m: the plausible heights; up to 2.5 m wide with arms held out).
    max_fill : float
        A region filling more of its bounding box than this is a solid block (a cabinet, a box).
    max_above_floor_m : float
        A person's lowest point is at most this far above the floor plane.
    edge_margin_px : int
        A region within this many pixels of the image's top, left or right edge
        touches it (poles, door frames, walls; a person is fully in view).
    min_relief_m : float
        A person's body is curved: the RMS distance of a region's points from
        their best-fitting plane is at least this (persons 2.7-6.0 cm on the
        tuning scenes; the flat faces of walls, doors, boards and cabinets
        0-1.6 cm).
    sole_step_m : float
        The feet's lowest ``floor_band_m`` lie in the floor's band and are cut
        with it; they are put back column by column below the person's lowest
        pixel, for as many rows as the band is tall there, while the depth
        steps by less than this from the pixel above (the foot's front is
        upright; 0 keeps the cut).
    """

    depth_range_m: tuple = (0.8, 4.0)
    depth_jump_m: float = 0.05
    floor_band_m: float = 0.03
    floor_rows_fraction: float = 0.35
    min_height_fraction: float = 0.4
    ransac_iterations: int = 200
    seed: int = 0
    height_range_m: tuple = (0.8, 2.5)
    width_range_m: tuple = (0.25, 2.5)
    max_fill: float = 0.8
    max_above_floor_m: float = 0.3
    edge_margin_px: int = 2
    sole_step_m: float = 0.03
    min_relief_m: float = 0.02


def _points(depth_m: np.ndarray, k) -> np.ndarray:
    """(h, w, 3) float64: every depth pixel back-projected (camera.back_project, the depth camera's pinhole)."""
    h, w = depth_m.shape
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    return back_project(np.column_stack([xs.ravel(), ys.ravel()]), depth_m.ravel(), k.matrix()).reshape(h, w, 3)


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
    if len(cand) > 20000:  # hypotheses are scored on a random subset: the same plane, a tenth of the work
        cand = cand[rng.choice(len(cand), 20000, replace=False)]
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


@dataclasses.dataclass(frozen=True)
class Region:
    """One candidate region of the depth image, measured in metres.

    Attributes
    ----------
    label : int
        Its label in the connected-component image.
    pixels : int
    depth_m : float
        Median depth.
    height_m, width_m : float
        Extent along the floor's normal (the camera's vertical without a
        floor) and across it, in 3D.
    fill : float
        Pixels over the bounding box's pixels (a box of furniture fills it, a person does not).
    edges : tuple of str
        Image edges the region touches (``"top"``, ``"left"``, ``"right"``, ``"bottom"``).
    above_floor_m : float
        Height of its lowest point above the floor plane (NaN without a floor).
    relief_m : float
        RMS distance of its points from their best-fitting plane (a flat surface is near 0).
    joints_inside : float
        Fraction of the skeleton's projected joints inside it (NaN without a skeleton).
    problem : str
        Why it is not a person ("" when it is person-like).
    """

    label: int
    pixels: int
    depth_m: float
    height_m: float
    width_m: float
    fill: float
    edges: tuple
    above_floor_m: float
    relief_m: float
    joints_inside: float
    problem: str


def _measure(lab: int, labels: np.ndarray, stats, pts: np.ndarray, plane, joint_px, params: PersonMaskParams,
             shape) -> Region:
    h, w = shape
    x0, y0 = stats[lab, cv2.CC_STAT_LEFT], stats[lab, cv2.CC_STAT_TOP]
    bw, bh = stats[lab, cv2.CC_STAT_WIDTH], stats[lab, cv2.CC_STAT_HEIGHT]
    sub = labels[y0:y0 + bh, x0:x0 + bw] == lab
    p = pts[y0:y0 + bh, x0:x0 + bw][sub]
    margin = params.edge_margin_px
    edges = tuple(name for name, touches in (("top", y0 < margin), ("left", x0 < margin),
                                             ("right", x0 + bw > w - margin), ("bottom", y0 + bh > h - margin))
                  if touches)
    if plane is not None:
        n, d = plane
        up = -n if n[1] > 0 else n  # the floor normal pointing up (camera y points down)
        heights = p @ up + (d if n[1] <= 0 else -d)
        lo, hi = np.percentile(heights, [1, 99])
        above = float(lo)
        across_axis = np.cross(up, [0.0, 0.0, 1.0])
        across_axis /= max(np.linalg.norm(across_axis), 1e-9)
    else:
        lo, hi = np.percentile(-p[:, 1], [1, 99])
        above = math.nan
        across_axis = np.array([1.0, 0.0, 0.0])
    across = p @ across_axis
    a_lo, a_hi = np.percentile(across, [1, 99])
    inside = math.nan
    if joint_px is not None and len(joint_px):
        u, v = joint_px[:, 0], joint_px[:, 1]
        ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        hit = np.zeros(len(u), bool)
        hit[ok] = labels[v[ok], u[ok]] == lab
        inside = float(hit.mean())
    q = p if len(p) <= 5000 else p[np.random.default_rng(params.seed).choice(len(p), 5000, replace=False)]
    relief = float(np.linalg.svd(q - q.mean(axis=0), compute_uv=False)[-1] / math.sqrt(len(q)))
    region = Region(label=lab, pixels=int(stats[lab, cv2.CC_STAT_AREA]), depth_m=float(np.median(p[:, 2])),
                    height_m=float(hi - lo), width_m=float(a_hi - a_lo), fill=float(sub.mean()), edges=edges,
                    above_floor_m=above, relief_m=relief, joints_inside=inside, problem="")
    return dataclasses.replace(region, problem=_why_not_a_person(region, params, floor=plane is not None))


def _why_not_a_person(r: Region, params: PersonMaskParams, *, floor: bool) -> str:
    lo_h, hi_h = params.height_range_m
    lo_w, hi_w = params.width_range_m
    sides = [e for e in r.edges if e != "bottom" or not floor]
    if sides:
        return f"touches the image's {' and '.join(sides)} edge{'s' if len(sides) > 1 else ''}"
    if not lo_h <= r.height_m <= hi_h:
        return f"is {r.height_m:.2f} m tall (a person is {lo_h:g}-{hi_h:g} m)"
    if not lo_w <= r.width_m <= hi_w:
        return f"is {r.width_m:.2f} m wide (a person is {lo_w:g}-{hi_w:g} m)"
    if r.fill > params.max_fill:
        return f"fills {100 * r.fill:.0f}% of its bounding box (a solid block, not a person's outline)"
    if floor and r.above_floor_m > params.max_above_floor_m:
        return f"floats {r.above_floor_m:.2f} m above the floor (a person stands on it)"
    if r.relief_m < params.min_relief_m:
        return (f"is flat (its points lie within {100 * r.relief_m:.1f} cm of a plane: a wall, a door or a board; "
                "a person's body is curved)")
    return ""


def find_regions(capture: Capture, *, params: PersonMaskParams = PersonMaskParams()) -> tuple:
    """Split the depth image into surfaces and measure each (see :class:`Region`).

    Returns
    -------
    labels : (h, w) int32
        Connected-component labels of the smooth, non-floor pixels in range (0 = none).
    regions : list of Region
        Those at least ``min_height_fraction`` of the image tall, largest first.
    valid : (h, w) bool
        Pixels in range and off the floor.
    plane : (normal (3,), offset) or None
        The floor.
    """
    if capture.calibration is None:
        raise HumanModelError("finding the person in the depth image needs the depth camera's intrinsics "
                              "(the capture's calibration)")
    k = capture.calibration.depth
    z = capture.depth.astype(np.float64) / 1000.0
    lo, hi = params.depth_range_m
    valid = (z >= lo) & (z <= hi)
    pts = _points(z, k)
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
    joint_px = None
    joints = capture.joints
    if joints is not None:
        used = (joints.states != 0) & np.all(np.isfinite(joints.positions), axis=1) & (joints.positions[:, 2] > 0)
        if used.any():
            q = joints.positions[used]
            joint_px = np.rint(project_points(q, k.matrix())).astype(int)
    h = z.shape[0]
    tall = [lab for lab in range(1, count) if stats[lab, cv2.CC_STAT_HEIGHT] >= params.min_height_fraction * h]
    regions = [_measure(lab, labels, stats, pts, plane, joint_px, params, z.shape) for lab in tall]
    regions.sort(key=lambda r: -r.pixels)
    return labels, regions, valid, plane


def choose_person(regions) -> Optional[Region]:
    """The person among the candidate regions, or None.

    With a skeleton, the person-like region holding most of its joints;
    otherwise the nearest person-like region (a second person further back
    loses, as in the capture setting of §6.1 the participant stands nearest).
    """
    people = [r for r in regions if not r.problem]
    if not people:
        return None
    with_joints = [r for r in people if np.isfinite(r.joints_inside) and r.joints_inside >= 0.5]
    if with_joints:
        return max(with_joints, key=lambda r: (r.joints_inside, -r.depth_m))
    return min(people, key=lambda r: r.depth_m)


def estimate_body_mask(capture: Capture, *, params: PersonMaskParams = PersonMaskParams()) -> np.ndarray:
    """The person's depth pixels, (h, w) bool over the depth image.

    The depth image is split into surfaces (:func:`find_regions`); a region
    is person-like when it is clear of the image's top and side edges, 0.8-2.5 m
    tall and 0.25-2.5 m wide in 3D, not a solid block, not flat, and stands on the floor
    plane when one is found (:func:`_why_not_a_person`). Among those the
    skeleton, when the capture has one, or else nearness chooses
    (:func:`choose_person`). Poles, door frames and walls touch the image's
    edges; furniture is too small or too solid; a second person is further back.

    Raises
    ------
    HumanModelError
        No depth intrinsics, or no person-like region (the message lists what
        was found and why each is not a person).
    """
    labels, regions, valid, plane = find_regions(capture, params=params)
    best = choose_person(regions)
    if best is None:
        found = "; ".join(f"a region {r.depth_m:.1f} m away that {r.problem}" for r in regions[:4])
        raise HumanModelError("no standing person found in the depth image: expected one person 0.8-4 m from the "
                              "sensor, fully in view and standing on the floor"
                              + (f" (found {found})" if found else " (nothing tall enough in range)"))
    z = capture.depth.astype(np.float64) / 1000.0
    mask = labels == best.label
    # the jump-split pixels along the person's own edge go back to the person
    grown = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    near = valid & grown & (np.abs(np.where(valid, z, 0) - best.depth_m) < 0.5)
    mask = mask | near
    if plane is not None and params.sole_step_m > 0:
        mask = _restore_soles(mask, z, capture.calibration.depth.fy, params)
    return mask


def _restore_soles(mask: np.ndarray, z: np.ndarray, fy: float, params: PersonMaskParams) -> np.ndarray:
    """The person's mask with the bottom of the feet the floor's band cut put back (see ``sole_step_m``).

    Parameters
    ----------
    mask : (h, w) bool
        The person, without the floor's band.
    z : (h, w) float64
        Depth, metres (0 = none).
    fy : float
        The depth camera's vertical focal length, pixels.
    """
    h, w = mask.shape
    has = mask.any(axis=0)
    lowest = np.where(has, h - 1 - np.argmax(mask[::-1], axis=0), -1)
    ys, _ = np.nonzero(mask)
    feet = has & (lowest >= ys.min() + 0.85 * (ys.max() - ys.min()))  # columns of the feet, not of the hands
    out = mask.copy()
    cols = np.nonzero(feet)[0]
    for x in cols:
        y = lowest[x]
        prev = z[y, x]
        if prev <= 0:
            continue
        for k in range(1, int(math.ceil(params.floor_band_m * fy / prev)) + 2):
            if y + k >= h:
                break
            cur = z[y + k, x]
            if cur <= 0 or abs(cur - prev) > params.sole_step_m:
                break
            out[y + k, x] = True
            prev = cur
    return out


def with_estimated_body_mask(capture: Capture, *, params: PersonMaskParams = PersonMaskParams()) -> Capture:
    """The capture with a body mask from depth when it has none."""
    if capture.body_index is not None:
        return capture
    return dataclasses.replace(capture, body_index=estimate_body_mask(capture, params=params))
