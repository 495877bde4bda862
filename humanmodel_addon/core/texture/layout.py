"""The template's UV layout rasterised into an atlas: per texel a triangle and barycentrics (template-only
work, cached in memory and on disk)."""
from __future__ import annotations

import dataclasses
import hashlib
import os
import pathlib
import threading
import time
import zipfile

import cv2
import numpy as np
from scipy import ndimage, sparse

from ..camera import uv_to_pixels
from ..errors import HumanModelError
from ..raster import quads_to_triangles, rasterize

#: Default atlas side, texels.
DEFAULT_SIZE = 2048


@dataclasses.dataclass(frozen=True)
class UVLayout:
    """The template's UV layout rasterised into an ``S x S`` atlas (cached per template and size).

    Attributes
    ----------
    size : int
        ``S``.
    texel : (N,) int64
        Flat indices ``row * S + col`` of the texels inside some UV triangle.
    texel_vertices : (N, 3) int32
        Mesh vertices of each texel's triangle.
    barycentric : (N, 3) float32
        The texel centre's barycentrics in that triangle (affine: UV space is flat).
    triangle : (N,) int32
        Index of the texel's triangle in the fan triangulation of the faces
        (:func:`.raster.quads_to_triangles`, the same order for corners and vertices).
    interpolation : scipy.sparse.csr_matrix, (N, V) float32
        Barycentric weights as a matrix: ``interpolation @ values`` gives any
        per-vertex quantity (V,) at every texel (three entries per row).
    island : (S, S) bool
        Texels inside the layout (``texel`` as a mask).
    island_labels : (S, S) int32
        Connected UV island of every texel (8-connected), 0 outside the layout.
    owner : (S, S) int32
        For every texel the island of the nearest layout texel (the island
        itself inside it): the gutter is split between the islands it borders.
    owner_boxes : (I, 4) int32
        ``(x, y, width, height)`` of the texels ``owner == i + 1`` (island
        ``i + 1`` with its share of the gutter).
    seconds : float
        Time the rasterisation took.
    """

    size: int
    texel: np.ndarray
    texel_vertices: np.ndarray
    barycentric: np.ndarray
    triangle: np.ndarray
    interpolation: object
    island: np.ndarray
    island_labels: np.ndarray
    owner: np.ndarray
    owner_boxes: np.ndarray
    seconds: float


_LAYOUT_CACHE: dict = {}
_LAYOUT_LOCK = threading.Lock()
#: Layouts kept in memory (one 2048² layout is about 75 MB).
_LAYOUT_CACHE_SIZE = 2


def _layout_key(face_vertex_counts, face_vertices, face_uvs, size: int) -> str:
    h = hashlib.sha1()
    for a in (np.asarray(face_vertex_counts, np.int64), np.asarray(face_vertices, np.int64),
              np.asarray(face_uvs, np.float32)):
        h.update(np.ascontiguousarray(a).tobytes())
        h.update(str(a.shape).encode())
    h.update(str(int(size)).encode())
    return h.hexdigest()


#: Version of the on-disk layout file; a change makes old files ignored (and rewritten).
_LAYOUT_FILE_FORMAT = 1


def _layout_path(cache_dir, key: str) -> pathlib.Path:
    return pathlib.Path(cache_dir) / f"uv-layout-{key[:20]}.npz"


def _save_layout(path: pathlib.Path, layout: UVLayout) -> None:
    """Write a layout uncompressed (it loads in a fraction of the rasterisation's time), atomically."""
    label_type = np.uint16 if layout.island_labels.max(initial=0) < 2 ** 16 else np.int32
    arrays = {"format": np.int64(_LAYOUT_FILE_FORMAT), "size": np.int64(layout.size),
              "n_vertices": np.int64(layout.interpolation.shape[1]),
              "texel": layout.texel.astype(np.int32), "texel_vertices": layout.texel_vertices,
              "barycentric": layout.barycentric, "triangle": layout.triangle,
              "island_labels": layout.island_labels.astype(label_type), "owner": layout.owner.astype(label_type),
              "owner_boxes": layout.owner_boxes}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    try:
        with open(tmp, "xb") as f:  # exclusive: never follows or reuses a planted file
            np.savez(f, **arrays)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _load_layout(path: pathlib.Path, size: int):
    """The cached layout at ``path``, or None when it is missing, of another format or unreadable."""
    if not path.is_file():
        return None
    t0 = time.perf_counter()
    try:
        with np.load(path, allow_pickle=False) as data:
            a = {name: data[name] for name in data.files}
    except (OSError, ValueError, zipfile.BadZipFile):
        return None
    if int(a.get("format", -1)) != _LAYOUT_FILE_FORMAT or int(a.get("size", -1)) != size:
        return None
    texel = a["texel"].astype(np.int64)
    tv, bary = a["texel_vertices"], a["barycentric"]
    small = 3 * len(texel) < np.iinfo(np.int32).max   # the index type scipy would choose for it anyway
    indptr = np.arange(0, 3 * len(texel) + 1, 3, dtype=np.int32 if small else np.int64)
    interp = sparse.csr_matrix((bary.ravel(), tv.ravel(), indptr), shape=(len(texel), int(a["n_vertices"])))
    labels = a["island_labels"].astype(np.int32)
    return UVLayout(size=size, texel=texel, texel_vertices=tv, barycentric=bary, triangle=a["triangle"],
                    interpolation=interp, island=labels > 0, island_labels=labels,
                    owner=a["owner"].astype(np.int32), owner_boxes=a["owner_boxes"],
                    seconds=time.perf_counter() - t0)


def uv_layout(face_vertex_counts: np.ndarray, face_vertices: np.ndarray, face_uvs: np.ndarray, *,
              size: int = DEFAULT_SIZE, cache: bool = True, cache_dir=None) -> UVLayout:
    """Rasterise a UV layout into an ``S x S`` atlas: per texel a triangle and barycentrics.

    Parameters
    ----------
    face_vertex_counts : (F,) int
    face_vertices : (L,) int
        Blender's polygon layout (see :mod:`.template`).
    face_uvs : (L, 2) float
        UV per face corner, Blender convention (origin bottom-left).
    size : int
        Atlas side ``S`` in texels.
    cache : bool
        Keep the result in memory, keyed by a hash of the arrays and the size
        (the layout depends on the template only; rasterising it takes
        seconds at 2048², see ``make bench``).
    cache_dir : str or pathlib.Path, optional
        Also keep it on disk there (``uv-layout-<hash>.npz``, uncompressed), so a
        new process loads it instead of rasterising it again. A missing,
        unreadable or outdated file is rebuilt.

    Returns
    -------
    UVLayout
    """
    size = int(size)
    if not 8 <= size <= 16384:
        raise HumanModelError(f"texture size must be 8..16384 texels, got {size}")
    counts = np.asarray(face_vertex_counts, np.int64)
    verts = np.asarray(face_vertices, np.int64)
    uvs = np.asarray(face_uvs, np.float64)
    if uvs.shape != (len(verts), 2):
        raise HumanModelError(f"face_uvs: expected one UV per face corner, ({len(verts)}, 2), got {uvs.shape}")
    if not np.all(np.isfinite(uvs)):
        raise HumanModelError("face_uvs: UVs must be finite")
    key = _layout_key(counts, verts, uvs, size) if cache or cache_dir is not None else None  # hashed once
    if cache:
        with _LAYOUT_LOCK:
            hit = _LAYOUT_CACHE.get(key)
        if hit is not None:
            return hit
    if cache_dir is not None:
        loaded = _load_layout(_layout_path(cache_dir, key), size)
        if loaded is not None and loaded.interpolation.shape[1] == (int(verts.max()) + 1 if len(verts) else 0):
            if cache:
                _remember(key, loaded)
            return loaded
    t0 = time.perf_counter()
    corners = quads_to_triangles(counts, np.arange(len(verts)))  # corner triangles, same fan as the vertices'
    xy = uv_to_pixels(uvs, size, size)  # texel centres on integers
    r = rasterize(xy, np.ones(len(xy)), corners, width=size, height=size, perspective=False)
    flat_tri = r.triangle.ravel()
    texel = np.flatnonzero(flat_tri >= 0)
    tri = flat_tri[texel].astype(np.int32)
    tv = verts[corners[tri]].astype(np.int32)
    bary = r.barycentric.reshape(-1, 3)[texel].astype(np.float32)
    n_vertices = int(verts.max()) + 1 if len(verts) else 0
    interp = sparse.csr_matrix((bary.ravel(), tv.ravel(), np.arange(0, 3 * len(texel) + 1, 3)),
                               shape=(len(texel), n_vertices))
    island = r.triangle >= 0
    n_islands, labels = cv2.connectedComponents(island.astype(np.uint8), connectivity=8)
    labels = labels.astype(np.int32)
    if island.any():
        ny, nx = ndimage.distance_transform_edt(~island, return_distances=False, return_indices=True)
        owner = labels[ny, nx]
    else:
        owner = labels
    boxes = np.zeros((max(n_islands - 1, 0), 4), np.int32)
    for i in range(1, n_islands):  # one bounding box per island (a handful), not per texel
        rows = np.flatnonzero((owner == i).any(axis=1))
        cols = np.flatnonzero((owner == i).any(axis=0))
        boxes[i - 1] = (cols[0], rows[0], cols[-1] - cols[0] + 1, rows[-1] - rows[0] + 1)
    layout = UVLayout(size=size, texel=texel, texel_vertices=tv, barycentric=bary, triangle=tri,
                      interpolation=interp, island=island, island_labels=labels, owner=owner, owner_boxes=boxes,
                      seconds=time.perf_counter() - t0)
    if cache_dir is not None:
        try:
            _save_layout(_layout_path(cache_dir, key), layout)
        except OSError:
            pass  # a cache that cannot be written costs time next run, never the result
    if cache:
        _remember(key, layout)
    return layout


def _remember(key: str, layout: UVLayout) -> None:
    with _LAYOUT_LOCK:
        while len(_LAYOUT_CACHE) >= _LAYOUT_CACHE_SIZE:
            _LAYOUT_CACHE.pop(next(iter(_LAYOUT_CACHE)))
        _LAYOUT_CACHE[key] = layout

