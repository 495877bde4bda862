"""Filling the atlas texels the camera did not see: pull-push per UV island, then the gutters."""
from __future__ import annotations

import cv2
import numpy as np

from ..errors import HumanModelError
from .layout import UVLayout


def pull_push(colour: np.ndarray, known: np.ndarray, *, zero_outside: bool = False) -> np.ndarray:
    """Fill unknown texels by pull-push: multi-resolution averages of the known ones.

    Pull: the known colours and their coverage are area-averaged level by
    level (halving the size) until every texel of a level has some known
    colour under it. Push: from the coarsest level down, each level keeps its
    own average where its coverage is full and blends toward the upsampled
    coarser estimate where it is partial or empty. The result is smooth, has
    no seams at level boundaries, and costs a few area resizes.

    Parameters
    ----------
    colour : (S, S, C) float32
        Colours at the known texels (other values are ignored).
    known : (S, S) bool
    zero_outside : bool
        ``colour`` is already 0 at unknown texels (skips one full-size pass).

    Returns
    -------
    (S, S, C) float32
        Known texels keep their colour; unknown ones get a blend of the
        nearest known colours (with no known texel at all: zeros).
    """
    col = np.asarray(colour, np.float32)
    if col.ndim == 2:
        col = col[..., None]
    kn = np.asarray(known, bool)
    if kn.shape != col.shape[:2]:
        raise HumanModelError(f"pull_push: known mask {kn.shape} differs from the colours {col.shape[:2]}")
    C = col.shape[2]
    w = kn.astype(np.float32)
    c = col if zero_outside else masked_copy(col, kn, np.zeros_like(col))
    if not kn.any():
        return np.zeros_like(col)
    levels = []
    while min(c.shape[:2]) > 1:
        h2, w2 = max(1, c.shape[0] // 2), max(1, c.shape[1] // 2)
        c = cv2.resize(c, (w2, h2), interpolation=cv2.INTER_AREA).reshape(h2, w2, C)
        w = cv2.resize(w, (w2, h2), interpolation=cv2.INTER_AREA)
        levels.append((c, w))
        if w.min() > 0:
            break
    c, w = levels[-1]
    est = c / np.maximum(w, 1e-12)[..., None]
    for c, w in reversed(levels[:-1]):
        up = cv2.resize(est, (c.shape[1], c.shape[0]), interpolation=cv2.INTER_LINEAR).reshape(c.shape)
        # Coverage w is an area average of 0/1, so within [0, 1]: the level's own mean colour weighted
        # by w is its premultiplied colour c, and the rest (1 - w) comes from the coarser estimate.
        # (OpenCV's per-channel arithmetic: the same float32 products and sums as NumPy's, a few times faster.)
        rest = 1.0 - w
        up = cv2.multiply(up, cv2.merge([rest] * C) if C > 1 else rest[..., None], dst=up).reshape(c.shape)
        est = cv2.add(up, c, dst=up).reshape(c.shape)
    out = cv2.resize(est, (col.shape[1], col.shape[0]), interpolation=cv2.INTER_LINEAR).reshape(col.shape)
    return masked_copy(col, kn, out)


def masked_copy(src: np.ndarray, mask: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """``dst`` with ``src`` copied into it where ``mask`` (``np.copyto(dst, src, where=mask[..., None])``).

    Parameters
    ----------
    src, dst : (H, W, C) float32
        ``dst`` may be a view into a larger image (rows and columns sliced); it is written in place.
    mask : (H, W) bool

    Returns
    -------
    (H, W, C) float32
        ``dst``.
    """
    m = np.ascontiguousarray(mask).view(np.uint8)
    if src.shape[2] > 4:  # beyond what OpenCV's masked copy takes
        np.copyto(dst, src, where=mask[..., None])
        return dst
    written = cv2.copyTo(src, m, dst)
    if written is not dst:  # OpenCV could not write into the view itself
        dst[...] = written.reshape(dst.shape)
    return dst



def fill_islands(layout: UVLayout, rgb: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Fill each UV island's unknown texels and its share of the gutter from that island's known texels.

    Pull-push runs per island inside the bounding box of the island and its
    gutter cell (:attr:`UVLayout.owner`), so the back of the head is filled
    from the head's own colours, not from the shirt beside it in the atlas,
    and a seam's gutter repeats the colours of its own side. An island with
    nothing known (and anything left) is filled by one pull-push over the
    whole atlas from everything filled before.
    """
    out = rgb
    done = known.copy()
    for i, (x, y, w, h) in enumerate(layout.owner_boxes):
        region = layout.owner[y:y + h, x:x + w] == i + 1
        sub_known = known[y:y + h, x:x + w] & region & layout.island[y:y + h, x:x + w]
        todo = region & ~sub_known
        if not sub_known.any() or not todo.any():
            continue
        local = masked_copy(out[y:y + h, x:x + w], sub_known, np.zeros((h, w, out.shape[2]), np.float32))
        filled = pull_push(local, sub_known, zero_outside=True)
        masked_copy(filled, todo, out[y:y + h, x:x + w])
        done[y:y + h, x:x + w] |= todo
    if done.all():
        return out
    return pull_push(out, done, zero_outside=True)

