"""The rough mask: the body mask mapped from depth to color space and shifted (dissertation §5.2.2.1).

The Kinect's body index lives on the depth image. Each depth pixel is mapped
into the color image (with the capture's calibration, or with its per-pixel
``depth_to_color`` map), which gives the person's pixels in color space and a
*registered depth*: one depth value per color pixel, needed by the depth cost
of the matting (eq. 3.4).

The mapped mask is "pixel shifted to the right of the image borders"
(§5.2.2.1). The dissertation corrects it with the column-dependent shift of
eq. 5.1::

    j_shift = r * (j - j_min + 0.5 * j_diff) / j_diff,    r = 4,

a line through the mean shifts measured at the left-most and right-most
columns of the person, calibrated once with the participant standing on a
target. Here that line is *estimated from the capture itself* by default
(``estimate_shift=True``): the shift of the person's left-facing edges and of
its right-facing edges is each found as the horizontal offset that puts them on
the strongest color edges, and the line of eq. 5.1 is drawn through the two.
With ``estimate_shift=False`` eq. 5.1 is used as printed, with ``r``.

Conventions: images ``[row, column]``; pixels ``(x, y)`` = (column, row),
origin top-left, y down. Depth in metres in the outputs.
"""
from __future__ import annotations

import copy
import dataclasses
import threading
from typing import Optional

import cv2
import numpy as np
from scipy import ndimage

from .camera import back_project, project_points
from .capture import Capture, check_not_cut_by_border
from .errors import HumanModelError


@dataclasses.dataclass(frozen=True)
class RoughMask:
    """The body mask in color space, before and after the eq. 5.1 shift.

    Attributes
    ----------
    mapped : (H, W) bool
        Body pixels mapped from the depth image (no shift, no cleaning).
    mask : (H, W) bool
        The shifted, cleaned rough mask: one person, small islands removed,
        small holes filled.
    depth : (H, W) float32
        Registered depth in metres (shifted like ``mask``); NaN where no depth
        sample maps.
    shift_line : tuple of float
        ``(a, b)``: the shift applied to a pixel at column ``x`` is
        ``a + b * x`` pixels *to the left* (eq. 5.1 is ``b = r / j_diff``,
        ``a = r * (0.5 * j_diff - j_min) / j_diff``).
    shift_left, shift_right : float
        The shift at the person's left-most and right-most columns (pixels).
    row_shift_line : tuple of float
        ``(a, b)``: the pixel at row ``y`` moved ``a + b * y`` pixels *up* (not in the dissertation, see
        :func:`rough_mask`); ``(0, 0)`` when not estimated. Rows and columns move independently: a pixel
        ``(x, y)`` lands at ``(x - (a_c + b_c x), y - (a + b y))`` with ``shift_line = (a_c, b_c)``.
    """

    mapped: np.ndarray
    mask: np.ndarray
    depth: np.ndarray
    shift_line: tuple
    shift_left: float
    shift_right: float
    row_shift_line: tuple = (0.0, 0.0)


#: The last mapping made from a calibration, with its inputs (depth image, calibration, fallback depth):
#: the pose stage's view check and the silhouette's rough mask map the same capture at the same depth,
#: so the second asks for the first one's result (a few tens of milliseconds each).
_LAST_MAPPING: list = []
_MAPPING_LOCK = threading.Lock()


def map_depth_to_color(capture: Capture, *, fallback_depth: Optional[float] = None) -> tuple[np.ndarray, np.ndarray]:
    """Color-image coordinates of every depth pixel.

    Parameters
    ----------
    capture : Capture
        Needs ``depth`` and either ``depth_to_color`` or ``calibration``
        (``depth_to_color`` wins when both are present).
    fallback_depth : float or None
        Metres. With a calibration, depth pixels without data (0) are mapped
        as if at this depth, so that background without depth (out of range)
        still lands in the color image as background; their ``z`` stays NaN.

    Returns
    -------
    xy : (h, w, 2) float64
        ``(x, y)`` color pixel of each depth pixel; NaN where unmapped (no
        depth and no fallback, or behind the color camera).
    z : (h, w) float64
        Depth of each depth pixel in the color camera frame, metres (NaN where
        unmapped). With a per-pixel map the depth camera's z is used.
        Both are read only (a calibrated mapping is kept for the next call on
        the same depth image, calibration and fallback depth).
    """
    depth_m = capture.depth.astype(np.float64) / 1000.0
    valid = capture.depth > 0
    h, w = depth_m.shape
    if capture.depth_to_color is not None:
        xy = np.asarray(capture.depth_to_color, dtype=np.float64).copy()
        if xy.shape != (h, w, 2):
            raise HumanModelError(f"depth_to_color: expected shape {(h, w, 2)}, got {xy.shape}")
        z = np.where(valid, depth_m, np.nan)
        xy[~valid] = np.nan
        return xy, z
    cal = capture.calibration
    if cal is None:
        raise HumanModelError("capture has neither a calibration nor a depth_to_color map; "
                              "the body mask cannot be mapped into the color image")
    with _MAPPING_LOCK:
        last = _LAST_MAPPING[0] if _LAST_MAPPING else None
    if (last is not None and last[2] == fallback_depth and last[1] == cal
            and np.array_equal(last[0], capture.depth)):
        return last[3], last[4]
    mapped = valid if fallback_depth is None else np.ones_like(valid)
    depth_m = np.where(valid, depth_m, fallback_depth if fallback_depth is not None else np.nan)
    vs, us = np.nonzero(mapped)
    zd = depth_m[vs, us]
    pts_d = back_project(np.stack([us, vs], axis=1), zd, cal.depth.matrix(), cal.depth.distortion)
    pts_c = pts_d @ np.asarray(cal.rotation, np.float64).T + np.asarray(cal.translation, np.float64)
    in_front = pts_c[:, 2] > 1e-6
    xy = np.full((h, w, 2), np.nan)
    z = np.full((h, w), np.nan)
    xy[vs[in_front], us[in_front]] = project_points(pts_c[in_front], cal.color.matrix(), cal.color.distortion)
    z[vs[in_front], us[in_front]] = pts_c[in_front, 2]
    z[~valid] = np.nan
    xy.flags.writeable = False  # shared with the next call on the same capture: read only
    z.flags.writeable = False
    with _MAPPING_LOCK:
        _LAST_MAPPING[:] = [(capture.depth.copy(), copy.deepcopy(cal), fallback_depth, xy, z)]
    return xy, z


def splat_to_color(xy: np.ndarray, z: np.ndarray, body: np.ndarray, color_shape: tuple,
                   *, fill_radius: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Forward-map depth samples onto the color grid, z-buffered, gaps filled.

    Parameters
    ----------
    xy : (h, w, 2) float64
        Color coordinates per depth pixel (NaN = unmapped).
    z : (h, w) float64
        Depth per depth pixel, metres; NaN = a label-only sample (lands, but
        gives no registered depth).
    body : (h, w) bool
        Body index over the depth image.
    color_shape : (H, W)
    fill_radius : float
        Empty color pixels take the label and depth of the nearest splatted
        pixel within this many pixels (covers the gaps a lower-resolution or
        magnified depth image leaves).

    Returns
    -------
    mask : (H, W) bool
        Body pixels in color space.
    depth : (H, W) float32
        Registered depth, metres; NaN where nothing maps.
    outside : int
        Number of body samples that fell outside the color image.
    """
    H, W = color_shape
    ok = np.isfinite(xy[..., 0]) & np.isfinite(xy[..., 1])
    px = np.rint(xy[..., 0][ok]).astype(np.int64)
    py = np.rint(xy[..., 1][ok]).astype(np.int64)
    zz = z[ok]
    bb = body[ok]
    inside = (px >= 0) & (px < W) & (py >= 0) & (py < H)
    outside = int(np.count_nonzero(bb & ~inside))
    px, py, zz, bb = px[inside], py[inside], zz[inside], bb[inside]
    flat = py * W + px
    zbuf = np.full(H * W, np.inf)
    has_z = np.isfinite(zz)
    np.minimum.at(zbuf, flat[has_z], zz[has_z])
    zbuf[~np.isfinite(zbuf)] = np.nan
    label = np.zeros(H * W, dtype=bool)
    label[flat[bb]] = True
    filled = np.zeros(H * W, dtype=bool)
    filled[flat] = True
    zbuf = zbuf.reshape(H, W)
    label = label.reshape(H, W)
    filled = filled.reshape(H, W)
    if not filled.any():
        return np.zeros((H, W), bool), np.full((H, W), np.nan, np.float32), outside
    dist, (iy, ix) = ndimage.distance_transform_edt(~filled, return_indices=True)
    near = dist <= fill_radius
    mask = np.where(near, label[iy, ix], False)
    depth = np.where(near, zbuf[iy, ix], np.nan).astype(np.float32)
    return mask, depth, outside


def clean_person(mask: np.ndarray, *, second_person_fraction: float, max_hole_fraction: float) -> np.ndarray:
    """Keep the one person: drop small islands, fill small holes, refuse a second person.

    Parameters
    ----------
    mask : (H, W) bool
    second_person_fraction : float
        A second 8-connected component at least this fraction of the largest
        one's area is taken as a second person; smaller ones are islands
        (depth noise) and are dropped.
    max_hole_fraction : float
        Holes (background components not connected to the image border) smaller
        than this fraction of the person's area are filled; larger ones (an arm
        on the hip) stay background.

    Returns
    -------
    (H, W) bool

    Raises
    ------
    HumanModelError
        No body pixels, or more than one person.
    """
    if not mask.any():
        raise HumanModelError("no person in the body mask: expected body-index pixels that map into the color image")
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    areas = stats[1:, cv2.CC_STAT_AREA]
    order = np.argsort(areas)[::-1]
    largest = order[0] + 1
    if len(order) > 1 and areas[order[1]] >= second_person_fraction * areas[order[0]]:
        raise HumanModelError(
            f"more than one person in the capture: the body mask holds two people ({areas[order[0]]} and "
            f"{areas[order[1]]} pixels); only the person being modelled may stand in view (ask anyone else to "
            "step out of the picture) and capture again")
    person = lab == largest
    back = ~person
    nb, blab, bstats, _ = cv2.connectedComponentsWithStats(back.astype(np.uint8), connectivity=4)
    border = np.unique(np.concatenate([blab[0], blab[-1], blab[:, 0], blab[:, -1]]))
    hole_ok = np.zeros(nb, dtype=bool)
    hole_ok[1:] = bstats[1:, cv2.CC_STAT_AREA] < max_hole_fraction * person.sum()
    hole_ok[border] = False
    return person | hole_ok[blab]


def edge_strength(color: np.ndarray, *, sigma: float = 1.0) -> np.ndarray:
    """Color gradient magnitude, (H, W) float32, on a Gaussian-blurred image (colours 0..1)."""
    img = cv2.GaussianBlur(color.astype(np.float32) / 255.0, (0, 0), sigma)
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3)
    return np.sqrt((gx * gx + gy * gy).sum(axis=2))


#: A shift beyond the search range whose colour-edge score exceeds the best in range by this factor means
#: colour and depth do not line up (a wrong calibration). On simulated participants (seed 7 and the test
#: participant 11) the ratio is at most 0.85 with the right calibration and at least 1.29 with the colour
#: principal point moved by 15-40 px (or by the (+32, -36) px of a scaled Burrus calibration on SDK frames).
FAR_SHIFT_MARGIN = 1.15


def estimate_side_shifts(mask: np.ndarray, color: np.ndarray, *, max_shift: float, step: float,
                         max_difference: float = 4.0, edges: Optional[np.ndarray] = None,
                         refuse_far: bool = True, expected_slope: Optional[float] = None
                         ) -> tuple[float, float, float, float]:
    """Leftward shift of the person's left-most and right-most parts that best fits the color edges.

    The dissertation measured the mean shift of the pixels near the person's
    left-most and right-most columns on a standing target and drew eq. 5.1's
    line through the two. Here the reference is the capture's own color
    edges: the horizontal edge pixels of the mask (a mask pixel whose left or
    right neighbour is outside) in the left third and the right third of the
    person's column range are each shifted by candidate offsets ``s``; the
    score of ``s`` is the mean color edge strength at the shifted boundaries
    (half a pixel outside each edge pixel). The two thirds' shifts are chosen
    together: the pair with the best sum of scores among pairs at most
    ``max_difference`` apart (each refined by a parabola through its own
    scores). Eq. 5.1's ``r`` is the difference the dissertation measured
    across the person (4 px); left to itself, one side's search on a textured
    background (gravel, brick) or a side that is mostly a level arm (whose
    edges are horizontal, so a horizontal shift barely changes their score)
    lands on a background edge up to 17 px from the other side's shift, and
    the matte then cuts a leg or pads the body by 5 px (simulated
    participants, ``scripts/simulate.py --preset evaluation --seed 101/102``
    and the tuning population: mean Diff 0.535 -> 0.486 px over the three,
    worst 1.53 -> 0.98 px).

    Parameters
    ----------
    mask : (H, W) bool
        The mapped, cleaned body mask in colour space (before any shift).
    color : (H, W, 3) uint8
    max_shift, step : float
        Search range (± pixels) and step.
    max_difference : float
        Largest difference between the two sides' shifts, pixels.
    edges : (H, W) float32, optional
        :func:`edge_strength` of ``color``, when the caller has it already.
    refuse_far : bool
        Raise when a shift beyond the range fits much better (see Raises); off, the best shift within the
        range is taken.
    expected_slope : float, optional
        The two shifts' difference is expected to be this many pixels per pixel between the two thirds'
        mean columns, within ``max_difference`` either way (instead of within ``max_difference`` of 0).

    Returns
    -------
    shift_l, x_l, shift_r, x_r : float
        Shift (pixels to the left) and mean column of the edges, for the left
        and the right third (a third without edges takes the other's score).

    Raises
    ------
    HumanModelError
        "colour and depth do not line up": a shift beyond ``±max_shift`` (up
        to four times further) fits a side's edges ``FAR_SHIFT_MARGIN`` times
        better than any within it (a wrong calibration, not the few pixels
        eq. 5.1 corrects).
    """
    W = mask.shape[1]
    pad = np.pad(mask, ((0, 0), (1, 1)))
    left_edge = mask & ~pad[:, :-2]
    right_edge = mask & ~pad[:, 2:]
    cols = np.nonzero(mask.any(axis=0))[0]
    j_min, j_max = cols[0], cols[-1]
    third = (j_max - j_min) / 3.0

    def boundary(left, right):
        ly, lx = np.nonzero(left)
        ry, rx = np.nonzero(right)
        # the boundary between the edge pixel and the outside one
        return np.concatenate([ly, ry]), np.concatenate([lx, rx]), np.concatenate([lx - 0.5, rx + 0.5])

    def scores(g, ys, xb, shifts):
        cand = xb[None, :] - shifts[:, None]
        c0 = np.clip(np.floor(cand).astype(np.int64), 0, W - 1)
        c1 = np.clip(c0 + 1, 0, W - 1)
        yy = ys[None, :]
        return (g[yy, c0] + g[yy, c1]).mean(axis=1)

    g = edge_strength(color) if edges is None else edges
    ys, xs, xb = boundary(left_edge, right_edge)
    # the search range, and a wider one that only checks that the true offset is not beyond it
    reach = max(4.0 * max_shift, 48.0) if refuse_far else max_shift
    shifts = np.arange(-reach, reach + 1e-9, step)
    in_range = np.abs(shifts) <= max_shift + 1e-9
    shifts_in = shifts[in_range]
    out = []
    curves = []
    for k in range(2):
        sel = xs < j_min + third if k == 0 else xs > j_max - third
        if not sel.any():
            out += [0.0, float(j_min if not out else j_max)]
            curves.append(np.zeros(len(shifts_in)))
            continue
        wide = scores(g, ys[sel], xb[sel], shifts)
        outside = int(np.argmax(np.where(in_range, -np.inf, wide))) if refuse_far else 0
        if refuse_far and wide[outside] > FAR_SHIFT_MARGIN * wide[in_range].max():
            # the colour edges fit far better beyond the search range: a wrong calibration, not the few
            # pixels eq. 5.1 corrects (a search that just stopped at its limit would cut the person)
            side = "left" if not out else "right"
            raise HumanModelError(
                f"colour and depth do not line up: the person's {side} edges in the depth image fit the colour "
                f"image best {abs(shifts[outside]):.0f} px {'left' if shifts[outside] > 0 else 'right'} of where "
                f"the calibration maps them, beyond the {max_shift:g} px the shift search corrects; check the "
                "calibration (the device, driver and image sizes it was chosen for) or the capture's "
                "depth-to-colour map")
        curves.append(wide[in_range])
        out += [0.0, float(xs[sel].mean())]
    # the two sides together: the best sum of their scores among shift pairs no more than max_difference apart
    joint = curves[0][:, None] + curves[1][None, :]
    expected = 0.0 if expected_slope is None else expected_slope * (out[3] - out[1])
    joint[np.abs(shifts_in[None, :] - shifts_in[:, None] - expected) > max_difference + 1e-9] = -np.inf
    picks = np.unravel_index(int(np.argmax(joint)), joint.shape)
    for k, (score, best) in enumerate(zip(curves, picks)):
        s = shifts_in[best]
        if 0 < best < len(shifts_in) - 1:
            y0, y1, y2 = score[best - 1], score[best], score[best + 1]
            den = y0 - 2 * y1 + y2
            if den < 0 and y1 >= max(y0, y2):
                s = s + 0.5 * step * (y0 - y2) / den
        out[2 * k] = float(s)
    return out[0], out[1], out[2], out[3]


def shift_columns(image: np.ndarray, a: float, b: float, fill) -> np.ndarray:
    """Move every pixel at column ``x`` to ``x - (a + b * x)`` (nearest pixel), by inverse lookup."""
    W = image.shape[1]
    xo = np.arange(W, dtype=np.float64)
    # x' = x - a - b x  =>  x = (x' + a) / (1 - b)
    src = np.rint((xo + a) / (1.0 - b)).astype(np.int64)
    ok = (src >= 0) & (src < W)
    out = np.empty_like(image)
    out[:, ok] = image[:, src[ok]]
    out[:, ~ok] = fill
    return out


#: Share of the depth image's person mapping outside the colour image from which the calibration, not the
#: person's place, is blamed (a person at the colour image's edge loses a hand or a foot: a few percent).
MISALIGNED_SHARE = 0.25


def _out_of_view_error(outside: int, color_shape: tuple, total: int) -> HumanModelError:
    H, W = color_shape
    share = outside / max(total, 1)
    if share >= MISALIGNED_SHARE:
        # the depth image holds the whole person (checked before): most of them landing outside the colour image
        # is a calibration that does not fit these images, not a person at the edge of the view
        return HumanModelError(
            f"the person reaches beyond the color image's border: {100 * share:.0f}% of the person's depth pixels "
            f"map outside the {W}x{H} color image although the depth image holds the whole person, so colour and "
            "depth do not line up: check the calibration (the device, driver and image sizes it was chosen for) "
            "or the capture's depth-to-colour map")
    return HumanModelError(f"the person reaches beyond the color image's border: {outside} body pixels map outside "
                           f"the {W}x{H} color image; expected the whole person in view with background around "
                           "them (if they were, the capture's calibration does not fit its cameras)")


def check_person_in_color_view(capture: Capture) -> None:
    """Refuse a person the depth image's border cuts, or whose body-mask pixels map outside the color image.

    A person cut by the color image's border (or a calibration that maps
    them off it) has an outline and a skeleton that are partly guessed, so
    the pose and every later stage would judge the wrong thing; this test
    runs first. Uses the same depth-to-color mapping as :func:`rough_mask`.

    Raises
    ------
    HumanModelError
        "the person touches the ... border of the depth image ..." (see
        ``capture.check_not_cut_by_border``), or "the person reaches beyond the
        color image's border: ..." (blaming the calibration when most of the
        person maps off the image).
    """
    body = np.asarray(capture.body_index, dtype=bool) & (capture.depth > 0)
    if not body.any():
        return  # an empty mask is the silhouette stage's error, with its own message
    check_not_cut_by_border(capture)
    xy, _ = map_depth_to_color(capture, fallback_depth=float(np.median(capture.depth[body])) / 1000.0)
    H, W = capture.color.shape[:2]
    px, py = xy[..., 0][body], xy[..., 1][body]
    ok = np.isfinite(px) & np.isfinite(py)
    px, py = np.rint(px[ok]), np.rint(py[ok])
    outside = int(np.count_nonzero((px < 0) | (px >= W) | (py < 0) | (py >= H)))
    if outside > 0:
        raise _out_of_view_error(outside, (H, W), int(np.count_nonzero(body)))


def rough_mask(capture: Capture, *, r: float = 4.0, estimate_shift: bool = True, max_shift: float = 10.0,
               shift_step: float = 0.5, max_side_difference: float = 4.0, second_person_fraction: float = 0.2,
               max_hole_fraction: float = 0.02, fill_radius: Optional[float] = None,
               max_row_shift: float = 10.0, max_row_difference: float = 1.0,
               row_slope_from_columns: bool = True, row_rounds: int = 2) -> RoughMask:
    """Map the body mask into the color image and apply the rough contour shift (eq. 5.1).

    Parameters
    ----------
    capture : Capture
        Needs ``color``, ``depth``, ``body_index`` and ``calibration`` or
        ``depth_to_color``.
    r : float
        Eq. 5.1's shift scale in pixels (4 in the dissertation); used when
        ``estimate_shift`` is False.
    estimate_shift : bool
        Estimate the shift line from the capture (see the module docstring)
        instead of using eq. 5.1 with ``r``.
    max_shift, shift_step : float
        Search range (±pixels) and step of the estimated side shifts.
    max_side_difference : float
        Largest difference between the estimated shifts of the person's two
        sides, pixels (see :func:`estimate_side_shifts`).
    second_person_fraction, max_hole_fraction : float
        See :func:`clean_person`.
    fill_radius : float or None
        See :func:`splat_to_color`; None = from the color/depth size ratio.
    max_row_shift, max_row_difference : float
        With ``estimate_shift`` and ``max_row_shift > 0``, the same estimate along the rows (not in the
        dissertation), within ``±max_row_shift``: the upward shift of the column-shifted mask's top-facing
        edges in the top third of the person's rows and of its bottom-facing edges in the bottom third, and
        the line through the two applied before the column shift (which is then estimated again: a vertical
        offset also moves a slanted edge, a leg, sideways). A colour camera whose focal length differs from
        the calibration's by a fraction ``s`` moves the mapped mask by ``s`` pixels per pixel from the
        principal point along both axes: eq. 5.1 corrects the columns, and without the rows the head and
        the feet kept up to 5 px of background (of floor, under the feet) in the rough mask, on simulated
        participants of both populations.
    row_slope_from_columns : bool
        The two row shifts differ by the column line's slope times their distance, within
        ``max_row_difference`` pixels (the same focal-length error); otherwise by at most
        ``max_row_difference``. The feet's bottom edges over a floor of their own colour give a flat score,
        and the slope keeps them from the top's shift.
    row_rounds : int
        Rows, then columns, this many times: the first column estimate also sees the rows' offset (on
        slanted edges), so its slope misleads the first row estimate (a body index 3 px low read 4.3 px).
        With 2 rounds, ``max_row_difference`` 1 and ``SilhouetteParams.subpixel_reach`` 2.5, on the tuning
        population and on the tuning seeds 3 and 5 of the evaluation generator (tuning photographs; 19 of
        20 participants, one is refused as misaligned): mean Diff 0.309 -> 0.299 and 0.337 -> 0.308 px, the
        largest gap within 3 px on 1 -> 5 and 1 -> 7 participants. One round: 0.292 / 0.307 px, 8 and 4
        participants; ``max_row_difference`` 2 / 3 px or a free slope (4 / 8 px apart) gave larger gaps.
    Returns
    -------
    RoughMask

    Raises
    ------
    HumanModelError
        No body index, no person, a person leaving or touching the image
        border, or more than one person.
    """
    if capture.body_index is None:
        raise HumanModelError("no person in the body mask: the capture has no body index")
    body = np.asarray(capture.body_index, dtype=bool)
    if body.shape != capture.depth.shape:
        raise HumanModelError(f"body_index shape {body.shape} differs from the depth image's {capture.depth.shape}")
    if not (body & (capture.depth > 0)).any():
        raise HumanModelError("no person in the body mask: no body-index pixel has depth")
    check_not_cut_by_border(capture)
    H, W = capture.color.shape[:2]
    h, w = body.shape
    if fill_radius is None:
        fill_radius = 1.5 * max(1.0, W / w, H / h)
    # background without depth data is mapped as if at the person's depth: it only has to land as background
    person_depth = float(np.median(capture.depth[body & (capture.depth > 0)])) / 1000.0
    xy, z = map_depth_to_color(capture, fallback_depth=person_depth)
    mapped, depth, outside = splat_to_color(xy, z, body, (H, W), fill_radius=fill_radius)
    if outside > 0:
        raise _out_of_view_error(outside, (H, W), int(np.count_nonzero(body & (capture.depth > 0))))
    person0 = clean_person(mapped, second_person_fraction=second_person_fraction,
                           max_hole_fraction=max_hole_fraction)
    cols = np.nonzero(person0.any(axis=0))[0]
    j_min, j_max = float(cols[0]), float(cols[-1])
    j_diff = max(j_max - j_min, 1.0)
    edges = edge_strength(capture.color) if estimate_shift else None

    def column_line(person, refuse_far=True):
        if not estimate_shift:
            return r * (0.5 * j_diff - j_min) / j_diff, r / j_diff  # eq. 5.1
        s_l, x_l, s_r, x_r = estimate_side_shifts(person, capture.color, max_shift=max_shift, step=shift_step,
                                                  max_difference=max_side_difference, edges=edges,
                                                  refuse_far=refuse_far)
        b = (s_r - s_l) / (x_r - x_l) if x_r - x_l >= 1.0 else 0.0
        if abs(b) >= 0.5:  # not a shift line of eq. 5.1's kind (a sliver of a person): one constant shift
            return 0.5 * (s_l + s_r), 0.0
        return s_l - b * x_l, b

    a, b = column_line(person0)
    person_r, depth_r = person0, depth
    row_line = (0.0, 0.0)
    for _ in range(row_rounds if estimate_shift and max_row_shift > 0 else 0):
        # the same estimate along the rows, on the transposed images ("left" is the top, "right" the
        # bottom) of the column-shifted mask; then the columns again on the row-shifted one: a vertical
        # offset also moves a slanted edge (a leg, an arm) sideways, which the column estimate took for its own
        t_shift, y_t, b_shift, y_b = estimate_side_shifts(
            shift_columns(person0, a, b, False).T, capture.color.transpose(1, 0, 2), max_shift=max_row_shift,
            step=shift_step, max_difference=max_row_difference, edges=edges.T, refuse_far=False,
            expected_slope=b if row_slope_from_columns else None)
        bv = (b_shift - t_shift) / (y_b - y_t) if y_b - y_t >= 1.0 else 0.0
        av = t_shift - bv * y_t
        if abs(bv) >= 0.5:
            av, bv = 0.5 * (t_shift + b_shift), 0.0
        row_line = (float(av), float(bv))
        person_r = np.ascontiguousarray(shift_columns(person0.T, av, bv, False).T)
        a, b = column_line(person_r, refuse_far=False)  # the first estimate checked the calibration
    if row_line != (0.0, 0.0):
        depth_r = np.ascontiguousarray(shift_columns(depth.T, *row_line, np.nan).T)
    person0 = person_r
    mask = shift_columns(person0, a, b, False)
    depth_s = shift_columns(depth_r, a, b, np.nan)
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        raise HumanModelError("no person in the body mask after the rough contour shift")
    if xs.min() <= 0 or ys.min() <= 0 or xs.max() >= W - 1 or ys.max() >= H - 1:
        raise HumanModelError("the person touches the image border; expected the whole person inside the "
                              "color image with background around them")
    return RoughMask(mapped=mapped, mask=mask, depth=depth_s, shift_line=(float(a), float(b)),
                     shift_left=float(a + b * j_min), shift_right=float(a + b * j_max), row_shift_line=row_line)
