"""A capture from any folder the product reads: HumanModel capture folders, TUM RGB-D sequences, fakenect recordings.

The Blender layer's Load Capture and the batch script call :func:`load_any`.
"""
from __future__ import annotations

import pathlib

from .capture_folder import JSON_FILE, load_capture
from .errors import HumanModelError

#: The committed sample capture (a simulated participant with its truth/).
SAMPLE_CAPTURE = pathlib.Path(__file__).resolve().parents[1] / "data" / "sample_capture"

#: The formats, as (identifier, name, description) (the Load Capture operator's choices).
FORMATS = (("AUTO", "Automatic", "Tell the format from the folder's files"),
           ("HUMANMODEL", "HumanModel Capture", "A folder with capture.json, color.png, depth.png, ..."),
           ("TUM", "TUM RGB-D", "A TUM RGB-D sequence (rgb.txt, depth.txt)"),
           ("FAKENECT", "fakenect Recording", "A libfreenect fakenect recording (INDEX.txt, r-*.ppm, d-*.pgm)"))


def detect_format(folder: pathlib.Path) -> str:
    """The format of a capture folder, told from its files (a ``FORMATS`` identifier)."""
    if (folder / JSON_FILE).is_file():
        return "HUMANMODEL"
    if (folder / "rgb.txt").is_file() and (folder / "depth.txt").is_file():
        return "TUM"
    if (folder / "INDEX.txt").is_file() or any(folder.glob("r-*.ppm")):
        return "FAKENECT"
    raise HumanModelError(f"{folder}: not a capture folder (expected capture.json), a TUM RGB-D sequence "
                          "(rgb.txt and depth.txt) or a fakenect recording (INDEX.txt)")


def load_any(folder, fmt: str = "AUTO"):
    """Load a capture of any supported format.

    Returns
    -------
    capture : core.capture.Capture
    warnings : list of str

    Raises
    ------
    HumanModelError
        Missing folder, unknown format, or a corrupt capture (with the reason).
    """
    folder = pathlib.Path(folder)
    if not folder.is_dir():
        raise HumanModelError(f"capture folder not found: {folder}")
    fmt = detect_format(folder) if fmt == "AUTO" else fmt
    if fmt == "HUMANMODEL":
        return load_capture(folder), []
    if fmt == "TUM":
        from .importers import import_tum

        return import_tum(folder)
    if fmt == "FAKENECT":
        from .importers import import_fakenect

        return import_fakenect(folder)
    raise HumanModelError(f"unknown capture format {fmt!r}; expected one of {[f[0] for f in FORMATS]}")
