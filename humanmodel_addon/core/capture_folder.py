"""The capture folder: a :class:`.capture.Capture` on disk, written and read back (dissertation §6.2).

One folder per capture (``README.md``, *The capture folder*)::

    capture.json         schema version, sizes, joints, calibration, face, device, timestamps
    color.png            8-bit, 3 channels, RGB as any viewer shows it
    depth.png            16-bit, 1 channel, millimetres, 0 = no data
    body_index.png       8-bit, 1 channel, 255 = person, 0 = not (only if the capture has one)
    depth_to_color.npy   (h, w, 2) float32 (x, y) color pixels per depth pixel, NaN = unmapped (optional)

:func:`save_capture` writes all or nothing (into a temporary sibling folder,
read back and compared, then renamed into place); :func:`load_capture` checks
every file before decoding it (``capture.json`` against
:data:`CAPTURE_JSON_SCHEMA`, PNG headers against the sizes it declares) and
validates the result (:func:`.capture.validate_capture`). Every failure is a
:class:`HumanModelError` naming the file and what was expected.
"""
from __future__ import annotations

import json
import os
import pathlib
import re
import shutil
import struct
import uuid
from typing import Optional

import cv2
import numpy as np

from . import user_files
from .capture import (MAX_IMAGE_SIDE, MIN_IMAGE_SIDE, STATE_NAMES, Calibration, Capture, Face, Intrinsics, Joints,
                      validate_capture)
from .errors import HumanModelError
from .npz import NPY_READ_ERRORS
from .skeleton import JOINT_NAMES

#: ``capture.json`` schema version written by this module; older files load, newer ones are refused.
SCHEMA_VERSION = 1

#: Value of ``capture.json``'s ``format`` key.
FORMAT_NAME = "humanmodel-capture"

JSON_FILE = "capture.json"
COLOR_FILE = "color.png"
DEPTH_FILE = "depth.png"
BODY_INDEX_FILE = "body_index.png"
DEPTH_TO_COLOR_FILE = "depth_to_color.npy"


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


def calibration_to_json(cal: Calibration) -> dict:
    """A calibration as ``capture.json`` stores it (also the simulator's ``participant.json``)."""
    return {"color": _intrinsics_to_json(cal.color), "depth": _intrinsics_to_json(cal.depth),
            "rotation": cal.rotation.tolist(), "translation": cal.translation.tolist()}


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
        "calibration": None if cal is None else calibration_to_json(cal),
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


def calibration_from_json(d: dict) -> Calibration:
    """The calibration :func:`calibration_to_json` wrote (the schema is checked by the caller)."""
    return Calibration(color=_intrinsics_from_json(d["color"]), depth=_intrinsics_from_json(d["depth"]),
                       rotation=np.array(d["rotation"], dtype=np.float64),
                       translation=np.array(d["translation"], dtype=np.float64))


def _joints_from_json(d: Optional[dict]) -> Optional[Joints]:
    if d is None:
        return None
    positions = np.array([d[n]["position"] if d[n]["position"] is not None else [np.nan] * 3 for n in JOINT_NAMES],
                         dtype=np.float64)
    states = np.array([STATE_NAMES.index(d[n]["state"]) for n in JOINT_NAMES], dtype=np.int8)
    return Joints(positions=positions, states=states)


# --------------------------------------------------------------------------------------------------
# images on disk

#: The eight bytes every PNG file starts with.
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: A complete PNG ends with its IEND chunk (length, "IEND", CRC: 12 bytes); writers may add a little after it.
PNG_TAIL_BYTES = 256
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
    if len(data) < 33 or data[:8] != PNG_SIGNATURE or data[12:16] != b"IHDR":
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
    if b"IEND" not in data[-PNG_TAIL_BYTES:]:  # a file cut short: said here, before libpng prints its own error
        raise HumanModelError(f"{path}: corrupt PNG (cut short: the file ends before the image's end marker, "
                              f"{len(data)} bytes); expected a complete {label} PNG")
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
            calibration=None if cal is None else calibration_from_json(cal),
            depth_to_color=depth_to_color,
            face=None if face is None else Face(position=np.array(face["position"], dtype=np.float64),
                                                scale=face["scale"],
                                                rotation=np.array(face["rotation"], dtype=np.float64)),
            timestamps=doc["timestamps"], device=doc["device"], source=doc["source"])
        validate_capture(capture, require=())
    except HumanModelError as err:
        raise HumanModelError(f"{folder}: {err}") from None
    return capture
