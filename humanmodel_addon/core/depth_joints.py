"""Joint depths from the depth image: the skeleton's z, re-measured on the body's surface.

Beyond the dissertation. A Kinect v1 reports joints with 1-3 cm of noise, in
depth as much as across the image, while its depth image measures the body's
front surface to a few millimetres. For a limb or hip joint this module reads
the depth image around the joint's own depth-camera pixel (the joints live in
the depth camera's frame, so no colour registration is involved), keeps the
person's pixels (``body_index``), and puts the joint that far behind the
measured surface as the placed template's joint is behind its own front
surface there.

Frames: joints in the depth camera frame (metres, OpenCV axes, as in
``Capture.joints``); the placed template in the color camera frame; the
calibration's ``P_c = R P_d + t`` links them.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .camera import project_points
from .capture import NOT_TRACKED
from .skeleton import JOINT_NAMES

#: Joints re-measured: the shoulders, knees and ankles, whose front surface is broad
#: enough for a window around a noisy joint to stay on it. (Elbows and wrists are
#: too thin: measured on the simulator, their windows reach the background and the
#: rig got worse; ``make bench`` shows the gain on the others.)
DEPTH_JOINTS = ("ShoulderLeft", "ShoulderRight", "KneeLeft", "KneeRight", "AnkleLeft", "AnkleRight")


@dataclasses.dataclass(frozen=True)
class DepthJointsParams:
    """Options of the depth re-measurement.

    Attributes
    ----------
    window_m : float
        Half-width of the depth-image window read around a joint, metres at
        the joint's distance.
    max_change_m : float
        A re-measured depth further than this from the sensor's is refused
        (the window saw another body part or the background).
    min_pixels : int
        Fewest person pixels in the window.
    """

    window_m: float = 0.02
    max_change_m: float = 0.08
    min_pixels: int = 5


def joint_depth_offsets(capture, placed_cam: np.ndarray, placed_joints_cam: np.ndarray, *,
                        params: DepthJointsParams = DepthJointsParams()) -> dict:
    """Per re-measured joint, how far to move it along the depth camera's z (metres).

    Parameters
    ----------
    capture : Capture
        Needs ``joints``, ``depth``, ``calibration`` and ``body_index`` (the
        samples must be the person's); without a body index nothing is
        re-measured.
    placed_cam : (V, 3) float64
        The placed template's vertices, color camera frame.
    placed_joints_cam : (20, 3) float64
        The placed template's joints, color camera frame.

    Returns
    -------
    dict of str to float
        Joint name -> (measured surface + template's joint-to-surface depth)
        minus the sensor joint's z. Joints that are untracked, off the image,
        on too few person pixels or moved by more than ``max_change_m`` are
        left out.
    """
    cal = capture.calibration
    R, t = np.asarray(cal.rotation, np.float64), np.asarray(cal.translation, np.float64)
    k = cal.depth
    K = k.matrix()
    depth = capture.depth
    h, w = depth.shape
    if capture.depth is None or capture.body_index is None or not capture.body_index.any():
        return {}  # without the person's pixels a window could be reading the wall
    body = capture.body_index
    joints = capture.joints.positions
    tracked = capture.joints.states
    v_d = (placed_cam - t) @ R          # the template in the depth frame
    tj_d = (placed_joints_cam - t) @ R
    vxy = np.column_stack([v_d[:, 0] / v_d[:, 2], v_d[:, 1] / v_d[:, 2]])
    out = {}
    for name in DEPTH_JOINTS:
        i = JOINT_NAMES.index(name)
        p = joints[i]
        if tracked[i] == NOT_TRACKED or not np.all(np.isfinite(p)) or p[2] <= 0:
            continue
        u, v = project_points(p[None], K, k.distortion)[0]
        r = max(1, int(round(params.window_m * k.fx / p[2])))
        u0, u1 = int(round(u)) - r, int(round(u)) + r + 1
        v0, v1 = int(round(v)) - r, int(round(v)) + r + 1
        if u0 < 0 or v0 < 0 or u1 > w or v1 > h:
            continue
        patch = depth[v0:v1, u0:u1].astype(np.float64) / 1000.0
        ok = patch > 0
        ok &= body[v0:v1, u0:u1]
        if ok.sum() < params.min_pixels:
            continue
        surface = float(np.median(patch[ok]))
        # how deep the template's joint sits behind its own front surface, read the
        # same way: the median over the front half of its vertices in the window
        q = tj_d[i]
        near = np.hypot(vxy[:, 0] - q[0] / q[2], vxy[:, 1] - q[1] / q[2]) * q[2] < params.window_m
        near &= v_d[:, 2] < q[2]
        if near.sum() < params.min_pixels:
            continue
        behind = q[2] - float(np.median(v_d[near, 2]))
        dz = surface + behind - p[2]
        if abs(dz) <= params.max_change_m:
            out[name] = dz
    return out
