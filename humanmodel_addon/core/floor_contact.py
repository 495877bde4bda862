"""The soles put on the floor the depth image shows (beyond the dissertation).

The reshaping fits the model's outline to the color contour, so where the
contour runs past the feet (a strip of floor or shadow the matte takes for the
person) or stops short of them, the model's soles sink below the floor or float
above it, and the real-size model's height (lowest foot vertex to the top of
the head) is off by as much: 2-4 pixels at the soles are 20-30 mm on the tuning
population. The depth image sees the floor itself, a plane over tens of
thousands of pixels: :func:`floor_in_color` fits it, and :func:`soles_on_floor`
moves each foot along the floor's normal until its lowest vertex touches it,
the shin following with a weight that falls from 1 at the ankle to 0 at the
knee.

The model and the floor must be in the same frame: the model is fitted through
the reported color intrinsics, so when the color focal length is reported
``1 + s`` times too long (``measurements.color_focal_error``) the model is the
person shrunk by ``1 / (1 + s)`` across the view about the color camera's axis;
the floor is carried into that frame before the soles are compared with it.

Frames: the color camera's (metres, OpenCV axes: x right, y down, z forward);
the depth camera's through the calibration's ``P_c = R P_d + t``; the template's
rest space for the shin's weights (Z up).
"""
from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from .camera import back_project
from .person_mask import PersonMaskParams, floor_plane


@dataclasses.dataclass(frozen=True)
class FloorContactParams:
    """Options of the floor contact.

    Attributes
    ----------
    person_margin_px : int
        The body mask is grown by this many depth pixels before the floor is
        looked for outside it (the feet's edge pixels are neither person nor floor).
    refine_bands_m : tuple of float
        The RANSAC plane is refitted by least squares to the pixels within each
        of these distances of the previous fit, in turn.
    min_floor_pixels : int
        Fewer floor pixels than this: no floor (a camera that does not see it).
    max_move_m : float
        A foot further than this from the floor (either way) is not moved: the
        floor found is not the one the person stands on, or the foot is lifted.
    """

    person_margin_px: int = 3
    refine_bands_m: tuple = (0.03, 0.015)
    min_floor_pixels: int = 2000
    max_move_m: float = 0.06


@dataclasses.dataclass(frozen=True)
class FloorContact:
    """What :func:`soles_on_floor` did.

    Attributes
    ----------
    normal : (3,) float64
        The floor's unit normal, pointing up (toward the person), in the frame
        of the model (the color camera's, shrunk by the focal error).
    offset : float
        ``normal @ p + offset`` is a point's height above the floor, metres.
    moves : dict of str to float
        Per foot (``foot_l``, ``foot_r``), how far it was raised along the
        normal (negative: lowered), metres; 0 for a foot left as it was.
    """

    normal: np.ndarray
    offset: float
    moves: dict


def floor_in_color(capture, *, params: FloorContactParams = FloorContactParams()) -> tuple | None:
    """The floor plane of the depth image, in the color camera frame.

    Parameters
    ----------
    capture : Capture
        Needs ``depth``, ``body_index`` and ``calibration``.

    Returns
    -------
    (normal (3,) float64, offset float) or None
        ``normal @ p + offset = 0`` on the floor, ``normal`` unit and pointing
        up (against the camera's y axis); None when the capture lacks what is
        needed or no floor plane is found (``person_mask.floor_plane``: within
        30 degrees of the camera's vertical, in the image's lower rows).
    """
    cal = capture.calibration
    if capture.depth is None or capture.body_index is None or cal is None:
        return None
    mask_params = PersonMaskParams()
    # only the rows floor_plane reads (the image's lower part): a third of the back-projection
    h_all, w = capture.depth.shape
    top = int(h_all * (1 - mask_params.floor_rows_fraction))
    z = capture.depth[top:].astype(np.float64) / 1000.0
    h = z.shape[0]
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(top, h_all, dtype=np.float64))
    pts = back_project(np.column_stack([xs.ravel(), ys.ravel()]), z.ravel(), cal.depth.matrix(),
                       cal.depth.distortion).reshape(h, w, 3)
    k = 2 * params.person_margin_px + 1
    person = cv2.dilate(np.asarray(capture.body_index, np.uint8), np.ones((k, k), np.uint8))[top:].astype(bool)
    lo, hi = mask_params.depth_range_m
    valid = (z >= lo) & (z <= hi) & ~person
    plane = floor_plane(pts, valid, dataclasses.replace(mask_params, floor_rows_fraction=1.0))
    if plane is None:
        return None
    n, d = np.asarray(plane[0], np.float64), float(plane[1])
    cand = pts[valid]
    for band in params.refine_bands_m:   # the RANSAC hypothesis is three pixels' plane: refit it to all of them
        near = cand[np.abs(cand @ n + d) < band]
        if len(near) < params.min_floor_pixels:
            return None
        c = near.mean(axis=0)
        _, _, vt = np.linalg.svd(near - c, full_matrices=False)
        n = vt[2] * (1.0 if vt[2] @ n >= 0 else -1.0)
        d = -float(n @ c)
    r, t = np.asarray(cal.rotation, np.float64), np.asarray(cal.translation, np.float64)
    n_c = r @ n
    d_c = d - float(n_c @ t)
    if n_c[1] > 0:   # up is the camera's -y
        n_c, d_c = -n_c, -d_c
    return n_c, d_c


def shin_weights(rest_vertices: np.ndarray, rest_joints: np.ndarray, foot_sets: dict) -> dict:
    """Per foot, the weight (V,) with which each vertex follows its move: 1 on the foot, falling linearly
    with the rest height from the ankle to the knee on that leg's side, 0 elsewhere.

    Parameters
    ----------
    rest_vertices : (V, 3) float64
        The template at rest (Z up).
    rest_joints : (20, 3) float64
        Its common joints (``Template.joint_positions``).
    foot_sets : dict of str to (n,) int64
        ``foot_l`` and / or ``foot_r`` vertex indices (the anchors' end sets).
    """
    from .skeleton import JOINT_NAMES

    v = np.asarray(rest_vertices, np.float64)
    j = {n: rest_joints[JOINT_NAMES.index(n)] for n in ("KneeLeft", "AnkleLeft", "KneeRight", "AnkleRight")}
    # which leg a vertex below the knees is on: the nearer of the two knee-ankle midpoints, horizontally
    mid = {s: 0.5 * (j[f"Knee{s}"] + j[f"Ankle{s}"]) for s in ("Left", "Right")}
    left = (np.linalg.norm(v[:, :2] - mid["Left"][:2], axis=1) < np.linalg.norm(v[:, :2] - mid["Right"][:2], axis=1))
    out = {}
    for part, side, on_side in (("foot_l", "Left", left), ("foot_r", "Right", ~left)):
        if part not in foot_sets:
            continue
        knee, ankle = j[f"Knee{side}"][2], j[f"Ankle{side}"][2]
        w = np.clip((knee - v[:, 2]) / max(knee - ankle, 1e-6), 0.0, 1.0) * on_side
        w[np.asarray(foot_sets[part], np.int64)] = 1.0
        out[part] = w
    return out


def soles_on_floor(model_cam: np.ndarray, weights: dict, floor: tuple, *, focal_error: float | None = None,
                   params: FloorContactParams = FloorContactParams()) -> tuple[np.ndarray, FloorContact]:
    """Each foot moved along the floor's normal until its lowest vertex touches the floor (module docstring).

    Parameters
    ----------
    model_cam : (V, 3) float64
        The model in the color camera frame as fitted (through the reported intrinsics).
    weights : dict of str to (V,) float64
        :func:`shin_weights`.
    floor : (normal, offset)
        :func:`floor_in_color`, the true color camera frame.
    focal_error : float, optional
        ``measurements.color_focal_error``'s ``s``: the floor is carried into the model's frame
        (``x, y`` divided by ``1 + s``); None or 0 leaves it as it is.

    Returns
    -------
    moved : (V, 3) float64
    contact : FloorContact
    """
    n, d = np.asarray(floor[0], np.float64), float(floor[1])
    if focal_error:
        # p_true = D p_model with D = diag(1 + s, 1 + s, 1): the plane n . p_true + d = 0 in the model's frame
        n = n * np.array([1.0 + focal_error, 1.0 + focal_error, 1.0])
        scale = np.linalg.norm(n)
        n, d = n / scale, d / scale
    out = np.array(model_cam, np.float64)
    moves = {}
    for part, w in weights.items():
        on_foot = w >= 1.0 - 1e-9   # the foot (and shin vertices level with the ankle)
        lift = -float((out[on_foot] @ n + d).min()) if on_foot.any() else 0.0
        if not np.isfinite(lift) or abs(lift) > params.max_move_m:
            lift = 0.0
        out += (lift * w)[:, None] * n[None, :]
        moves[part] = lift
    return out, FloorContact(normal=n, offset=d, moves=moves)
