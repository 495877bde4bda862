"""The color image: a supersampled render of the clothed body, Lambert shading, over a photograph or a room.

Rendered through the TRUE color camera (:func:`.kinect.true_calibration`)
``supersample`` x ``supersample`` times per pixel and box-filtered (or with a
camera-like pixel filter, :func:`.realism.filter_downsample`), so the true
alpha is the exact covered fraction of each pixel. Beside the person, patches
coloured like their clothes (the hard case for matting).
"""
from __future__ import annotations

from typing import Callable

import cv2
import numpy as np

from ..camera import project_points
from ..errors import HumanModelError
from ..mesh import vertex_normals
from ..raster import rasterize
from ..skeleton import JOINT_NAMES
from .body import Body
from .clothes import albedo
from .kinect import KINECT_SIZE, CameraView, template_to_camera
from .params import SimulatorParams
from .realism import filter_downsample, paint_lookalikes, relight_background

#: A background provider: (rng, width, height) -> (height, width, 3) uint8 RGB.
BackgroundProvider = Callable[[np.random.Generator, int, int], np.ndarray]


def procedural_background(rng: np.random.Generator, width: int, height: int) -> np.ndarray:
    """A textured room without photographs: a shaded wall, furniture-like blocks, noise.

    Used when no photograph provider is given (the committed sample, ``make demo``).

    Returns
    -------
    (height, width, 3) uint8 RGB
    """
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    base = rng.uniform(120, 220, 3).astype(np.float32)
    img = base * (0.85 + 0.15 * (xx / width))[..., None] * (0.9 + 0.1 * (1 - yy / height))[..., None]
    for _ in range(int(rng.integers(6, 12))):
        x0, y0 = int(rng.integers(0, width)), int(rng.integers(0, height))
        w, h = int(rng.integers(30, width // 2)), int(rng.integers(30, height // 2))
        img[y0:y0 + h, x0:x0 + w] = rng.uniform(20, 240, 3)
    for s in (3, 11, 40):
        small = rng.normal(0, 1, (height // s + 2, width // s + 2, 3)).astype(np.float32)
        img += 10 * cv2.resize(small, (width, height), interpolation=cv2.INTER_CUBIC)
    return np.clip(img, 0, 255).astype(np.uint8)


def lookalike_patch(bg: np.ndarray, rng: np.random.Generator, colour, near_xy, size) -> np.ndarray:
    """Paint a textured patch of a colour close to the person's next to them (a hard case for matting)."""
    out = bg.astype(np.float32)
    H, W = bg.shape[:2]
    w, h = int(size[0]), int(size[1])
    x0 = int(np.clip(near_xy[0], 0, W - 1))
    y0 = int(np.clip(near_xy[1], 0, H - 1))
    x1, y1 = min(W, x0 + w), min(H, y0 + h)
    if x1 <= x0 or y1 <= y0:
        return bg
    c = np.asarray(colour, np.float32) + rng.normal(0, 8, 3)
    patch = c + rng.normal(0, 6, (y1 - y0, x1 - x0, 3))
    out[y0:y1, x0:x1] = patch
    return np.clip(out, 0, 255).astype(np.uint8)


def render_color(body: Body, camera: CameraView, joints_world: np.ndarray, part: dict, real: dict,
                 params: SimulatorParams, background: BackgroundProvider,
                 rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Render the color image and its truth.

    Parameters
    ----------
    body : Body
    camera : CameraView
        The posed body in the true color camera (``points_color``) and the placement.
    joints_world : (20, 3) float64
        The posed joints in the room (where the look-alike patches go).
    part, real : dict
        The participant's clothes; the realism draws (lighting, look-alikes).
    params : SimulatorParams
    background : callable
        ``(rng, width, height) -> (height, width, 3) uint8`` RGB.
    rng : numpy.random.Generator
        The participant's main generator.

    Returns
    -------
    color : (H, W, 3) uint8
        RGB, with sensor noise.
    alpha : (H, W) float64
        The true alpha (covered fraction of each pixel, filtered).
    surface_color : (H, W, 3) uint8
        The true unshaded colour of every covered pixel, 0 where the alpha is 0.
    """
    W, H = KINECT_SIZE
    rest, region, tris = body.rest, body.region, body.triangles
    p_color, true_cal, placement, r_cam = camera.points_color, camera.true, camera.placement, camera.rotation
    s = params.supersample
    xy_c = project_points(p_color, true_cal.color.matrix())
    rc = rasterize(xy_c, p_color[:, 2], tris, width=W, height=H, supersample=s)
    hit = rc.covered
    rest_at = rc.interpolate(rest)[hit]
    corner = rc.triangles[rc.triangle[hit], np.argmax(rc.barycentric[hit], axis=1)]
    albedo_s = albedo(region[corner], rest_at, part["clothing"], rng)
    n_cam = vertex_normals(p_color, tris)
    n_s = rc.interpolate(n_cam)[hit]
    n_s /= np.maximum(np.linalg.norm(n_s, axis=1, keepdims=True), 1e-9)
    view = -rc.interpolate(p_color)[hit]
    view /= np.linalg.norm(view, axis=1, keepdims=True)
    n_s = np.where(((n_s * view).sum(axis=1) < 0)[:, None], -n_s, n_s)
    lighting = real.get("lighting")
    light = np.array([0.3, -0.6, -0.75]) if lighting is None else np.asarray(lighting["direction"])
    light /= np.linalg.norm(light)
    if lighting is None:
        shade = 0.5 + 0.5 * np.clip(n_s @ light, 0, 1)
    else:
        light = r_cam @ light  # the light's direction is given in the room (template axes)
        shade = lighting["ambient"] + lighting["key"] * np.clip(n_s @ light, 0, 1)
    shaded = np.zeros(hit.shape + (3,))
    shaded[hit] = albedo_s * shade[:, None]
    albedo_full = np.zeros(hit.shape + (3,))
    albedo_full[hit] = albedo_s
    if params.pixel_filter_px > 0:
        def to_pixels(v):
            return filter_downsample(v, s, params.pixel_filter_px)
    else:
        to_pixels = rc.downsample
    alpha = to_pixels(hit.astype(np.float64))
    alpha = np.where(alpha > 1 - 1e-9, 1.0, np.where(alpha < 1e-9, 0.0, alpha))
    fg_sum = to_pixels(shaded)  # filtered over samples, uncovered counted as 0
    if lighting is not None:
        fg_sum = fg_sum * np.asarray(lighting["tint"])
    bg = background(rng, W, H)
    if bg.shape != (H, W, 3) or bg.dtype != np.uint8:
        raise HumanModelError(f"background provider returned {bg.shape} {bg.dtype}; expected ({H}, {W}, 3) uint8")
    # Colours close to the person's next to them: a patch like the trousers beside a leg, one like the shirt.
    ys, xs = np.nonzero(alpha > 0)
    bg = lookalike_patch(bg, rng, part["clothing"]["trousers"], (xs.max() + rng.integers(3, 25), ys.max() - 160),
                         (rng.integers(40, 90), rng.integers(60, 140)))
    bg = lookalike_patch(bg, rng, part["clothing"]["shirt"], (xs.min() - rng.integers(60, 110), ys.min() + 80),
                         (rng.integers(40, 80), rng.integers(50, 110)))
    if lighting is not None:
        bg = relight_background(bg, lighting)
    if "lookalike" in real:
        j_col = project_points(template_to_camera(joints_world, placement) @ true_cal.rotation.T
                               + true_cal.translation, true_cal.color.matrix())
        ix = {n: JOINT_NAMES.index(n) for n in ("HandLeft", "HandRight", "ShoulderLeft", "ElbowLeft",
                                                  "ShoulderRight", "ElbowRight")}
        hands_xy = j_col[[ix["HandLeft"], ix["HandRight"]]]
        arms_xy = 0.5 * (j_col[[ix["ShoulderLeft"], ix["ShoulderRight"]]] + j_col[[ix["ElbowLeft"], ix["ElbowRight"]]])
        bg = paint_lookalikes(bg, real["lookalike"], part["clothing"], hands_xy, arms_xy)
    color = fg_sum + (1.0 - alpha)[..., None] * bg.astype(np.float64)
    color += rng.normal(0, params.color_noise, color.shape)
    color = np.clip(np.round(color), 0, 255).astype(np.uint8)
    with np.errstate(invalid="ignore", divide="ignore"):
        surface = to_pixels(albedo_full) / alpha[..., None]
    surface_color = np.where(alpha[..., None] > 0, np.clip(np.round(surface), 0, 255), 0).astype(np.uint8)
    return color, alpha, surface_color
