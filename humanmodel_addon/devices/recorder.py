"""Save the session's captures as capture folders (``core.capture_folder.save_capture``).

A :class:`CaptureRecorder` owns one root folder and writes each capture into a
new, uniquely named subfolder (``capture-YYYYmmdd-HHMMSS``, then ``-2``, ``-3``
... within the same second). A folder of such captures replays with
:class:`.replay.ReplayDevice`.
"""
from __future__ import annotations

import datetime
import pathlib
import re
from typing import Optional

from ..core.capture import Capture
from ..core.capture_folder import save_capture
from ..core.errors import HumanModelError

_SAFE_NAME = re.compile(r"^[A-Za-z0-9._-]+$")


class CaptureRecorder:
    """Writes captures under ``root``.

    Parameters
    ----------
    root : str or path-like
        Created (with its parents) on the first save if missing.
    prefix : str
        Start of each folder name.
    """

    def __init__(self, root, *, prefix: str = "capture"):
        if not _SAFE_NAME.match(prefix):
            raise HumanModelError(f"recorder prefix must be letters, digits, '.', '_' or '-', got {prefix!r}")
        self.root = pathlib.Path(root)
        self.prefix = prefix
        self.saved: list = []

    def next_folder(self, now: Optional[datetime.datetime] = None) -> pathlib.Path:
        """The folder the next capture would be written to."""
        now = datetime.datetime.now() if now is None else now
        base = f"{self.prefix}-{now:%Y%m%d-%H%M%S}"
        folder, n = self.root / base, 1
        while folder.exists():
            n += 1
            folder = self.root / f"{base}-{n}"
        return folder

    def save(self, capture: Capture, *, name: Optional[str] = None) -> tuple:
        """Write ``capture``; returns ``(folder, warnings)``.

        Parameters
        ----------
        capture : Capture
        name : str, optional
            Folder name instead of the timestamped one (must not exist yet).
        """
        if not isinstance(capture, Capture):
            raise HumanModelError(f"the recorder saves a Capture, got {type(capture).__name__}")
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise HumanModelError(f"{self.root}: cannot create the capture folder ({err})") from None
        if name is not None:
            if not _SAFE_NAME.match(name):
                raise HumanModelError(f"capture folder name must be letters, digits, '.', '_' or '-', got {name!r}")
            folder = self.root / name
        else:
            folder = self.next_folder()
        warnings = save_capture(capture, folder)
        self.saved.append(folder)
        return folder, warnings
