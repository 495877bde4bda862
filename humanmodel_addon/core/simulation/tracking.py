"""What the sensor tracks: the 20 Kinect joints with noise, and the face.

The joints of the posed rig with 1-3 cm Gaussian noise; the face position
(head centroid), scale (head height over the template's) and rotation from
the posed head.
"""
from __future__ import annotations

import numpy as np

from ..capture import TRACKED, Face, Joints
from ..skeleton import JOINT_NAMES
from ..template import Template
from .body import Body
from .kinect import LEVEL_VIEW, CameraView, template_to_camera
from .pose import Posed


def euler_pitch_yaw_roll(m: np.ndarray) -> np.ndarray:
    """(pitch, yaw, roll) degrees of ``m = Rz(roll) Ry(yaw) Rx(pitch)``."""
    yaw = np.arcsin(np.clip(-m[2, 0], -1, 1))
    pitch = np.arctan2(m[2, 1], m[2, 2])
    roll = np.arctan2(m[1, 0], m[0, 0])
    return np.degrees([pitch, yaw, roll])


def track(template: Template, body: Body, posed: Posed, camera: CameraView, part: dict,
          rng: np.random.Generator) -> tuple[np.ndarray, Joints, Face]:
    """The skeleton and the face the sensor reports.

    Returns
    -------
    joints_depth : (20, 3) float64
        The true joints, metres, depth camera frame.
    joints : Joints
        With noise (``part["joint_noise_sigma_m"]``), all tracked.
    face : Face
        Drawn for every capture (whether it is reported or not), so the draws that follow stay the same.
    """
    shaped, joints_world, placement, r_cam, yaw = (body.shaped, posed.joints, camera.placement, camera.rotation,
                                                   posed.yaw)
    vertices = posed.vertices
    joints_depth = template_to_camera(joints_world, placement)
    noisy = joints_depth + rng.normal(0, part["joint_noise_sigma_m"], joints_depth.shape)
    joints = Joints(positions=noisy, states=np.full(len(JOINT_NAMES), TRACKED, np.int8))
    head_w = template.weight_matrix()[:, template.bone_index("head")] >= 0.5
    head_centre = template_to_camera(vertices[head_w].mean(axis=0, keepdims=True), placement)[0]
    scale = float(np.ptp(shaped[head_w, 2]) / np.ptp(template.vertices[head_w, 2]))
    # Head orientation relative to squarely facing a level camera (Rz(roll) Ry(yaw) Rx(pitch)).
    m = r_cam @ yaw @ LEVEL_VIEW.T
    face = Face(position=head_centre + rng.normal(0, 0.005, 3), scale=scale * float(np.exp(rng.normal(0, 0.02))),
                rotation=euler_pitch_yaw_roll(m) + rng.normal(0, 1.5, 3))
    return joints_depth, joints, face
