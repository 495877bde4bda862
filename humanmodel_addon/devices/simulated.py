"""A simulated Kinect v1 streaming the simulator's participant through a scripted session.

The participant (``core.simulator.simulate_participant``) walks in from the
side, moves the arms up and down through the pose as the participant of
Fig. 6.5 does while looking for it, then settles into the template's initial
pose and stays there. Each stream arrives with its own latency (color fastest,
then depth, then the skeleton, §6.1), stamped with its arrival time on the
script's clock, and shows the scene as it was ``latency`` earlier — so the
capture session's hold is exercised exactly as with a real Kinect.

Images
------
Once settled, the frames are the simulator's capture itself: the realistic
images the pipeline builds a model from. While the participant walks or moves
the arms, the simulator's posed mesh (``Truth.vertices_camera``) is moved —
the arm vertices rotated about the shoulders with the template's skinning
weights, the whole body shifted sideways — and re-rendered with
:func:`core.raster.rasterize` over the background (the settled image with the
person inpainted away), its colours looked up in the settled color image at
each surface point's settled position. Only visible-in-the-settled-pose colour
is known, so these moving frames are an approximation; they are never the ones
captured (the session takes frames after a 3 s hold, when the person is still).

Skeleton: the simulator's tracked joints (true joints plus the participant's
own 1-3 cm error, which a still Kinect skeleton keeps from frame to frame),
moved the same way, with a small fresh jitter per frame (``jitter_m``).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional

import cv2
import numpy as np

from ..core.camera import project_points
from ..core.capture import TRACKED, Joints
from ..core.capture_session import Frame
from ..core.errors import HumanModelError
from ..core.pose import camera_to_upright, swing_limbs, upright_to_camera
from ..core.skeleton import JOINT_NAMES
from .base import Capabilities, FrameSource

#: Arrival latency of each stream, seconds (§6.1: the color image is the fastest, the skeleton the slowest).
DEFAULT_LATENCY = {"color": 0.03, "depth": 0.07, "skeleton": 0.12}


@dataclasses.dataclass(frozen=True)
class SimulatedScript:
    """What the simulated participant does, on the script's clock (seconds from the device opening).

    Attributes
    ----------
    walk_seconds : float
        Walking in from ``walk_from_m`` to the standing place, arms hanging.
    walk_from_m : float
        Start of the walk: metres to the image's left of the standing place
        (the person's right; negative = from the image's right).
    wave_cycles : int
        Arm movements up and down through the pose (Fig. 6.5), both arms together.
    wave_hz : float
        Their frequency.
    wave_amplitude_deg : float
        Largest change of the upper arms' abduction from the pose (degrees);
        hanging arms are at minus this.
    settle_seconds : float
        Raising the arms smoothly from hanging into the pose.
    """

    walk_seconds: float = 2.0
    walk_from_m: float = 1.0
    wave_cycles: int = 2
    wave_hz: float = 0.5
    wave_amplitude_deg: float = 35.0
    settle_seconds: float = 0.8

    def __post_init__(self):
        for name in ("walk_seconds", "wave_hz", "settle_seconds", "wave_amplitude_deg"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise HumanModelError(f"simulated script: {name} must be a non-negative number, got {v!r}")
        if self.wave_cycles and self.wave_hz <= 0:
            raise HumanModelError("simulated script: wave_hz must be positive when wave_cycles > 0")

    @property
    def settled_at(self) -> float:
        """When the participant stands still in the pose (seconds)."""
        wave = self.wave_cycles / self.wave_hz if self.wave_cycles else 0.0
        return self.walk_seconds + wave + self.settle_seconds

    def scene(self, t: float) -> tuple:
        """The participant at script time ``t``: ``(lateral offset m, upper-arm abduction change deg)``.

        The offset is along the template's X axis (the person's left), 0 once
        in place; the abduction change applies to both upper arms, 0 in the pose.
        """
        down = -self.wave_amplitude_deg
        if t < self.walk_seconds:
            u = max(t, 0.0) / self.walk_seconds
            return -self.walk_from_m * (1.0 - (3 * u * u - 2 * u ** 3)), down
        t -= self.walk_seconds
        wave = self.wave_cycles / self.wave_hz if self.wave_cycles else 0.0
        if t < wave:  # hanging -> raised past the pose -> hanging, wave_cycles times
            return 0.0, -self.wave_amplitude_deg * math.cos(2 * math.pi * self.wave_hz * t)
        t -= wave
        if t < self.settle_seconds:
            u = t / self.settle_seconds
            return 0.0, down * (1.0 - (3 * u * u - 2 * u ** 3))
        return 0.0, 0.0


class SimulatorRenderer:
    """Frames of one simulated participant in any scripted scene (see the module docstring).

    Parameters
    ----------
    seed : int
        The participant (``simulate_participant(seed)``).
    params : core.simulator.SimulatorParams, optional
    template : core.template.Template, optional
    jitter_m : float
        Sigma of the per-frame joint jitter, metres (a still Kinect v1 skeleton
        jitters by millimetres to a centimetre).
    """

    def __init__(self, seed: int = 0, *, params=None, template=None, jitter_m: float = 0.005):
        from ..core import simulator
        from ..core.raster import quads_to_triangles
        from ..core.simulation.kinect import burrus_calibration, true_calibration
        from ..core.template import load_template

        self.template = load_template() if template is None else template
        kwargs = {} if params is None else {"params": params}
        self.capture, self.truth = simulator.simulate_participant(int(seed), template=self.template, **kwargs)
        sim_params = params if params is not None else simulator.SimulatorParams()
        self.true_calibration = true_calibration(burrus_calibration(), sim_params.misregistration)
        self.pitch_deg = float(self.truth.participant["camera"]["placement"]["pitch_deg"])
        self.jitter_m = float(jitter_m)
        self.triangles = quads_to_triangles(self.template.face_vertex_counts, self.template.face_vertices)
        cal = self.true_calibration
        self._vert_color = self.truth.vertices_camera
        self._vert_depth = (self._vert_color - cal.translation) @ cal.rotation  # P_d = R^T (P_c - T)
        self._settled_xy = project_points(self._vert_color, cal.color.matrix())
        w = self.template.weight_matrix()
        self._arm_weight = {}
        for side in ("l", "r"):
            bones = self.template.descendants(self.template.bone_index(f"upperarm_{side}"))
            self._arm_weight[side] = np.clip(w[:, bones].sum(axis=1), 0.0, 1.0)
        # The background without the person, for the moving frames.
        person = (self.truth.alpha > 0).astype(np.uint8)
        person = cv2.dilate(person, np.ones((7, 7), np.uint8))
        self._color_bg = cv2.inpaint(np.ascontiguousarray(self.capture.color), person, 5, cv2.INPAINT_TELEA)
        body = self.capture.body_index.astype(np.uint8) | (self.capture.depth == 0).astype(np.uint8)
        body = cv2.dilate(body, np.ones((7, 7), np.uint8))
        self._depth_bg = cv2.inpaint(self.capture.depth, body, 5, cv2.INPAINT_TELEA)
        self._upright_joints = camera_to_upright(self.truth.joints, pitch_deg=self.pitch_deg)
        self._upright_tracked = camera_to_upright(self.capture.joints.positions, pitch_deg=self.pitch_deg)

    @property
    def calibration(self):
        return self.capture.calibration

    def _move_vertices(self, vertices_cam, offset_m, arm_deg):
        up = camera_to_upright(vertices_cam, pitch_deg=self.pitch_deg)
        joints = self._upright_joints
        for side, sign, joint in (("l", 1.0, "ShoulderLeft"), ("r", -1.0, "ShoulderRight")):
            pivot = joints[JOINT_NAMES.index(joint)]
            a = -math.radians(arm_deg) * sign
            c, s = math.cos(a), math.sin(a)
            rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
            w = self._arm_weight[side][:, None]
            up = up + w * ((up - pivot) @ rot.T + pivot - up)
        up = up + [offset_m, 0.0, 0.0]
        return upright_to_camera(up, pitch_deg=self.pitch_deg)

    def joints(self, offset_m: float, arm_deg: float, rng: np.random.Generator) -> Joints:
        """The tracked skeleton in that scene, depth camera frame, with per-frame noise."""
        moved = swing_limbs(self._upright_tracked, {"upperarm_l": arm_deg, "upperarm_r": arm_deg})
        moved = moved + [offset_m, 0.0, 0.0]
        cam = upright_to_camera(moved, pitch_deg=self.pitch_deg)
        cam = cam + rng.normal(0.0, self.jitter_m, cam.shape)
        return Joints(positions=cam, states=np.full(len(JOINT_NAMES), TRACKED, np.int8))

    def color(self, offset_m: float, arm_deg: float) -> np.ndarray:
        """(480, 640, 3) uint8 RGB of that scene."""
        if offset_m == 0.0 and arm_deg == 0.0:
            return self.capture.color.copy()
        from ..core.raster import rasterize

        k = self.true_calibration.color
        moved = self._move_vertices(self._vert_color, offset_m, arm_deg)
        r = rasterize(project_points(moved, k.matrix()), moved[:, 2], self.triangles, width=k.width, height=k.height)
        hit = r.covered
        src = r.interpolate(self._settled_xy)[hit].astype(np.float32)
        looked_up = cv2.remap(np.ascontiguousarray(self.capture.color), src[:, None, 0], src[:, None, 1],
                              cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[:, 0]
        out = self._color_bg.copy()
        out[hit] = looked_up
        return out

    def depth(self, offset_m: float, arm_deg: float) -> tuple:
        """``(depth (480, 640) uint16 mm, body_index (480, 640) bool)`` of that scene."""
        if offset_m == 0.0 and arm_deg == 0.0:
            return self.capture.depth.copy(), self.capture.body_index.copy()
        from ..core.raster import rasterize

        k = self.true_calibration.depth
        moved = self._move_vertices(self._vert_depth, offset_m, arm_deg)
        r = rasterize(project_points(moved, k.matrix()), moved[:, 2], self.triangles, width=k.width, height=k.height)
        hit = r.covered
        depth = self._depth_bg.copy()
        depth[hit] = np.clip(np.round(r.depth[hit] * 1000.0), 0, 65535).astype(np.uint16)
        return depth, hit


class SimulatedDevice(FrameSource):
    """A Kinect v1 with a scripted simulated participant in front of it.

    Parameters
    ----------
    seed : int
        The participant.
    script : SimulatedScript
    fps : float
        Frames per second of the script's clock; each :meth:`read` advances it by ``1 / fps``.
    latency : dict of str to float
        Per-stream latency, seconds (:data:`DEFAULT_LATENCY`).
    duration : float or None
        End the stream after this many seconds (None: never, like a live device).
    renderer : SimulatorRenderer, optional
        Reuse an already simulated participant (it is made on ``open()`` otherwise).

    Notes
    -----
    Timestamps are on the script's clock; drive the session with
    ``session.step(device.now(), frame=frame)``.
    """

    name = "simulator-kinect-v1"

    def __init__(self, seed: int = 0, *, script: SimulatedScript = SimulatedScript(), fps: float = 30.0,
                 latency: Optional[dict] = None, duration: Optional[float] = None,
                 renderer: Optional[SimulatorRenderer] = None, simulator_params=None):
        super().__init__()
        if not (math.isfinite(fps) and fps > 0):
            raise HumanModelError(f"fps must be positive, got {fps!r}")
        self.seed = int(seed)
        self.script = script
        self.fps = float(fps)
        self.latency = dict(DEFAULT_LATENCY if latency is None else latency)
        if set(self.latency) != set(DEFAULT_LATENCY) or any(v < 0 for v in self.latency.values()):
            raise HumanModelError(f"latency must give non-negative seconds for {sorted(DEFAULT_LATENCY)}, "
                                  f"got {latency!r}")
        self.duration = duration
        self.renderer = renderer
        self._simulator_params = simulator_params
        self._frame_index = -1
        self._rng = np.random.default_rng(self.seed + 1)

    @property
    def capabilities(self) -> Capabilities:
        return Capabilities(color=True, depth=True, body_index=True, skeleton=True)

    @property
    def calibration(self):
        return None if self.renderer is None else self.renderer.calibration

    def now(self) -> float:
        """The script's clock: the time of the last frame read (seconds)."""
        return max(self._frame_index, 0) / self.fps

    def _open(self) -> None:
        if self.renderer is None:
            self.renderer = SimulatorRenderer(self.seed, params=self._simulator_params)
        self._frame_index = -1
        self._rng = np.random.default_rng(self.seed + 1)

    def _read(self) -> Optional[Frame]:
        self._frame_index += 1
        t = self._frame_index / self.fps
        if self.duration is not None and t > self.duration:
            return None
        scene = {s: self.script.scene(t - lag) for s, lag in self.latency.items()}
        color = self.renderer.color(*scene["color"])
        depth, body_index = self.renderer.depth(*scene["depth"])
        joints = self.renderer.joints(*scene["skeleton"], self._rng)
        return Frame(color=color, depth=depth, body_index=body_index, joints=joints,
                     timestamps={s: t for s in self.latency}, calibration=self.renderer.calibration)
