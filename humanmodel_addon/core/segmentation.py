"""Contour segmentation into eight body-part paths (dissertation §5.3.1).

Three steps: resample the ordered contour at a fixed interval (§5.3.1.1);
remove the head, hand and foot points and cut the rest into five paths by the
skeleton (§5.3.1.2); split the three paths that hold an armpit or the crotch at
that corner with the adapted IStraw (§5.3.1.3), giving eight paths.

Distances in pixels
-------------------
The dissertation's constants (3 px interval, 80 px around the head, 50 px
around hands and feet) hold for its participants at one distance from one
Kinect. Here they are metric lengths seen at a *reference* distance with a
*reference* focal length: ``REFERENCE_DEPTH_M`` = 2.5 m (the distance at which
a standing adult fills the Kinect v1's 43.5° vertical field of view with a
margin, as in the dissertation's captures) and ``REFERENCE_FOCAL_PX`` = 525 px
(the Kinect v1 color camera). A capture at depth z with focal length f scales
every constant by ``(f / 525) * (2.5 / z)``, so the interval stays ≈ 14 mm on
the body and the head radius ≈ 0.38 m at any distance; at the reference the
dissertation's pixel values come out unchanged.

Conventions: pixels ``(x, y)``, origin top-left, y down. The contour runs from
the head toward the image's right first, i.e. down the person's LEFT side
(a camera facing the person sees their left on the image's right), so the
paths come in the order of ``PATH_NAMES``.
"""
from __future__ import annotations

import dataclasses
from typing import Mapping

import numpy as np

from .body_parts import CONTOUR_ORDER, PART_JOINTS, PART_LABELS
from .contour import contour_normals
from .corners import SingleCornerParams, estimate_jitter, find_single_corner, smooth_along_path
from .errors import HumanModelError

REFERENCE_DEPTH_M = 2.5
REFERENCE_FOCAL_PX = 525.0
#: How far along the contour into the head's stretch a neck path may reach for the side of the neck
#: (:func:`neck_sides`), and how near the neck→head joints' line that side is, pixels at the reference
#: (47 cm and 9.5 cm on the body).
NECK_SEARCH_PX = 100.0
NECK_HALF_WIDTH_PX = 20.0

#: The five skeleton paths of §5.3.1.2, in contour order.
SKELETON_PATHS = ("neck_to_left_wrist", "left_wrist_to_left_ankle", "left_ankle_to_right_ankle",
                  "right_ankle_to_right_wrist", "right_wrist_to_neck")

#: The eight paths after the corner split of §5.3.1.3, in contour order.
PATH_NAMES = ("neck_to_left_wrist", "left_wrist_to_left_armpit", "left_armpit_to_left_ankle",
              "left_ankle_to_crotch", "crotch_to_right_ankle", "right_ankle_to_right_armpit",
              "right_armpit_to_right_wrist", "right_wrist_to_neck")

#: Which skeleton path holds which corner.
CORNER_OF_PATH = {1: "left_armpit", 2: "crotch", 3: "right_armpit"}

#: The five skeleton paths in the user's words, and what usually makes each one fail on a capture.
PATH_WORDS = {
    "neck_to_left_wrist": ("the outline from the neck over the left shoulder to the left hand",
                           "the left arm seems to be held against the body or in front of it"),
    "left_wrist_to_left_ankle": ("the outline of the left side, from the left hand to the left foot",
                                 "the left arm seems to touch the body"),
    "left_ankle_to_right_ankle": ("the outline between the feet",
                                  "the legs seem to be together"),
    "right_ankle_to_right_wrist": ("the outline of the right side, from the right foot to the right hand",
                                   "the right arm seems to touch the body"),
    "right_wrist_to_neck": ("the outline from the right hand over the right shoulder to the neck",
                            "the right arm seems to be held against the body or in front of it"),
}

#: What the user can do about a capture whose outline cannot be cut into the body parts.
POSE_ADVICE = "capture again in the pose the template shows: arms held out from the body, legs apart"

#: End parts removed from the contour, in the order the walk meets them, with
#: the joint they are measured from and the joint giving their direction.
END_PARTS = tuple((part, *PART_JOINTS[part]) for part in CONTOUR_ORDER)

#: Joints the segmentation needs.
REQUIRED_JOINTS = tuple(sorted({j for _, a, b in END_PARTS for j in (a, b)}))


@dataclasses.dataclass(frozen=True)
class SegmentationParams:
    """Parameters of §5.3.1, in pixels at the reference distance (see the module docstring).

    Attributes
    ----------
    interval_px : float
        Resampling interval (3 px, §5.3.1.1).
    head_radius_px : float
        Contour points nearer the neck than this, in the head's direction, are
        the head (80 px, §5.3.1.2).
    hand_foot_radius_px : float
        The same for hands (from the wrist) and feet (from the ankle) (50 px).
    reference_depth_m, reference_focal_px : float
        Where the pixel constants hold as printed.
    part_exit_run : int
        An end part ends at the first run of this many consecutive points
        outside it; 1 is the dissertation's literal rule, 2 ignores a single
        noisy point inside a hand or foot.
    corner_smoothing : float
        Jittered outlines (issue 23; a traced or hand-corrected outline, a
        noisy matte): the adapted IStraw of §5.3.1.3 reads its straws on a
        copy of the resampled contour smoothed along its length with σ =
        this × the contour's own jitter (:func:`contour_jitter`); the corner
        index still refers to the unsmoothed points. A clean outline's
        jitter is a few hundredths of a pixel and so is the smoothing; 0
        gives the dissertation's rule. 16 was chosen on the tuning
        population with the tuning hand of ``scripts/hand_strokes.py``
        (8 leaves 2 px jitter's corners 3-6 intervals off, 24 moves them
        along the notch).
    clean_jitter_px : float
        A contour whose jitter is below this (pixels) is not smoothed at
        all: a clean outline (the simulator's true contours measure about
        0.04 px, the shipped template's rendered one 0.07 px; 1 px of hand
        jitter reads 0.14 px) keeps the dissertation's rule exactly, and
        with it the template's anchor sets.
    corner : SingleCornerParams
        The adapted IStraw of §5.3.1.3.
    """

    interval_px: float = 3.0
    head_radius_px: float = 80.0
    hand_foot_radius_px: float = 50.0
    reference_depth_m: float = REFERENCE_DEPTH_M
    reference_focal_px: float = REFERENCE_FOCAL_PX
    part_exit_run: int = 2
    corner_smoothing: float = 16.0
    clean_jitter_px: float = 0.1
    corner: SingleCornerParams = SingleCornerParams()


@dataclasses.dataclass(frozen=True)
class Segmentation:
    """The contour cut into eight body-part paths.

    Attributes
    ----------
    points : (M, 2) float64
        The resampled contour, ``(x, y)`` pixels, from the head around.
    normals : (M, 2) float64
        Unit outward normals at ``points``.
    labels : (M,) int8
        Path index 0..7 (``PATH_NAMES``) of each point; -1 for removed
        head/hand/foot points.
    paths : tuple of 8 (n_k,) int64 arrays
        Indices into ``points`` of each path, in contour order.
    corners : dict of str to int
        ``left_armpit``, ``crotch``, ``right_armpit``: index into ``points``.
    scale : float
        Pixel scale applied to the constants (1 at the reference distance).
    interval : float
        The resampling interval actually used, pixels.
    warnings : tuple of str
        What the segmentation had to work around (a hand or foot missing).
    """

    points: np.ndarray
    normals: np.ndarray
    labels: np.ndarray
    paths: tuple
    corners: dict
    scale: float
    interval: float
    warnings: tuple = ()

    def path_points(self, k: int) -> np.ndarray:
        """(n_k, 2) points of path ``k``."""
        return self.points[self.paths[k]]

    def corner_xy(self, name: str) -> np.ndarray:
        """(2,) pixel position of a found corner."""
        return self.points[self.corners[name]]


def pixel_scale(depth_m: float, focal_px: float, *, params: SegmentationParams = SegmentationParams()) -> float:
    """Factor turning the reference-distance pixel constants into pixels at ``depth_m`` with ``focal_px``."""
    if not (np.isfinite(depth_m) and depth_m > 0):
        raise HumanModelError(f"the person's depth must be a positive distance in metres, got {depth_m}")
    return (focal_px / params.reference_focal_px) * (params.reference_depth_m / depth_m)


def resample_closed(points: np.ndarray, spacing: float) -> np.ndarray:
    """Points every ``spacing`` along a closed polyline, starting at its first point.

    Parameters
    ----------
    points : (K, 2) float64
        Closed contour (the last point links back to the first).
    spacing : float
        Arc-length interval, pixels.

    Returns
    -------
    (M, 2) float64
    """
    closed = np.vstack([points, points[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    total = arc[-1]
    if total <= spacing * 3:
        raise HumanModelError(f"the contour is {total:.1f} px long; expected a person's outline")
    s = np.arange(0.0, total - 0.5 * spacing, spacing)
    return np.stack([np.interp(s, arc, closed[:, 0]), np.interp(s, arc, closed[:, 1])], axis=1)


def _around(points: np.ndarray, pad: int) -> np.ndarray:
    """The closed contour with ``pad`` points of its other end on each side (an open path to smooth along)."""
    return np.vstack([points[len(points) - pad:], points, points[:pad]])


def contour_jitter(points: np.ndarray, interval: float) -> float:
    """Per-axis jitter RMS (pixels) of a closed, evenly resampled contour (``corners.estimate_jitter``).

    What smoothing along the contour at one resampling interval removes, robustly (its lower quartile, so the
    armpits, crotch, hands and feet do not count as jitter).
    """
    pad = min(len(points), 16)
    ring = _around(points, pad)
    return estimate_jitter(ring, interval, keep=slice(pad, pad + len(points)))


def smooth_closed(points: np.ndarray, sigma: float) -> np.ndarray:
    """A closed contour smoothed along its length (``corners.smooth_along_path``), one point per point."""
    if not sigma > 0:
        return points
    step = float(np.median(np.linalg.norm(np.diff(points, axis=0), axis=1)))
    pad = min(len(points), int(np.ceil(3 * sigma / max(step, 1e-9))) + 1)
    return smooth_along_path(_around(points, pad), sigma)[pad:pad + len(points)]


def end_part_masks(points: np.ndarray, joints_xy: Mapping[str, np.ndarray], scale: float,
                    params: SegmentationParams) -> np.ndarray:
    """(5, M) bool: which resampled points lie on each end part (§5.3.1.2)."""
    masks = np.zeros((len(END_PARTS), len(points)), bool)
    for k, (part, base, tip) in enumerate(END_PARTS):
        origin = np.asarray(joints_xy[base], np.float64)
        direction = np.asarray(joints_xy[tip], np.float64) - origin
        radius = (params.head_radius_px if part == "head" else params.hand_foot_radius_px) * scale
        rel = points - origin
        masks[k] = (np.linalg.norm(rel, axis=1) < radius) & (rel @ direction > 0)
    return masks


def _tip_runs(points: np.ndarray, masks: np.ndarray, joints_xy: Mapping[str, np.ndarray]) -> np.ndarray:
    """``masks`` with each hand and foot cut to its one stretch of the contour: the run through its tip.

    Within a hand's radius of its wrist the contour can pass more than once: a hand hanging beside the thigh
    brings the thigh's outline within reach, and the walk of :func:`skeleton_paths` would take the thigh for the
    hand and cut the side's path there (the armpit then falls on the next path and the capture is refused as
    an arm touching the body). Of the part's runs of consecutive contour points, the one holding the point
    nearest the part's own joint (the hand's, the foot's) is the part; the head is kept as it is.
    """
    out = masks.copy()
    m = len(points)
    for k, (part, base, tip) in enumerate(END_PARTS):
        if part == "head" or not masks[k].any():
            continue
        inside = np.flatnonzero(masks[k])
        start = int(inside[np.argmin(np.linalg.norm(points[inside] - np.asarray(joints_xy[tip], np.float64), axis=1))])
        run = np.zeros(m, bool)
        for step in (1, -1):  # out from the tip both ways, around the closed contour
            i = start if step == 1 else (start - 1) % m
            while masks[k, i] and not run[i]:
                run[i] = True
                i = (i + step) % m
        out[k] = run
    return out


def skeleton_paths(points: np.ndarray, joints_xy: Mapping[str, np.ndarray], scale: float, *,
                   params: SegmentationParams = SegmentationParams(),
                   warnings: list | None = None) -> list[np.ndarray]:
    """The five paths of §5.3.1.2 as index arrays into ``points``.

    The walk starts on the head (the contour's start) and tests each point only
    against the *next* end part in contour order — head, left hand, left foot,
    right foot, right hand, head — so a point can never jump to a part that is
    not adjacent (the continuity rules of §5.3.1.2). A hand or foot missing
    from the contour does not stop the walk: the path is cut at the contour
    point nearest that part's joint, and a warning says so.
    """
    missing = [j for j in REQUIRED_JOINTS if j not in joints_xy or not np.all(np.isfinite(joints_xy[j]))]
    if missing:
        raise HumanModelError(f"contour segmentation needs the joints {missing}; the capture's skeleton lacks them")
    masks = _tip_runs(points, end_part_masks(points, joints_xy, scale, params), joints_xy)
    m = len(points)
    i = 0
    while i < m and masks[0, i]:  # the contour starts on the head
        i += 1
    if i == 0:
        raise HumanModelError("the person's outline does not start at the head: the head was not found where the "
                              "skeleton puts it (is the person facing the camera and fully in view?)")
    paths = []
    for k in range(len(SKELETON_PATHS)):
        nxt = (k + 1) % len(END_PARTS)
        start = i
        while i < m and not masks[nxt, i]:
            i += 1
        if i >= m and nxt != 0:
            # The part is not on the contour (a hand or foot lost in the matte, or
            # hidden against the body): cut at the contour point nearest its joint.
            base = np.asarray(joints_xy[END_PARTS[nxt][1]], np.float64)
            rest = np.arange(start, m)
            i = int(rest[np.argmin(np.linalg.norm(points[rest] - base, axis=1))])
            if warnings is not None:
                warnings.append(f"the {PART_LABELS[END_PARTS[nxt][0]]} is not on the contour; "
                                f"cut at the point nearest the {END_PARTS[nxt][1]} joint")
            paths.append(np.arange(start, i))
            continue
        paths.append(np.arange(start, i))
        if nxt == 0:
            break
        run = 0
        while i < m and run < params.part_exit_run:  # skip the end part
            run = run + 1 if not masks[nxt, i] else 0
            i += 1
        i -= run
    for name, path in zip(SKELETON_PATHS, paths):
        if len(path) < 2 * params.corner.window + 2:
            what, why = PATH_WORDS[name]
            raise HumanModelError(f"{what} is too short to be matched to the template "
                                  f"({len(path)} points, at least {2 * params.corner.window + 2} needed): "
                                  f"{why}; {POSE_ADVICE}")
    return paths


def neck_sides(points: np.ndarray, five: list, joints_xy: Mapping[str, np.ndarray], *, limit: int,
               half_width: float) -> list:
    """The five paths with the two neck paths reaching back over the shoulders to the sides of the neck.

    The head's stretch of §5.3.1.2 is the points near the neck joint on the
    head's side of it; when the sensor's neck joint sits below the line of the
    shoulders the stretch runs out along them (4-9 cm on 3 of 10 tuning
    participants), and the neck's anchors, pinned to the path's first point,
    pull the neck onto the shoulder (the flap from neck to shoulder). Each
    neck path is extended into the stretch, at most ``limit`` points, up to
    the first point within ``half_width`` of the neck→head joints' line where
    the outline runs more up than across (the side of the neck; on a shoulder
    it runs across). No such point within reach leaves the path as it was.
    """
    m = len(points)
    first, last = five[0], five[-1]
    neck = np.asarray(joints_xy["ShoulderCenter"], np.float64)
    axis = np.asarray(joints_xy["Head"], np.float64) - neck
    norm = float(np.linalg.norm(axis))
    if limit <= 0 or norm < 1e-9:
        return five
    across = np.array([-axis[1], axis[0]]) / norm

    def neck_side(i: int) -> bool:
        d = points[(i + 2) % m] - points[(i - 2) % m]
        return abs(d[1]) > abs(d[0]) and abs((points[i] - neck) @ across) < half_width

    def reach(start: int, step: int) -> list:
        out, i = [], start
        if neck_side(start):
            return out
        for _ in range(limit):
            i = (i + step) % m
            if i in (int(last[-1]), int(first[0])):
                return []
            if neck_side(i):
                return out
            out.append(i)
        return []

    out = list(five)
    out[0] = np.concatenate([np.asarray(reach(int(first[0]), -1)[::-1], np.int64), first])
    out[-1] = np.concatenate([last, np.asarray(reach(int(last[-1]), +1), np.int64)])
    return out


def segment_contour(contour: np.ndarray, joints_xy: Mapping[str, np.ndarray], *, scale: float = 1.0,
                    params: SegmentationParams = SegmentationParams()) -> Segmentation:
    """Segment an ordered closed contour into the eight paths of §5.3.1.

    Parameters
    ----------
    contour : (K, 2) float64
        Closed contour in ``(x, y)`` pixels, starting on the head and running
        toward the image's right first.
    joints_xy : mapping of joint name to (2,) float
        Projected joints in the same image (``segmentation.REQUIRED_JOINTS``).
    scale : float, keyword-only
        :func:`pixel_scale` of the capture (1 at the reference distance).

    Raises
    ------
    HumanModelError
        A required joint is missing, an end part is not found, a path is too
        short, or a path holds no corner.
    """
    contour = np.asarray(contour, np.float64)
    if contour.ndim != 2 or contour.shape[1] != 2 or not np.all(np.isfinite(contour)):
        raise HumanModelError(f"the contour must be a finite (K, 2) array of pixels, got shape {contour.shape}")
    interval = params.interval_px * scale
    points = resample_closed(contour, interval)
    normals = contour_normals(points, step=1)
    warnings: list[str] = []
    five = skeleton_paths(points, joints_xy, scale, params=params, warnings=warnings)
    five = neck_sides(points, five, joints_xy, limit=round(NECK_SEARCH_PX * scale / interval),
                      half_width=NECK_HALF_WIDTH_PX * scale)

    # the corner finder's straws on the contour smoothed at its own jitter (a clean outline: all but unchanged)
    jitter = contour_jitter(points, interval) if params.corner_smoothing > 0 else 0.0
    straw_points = smooth_closed(points, params.corner_smoothing * jitter if jitter >= params.clean_jitter_px else 0.0)
    paths, corners = [], {}
    for k, path in enumerate(five):
        if k in CORNER_OF_PATH:
            try:
                c = find_single_corner(straw_points[path], params=params.corner)
            except HumanModelError as err:
                what, why = PATH_WORDS[SKELETON_PATHS[k]]
                raise HumanModelError(f"no {CORNER_OF_PATH[k].replace('_', ' ')} was found on {what}: {why} "
                                      f"(the outline has no clear corner there); {POSE_ADVICE}") from err
            corners[CORNER_OF_PATH[k]] = int(path[c])
            paths += [path[:c + 1], path[c:]]  # the corner point ends one path and starts the next
        else:
            paths.append(path)
    crotch_y = points[corners["crotch"], 1]
    for side in ("left", "right"):
        if points[corners[f"{side}_armpit"], 1] >= crotch_y:  # image y grows downward
            raise HumanModelError(
                f"the {side} armpit would lie below the crotch on the person's outline: the outline of the {side} "
                f"side is broken (part of the {side} leg or arm is missing from the silhouette, or the {side} arm "
                f"touches the body); check that the whole person stands clear of the background and "
                f"{POSE_ADVICE}")
    labels = np.full(len(points), -1, np.int8)
    for k, path in enumerate(paths):
        labels[path] = k
    for name, idx in corners.items():  # a corner belongs to the path it ends
        labels[idx] = PATH_NAMES.index({"left_armpit": "left_wrist_to_left_armpit", "crotch": "left_ankle_to_crotch",
                                         "right_armpit": "right_ankle_to_right_armpit"}[name])
    return Segmentation(points=points, normals=normals, labels=labels, paths=tuple(paths), corners=corners,
                        scale=scale, interval=interval, warnings=tuple(warnings))


def require_enough_points(segmentation: Segmentation, anchor_counts: np.ndarray) -> None:
    """Each path needs at least as many resampled points as its anchor set (§5.3.1.1).

    Raises
    ------
    HumanModelError
        Naming the first path that is too short.
    """
    for k, (path, n) in enumerate(zip(segmentation.paths, anchor_counts)):
        if len(path) < n:
            raise HumanModelError(
                f"the outline of the {PATH_NAMES[k].replace('_to_', ' to ').replace('_', ' ')} part is too short "
                f"to match the template ({len(path)} contour points for {int(n)} anchors): the person is small in "
                f"the image (stand nearer the camera) or that part is hidden; a smaller resampling interval "
                f"({segmentation.interval:.2f} px now) also helps")


def segment_capture_contour(contour: np.ndarray, capture, *,
                            params: SegmentationParams = SegmentationParams()) -> Segmentation:
    """Segment a participant's traced contour using the capture's skeleton and calibration.

    The joints are projected into the color image; the pixel scale comes from
    the mean color-camera depth of the hip and shoulder centres and the color
    camera's focal length (see the module docstring).

    Raises
    ------
    HumanModelError
        The capture has no skeleton or calibration, or a needed joint is not tracked.
    """
    from .camera import depth_points_to_color
    from .capture import NOT_TRACKED
    from .skeleton import JOINT_NAMES

    if capture.joints is None:
        raise HumanModelError("contour segmentation needs the skeleton joints; this capture has none")
    if capture.calibration is None:
        raise HumanModelError("contour segmentation needs the capture's calibration to project the joints")
    states = capture.joints.states
    untracked = [j for j in REQUIRED_JOINTS if states[JOINT_NAMES.index(j)] == NOT_TRACKED]
    if untracked:
        raise HumanModelError(f"contour segmentation needs the joints {untracked}, which are not tracked")
    xy, z = depth_points_to_color(capture.joints.positions, capture.calibration)
    joints_xy = {name: xy[i] for i, name in enumerate(JOINT_NAMES)}
    depth = float(np.mean(z[[JOINT_NAMES.index("HipCenter"), JOINT_NAMES.index("ShoulderCenter")]]))
    scale = pixel_scale(depth, float(capture.calibration.color.fx), params=params)
    return segment_contour(contour, joints_xy, scale=scale, params=params)
