"""The live view of §6.1: frames from a source, the pose session, the template guide drawn into an image.

One :class:`LiveView` per live-capture run. Each :meth:`LiveView.tick` reads a
frame, steps the capture session (adjusting → holding → captured) and writes
the color frame with the template guide added in the state's colour (dark
yellow, red, green) into the Blender image "HumanModel Live", which an Image
Editor shows. The modal operator calls it on a timer; tests call it directly.
"""
from __future__ import annotations

import time

import bpy
import numpy as np

from ..core.capture_session import CaptureSession, SessionUpdate, overlay
from ..core.pose import template_pose_ranges
from ..core.pose_guide import GuideParams, guide_mask
from . import image_io

IMAGE_NAME = "HumanModel Live"


class LiveView:
    """A live-capture run over an open frame source.

    Parameters
    ----------
    source : devices.base.FrameSource
        Open; its ``calibration`` gives the color camera for the guide.
    template : core.template.Template
        Whose initial pose the participant must match (and which the guide shows).
    guide : GuideParams
        Where the participant should stand.
    """

    def __init__(self, source, template, *, guide: GuideParams = GuideParams(), device: str = "unknown"):
        self.source = source
        self.template = template
        self.guide = guide
        self.session = CaptureSession(template_pose_ranges(template), calibration=source.calibration, device=device)
        self._mask = None
        self._times: list[float] = []
        self.last: SessionUpdate | None = None

    @property
    def fps(self) -> float:
        """Frames per second over the last second of ticks."""
        if len(self._times) < 2:
            return 0.0
        return (len(self._times) - 1) / max(self._times[-1] - self._times[0], 1e-9)

    def _guide(self, shape) -> np.ndarray:
        if self._mask is None or self._mask.shape != shape[:2]:
            cal = self.source.calibration
            if cal is not None and (cal.color.height, cal.color.width) == shape[:2]:
                self._mask = guide_mask(self.template, cal.color, self.guide)
            else:  # no calibration for this stream: no guide, the colour still shows the state
                self._mask = np.zeros(shape[:2], np.float32)
        return self._mask

    def tick(self) -> SessionUpdate | None:
        """Read one frame, step the session, redraw the live image; None when no frame was ready."""
        frame = self.source.read()
        if frame is None:
            return None
        update = self.session.step(self.source.now(), frame=frame)
        now = time.perf_counter()
        self._times = [t for t in self._times if now - t <= 1.0] + [now]
        if frame.color is not None:
            image_io.image_from_array(IMAGE_NAME, overlay(frame.color, self._guide(frame.color.shape), update.state))
        self.last = update
        return update

    def status_text(self) -> str:
        """State, frame rate and the message for the participant, for the status bar."""
        if self.last is None:
            return "HumanModel live capture: waiting for the first frame (Esc stops)"
        return (f"HumanModel live capture: {self.last.state.value} · {self.fps:.0f} fps · "
                f"{self.last.message} (Esc stops)")

    @staticmethod
    def show_in_image_editor(context) -> bool:
        """Show the live image in the first Image Editor of the screen; False when there is none."""
        img = bpy.data.images.get(IMAGE_NAME)
        screen = getattr(context, "screen", None)
        if img is None or screen is None:
            return False
        for area in screen.areas:
            if area.type == "IMAGE_EDITOR":
                area.spaces.active.image = img
                return True
        return False
