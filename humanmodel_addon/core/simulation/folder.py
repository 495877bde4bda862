"""A simulated capture on disk: a capture folder (``capture_folder``) with its ``truth/`` folder inside."""
from __future__ import annotations

import json
import pathlib

import cv2
import numpy as np

from ..capture import Capture
from ..capture_folder import load_capture, save_capture
from ..errors import HumanModelError
from .truth import Truth

TRUTH_FOLDER = "truth"


def write_participant(folder, capture: Capture, truth: Truth, *, overwrite: bool = False,
                      compact: bool = False) -> pathlib.Path:
    """Write a capture folder (``capture.save_capture``) with its ``truth/`` folder inside.

    With ``compact=True`` (the committed sample) the alpha is stored as
    ``truth/alpha.png``, 16-bit, ``round(alpha * 65535)``, instead of
    ``alpha.npy``; :func:`load_truth` snaps it back to the exact multiples of
    ``1 / supersample**2`` the renderer produces, so both read identically.

    Returns
    -------
    pathlib.Path
        The capture folder.
    """
    folder = pathlib.Path(folder)
    save_capture(capture, folder, overwrite=overwrite)
    t = folder / TRUTH_FOLDER
    t.mkdir()
    if compact:
        ok, buf = cv2.imencode(".png", np.round(truth.alpha.astype(np.float64) * 65535).astype(np.uint16))
        if not ok:
            raise HumanModelError(f"{t}: could not encode alpha.png")
        (t / "alpha.png").write_bytes(buf.tobytes())
    else:
        np.save(t / "alpha.npy", truth.alpha.astype(np.float32), allow_pickle=False)
    np.save(t / "contour.npy", truth.contour.astype(np.float64), allow_pickle=False)
    np.save(t / "vertices_camera.npy", truth.vertices_camera.astype(np.float64), allow_pickle=False)
    np.save(t / "joints.npy", truth.joints.astype(np.float64), allow_pickle=False)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(truth.surface_color, cv2.COLOR_RGB2BGR))
    if not ok:
        raise HumanModelError(f"{t}: could not encode surface_color.png")
    (t / "surface_color.png").write_bytes(buf.tobytes())
    (t / "corners.json").write_text(json.dumps(truth.corners, indent=2) + "\n")
    (t / "participant.json").write_text(json.dumps(truth.participant, indent=2) + "\n")
    return folder


def load_truth(folder) -> Truth:
    """Read the ``truth/`` folder of a simulated capture folder (or the ``truth`` folder itself)."""
    folder = pathlib.Path(folder)
    t = folder if (folder / "participant.json").is_file() else folder / TRUTH_FOLDER
    if not (t / "participant.json").is_file():
        raise HumanModelError(f"{folder}: no simulator ground truth (expected {TRUTH_FOLDER}/participant.json)")
    try:
        arrays = {n: np.load(t / f"{n}.npy", allow_pickle=False)
                  for n in ("contour", "vertices_camera", "joints")}
        participant = json.loads((t / "participant.json").read_text())
        if (t / "alpha.npy").is_file():
            arrays["alpha"] = np.load(t / "alpha.npy", allow_pickle=False)
        else:
            coded = cv2.imread(str(t / "alpha.png"), cv2.IMREAD_UNCHANGED)
            if coded is None or coded.dtype != np.uint16:
                raise HumanModelError(f"{t}: expected alpha.npy or a 16-bit alpha.png")
            levels = int(participant.get("supersample", 1)) ** 2
            arrays["alpha"] = (np.round(coded / 65535.0 * levels) / levels).astype(np.float32)
        raw = cv2.imread(str(t / "surface_color.png"), cv2.IMREAD_COLOR)
        if raw is None:
            raise HumanModelError(f"{t / 'surface_color.png'}: missing or not an image")
        corners = json.loads((t / "corners.json").read_text())
    except (OSError, ValueError) as err:
        raise HumanModelError(f"{t}: unreadable ground truth ({err})") from None
    return Truth(surface_color=cv2.cvtColor(raw, cv2.COLOR_BGR2RGB), corners=corners, participant=participant,
                 **arrays)


def load_participant(folder) -> tuple[Capture, Truth]:
    """A simulated capture folder and its ground truth."""
    return load_capture(folder), load_truth(folder)
