"""The depth image and the body (player) pixels.

Depth 640x480 from the depth camera's pinhole over the person, a wall and the
floor, with noise ``sigma = depth_noise_mm_at_1m * (z / 1 m)^2`` (1.4 mm at
1 m, ~9 mm at 2.5 m), dropout in a band along depth edges and 1 mm
quantisation; or a sensor's own depth (:func:`.realism.sensor_depth`). The
body mask is the person's depth pixels made ragged (random 1-2 px
erosion/dilation along the edge).
"""
from __future__ import annotations

import cv2
import numpy as np

from ..camera import back_project, project_points
from ..raster import rasterize
from .kinect import KINECT_SIZE, CameraView
from .params import SimulatorParams
from .realism import STREAM, sensor_depth


def ragged(mask: np.ndarray, rng: np.random.Generator, px: int) -> np.ndarray:
    """Erode or dilate a mask's edge by up to ``px`` pixels, varying slowly along it, plus speckle."""
    if px <= 0:
        return mask.copy()
    h, w = mask.shape
    m8 = mask.astype(np.uint8)
    field = cv2.resize(rng.normal(0, 1, (h // 12 + 2, w // 12 + 2)).astype(np.float32), (w, h),
                       interpolation=cv2.INTER_CUBIC)
    out = mask.copy()
    for r in range(1, px + 1):
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        dil = cv2.dilate(m8, k).astype(bool)
        ero = cv2.erode(m8, k).astype(bool)
        out = np.where(field > 0.4 * r, dil, out)
        out = np.where(field < -0.4 * r, ero, out)
    edge = cv2.dilate(m8, np.ones((3, 3), np.uint8)).astype(bool) & ~cv2.erode(m8, np.ones((3, 3), np.uint8)).astype(bool)
    flip = edge & (rng.random(mask.shape) < 0.15)
    return out ^ flip


def render_depth(triangles: np.ndarray, camera: CameraView, part: dict, real: dict, params: SimulatorParams,
                 seed: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Render the depth image and the body mask.

    Parameters
    ----------
    triangles : (T, 3) int
        The body's triangles (``Body.triangles``).
    camera : CameraView
        The posed body in the depth camera (``points_depth``), the placement.
    part : dict
        The participant: ``camera["wall_behind_m"]``.
    real : dict
        The realism draws: a sensor's ``depth_model``.
    params : SimulatorParams
    seed : int
        The participant's seed (the sensor model's own generator).
    rng : numpy.random.Generator
        The participant's main generator.

    Returns
    -------
    depth : (H, W) uint16
        Millimetres, 0 = no data.
    body_index : (H, W) bool
    """
    W, H = KINECT_SIZE
    tris, p_depth, placement, r_cam, cam = (triangles, camera.points_depth, camera.placement, camera.rotation,
                                            part["camera"])
    kd = camera.true.depth
    rd = rasterize(project_points(p_depth, kd.matrix()), p_depth[:, 2], tris, width=W, height=H, supersample=1)
    person_px = rd.covered
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    rays = back_project(np.stack([xx.ravel(), yy.ravel()], axis=1), np.ones(H * W), kd.matrix()).reshape(H, W, 3)
    rays_w = rays @ r_cam  # camera -> template axes (r_cam maps template -> camera)
    origin = np.asarray(placement.position)
    wall_y = cam["wall_behind_m"]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_wall = (wall_y - origin[1]) / rays_w[..., 1]
        t_floor = -origin[2] / rays_w[..., 2]
    t_wall = np.where(t_wall > 0, t_wall, np.inf)
    t_floor = np.where(t_floor > 0, t_floor, np.inf)
    z_bg = np.minimum(t_wall, t_floor)  # rays have camera z = 1, so t is the camera depth
    z_true = np.where(person_px, rd.depth, z_bg)
    if "depth_model" in real:
        depth = sensor_depth(z_true, person_px, real["depth_model"], np.random.default_rng([int(seed), STREAM, 1]),
                             fx=kd.fx)
    z = z_true + rng.normal(0, 1, z_true.shape) * params.depth_noise_mm_at_1m * 1e-3 * z_true ** 2  # sigma ~ z^2
    depth_mm = np.round(z * 1000.0)
    valid = np.isfinite(depth_mm) & (depth_mm > 400) & (depth_mm < 8000)
    zf = np.where(np.isfinite(z_true), z_true, 10.0).astype(np.float32)
    jump = (cv2.dilate(zf, np.ones((3, 3), np.uint8)) - cv2.erode(zf, np.ones((3, 3), np.uint8))) > 0.1
    band = cv2.dilate(jump.astype(np.uint8), np.ones((params.edge_hole_band_px,) * 2, np.uint8)).astype(bool)
    holes = band & (rng.random(z.shape) < params.edge_hole_rate)
    if "depth_model" not in real:
        depth = np.where(valid & ~holes, depth_mm, 0).astype(np.uint16)
    body_index = ragged(person_px, rng, params.mask_ragged_px) & (depth > 0)
    return depth, body_index
