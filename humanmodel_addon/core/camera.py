"""Pinhole cameras and the one transform between template space and a camera facing it.

Template space: metres, Z up, the body facing -Y. Camera space: OpenCV's
(x right, y down, z forward). A camera in front of the template looks along +Y
from the -Y side; the person's left (+X) appears on the image's right.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .errors import HumanModelError

#: Rows are the camera axes in template coordinates: x_cam = +X, y_cam = -Z, z_cam = +Y.
FRONT_VIEW_ROTATION = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


@dataclasses.dataclass(frozen=True)
class PinholeCamera:
    """A camera: ``p_cam = rotation @ p + translation``, pixels = K p_cam / z.

    Attributes
    ----------
    matrix : (3, 3) float64
        Intrinsics K.
    width, height : int
    rotation : (3, 3) float64
        World (template) to camera rotation.
    translation : (3,) float64
        Metres.
    """

    matrix: np.ndarray
    width: int
    height: int
    rotation: np.ndarray
    translation: np.ndarray

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) world points to camera space."""
        return np.asarray(points, np.float64) @ self.rotation.T + self.translation

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project world points: ``(x, y)`` pixels (N, 2) and camera depth z (N,)."""
        pc = self.to_camera(points)
        z = pc[:, 2]
        if np.any(z <= 0):
            raise HumanModelError("points behind the camera cannot be projected")
        uv = pc @ self.matrix.T
        return uv[:, :2] / uv[:, 2:3], z


def intrinsics_matrix(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """The 3x3 camera matrix."""
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def front_camera(vertices: np.ndarray, *, distance: float = 2.5, focal: float = 525.0, width: int = 640,
                 height: int = 480) -> PinholeCamera:
    """A camera facing the template from ``distance`` metres, aimed at its bounding-box centre.

    The placement depends only on the mesh's own extent, so moving the mesh
    moves the camera with it (what the camera sees is translation-invariant).
    """
    v = np.asarray(vertices, np.float64)
    centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
    eye = centre - np.array([0.0, distance, 0.0])
    t = -FRONT_VIEW_ROTATION @ eye
    return PinholeCamera(intrinsics_matrix(focal, focal, (width - 1) / 2, (height - 1) / 2), width, height,
                         FRONT_VIEW_ROTATION.copy(), t)


def depth_points_to_color(points: np.ndarray, calibration) -> tuple[np.ndarray, np.ndarray]:
    """Project depth-camera-frame points into the color image.

    Parameters
    ----------
    points : (N, 3) float64
        Metres, depth camera frame (OpenCV axes).
    calibration : capture.Calibration

    Returns
    -------
    xy : (N, 2) float64
        Color pixels ``(x, y)``, with the color camera's lens distortion.
    z : (N,) float64
        Depth in the color camera frame, metres.
    """
    import cv2

    p = np.asarray(points, np.float64) @ np.asarray(calibration.rotation, np.float64).T
    p = p + np.asarray(calibration.translation, np.float64)
    if np.any(p[:, 2] <= 0):
        raise HumanModelError("a joint lies behind the color camera; expected the person in front of the sensor")
    xy, _ = cv2.projectPoints(p.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), calibration.color.matrix(),
                              np.asarray(calibration.color.distortion, np.float64))
    return xy.reshape(-1, 2), p[:, 2]


def project_points(points_cam: np.ndarray, matrix: np.ndarray, distortion=None) -> np.ndarray:
    """Camera-frame points to pixels, with OpenCV's lens distortion when it is not zero.

    Parameters
    ----------
    points_cam : (N, 3) float64
        Metres, camera frame (OpenCV axes), in front of the camera.
    matrix : (3, 3) float64
        The camera matrix K.
    distortion : (k,) float64, optional
        OpenCV distortion coefficients; None or all zero for a pinhole.

    Returns
    -------
    (N, 2) float64
        Pixels ``(x, y)``, origin top-left, y down.
    """
    import cv2

    p = np.asarray(points_cam, np.float64).reshape(-1, 3)
    dist = np.zeros(5) if distortion is None else np.asarray(distortion, np.float64)
    if np.any(dist != 0):
        xy, _ = cv2.projectPoints(p.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), matrix, dist)
        return xy.reshape(-1, 2)
    z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.column_stack([matrix[0, 0] * p[:, 0] / z + matrix[0, 2], matrix[1, 1] * p[:, 1] / z + matrix[1, 2]])


def project_columns_float32(x: np.ndarray, y: np.ndarray, z: np.ndarray, matrix: np.ndarray,
                            distortion) -> tuple[np.ndarray, np.ndarray]:
    """:func:`project_points` in float32 for many points given as columns (the texture bake's texels).

    Parameters
    ----------
    x, y, z : (N,) float32
        Camera-frame coordinates, metres; ``z`` positive.
    matrix : (3, 3) float64
    distortion : (k,) float64
        With any non-zero coefficient the points go through :func:`project_points` (OpenCV).

    Returns
    -------
    x, y : (N,) float32
        Pixels.
    """
    distortion = np.asarray(distortion, np.float64)
    if np.any(distortion != 0):
        xy = project_points(np.column_stack([x, y, z]), matrix, distortion).astype(np.float32)
        return xy[:, 0].copy(), xy[:, 1].copy()
    inv = np.float32(1.0) / z
    return (x * inv * np.float32(matrix[0, 0]) + np.float32(matrix[0, 2]),
            y * inv * np.float32(matrix[1, 1]) + np.float32(matrix[1, 2]))


def back_project(xy: np.ndarray, z: np.ndarray, matrix: np.ndarray, distortion=None) -> np.ndarray:
    """Pixels at given camera depths to camera-frame points (undoing the lens distortion): the inverse
    of :func:`project_points`.

    Parameters
    ----------
    xy : (N, 2) float64
        Pixels ``(x, y)``.
    z : (N,) float64
        Depths along the camera's z axis, metres.
    matrix, distortion
        As for :func:`project_points`.

    Returns
    -------
    (N, 3) float64
    """
    import cv2

    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    z = np.asarray(z, np.float64).reshape(-1)
    dist = np.zeros(5) if distortion is None else np.asarray(distortion, np.float64)
    if np.any(dist != 0):
        norm = cv2.undistortPoints(xy.reshape(-1, 1, 2), matrix, dist).reshape(-1, 2)
    else:
        norm = np.column_stack([(xy[:, 0] - matrix[0, 2]) / matrix[0, 0], (xy[:, 1] - matrix[1, 2]) / matrix[1, 1]])
    return np.column_stack([norm * z[:, None], z])


def pixels_to_uv(xy: np.ndarray, width: int, height: int) -> np.ndarray:
    """Image pixels to the UVs of that image: the one UV convention of the product.

    Pixel ``(x, y)`` covers ``[x - 0.5, x + 0.5)`` (as :mod:`.raster`), so its centre
    is at ``u = (x + 0.5) / W``, ``v = 1 - (y + 0.5) / H`` — Blender's UV origin is
    the image's bottom-left corner, the core's pixel origin its top-left.

    Parameters
    ----------
    xy : (N, 2) float
        Pixels ``(x, y)``, origin top-left, y down.
    width, height : int
        The image's size in pixels.

    Returns
    -------
    (N, 2) float64
        ``(u, v)`` in ``[0, 1]`` for points on the image.
    """
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    return np.column_stack([(xy[:, 0] + 0.5) / width, 1.0 - (xy[:, 1] + 0.5) / height])


def uv_to_pixels(uv: np.ndarray, width: int, height: int) -> np.ndarray:
    """UVs of an image to its pixels: the inverse of :func:`pixels_to_uv` (the same one convention).

    Parameters
    ----------
    uv : (..., 2) float32 or float64
        ``(u, v)``, origin bottom-left.
    width, height : int
        The image's (or texture's) size in pixels.

    Returns
    -------
    (..., 2), the dtype of ``uv``
        Pixels ``(x, y)``, origin top-left, y down; pixel centres on integers.
    """
    uv = np.asarray(uv)
    return np.stack([uv[..., 0] * width - 0.5, (1.0 - uv[..., 1]) * height - 0.5], axis=-1)
