"""Numpy images <-> Blender images: the ONE place that flips rows.

Core images have row 0 at the top (OpenCV); Blender's pixel buffer starts at
the bottom-left. Everything that moves pixels into or out of Blender goes
through here.
"""
from __future__ import annotations

import bpy
import numpy as np


def to_rgba_float(image: np.ndarray) -> np.ndarray:
    """(H, W), (H, W, 3) or (H, W, 4), uint8/uint16/bool/float in 0..1 -> (H, W, 4) float32, row 0 = top."""
    a = np.asarray(image)
    if a.dtype == bool:
        a = a.astype(np.float32)
    elif a.dtype == np.uint8:
        a = a.astype(np.float32) / 255.0
    elif a.dtype == np.uint16:
        a = a.astype(np.float32) / 65535.0
    else:
        a = a.astype(np.float32)
    if a.ndim == 2:
        a = np.repeat(a[:, :, None], 3, axis=2)
    if a.shape[2] == 3:
        a = np.concatenate([a, np.ones(a.shape[:2] + (1,), np.float32)], axis=2)
    return np.clip(a, 0.0, 1.0)


class BlenderPixels:
    """An image already in Blender's pixel order (bottom row first, RGBA float32, flat).

    Pure numpy: made off the main thread (the Build's worker) so the main
    thread only copies it into an image (:func:`image_from_array` takes one).
    """

    def __init__(self, image: np.ndarray):
        rgba = to_rgba_float(image)
        self.height, self.width = rgba.shape[:2]
        self.flat = np.ascontiguousarray(rgba[::-1]).ravel()  # the row flip


def image_from_array(name: str, image, *, pack: bool = False, non_color: bool = False,
                     replace: bool = True, png: bytes | None = None) -> bpy.types.Image:
    """A Blender image holding ``image`` (row 0 = top, as in the core), or a :class:`BlenderPixels`.

    An existing image called ``name`` of the same size is overwritten in
    place (so an open Image Editor keeps showing it); otherwise it is replaced.
    ``png``: the 8-bit ``image`` already encoded as a PNG (``stage_images.png_bytes``), packed as it is.
    """
    if pack and not replace and _packs_as_png(image):
        return _packed_png_image(name, np.asarray(image), non_color=non_color, png=png)
    pixels = image if isinstance(image, BlenderPixels) else BlenderPixels(image)
    h, w = pixels.height, pixels.width
    img = bpy.data.images.get(name) if replace else None
    if img is not None and tuple(img.size) != (w, h):
        bpy.data.images.remove(img)
        img = None
    if img is None:
        img = bpy.data.images.new(name, width=w, height=h, alpha=True)
    if non_color:
        img.colorspace_settings.name = "Non-Color"
    img.pixels.foreach_set(pixels.flat)
    img.update()
    if pack:
        img.pack()
    return img


def _packs_as_png(image) -> bool:
    """An 8-bit RGB or RGBA core image: packed as the PNG :func:`image_from_array` would get from Blender."""
    return (not isinstance(image, BlenderPixels) and isinstance(image, np.ndarray) and image.dtype == np.uint8
            and image.ndim == 3 and image.shape[2] in (3, 4) and image.shape[0] > 0 and image.shape[1] > 0)


def _packed_png_image(name: str, image: np.ndarray, *, non_color: bool, png: bytes | None = None) -> bpy.types.Image:
    """A new packed image holding the 8-bit ``image`` (row 0 = top), made from a PNG of it (``png`` when given).

    What ``pack()`` of a generated image gives (a packed PNG, source 'FILE', the same 8-bit pixels), without
    the float pixel buffer and Blender's own PNG encoding: OpenCV encodes the PNG several times faster, and
    Blender decodes it only when the pixels are first needed. The glTF exporter takes the packed PNG as it is.
    """
    from ..core.stage_images import png_bytes

    h, w = image.shape[:2]
    data = png_bytes(image) if png is None else png
    img = bpy.data.images.new(name, width=w, height=h, alpha=True)
    img.pack(data=data, data_len=len(data))
    img.source = "FILE"  # as after pack(): the pixels are the packed file's
    if non_color:
        img.colorspace_settings.name = "Non-Color"
    return img


def array_from_image(img: bpy.types.Image) -> np.ndarray:
    """(H, W, 4) float32 pixels of a Blender image, row 0 = top."""
    w, h = img.size
    px = np.empty(w * h * 4, np.float32)
    img.pixels.foreach_get(px)
    return px.reshape(h, w, 4)[::-1].copy()
