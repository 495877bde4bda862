"""The capture: what one Kinect-style shot of a participant holds (dissertation §6.2).

The dissertation's test system saved, per participant, the color image, the
depth image, the color-depth matching information, the human (body index)
pixels, the skeleton positions and the face-tracking parameters (§6.2). A
:class:`Capture` holds exactly that, plus timestamps and the device name;
:func:`save_capture` / :func:`load_capture` move it to and from a folder, and
:func:`validate_capture` says whether it can feed the pipeline.

Conventions
-----------
- Images are numpy arrays indexed ``[row, column]``; pixel coordinates are
  OpenCV's ``(x, y)``: origin at the top-left, x right, y down.
- ``color`` is RGB (not OpenCV's BGR), ``(H, W, 3) uint8``.
- ``depth`` is ``(h, w) uint16`` millimetres, 0 = no data.
- ``body_index`` is ``(h, w) bool`` over the *depth* image: the tracked person.
- 3D points (joints, face position) are metres in the depth camera frame,
  OpenCV camera convention: x right, y down, z forward (away from the sensor),
  such that projecting them with the depth intrinsics lands on the depth
  image *as stored* (see :func:`joints_from_kinect_skeleton_space` for the
  Kinect SDK's mirrored images).

On disk (one folder per capture; see ``scripts/README_capture_format.md``)::

    capture.json         schema version, sizes, joints, calibration, face, device, timestamps
    color.png            8-bit, 3 channels, RGB as any viewer shows it
    depth.png            16-bit, 1 channel, millimetres, 0 = no data
    body_index.png       8-bit, 1 channel, 255 = person, 0 = not (only if the capture has one)
    depth_to_color.npy   (h, w, 2) float32 (x, y) color pixels per depth pixel, NaN = unmapped (optional)
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
import re
import shutil
import struct
import uuid
from typing import Optional, Sequence

import cv2
import numpy as np

from . import user_files
from .errors import HumanModelError
from .npz import NPY_READ_ERRORS
from .skeleton import JOINT_NAMES, map_to_common

#: Tracking state of a joint, as the Kinect SDKs report it.
NOT_TRACKED, INFERRED, TRACKED = 0, 1, 2

#: Names of the tracking states in ``capture.json``, indexed by state value.
STATE_NAMES = ("not_tracked", "inferred", "tracked")

#: Largest image side accepted (pixels); guards against absurd files.
MAX_IMAGE_SIDE = 8192

#: Smallest image side accepted (pixels): below this nothing downstream works.
MIN_IMAGE_SIDE = 8

#: Body-mask pixels allowed on the image border before the person counts as
#: cut by it (a few stray pixels of noise are tolerated).
BORDER_TOLERANCE = 5

#: ``capture.json`` schema version written by this module; older files load, newer ones are refused.
SCHEMA_VERSION = 1

#: Value of ``capture.json``'s ``format`` key.
FORMAT_NAME = "humanmodel-capture"

JSON_FILE = "capture.json"
COLOR_FILE = "color.png"
DEPTH_FILE = "depth.png"
BODY_INDEX_FILE = "body_index.png"
DEPTH_TO_COLOR_FILE = "depth_to_color.npy"

#: What each optional piece of a capture is called in messages, and which stage needs it.
REQUIREMENTS = {
    "body_index": ("a body mask", "the silhouette stage"),
    "joints": ("a tracked skeleton", "the template-posing stage"),
    "calibration": ("a calibration or a depth_to_color map", "the trimap stage (depth pixels mapped into color)"),
    "face": ("face-tracking parameters", "the head-placement stage"),
}


# --------------------------------------------------------------------------------------------------
# equality of frozen dataclasses holding arrays


def _values_equal(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)):
            return False
        if a.dtype != b.dtype or a.shape != b.shape:
            return False
        return bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        if type(a) is not type(b):
            return False
        return all(_values_equal(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_values_equal(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)) and isinstance(b, (tuple, list)):
        return type(a) is type(b) and len(a) == len(b) and all(_values_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def _dataclass_eq(self, other):
    # Arrays make the generated __eq__ ambiguous; compare them exactly (NaN equal to NaN).
    if type(self) is not type(other):
        return NotImplemented
    return _values_equal(self, other)


def _finite_vector(value, n: int, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (n,):
        raise HumanModelError(f"{what}: expected {n} numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise HumanModelError(f"{what}: expected finite numbers, got {arr.tolist()}")
    return arr


# --------------------------------------------------------------------------------------------------
# the data model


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

    __eq__ = _dataclass_eq

    def __post_init__(self):
        for name in ("fx", "fy", "cx", "cy"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or (name in ("fx", "fy") and v <= 0):
                raise HumanModelError(f"intrinsics: {name} must be a finite{' positive' if name[0] == 'f' else ''} "
                                      f"number of pixels, got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or not MIN_IMAGE_SIDE <= int(v) <= MAX_IMAGE_SIDE:
                raise HumanModelError(f"intrinsics: {name} must be an integer in "
                                      f"[{MIN_IMAGE_SIDE}, {MAX_IMAGE_SIDE}] pixels, got {v!r}")
            object.__setattr__(self, name, int(v))
        dist = _finite_vector(self.distortion, 5, "intrinsics: distortion (k1, k2, p1, p2, k3)")
        object.__setattr__(self, "distortion", tuple(float(d) for d in dist))

    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def resized(self, width: int, height: int) -> "Intrinsics":
        """The same camera for its image resampled to ``width`` x ``height`` pixels.

        The principal point moves as :func:`rescale_pixels` moves pixels;
        focal lengths scale by the size ratio. The distortion acts on
        normalised coordinates and is kept.
        """
        sx, sy = width / self.width, height / self.height
        (cx, cy), = rescale_pixels([[self.cx, self.cy]], (self.width, self.height), (width, height))
        return Intrinsics(fx=self.fx * sx, fy=self.fy * sy, cx=float(cx), cy=float(cy), width=width, height=height,
                          distortion=self.distortion)


@dataclasses.dataclass(frozen=True)
class Calibration:
    """Color and depth intrinsics and the rigid depth→color transform.

    A point ``P_d`` (metres, depth camera frame) maps to the color camera
    frame as ``P_c = rotation @ P_d + translation``.

    Attributes
    ----------
    color, depth : Intrinsics
    rotation : (3, 3) float64
        A proper rotation (orthonormal, determinant +1).
    translation : (3,) float64
        Metres.
    """

    color: Intrinsics
    depth: Intrinsics
    rotation: np.ndarray  # (3, 3) float64
    translation: np.ndarray  # (3,) float64, metres

    __eq__ = _dataclass_eq

    def __post_init__(self):
        if not isinstance(self.color, Intrinsics) or not isinstance(self.depth, Intrinsics):
            raise HumanModelError("calibration: color and depth must be Intrinsics")
        rot = np.array(self.rotation, dtype=np.float64)
        if rot.shape != (3, 3) or not np.all(np.isfinite(rot)):
            raise HumanModelError(f"calibration: rotation must be a finite 3x3 matrix, got shape {rot.shape}")
        if np.abs(rot @ rot.T - np.eye(3)).max() > 1e-4 or np.linalg.det(rot) < 0:
            raise HumanModelError("calibration: rotation must be orthonormal with determinant +1 "
                                  f"(got determinant {np.linalg.det(rot):.6f})")
        object.__setattr__(self, "rotation", rot)
        object.__setattr__(self, "translation", _finite_vector(self.translation, 3, "calibration: translation"))

    @classmethod
    def registered(cls, intrinsics: Intrinsics) -> "Calibration":
        """Calibration of depth already registered to color (same pixels, identity transform)."""
        return cls(color=intrinsics, depth=intrinsics, rotation=np.eye(3), translation=np.zeros(3))


@dataclasses.dataclass(frozen=True)
class Joints:
    """Skeleton joints on the common joint set (``skeleton.JOINT_NAMES``, Kinect v1's 20).

    Attributes
    ----------
    positions : (J, 3) float64
        Metres, depth camera frame (x right, y down, z forward). Joints that
        are ``NOT_TRACKED`` may hold NaN.
    states : (J,) int8
        ``NOT_TRACKED``, ``INFERRED`` or ``TRACKED`` per joint.
    """

    positions: np.ndarray
    states: np.ndarray

    __eq__ = _dataclass_eq

    def __post_init__(self):
        positions = np.asarray(self.positions)
        states = np.asarray(self.states)
        if positions.shape != (len(JOINT_NAMES), 3):
            raise HumanModelError(
                f"joints: expected positions of shape ({len(JOINT_NAMES)}, 3), got {positions.shape}")
        if states.shape != (len(JOINT_NAMES),):
            raise HumanModelError(f"joints: expected {len(JOINT_NAMES)} tracking states, got {states.shape}")
        if positions.dtype.kind not in "fiu":
            raise HumanModelError(f"joints: positions must be numbers, got dtype {positions.dtype}")
        if states.dtype.kind not in "iu" or not np.isin(states, (NOT_TRACKED, INFERRED, TRACKED)).all():
            raise HumanModelError("joints: states must be integers NOT_TRACKED (0), INFERRED (1) or TRACKED (2), "
                                  f"got {np.unique(states).tolist()}")
        object.__setattr__(self, "positions", positions.astype(np.float64, copy=False))
        object.__setattr__(self, "states", states.astype(np.int8, copy=False))

    def position(self, name: str) -> np.ndarray:
        """Position of the joint called ``name`` (a ``JOINT_NAMES`` entry)."""
        return self.positions[JOINT_NAMES.index(name)]

    def state(self, name: str) -> int:
        """Tracking state of the joint called ``name``."""
        return int(self.states[JOINT_NAMES.index(name)])

    def names_with_state(self, state: int) -> list[str]:
        """Names of the joints whose tracking state is ``state``."""
        return [n for n, s in zip(JOINT_NAMES, self.states) if s == state]


@dataclasses.dataclass(frozen=True)
class Face:
    """Face-tracking parameters (Kinect face tracking SDK).

    Attributes
    ----------
    position : (3,) float64
        Head centre, metres, depth camera frame.
    scale : float
        Head scale relative to the tracker's mean head (positive).
    rotation : (3,) float64
        Pitch, yaw, roll in degrees.
    """

    position: np.ndarray
    scale: float
    rotation: np.ndarray

    __eq__ = _dataclass_eq

    def __post_init__(self):
        object.__setattr__(self, "position", _finite_vector(self.position, 3, "face: position"))
        object.__setattr__(self, "rotation", _finite_vector(self.rotation, 3, "face: rotation (pitch, yaw, roll)"))
        scale = float(self.scale)
        if not math.isfinite(scale) or scale <= 0:
            raise HumanModelError(f"face: scale must be a finite positive number, got {self.scale!r}")
        object.__setattr__(self, "scale", scale)


def _check_image(arr, what: str, dtype, channels: Optional[int]) -> None:
    expect = f"({'H, W, 3' if channels else 'h, w'}) {np.dtype(dtype).name}"
    if not isinstance(arr, np.ndarray):
        raise HumanModelError(f"{what}: expected a numpy array {expect}, got {type(arr).__name__}")
    if arr.dtype != dtype:
        raise HumanModelError(f"{what}: expected dtype {np.dtype(dtype).name}, got {arr.dtype}")
    ok_shape = arr.ndim == 3 and arr.shape[2] == channels if channels else arr.ndim == 2
    if not ok_shape:
        raise HumanModelError(f"{what}: expected shape {expect}, got {arr.shape}")
    h, w = arr.shape[:2]
    if max(h, w) > MAX_IMAGE_SIDE:
        raise HumanModelError(f"{what}: {w}x{h} pixels exceeds the limit of {MAX_IMAGE_SIDE} pixels a side")
    if min(h, w) < MIN_IMAGE_SIDE:
        raise HumanModelError(f"{what}: {w}x{h} pixels is smaller than {MIN_IMAGE_SIDE} pixels a side")


@dataclasses.dataclass(frozen=True)
class Capture:
    """One capture of a participant.

    Construction checks the structure (dtypes, shapes, sizes, consistency of
    color, depth and calibration); :func:`validate_capture` checks whether the
    content can feed the pipeline (a person in the mask, tracked joints).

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
        Intrinsics and depth→color transform. Its color/depth sizes must be
        the images' sizes.
    depth_to_color : (h, w, 2) float32 or None
        Per-depth-pixel ``(x, y)`` color-image coordinates (NaN where
        unmapped), as the Kinect SDK's mapping function gives; used instead
        of ``calibration`` when present.
    face : Face or None
    timestamps : dict of str to float
        Seconds, per stream (``"color"``, ``"depth"``, ``"skeleton"``).
    device : str
        Device name, e.g. ``"kinect-v1"``, ``"simulator"``.
    source : str
        Where the capture came from when it was not recorded by HumanModel
        itself, e.g. ``"TUM RGB-D"``, ``"fakenect"``, ``"Kinect SDK"``; empty
        otherwise. Used in messages ("this capture (imported from TUM RGB-D)").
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
    source: str = ""

    __eq__ = _dataclass_eq

    def __post_init__(self):
        _check_image(self.color, "color", np.uint8, 3)
        _check_image(self.depth, "depth", np.uint16, None)
        H, W = self.color.shape[:2]
        h, w = self.depth.shape
        if self.body_index is not None:
            _check_image(self.body_index, "body_index", np.bool_, None)
            if self.body_index.shape != (h, w):
                raise HumanModelError(f"body_index: expected the depth image's shape {(h, w)}, "
                                      f"got {self.body_index.shape}")
        if self.depth_to_color is not None:
            m = self.depth_to_color
            if not isinstance(m, np.ndarray) or m.dtype != np.float32 or m.shape != (h, w, 2):
                raise HumanModelError(f"depth_to_color: expected ({h}, {w}, 2) float32 (the depth image's size), got "
                                      f"{getattr(m, 'shape', None)} {getattr(m, 'dtype', type(m).__name__)}")
        for name, cls in (("joints", Joints), ("calibration", Calibration), ("face", Face)):
            value = getattr(self, name)
            if value is not None and not isinstance(value, cls):
                raise HumanModelError(f"{name}: expected a {cls.__name__} or None, got {type(value).__name__}")
        cal = self.calibration
        if cal is not None:
            if (cal.color.width, cal.color.height) != (W, H):
                raise HumanModelError(f"color/calibration size mismatch: the color image is {W}x{H} but the color "
                                      f"intrinsics are for {cal.color.width}x{cal.color.height}")
            if (cal.depth.width, cal.depth.height) != (w, h):
                raise HumanModelError(f"depth/calibration size mismatch: the depth image is {w}x{h} but the depth "
                                      f"intrinsics are for {cal.depth.width}x{cal.depth.height}")
        elif self.depth_to_color is None and (h, w) != (H, W):
            raise HumanModelError(f"color/depth size mismatch: color is {W}x{H}, depth is {w}x{h}, and there is no "
                                  "calibration or depth_to_color map relating them (same-size images are taken as "
                                  "registered)")
        if not isinstance(self.timestamps, dict):
            raise HumanModelError(f"timestamps: expected a dict of stream name to seconds, got "
                                  f"{type(self.timestamps).__name__}")
        stamps = {}
        for key, value in self.timestamps.items():
            if not isinstance(key, str) or isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                raise HumanModelError(f"timestamps: expected str keys and numbers of seconds, got {key!r}: {value!r}")
            if not math.isfinite(float(value)):
                raise HumanModelError(f"timestamps: {key!r} must be finite, got {value!r}")
            stamps[key] = float(value)
        object.__setattr__(self, "timestamps", stamps)
        for name in ("device", "source"):
            if not isinstance(getattr(self, name), str):
                raise HumanModelError(f"{name}: expected a str, got {type(getattr(self, name)).__name__}")

    # ----------------------------------------------------------------------------------------------

    def origin(self) -> str:
        """Short phrase for messages: where this capture came from."""
        return f"imported from {self.source}" if self.source else f"from device '{self.device}'"

    def has(self, what: str) -> bool:
        """Whether the piece ``what`` (a ``REQUIREMENTS`` key) is present and usable."""
        if what not in REQUIREMENTS:
            raise ValueError(f"unknown capture piece {what!r}; expected one of {sorted(REQUIREMENTS)}")
        if what == "calibration":
            return self.calibration is not None or self.depth_to_color is not None
        if what == "joints":
            return self.joints is not None and bool((self.joints.states != NOT_TRACKED).any())
        return getattr(self, what) is not None

    def require(self, *what: str, stage: Optional[str] = None) -> None:
        """Raise unless every piece in ``what`` is present.

        Parameters
        ----------
        *what : str
            ``"body_index"``, ``"joints"``, ``"calibration"`` or ``"face"``.
        stage : str, optional
            Name of the stage asking, for the message; by default the stage
            that ``REQUIREMENTS`` lists for the piece.

        Raises
        ------
        HumanModelError
            Naming the missing piece, the stage that needs it and where the
            capture came from, e.g. "the silhouette stage needs a body mask;
            this capture (imported from TUM RGB-D) has none".
        """
        for piece in what:
            if not self.has(piece):
                label, default_stage = REQUIREMENTS[piece]
                raise HumanModelError(f"{stage or default_stage} needs {label}; this capture ({self.origin()}) "
                                      "has none")


# --------------------------------------------------------------------------------------------------
# resampling


def rescale_pixels(xy, from_size: tuple[int, int], to_size: tuple[int, int]) -> np.ndarray:
    """Pixel coordinates of an image carried over to the image resampled to another size.

    Pixel centres sit at integer coordinates (OpenCV's convention, which
    ``cv2.resize`` keeps), so ``x`` becomes ``(x + 0.5) * W' / W - 0.5``.

    Parameters
    ----------
    xy : (..., 2) float
        ``(x, y)`` pixels of the image of size ``from_size``.
    from_size, to_size : (int, int)
        ``(width, height)`` before and after.

    Returns
    -------
    (..., 2) float64, or float32 when ``xy`` is float32 (a depth_to_color map stays float32)
    """
    xy = np.asarray(xy)
    dtype = np.float32 if xy.dtype == np.float32 else np.float64
    scale = np.array([to_size[0] / from_size[0], to_size[1] / from_size[1]], dtype)
    return ((xy.astype(dtype, copy=False) + dtype(0.5)) * scale - dtype(0.5)).astype(dtype, copy=False)


def resized_capture(capture: Capture, *, color_size: tuple[int, int], depth_size: tuple[int, int]) -> Capture:
    """The capture with its images resampled and its calibration scaled to match.

    Parameters
    ----------
    capture : Capture
    color_size, depth_size : (int, int)
        New ``(width, height)`` of the color and the depth image. Without a
        calibration or depth_to_color map the two must stay equal (the images
        are registered).

    Returns
    -------
    Capture
        Color resampled by area averaging (``cv2.INTER_AREA``) when shrunk and
        bilinearly when enlarged; depth and body mask by nearest neighbour (no
        depth is invented between a person and the wall behind); intrinsics
        scaled by :meth:`Intrinsics.resized`; a depth_to_color map resampled by
        nearest neighbour and its color coordinates rescaled. Joints (metres),
        face, timestamps, device and source are unchanged.
    """
    H, W = capture.color.shape[:2]
    h, w = capture.depth.shape
    (W2, H2), (w2, h2) = (tuple(int(v) for v in color_size), tuple(int(v) for v in depth_size))
    color = capture.color
    if (W2, H2) != (W, H):
        shrink = W2 * H2 < W * H
        color = cv2.resize(color, (W2, H2), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    depth, body, d2c = capture.depth, capture.body_index, capture.depth_to_color
    if (w2, h2) != (w, h):
        depth = cv2.resize(depth, (w2, h2), interpolation=cv2.INTER_NEAREST)
        if body is not None:
            body = cv2.resize(body.astype(np.uint8), (w2, h2), interpolation=cv2.INTER_NEAREST).astype(bool)
        if d2c is not None:
            d2c = cv2.resize(d2c, (w2, h2), interpolation=cv2.INTER_NEAREST)
    if d2c is not None and (W2, H2) != (W, H):
        d2c = rescale_pixels(d2c, (W, H), (W2, H2))
    cal = capture.calibration
    if cal is not None:
        cal = dataclasses.replace(cal, color=cal.color.resized(W2, H2), depth=cal.depth.resized(w2, h2))
    return dataclasses.replace(capture, color=color, depth=depth, body_index=body, depth_to_color=d2c,
                               calibration=cal)


# --------------------------------------------------------------------------------------------------
# joints from the Kinect SDKs


def joints_from_kinect_skeleton_space(positions, states, *, joint_set: str = "kinect_v1",
                                      image_mirrored: bool = True) -> Joints:
    """Joints from Kinect SDK skeleton space (v1) or camera space (v2).

    Kinect SDK skeleton space is metres with the origin at the IR camera, +Y
    up and +Z out of the sensor. The SDK's own projection
    (``NuiTransformSkeletonToDepthImage``: ``x_px = cx + f·X/Z``,
    ``y_px = cy − f·Y/Z``) maps +X to larger depth-image columns, because the
    SDK delivers mirrored images. So, against images as the SDK delivers them,
    the depth camera frame (x right, y down, z forward) is
    ``(X, −Y, Z)``; for images that have been flipped back left-right, pass
    ``image_mirrored=False`` to get ``(−X, −Y, Z)`` (a 180° turn about Z).

    Parameters
    ----------
    positions : (J, 3) float
        Metres, skeleton space; J = 20 (``"kinect_v1"``) or 25 (``"kinect_v2"``).
    states : (J,) int
        SDK tracking states: 0 NotTracked, 1 Inferred, 2 Tracked.
    joint_set : {"kinect_v1", "kinect_v2"}
    image_mirrored : bool
        Whether the capture's images are mirrored as the SDK delivers them.

    Returns
    -------
    Joints
        On the common set, depth camera frame.
    """
    if joint_set not in ("kinect_v1", "kinect_v2"):
        raise HumanModelError(f"joint_set must be 'kinect_v1' or 'kinect_v2' for skeleton space, got {joint_set!r}")
    p, s = map_to_common(positions, states, joint_set=joint_set)
    flip = np.array([1.0 if image_mirrored else -1.0, -1.0, 1.0])
    return Joints(positions=p * flip, states=s)


#: Azure Kinect body tracking confidence (NONE, LOW, MEDIUM, HIGH) → tracking state. LOW is the
#: SDK's "predicted" joint (occluded), the counterpart of Kinect's Inferred.
AZURE_CONFIDENCE_TO_STATE = {0: NOT_TRACKED, 1: INFERRED, 2: TRACKED, 3: TRACKED}


def joints_from_azure(positions_mm, confidence) -> Joints:
    """Joints from Azure Kinect body tracking (32 joints).

    Parameters
    ----------
    positions_mm : (32, 3) float
        Millimetres in the depth camera frame, which already is the OpenCV
        convention (x right, y down, z forward).
    confidence : (32,) int
        ``k4abt_joint_confidence_level_t``: 0 none, 1 low, 2 medium, 3 high.

    Returns
    -------
    Joints
        Metres, on the common set.
    """
    conf = np.asarray(confidence)
    if conf.shape != (32,) or conf.dtype.kind not in "iu" or not np.isin(conf, (0, 1, 2, 3)).all():
        raise HumanModelError(f"Azure confidence: expected 32 integers in 0..3, got shape {conf.shape}")
    states = np.vectorize(AZURE_CONFIDENCE_TO_STATE.get, otypes=[np.int8])(conf)
    p, s = map_to_common(np.asarray(positions_mm, dtype=np.float64) / 1000.0, states, joint_set="azure")
    return Joints(positions=p, states=s)


# --------------------------------------------------------------------------------------------------
# validation


def validate_capture(capture: Capture, *, require: Sequence[str] = ("body_index", "joints")) -> list[str]:
    """Check that a capture can feed the pipeline.

    Parameters
    ----------
    capture : Capture
    require : sequence of str
        Pieces that must be present (``REQUIREMENTS`` keys); a missing one is
        an error, any other missing piece a warning.

    Returns
    -------
    list of str
        Warnings (missing body mask, skeleton or calibration when not
        required, untracked joints, person pixels without depth).

    Raises
    ------
    HumanModelError
        Listing every problem: a missing required piece, an empty body mask,
        a person cut by the image border, NaN or untracked-only joints, a
        depth image without data.
    """
    if not isinstance(capture, Capture):
        raise HumanModelError(f"expected a Capture, got {type(capture).__name__}")
    errors: list[str] = []
    warnings: list[str] = []
    for piece in require:
        if piece not in REQUIREMENTS:
            raise ValueError(f"unknown capture piece {piece!r}; expected one of {sorted(REQUIREMENTS)}")
    for piece, (label, stage) in REQUIREMENTS.items():
        present = capture.calibration is not None or capture.depth_to_color is not None \
            if piece == "calibration" else getattr(capture, piece) is not None
        if present or (piece == "face" and piece not in require):
            continue  # face tracking is optional in the dissertation's data too: no warning unless required
        message = f"{stage} needs {label}; this capture ({capture.origin()}) has none"
        (errors if piece in require else warnings).append(message)

    depth_valid = capture.depth > 0
    if not depth_valid.any():
        errors.append("depth: no pixel has depth data (all zero)")

    mask = capture.body_index
    if mask is not None:
        if not mask.any():
            errors.append("body_index: the body mask is empty (no depth pixel belongs to the person)")
        else:
            edges = {"top": mask[0, :], "bottom": mask[-1, :], "left": mask[1:-1, 0], "right": mask[1:-1, -1]}
            counts = {k: int(v.sum()) for k, v in edges.items()}
            if sum(counts.values()) > BORDER_TOLERANCE:
                where = ", ".join(f"{n} on the {k} edge" for k, n in counts.items() if n)
                errors.append(f"the body mask: the person is cut by the image border ({where} pixels); the person must "
                              "stand fully inside the frame")
            without_depth = int((mask & ~depth_valid).sum())
            if without_depth > 0.5 * mask.sum():
                warnings.append(f"body_index: {without_depth} of {int(mask.sum())} person pixels have no depth")

    joints = capture.joints
    if joints is not None:
        used = joints.states != NOT_TRACKED
        bad = [n for n, u, p in zip(JOINT_NAMES, used, joints.positions) if u and not np.all(np.isfinite(p))]
        if bad:
            errors.append(f"joints: tracked or inferred joints with NaN/infinite positions: {', '.join(bad)}")
        behind = [n for n, u, p in zip(JOINT_NAMES, used, joints.positions)
                  if u and np.all(np.isfinite(p)) and p[2] <= 0]
        if behind:
            errors.append(f"joints: joints at or behind the camera (z <= 0 m): {', '.join(behind)}")
        if not used.any():
            message = "joints: no joint is tracked or inferred"
            (errors if "joints" in require else warnings).append(message)
        elif not used.all():
            warnings.append(f"joints: not tracked: {', '.join(joints.names_with_state(NOT_TRACKED))}")

    if errors:
        raise HumanModelError("invalid capture: " + "; ".join(errors))
    return warnings


# --------------------------------------------------------------------------------------------------
# capture.json schema: a small JSON-Schema subset, checked by _schema_errors


def _intrinsics_schema():
    number = {"type": "number"}
    return {
        "type": "object", "additionalProperties": False,
        "required": ["fx", "fy", "cx", "cy", "width", "height", "distortion"],
        "properties": {
            "fx": {"type": "number", "exclusiveMinimum": 0}, "fy": {"type": "number", "exclusiveMinimum": 0},
            "cx": number, "cy": number,
            "width": {"type": "integer", "minimum": MIN_IMAGE_SIDE, "maximum": MAX_IMAGE_SIDE},
            "height": {"type": "integer", "minimum": MIN_IMAGE_SIDE, "maximum": MAX_IMAGE_SIDE},
            "distortion": {"type": "array", "items": number, "minItems": 5, "maxItems": 5},
        },
    }


def _vec3_schema():
    return {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}


_SIZE_SCHEMA = {"type": "array", "items": {"type": "integer", "minimum": MIN_IMAGE_SIDE, "maximum": MAX_IMAGE_SIDE},
                "minItems": 2, "maxItems": 2}

#: The schema of ``capture.json`` (JSON Schema draft 2020-12 keywords; only the subset used here is checked).
CAPTURE_JSON_SCHEMA = {
    "type": "object",
    "additionalProperties": False,
    "required": ["format", "schema_version", "device", "source", "timestamps", "color_size", "depth_size",
                 "has_body_index", "has_depth_to_color", "joints", "calibration", "face"],
    "properties": {
        "format": {"const": FORMAT_NAME},
        "schema_version": {"type": "integer", "minimum": 1},
        "device": {"type": "string"},
        "source": {"type": "string"},
        "timestamps": {"type": "object", "additionalProperties": {"type": "number"}},
        "color_size": _SIZE_SCHEMA,
        "depth_size": _SIZE_SCHEMA,
        "has_body_index": {"type": "boolean"},
        "has_depth_to_color": {"type": "boolean"},
        "joints": {
            "type": ["object", "null"], "additionalProperties": False, "required": list(JOINT_NAMES),
            "properties": {name: {
                "type": "object", "additionalProperties": False, "required": ["position", "state"],
                "properties": {"position": {**_vec3_schema(), "type": ["array", "null"]},
                               "state": {"enum": list(STATE_NAMES)}},
            } for name in JOINT_NAMES},
        },
        "calibration": {
            "type": ["object", "null"], "additionalProperties": False,
            "required": ["color", "depth", "rotation", "translation"],
            "properties": {"color": _intrinsics_schema(), "depth": _intrinsics_schema(),
                           "rotation": {"type": "array", "items": _vec3_schema(), "minItems": 3, "maxItems": 3},
                           "translation": _vec3_schema()},
        },
        "face": {
            "type": ["object", "null"], "additionalProperties": False,
            "required": ["position", "scale", "rotation"],
            "properties": {"position": _vec3_schema(), "scale": {"type": "number", "exclusiveMinimum": 0},
                           "rotation": _vec3_schema()},
        },
    },
}

_JSON_TYPES = {
    "object": lambda v: isinstance(v, dict),
    "array": lambda v: isinstance(v, list),
    "string": lambda v: isinstance(v, str),
    "boolean": lambda v: isinstance(v, bool),
    "null": lambda v: v is None,
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
}


def _schema_errors(value, schema: dict, path: str) -> list[str]:
    """Errors of ``value`` against ``schema`` (type, const, enum, properties, required,
    additionalProperties, items, minItems, maxItems, minimum, maximum, exclusiveMinimum)."""
    if "const" in schema and value != schema["const"]:
        return [f"{path}: expected {schema['const']!r}, got {value!r}"]
    if "enum" in schema and value not in schema["enum"]:
        return [f"{path}: expected one of {', '.join(map(repr, schema['enum']))}, got {value!r}"]
    if "type" in schema:
        types = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
        if not any(_JSON_TYPES[t](value) for t in types):
            return [f"{path}: expected {' or '.join(types)}, got {type(value).__name__} {value!r:.40}"]
    errors = []
    if isinstance(value, dict):
        props = schema.get("properties", {})
        errors += [f"{path}: missing key {key!r}" for key in schema.get("required", ()) if key not in value]
        extra = schema.get("additionalProperties", True)
        for key, item in value.items():
            if key in props:
                errors += _schema_errors(item, props[key], f"{path}.{key}")
            elif extra is False:
                errors.append(f"{path}: unexpected key {key!r}")
            elif isinstance(extra, dict):
                errors += _schema_errors(item, extra, f"{path}.{key}")
    elif isinstance(value, list):
        if len(value) < schema.get("minItems", 0) or len(value) > schema.get("maxItems", len(value)):
            n = schema.get("minItems"), schema.get("maxItems")
            errors.append(f"{path}: expected {n[0] if n[0] == n[1] else n} items, got {len(value)}")
        if "items" in schema:
            for i, item in enumerate(value):
                errors += _schema_errors(item, schema["items"], f"{path}[{i}]")
    elif _JSON_TYPES["number"](value):
        if "minimum" in schema and value < schema["minimum"]:
            errors.append(f"{path}: expected at least {schema['minimum']}, got {value}")
        if "maximum" in schema and value > schema["maximum"]:
            errors.append(f"{path}: expected at most {schema['maximum']}, got {value}")
        if "exclusiveMinimum" in schema and value <= schema["exclusiveMinimum"]:
            errors.append(f"{path}: expected more than {schema['exclusiveMinimum']}, got {value}")
    return errors


# --------------------------------------------------------------------------------------------------
# to and from JSON


def _intrinsics_to_json(k: Intrinsics) -> dict:
    return {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": k.width, "height": k.height,
            "distortion": list(k.distortion)}


def _capture_to_json(capture: Capture) -> dict:
    joints = None
    if capture.joints is not None:
        joints = {}
        for name, p, s in zip(JOINT_NAMES, capture.joints.positions, capture.joints.states):
            joints[name] = {"position": [float(v) for v in p] if np.all(np.isfinite(p)) else None,
                            "state": STATE_NAMES[int(s)]}
    cal = capture.calibration
    face = capture.face
    return {
        "format": FORMAT_NAME,
        "schema_version": SCHEMA_VERSION,
        "device": capture.device,
        "source": capture.source,
        "timestamps": dict(capture.timestamps),
        "color_size": [int(capture.color.shape[1]), int(capture.color.shape[0])],
        "depth_size": [int(capture.depth.shape[1]), int(capture.depth.shape[0])],
        "has_body_index": capture.body_index is not None,
        "has_depth_to_color": capture.depth_to_color is not None,
        "joints": joints,
        "calibration": None if cal is None else {
            "color": _intrinsics_to_json(cal.color), "depth": _intrinsics_to_json(cal.depth),
            "rotation": cal.rotation.tolist(), "translation": cal.translation.tolist()},
        "face": None if face is None else {
            "position": face.position.tolist(), "scale": face.scale, "rotation": face.rotation.tolist()},
    }


def _dump_json(doc: dict) -> str:
    """Indented JSON with each innermost array (a position, a matrix row) on one line."""
    text = json.dumps(doc, indent=2, allow_nan=False)
    def one_line(match):
        return "[" + ", ".join(v.strip() for v in match.group(1).split(",")) + "]"

    return re.sub(r"\[\s+([^\[\]{}\"]*?)\s+\]", one_line, text)


#: Largest capture.json accepted (bytes); a real one is a few kilobytes.
MAX_JSON_BYTES = 1 << 20


def _read_json(path: pathlib.Path) -> dict:
    expected = f"the capture's metadata file {JSON_FILE}"
    if not user_files.is_file(path, expected):
        raise HumanModelError(f"{path}: missing; expected {expected}")
    doc = user_files.parse_json(user_files.read_bytes(path, max_bytes=MAX_JSON_BYTES, expected=expected), path,
                                expected)
    if isinstance(doc, dict) and isinstance(doc.get("schema_version"), int) and doc["schema_version"] > SCHEMA_VERSION:
        raise HumanModelError(f"{path}: schema_version {doc['schema_version']} is newer than this HumanModel "
                              f"understands ({SCHEMA_VERSION}); update HumanModel")
    errors = _schema_errors(doc, CAPTURE_JSON_SCHEMA, JSON_FILE)
    if errors:
        shown = "; ".join(errors[:8]) + (f"; and {len(errors) - 8} more" if len(errors) > 8 else "")
        raise HumanModelError(f"{path}: does not match the capture schema: {shown}")
    if doc["joints"] is not None:
        bad = [n for n, j in doc["joints"].items() if j["position"] is None and j["state"] != "not_tracked"]
        if bad:
            raise HumanModelError(f"{path}: joints {', '.join(bad)} are tracked or inferred but have no position "
                                  "(null); expected [x, y, z] metres")
    return doc


def _intrinsics_from_json(d: dict) -> Intrinsics:
    return Intrinsics(fx=d["fx"], fy=d["fy"], cx=d["cx"], cy=d["cy"], width=d["width"], height=d["height"],
                      distortion=tuple(d["distortion"]))


def _joints_from_json(d: Optional[dict]) -> Optional[Joints]:
    if d is None:
        return None
    positions = np.array([d[n]["position"] if d[n]["position"] is not None else [np.nan] * 3 for n in JOINT_NAMES],
                         dtype=np.float64)
    states = np.array([STATE_NAMES.index(d[n]["state"]) for n in JOINT_NAMES], dtype=np.int8)
    return Joints(positions=positions, states=states)


# --------------------------------------------------------------------------------------------------
# images on disk

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: (bit depth, PNG color type, channels, dtype) of each image file.
_PNG_KINDS = {
    COLOR_FILE: (8, 2, 3, np.uint8, "8-bit RGB"),
    DEPTH_FILE: (16, 0, 1, np.uint16, "16-bit grayscale (millimetres)"),
    BODY_INDEX_FILE: (8, 0, 1, np.uint8, "8-bit grayscale (255 = person, 0 = not)"),
}


def _read_png(path: pathlib.Path, expected_size: tuple[int, int]) -> np.ndarray:
    """Read one of the capture's PNGs, checking the header before decoding it."""
    bits, color_type, channels, dtype, label = _PNG_KINDS[path.name]
    if not user_files.is_file(path, f"a {label} PNG"):
        raise HumanModelError(f"{path}: missing; expected a {label} PNG")
    # an uncompressed PNG of the largest accepted size, plus room for ancillary chunks
    raw = MAX_IMAGE_SIDE * MAX_IMAGE_SIDE * channels * bits // 8
    data = user_files.read_bytes(path, max_bytes=raw + raw // 64 + (16 << 20), expected=f"a {label} PNG")
    # IHDR is always the first chunk: signature (8), length (4), "IHDR" (4), width, height (4+4), depth, type.
    if len(data) < 33 or data[:8] != _PNG_SIGNATURE or data[12:16] != b"IHDR":
        raise HumanModelError(f"{path}: not a PNG file (corrupt or wrong format); expected a {label} PNG")
    width, height, bit_depth, png_type = struct.unpack(">IIBB", data[16:26])
    if max(width, height) > MAX_IMAGE_SIDE:
        raise HumanModelError(f"{path}: {width}x{height} pixels exceeds the limit of {MAX_IMAGE_SIDE} pixels a side")
    if (bit_depth, png_type) != (bits, color_type):
        kinds = {0: "grayscale", 2: "RGB", 3: "palette", 4: "grayscale+alpha", 6: "RGBA"}
        raise HumanModelError(f"{path}: is {bit_depth}-bit {kinds.get(png_type, f'type {png_type}')}; "
                              f"expected {label}")
    if (width, height) != expected_size:
        raise HumanModelError(f"{path}: is {width}x{height} pixels; {JSON_FILE} says "
                              f"{expected_size[0]}x{expected_size[1]}")
    try:
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error as err:  # e.g. OpenCV's own memory limit
        raise HumanModelError(f"{path}: could not be decoded ({str(err).strip().splitlines()[-1][:120]}); "
                              f"expected a {label} PNG") from None
    if image is None:
        raise HumanModelError(f"{path}: corrupt PNG (could not be decoded); expected a {label} PNG")
    if image.dtype != dtype or image.shape[:2] != (height, width) or (image.shape[2] if image.ndim == 3 else 1) \
            != channels:
        raise HumanModelError(f"{path}: decoded to {image.shape} {image.dtype}; expected a {label} PNG")
    if channels == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    return image


def _encode_png(image: np.ndarray, path: pathlib.Path) -> None:
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", image)
    if not ok:
        raise HumanModelError(f"{path}: OpenCV could not encode the image as PNG")
    path.write_bytes(buf.tobytes())


def _read_depth_to_color(path: pathlib.Path, depth_shape: tuple[int, int]) -> np.ndarray:
    if not user_files.is_file(path, "the depth_to_color map"):
        raise HumanModelError(f"{path}: missing; {JSON_FILE} says the capture has a depth_to_color map")
    expected = f"({depth_shape[0]}, {depth_shape[1]}, 2) float32"
    try:
        mapped = np.load(path, allow_pickle=False, mmap_mode="r")  # header checked before reading the data
        if not isinstance(mapped, np.ndarray) or mapped.dtype != np.float32 or mapped.shape != (*depth_shape, 2):
            raise HumanModelError(f"{path}: is {getattr(mapped, 'shape', '?')} {getattr(mapped, 'dtype', '?')}; "
                                  f"expected {expected}")
        result = np.array(mapped)
        del mapped
    except HumanModelError:
        raise
    except (OSError, *NPY_READ_ERRORS) as err:
        raise HumanModelError(f"{path}: corrupt .npy file ({str(err)[:160]}); expected {expected}") from None
    return result


# --------------------------------------------------------------------------------------------------
# save and load


def save_capture(capture: Capture, folder, *, overwrite: bool = False) -> list[str]:
    """Write a capture to ``folder``; nothing is written unless everything succeeds.

    The capture is validated first (``validate_capture(capture, require=())``),
    written into a temporary sibling folder, read back and compared, and only
    then renamed into place.

    Parameters
    ----------
    capture : Capture
    folder : str or path-like
        Target folder; its parent must exist. It must not exist, be empty,
        or (with ``overwrite=True``) hold a capture.
    overwrite : bool
        Replace an existing capture folder.

    Returns
    -------
    list of str
        The validation warnings.

    Raises
    ------
    HumanModelError
        Invalid capture, existing target, or an I/O failure.
    """
    warnings = validate_capture(capture, require=())
    folder = pathlib.Path(folder)
    parent = folder.parent if str(folder.parent) else pathlib.Path(".")
    try:
        replace = _check_save_target(folder, parent, overwrite)
    except OSError as err:
        raise HumanModelError(user_files.os_error_message(err, err.filename or folder,
                                                          "a folder to write the capture into")) from None
    tmp = parent / f".{folder.name[:100]}.partial-{uuid.uuid4().hex[:12]}"  # within the 255-byte name limit
    try:
        tmp.mkdir()
        _encode_png(capture.color, tmp / COLOR_FILE)
        _encode_png(capture.depth, tmp / DEPTH_FILE)
        if capture.body_index is not None:
            _encode_png(capture.body_index.astype(np.uint8) * np.uint8(255), tmp / BODY_INDEX_FILE)
        if capture.depth_to_color is not None:
            np.save(tmp / DEPTH_TO_COLOR_FILE, capture.depth_to_color, allow_pickle=False)
        text = _dump_json(_capture_to_json(capture))
        (tmp / JSON_FILE).write_text(text + "\n", encoding="utf-8")
        if load_capture(tmp) != capture:
            raise HumanModelError(f"{folder}: the written capture does not read back identically (a HumanModel bug)")
        if replace:
            old = parent / f".{folder.name[:100]}.old-{uuid.uuid4().hex[:12]}"
            os.rename(folder, old)
            try:
                os.rename(tmp, folder)
            except OSError:
                os.rename(old, folder)
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, folder)
    except OSError as err:
        raise HumanModelError(f"{folder}: could not write the capture ({err.strerror or err}); expected a "
                              "writable folder with room for the capture") from None
    finally:
        if os.path.lexists(tmp):
            shutil.rmtree(tmp, ignore_errors=True)
    return warnings


def _check_save_target(folder: pathlib.Path, parent: pathlib.Path, overwrite: bool) -> bool:
    """Whether ``folder`` holds a capture to replace; raises when it cannot be written."""
    if not parent.is_dir():
        raise HumanModelError(f"{folder}: the parent folder {parent} does not exist")
    if not folder.exists():
        return False
    if not folder.is_dir():
        raise HumanModelError(f"{folder}: exists and is not a folder")
    if any(folder.iterdir()):
        if not overwrite:
            raise HumanModelError(f"{folder}: already exists and is not empty; pass overwrite=True to replace "
                                  "an existing capture")
        if not (folder / JSON_FILE).is_file():
            raise HumanModelError(f"{folder}: is not a capture folder (no {JSON_FILE}); refusing to replace it")
    return True


def load_capture(folder) -> Capture:
    """Read and validate a capture folder written by :func:`save_capture`.

    Parameters
    ----------
    folder : str or path-like

    Returns
    -------
    Capture

    Raises
    ------
    HumanModelError
        Naming the file and what was expected: a missing or corrupt file, a
        wrong bit depth or size, ``capture.json`` not matching the schema, or
        content that :func:`validate_capture` refuses (with ``require=()``).
    """
    folder = pathlib.Path(folder)
    if not user_files.is_dir(folder, f"a capture folder holding {JSON_FILE}"):
        raise HumanModelError(f"{folder}: not a folder; expected a capture folder holding {JSON_FILE}")
    try:
        return _load_capture(folder)
    except OSError as err:  # anything the checks above did not catch (a file vanishing as we read it)
        raise HumanModelError(user_files.os_error_message(err, err.filename or folder,
                                                          "a readable capture folder")) from None


def _load_capture(folder: pathlib.Path) -> Capture:
    doc = _read_json(folder / JSON_FILE)
    color = _read_png(folder / COLOR_FILE, tuple(doc["color_size"]))
    depth = _read_png(folder / DEPTH_FILE, tuple(doc["depth_size"]))
    body_index = None
    if doc["has_body_index"]:
        raw = _read_png(folder / BODY_INDEX_FILE, tuple(doc["depth_size"]))
        odd = (raw != 0) & (raw != 255)  # linear in the pixels, where np.unique of the whole image sorts them
        if odd.any():
            values = np.unique(np.concatenate([raw[odd], raw[~odd][:1]]))
            hint = (" (values 1..6 look like a Kinect player index: convert it with "
                    "importers.body_mask_from_player_index)" if values.max() <= 7 else "")
            raise HumanModelError(f"{folder / BODY_INDEX_FILE}: holds values {values[:8].tolist()}; expected only 0 "
                                  f"(not person) and 255 (person){hint}")
        body_index = raw == 255
    elif user_files.exists(folder / BODY_INDEX_FILE, "no body mask"):
        raise HumanModelError(f"{folder / BODY_INDEX_FILE}: present, but {JSON_FILE} says has_body_index is false")
    depth_to_color = None
    if doc["has_depth_to_color"]:
        depth_to_color = _read_depth_to_color(folder / DEPTH_TO_COLOR_FILE, depth.shape)
    elif user_files.exists(folder / DEPTH_TO_COLOR_FILE, "no depth_to_color map"):
        raise HumanModelError(f"{folder / DEPTH_TO_COLOR_FILE}: present, but {JSON_FILE} says has_depth_to_color "
                              "is false")
    try:
        cal = doc["calibration"]
        face = doc["face"]
        capture = Capture(
            color=color, depth=depth, body_index=body_index, joints=_joints_from_json(doc["joints"]),
            calibration=None if cal is None else Calibration(
                color=_intrinsics_from_json(cal["color"]), depth=_intrinsics_from_json(cal["depth"]),
                rotation=np.array(cal["rotation"], dtype=np.float64),
                translation=np.array(cal["translation"], dtype=np.float64)),
            depth_to_color=depth_to_color,
            face=None if face is None else Face(position=np.array(face["position"], dtype=np.float64),
                                                scale=face["scale"],
                                                rotation=np.array(face["rotation"], dtype=np.float64)),
            timestamps=doc["timestamps"], device=doc["device"], source=doc["source"])
        validate_capture(capture, require=())
    except HumanModelError as err:
        raise HumanModelError(f"{folder}: {err}") from None
    return capture
