"""The capture session: adjust, hold, capture — a pure state machine (dissertation §6.1, Fig. 6.1).

The participant sees the live color video with the template drawn over it.

``ADJUSTING``
    The template is *added* to the video in dark yellow (60, 60, 0) so the
    participant can see both it and themselves and move into its pose.
``HOLDING``
    The tracked skeleton matches the initial pose (:mod:`.pose`): the template
    turns red and the participant must freeze for ``hold_seconds`` (3 s in the
    dissertation). Breaking the pose, or moving (a joint drifting more than
    ``max_drift_m`` from where it was when the hold began), returns to
    ``ADJUSTING``.
``CAPTURED``
    Green: the data are saved and the participant may move.

Why the hold (§6.1, Fig. 6.5): the Kinect delivers color, depth and skeleton
with different latencies, so the first data available after the pose matched
show a person still moving, each stream at a different instant. The session
therefore takes each stream's first frame whose *own* timestamp is at or after
the end of the hold: the participant has been still since the hold began, so
color, depth and skeleton taken then agree.

The session never touches a device or Blender: the caller (the Blender modal
operator, a test, the batch script) feeds it frames with :meth:`CaptureSession.step`
and draws :func:`overlay` of what it returns.
"""
from __future__ import annotations

import dataclasses
import enum
import math
from typing import Optional

import numpy as np

from .capture import Calibration, Capture, Joints
from .errors import HumanModelError
from .pose import PoseMatch, PoseParams, match_pose
from .skeleton import JOINT_NAMES


class SessionState(str, enum.Enum):
    """The three states of Fig. 6.1."""

    ADJUSTING = "adjusting"
    HOLDING = "holding"
    CAPTURED = "captured"


@dataclasses.dataclass(frozen=True)
class SessionParams:
    """Settings of the capture session.

    Attributes
    ----------
    hold_seconds : float
        How long the matched pose must be held before the data are taken
        (§6.1: 3 s is safe for participants new to the system; 1 s suffices
        for those familiar with it).
    max_drift_m : float
        Largest distance any compared joint may move, during the hold, from
        its position when the hold began (metres). An arm moving up or down
        moves the elbow and wrist by far more.
    smoothing_seconds : float
        Time constant of the exponential smoothing of the joints used for the
        drift test, so frame-to-frame tracker jitter (millimetres to a
        centimetre on a still person) does not count as movement; 0 = none.
    hold_margin_deg : float
        Hysteresis: during the hold every bone's range is this much wider, so
        a participant standing near the edge of a range is not thrown out by
        tracker jitter; leaving the pose still breaks the hold.
    pose : PoseParams
        The pose matcher's settings (used by :func:`match_pose`).
    pitch_deg : float
        Downward pitch of the camera, so pose angles are measured against gravity.
    adjusting_color, holding_color, captured_color : (3,) int
        RGB added to the template's pixels in each state. (60, 60, 0) is the
        dissertation's; red and green are "bright" there without values, so
        these are ours: full red and full green channels, which keep the
        other two channels (the person) visible.
    """

    hold_seconds: float = 3.0
    max_drift_m: float = 0.08
    smoothing_seconds: float = 0.1
    hold_margin_deg: float = 3.0
    pose: PoseParams = PoseParams()
    pitch_deg: float = 0.0
    adjusting_color: tuple = (60, 60, 0)
    holding_color: tuple = (255, 0, 0)
    captured_color: tuple = (0, 255, 0)

    def __post_init__(self):
        if not (math.isfinite(self.hold_seconds) and 0 <= self.hold_seconds <= 60):
            raise HumanModelError(f"hold_seconds must be in [0, 60] seconds, got {self.hold_seconds!r}")
        if not (math.isfinite(self.max_drift_m) and self.max_drift_m > 0):
            raise HumanModelError(f"max_drift_m must be a positive distance in metres, got {self.max_drift_m!r}")
        if not (math.isfinite(self.hold_margin_deg) and 0 <= self.hold_margin_deg <= 30):
            raise HumanModelError(f"hold_margin_deg must be in [0, 30] degrees, got {self.hold_margin_deg!r}")
        if not (math.isfinite(self.smoothing_seconds) and self.smoothing_seconds >= 0):
            raise HumanModelError(f"smoothing_seconds must be >= 0, got {self.smoothing_seconds!r}")
        for name in ("adjusting_color", "holding_color", "captured_color"):
            c = tuple(getattr(self, name))
            if len(c) != 3 or any(isinstance(v, bool) or int(v) != v or not 0 <= int(v) <= 255 for v in c):
                raise HumanModelError(f"{name} must be three integers 0..255 (RGB), got {getattr(self, name)!r}")
            object.__setattr__(self, name, tuple(int(v) for v in c))

    def color_of(self, state: SessionState) -> tuple:
        """The overlay colour of ``state``."""
        return {SessionState.ADJUSTING: self.adjusting_color, SessionState.HOLDING: self.holding_color,
                SessionState.CAPTURED: self.captured_color}[SessionState(state)]


@dataclasses.dataclass(frozen=True)
class Frame:
    """What a frame source delivers at one read; any stream may be absent.

    Attributes
    ----------
    color : (H, W, 3) uint8 or None
        RGB.
    depth : (h, w) uint16 or None
        Millimetres, 0 = no data.
    body_index : (h, w) bool or None
        The tracked person's depth pixels (from the same depth frame).
    joints : Joints or None
        Depth camera frame, metres.
    depth_to_color : (h, w, 2) float32 or None
        ``(x, y)`` color pixel per depth pixel, for the same depth frame.
    timestamps : dict of str to float
        Seconds on the session's clock, per stream present: ``"color"``,
        ``"depth"`` (also dates ``body_index`` and ``depth_to_color``),
        ``"skeleton"``. A missing entry means "now" (the ``frame_time`` of the step).
    calibration : Calibration or None
        The device's calibration, when it has one.
    """

    color: Optional[np.ndarray] = None
    depth: Optional[np.ndarray] = None
    body_index: Optional[np.ndarray] = None
    joints: Optional[Joints] = None
    depth_to_color: Optional[np.ndarray] = None
    timestamps: dict = dataclasses.field(default_factory=dict)
    calibration: Optional[Calibration] = None


@dataclasses.dataclass(frozen=True)
class SessionUpdate:
    """What one :meth:`CaptureSession.step` tells the caller.

    Attributes
    ----------
    state : SessionState
    overlay_color : (3,) int
        RGB to add to the template's pixels (:func:`overlay`).
    progress : float
        Fraction of the hold done, 0..1 (1 while waiting for the post-hold frames and once captured).
    captured : Capture or None
        The capture, on the one step that completes it; None on every other step.
    message : str
        For the participant or the operator: what to do, or what happened.
    match : PoseMatch or None
        The pose comparison of this step (None once captured).
    """

    state: SessionState
    overlay_color: tuple
    progress: float
    captured: Optional[Capture]
    message: str
    match: Optional[PoseMatch] = None


_STREAMS = ("color", "depth", "skeleton")


class CaptureSession:
    """The adjust → hold → capture state machine of §6.1.

    Parameters
    ----------
    ranges : sequence of pose.BoneRange
        The initial pose's pre-computed bone ranges (``pose.template_pose_ranges``).
    params : SessionParams
    calibration : Calibration, optional
        Put into the capture unless the frames carry their own.
    device : str
        Device name recorded in the capture.

    Notes
    -----
    ``frame_time`` and the frames' timestamps must share one clock (seconds);
    the devices in ``humanmodel_addon.devices`` stamp every stream on the host's
    monotonic clock at arrival, the simulated device on its script's clock.
    """

    def __init__(self, ranges, *, params: SessionParams = SessionParams(), calibration: Optional[Calibration] = None,
                 device: str = "unknown"):
        self.ranges = tuple(ranges)
        if not self.ranges:
            raise HumanModelError("CaptureSession needs the initial pose's bone ranges (pose.template_pose_ranges)")
        self.params = params
        self._holding_ranges = tuple(dataclasses.replace(r, tolerance_deg=r.tolerance_deg + params.hold_margin_deg)
                                     for r in self.ranges)
        self.calibration = calibration
        self.device = device
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Back to ``ADJUSTING``, forgetting any hold or capture (e.g. after a failed build, Fig. 6.1)."""
        self.state = SessionState.ADJUSTING
        self.capture: Optional[Capture] = None
        self._hold_start: Optional[float] = None
        self._anchor: Optional[np.ndarray] = None
        self._taken: dict = {}
        self._last_time: Optional[float] = None
        self._smoothed: Optional[np.ndarray] = None

    @property
    def hold_end(self) -> Optional[float]:
        """When the current hold ends (session clock, seconds), or None outside a hold."""
        return None if self._hold_start is None else self._hold_start + self.params.hold_seconds

    def _update(self, progress: float, message: str, match=None, captured=None) -> SessionUpdate:
        return SessionUpdate(state=self.state, overlay_color=self.params.color_of(self.state),
                             progress=float(min(max(progress, 0.0), 1.0)), captured=captured, message=message,
                             match=match)

    def _break_hold(self, message: str, match) -> SessionUpdate:
        self.state = SessionState.ADJUSTING
        self._hold_start, self._anchor, self._taken = None, None, {}
        return self._update(0.0, message, match)

    def _compared_joints(self) -> list:
        names = []
        for r in self.ranges:
            for j in (r.start, r.end):
                if j not in names:
                    names.append(j)
        return names

    # ------------------------------------------------------------------ step

    def step(self, frame_time: float, joints: Optional[Joints] = None, frame: Optional[Frame] = None, *,
             joints_time: Optional[float] = None) -> SessionUpdate:
        """Advance the session by one frame.

        Parameters
        ----------
        frame_time : float
            Now, seconds on the session's clock; must not go backwards.
        joints : Joints, optional
            The skeleton to match; default ``frame.joints``.
        frame : Frame, optional
            The streams that arrived since the last step.
        joints_time : float, optional
            When ``joints`` were sensed; default ``frame.timestamps["skeleton"]``, else ``frame_time``.

        Returns
        -------
        SessionUpdate
            ``captured`` holds the new capture on exactly one step.
        """
        t = float(frame_time)
        if not math.isfinite(t):
            raise HumanModelError(f"frame_time must be a finite number of seconds, got {frame_time!r}")
        if self._last_time is not None and t < self._last_time:
            raise HumanModelError(f"frame_time went backwards ({t} s after {self._last_time} s); "
                                  "expected one monotonic clock")
        dt = 0.0 if self._last_time is None else t - self._last_time
        self._last_time = t
        if self.state is SessionState.CAPTURED:
            return self._update(1.0, "captured: you may move now")
        stamps = dict(frame.timestamps) if frame is not None else {}
        if joints is None and frame is not None:
            joints = frame.joints
        if joints_time is None:
            joints_time = stamps.get("skeleton", t)

        ranges = self._holding_ranges if self.state is SessionState.HOLDING else self.ranges
        match = match_pose(joints, ranges, params=self.params.pose, pitch_deg=self.params.pitch_deg)
        if joints is None or not np.all(np.isfinite(joints.positions)) or self._smoothed is None:
            self._smoothed = None if joints is None else joints.positions.copy()
        else:
            tau = self.params.smoothing_seconds
            keep = math.exp(-dt / tau) if tau > 0 else 0.0
            self._smoothed = keep * self._smoothed + (1.0 - keep) * joints.positions
        if self.state is SessionState.ADJUSTING:
            if not match.matched:
                return self._update(0.0, match.message or "match the template's pose", match)
            self.state = SessionState.HOLDING
            self._hold_start = t
            self._anchor = self._smoothed.copy()
            self._taken = {}
            if self.params.hold_seconds > 0:
                return self._update(0.0, f"hold still for {self.params.hold_seconds:g} s", match)

        # HOLDING
        if not match.matched:
            return self._break_hold("pose lost: " + match.message, match)
        idx = [JOINT_NAMES.index(j) for j in self._compared_joints()]
        drift = np.linalg.norm(self._smoothed[idx] - self._anchor[idx], axis=1)
        if np.nanmax(drift) > self.params.max_drift_m:
            moved = self._compared_joints()[int(np.nanargmax(drift))]
            return self._break_hold(f"you moved ({moved} by {100 * np.nanmax(drift):.0f} cm): hold still", match)
        progress = (t - self._hold_start) / self.params.hold_seconds if self.params.hold_seconds > 0 else 1.0
        end = self.hold_end
        if t < end:
            remaining = end - t
            return self._update(progress, f"hold still: {remaining:.1f} s", match)

        # The hold is over: take each stream's first frame stamped at or after its end (§6.1, Fig. 6.5).
        if frame is not None:
            if "color" not in self._taken and frame.color is not None and stamps.get("color", t) >= end:
                self._taken["color"] = (frame.color, stamps.get("color", t))
            if "depth" not in self._taken and frame.depth is not None and stamps.get("depth", t) >= end:
                self._taken["depth"] = (frame.depth, stamps.get("depth", t), frame.body_index,
                                        frame.depth_to_color)
            if frame.calibration is not None:
                self._taken.setdefault("calibration", frame.calibration)
        if "skeleton" not in self._taken and joints_time >= end:
            self._taken["skeleton"] = (joints, joints_time)
        waiting = [s for s in _STREAMS if s not in self._taken]
        if waiting:
            return self._update(1.0, "hold still: waiting for the " + ", ".join(waiting) + " after the hold", match)

        color, t_color = self._taken["color"]
        depth, t_depth, body_index, depth_to_color = self._taken["depth"]
        skeleton, t_skeleton = self._taken["skeleton"]
        calibration = self._taken.get("calibration", self.calibration)
        try:
            capture = Capture(color=np.array(color), depth=np.array(depth),
                              body_index=None if body_index is None else np.array(body_index, dtype=bool),
                              joints=skeleton, calibration=calibration,
                              depth_to_color=None if depth_to_color is None else np.array(depth_to_color),
                              timestamps={"color": float(t_color), "depth": float(t_depth),
                                          "skeleton": float(t_skeleton), "hold_start": float(self._hold_start),
                                          "hold_end": float(end)},
                              device=self.device)
        except HumanModelError as err:
            self.reset()
            raise HumanModelError(f"the frames taken after the hold do not form a capture: {err}") from None
        self.state = SessionState.CAPTURED
        self.capture = capture
        return self._update(1.0, "captured: you may move now", match, captured=capture)


def overlay(color_image: np.ndarray, template_mask: np.ndarray, state_or_color) -> np.ndarray:
    """The live view of §6.1: the template's colour *added* to the video over its pixels.

    "The output video is the sum of the model and the Kinect color streaming":
    each template pixel gets the state's RGB added, saturating at 255, so the
    person stays visible through the template.

    Parameters
    ----------
    color_image : (H, W, 3) uint8
        RGB video frame.
    template_mask : (H, W) bool or float
        Where the template is drawn; a float mask in [0, 1] (coverage) scales
        the added colour (anti-aliased edges).
    state_or_color : SessionState or (3,) int
        A state (its default :class:`SessionParams` colour) or an RGB colour.

    Returns
    -------
    (H, W, 3) uint8
        A new image; the input is not modified.
    """
    img = np.asarray(color_image)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise HumanModelError(f"overlay: expected an (H, W, 3) uint8 RGB image, got {img.shape} {img.dtype}")
    mask = np.asarray(template_mask)
    if mask.shape != img.shape[:2]:
        raise HumanModelError(f"overlay: template mask is {mask.shape}, the image {img.shape[:2]}; expected the same")
    if isinstance(state_or_color, (SessionState, str)):
        rgb = SessionParams().color_of(SessionState(state_or_color))
    else:
        rgb = tuple(int(v) for v in state_or_color)
        if len(rgb) != 3 or not all(0 <= v <= 255 for v in rgb):
            raise HumanModelError(f"overlay: expected an RGB colour of three 0..255 integers, got {state_or_color!r}")
    weight = np.clip(mask.astype(np.float32), 0.0, 1.0)
    added = np.rint(weight[..., None] * np.asarray(rgb, np.float32)).astype(np.int16)
    return np.minimum(img.astype(np.int16) + added, 255).astype(np.uint8)
