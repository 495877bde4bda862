"""Stage preview images (trimap, alpha, contour with its segments and corners, matches), drawn with cv2.

Pure numpy/cv2 in the core's image convention (row 0 = top, RGB uint8): the
operators turn them into Blender images through ``blender.image_io`` (the one
row flip), and the batch report writes them as PNG files.
"""
from __future__ import annotations

import cv2
import numpy as np

#: Preview key -> Blender image name.
PREVIEW_NAMES = {"trimap": "HumanModel Trimap", "alpha": "HumanModel Alpha",
                 "contour": "HumanModel Contour", "matches": "HumanModel Matches"}

#: One RGB colour per contour path (8 paths, ``segmentation.PATH_NAMES`` order).
PATH_COLOURS = ((230, 25, 75), (60, 180, 75), (255, 225, 25), (0, 130, 200),
                (245, 130, 48), (145, 30, 180), (70, 240, 240), (240, 50, 230))


def png_bytes(image: np.ndarray) -> bytes:
    """An RGB or RGBA uint8 image (row 0 = top) as the bytes of a PNG file (OpenCV's default compression).

    Raises
    ------
    HumanModelError
        The image could not be encoded.
    """
    from .errors import HumanModelError

    a = np.ascontiguousarray(image)
    code = cv2.COLOR_RGBA2BGRA if a.ndim == 3 and a.shape[2] == 4 else cv2.COLOR_RGB2BGR
    ok, buf = cv2.imencode(".png", cv2.cvtColor(a, code))
    if not ok:
        raise HumanModelError("could not encode a PNG image")
    return buf.tobytes()


def _dim(color: np.ndarray) -> np.ndarray:
    return (np.asarray(color, np.float32) * 0.45).astype(np.uint8)


def _pts(xy: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(xy, np.float64) * 4).astype(np.int32).reshape(-1, 1, 2)  # 2 fractional bits


def contour_overlay(color: np.ndarray, contour: np.ndarray, segmentation=None) -> np.ndarray:
    """The color image (dimmed) with the contour, its eight paths in colour and the corners as circles.

    Parameters
    ----------
    color : (H, W, 3) uint8 RGB
    contour : (K, 2) float64 (x, y) pixels, origin top-left, y down
    segmentation : core.segmentation.Segmentation, optional
    """
    out = np.ascontiguousarray(_dim(color))
    if contour is not None and len(contour):
        cv2.polylines(out, [_pts(contour)], True, (255, 255, 255), 1, cv2.LINE_AA, shift=2)
    if segmentation is not None:
        for k, path in enumerate(segmentation.paths):
            pts = segmentation.points[path]
            if len(pts) > 1:
                cv2.polylines(out, [_pts(pts)], False, PATH_COLOURS[k % 8], 2, cv2.LINE_AA, shift=2)
        for name, i in segmentation.corners.items():
            x, y = segmentation.points[i]
            cv2.circle(out, (int(round(x * 4)), int(round(y * 4))), 6 * 4, (255, 255, 255), 2, cv2.LINE_AA, shift=2)
            cv2.putText(out, name.replace("_", " "), (int(x) + 8, int(y) - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                        (255, 255, 255), 1, cv2.LINE_AA)
    return out


def matches_overlay(color: np.ndarray, reshape) -> np.ndarray:
    """Projected edge anchors (dots) joined to their contour targets (lines), per path colour."""
    out = np.ascontiguousarray(_dim(color))
    for k, (a, t) in enumerate(zip(reshape.anchor_xy, reshape.target_xy)):
        c = PATH_COLOURS[k % 8]
        for p, q in zip(np.asarray(a), np.asarray(t)):
            if np.all(np.isfinite(p)) and np.all(np.isfinite(q)):
                cv2.line(out, tuple(int(v) for v in np.round(p * 4)), tuple(int(v) for v in np.round(q * 4)),
                         c, 1, cv2.LINE_AA, shift=2)
                cv2.circle(out, tuple(int(v) for v in np.round(p * 4)), 4, (255, 255, 255), -1, cv2.LINE_AA, shift=2)
    return out


def stage_images(result, capture) -> dict:
    """Every preview available for a pipeline result: key (``PREVIEW_NAMES``) -> (H, W, 3) uint8 RGB."""
    out = {}
    sil = result.silhouette
    if sil is not None:
        out["trimap"] = np.repeat(np.asarray(sil.trimap, np.uint8)[:, :, None], 3, axis=2)
        out["alpha"] = np.repeat((np.clip(sil.alpha, 0, 1) * 255 + 0.5).astype(np.uint8)[:, :, None], 3, axis=2)
    # the overlays are drawn on the capture as the stages saw it (at its working resolution, see work_budget)
    capture = getattr(result, "capture", None) or capture
    if capture is not None and capture.color is not None:
        out["contour"] = contour_overlay(capture.color, result.contour, result.reshape.segmentation)
        out["matches"] = matches_overlay(capture.color, result.reshape)
    return out
