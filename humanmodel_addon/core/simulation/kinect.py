"""The simulated Kinect v1 camera pair: calibration, placement and the depth→color misregistration.

Intrinsics and the depth→color transform are Nicolas Burrus's widely reused
Kinect v1 calibration (technical notes §5.2; ``calibrations.KINECT_V1_BURRUS``,
the one table of it). Lens distortion is ignored
consistently: the images are rendered with ideal pinholes and the capture
reports zero distortion, so undistortion is a no-op for every later stage.

The misregistration (dissertation §5.2.2.1, Fig. 5.4): the capture *reports*
Burrus's calibration, but the color image is rendered with a slightly
different *true* color camera, so depth pixels mapped to color with the
reported calibration land to the right of where the person is, by an amount
growing with the column, the error the dissertation corrects with eq. 5.1.
With the reported color intrinsics ``(fx, cx)`` the true ones are
``fx_true = fx / (1 + scale)`` and ``cx_true = cx - shift_px``, and the true
translation is the reported one minus ``translation_error``. For a point at
reported column ``u`` the mapped column exceeds the true one by about
``shift_px + scale (u - cx) + fx tx_err / z`` pixels.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ..calibrations import KINECT_V1_BURRUS
from ..camera import back_project, project_points
from ..capture import Calibration, Capture, Intrinsics
from ..capture_folder import calibration_from_json
from ..rough_mask import map_depth_to_color
from .truth import Truth

#: Image size of both Kinect v1 streams used here.
KINECT_SIZE = (640, 480)

#: The simulated images are rendered through ideal pinholes.
NO_DISTORTION = (0.0, 0.0, 0.0, 0.0, 0.0)


def burrus_calibration() -> Calibration:
    """The reported (nominal) Kinect v1 calibration: Burrus's (``calibrations.KINECT_V1_BURRUS``) without distortion."""
    c = KINECT_V1_BURRUS
    return Calibration(color=dataclasses.replace(c.color, distortion=NO_DISTORTION),
                       depth=dataclasses.replace(c.depth, distortion=NO_DISTORTION),
                       rotation=np.array(c.rotation, np.float64), translation=np.array(c.translation, np.float64))


@dataclasses.dataclass(frozen=True)
class Misregistration:
    """How the true color camera differs from the reported calibration.

    Attributes
    ----------
    shift_px : float
        Principal-point error: mapped columns land this many pixels right of
        the truth at the principal point.
    scale : float
        Relative focal-length error: the shift grows by ``scale`` pixels per
        pixel of column (~4 px more across a 200 px wide person at 0.02).
    translation_error : (3,) tuple of float
        Reported minus true depth→color translation, metres.
    """

    shift_px: float = 4.0
    scale: float = 0.02
    translation_error: tuple = (0.002, 0.001, 0.0)


def true_calibration(reported: Calibration, mis: Misregistration) -> Calibration:
    """The calibration the simulator renders with, from the reported one and the error."""
    c = reported.color
    color = Intrinsics(fx=c.fx / (1.0 + mis.scale), fy=c.fy / (1.0 + mis.scale), cx=c.cx - mis.shift_px, cy=c.cy,
                       width=c.width, height=c.height)
    return Calibration(color=color, depth=reported.depth, rotation=reported.rotation.copy(),
                       translation=reported.translation - np.asarray(mis.translation_error, np.float64))


@dataclasses.dataclass(frozen=True)
class CameraPlacement:
    """Where the depth camera stands in template (world) space.

    Attributes
    ----------
    position : (3,) tuple of float
        Depth camera centre, metres, template frame (Z up; the person faces -Y
        so the camera stands at negative Y looking toward +Y).
    pitch_deg : float
        Tilt of the view direction, positive = looking down.
    yaw_deg : float
        Turn about the vertical, positive = view direction turns toward +X.
    roll_deg : float
        Roll about the view direction (camera z axis).
    """

    position: tuple = (0.0, -2.5, 0.9)
    pitch_deg: float = 0.0
    yaw_deg: float = 0.0
    roll_deg: float = 0.0


def _rot(axis: int, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


#: Template axes -> OpenCV camera axes for a level camera looking along +Y:
#: camera x right = template +X, camera y down = template -Z, camera z forward = template +Y.
#: (A camera facing the person sees the person's left, +X, on the image's right.)
LEVEL_VIEW = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def camera_rotation(placement: CameraPlacement) -> np.ndarray:
    """(3, 3) rotation taking template-frame vectors to the depth camera's OpenCV frame."""
    # In camera axes: pitch about x (down = +), yaw about y, roll about z.
    pitch = _rot(0, np.radians(placement.pitch_deg))
    yaw = _rot(1, -np.radians(placement.yaw_deg))
    roll = _rot(2, np.radians(placement.roll_deg))
    return roll @ pitch @ yaw @ LEVEL_VIEW


def template_to_camera(points: np.ndarray, placement: CameraPlacement) -> np.ndarray:
    """Template-frame points to the depth camera frame.

    Parameters
    ----------
    points : (N, 3) float64
        Metres, template frame (Z up, person facing -Y, person's left on +X).
    placement : CameraPlacement

    Returns
    -------
    (N, 3) float64
        Metres, depth camera frame, OpenCV convention (x right, y down, z forward).
    """
    r = camera_rotation(placement)
    return (np.asarray(points, np.float64) - np.asarray(placement.position, np.float64)) @ r.T


@dataclasses.dataclass(frozen=True)
class CameraView:
    """Where the sensor stands for one capture, and the body seen from it.

    Attributes
    ----------
    placement : CameraPlacement
    rotation : (3, 3) float64
        Template axes to the depth camera's (``camera_rotation(placement)``).
    reported : Calibration
        What the capture reports (Burrus's, :func:`burrus_calibration`).
    true : Calibration
        What the images are rendered with (:func:`true_calibration`).
    misregistration : Misregistration
    points_depth, points_color : (V, 3) float64
        The posed vertices in the depth and the TRUE color camera frames, metres.
    """

    placement: CameraPlacement
    rotation: np.ndarray
    reported: Calibration
    true: Calibration
    misregistration: Misregistration
    points_depth: np.ndarray
    points_color: np.ndarray


def place_camera(posed: np.ndarray, part: dict, real: dict, misregistration: Misregistration, *,
                 fit_in_frame: bool = True) -> CameraView:
    """Aim the sensor at mid-body and back off until the whole person fits both images.

    Parameters
    ----------
    posed : (V, 3) float64
        The posed body in the room (template axes).
    part : dict
        The participant (``population.sample_participant``): ``stature_m`` and
        ``camera``, where the distance used and the placement are recorded.
    real : dict
        The realism draws: a per-participant ``misregistration`` when jittered.
    misregistration : Misregistration
        Used when ``real`` has none.
    fit_in_frame : bool
        False keeps the sampled distance (a person cut by the image border).
    """
    cam = part["camera"]
    reported = burrus_calibration()
    mis = (Misregistration(real["misregistration"]["shift_px"], real["misregistration"]["scale"],
                           tuple(real["misregistration"]["translation_error"]))
           if "misregistration" in real else misregistration)
    true_cal = true_calibration(reported, mis)
    distance = cam["distance_m"]
    for _ in range(30):
        mid = 0.5 * part["stature_m"]
        pitch = np.degrees(np.arctan2(cam["height_m"] - mid, distance)) + cam["pitch_jitter_deg"]
        placement = CameraPlacement(position=(cam["lateral_m"], -distance, cam["height_m"]), pitch_deg=float(pitch),
                                    yaw_deg=cam["yaw_deg"])
        p_depth = template_to_camera(posed, placement)
        p_color = p_depth @ true_cal.rotation.T + true_cal.translation
        ok = True
        for pts, k in ((p_depth, true_cal.depth), (p_color, true_cal.color)):
            xy = project_points(pts, k.matrix())
            if xy[:, 0].min() < 12 or xy[:, 1].min() < 12 or xy[:, 0].max() > k.width - 13 \
                    or xy[:, 1].max() > k.height - 13:
                ok = False
        if ok or not fit_in_frame:
            break
        distance += 0.05
    part["camera"]["distance_used_m"] = float(distance)
    part["camera"]["placement"] = {"position": list(placement.position), "pitch_deg": placement.pitch_deg,
                                   "yaw_deg": placement.yaw_deg, "roll_deg": placement.roll_deg}
    r_cam = camera_rotation(placement)
    return CameraView(placement=placement, rotation=r_cam, reported=reported, true=true_cal, misregistration=mis,
                      points_depth=p_depth, points_color=p_color)


def measure_misregistration(capture: Capture, truth: Truth) -> dict:
    """How far the body mask, mapped to color with the reported calibration, lands from the true silhouette.

    Every body-mask depth pixel is mapped to the color image with the
    capture's (reported) calibration and the SDK-style mapping
    (``rough_mask.map_depth_to_color``). Per color row, the
    leftmost and rightmost mapped columns are compared with the leftmost and
    rightmost columns of the true silhouette (``alpha >= 0.5``).

    Returns
    -------
    dict
        ``left_px``, ``right_px``: median column offset (mapped - true) of the
        left and right outer edges (positive = shifted right, as in Fig. 5.4);
        ``rows``: rows compared.
    """
    uv, _ = map_depth_to_color(capture)
    pts = uv[capture.body_index & (capture.depth > 0)]
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    H, W = truth.alpha.shape
    rows = np.clip(np.round(pts[:, 1]).astype(int), 0, H - 1)
    lo = np.full(H, np.inf)
    hi = np.full(H, -np.inf)
    np.minimum.at(lo, rows, pts[:, 0])
    np.maximum.at(hi, rows, pts[:, 0])
    fg = truth.alpha >= 0.5
    has = fg.any(axis=1)
    cols = np.arange(W)
    t_lo = np.where(has, np.where(fg, cols, W).min(axis=1), np.nan)
    t_hi = np.where(has, np.where(fg, cols, -1).max(axis=1), np.nan)
    ok = has & np.isfinite(lo) & np.isfinite(hi)
    return {"left_px": float(np.median(lo[ok] - t_lo[ok])), "right_px": float(np.median(hi[ok] - t_hi[ok])),
            "rows": int(ok.sum())}


def rendering_calibration(truth: Truth) -> Calibration:
    """The calibration the simulator really rendered with (the capture reports a slightly wrong one)."""
    return calibration_from_json(truth.participant["calibration_true"])


def as_reported_camera(points_color: np.ndarray, truth: Truth, capture: Capture) -> np.ndarray:
    """True color-camera points as the pipeline sees them: same pixel and depth under the reported camera.

    The pipeline reads the image with the capture's (reported) color
    intrinsics; the simulator rendered it with the true ones (the
    misregistration of Fig. 5.4). A model that fits the image therefore sits,
    in 3D, where the reported camera puts those pixels. Comparing a model
    with the truth in 3D maps each true point to that place, so the error
    measures shape and rig, not the deliberate calibration error.

    Parameters
    ----------
    points_color : (N, 3) float64
        Points in the TRUE color camera frame (e.g. ``truth.vertices_camera``).
    """
    p = np.asarray(points_color, np.float64)
    xy = project_points(p, rendering_calibration(truth).color.matrix())
    return back_project(xy, p[:, 2], capture.calibration.color.matrix())


def true_joints_as_reported(truth: Truth, capture: Capture) -> np.ndarray:
    """(20, 3) true joints in the reported color camera frame (see :func:`as_reported_camera`)."""
    cal = rendering_calibration(truth)
    color = np.asarray(truth.joints) @ cal.rotation.T + cal.translation
    return as_reported_camera(color, truth, capture)
