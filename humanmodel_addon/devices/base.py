"""The one interface every live frame source implements, and the error a missing device raises.

A frame source is opened, read frame by frame, and closed::

    with SimulatedDevice() as source:            # open() ... close()
        for frame in source.frames():            # or source.read() -> Frame | None
            update = session.step(time.monotonic(), frame=frame)

Frames are :class:`humanmodel_addon.core.capture_session.Frame` (color, depth,
body index, joints, per-stream timestamps), so the pure capture session can
consume them without knowing any device. Timestamps are seconds on the host's
monotonic clock (``time.monotonic()``) at the moment each stream arrived,
unless a source says otherwise (the simulated and replay devices use their
script's clock).

Every device library is an optional import, done in ``open()`` (never at module
import), so this package imports cleanly without any of them. When a library or
the device itself is missing, ``open()`` raises :class:`DeviceUnavailable`
naming what is missing and how to install or connect it.
"""
from __future__ import annotations

import abc
import dataclasses
import time
from typing import Callable, Iterator, Optional

from ..core.capture import Calibration
from ..core.capture_session import Frame
from ..core.errors import HumanModelError

__all__ = ["Capabilities", "DeviceUnavailable", "Frame", "FrameSource"]


class DeviceUnavailable(HumanModelError):
    """A device, or the library that drives it, is missing or not accessible.

    Parameters
    ----------
    message : str
        What is missing and how to fix it, for the panel.
    missing : str
        What is missing: ``"library"``, ``"device"``, ``"permission"`` or ``"backend"``.
    install : str
        The fix alone (a command or a step), empty when the message says it all.
    """

    def __init__(self, message: str, *, missing: str = "device", install: str = ""):
        super().__init__(message)
        self.missing = missing
        self.install = install


@dataclasses.dataclass(frozen=True)
class Capabilities:
    """What a frame source delivers.

    Attributes
    ----------
    color, depth : bool
        The color and depth streams.
    body_index : bool
        A body (player) mask per depth frame.
    skeleton : bool
        Tracked joints (libfreenect and libfreenect2 have none: a skeleton
        estimator must supply them).
    tilt : bool
        A motor that tilts the sensor (Kinect v1 through pyusb).
    led : bool
        A controllable LED.
    registered_depth : bool
        Depth already registered to the color image (same pixels).
    """

    color: bool = True
    depth: bool = True
    body_index: bool = False
    skeleton: bool = False
    tilt: bool = False
    led: bool = False
    registered_depth: bool = False


class FrameSource(abc.ABC):
    """A live (or replayed) source of frames.

    Subclasses implement :meth:`_open`, :meth:`_read` and :meth:`_close`;
    this base keeps the open/closed bookkeeping and the context manager.
    """

    #: Short device name, recorded in captures (``Capture.device``).
    name: str = "unknown"

    def __init__(self):
        self._is_open = False

    @property
    @abc.abstractmethod
    def capabilities(self) -> Capabilities:
        """What this source delivers."""

    @property
    def calibration(self) -> Optional[Calibration]:
        """The device's calibration, once open (None when unknown)."""
        return None

    @property
    def is_open(self) -> bool:
        return self._is_open

    def now(self) -> float:
        """The clock the frames are stamped on (seconds): drive the session with ``session.step(source.now(), ...)``."""
        return time.monotonic()

    def open(self) -> "FrameSource":
        """Connect to the device; raises :class:`DeviceUnavailable` when it cannot. Idempotent."""
        if not self._is_open:
            self._open()
            self._is_open = True
        return self

    def close(self) -> None:
        """Release the device. Idempotent; never raises for an already closed source."""
        if self._is_open:
            self._is_open = False
            self._close()

    def read(self) -> Optional[Frame]:
        """The next frame, or None when the source has ended (a replay at its end)."""
        if not self._is_open:
            raise HumanModelError(f"{self.name}: read() before open(); open the device first")
        return self._read()

    def frames(self) -> Iterator[Frame]:
        """Frames until the source ends (a live device never ends; stop iterating to leave)."""
        while True:
            frame = self.read()
            if frame is None:
                return
            yield frame

    def __enter__(self) -> "FrameSource":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    @abc.abstractmethod
    def _open(self) -> None: ...

    @abc.abstractmethod
    def _read(self) -> Optional[Frame]: ...

    def _close(self) -> None:
        pass


class LibraryFrameSource(FrameSource):
    """A frame source driven by an optional device library (freenect, pylibfreenect2, pyk4a).

    Keeps what those sources share: the library module override (tests pass a
    fake), the host clock that stamps frames, and the calibration read from the
    device when it opens (``self._calibration``).
    """

    def __init__(self, *, module=None, clock: Callable[[], float] = time.monotonic):
        super().__init__()
        self._module_override = module
        self._clock = clock
        self._calibration: Optional[Calibration] = None

    @property
    def calibration(self) -> Optional[Calibration]:
        return self._calibration

    def now(self) -> float:
        return self._clock()


def import_device_library(name: str, *, module=None, needed_by: str, how: str, install: str):
    """Import an optional device library, or raise :class:`DeviceUnavailable` saying how to get it.

    Parameters
    ----------
    name : str
        The module to import (``"freenect"``, ``"pylibfreenect2"``, ``"pyk4a"``).
    module : module, optional
        Use this instead (tests pass a fake).
    needed_by : str
        What needs it, for the message ("Kinect v2").
    how : str
        The full installation advice.
    install : str
        The one command, for the panel.
    """
    if module is not None:
        return module
    import importlib

    try:
        return importlib.import_module(name)
    except ImportError as err:
        raise DeviceUnavailable(f"{needed_by} needs `{name}`, which is not installed ({err}): {how}",
                                missing="library", install=install) from None
