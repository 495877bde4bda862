"""Replay recorded data as a frame source: capture folders, TUM RGB-D sequences, fakenect recordings.

What a folder holds decides how it is replayed:

- a capture folder (``capture.json``): one frame, the capture itself;
- a folder of capture folders (each with ``capture.json``, e.g. what
  :class:`.recorder.CaptureRecorder` writes): one frame per capture, in name order;
- a TUM RGB-D sequence (``rgb.txt`` + ``depth.txt``): one frame per associated
  color/depth pair (``core.importers.import_tum``);
- a fakenect recording (``INDEX.txt``): one frame per depth frame
  (``core.importers.import_fakenect``).

Frames are read lazily, one per :meth:`read`, and stamped on the replay's
own clock (``index / fps``); the recorded timestamps stay in
``Frame.timestamps`` under ``"recorded_color"`` / ``"recorded_depth"`` when the
recording has them.
"""
from __future__ import annotations

import pathlib
from typing import Optional

from ..core.capture_folder import JSON_FILE, load_capture
from ..core.capture_session import Frame
from ..core.errors import HumanModelError
from ..core.importers import associate_timestamps, import_fakenect, import_tum, read_fakenect_index, read_tum_index
from .base import Capabilities, DeviceUnavailable, FrameSource


def recording_kind(folder) -> str:
    """``"capture"``, ``"captures"``, ``"tum"`` or ``"fakenect"``; raises :class:`DeviceUnavailable` otherwise."""
    folder = pathlib.Path(folder)
    if not folder.is_dir():
        raise DeviceUnavailable(f"{folder}: not a folder; expected a capture folder, a folder of captures, a TUM "
                                "RGB-D sequence or a fakenect recording", missing="device")
    if (folder / JSON_FILE).is_file():
        return "capture"
    if (folder / "rgb.txt").is_file() and (folder / "depth.txt").is_file():
        return "tum"
    if (folder / "INDEX.txt").is_file():
        return "fakenect"
    if any((sub / JSON_FILE).is_file() for sub in folder.iterdir() if sub.is_dir()):
        return "captures"
    raise DeviceUnavailable(f"{folder}: holds no {JSON_FILE}, capture subfolders, TUM rgb.txt/depth.txt or fakenect "
                            "INDEX.txt; expected one of those recordings", missing="device")


class ReplayDevice(FrameSource):
    """Frames from a recorded folder (see the module docstring).

    Parameters
    ----------
    folder : str or path-like
    fps : float
        Rate of the replay clock (frame ``i`` is stamped ``i / fps``).
    loop : bool
        Start again at the end instead of ending.
    """

    name = "replay"

    def __init__(self, folder, *, fps: float = 30.0, loop: bool = False):
        super().__init__()
        self.folder = pathlib.Path(folder)
        if not fps > 0:
            raise HumanModelError(f"fps must be positive, got {fps!r}")
        self.fps = float(fps)
        self.loop = bool(loop)
        self.kind: Optional[str] = None
        self._count = 0
        self._index = -1
        self._emitted = -1
        self._subfolders: list = []
        self._calibration = None
        self._has_joints = False
        self._has_body = False

    @property
    def capabilities(self) -> Capabilities:
        return Capabilities(color=True, depth=True, body_index=self._has_body, skeleton=self._has_joints)

    @property
    def calibration(self):
        return self._calibration

    def __len__(self) -> int:
        return self._count

    def now(self) -> float:
        return max(self._emitted, 0) / self.fps

    def _open(self) -> None:
        self.kind = recording_kind(self.folder)
        if self.kind == "capture":
            self._count = 1
        elif self.kind == "captures":
            self._subfolders = sorted(sub for sub in self.folder.iterdir() if (sub / JSON_FILE).is_file())
            self._count = len(self._subfolders)
        elif self.kind == "tum":
            rgb = read_tum_index(self.folder / "rgb.txt")
            depth = read_tum_index(self.folder / "depth.txt")
            self._count = len(associate_timestamps([t for t, _ in rgb], [t for t, _ in depth]))
        else:
            self._count = sum(1 for e in read_fakenect_index(self.folder) if e[0] == "d")
        if self._count == 0:
            raise DeviceUnavailable(f"{self.folder}: the recording holds no frames", missing="device")
        self._index = -1
        self._emitted = -1

    def _load(self, i: int):
        if self.kind == "capture":
            return load_capture(self.folder)
        if self.kind == "captures":
            return load_capture(self._subfolders[i])
        if self.kind == "tum":
            return import_tum(self.folder, frame=i)[0]
        return import_fakenect(self.folder, frame=i)[0]

    def _read(self) -> Optional[Frame]:
        self._index += 1
        if self._index >= self._count:
            if not self.loop:
                return None
            self._index = 0
        capture = self._load(self._index)
        self._emitted += 1
        t = self._emitted / self.fps
        self._calibration = capture.calibration
        self._has_joints = self._has_joints or capture.joints is not None
        self._has_body = self._has_body or capture.body_index is not None
        stamps = {"color": t, "depth": t}
        if capture.joints is not None:
            stamps["skeleton"] = t
        for key in ("color", "depth"):
            if key in capture.timestamps:
                stamps[f"recorded_{key}"] = float(capture.timestamps[key])
        return Frame(color=capture.color, depth=capture.depth, body_index=capture.body_index, joints=capture.joints,
                     depth_to_color=capture.depth_to_color, timestamps=stamps, calibration=capture.calibration)
