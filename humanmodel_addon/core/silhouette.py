"""The silhouette stage: from a capture to the person's ordered contour (dissertation §3.3, §5.2.2).

Stages, each kept in the result for display:

1. rough mask (:mod:`.rough_mask`): body index mapped depth -> color, rough
   contour shift (eq. 5.1, estimated from the capture by default), registered
   depth;
2. trimap (:mod:`.trimap`): the rough edge expanded by a w x w window (w = 7);
3. alpha (:mod:`.matting`): global sampling matting with the depth cost
   (eq. 3.1-3.6);
4. contour (:mod:`.contour`): eq. 5.2 smoothing, threshold 127, outer contour
   from the head, down the person's left side first, with outward normals.
"""
from __future__ import annotations

import dataclasses
import time
from typing import Optional

import cv2
import numpy as np

from . import contour as _contour
from .capture import NOT_TRACKED, Capture
from .errors import HumanModelError
from .matting import global_sampling_matting
from .rough_mask import rough_mask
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
        number); 5 here: starting from the spatially closest pair (§3.3.2)
        the search has converged by then -- on the simulated benchmark
        population 10 rounds moved the mean Diff by 0.005 px and the SAD by
        under 1% while taking 1.6x as long.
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
    """

    shift_r: float = 4.0
    estimate_shift: bool = True
    max_shift: float = 10.0
    shift_step: float = 0.5
    second_person_fraction: float = 0.2
    max_hole_fraction: float = 0.02
    trimap_window: int = 7
    w_c: float = 0.972
    w_s: float = 0.004
    w_d: float = 0.02
    iterations: int = 5
    beta: float = 0.5
    smooth_radius: int = 5
    smooth_sigma: float = 1.7607
    threshold: int = 127
    normal_step: int = 2
    head_halfwidth_m: float = 0.08
    subpixel: bool = True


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
    p = np.asarray(cal.rotation, np.float64) @ joints.positions[idx] + np.asarray(cal.translation, np.float64)
    if p[2] <= 1e-6:
        return None, None
    xy, _ = cv2.projectPoints(p.reshape(1, 1, 3), np.zeros(3), np.zeros(3), cal.color.matrix(),
                              np.asarray(cal.color.distortion, np.float64))
    return xy.reshape(2).astype(np.float64), float(p[2])


def contour_from_alpha(alpha: np.ndarray, *, params: SilhouetteParams = SilhouetteParams(),
                       head_xy: Optional[np.ndarray] = None, head_halfwidth: float = 20.0
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Post-process (§5.2.2.3): smooth, threshold, trace, order, normals.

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
    smoothed = _contour.smooth_alpha(alpha, radius=params.smooth_radius, sigma=params.smooth_sigma)
    fg = _contour.threshold_alpha(smoothed, threshold=params.threshold)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(fg.astype(np.uint8), connectivity=8)
    if n < 2:
        raise HumanModelError("no person left after thresholding the alpha matte at "
                              f"{params.threshold}; expected a foreground region")
    mask = lab == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    pts = _contour.outer_contour(mask)
    pts = _contour.order_contour(pts, head_xy=head_xy, head_halfwidth=head_halfwidth)
    normals = _contour.contour_normals(pts, step=params.normal_step)
    if params.subpixel:
        pts = _contour.refine_subpixel(pts, normals, smoothed, level=params.threshold / 255.0)
    return smoothed, mask, pts, normals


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
    rough = rough_mask(capture, r=params.shift_r, estimate_shift=params.estimate_shift,
                       max_shift=params.max_shift, shift_step=params.shift_step,
                       second_person_fraction=params.second_person_fraction,
                       max_hole_fraction=params.max_hole_fraction)
    t1 = time.perf_counter()
    trimap = make_trimap(rough.mask, window=params.trimap_window)
    t2 = time.perf_counter()
    matte = global_sampling_matting(capture.color, trimap, rough.depth, w_c=params.w_c, w_s=params.w_s,
                                    w_d=params.w_d, iterations=params.iterations, beta=params.beta, seed=seed)
    t3 = time.perf_counter()
    head_xy, head_z = project_head(capture)
    halfwidth = 20.0
    if head_xy is not None and capture.calibration is not None:
        halfwidth = params.head_halfwidth_m * capture.calibration.color.fx / head_z
    smoothed, mask, pts, normals = contour_from_alpha(matte.alpha, params=params, head_xy=head_xy,
                                                      head_halfwidth=halfwidth)
    t4 = time.perf_counter()
    timings.update(rough_mask=t1 - t0, trimap=t2 - t1, matting=t3 - t2, postprocess=t4 - t3)
    return Silhouette(rough_mask=rough.mask, mapped_mask=rough.mapped, registered_depth=rough.depth,
                      shift_left=rough.shift_left, shift_right=rough.shift_right, shift_line=rough.shift_line,
                      trimap=trimap,
                      alpha=matte.alpha, smoothed_alpha=smoothed, mask=mask, contour=pts, normals=normals,
                      head_xy=head_xy, matting_cost=matte.cost, timings=timings)
