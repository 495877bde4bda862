"""The pipeline's texture stage: the reshaped model, placed in its capture's color camera, textured from it."""
from __future__ import annotations

from typing import Optional

import cv2
import numpy as np

from ..errors import HumanModelError
from .bake import TextureParams, TextureResult, bake_texture
from .layout import DEFAULT_SIZE
from .parts import template_parts


def make_texture(template, result, capture, *, silhouette=None, size: int = DEFAULT_SIZE,
                 params: TextureParams = TextureParams(), repose: Optional[bool] = None,
                 contour: Optional[np.ndarray] = None, cache_dir=None) -> TextureResult:
    """The pipeline's texture stage: the reshaped model textured from its capture.

    Parameters
    ----------
    template : template.Template
    result : reshaping.ReshapeResult
    capture : capture.Capture
        Needs ``color`` and ``calibration``.
    silhouette : silhouette.Silhouette, optional
        Its ``alpha`` (H, W) float32 matte and ``mask`` (H, W) bool keep the
        samples inside the person; anything with those two attributes works
        (e.g. a simulator's true matte). None: the model's own rendered
        silhouette is the matte, unless ``contour`` is given.
    size : int
        Atlas side, texels.
    params : TextureParams
    repose : bool, optional
        Whether to pose the model to the participant's limb angles before
        projecting; default ``result.reposed`` (posed the way it was matched).
    contour : (K, 2) float64, optional
        Without a silhouette, the region inside this closed outline (color
        pixels ``(x, y)``) is the matte: the pipeline run on a given contour
        (e.g. the true one, or one an artist corrected) then retouches into
        it instead of into the model's own silhouette.
    cache_dir : str or pathlib.Path, optional
        Where the template's UV layout is cached on disk.

    Returns
    -------
    TextureResult
    """
    from ..reshaping import model_camera_vertices

    capture.require("calibration", stage="texture")
    cam = model_camera_vertices(result, template, capture, repose=repose)
    k = capture.calibration.color
    alpha = mask = None
    if silhouette is not None:
        alpha = np.asarray(silhouette.alpha, np.float32)
        mask = np.asarray(silhouette.mask, bool)
    elif contour is not None:
        alpha = contour_matte(contour, capture.color.shape[1], capture.color.shape[0])
    parts, names = template_parts(template)
    return bake_texture(cam, template.face_vertex_counts, template.face_vertices, template.face_uvs,
                        capture.color, k.matrix(), distortion=np.asarray(k.distortion, np.float64), alpha=alpha,
                        mask=mask, parts=parts, part_names=names, size=size, params=params,
                        cache_dir=cache_dir)


def contour_matte(contour: np.ndarray, width: int, height: int) -> np.ndarray:
    """(H, W) float32 matte, 1 inside a closed outline and 0 outside (pixel centres, 1/16 px precision).

    Parameters
    ----------
    contour : (K, 2) float
        ``(x, y)`` pixels, closed (first point not repeated).
    """
    pts = np.asarray(contour, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3 or not np.all(np.isfinite(pts)):
        raise HumanModelError(f"texture: expected a closed (K >= 3, 2) contour, got {pts.shape}")
    img = np.zeros((int(height), int(width)), np.uint8)
    cv2.fillPoly(img, [np.rint(pts * 16).astype(np.int32).reshape(-1, 1, 2)], 1, lineType=cv2.LINE_8, shift=4)
    return img.astype(np.float32)


