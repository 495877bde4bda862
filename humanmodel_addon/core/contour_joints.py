"""Joints fitted to the silhouette: end parts placed by the contour, limbs between them.

Beyond the dissertation. §5.2.1 moves the head, hands and feet rigidly with
the skeleton's joints, and the HMM keeps each limb's edge anchors about where
the similarity placement puts them, so every joint of the refit rig inherits
the sensor's joint noise (1-3 cm on a Kinect v1) and the template's
proportions. The contour knows better where the ends are: the sole of each
foot is the bottom of the foot's outline, a hand ends at its outline's tip,
the head's top is the top of the outline. This module measures, for each end
part, the image shift that puts the placed template's part on its stretch of
the segmented contour, and turns the skeleton into one that agrees with the
silhouette:

- the wrist/hand, ankle/foot and neck/head joints move with their part's
  shift (depth from the part's joints, ``PART_DEPTH_JOINTS``);
- knees and elbows, which the silhouette cannot place along the limb, keep
  the sensor's joint; an untracked one takes the template's proportion
  between the refined hip and ankle (shoulder and wrist), and
  ``middle_sensor_weight`` can blend the two (measured on the simulator, the
  proportion alone was worse: that population's thighs are shorter than the
  template's).

Frames: the color camera frame (OpenCV axes, metres) and its pixels ``(x, y)``
(origin top-left, y down).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .body_parts import PART_JOINTS, PART_LABELS
from .camera import back_project, project_points
from .errors import HumanModelError
from .skeleton import JOINT_NAMES
from .template import shortest_arc_rotation

#: End part -> (the gap after which of the eight paths holds it, its tip direction).
#: The contour runs head, left hand, left foot, right foot, right hand; the head
#: is the gap after the last path (it wraps to the contour's start).
PART_GAPS = {"hand_l": 0, "foot_l": 2, "foot_r": 4, "hand_r": 6, "head": 7}


#: End part -> the joints whose depth (sensor's, or re-measured by ``depth_joints``) it takes, averaged:
#: a hand's two joints are both noisy, so their mean; an ankle's depth is re-measured on the image.
PART_DEPTH_JOINTS = {"hand_l": ("WristLeft", "HandLeft"), "hand_r": ("WristRight", "HandRight"),
                     "foot_l": ("AnkleLeft",), "foot_r": ("AnkleRight",), "head": ("ShoulderCenter",)}

#: Middle joint -> (proximal joint, distal joint) of a limb.
LIMB_MIDDLES = {"KneeLeft": ("HipLeft", "AnkleLeft"), "KneeRight": ("HipRight", "AnkleRight"),
                "ElbowLeft": ("ShoulderLeft", "WristLeft"), "ElbowRight": ("ShoulderRight", "WristRight")}


@dataclasses.dataclass(frozen=True)
class ContourJointsParams:
    """Options of the contour fit.

    Attributes
    ----------
    band_m : float
        Depth of the band at a part's tip whose width gives its centre
        (metres at the person's distance).
    max_shift_m : float
        A part whose outline disagrees with the placed template by more than
        this (metres in the image plane) keeps the skeleton's joint: the
        outline is then not that part (merged with the body, cut short).
    middle_sensor_weight : float
        Weight of the sensor's knee and elbow against the template's
        proportion between the refined limb ends (0: proportion only,
        1: the sensor's joint).
    proximal_sensor_weight : float
        Weight of the sensor's hips and shoulders against the placed
        template's (which the similarity fitted to twelve joints at once, so
        one joint's noise moves it less).
    cut_hand_m : float
        A hand is cut short by the silhouette (fingers lost against a
        skin-coloured background) when the sensor's body mask goes on beyond
        the hand outline's tip, within the tip's width, by more than this
        (metres at the hand's distance): its outline's tip is then not the
        hand's, so the hand is moved only across its direction, not toward its
        (missing) tip. The depth sees the hand the colour lost: on the
        evaluation generator's tuning seeds 61 and 62 (30 hands), the mask
        went on 0-24 mm past the outlines ending within 25 mm of the true
        fingertip, and 33-59 mm past the three cut 31-59 mm short. (The
        outline's reach against the placed template hand's cannot tell a cut
        hand from a short one.) Without a body mask the
        outline is taken as whole.
    """

    band_m: float = 0.04
    max_shift_m: float = 0.15
    middle_sensor_weight: float = 1.0
    proximal_sensor_weight: float = 1.0
    cut_hand_m: float = 0.03


@dataclasses.dataclass(frozen=True)
class ContourJoints:
    """The skeleton refitted to the silhouette.

    Attributes
    ----------
    joints_cam : (20, 3) float64
        Refined joints, color camera frame, metres (NaN where the input was).
    part_shifts : dict of str to (3,) float64
        Per end part, the translation (camera frame, metres) taking the placed
        template's part onto its outline; x and y from the contour, z from
        the mean depth change of its ``PART_DEPTH_JOINTS``. Parts the contour
        could not place are absent.
    warnings : tuple of str
        Parts left to the skeleton, and why.
    """

    joints_cam: np.ndarray
    part_shifts: dict
    warnings: tuple = ()


def part_outlines(segmentation) -> dict:
    """Per end part, the resampled contour points between its two paths: (n, 2) pixels (may be empty)."""
    paths = segmentation.paths
    m = len(segmentation.points)
    out = {}
    for part, k in PART_GAPS.items():
        a = int(paths[k][-1])
        b = int(paths[(k + 1) % len(paths)][0])
        idx = np.arange(a + 1, b) if b > a else np.concatenate([np.arange(a + 1, m), np.arange(0, b)])
        out[part] = segmentation.points[idx]
    return out


def _tip_frame(points: np.ndarray, direction: np.ndarray, band_px: float) -> tuple[float, float]:
    """(extent along ``direction``, centre across it) of the points within ``band_px`` of their tip."""
    d = direction / np.linalg.norm(direction)
    e = np.array([-d[1], d[0]])
    along = points @ d
    tip = float(along.max())
    near = along >= tip - band_px
    across = points[near] @ e
    return tip, 0.5 * float(across.min() + across.max())


def _tip_direction(part: str, outline: np.ndarray, segmentation) -> np.ndarray:
    """Image direction the part points to: down for feet, up for the head, wrist cut → outline for hands."""
    if part.startswith("foot"):
        return np.array([0.0, 1.0])
    if part == "head":
        return np.array([0.0, -1.0])
    k = PART_GAPS[part]
    paths = segmentation.paths
    cut = 0.5 * (segmentation.points[paths[k][-1]] + segmentation.points[paths[(k + 1) % len(paths)][0]])
    d = outline.mean(axis=0) - cut
    n = np.linalg.norm(d)
    if n < 1e-9:
        raise HumanModelError(f"the {PART_LABELS[part]}'s outline has no direction")
    return d / n


def mask_reach_beyond(mask: np.ndarray, tip: float, centre: float, half_width: float, direction: np.ndarray, *,
                      limit: float, gap: float = 3.0) -> float:
    """How far a mask goes on past an outline's tip, along ``direction`` and within the tip's width (pixels).

    The mask's pixels whose coordinate across ``direction`` lies within
    ``half_width`` of ``centre`` are binned by their distance past ``tip``
    (1-pixel bins); the reach is where that run of bins, started at the tip,
    first breaks for more than ``gap`` pixels (0 when the mask stops at the tip).

    Parameters
    ----------
    mask : (H, W) bool
        A person mask in the outline's image (rows y, columns x).
    tip, centre : float
        The outline's extent along ``direction`` and its tip's centre across it
        (pixel coordinates projected on ``direction`` and on its left normal
        ``(-d_y, d_x)``, as :func:`_tip_frame` gives them).
    half_width : float
        Half the tip's width across ``direction``, pixels.
    direction : (2,) float64
        Unit image direction ``(x, y)`` the part points to.
    limit : float
        The farthest reach looked for, pixels.
    gap : float
        Longest break in the run, pixels.

    Returns
    -------
    float
        Pixels, in ``[0, limit]``.
    """
    d = np.asarray(direction, np.float64)
    e = np.array([-d[1], d[0]])
    H, W = mask.shape
    limit = min(float(limit), float(H + W))  # no reach is longer than the image
    # the window holding every point within reach: corners of the band's rectangle
    corners = np.array([(tip + t) * d + (centre + s) * e for t in (-1.0, limit + 1.0)
                        for s in (-half_width, half_width)])
    x0, y0 = np.maximum(np.floor(corners.min(axis=0)).astype(int), 0)
    x1, y1 = np.minimum(np.ceil(corners.max(axis=0)).astype(int) + 1, (W, H))
    if x1 <= x0 or y1 <= y0:
        return 0.0
    ys, xs = np.nonzero(mask[y0:y1, x0:x1])
    pts = np.column_stack([xs + x0, ys + y0]).astype(np.float64)
    past = pts @ d - tip
    keep = (np.abs(pts @ e - centre) <= half_width) & (past >= 0.0) & (past <= limit)
    bins = np.zeros(int(np.ceil(limit)) + 1, bool)
    bins[np.floor(past[keep]).astype(int)] = True
    filled = np.flatnonzero(bins)
    if len(filled) == 0 or filled[0] > gap:
        return 0.0
    breaks = np.flatnonzero(np.diff(filled) > gap + 1)
    return float(filled[breaks[0]] if len(breaks) else filled[-1])


def fit_contour_joints(placed_cam: np.ndarray, end_sets: dict, template_joints_cam: np.ndarray,
                       joints_cam: np.ndarray, segmentation, intrinsics, *, person_mask: np.ndarray | None = None,
                       params: ContourJointsParams = ContourJointsParams()) -> ContourJoints:
    """Refit the skeleton to the segmented contour.

    Parameters
    ----------
    placed_cam : (V, 3) float64
        The placed template's vertices, color camera frame, metres.
    end_sets : dict of str to (m,) int64
        The template's end parts (``Anchors.end_sets``: head, hand_l, hand_r,
        foot_l, foot_r).
    template_joints_cam : (20, 3) float64
        The placed template's joints (``JOINT_NAMES`` order), camera frame.
    joints_cam : (20, 3) float64
        The skeleton's joints (after any depth re-measurement), camera frame;
        NaN where untracked.
    segmentation : Segmentation
        The eight paths of the participant's contour.
    intrinsics : Intrinsics
        The color camera (the contour is in its pixels, lens distortion included).
    person_mask : (H, W) bool, optional
        The sensor's body mask in the color image (``RoughMask.mask``): where
        it goes on past a hand outline's tip, the silhouette cut the hand short
        (``ContourJointsParams.cut_hand_m``). None: every outline is taken as whole.
    params : ContourJointsParams

    Returns
    -------
    ContourJoints
    """
    joints = np.array(joints_cam, np.float64)
    out = joints.copy()
    K = intrinsics.matrix()
    tj = np.asarray(template_joints_cam, np.float64)
    outlines = part_outlines(segmentation)
    shifts, warnings = {}, []
    for part, (root, tip) in PART_JOINTS.items():
        ir, it = JOINT_NAMES.index(root), JOINT_NAMES.index(tip)
        outline = outlines[part]
        vids = end_sets.get(part)
        if vids is None or len(vids) == 0:
            continue
        if len(outline) < 3:
            warnings.append(f"the {PART_LABELS[part]} is not on the contour; its joints stay the skeleton's")
            continue
        z = float(np.median(placed_cam[vids, 2]))
        px_per_m = intrinsics.fx / z
        band = params.band_m * px_per_m
        try:
            d = _tip_direction(part, outline, segmentation)
        except HumanModelError as err:
            warnings.append(f"{err}; its joints stay the skeleton's")
            continue
        part_xy = project_points(placed_cam[vids], K, intrinsics.distortion)
        c_tip, c_mid = _tip_frame(outline, d, band)
        t_tip, t_mid = _tip_frame(part_xy, d, band)
        e = np.array([-d[1], d[0]])
        along = c_tip - t_tip
        if part.startswith("hand") and person_mask is not None:
            near = outline[outline @ d >= c_tip - band] @ e
            lost = mask_reach_beyond(person_mask, c_tip, c_mid, 0.5 * float(np.ptp(near)) + 2.0, d,
                                     limit=2.0 * params.cut_hand_m * px_per_m)
            if lost > params.cut_hand_m * px_per_m:
                warnings.append(f"the {PART_LABELS[part]}'s outline is cut short (the sensor's body mask goes on "
                                f"{100 * lost / px_per_m:.0f} cm past it), so the model's {PART_LABELS[part]} "
                                "keeps the template's length from the wrist")
                along = 0.0
        shift_px = along * d + (c_mid - t_mid) * e
        if np.linalg.norm(shift_px) > params.max_shift_m * px_per_m:
            warnings.append(f"the {PART_LABELS[part]}'s outline is {np.linalg.norm(shift_px) / px_per_m:.2f} m "
                            "from the placed template's; its joints stay the skeleton's")
            continue
        depth_from = [JOINT_NAMES.index(n) for n in PART_DEPTH_JOINTS[part]]
        dzs = joints[depth_from, 2] - tj[depth_from, 2]
        dz = float(np.mean(dzs[np.isfinite(dzs)])) if np.isfinite(dzs).any() else 0.0
        ref = tj[ir]
        ref_xy = project_points(ref[None], K, intrinsics.distortion) + shift_px
        moved = back_project(ref_xy, [ref[2] + dz], K, intrinsics.distortion)[0]
        t = moved - ref
        shifts[part] = t
        out[ir] = tj[ir] + t
        out[it] = tj[it] + t
    for name in ("HipLeft", "HipRight", "ShoulderLeft", "ShoulderRight"):
        i = JOINT_NAMES.index(name)
        if np.all(np.isfinite(joints[i])):
            out[i] = params.proximal_sensor_weight * joints[i] + (1 - params.proximal_sensor_weight) * tj[i]
    w = params.middle_sensor_weight
    for mid, (a, b) in LIMB_MIDDLES.items():
        im, ia, ib = (JOINT_NAMES.index(n) for n in (mid, a, b))
        if not (np.all(np.isfinite(out[ia])) and np.all(np.isfinite(out[ib]))):
            continue
        # the template's middle joint, carried by the similarity taking its limb ends onto the refined ones
        src, dst = tj[ib] - tj[ia], out[ib] - out[ia]
        rot = shortest_arc_rotation(src, dst)
        prop = out[ia] + (np.linalg.norm(dst) / max(np.linalg.norm(src), 1e-9)) * rot @ (tj[im] - tj[ia])
        out[im] = prop if not np.all(np.isfinite(joints[im])) else w * joints[im] + (1 - w) * prop
    return ContourJoints(joints_cam=out, part_shifts=shifts, warnings=tuple(warnings))
