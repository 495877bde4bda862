"""The capture: what one Kinect-style shot of a participant holds (dissertation §6.2).

Conventions
-----------
- Images are numpy arrays indexed ``[row, column]``; pixel coordinates are
  OpenCV's ``(x, y)``: origin at the top-left, x right, y down.
- ``color`` is RGB (not OpenCV's BGR), ``(H, W, 3) uint8``.
- ``depth`` is ``(h, w) uint16`` millimetres, 0 = no data.
- ``body_index`` is ``(h, w) bool`` over the *depth* image: the tracked person.
- 3D points (joints, face position) are metres in the depth camera frame,
  OpenCV camera convention: x right, y down, z forward (away from the sensor).
"""
from __future__ import annotations

import dataclasses
from typing import Optional

import numpy as np

from .errors import HumanModelError
from .skeleton import JOINT_NAMES

#: Tracking state of a joint, as the Kinect SDKs report it.
NOT_TRACKED, INFERRED, TRACKED = 0, 1, 2

#: Largest image side accepted (pixels); guards against absurd files.
MAX_IMAGE_SIDE = 8192


@dataclasses.dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of one camera.

    Attributes
    ----------
    fx, fy, cx, cy : float
        Focal lengths and principal point in pixels.
    width, height : int
        Image size in pixels.
    distortion : tuple of 5 float
        OpenCV order ``(k1, k2, p1, p2, k3)``; zeros for an ideal camera.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    distortion: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)

    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclasses.dataclass(frozen=True)
class Calibration:
    """Color and depth intrinsics and the rigid depth→color transform.

    A point ``P_d`` (metres, depth camera frame) maps to the color camera
    frame as ``P_c = rotation @ P_d + translation``.
    """

    color: Intrinsics
    depth: Intrinsics
    rotation: np.ndarray  # (3, 3) float64
    translation: np.ndarray  # (3,) float64, metres


@dataclasses.dataclass(frozen=True)
class Joints:
    """Skeleton joints on the common joint set (``skeleton.JOINT_NAMES``, Kinect v1's 20).

    Attributes
    ----------
    positions : (J, 3) float64
        Metres, depth camera frame (x right, y down, z forward).
    states : (J,) int8
        ``NOT_TRACKED``, ``INFERRED`` or ``TRACKED`` per joint.
    """

    positions: np.ndarray
    states: np.ndarray

    def __post_init__(self):
        if self.positions.shape != (len(JOINT_NAMES), 3):
            raise HumanModelError(
                f"joints: expected positions of shape ({len(JOINT_NAMES)}, 3), got {self.positions.shape}")
        if self.states.shape != (len(JOINT_NAMES),):
            raise HumanModelError(f"joints: expected {len(JOINT_NAMES)} tracking states, got {self.states.shape}")

    def position(self, name: str) -> np.ndarray:
        """Position of the joint called ``name`` (a ``JOINT_NAMES`` entry)."""
        return self.positions[JOINT_NAMES.index(name)]


@dataclasses.dataclass(frozen=True)
class Face:
    """Face-tracking parameters (Kinect face tracking SDK).

    Attributes
    ----------
    position : (3,) float64
        Head centre, metres, depth camera frame.
    scale : float
        Head scale relative to the tracker's mean head.
    rotation : (3,) float64
        Pitch, yaw, roll in degrees.
    """

    position: np.ndarray
    scale: float
    rotation: np.ndarray


@dataclasses.dataclass(frozen=True)
class Capture:
    """One capture of a participant.

    Attributes
    ----------
    color : (H, W, 3) uint8
        RGB image.
    depth : (h, w) uint16
        Millimetres; 0 = no data.
    body_index : (h, w) bool or None
        Depth pixels that belong to the tracked person; None when the source
        had no body tracking (stages that need it say so).
    joints : Joints or None
        The tracked skeleton; None when the source had none.
    calibration : Calibration or None
        Intrinsics and depth→color transform.
    depth_to_color : (h, w, 2) float32 or None
        Per-depth-pixel ``(x, y)`` color-image coordinates (NaN where
        unmapped), as the Kinect SDK's mapping function gives; used instead
        of ``calibration`` when present.
    face : Face or None
    timestamps : dict of str to float
        Seconds, per stream (``"color"``, ``"depth"``, ``"skeleton"``).
    device : str
        Device or source name, e.g. ``"kinect-v1"``, ``"simulator"``.
    """

    color: np.ndarray
    depth: np.ndarray
    body_index: Optional[np.ndarray] = None
    joints: Optional[Joints] = None
    calibration: Optional[Calibration] = None
    depth_to_color: Optional[np.ndarray] = None
    face: Optional[Face] = None
    timestamps: dict = dataclasses.field(default_factory=dict)
    device: str = "unknown"
