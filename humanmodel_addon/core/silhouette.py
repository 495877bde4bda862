"""The silhouette stage: from a capture to the person's ordered contour (dissertation §3.3, §5.2.2).

Stages, each kept in the result for display:

1. rough mask (:mod:`.rough_mask`): body index mapped depth -> color, rough
   contour shift (eq. 5.1, estimated from the capture by default), registered
   depth;
2. trimap (:mod:`.trimap`): the rough edge expanded by a w x w window (w = 7),
   wider outward around the hands and feet;
3. alpha (:mod:`.matting`): global sampling matting with the depth cost
   (eq. 3.1-3.6);
4. contour (:mod:`.contour`): eq. 5.2 smoothing, threshold 127, outer contour
   from the head, down the person's left side first, with outward normals.
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import Optional

import cv2
import numpy as np

from . import contour as _contour
from .camera import depth_points_to_color
from .capture import NOT_TRACKED, Capture
from .errors import HumanModelError
from .matting import global_sampling_matting, refine_alpha
from .rough_mask import RoughMask, rough_mask
from .skeleton import JOINT_NAMES
from .trimap import make_trimap


@dataclasses.dataclass(frozen=True)
class SilhouetteParams:
    """Every parameter of the silhouette stage; defaults are the dissertation's where it gives one.

    Attributes
    ----------
    shift_r : float
        Eq. 5.1's ``r`` in pixels (4); used when ``estimate_shift`` is False.
    estimate_shift : bool
        Estimate the eq. 5.1 shift line from the capture's own color edges
        instead of a standing-target calibration (see :mod:`.rough_mask`).
    max_shift, shift_step : float
        Search range (± pixels) and step of the estimated shift.
    max_side_difference : float
        The estimated shifts of the person's two sides differ by at most this
        many pixels (eq. 5.1's ``r``, the difference the dissertation measured
        across a person; see :func:`.rough_mask.estimate_side_shifts`).
    second_person_fraction : float
        A second body-mask component this large relative to the largest is a
        second person (an error); smaller ones are islands and are dropped.
    max_hole_fraction : float
        Holes in the body mask smaller than this fraction of its area are
        filled; larger ones are real background.
    trimap_window : int
        ``w`` of §5.2.2.2 (7).
    w_c, w_s, w_d : float
        Eq. 3.5 weights, ``w_c + 2 w_s + w_d = 1`` (justified in :mod:`.matting`).
    iterations : int
        SampleMatch rounds. He et al. use 10 (the dissertation gives no
        number); 3 here: starting from the spatially closest pair (§3.3.2)
        the search has nearly converged by then, and the matting-Laplacian
        refinement (``refine``) smooths what is left. On the simulated
        benchmark population 10 rounds moved the mean Diff by 0.005 px and the
        SAD by under 1% against 5 while taking 1.6x as long; with the refinement,
        5 -> 4 -> 3 rounds gave mean Diff 0.2995 / 0.2992 / 0.2984 px on the
        tuning population and 0.3085 / 0.3084 / 0.3077 px on the evaluation
        generator's tuning seeds 3 and 5, the same number of participants with
        their largest gap within 3 px (6 and 8 / 9 / 9), 40% less search time.
    beta : float
        Eq. 3.6 window decay (0.5).
    smooth_radius : int
        Eq. 5.2 radius (5 pixels).
    smooth_sigma : float
        Eq. 5.2 sigma (1.7607).
    threshold : int
        Alpha threshold on 0..255 (127).
    normal_step : int
        Contour points either side used for the rough normal.
    head_halfwidth_m : float
        Half width in metres of the column band around the projected Head joint
        in which the contour's start (its topmost point) is searched.
    subpixel : bool
        Move each contour pixel along its normal (at most 1.5 px) to the
        threshold crossing of the smoothed alpha. Not in the dissertation,
        whose contour is whole pixels (``subpixel=False`` gives exactly that);
        on by default because pixel centres sit on average half a pixel inside
        the 0.5 iso-line of the alpha, a quantisation bias the benchmark's
        sub-pixel ground truth measures. Order, count and normals are unchanged.
    subpixel_reach : float
        The farthest a contour pixel moves to the crossing (pixels). 2.5: eq. 5.2's radius-5 smoothing
        shortens a fingertip or a toe by 2-3 px (the true matte through the same post-process loses 2.2 to
        2.8 px there), more than the 1.5 px reach of before could give back. With one round of the row
        shift, tuning population and tuning seeds 3 and 5: participants with the largest gap within 3 px
        6 -> 8 and 3 -> 4, mean Diff 0.294 -> 0.292 and 0.309 -> 0.307 px; 3.5 gave the same figures.
    subpixel_sigma, subpixel_level : float
        The sub-pixel crossing is found on the matte smoothed with a Gaussian
        of ``subpixel_sigma`` pixels (not eq. 5.2's radius-5 window, whose
        iso-line moves inward on curved outlines), at ``subpixel_level``: the
        global-sampling matte under-estimates alpha on soft edges, and 0.484
        cancels that on average (tuned on ``scripts/simulate.py --seed 7``
        participants with photo backgrounds, with ``depth_floor``: mean signed
        bias -0.076 px at 0.498 on eq. 5.2's alpha without the floor, -0.001 px
        here; Diff 0.439 -> 0.399 px).
    keep_depth_parts : bool
        Never let the matte cut a part the depth sees (not in the dissertation):
        where the rough mask, eroded by ``depth_core_px``, stands at least
        ``depth_gap_m`` in front of the background around it, the person is
        certain; a certain piece of at least ``lost_part_px`` pixels that the
        thresholded matte left out (a skin-coloured hand over a skin-coloured
        background) is put back with the rough mask's outline from it out to
        its tips, and a warning names the part.
    depth_floor : bool
        With ``keep_depth_parts``: the matte is also raised to 1 on every
        depth-certain pixel, so the outline never bites deeper into the person
        than ``depth_core_px`` inside the rough mask where the depth separates
        them from the background (skin-coloured legs over a skin-coloured wall).
    end_band_m, end_region_m : float
        Within ``end_region_m`` of the hand and foot joints the trimap's unknown
        band reaches ``end_band_m`` outward from the rough edge (metres at the
        person's depth; not in the dissertation): the depth sensor's mask loses
        fingertips and toes first, and beyond the band the matte can never
        find them. 0 keeps the dissertation's band everywhere. 2 cm was chosen
        on ``scripts/simulate.py --seed 8 --no-photos`` participants (largest
        contour gap 18.6 -> 5.5 px, Diff not worse; 4 cm let the matte wander).
    depth_core_px, depth_gap_m, lost_part_px
        See ``keep_depth_parts``.
    lost_part_beyond_px : float
        A certain piece outside the matte counts as a lost part only when it
        reaches this far (pixels) beyond the matte's edge; thinner slivers
        along the outline are the matte and the rough mask disagreeing on the edge.
    lost_part_reach_px : int
        How far from a lost piece (pixels, inside the rough mask) the rough
        mask is put back: far enough for fingertips beyond the certain core.
    refine : bool
        Smooth the sampled matte with the matting Laplacian, global sampling's
        own post-process (He et al. refine the per-pixel alphas of the chosen
        pairs with a confidence-weighted matting-Laplacian energy; see
        :func:`.matting.refine_alpha`). The dissertation does not say whether
        it kept that step. Each pixel's sampled alpha weighs
        ``refine_weight * exp(-cost / refine_cost_scale)`` against its
        neighbours: ``refine_cost_scale`` 0.0235 is the public ports' 6 grey
        levels (``exp(-cost / 6)`` on 0..255 colours). On the tuning seeds 3
        and 5 of the evaluation generator (``scripts/simulate.py --preset
        evaluation`` physics, tuning photographs) mean Diff 0.558 -> 0.399 and
        0.380 -> 0.289 px; ``refine_weight`` 0.03 / 0.1 / 0.3 gave 0.389 / 0.399
        / 0.434 px on seed 3 with larger gaps at 0.03.
    refine_eps, refine_iterations
        Window-covariance regulariser of the Laplacian (colours 0..1) and
        conjugate-gradient steps (60 is within 4e-4 mean alpha of the exact solution, 30 within
        3e-3; tuning seeds 3 and 5: mean Diff 0.390 and 0.290 px at 60, 0.399 and 0.291 px at 30).
    hand_grow_m, hand_grow_tolerance_m : float
        Within ``end_region_m`` of each hand joint, the rough mask grows by up
        to ``hand_grow_m`` (metres at the person) over pixels whose registered
        depth continues the hand's, stepping by at most
        ``hand_grow_tolerance_m`` between neighbouring samples
        (:func:`grow_along_depth`): the body index loses fingers its depth
        still measures. 0 turns it off. Tuning seeds 3 and 5: largest contour
        gap 27.8 -> 7.6 and 19.2 -> 13.9 px; on the sample capture the hands'
        largest gap 11.8 -> 2.5 px.
    max_row_shift, max_row_difference, row_slope_from_columns
        The shift of eq. 5.1 estimated along the rows as well (see :func:`.rough_mask.rough_mask`).
    thin_part_px : float
        Slits and tips at least this deep (pixels) that eq. 5.2's smoothing closed or shortened are taken
        from the lightly smoothed matte (:func:`thin_parts_from_matte`; not in the dissertation); 0 keeps
        eq. 5.2's outline everywhere. On the evaluation population #3's 9.75 px gap was a slit between arm
        and body that even the true matte loses through eq. 5.2. Tuning population and tuning seeds 3 and 5:
        participants with the largest gap within 3 px 5 -> 6 and 7 -> 8 (a slit 5.8 -> 2.7 px), mean Diff
        0.2992 -> 0.2995 and 0.3084 -> 0.3085 px.
    thin_tips_at_ends : bool
        Tips are only added within ``end_region_m`` of the hands and feet (the figures above are the same
        either way; elsewhere a thin bright strip of matte noise would be one).
    hand_floor_core_px : int
        Within the hands' disks the matte is also raised to 1 on the rough
        mask eroded by this many pixels (instead of ``depth_core_px``) where the
        depth separates it from the background: a finger is only a few pixels
        wide, so the 2-pixel core of ``depth_floor`` loses it when the hand's
        colours match the background's. 0 turns it off. Tuning seeds 3 and 5:
        largest gap 7.6 -> 6.5 and 13.9 -> 9.4 px, mean Diff unchanged
        (0.394 -> 0.390, 0.292 -> 0.290 px).
    """

    shift_r: float = 4.0
    estimate_shift: bool = True
    max_shift: float = 10.0
    shift_step: float = 0.5
    max_side_difference: float = 4.0
    second_person_fraction: float = 0.2
    max_hole_fraction: float = 0.02
    trimap_window: int = 7
    w_c: float = 0.972
    w_s: float = 0.004
    w_d: float = 0.02
    iterations: int = 3
    beta: float = 0.5
    smooth_radius: int = 5
    smooth_sigma: float = 1.7607
    threshold: int = 127
    normal_step: int = 2
    head_halfwidth_m: float = 0.08
    subpixel: bool = True
    subpixel_sigma: float = 0.8
    subpixel_level: float = 0.484
    subpixel_reach: float = 2.5
    keep_depth_parts: bool = True
    depth_core_px: int = 2
    depth_gap_m: float = 0.3
    lost_part_px: int = 8
    lost_part_reach_px: int = 16
    lost_part_beyond_px: float = 2.5
    depth_floor: bool = True
    end_band_m: float = 0.02
    end_region_m: float = 0.15
    refine: bool = True
    refine_weight: float = 0.1
    refine_cost_scale: float = 0.0235
    refine_eps: float = 1e-6
    refine_iterations: int = 60
    hand_grow_m: float = 0.05
    hand_grow_tolerance_m: float = 0.05
    hand_floor_core_px: int = 1
    max_row_shift: float = 10.0
    max_row_difference: float = 1.0
    row_slope_from_columns: bool = True
    thin_part_px: float = 3.0
    thin_tips_at_ends: bool = True


@dataclasses.dataclass(frozen=True)
class Silhouette:
    """Every stage's output of :func:`extract_silhouette`.

    Attributes
    ----------
    rough_mask : (H, W) bool
        Body mask in color space after the shift and cleaning.
    mapped_mask : (H, W) bool
        Body mask in color space before the shift (as mapped).
    registered_depth : (H, W) float32
        Depth per color pixel, metres, NaN where none.
    shift_left, shift_right : float
        Applied leftward shift at the person's left-most / right-most column, pixels.
    shift_line : (float, float)
        ``(a, b)``: the leftward shift at column ``x`` is ``a + b * x`` pixels
        (eq. 5.1's line); the reshaping applies it to the projected skeleton too.
    trimap : (H, W) uint8
        0 background, 128 unknown, 255 foreground.
    alpha : (H, W) float32
        Matte, 0..1, over the full image.
    smoothed_alpha : (H, W) float32
        ``alpha`` after eq. 5.2.
    mask : (H, W) bool
        The person: the largest component of ``smoothed_alpha`` over the threshold.
    contour : (K, 2) float64
        ``(x, y)`` pixels, closed, starting at the head and running towards the
        image's right (the person's left side) first.
    normals : (K, 2) float64
        Outward unit normals.
    head_xy : (2,) float64 or None
        Projected Head joint used to pick the start.
    matting_cost : (H, W) float32
        Eq. 3.5 cost of each unknown pixel's pair (NaN elsewhere).
    timings : dict of str to float
        Seconds per stage: ``rough_mask``, ``trimap``, ``matting``, ``postprocess``.
    warnings : tuple of str
        What the stage had to correct (a part the matte cut off and the depth put back).
    """

    rough_mask: np.ndarray
    mapped_mask: np.ndarray
    registered_depth: np.ndarray
    shift_left: float
    shift_right: float
    shift_line: tuple
    trimap: np.ndarray
    alpha: np.ndarray
    smoothed_alpha: np.ndarray
    mask: np.ndarray
    contour: np.ndarray
    normals: np.ndarray
    head_xy: Optional[np.ndarray]
    matting_cost: np.ndarray
    timings: dict
    warnings: tuple = ()


def depth_certain_person(mask: np.ndarray, depth: np.ndarray, *, core_px: int = 2, gap_m: float = 0.3,
                         window: int = 15) -> np.ndarray:
    """Pixels the depth alone says are the person: well inside the rough mask, well in front of the background.

    Parameters
    ----------
    mask : (H, W) bool
        The shifted rough mask (color space).
    depth : (H, W) float32
        Its registered depth, metres, NaN where none.
    core_px : int
        The mask is eroded by this many pixels first (the rough mask's edge
        is only as good as the depth-to-color shift and the sensor's edge noise).
    gap_m : float
        The farthest background depth within ``window`` pixels must lie at
        least this much behind the pixel.
    window : int
        Side of the square neighbourhood searched for background depth (pixels).

    Returns
    -------
    (H, W) bool
    """
    return _eroded(mask, core_px) & in_front_of_background(mask, depth, gap_m=gap_m, window=window)


def in_front_of_background(mask: np.ndarray, depth: np.ndarray, *, gap_m: float = 0.3,
                           window: int = 15) -> np.ndarray:
    """Pixels with depth whose farthest background depth within ``window`` pixels lies ``gap_m`` or more behind.

    :func:`depth_certain_person` without the erosion: the part that does not depend on ``core_px``, so the
    silhouette computes it once for its two cores. Arguments as there; returns (H, W) bool.
    """
    background = np.where(~mask & np.isfinite(depth), depth, -np.inf).astype(np.float32)
    far = cv2.dilate(background, np.ones((window, window), np.uint8))
    with np.errstate(invalid="ignore"):
        return np.isfinite(depth) & (far - depth >= gap_m)


def _eroded(mask: np.ndarray, px: int) -> np.ndarray:
    """``mask`` eroded by ``px`` pixels (3 x 3 square steps), (H, W) bool."""
    return cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8), iterations=px).astype(bool)


#: The part a lost piece belongs to, by the nearest projected joint.
_PART_OF_JOINT = {"HandLeft": "left hand", "WristLeft": "left hand", "HandRight": "right hand",
                  "WristRight": "right hand", "ElbowLeft": "left arm", "ElbowRight": "right arm",
                  "ShoulderLeft": "left shoulder", "ShoulderRight": "right shoulder", "Head": "head",
                  "ShoulderCenter": "neck", "FootLeft": "left foot", "AnkleLeft": "left foot",
                  "FootRight": "right foot", "AnkleRight": "right foot", "KneeLeft": "left leg",
                  "KneeRight": "right leg", "HipLeft": "left hip", "HipRight": "right hip",
                  "HipCenter": "body", "Spine": "body"}


def _joints_in_color(capture: Capture, shift_line: tuple = (0.0, 0.0), row_shift_line: tuple = (0.0, 0.0)
                     ) -> dict:
    """Tracked joints projected into the color image, ``name -> (2,)`` pixels (empty without joints or calibration).

    ``shift_line`` ``(a, b)``: the rough mask's leftward shift ``a + b x``, applied to the joints too so they
    meet the shifted mask.
    """
    joints, cal = capture.joints, capture.calibration
    if joints is None or cal is None:
        return {}
    used = (joints.states != NOT_TRACKED) & np.all(np.isfinite(joints.positions), axis=1) \
        & (joints.positions[:, 2] > 0)
    if not used.any():
        return {}
    try:
        xy, _ = depth_points_to_color(joints.positions[used], cal)
    except HumanModelError:
        return {}
    a, b = shift_line
    av, bv = row_shift_line
    xy = np.column_stack([xy[:, 0] - (a + b * xy[:, 0]), xy[:, 1] - (av + bv * xy[:, 1])])
    names = [n for n, u in zip(JOINT_NAMES, used) if u]
    return dict(zip(names, xy))


def _part_name(points_xy: np.ndarray, joints_xy: dict) -> str:
    if not joints_xy:
        return "body"
    centre = points_xy.mean(axis=0)
    name = min(joints_xy, key=lambda n: float(np.linalg.norm(joints_xy[n] - centre)))
    return _PART_OF_JOINT.get(name, "body")


#: End parts checked against the skeleton: name -> (base joint, direction joints (from, to), length ratio).
#: The expected length beyond the base joint is ``ratio`` times the projected length of the limb segment
#: before it: the hand (wrist to fingertip, 0.108 of the stature) over the forearm (0.146), and the
#: ankle's height over the foot sole (0.039) over the shank (0.246), from Drillis and Contini's segment
#: proportions of the stature.
END_PART_CHECKS = {
    "left hand": ("WristLeft", ("ElbowLeft", "WristLeft"), 0.108 / 0.146),
    "right hand": ("WristRight", ("ElbowRight", "WristRight"), 0.108 / 0.146),
    "left foot": ("AnkleLeft", ("KneeLeft", "AnkleLeft"), 0.039 / 0.246),
    "right foot": ("AnkleRight", ("KneeRight", "AnkleRight"), 0.039 / 0.246),
}

#: A part whose outline reaches less than this fraction of its expected length beyond its joint is reported.
#: 0.4: the sample capture's whole left hand (its outline within 2.5 px of the true one) reaches 0.48 of the
#: prediction (its wrist joint sits near the thumb); a hand cut at the wrist (tuning seed 3) reached 0.13.
SHORT_PART_FRACTION = 0.4


def short_part_warnings(mask: np.ndarray, joints_xy: dict, *, fraction: float = SHORT_PART_FRACTION) -> list:
    """Warnings for hands and feet the silhouette holds less of than the skeleton predicts.

    From each part's base joint (wrist, ankle) the mask is followed along the
    limb's direction (elbow to wrist, knee to ankle), within a cone of about
    30 degrees either side, until it ends; a reach below ``fraction`` of the expected length
    (:data:`END_PART_CHECKS`) names the part: fingers or a foot cut off by the
    matte, or lost in the sensor's edge noise.

    Parameters
    ----------
    mask : (H, W) bool
        The person in the color image.
    joints_xy : dict of str to (2,) float
        Projected joints (color pixels).

    Returns
    -------
    list of str
    """
    H, W = mask.shape
    out = []
    for part, (base, (a, b), ratio) in END_PART_CHECKS.items():
        if base not in joints_xy or a not in joints_xy or b not in joints_xy:
            continue
        seg = np.asarray(joints_xy[b], np.float64) - np.asarray(joints_xy[a], np.float64)
        length = float(np.linalg.norm(seg))
        if length < 4.0:
            continue
        expected = ratio * length
        # the tracked joint can lie several pixels off the outline: start from the nearest mask pixel,
        # and follow the limb's own axis there (the mask's principal direction around it)
        near = np.argwhere(mask[max(0, int(joints_xy[base][1]) - 20):int(joints_xy[base][1]) + 21,
                                max(0, int(joints_xy[base][0]) - 20):int(joints_xy[base][0]) + 21])
        if not len(near):
            continue  # nothing of the limb near its joint: the segmentation reports a missing part
        near = near[:, ::-1] + [max(0, int(joints_xy[base][0]) - 20), max(0, int(joints_xy[base][1]) - 20)]
        start = near[np.argmin(np.linalg.norm(near - joints_xy[base], axis=1))].astype(np.float64)
        u = seg / length
        ys, xs = np.nonzero(mask[max(0, int(start[1] - 0.4 * length)):int(start[1] + 0.4 * length) + 1,
                                 max(0, int(start[0] - 0.4 * length)):int(start[0] + 0.4 * length) + 1])
        local = np.column_stack([xs, ys]).astype(np.float64) + [max(0, int(start[0] - 0.4 * length)),
                                                                 max(0, int(start[1] - 0.4 * length))]
        local = local[np.linalg.norm(local - start, axis=1) <= 0.4 * length]
        if len(local) >= 10:
            _, vecs = np.linalg.eigh(np.cov((local - local.mean(axis=0)).T))
            axis = vecs[:, -1]
            if abs(float(axis @ u)) > np.cos(np.radians(45)):  # the limb's axis, not a blob across it
                u = axis * np.sign(axis @ u)
        normal = np.array([-u[1], u[0]])
        reach, entered, misses = 0.0, False, 0
        for t in np.arange(0.0, 2.0 * expected + 2.0, 1.0):
            # a cone around the limb's direction (the hand or foot may bend by up to about 30 degrees)
            half = 2.0 + 0.55 * t
            offsets = np.arange(-half, half + 0.5, 1.0)
            xs = np.rint(start[0] + t * u[0] + offsets * normal[0]).astype(int)
            ys = np.rint(start[1] + t * u[1] + offsets * normal[1]).astype(int)
            ok = (xs >= 0) & (xs < W) & (ys >= 0) & (ys < H)
            hit = bool(mask[ys[ok], xs[ok]].any())
            if hit:
                entered, misses, reach = True, 0, t
            elif entered:
                misses += 1
                if misses > 2:
                    break
        if reach < fraction * expected:
            out.append(f"the {part} looks too short in the silhouette: it reaches {reach:.0f} px beyond the "
                       f"{base} joint where the skeleton predicts about {expected:.0f} px; "
                       f"{'fingers' if 'hand' in part else 'the foot'} may be cut off (check the capture, or the "
                       "colours of the clothes and the background there)")
    return out


#: Joints whose surroundings get the wider trimap band: the hands' and feet's tips.
END_PART_BAND_JOINTS = ("HandLeft", "HandRight", "FootLeft", "FootRight")


#: Of those, the hands: their disks also bound the mask's growth along depth and the finer depth floor.
HAND_JOINTS = ("HandLeft", "HandRight")


def _pixels_per_metre(capture: Capture, rough: RoughMask) -> float:
    """Color pixels per metre at the person's median registered depth; NaN without a calibration or depth."""
    if capture.calibration is None or not rough.mask.any():
        return math.nan
    depth = float(np.nanmedian(rough.depth[rough.mask]))
    if not math.isfinite(depth) or depth <= 0:
        return math.nan
    return capture.calibration.color.fx / depth


def _end_part_disks(joints_xy: dict, shape: tuple, px: float, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Disks of ``radius_m`` (``px`` pixels per metre) around the projected hand and foot joints.

    Returns
    -------
    hands, ends : (H, W) bool
        The hands' disks (:data:`HAND_JOINTS`) and all the end parts' (:data:`END_PART_BAND_JOINTS`);
        empty without joints or a finite ``px``.
    """
    ends = np.zeros(shape, np.uint8)
    hands = np.zeros(shape, np.uint8)
    if joints_xy and math.isfinite(px):
        radius = int(round(radius_m * px))
        for name in END_PART_BAND_JOINTS:
            if name in joints_xy:
                centre = tuple(int(round(v)) for v in joints_xy[name])
                cv2.circle(ends, centre, radius, 1, -1)
                if name in HAND_JOINTS:
                    cv2.circle(hands, centre, radius, 1, -1)
    return hands.astype(bool), ends.astype(bool)


def _end_band_window(px: float, params: SilhouetteParams) -> int:
    """The trimap window around the hands and feet (:func:`.trimap.make_trimap`'s ``wide_window``); 0 for none."""
    if params.end_band_m <= 0 or not math.isfinite(px):
        return 0
    return 2 * max(int(round(params.end_band_m * px)), params.trimap_window // 2) + 1


def grow_along_depth(mask: np.ndarray, depth: np.ndarray, region: np.ndarray, *, tolerance_m: float,
                     steps: int, behind_m: float = 0.3) -> np.ndarray:
    """The rough mask grown, inside ``region``, over pixels whose registered depth continues the person's.

    The sensor's body index loses thin parts (fingers) that its depth still
    measures, often with single pixels of no data between the samples. Step
    by step (at most ``steps``, each up to two pixels out), a pixel inside
    ``region`` joins when its depth lies within ``tolerance_m`` of a grown
    pixel at most two pixels from it (so a one-pixel hole does not stop the
    growth). Only pixels less than ``behind_m`` behind the median depth of the
    mask inside ``region`` grow or seed (the body index's edge also holds
    samples of the wall behind). Holes without depth that the grown pixels
    then enclose (3 x 3 closing) join too.

    Parameters
    ----------
    mask : (H, W) bool
        The shifted rough mask (color space).
    depth : (H, W) float32
        Its registered depth, metres, NaN where none.
    region : (H, W) int or bool
        Where the mask may grow (the hands), nonzero inside.
    tolerance_m : float
        The largest depth step between neighbouring samples of one surface.
    steps : int
    behind_m : float

    Returns
    -------
    (H, W) bool
    """
    inside = np.asarray(region) != 0
    if not (inside & mask).any():
        return mask.copy()
    ys, xs = np.nonzero(inside)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    d = depth[y0:y1, x0:x1]
    own = d[mask[y0:y1, x0:x1] & inside[y0:y1, x0:x1]]
    own = own[np.isfinite(own)]
    if not len(own):
        return mask.copy()
    with np.errstate(invalid="ignore"):
        near = np.isfinite(d) & (d < float(np.median(own)) + behind_m)
    allowed = near & inside[y0:y1, x0:x1]
    grown = mask[y0:y1, x0:x1] & near
    h, w = grown.shape
    r = 2
    dp = np.pad(np.where(near, d, np.nan), r, constant_values=np.nan)
    # which neighbour at each offset continues the pixel's surface: the same in every step, so computed once
    offsets = [(dy, dx) for dy in range(-r, r + 1) for dx in range(-r, r + 1) if dy or dx]
    with np.errstate(invalid="ignore"):
        continues = [allowed & (np.abs(dp[r + dy:r + dy + h, r + dx:r + dx + w] - d) <= tolerance_m)
                     for dy, dx in offsets]
    gp = np.zeros((h + 2 * r, w + 2 * r), bool)
    for _ in range(steps):
        gp[r:r + h, r:r + w] = grown
        join = np.zeros_like(grown)
        for (dy, dx), ok in zip(offsets, continues):
            join |= gp[r + dy:r + dy + h, r + dx:r + dx + w] & ok
        join &= ~grown
        if not join.any():
            break
        grown |= join
    out = mask.copy()
    out[y0:y1, x0:x1] |= grown
    closed = cv2.morphologyEx(out.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)).astype(bool)
    return out | (closed & inside & ~np.isfinite(depth))


def project_head(capture: Capture) -> tuple[Optional[np.ndarray], Optional[float]]:
    """The Head joint in color pixels and its color-camera depth (metres), or (None, None).

    Needs joints with a tracked or inferred Head and a calibration (a
    per-pixel ``depth_to_color`` map alone cannot project a 3D point).
    """
    joints, cal = capture.joints, capture.calibration
    if joints is None or cal is None:
        return None, None
    idx = JOINT_NAMES.index("Head")
    if joints.states[idx] == NOT_TRACKED:
        return None, None
    try:
        xy, z = depth_points_to_color(joints.positions[idx:idx + 1], cal)
    except HumanModelError:  # the head joint behind the color camera: no head guide
        return None, None
    return xy[0], float(z[0])


def person_from_alpha(alpha: np.ndarray, *, params: SilhouetteParams = SilhouetteParams()
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 5.2 smoothing and the threshold (§5.2.2.3): the first half of :func:`contour_from_alpha`.

    Parameters
    ----------
    alpha : (H, W) float32
        Matte, 0..1.
    params : SilhouetteParams

    Returns
    -------
    smoothed : (H, W) float32
    mask : (H, W) bool
        The largest 8-connected component over the threshold.

    Raises
    ------
    HumanModelError
        Nothing of the matte over the threshold.
    """
    smoothed = _contour.smooth_alpha(alpha, radius=params.smooth_radius, sigma=params.smooth_sigma)
    fg = _contour.threshold_alpha(smoothed, threshold=params.threshold)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(fg.astype(np.uint8), connectivity=8)
    if n < 2:
        raise HumanModelError("no person left after thresholding the alpha matte at "
                              f"{params.threshold}; expected a foreground region")
    return smoothed, lab == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def contour_from_alpha(alpha: np.ndarray, *, params: SilhouetteParams = SilhouetteParams(),
                       head_xy: Optional[np.ndarray] = None, head_halfwidth: float = 20.0
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Post-process (§5.2.2.3): smooth, threshold, trace, order, normals.

    Between the threshold and the trace, the thin slits and tips eq. 5.2 changed are taken from the matte
    (:func:`thin_parts_from_matte`, anywhere: no joints here).

    Parameters
    ----------
    alpha : (H, W) float32
        Matte, 0..1.
    params : SilhouetteParams
    head_xy : (2,) float or None
        Head position in pixels for the start of the contour.
    head_halfwidth : float
        Pixels; see :func:`.contour.head_start_index`.

    Returns
    -------
    smoothed : (H, W) float32
    mask : (H, W) bool
    contour : (K, 2) float64
    normals : (K, 2) float64
    """
    smoothed, mask = person_from_alpha(alpha, params=params)
    fine = _fine_matte(alpha, params)
    if params.thin_part_px > 0:  # no joints here: tips anywhere
        mask = thin_parts_from_matte(mask, fine, level=params.subpixel_level, min_depth_px=params.thin_part_px)
    pts, normals = _contour_of_person(mask, alpha, params=params, head_xy=head_xy, head_halfwidth=head_halfwidth,
                                      fine=fine)
    return smoothed, mask, pts, normals


def _label_max(values: np.ndarray, labels: np.ndarray, n: int) -> np.ndarray:
    """Largest of ``values`` over each label ``1..n-1`` of ``labels`` (index 0 unused), (n,) float64; -inf if empty.

    ``scipy.ndimage.maximum`` sorts the whole label image (tens of milliseconds on a 640 x 480 one); only the
    labelled pixels are looked at here.
    """
    out = np.full(n, -np.inf)
    sel = labels > 0
    np.maximum.at(out, labels[sel], values[sel].astype(np.float64))
    return out


def thin_parts_from_matte(mask: np.ndarray, fine: np.ndarray, *, level: float, min_depth_px: float,
                          tips: Optional[np.ndarray] = None) -> np.ndarray:
    """The thresholded eq. 5.2 mask, with the thin slits and tips its smoothing changed taken from the matte.

    Eq. 5.2's radius-5 window closes a slit narrower than about its radius (between an arm and the body, the
    legs, two fingers) and shortens a tip thinner than that (a finger, a toe): even the true matte through it
    loses up to 9 px there. Here the matte lightly smoothed (``fine``) decides those places: a piece of the
    mask where ``fine`` is below ``level``, open to the outside, is removed when it reaches at least
    ``min_depth_px`` into the mask; a piece outside the mask where ``fine`` is at or above ``level``,
    touching the mask (and inside ``tips`` when given), is added when it reaches that far out. Thinner
    differences (every curved stretch of the outline differs by a pixel) keep eq. 5.2's outline.

    Parameters
    ----------
    mask : (H, W) bool
        One person: the largest component of the smoothed matte over the threshold.
    fine : (H, W) float32
        The matte, lightly smoothed (the sub-pixel step's), 0..1.
    level : float
        Its threshold.
    min_depth_px : float
        How far (pixels) a slit must reach into the mask, or a tip beyond it, to be taken.
    tips : (H, W) bool, optional
        Where tips may be added (the hands and feet); everywhere when None.

    Returns
    -------
    (H, W) bool
        Still one 8-connected person.
    """
    out = mask.copy()
    fg = fine >= level
    # slits: 4-connected (a diagonal step of background does not open the outline); tips: 8-connected
    for piece, inside, connectivity in ((mask & ~fg, mask, 4),
                                        (fg & ~mask & (True if tips is None else tips), ~mask, 8)):
        n, lab = cv2.connectedComponents(piece.astype(np.uint8), connectivity=connectivity)
        if n < 2:
            continue
        # open to the other side: a pixel of the piece next to one across the mask's edge
        across = cv2.dilate((~inside).astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        ids = np.unique(lab[piece & across])
        ids = ids[ids > 0]
        if not len(ids):
            continue
        reach = _label_max(cv2.distanceTransform(inside.astype(np.uint8), cv2.DIST_L2, 3), lab, n)
        take = ids[reach[ids] >= min_depth_px]
        if len(take):
            hit = np.isin(lab, take)
            out = out & ~hit if inside is mask else out | hit
    n, lab, stats, _ = cv2.connectedComponentsWithStats(out.astype(np.uint8), connectivity=8)
    return lab == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA])) if n > 2 else out


def _fine_matte(alpha: np.ndarray, params: SilhouetteParams) -> np.ndarray:
    """The matte lightly smoothed (``subpixel_sigma``): where the sub-pixel crossing is looked for, (H, W) float32.

    Not eq. 5.2's wider smoothing, which pulls the iso-line inward wherever the outline curves (every limb).
    """
    alpha = np.asarray(alpha, np.float32)
    return cv2.GaussianBlur(alpha, (0, 0), params.subpixel_sigma) if params.subpixel_sigma > 0 else alpha


def _contour_of_person(mask: np.ndarray, alpha: np.ndarray, *, params: SilhouetteParams,
                       head_xy: Optional[np.ndarray], head_halfwidth: float,
                       fine: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray]:
    """The second half of :func:`contour_from_alpha`: trace, order from the head, normals, sub-pixel crossing.

    ``fine``: :func:`_fine_matte` of ``alpha`` when the caller has it.
    """
    pts = _contour.outer_contour(mask)
    pts = _contour.order_contour(pts, head_xy=head_xy, head_halfwidth=head_halfwidth)
    normals = _contour.contour_normals(pts, step=params.normal_step)
    if params.subpixel:
        fine = _fine_matte(alpha, params) if fine is None else fine
        pts = _contour.refine_subpixel(pts, normals, fine, level=params.subpixel_level, reach=params.subpixel_reach)
    return pts, normals


def rough_silhouette(capture: Capture, *, params: SilhouetteParams = SilhouetteParams()) -> RoughMask:
    """The silhouette's first step alone: the body mask in color space and the measured depth→color shift (eq. 5.1).

    What :func:`extract_silhouette` starts from; the pipeline calls it alone
    when it is given a contour, so the skeleton still meets the image.
    """
    return rough_mask(capture, r=params.shift_r, estimate_shift=params.estimate_shift, max_shift=params.max_shift,
                      shift_step=params.shift_step, max_side_difference=params.max_side_difference,
                      second_person_fraction=params.second_person_fraction,
                      max_hole_fraction=params.max_hole_fraction, max_row_shift=params.max_row_shift,
                      max_row_difference=params.max_row_difference,
                      row_slope_from_columns=params.row_slope_from_columns)


def extract_silhouette(capture: Capture, *, params: SilhouetteParams = SilhouetteParams(),
                       seed: int = 0) -> Silhouette:
    """Extract the person's contour from one capture (§5.2.2).

    Parameters
    ----------
    capture : Capture
        Needs ``color``, ``depth``, ``body_index`` and ``calibration`` or
        ``depth_to_color``; ``joints`` (with a calibration) place the start
        of the contour at the head.
    params : SilhouetteParams
    seed : int
        Seed of the matting's random search; equal inputs and seed give equal
        results.

    Returns
    -------
    Silhouette

    Raises
    ------
    HumanModelError
        No person in the body mask, a person touching the image border, more
        than one person, or a trimap with no known foreground or background
        boundary.
    """
    timings = {}
    t0 = time.perf_counter()
    rough = rough_silhouette(capture, params=params)
    # the joints, where they meet the shifted mask, and the hand and foot disks: once for every step below
    joints_xy = _joints_in_color(capture, rough.shift_line, rough.row_shift_line)
    px = _pixels_per_metre(capture, rough)
    hands, ends = _end_part_disks(joints_xy, rough.mask.shape, px, params.end_region_m)
    if params.hand_grow_m > 0 and hands.any():
        grown = grow_along_depth(rough.mask, rough.depth, hands, tolerance_m=params.hand_grow_tolerance_m,
                                 steps=max(1, int(round(params.hand_grow_m * px / 2))), behind_m=params.depth_gap_m)
        rough = dataclasses.replace(rough, mask=grown)
    t1 = time.perf_counter()
    trimap = make_trimap(rough.mask, window=params.trimap_window, wide=ends, wide_window=_end_band_window(px, params))
    t2 = time.perf_counter()
    matte = global_sampling_matting(capture.color, trimap, rough.depth, w_c=params.w_c, w_s=params.w_s,
                                    w_d=params.w_d, iterations=params.iterations, beta=params.beta, seed=seed)
    alpha = matte.alpha
    if params.refine:
        confidence = np.exp(-np.nan_to_num(matte.cost, nan=0.0) / params.refine_cost_scale)
        alpha = refine_alpha(capture.color, trimap, alpha, confidence, data_weight=params.refine_weight,
                             eps=params.refine_eps, iterations=params.refine_iterations)
    t3 = time.perf_counter()
    head_xy, head_z = project_head(capture)
    halfwidth = 20.0
    if head_xy is not None and capture.calibration is not None:
        halfwidth = params.head_halfwidth_m * capture.calibration.color.fx / head_z
    smoothed, mask = person_from_alpha(alpha, params=params)
    warnings: list[str] = []
    if params.keep_depth_parts:
        front = in_front_of_background(rough.mask, rough.depth, gap_m=params.depth_gap_m)
        certain = _eroded(rough.mask, params.depth_core_px) & front
        n, lab, stats, _ = cv2.connectedComponentsWithStats((certain & ~mask).astype(np.uint8), connectivity=8)
        lost = [k for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] >= params.lost_part_px]
        if lost:
            # a lost part reaches well beyond the matte's edge; a sliver along it is only the two edges disagreeing
            reach = _label_max(cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 3), lab, n)
            lost = [k for k in lost if reach[k] >= params.lost_part_beyond_px]
        raised = alpha
        if params.depth_floor:
            raised = np.maximum(raised, certain.astype(np.float32))
        if params.hand_floor_core_px > 0:
            hand_core = _eroded(rough.mask, params.hand_floor_core_px) & front & hands
            raised = np.maximum(raised, hand_core.astype(np.float32))
        if lost:
            # the rough mask's part the matte left out, followed from each lost piece out to its tips
            # (a geodesic growth inside rough mask minus matte, so the rest of the outline keeps the matte's edge)
            missing = (rough.mask & ~mask).astype(np.uint8)
            put_back = np.isin(lab, lost).astype(np.uint8)
            for _ in range(params.lost_part_reach_px):
                put_back = cv2.dilate(put_back, np.ones((3, 3), np.uint8)) & missing
            raised = raised.copy() if raised is alpha else raised
            raised[put_back.astype(bool)] = 1.0
            parts = sorted({_part_name(np.argwhere(lab == k)[:, ::-1].astype(np.float64), joints_xy) for k in lost})
            warnings.append(f"the colour matte cut off part of the {', '.join(parts)} although the depth shows it "
                            "in front of the background; the depth outline was used there (check the colours of "
                            "the clothes and the background)")
        if raised is not alpha and np.any(raised != alpha):
            alpha = raised
            smoothed, mask = person_from_alpha(alpha, params=params)
    fine = _fine_matte(alpha, params)
    if params.thin_part_px > 0:
        mask = thin_parts_from_matte(mask, fine, level=params.subpixel_level, min_depth_px=params.thin_part_px,
                                     tips=ends if params.thin_tips_at_ends else None)
    pts, normals = _contour_of_person(mask, alpha, params=params, head_xy=head_xy, head_halfwidth=halfwidth,
                                      fine=fine)
    warnings += short_part_warnings(mask, joints_xy)
    t4 = time.perf_counter()
    timings.update(rough_mask=t1 - t0, trimap=t2 - t1, matting=t3 - t2, postprocess=t4 - t3)
    return Silhouette(rough_mask=rough.mask, mapped_mask=rough.mapped, registered_depth=rough.depth,
                      shift_left=rough.shift_left, shift_right=rough.shift_right, shift_line=rough.shift_line,
                      trimap=trimap,
                      alpha=alpha, smoothed_alpha=smoothed, mask=mask, contour=pts, normals=normals,
                      head_xy=head_xy, matting_cost=matte.cost, timings=timings, warnings=tuple(warnings))
