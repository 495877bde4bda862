"""The capture: what one Kinect-style shot of a participant holds (dissertation §6.2).

The dissertation's test system saved, per participant, the color image, the
depth image, the color-depth matching information, the human (body index)
pixels, the skeleton positions and the face-tracking parameters (§6.2). A
:class:`Capture` holds exactly that, plus timestamps and the device name, and
:func:`validate_capture` says whether it can feed the pipeline. This module is
the data model; its file format — :func:`save_capture` / :func:`load_capture`
to and from a folder — is :mod:`.capture_folder` (its names stay importable
from here for existing callers).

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

On disk: see :mod:`.capture_folder`.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional, Sequence

import cv2
import numpy as np

from .errors import HumanModelError
from .skeleton import JOINT_NAMES, map_to_common

#: Tracking state of a joint, as the Kinect SDKs report it.
NOT_TRACKED, INFERRED, TRACKED = 0, 1, 2

#: Names of the tracking states in ``capture.json``, indexed by state value.
STATE_NAMES = ("not_tracked", "inferred", "tracked")

#: Largest image side accepted (pixels); guards against absurd files.
MAX_IMAGE_SIDE = 8192

#: Smallest image side accepted (pixels): below this nothing downstream works.
MIN_IMAGE_SIDE = 8

#: The person's pixels (body mask with depth) on one edge of the depth image from which the person counts as
#: cut by that edge (fewer are sensor noise at the frame's edge).
BORDER_CUT_PIXELS = 5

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


def border_cut_message(capture: Capture) -> Optional[str]:
    """Why the depth image's own border cuts the person, or None when it does not.

    The one border rule, used on loading (:func:`validate_capture`) and in the
    run (``rough_mask.check_person_in_color_view``): the person's pixels are
    the body mask's pixels with depth; ``BORDER_CUT_PIXELS`` or more of them
    on one edge of the depth image cut the person there. The depth camera
    sees a narrower or offset view than the colour camera, so a person cut by
    the depth image's edge can map wholly inside the colour image and would
    otherwise be modelled without the part the sensor never saw.

    Parameters
    ----------
    capture : Capture
        Its ``body_index`` (None: nothing to check) and ``depth``, (h, w) on the depth image.

    Returns
    -------
    str or None
        "the person touches the left and bottom borders of the depth image: ..." naming the edges, what was
        expected and what to do.
    """
    if capture.body_index is None:
        return None
    body = np.asarray(capture.body_index, dtype=bool) & (capture.depth > 0)
    edges = {"left": body[:, 0], "right": body[:, -1], "top": body[0, :], "bottom": body[-1, :]}
    cut = [name for name, line in edges.items() if int(np.count_nonzero(line)) >= BORDER_CUT_PIXELS]
    if not cut:
        return None
    return (f"the person touches the {' and '.join(cut)} border{'s' if len(cut) > 1 else ''} of the depth image: "
            "part of them is out of the sensor's view; expected the whole person in view with some space around "
            "them (step toward the middle of the view, or further from the sensor) and capture again")


def check_not_cut_by_border(capture: Capture) -> None:
    """Refuse a person the depth image's own border cuts (:func:`border_cut_message`'s rule and message)."""
    cut = border_cut_message(capture)
    if cut is not None:
        raise HumanModelError(cut)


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
            cut = border_cut_message(capture)
            if cut is not None:
                errors.append(cut)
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


#: The file format's names (:mod:`.capture_folder`), importable from here as before the split.
_FOLDER_NAMES = frozenset({"save_capture", "load_capture", "SCHEMA_VERSION", "FORMAT_NAME", "JSON_FILE", "COLOR_FILE",
                           "DEPTH_FILE", "BODY_INDEX_FILE", "DEPTH_TO_COLOR_FILE", "CAPTURE_JSON_SCHEMA",
                           "MAX_JSON_BYTES", "PNG_SIGNATURE"})


def __getattr__(name: str):
    if name in _FOLDER_NAMES:  # imported on first use: the file format imports this module
        from . import capture_folder

        return getattr(capture_folder, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
