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
from ..capture import Calibration, Intrinsics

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


def project(points_cam: np.ndarray, k: Intrinsics) -> np.ndarray:
    """Ideal pinhole projection (``camera.project_points``): (N, 3) camera-frame metres -> (N, 2) (x, y) pixels."""
    return project_points(points_cam, k.matrix())


def depth_to_color_pixels(depth_mm: np.ndarray, cal: Calibration) -> np.ndarray:
    """Map every depth pixel to the color image with a calibration (the SDK's mapping function).

    Parameters
    ----------
    depth_mm : (h, w) uint16
        Millimetres, 0 = no data.
    cal : Calibration

    Returns
    -------
    (h, w, 2) float64
        (x, y) color pixels; NaN where there is no depth.
    """
    h, w = depth_mm.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    z = depth_mm.astype(np.float64) / 1000.0
    p = back_project(np.stack([xs.ravel(), ys.ravel()], axis=1), z.ravel(), cal.depth.matrix())
    pc = p @ cal.rotation.T + cal.translation
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = project(pc, cal.color).reshape(h, w, 2)
    uv[depth_mm == 0] = np.nan
    return uv
