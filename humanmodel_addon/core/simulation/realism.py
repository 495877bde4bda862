"""What makes a simulated capture look like a room seen by a real sensor (the evaluation population, issue 16).

Everything here is switched on by :class:`.params.SimulatorParams` fields
whose defaults keep the tuning population exactly as it was; the evaluation
preset (:func:`.params.evaluation_params`) turns it all on. Draws come
from their own generator (seeded by the participant's seed and
:data:`STREAM`), so switching a feature on never changes the other draws.

Pixel filter
    A camera does not box-filter: the lens and the sensor spread each point
    over more than one pixel. The supersampled render is filtered with a
    Blackman-Harris window ``pixel_filter_px`` pixels wide (Cycles' default
    pixel filter is 1.5 px) centred on each pixel, so edges carry more
    fractional-alpha pixels (independent path-traced renders measured 1.27
    per contour point against 0.77 for the box filter). The true alpha is the
    filtered coverage, so the truth stays exact.
Lighting
    Key light direction, ambient and key strength, a colour tint shared by
    the person and the room, and an uneven brightness of the background.
Look-alike background
    Skin-coloured patches right behind the hands and clothing-coloured ones
    behind the elbows and upper arms (the hard case for matting).
Depth sensors (:func:`sensor_depth`)
    ``kinect_v1``: structured light. The depth comes from a disparity
    quantised to 1/8 px (step ``z^2 / (8 f b)``, ~18 mm at 2.5 m), noise in
    disparity, holes in the projector's shadow beside the person and along
    the edges, flying pixels (depths between person and wall) at the edges.
    ``kinect_v2`` / ``azure``: time of flight. 1 mm steps, noise of a few
    mm, many flying pixels along every depth edge (v2), or edge pixels
    invalidated instead (Azure, which filters them), holes at grazing angles.
    All keep the 640 x 480 frame of the capture format's Kinect v1 layout.
"""
from __future__ import annotations

import cv2
import numpy as np

#: Second stream of random numbers per participant (``default_rng([seed, STREAM])``).
STREAM = 16

#: Depth sensor models of :func:`sensor_depth`.
DEPTH_MODELS = ("kinect_v1", "kinect_v2", "azure")

#: Kinect v1 structured light: projector-camera baseline (m) and the disparity sub-pixel steps per pixel.
KINECT_V1_BASELINE_M = 0.075
KINECT_V1_SUBPIXEL = 8

#: MakeHuman measurement targets in the anny wheel (``mpfb2/targets/<name>-decr|incr``), body only.
MEASURE_TARGETS = (
    "arms/measure-upperarm-length", "arms/measure-lowerarm-length", "arms/measure-upperarm-circ",
    "legs/measure-upperleg-height", "legs/measure-lowerleg-height", "legs/measure-thigh-circ",
    "legs/measure-calf-circ", "torso/measure-shoulder-dist", "torso/measure-waist-circ",
    "torso/measure-hips-circ", "torso/measure-bust-circ", "torso/measure-napetowaist-dist",
    "torso/torso-scale-depth", "neck/measure-neck-circ",
)


def blackman_harris(x: np.ndarray, width: float) -> np.ndarray:
    """The 4-term Blackman-Harris window over ``[-width/2, width/2]`` (0 outside)."""
    t = np.asarray(x, np.float64) / width + 0.5
    a = (0.35875, 0.48829, 0.14128, 0.01168)
    w = a[0] - a[1] * np.cos(2 * np.pi * t) + a[2] * np.cos(4 * np.pi * t) - a[3] * np.cos(6 * np.pi * t)
    return np.where((t >= 0) & (t <= 1), w, 0.0)


def filter_downsample(values: np.ndarray, supersample: int, width_px: float) -> np.ndarray:
    """Sample-resolution values to pixels through a Blackman-Harris pixel filter.

    Parameters
    ----------
    values : (s*H, s*W, ...) float
        Per-sample values (e.g. coverage 0/1, shaded colour times coverage).
    supersample : int
        ``s``; sample ``k`` of pixel ``i`` sits at ``i + (k + 0.5) / s - 0.5``
        (pixel centres at integers).
    width_px : float
        Total window width in pixels; each pixel averages the samples within
        ``width_px / 2`` of its centre with Blackman-Harris weights (summing to 1).

    Returns
    -------
    (H, W, ...) float64
    """
    s = int(supersample)
    v = np.asarray(values, np.float64)
    reach = int(np.ceil((width_px / 2) * s))  # samples beyond the pixel's own on each side
    offsets = np.arange(-reach, s + reach)
    w = blackman_harris((offsets + 0.5) / s - 0.5, width_px)
    w = w / w.sum()

    k = w.reshape(-1, 1)
    flat = v.reshape(v.shape[0], v.shape[1], -1)
    one = np.ones((1, 1))

    def channel(c):
        rows = cv2.sepFilter2D(np.ascontiguousarray(flat[..., c]), cv2.CV_64F, k, one, anchor=(reach, 0),
                               borderType=cv2.BORDER_CONSTANT)[:, ::s]
        return cv2.sepFilter2D(np.ascontiguousarray(rows), cv2.CV_64F, one, k, anchor=(0, reach),
                               borderType=cv2.BORDER_CONSTANT)[::s]

    out = np.stack([channel(c) for c in range(flat.shape[2])], axis=-1)
    return out.reshape(out.shape[:2] + v.shape[2:])


def sample_realism(rng: np.random.Generator, params) -> dict:
    """Per-participant draws of the realism features that ``params`` switches on (JSON-ready)."""
    out: dict = {}
    if params.pose_model == "cooperative":
        lo, hi = params.arm_angle_deg
        out["pose_targets"] = {
            "arm_from_body_deg": [float(rng.uniform(lo, hi)) for _ in range(2)],
            "elbow_bend_deg": [float(rng.uniform(*params.elbow_bend_deg)) for _ in range(2)],
            "forearm_swing_deg": [float(rng.uniform(-10, 10)) for _ in range(2)],
            "leg_from_vertical_deg": [float(rng.uniform(*params.leg_angle_deg)) for _ in range(2)],
            "lean_forward_deg": float(rng.uniform(-1, 1) * params.torso_lean_deg),
            "lean_side_deg": float(rng.uniform(-1, 1) * params.torso_lean_deg * 0.6),
        }
    if params.measure_weight > 0:
        out["measure_targets"] = {n: float(rng.uniform(-1, 1) * params.measure_weight) for n in MEASURE_TARGETS}
    if params.local_shape_m > 0:
        out["local_shape"] = {"amplitude_m": float(rng.uniform(0.3, 1.0) * params.local_shape_m),
                              "wavelength_m": float(rng.uniform(0.18, 0.35)), "seed": int(rng.integers(1 << 31))}
    if params.head_scale != (1.0, 1.0):
        out["head_scale"] = float(rng.uniform(*params.head_scale))
    out["face_tracked"] = bool(rng.random() >= params.no_face_fraction)
    if params.depth_model == "mixed":
        out["depth_model"] = str(rng.choice(DEPTH_MODELS, p=[0.6, 0.2, 0.2]))
    elif params.depth_model != "simple":
        out["depth_model"] = params.depth_model
    if params.misregistration_jitter:
        v1 = out.get("depth_model", "kinect_v1") == "kinect_v1"
        out["misregistration"] = {"shift_px": float(rng.uniform(2.5, 4.5) if v1 else rng.uniform(0.5, 2.0)),
                                  "scale": float(rng.uniform(0.01, 0.03) if v1 else rng.uniform(0.0, 0.01)),
                                  "translation_error": [float(rng.uniform(0, 0.003)), float(rng.uniform(0, 0.002)),
                                                        0.0]}
    if params.light_jitter:
        # toward the light, template axes (the person faces -Y, Z up): in front of the person and above
        d = np.array([rng.uniform(-0.6, 0.6), rng.uniform(-0.9, -0.2), rng.uniform(0.3, 1.0)])
        out["lighting"] = {"direction": (d / np.linalg.norm(d)).tolist(), "ambient": float(rng.uniform(0.3, 0.6)),
                           "key": float(rng.uniform(0.35, 0.7)),
                           "tint": [float(t) for t in rng.uniform(0.9, 1.1, 3)],
                           "background_gain": float(rng.uniform(0.7, 1.2)),
                           "background_ramp": [float(rng.uniform(-0.25, 0.25)), float(rng.uniform(-0.15, 0.15))]}
    if params.lookalike_behind_limbs:
        out["lookalike"] = {"hands": [bool(rng.random() < 0.7) for _ in range(2)],
                            "arms": [bool(rng.random() < 0.5) for _ in range(2)], "seed": int(rng.integers(1 << 31))}
    return out


def relight_background(bg: np.ndarray, lighting: dict) -> np.ndarray:
    """A room photograph under the capture's light: gain, left-right / top-bottom ramp, tint. uint8 RGB."""
    H, W = bg.shape[:2]
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    rx, ry = lighting["background_ramp"]
    gain = lighting["background_gain"] * (1 + rx * (xx / W - 0.5) * 2) * (1 + ry * (yy / H - 0.5) * 2)
    out = bg.astype(np.float32) * gain[..., None] * np.asarray(lighting["tint"], np.float32)
    return np.clip(out, 0, 255).astype(np.uint8)


def paint_lookalikes(bg: np.ndarray, spec: dict, clothing: dict, hands_xy, arms_xy) -> np.ndarray:
    """Soft-edged patches coloured like the person's skin behind the hands and like the sleeves behind the arms.

    Parameters
    ----------
    bg : (H, W, 3) uint8 RGB
    spec : dict
        :func:`sample_realism`'s ``lookalike`` entry.
    clothing : dict
        The participant's colours (``skin``, ``shirt``, ``long_sleeves``).
    hands_xy, arms_xy : (2, 2) float
        Color-image pixels of the left / right hand and of a point on each upper arm.
    """
    rng = np.random.default_rng(spec["seed"])
    out = bg.astype(np.float32)
    H, W = bg.shape[:2]
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)

    def patch(centre, radii, colour, angle):
        c, s = np.cos(angle), np.sin(angle)
        dx, dy = xx - centre[0], yy - centre[1]
        u, v = (c * dx + s * dy) / radii[0], (-s * dx + c * dy) / radii[1]
        m = np.clip((1.0 - np.sqrt(u * u + v * v)) * 6.0, 0, 1)  # soft rim
        if not m.any():
            return
        small = rng.normal(0, 1, (H // 6 + 2, W // 6 + 2, 3)).astype(np.float32)
        tex = np.asarray(colour, np.float32) * rng.uniform(0.85, 1.1) + 7 * cv2.resize(small, (W, H))
        out[:] = out * (1 - m[..., None]) + tex * m[..., None]

    skin = clothing["skin"]
    sleeve = skin if not clothing.get("long_sleeves") else clothing["shirt"]
    for i in range(2):
        if spec["hands"][i]:
            centre = np.asarray(hands_xy[i], np.float32) + rng.uniform(-15, 15, 2)
            patch(centre, rng.uniform(25, 55, 2), skin, rng.uniform(0, np.pi))
        if spec["arms"][i]:
            centre = np.asarray(arms_xy[i], np.float32) + rng.uniform(-10, 10, 2)
            patch(centre, rng.uniform(20, 45, 2), sleeve if rng.random() < 0.5 else clothing["shirt"],
                  rng.uniform(0, np.pi))
    return np.clip(out, 0, 255).astype(np.uint8)


def sensor_depth(z_true: np.ndarray, person: np.ndarray, model: str, rng: np.random.Generator, *,
                 fx: float, shadow_dir: int = 1) -> np.ndarray:
    """A depth image as a sensor makes it from the true per-pixel depth.

    Parameters
    ----------
    z_true : (H, W) float64
        True depth along the optical axis, metres (``inf`` where nothing is hit).
    person : (H, W) bool
        Pixels of the person.
    model : {"kinect_v1", "kinect_v2", "azure"}
    rng : numpy Generator
    fx : float
        Depth camera focal length, pixels.
    shadow_dir : {1, -1}
        Side of the person on which the projector's shadow falls (+1: image right).

    Returns
    -------
    (H, W) uint16
        Millimetres, 0 = no reading.
    """
    z = np.where(np.isfinite(z_true), z_true, 0.0)
    zf = np.where(z > 0, z, 10.0).astype(np.float32)
    near = cv2.erode(zf, np.ones((3, 3), np.uint8))
    far = cv2.dilate(zf, np.ones((3, 3), np.uint8))
    edge = (far - near) > 0.1
    out = z.copy()
    holes = np.zeros(z.shape, bool)
    if model == "kinect_v1":
        fb = fx * KINECT_V1_BASELINE_M
        with np.errstate(divide="ignore"):
            disparity = np.where(z > 0, fb / np.maximum(z, 1e-6), 0.0)
        disparity = disparity + rng.normal(0, 0.06, z.shape)  # ~1.4 mm at 1 m, growing with z^2
        disparity = np.round(disparity * KINECT_V1_SUBPIXEL) / KINECT_V1_SUBPIXEL
        with np.errstate(divide="ignore"):
            out = np.where(disparity > 0, fb / np.maximum(disparity, 1e-9), 0.0)
        # the projector's shadow: background beside the person, as wide as the disparity difference
        z_person = float(np.median(z[person])) if person.any() else 2.5
        z_back = np.where(person, np.nan, z)
        width = np.nan_to_num(fb * (1.0 / z_person - 1.0 / np.where(z_back > 0, z_back, np.inf)), nan=0.0)
        wmax = int(np.ceil(np.clip(width.max(), 0, 40)))
        shadow = np.zeros(z.shape, bool)
        for k in range(1, wmax + 1):
            moved = np.roll(person, shadow_dir * k, axis=1)
            shadow |= moved & ~person & (width >= k)
        holes |= shadow
        band = cv2.dilate(edge.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        holes |= band & (rng.random(z.shape) < 0.35)
        flying = edge & ~holes & (rng.random(z.shape) < 0.25)
    else:
        sigma = 0.0015 if model == "kinect_v2" else 0.001
        out = z + rng.normal(0, 1, z.shape) * (sigma + 0.0008 * z)
        flying = edge & (rng.random(z.shape) < (0.6 if model == "kinect_v2" else 0.15))
        if model == "azure":
            holes |= edge & ~flying & (rng.random(z.shape) < 0.7)
        else:
            holes |= edge & (rng.random(z.shape) < 0.1)
    # flying pixels: a depth between the person and what is behind
    t = rng.uniform(0.15, 0.85, z.shape)
    out = np.where(flying, near + t * (far - near), out)
    mm = np.round(out * 1000.0)
    valid = (mm > 400) & (mm < 8000) & ~holes
    return np.where(valid, mm, 0).astype(np.uint16)
