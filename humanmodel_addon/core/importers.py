"""Importers for real RGB-D recordings: TUM RGB-D, libfreenect fakenect, Kinect SDK v1/v2 and Azure Kinect frames.

Every importer returns ``(capture, warnings)``: a :class:`~.capture.Capture`
and a list of messages about what the recording lacks (no skeleton, no body
mask, a large gap between the color and depth timestamps). A recording
without skeleton or body mask imports; the stages that need them say so
through :meth:`Capture.require`.

Formats (technical notes §6)
----------------------------
- **TUM RGB-D**: ``rgb.txt`` and ``depth.txt`` index lines ``timestamp filename``
  (``#`` starts a comment); 8-bit RGB PNGs and 16-bit depth PNGs with
  depth[m] = value / 5000, 0 = missing, already registered to the color
  image. Color and depth are paired as TUM's ``associate.py`` does.
- **fakenect** (libfreenect's ``record``): ``INDEX.txt`` lists files named
  ``TYPE-CURTIME-TIMESTAMP.ext`` with TYPE ``d`` (depth ``.pgm``), ``r`` (rgb
  ``.ppm``) or ``a`` (accelerometer ``.dump``). The depth ``.pgm`` holds raw
  11-bit disparity in little-endian byte order (against the PGM spec, so it is
  parsed here, not by an image library).
- **Kinect SDK 1.x packed depth+player**: ``uint16`` per pixel
  ``depth_mm << 3 | player_index``, player 0 = nobody, 1..6 = a tracked person.
- **Kinect v2 / Azure Kinect**: depth ``uint16`` millimetres and a separate
  body index frame, 255 = nobody.

Every capture is stored un-mirrored (see "the mirroring rule" below); a
capture without its own calibration gets its device's nominal one from
:mod:`.calibrations`. Files are checked before they are decoded (image sizes
from PNG/JPEG headers), and every OS error is a :class:`HumanModelError`
naming the file.
"""
from __future__ import annotations

import dataclasses
import heapq
import pathlib
import re
import struct
from typing import Optional, Union

import cv2
import numpy as np

from . import user_files
from .calibrations import KINECT_V1_BURRUS, KINECT_V1_TUM, nominal_calibration
from .camera import project_points
from .capture import (MAX_IMAGE_SIDE, Calibration, Capture, Face, Intrinsics, Joints,
                      joints_from_kinect_skeleton_space, validate_capture)
from .capture_folder import PNG_SIGNATURE
from .errors import HumanModelError

#: ``KINECT_V1_BURRUS`` (from :mod:`.calibrations`) is the default for fakenect recordings, whose depth is
#: not registered to color.

#: TUM RGB-D color cameras (Kinect v1), 640x480, depth registered to them: ``calibrations.KINECT_V1_TUM``.
TUM_CAMERAS = KINECT_V1_TUM

#: TUM depth PNG units per metre: depth[m] = value / 5000.
TUM_DEPTH_SCALE = 5000.0

#: Largest color/depth timestamp gap TUM's associate.py accepts by default (seconds).
TUM_MAX_DIFFERENCE = 0.02

#: Raw 11-bit disparity → metres, z = 1 / (a·d + b) (Burrus/Fisher fit, technical notes §5.2).
DISPARITY_A, DISPARITY_B = -0.0030711016, 3.3309495161
#: Raw disparity value meaning "no data" (``FREENECT_DEPTH_RAW_NO_VALUE``).
DISPARITY_NO_DATA = 2047
#: Depths outside this range (metres) from the disparity fit are treated as no data.
DISPARITY_RANGE_M = (0.3, 10.0)

#: Longest fakenect file name accepted (characters; libfreenect's names are about 40).
FAKENECT_MAX_NAME = 128

#: Color/depth capture-time gap above which a fakenect pairing is reported (seconds; 3 frames at 30 Hz).
FAKENECT_MAX_GAP = 0.1

#: Bits of the Kinect SDK 1.x packed depth below the depth: the player index.
PLAYER_INDEX_BITS = 3


# --------------------------------------------------------------------------------------------------
# shared helpers


def _finish(capture: Capture, warnings: list[str]) -> tuple[Capture, list[str]]:
    # The capture's own warnings (no skeleton, no body mask) follow the importer's.
    return capture, warnings + validate_capture(capture, require=())


def _pick(items: list, frame: int, what: str):
    if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)):
        raise HumanModelError(f"frame must be an integer index, got {frame!r}")
    if not -len(items) <= frame < len(items):
        raise HumanModelError(f"frame {frame} is out of range: the recording has {len(items)} {what} "
                              f"(valid indices {-len(items)}..{len(items) - 1})")
    return items[frame]


#: The largest recording file read whole (an image or an index), bytes: an uncompressed 16-bit RGB image of
#: the largest accepted side, plus room for a container's other chunks. A larger file is refused unread.
MAX_FILE_BYTES = MAX_IMAGE_SIDE * MAX_IMAGE_SIDE * 6 + (16 << 20)


def _read_bytes(path: pathlib.Path, what: str) -> bytes:
    """The file's bytes; a missing, unreadable or oversized file is a domain error (``user_files``)."""
    if not user_files.is_file(path, f"the {what}"):
        raise HumanModelError(f"{path}: missing; expected the {what}")
    return user_files.read_bytes(path, max_bytes=MAX_FILE_BYTES, expected=f"the {what}")


def image_header_size(head: bytes) -> Optional[tuple[int, int]]:
    """``(width, height)`` from a PNG or JPEG file's first bytes, or None for another format.

    Read before decoding, so a file declaring an absurd size is refused without
    allocating it. PNG: the IHDR chunk right after the signature (big-endian
    width, height). JPEG: the first start-of-frame marker (SOF0..SOF15 but DHT,
    JPG and DAC), height then width.
    """
    if head.startswith(PNG_SIGNATURE) and len(head) >= 24 and head[12:16] == b"IHDR":
        return struct.unpack(">II", head[16:24])
    if head.startswith(b"\xff\xd8"):
        pos = 2
        while pos + 9 <= len(head):
            if head[pos] != 0xFF:
                return None
            marker = head[pos + 1]
            if marker == 0xFF:
                pos += 1
                continue
            length = struct.unpack(">H", head[pos + 2:pos + 4])[0]
            if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
                height, width = struct.unpack(">HH", head[pos + 5:pos + 9])
                return width, height
            pos += 2 + length
    return None


def _read_image_file(path: pathlib.Path, *, what: str, dtype, channels: int) -> np.ndarray:
    """Read an image with OpenCV, unchanged (16-bit stays 16-bit); color comes back RGB.

    The size a PNG or JPEG declares in its header is checked before anything is decoded.
    """
    data = _read_bytes(path, what)
    size = image_header_size(data[:65536])
    if size is not None and not (0 < size[0] <= MAX_IMAGE_SIDE and 0 < size[1] <= MAX_IMAGE_SIDE):
        raise HumanModelError(f"{path}: declares {size[0]}x{size[1]} pixels; expected the {what} with sides of "
                              f"1..{MAX_IMAGE_SIDE} pixels")
    try:
        image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error as err:
        raise HumanModelError(f"{path}: cannot be decoded ({str(err).strip().splitlines()[-1][:200]}); "
                              f"expected the {what}") from None
    if image is None:
        raise HumanModelError(f"{path}: corrupt or not an image; expected the {what}")
    got_channels = image.shape[2] if image.ndim == 3 else 1
    if image.dtype != dtype or got_channels != channels:
        raise HumanModelError(f"{path}: is {got_channels}-channel {image.dtype}; expected the {what} as "
                              f"{channels}-channel {np.dtype(dtype).name}")
    if max(image.shape[:2]) > MAX_IMAGE_SIDE:
        raise HumanModelError(f"{path}: {image.shape[1]}x{image.shape[0]} exceeds {MAX_IMAGE_SIDE} pixels a side")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB) if channels == 3 else image


# --------------------------------------------------------------------------------------------------
# TUM RGB-D


def read_tum_index(path) -> list[tuple[float, str]]:
    """Parse a TUM index file (``rgb.txt`` or ``depth.txt``).

    Returns
    -------
    list of (float, str)
        ``(timestamp seconds, file name relative to the sequence folder)`` per
        line, in file order; comments and blank lines skipped.
    """
    path = pathlib.Path(path)
    text = _read_bytes(path, "TUM index of 'timestamp filename' lines").decode("utf-8", errors="replace")
    entries = []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.replace(",", " ").split()
        try:
            stamp = float(parts[0])
            if len(parts) != 2 or not np.isfinite(stamp):
                raise ValueError
        except ValueError:
            raise HumanModelError(f"{path}: line {number} is {line!r}; expected 'timestamp filename'") from None
        entries.append((stamp, parts[1]))
    if not entries:
        raise HumanModelError(f"{path}: lists no frames")
    return entries


def associate_timestamps(first, second, *, offset: float = 0.0,
                         max_difference: float = TUM_MAX_DIFFERENCE) -> list[tuple[int, int]]:
    """Pair two timestamp lists the way TUM's ``associate.py`` does.

    Every pair with ``|a − (b + offset)| < max_difference`` is a candidate;
    candidates are accepted greedily from the smallest difference, each stamp
    used at most once.

    Parameters
    ----------
    first, second : sequence of float
        Seconds.
    offset : float
        Added to ``second`` before comparing (seconds).
    max_difference : float
        Seconds.

    Returns
    -------
    list of (int, int)
        Index pairs into ``first`` and ``second``, sorted by the first stamp.
    """
    a = np.asarray(first, dtype=np.float64)
    b = np.asarray(second, dtype=np.float64) + offset
    # Greedy smallest-difference matching in O(n log n): among the stamps still unpaired, the closest
    # first/second pair is always adjacent in their merged time order (any stamp between the two ends
    # pairs with one of them at no greater difference). So keep the merged order as a linked list and a
    # heap of adjacent first/second pairs; pairing two stamps removes them and makes their outer
    # neighbours adjacent. Equal differences go by (i, j), as the all-candidates sort of associate.py.
    n = len(a) + len(b)
    values = np.concatenate([a, b])
    own_index = np.concatenate([np.arange(len(a)), np.arange(len(b))])
    is_second = np.concatenate([np.zeros(len(a), bool), np.ones(len(b), bool)])
    merged = np.lexsort((is_second, own_index, values))  # equal stamps interleave first/second by index
    prev_node = np.arange(-1, n - 1)
    next_node = np.arange(1, n + 1)
    alive = np.ones(n, bool)
    node_of = merged  # node k of the list is element merged[k]
    heap: list = []

    def push(k: int, m: int) -> None:
        if k < 0 or m >= n:
            return
        x, y = int(node_of[k]), int(node_of[m])
        if is_second[x] == is_second[y]:
            return
        i, j = (x, y - len(a)) if not is_second[x] else (y, x - len(a))
        diff = abs(a[i] - b[j])
        if diff < max_difference:
            heapq.heappush(heap, (diff, i, j, k, m))

    for k in range(n - 1):
        push(k, k + 1)
    pairs = []
    while heap:
        _, i, j, k, m = heapq.heappop(heap)
        if not (alive[k] and alive[m] and next_node[k] == m):
            continue  # stale: one end is paired, or the two are no longer neighbours
        pairs.append((i, j))
        alive[k] = alive[m] = False
        left, right = prev_node[k], next_node[m]
        if left >= 0:
            next_node[left] = right
        if right < n:
            prev_node[right] = left
        push(int(left), int(right))
    pairs.sort(key=lambda p: (a[p[0]], p[0]))
    return pairs


def import_tum(folder, *, frame: int = -1, camera: Union[str, Intrinsics] = "auto", offset: float = 0.0,
               max_difference: float = TUM_MAX_DIFFERENCE) -> tuple[Capture, list[str]]:
    """Import one frame of a TUM RGB-D sequence folder.

    Parameters
    ----------
    folder : str or path-like
        Holds ``rgb.txt``, ``depth.txt`` and the files they list.
    frame : int
        Index into the associated color/depth pairs (in time order); the last
        pair by default.
    camera : {"auto", "fr1", "fr2", "fr3"} or Intrinsics
        Color intrinsics (depth is registered to color). ``"auto"`` reads
        ``freiburg1/2/3`` from the folder name (as in
        ``rgbd_dataset_freiburg2_xyz``) and falls back to fr1 with a warning.
        Named cameras are 640x480; pass an :class:`Intrinsics` for other sizes.
    offset, max_difference : float
        Seconds, as ``associate.py``'s ``--offset`` and ``--max_difference``.

    Returns
    -------
    capture : Capture
        ``device="kinect-v1"``, ``source="TUM RGB-D"``, no body mask or
        skeleton, identity depth→color calibration, depth in millimetres
        (value / 5).
    warnings : list of str
    """
    folder = pathlib.Path(folder)
    if not folder.is_dir():
        raise HumanModelError(f"{folder}: not a folder; expected a TUM RGB-D sequence with rgb.txt and depth.txt")
    warnings: list[str] = []
    if isinstance(camera, Intrinsics):
        intrinsics = camera
    elif camera == "auto":
        found = re.search(r"freiburg([123])", str(folder.resolve()))
        key = f"fr{found.group(1)}" if found else "fr1"
        if not found:
            warnings.append("TUM camera not recognisable from the folder name (no 'freiburg1/2/3'); used fr1's "
                            "intrinsics: pass camera= to choose")
        intrinsics = TUM_CAMERAS[key]
    elif camera in TUM_CAMERAS:
        intrinsics = TUM_CAMERAS[camera]
    else:
        raise HumanModelError(f"camera must be 'auto', one of {sorted(TUM_CAMERAS)} or an Intrinsics, got {camera!r}")

    rgb = read_tum_index(folder / "rgb.txt")
    depth_index = read_tum_index(folder / "depth.txt")
    pairs = associate_timestamps([t for t, _ in rgb], [t for t, _ in depth_index], offset=offset,
                                 max_difference=max_difference)
    if not pairs:
        raise HumanModelError(f"{folder}: no color and depth frames within {max_difference} s of each other")
    i, j = _pick(pairs, frame, "associated color/depth pairs")
    color = _read_image_file(folder / rgb[i][1], what="TUM color image (8-bit RGB PNG)", dtype=np.uint8,
                             channels=3)
    raw = _read_image_file(folder / depth_index[j][1], what="TUM depth image (16-bit PNG, metres x 5000)",
                           dtype=np.uint16, channels=1)
    if raw.shape != color.shape[:2]:
        raise HumanModelError(f"{folder / depth_index[j][1]}: color/depth size mismatch: depth is "
                              f"{raw.shape[1]}x{raw.shape[0]}, color {color.shape[1]}x{color.shape[0]}; TUM depth "
                              "is registered to color and must have its size")
    if (intrinsics.width, intrinsics.height) != (color.shape[1], color.shape[0]):
        raise HumanModelError(f"{folder / rgb[i][1]}: is {color.shape[1]}x{color.shape[0]} but the camera "
                              f"intrinsics are for {intrinsics.width}x{intrinsics.height}; pass camera=Intrinsics(...)")
    # depth[mm] = value / 5000 * 1000; the largest 16-bit value, 65535, gives 13107 mm.
    depth_mm = np.rint(raw.astype(np.float64) * (1000.0 / TUM_DEPTH_SCALE)).astype(np.uint16)
    capture = Capture(color=color, depth=depth_mm, calibration=Calibration.registered(intrinsics),
                      timestamps={"color": rgb[i][0], "depth": depth_index[j][0]}, device="kinect-v1",
                      source="TUM RGB-D")
    return _finish(capture, warnings)


# --------------------------------------------------------------------------------------------------
# libfreenect fakenect


_FAKENECT_NAME = re.compile(r"^([adr])-([0-9]+(?:\.[0-9]*)?)-([0-9]+)\.(pgm|ppm|dump)$")
_FAKENECT_EXT = {"d": "pgm", "r": "ppm", "a": "dump"}


def read_fakenect_index(folder) -> list[tuple[str, float, int, str]]:
    """Parse a fakenect ``INDEX.txt``.

    Returns
    -------
    list of (kind, curtime, timestamp, filename)
        ``kind`` is ``"d"``, ``"r"`` or ``"a"``; ``curtime`` the host time in
        seconds; ``timestamp`` the device's uint32 counter; in file order.
    """
    path = pathlib.Path(folder) / "INDEX.txt"
    text = _read_bytes(path, "fakenect recording's index of d-/r-/a- files").decode("ascii", errors="replace")
    entries = []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line:
            continue
        match = _FAKENECT_NAME.match(line)
        if not match or _FAKENECT_EXT[match.group(1)] != match.group(4):
            raise HumanModelError(f"{path}: line {number} is {line[:80]!r}; expected 'd-<curtime>-<timestamp>.pgm', "
                                  "'r-...ppm' or 'a-...dump'")
        curtime, stamp = match.group(2), match.group(3)
        # fakenect writes curtime as %f seconds and the timestamp as a uint32 counter
        if len(line) > FAKENECT_MAX_NAME or len(stamp) > 10 or int(stamp) >= 2 ** 32 \
                or not np.isfinite(float(curtime)) or len(curtime) > 32:
            raise HumanModelError(f"{path}: line {number} names {line[:80]!r}{'...' if len(line) > 80 else ''}; "
                                  "expected a capture time of at most 32 characters and a 32-bit timestamp, "
                                  f"in a file name of at most {FAKENECT_MAX_NAME} characters")
        entries.append((match.group(1), float(curtime), int(stamp), line))
    if not entries:
        raise HumanModelError(f"{path}: lists no frames")
    return entries


def _read_pnm(path: pathlib.Path, magic: bytes, channels: int, what: str) -> np.ndarray:
    """Read a binary PGM/PPM; 16-bit samples are little-endian, as fakenect writes them."""
    data = _read_bytes(path, what)
    # Header: magic, width, height, maxval separated by whitespace (comments allowed), then one whitespace byte.
    fields, pos = [], 0
    while len(fields) < 4:
        while pos < len(data) and data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            while pos < len(data) and data[pos:pos + 1] not in (b"\n", b"\r"):
                pos += 1
            continue
        start = pos
        while pos < len(data) and not data[pos:pos + 1].isspace() and pos - start < 16:
            pos += 1
        if pos == start:
            break
        fields.append(data[start:pos])
    if len(fields) < 4 or fields[0] != magic or not all(f.isdigit() for f in fields[1:]) \
            or pos >= len(data) or not data[pos:pos + 1].isspace():
        raise HumanModelError(f"{path}: corrupt header; expected '{magic.decode()} <width> <height> <maxval>' "
                              f"for the {what}")
    width, height, maxval = (int(f) for f in fields[1:])
    if not (0 < width <= MAX_IMAGE_SIDE and 0 < height <= MAX_IMAGE_SIDE):
        raise HumanModelError(f"{path}: {width}x{height} pixels; expected sides of 1..{MAX_IMAGE_SIDE}")
    if not 0 < maxval < 65536:
        raise HumanModelError(f"{path}: maxval {maxval}; expected 1..65535")
    dtype = np.dtype("<u2") if maxval > 255 else np.dtype(np.uint8)
    body = data[pos + 1:]
    expected = width * height * channels * dtype.itemsize
    if len(body) != expected:
        raise HumanModelError(f"{path}: {len(body)} bytes of pixel data; expected {expected} "
                              f"({width}x{height}x{channels}, {dtype.itemsize} byte(s) each) — truncated or corrupt")
    image = np.frombuffer(body, dtype=dtype).reshape((height, width, channels) if channels > 1 else (height, width))
    return image.astype(dtype.newbyteorder("="), copy=True)


def disparity_to_mm(raw: np.ndarray) -> np.ndarray:
    """Kinect v1 raw 11-bit disparity → depth in millimetres.

    ``z[m] = 1 / (−0.0030711016·d + 3.3309495161)`` (technical notes §5.2);
    ``d = 2047`` (no data) and values giving ``z`` outside 0.3–10 m map to 0.

    Parameters
    ----------
    raw : (h, w) uint16
        Raw disparity, 0..2047.

    Returns
    -------
    (h, w) uint16
        Millimetres, 0 = no data.
    """
    d = np.asarray(raw).astype(np.float64)
    denominator = DISPARITY_A * d + DISPARITY_B
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(denominator > 0, 1.0 / denominator, 0.0)
    valid = (np.asarray(raw) != DISPARITY_NO_DATA) & (z >= DISPARITY_RANGE_M[0]) & (z <= DISPARITY_RANGE_M[1])
    return np.where(valid, np.rint(z * 1000.0), 0).astype(np.uint16)


def import_fakenect(folder, *, frame: int = -1, depth_format: str = "disparity11",
                    calibration: Optional[Calibration] = KINECT_V1_BURRUS) -> tuple[Capture, list[str]]:
    """Import one frame of a libfreenect fakenect recording.

    Parameters
    ----------
    folder : str or path-like
        Holds ``INDEX.txt`` and the ``d-*.pgm`` / ``r-*.ppm`` files.
    frame : int
        Index into the depth frames in capture-time order; the last by
        default. Each depth frame is paired with the color frame nearest in
        capture time (``CURTIME``).
    depth_format : {"disparity11", "mm"}
        ``"disparity11"``: raw 11-bit disparity (libfreenect's default,
        converted by :func:`disparity_to_mm`); ``"mm"``: already millimetres
        (``FREENECT_DEPTH_MM`` / ``DEPTH_REGISTERED``).
    calibration : Calibration or None
        The Burrus Kinect v1 calibration by default; None for none (color and
        depth must then have the same size).

    Returns
    -------
    capture : Capture
        ``device="kinect-v1"``, ``source="fakenect"``, no body mask or skeleton.
    warnings : list of str
    """
    if depth_format not in ("disparity11", "mm"):
        raise HumanModelError(f"depth_format must be 'disparity11' or 'mm', got {depth_format!r}")
    folder = pathlib.Path(folder)
    entries = read_fakenect_index(folder)
    depths = sorted((e for e in entries if e[0] == "d"), key=lambda e: e[1])
    colors = sorted((e for e in entries if e[0] == "r"), key=lambda e: e[1])
    if not depths:
        raise HumanModelError(f"{folder / 'INDEX.txt'}: lists no depth frame (d-*.pgm)")
    if not colors:
        raise HumanModelError(f"{folder / 'INDEX.txt'}: lists no color frame (r-*.ppm)")
    _, t_depth, _, depth_name = _pick(depths, frame, "depth frames")
    color_times = np.array([e[1] for e in colors])
    _, t_color, _, color_name = colors[int(np.argmin(np.abs(color_times - t_depth)))]
    warnings: list[str] = []
    if abs(t_color - t_depth) > FAKENECT_MAX_GAP:
        warnings.append(f"fakenect: the nearest color frame is {abs(t_color - t_depth):.3f} s from the depth frame")

    raw = _read_pnm(folder / depth_name, b"P5", 1, "fakenect depth (P5, 16-bit little-endian)")
    if raw.dtype != np.uint16:
        raise HumanModelError(f"{folder / depth_name}: 8-bit samples; expected 16-bit depth (maxval 65535)")
    color = _read_pnm(folder / color_name, b"P6", 3, "fakenect color (P6, RGB24)")
    if color.dtype != np.uint8:
        raise HumanModelError(f"{folder / color_name}: 16-bit samples; expected 8-bit RGB (maxval 255)")
    if depth_format == "disparity11":
        if raw.max() > DISPARITY_NO_DATA:
            raise HumanModelError(f"{folder / depth_name}: values up to {int(raw.max())}; raw 11-bit disparity is "
                                  f"at most {DISPARITY_NO_DATA} (pass depth_format='mm' for millimetre recordings)")
        depth = disparity_to_mm(raw)
    else:
        depth = raw
    capture = Capture(color=color, depth=depth, calibration=calibration,
                      timestamps={"color": t_color, "depth": t_depth}, device="kinect-v1", source="fakenect")
    return _finish(capture, warnings)


# --------------------------------------------------------------------------------------------------
# Kinect SDK packed depth + player index


def body_mask_from_player_index(player_index, *, player: Optional[int] = None) -> tuple[Optional[np.ndarray],
                                                                                     list[str]]:
    """Body mask of one player from a Kinect player-index image.

    Parameters
    ----------
    player_index : (h, w) integer array
        0 = nobody, 1..7 = a player (the SDK uses 1..6).
    player : int, optional
        The player to keep; by default the one with the most pixels.

    Returns
    -------
    mask : (h, w) bool or None
        None when no pixel belongs to any player (and ``player`` is None).
    warnings : list of str
    """
    index = np.asarray(player_index)
    if index.ndim != 2 or index.dtype.kind not in "iu":
        raise HumanModelError(f"player index: expected an (h, w) integer array, got {index.shape} {index.dtype}")
    if index.size and (index.min() < 0 or index.max() > 7):
        raise HumanModelError(f"player index: values {int(index.min())}..{int(index.max())}; expected 0..7")
    counts = np.bincount(index.ravel().astype(np.intp), minlength=8)
    present = [p for p in range(1, 8) if counts[p]]
    if player is None:
        if not present:
            return None, ["no player in the player index: the recording has no body mask"]
        chosen = max(present, key=lambda p: (counts[p], -p))
        warnings = []
        if len(present) > 1:
            listed = ", ".join(f"player {p} ({counts[p]} px)" for p in present)
            warnings.append(f"several players in the depth image: {listed}; kept player {chosen} (most pixels)")
        return index == chosen, warnings
    if isinstance(player, bool) or not isinstance(player, (int, np.integer)) or not 1 <= player <= 7:
        raise HumanModelError(f"player must be an integer 1..7, got {player!r}")
    if not counts[player]:
        raise HumanModelError(f"player {player} has no pixel in the depth image; present: "
                              f"{', '.join(map(str, present)) or 'none'}")
    return index == player, []


_COLOR_ORDERS = {"rgb": (3, None), "bgr": (3, cv2.COLOR_BGR2RGB), "bgra": (4, cv2.COLOR_BGRA2RGB),
                 "rgba": (4, cv2.COLOR_RGBA2RGB)}

#: Largest depth the Kinect SDK 1.x packing ``depth_mm << 3 | player`` holds (13 bits, millimetres).
SDK_MAX_PACKED_DEPTH_MM = (1 << (16 - PLAYER_INDEX_BITS)) - 1


def pack_depth_player(depth_mm, player_index) -> np.ndarray:
    """Pack depth and player index the Kinect SDK 1.x way, ``depth_mm << 3 | player``.

    Parameters
    ----------
    depth_mm : (h, w) integer array
        Millimetres, 0..8191 (``SDK_MAX_PACKED_DEPTH_MM``).
    player_index : (h, w) integer array
        0 = nobody, 1..7.

    Returns
    -------
    (h, w) uint16

    Raises
    ------
    HumanModelError
        A depth the 13 bits cannot hold (it would wrap to a wrong distance) or a player outside 0..7.
    """
    depth = np.asarray(depth_mm)
    index = np.asarray(player_index)
    if depth.shape != index.shape or depth.ndim != 2 or depth.dtype.kind not in "iu" or index.dtype.kind not in "iu":
        raise HumanModelError(f"SDK packing: expected depth and player index as (h, w) integer arrays of one shape, "
                              f"got {depth.shape} {depth.dtype} and {index.shape} {index.dtype}")
    if depth.size and (depth.min() < 0 or depth.max() > SDK_MAX_PACKED_DEPTH_MM):
        far = int((depth > SDK_MAX_PACKED_DEPTH_MM).sum())
        raise HumanModelError(f"SDK packing: {far} depth pixels beyond {SDK_MAX_PACKED_DEPTH_MM} mm (up to "
                              f"{int(depth.max())} mm) do not fit the SDK's 13-bit depth; clear them to 0 (no data) "
                              "first")
    if index.size and (index.min() < 0 or index.max() > 7):
        raise HumanModelError(f"SDK packing: player index values {int(index.min())}..{int(index.max())}; "
                              "expected 0..7")
    return ((depth.astype(np.uint16) << PLAYER_INDEX_BITS) | index.astype(np.uint16)).astype(np.uint16)


# --------------------------------------------------------------------------------------------------
# the mirroring rule
#
# Captures are stored UN-MIRRORED: a camera facing the person sees their left on the image's right, and
# joints are in the right-handed OpenCV depth camera frame (x right, y down, z forward), as every stage
# assumes (pose angles, the contour's walk down the person's left first, the template's left on +X).
# The Microsoft Kinect SDKs (v1 and v2) and libfreenect2 deliver mirrored frames; libfreenect (v1) and the
# Azure Kinect SDK do not. The importers for mirrored sources take everything as the source delivers it
# (images, player/body index, the SDK's depth-to-color map, joints against the delivered images, a
# calibration of the delivered images) and flip it all back with mirror_capture.


def mirror_intrinsics(k: Intrinsics) -> Intrinsics:
    """The intrinsics of the left-right flipped image: ``cx -> width - 1 - cx``, tangential ``p2 -> -p2``."""
    k1, k2, p1, p2, k3 = k.distortion
    return Intrinsics(fx=k.fx, fy=k.fy, cx=k.width - 1 - k.cx, cy=k.cy, width=k.width, height=k.height,
                      distortion=(k1, k2, p1, -p2 if p2 else 0.0, k3))


_MIRROR_X = np.diag([-1.0, 1.0, 1.0])


def mirror_calibration(calibration: Calibration) -> Calibration:
    """The calibration of left-right flipped color and depth images (both cameras' x axes negated)."""
    return Calibration(color=mirror_intrinsics(calibration.color), depth=mirror_intrinsics(calibration.depth),
                       rotation=_MIRROR_X @ calibration.rotation @ _MIRROR_X,
                       translation=_MIRROR_X @ calibration.translation)


def mirror_capture(capture: Capture) -> Capture:
    """The capture flipped left-right: images, body mask, depth-to-color map, calibration, joints and face.

    Flipping twice gives the capture back exactly. Joints and face position
    get ``x -> -x``; the face's yaw and roll change sign.
    """
    mapping = capture.depth_to_color
    if mapping is not None:
        mapping = np.ascontiguousarray(mapping[:, ::-1])
        mapping[..., 0] = np.float32(capture.color.shape[1] - 1) - mapping[..., 0]
    joints = capture.joints
    if joints is not None:
        joints = Joints(positions=joints.positions * [-1.0, 1.0, 1.0], states=joints.states.copy())
    face = capture.face
    if face is not None:
        face = Face(position=face.position * [-1.0, 1.0, 1.0], scale=face.scale,
                    rotation=face.rotation * [1.0, -1.0, -1.0])
    flip = lambda image: None if image is None else np.ascontiguousarray(image[:, ::-1])  # noqa: E731
    return dataclasses.replace(
        capture, color=flip(capture.color), depth=flip(capture.depth), body_index=flip(capture.body_index),
        depth_to_color=mapping, joints=joints, face=face,
        calibration=None if capture.calibration is None else mirror_calibration(capture.calibration))


#: Fraction of the tracked joints that must land on the body mask for a skeleton to count as placed.
_SKELETON_ON_MASK = 0.6


def skeleton_side_problem(capture: Capture) -> Optional[str]:
    """A message when the skeleton lands on the body mask only once mirrored, else None.

    Projects the tracked joints with the depth intrinsics and counts those
    inside the (slightly grown) body mask, for the joints as given and for
    their mirror image (``x -> -x``). A skeleton built for the other mirroring
    (e.g. ``joints_from_kinect_skeleton_space`` with the wrong
    ``image_mirrored``) lands beside the person and is caught here; a
    person standing at the image centre is symmetric enough to pass either way,
    and then nothing can tell.
    """
    joints, mask, cal = capture.joints, capture.body_index, capture.calibration
    if joints is None or mask is None or cal is None or not mask.any():
        return None
    used = (joints.states != 0) & np.all(np.isfinite(joints.positions), axis=1) & (joints.positions[:, 2] > 0)
    if used.sum() < 5:
        return None
    grown = cv2.dilate(mask.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    h, w = mask.shape
    k = cal.depth

    def hits(p):
        u, v = np.rint(project_points(p, k.matrix())).astype(int).T
        inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        return int(grown[v[inside], u[inside]].sum())

    p = joints.positions[used]
    n, as_given, mirrored = int(used.sum()), hits(p), hits(p * [-1.0, 1.0, 1.0])
    if as_given < _SKELETON_ON_MASK * n <= mirrored:
        return (f"the skeleton is mirrored relative to the images: {mirrored} of {n} joints land on the person only "
                f"when flipped left-right ({as_given} as given); build the joints for the images as the "
                "sensor delivered them (joints_from_kinect_skeleton_space(..., image_mirrored=True) for Kinect SDK "
                "frames) and let the importer un-mirror both")
    return None


def _rgb_from(color, color_order: str) -> np.ndarray:
    if isinstance(color, (str, pathlib.Path)):
        return _read_image_file(pathlib.Path(color), what="color image (8-bit, 3 channels)", dtype=np.uint8,
                                channels=3)
    if color_order not in _COLOR_ORDERS:
        raise HumanModelError(f"color_order must be one of {sorted(_COLOR_ORDERS)}, got {color_order!r}")
    channels, code = _COLOR_ORDERS[color_order]
    rgb = np.asarray(color)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != channels:
        raise HumanModelError(f"color: expected (H, W, {channels}) uint8 for color_order={color_order!r}, got "
                              f"{rgb.shape} {rgb.dtype}")
    return np.ascontiguousarray(rgb) if code is None else cv2.cvtColor(np.ascontiguousarray(rgb), code)


def _load_npy(value, what: str):
    if not isinstance(value, (str, pathlib.Path)):
        return value
    path = pathlib.Path(value)
    if not user_files.is_file(path, f"the .npy array of {what}"):
        raise HumanModelError(f"{path}: missing; expected a .npy array of {what}")
    try:
        return np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as err:
        raise HumanModelError(f"{path}: not a readable .npy array ({err}); expected {what}") from None


def _sdk_capture(*, rgb, depth, mask, warnings, calibration, depth_to_color, joints, skeleton, joint_set, face,
                 timestamps, device, driver, source, mirrored) -> tuple[Capture, list[str]]:
    """Assemble a capture from what a Kinect-style SDK delivered: un-mirror it, add the nominal calibration."""
    if skeleton is not None:
        if joints is not None:
            raise HumanModelError("pass either skeleton= (the SDK's skeleton-space positions and states) or "
                                  "joints=, not both")
        positions, states = skeleton
        joints = joints_from_kinect_skeleton_space(positions, states, joint_set=joint_set, image_mirrored=mirrored)
    nominal = isinstance(calibration, str) and calibration == "auto"
    if nominal:
        calibration = None
        if depth_to_color is None:
            size_d, size_c = depth.shape[::-1], rgb.shape[1::-1]
            try:
                calibration = nominal_calibration(device, driver, size_d, size_c)  # for the un-mirrored images
            except HumanModelError as err:
                warnings.append(f"{source}: no calibration given and {err}")
            else:
                warnings.append(f"{source}: no calibration given; used the {device} {driver} nominal one for depth "
                                f"{size_d[0]}x{size_d[1]} with color {size_c[0]}x{size_c[1]}")
                if mirrored:
                    calibration = mirror_calibration(calibration)  # flipped back with the images below
    elif calibration is not None and not isinstance(calibration, Calibration):
        raise HumanModelError(f"calibration must be a Calibration, 'auto' or None, got {calibration!r}")
    capture = Capture(color=rgb, depth=depth, body_index=mask, joints=joints, calibration=calibration,
                      depth_to_color=depth_to_color, face=face, timestamps=dict(timestamps or {}), device=device,
                      source=source)
    if mirrored:
        capture = mirror_capture(capture)
    problem = skeleton_side_problem(capture)
    if problem is not None:
        raise HumanModelError(f"{source}: {problem}")
    return _finish(capture, warnings)


def import_kinect_sdk_packed(depth_player, color, *, player: Optional[int] = None, color_order: str = "rgb",
                             calibration: Union[Calibration, str, None] = "auto",
                             depth_to_color: Optional[np.ndarray] = None, joints: Optional[Joints] = None,
                             skeleton: Optional[tuple] = None, face: Optional[Face] = None,
                             timestamps: Optional[dict] = None, device: str = "kinect-v1",
                             mirrored: bool = True) -> tuple[Capture, list[str]]:
    """Build a capture from a Kinect SDK 1.x packed depth+player frame.

    Everything is passed as the SDK delivers it; the capture is stored
    un-mirrored (see "the mirroring rule" above).

    Parameters
    ----------
    depth_player : (h, w) uint16 or int16 array, or path to a ``.npy`` file
        ``depth_mm << 3 | player`` per pixel (int16, as C# ``short[]`` holds
        it, is reinterpreted as uint16). ``.npy`` files load with
        ``allow_pickle=False``.
    color : (H, W, 3 or 4) uint8 array, or path to an image file
        The color frame; an image file is read with OpenCV (BGR) and
        converted to RGB, ignoring ``color_order``.
    player : int, optional
        Player index to keep as the body mask (1..7); by default the one with
        the most pixels. Without any player the capture has no body mask.
    color_order : {"rgb", "bgr", "bgra", "rgba"}
        Channel order of a ``color`` array (the SDK delivers BGRX: "bgra").
    calibration : Calibration, "auto" or None
        The calibration of the images as delivered; ``"auto"`` (default) takes
        the SDK's nominal one for the image sizes from
        :mod:`.calibrations` (640x480 depth with 640x480 or 1280x960 color),
        with a warning; None for none.
    depth_to_color : (h, w, 2) float32, optional
        The SDK's per-pixel map (``NuiImageGetColorPixelCoordinatesFromDepthPixel``),
        color ``(x, y)`` per depth pixel, NaN unmapped; used instead of a calibration.
    skeleton : (positions (20, 3), states (20,)), optional
        The SDK's skeleton-space joints (metres, +Y up) and tracking states.
    joints : Joints, optional
        Instead of ``skeleton``: joints against the delivered images
        (``joints_from_kinect_skeleton_space(..., image_mirrored=True)``).
    face : Face, optional
        Against the delivered images.
    timestamps : dict, optional
    device : str
    mirrored : bool
        The frames are mirrored, as the SDK delivers them (default); False for
        frames already flipped back.

    Returns
    -------
    capture : Capture
        Un-mirrored, ``source="Kinect SDK"``.
    warnings : list of str

    Raises
    ------
    HumanModelError
        Bad arrays or files, or a skeleton that lands on the person only once mirrored.
    """
    packed = np.asarray(_load_npy(depth_player, "packed depth+player values, (h, w) uint16"))
    if packed.dtype == np.int16:
        packed = packed.view(np.uint16)
    if packed.ndim != 2 or packed.dtype != np.uint16:
        raise HumanModelError(f"packed depth+player: expected an (h, w) uint16 array, got {packed.shape} "
                              f"{packed.dtype}")
    rgb = _rgb_from(color, color_order)
    depth = (packed >> PLAYER_INDEX_BITS).astype(np.uint16)
    mask, warnings = body_mask_from_player_index(packed & ((1 << PLAYER_INDEX_BITS) - 1), player=player)
    return _sdk_capture(rgb=rgb, depth=depth, mask=mask, warnings=warnings, calibration=calibration,
                        depth_to_color=depth_to_color, joints=joints, skeleton=skeleton, joint_set="kinect_v1",
                        face=face, timestamps=timestamps, device=device, driver="sdk", source="Kinect SDK",
                        mirrored=mirrored)


#: Kinect v2 / Azure body index value meaning "no body" (``BodyIndexFrame``, ``K4ABT_BODY_INDEX_MAP_BACKGROUND``).
BODY_INDEX_BACKGROUND = 255


def _body_mask_from_body_index(body_index, *, body: Optional[int], shape, what: str) -> tuple[Optional[np.ndarray],
                                                                                           list[str]]:
    """Body mask from a Kinect v2 / Azure body index frame (255 = nobody, else a body's index)."""
    index = np.asarray(_load_npy(body_index, f"{what} (h, w) uint8"))
    if index.shape != tuple(shape) or index.dtype.kind not in "iu":
        raise HumanModelError(f"{what}: expected an integer array of the depth image's shape {tuple(shape)}, got "
                              f"{index.shape} {index.dtype}")
    present, counts = np.unique(index[index != BODY_INDEX_BACKGROUND], return_counts=True)
    if body is None:
        if not len(present):
            return None, [f"no body in the {what}: the recording has no body mask"]
        chosen = int(present[np.argmax(counts)])
        warnings = []
        if len(present) > 1:
            listed = ", ".join(f"body {int(b)} ({int(c)} px)" for b, c in zip(present, counts))
            warnings.append(f"several bodies in the {what}: {listed}; kept body {chosen} (most pixels)")
        return index == chosen, warnings
    if int(body) not in present.tolist():
        raise HumanModelError(f"body {body} has no pixel in the {what}; present: "
                              f"{', '.join(str(int(b)) for b in present) or 'none'}")
    return index == int(body), []


def import_kinect_v2_sdk(depth, body_index, color, *, body: Optional[int] = None, color_order: str = "bgra",
                         calibration: Union[Calibration, str, None] = "auto",
                         depth_to_color: Optional[np.ndarray] = None, joints: Optional[Joints] = None,
                         skeleton: Optional[tuple] = None, timestamps: Optional[dict] = None,
                         mirrored: bool = True, driver: str = "sdk") -> tuple[Capture, list[str]]:
    """Build a capture from Kinect v2 frames (the Microsoft SDK 2.0 or libfreenect2), stored un-mirrored.

    Parameters
    ----------
    depth : (h, w) uint16 array or ``.npy`` path
        Millimetres, 0 = none (512x424 from the sensor; 1920x1080 when
        registered to color, with ``driver="sdk-registered"``).
    body_index : (h, w) uint8 array or ``.npy`` path
        ``BodyIndexFrame``: 255 = nobody, 0..5 = a body.
    color : (H, W, 3 or 4) uint8 array or image path
        1920x1080; the SDK delivers BGRA (``color_order="bgra"``).
    body : int, optional
        The body to keep; by default the one with the most pixels.
    calibration : Calibration, "auto" or None
        As for :func:`import_kinect_sdk_packed`; "auto" takes the Kinect v2 nominal one.
    depth_to_color, joints : optional
        As delivered (mirrored).
    skeleton : (positions (25, 3), states (25,)), optional
        The SDK's camera-space joints (metres, +Y up) and tracking states.
    mirrored : bool
        The SDK and libfreenect2 deliver mirrored frames (default).
    driver : {"sdk", "libfreenect2", "sdk-registered", "libfreenect2-registered"}
        Which nominal calibration "auto" picks.

    Returns
    -------
    capture : Capture
        ``device="kinect-v2"``, ``source="Kinect v2 SDK"``, un-mirrored.
    warnings : list of str
    """
    depth_mm = np.asarray(_load_npy(depth, "depth in millimetres, (h, w) uint16"))
    if depth_mm.ndim != 2 or depth_mm.dtype != np.uint16:
        raise HumanModelError(f"Kinect v2 depth: expected an (h, w) uint16 array of millimetres, got "
                              f"{depth_mm.shape} {depth_mm.dtype}")
    mask, warnings = _body_mask_from_body_index(body_index, body=body, shape=depth_mm.shape,
                                                what="Kinect v2 body index frame")
    return _sdk_capture(rgb=_rgb_from(color, color_order), depth=depth_mm, mask=mask, warnings=warnings,
                        calibration=calibration, depth_to_color=depth_to_color, joints=joints, skeleton=skeleton,
                        joint_set="kinect_v2", face=None, timestamps=timestamps, device="kinect-v2", driver=driver,
                        source="Kinect v2 SDK", mirrored=mirrored)


def import_azure(depth, color, calibration: Calibration, *, body_index=None, body: Optional[int] = None,
                 joints: Optional[Joints] = None, color_order: str = "bgra",
                 timestamps: Optional[dict] = None) -> tuple[Capture, list[str]]:
    """Build a capture from Azure Kinect frames (Sensor SDK + Body Tracking SDK), which are not mirrored.

    Parameters
    ----------
    depth : (h, w) uint16 array or ``.npy`` path
        Millimetres (``K4A_IMAGE_FORMAT_DEPTH16``), as captured or transformed to color.
    color : (H, W, 3 or 4) uint8 array or image path
        BGRA as the SDK delivers it by default.
    calibration : Calibration
        The unit's factory calibration (``k4a_device_get_calibration``, or
        the recording's); Azure Kinects have no nominal one.
    body_index : (h, w) uint8 array or ``.npy`` path, optional
        ``k4abt_frame_get_body_index_map``: 255 = background.
    body : int, optional
        The body index to keep; by default the one with the most pixels.
    joints : Joints, optional
        From :func:`~.capture.joints_from_azure` (already the depth camera's OpenCV frame).

    Returns
    -------
    capture : Capture
        ``device="azure-kinect"``, ``source="Azure Kinect SDK"``.
    warnings : list of str
    """
    if not isinstance(calibration, Calibration):
        nominal_calibration("azure-kinect", "sdk", (0, 0), (0, 0))  # raises: says where the calibration comes from
    depth_mm = np.asarray(_load_npy(depth, "depth in millimetres, (h, w) uint16"))
    if depth_mm.ndim != 2 or depth_mm.dtype != np.uint16:
        raise HumanModelError(f"Azure depth: expected an (h, w) uint16 array of millimetres, got {depth_mm.shape} "
                              f"{depth_mm.dtype}")
    mask, warnings = (None, ["no body index map: the recording has no body mask"]) if body_index is None else \
        _body_mask_from_body_index(body_index, body=body, shape=depth_mm.shape, what="Azure body index map")
    return _sdk_capture(rgb=_rgb_from(color, color_order), depth=depth_mm, mask=mask, warnings=warnings,
                        calibration=calibration, depth_to_color=None, joints=joints, skeleton=None,
                        joint_set="azure", face=None, timestamps=timestamps, device="azure-kinect", driver="sdk",
                        source="Azure Kinect SDK", mirrored=False)
