"""Projection, retouching (Fig. 6.8) and the bake of the color image into the template's UV layout."""
from __future__ import annotations

import dataclasses
import functools
import time
from typing import Optional

import cv2
import numpy as np
from scipy import ndimage

from ..camera import pixels_to_uv, project_columns_float32, project_points
from ..errors import HumanModelError
from ..mesh import vertex_normals
from ..raster import quads_to_triangles, rasterize
from .fill import fill_islands
from .layout import DEFAULT_SIZE, uv_layout
from .parts import PART_ROOT_BONES, TORSO, part_compatibility


@dataclasses.dataclass(frozen=True)
class TextureParams:
    """Options of the texture stage.

    The dissertation gives no numbers for its texture mapping; these defaults
    are ours, chosen on the simulator (``make bench`` shows their effect).

    Attributes
    ----------
    retouch : bool
        Keep samples inside the person (Fig. 6.8); False gives the plain
        projection of Fig. 6.8 (a).
    margin_px : int
        The person region is eroded by this many pixels to make the core that
        samples are moved into (removes the matte's mixed edge pixels and
        absorbs a pixel or two of matte error).
    person_alpha : float
        Matte value from which a pixel counts as the person.
    depth_tolerance_m : float
        A point is visible when its camera depth exceeds the depth buffer's by
        at most this much plus a slope allowance of ``slope_px`` pixels of
        the surface's depth gradient.
    slope_px : float
    min_cos : float
        Smallest cosine between the surface normal and the direction to the
        camera for a texel to count as observed (grazing views are stretched).
    mirror_fill : bool
        Fill unseen texels with mirrored front colours of the same body part;
        False fills every unseen texel by pull-push.
    no_mirror_parts : tuple of str
        Parts never mirrored (the head's front is a face, its back is hair).
    bake_size : int
        Side of the atlas the bake computes, texels; the result is resized up to
        the asked ``size`` (bilinear for colours, nearest for the masks). 0 (the
        default) = :func:`bake_side`: as many texels as the color image can
        resolve, so a 640×480 capture is baked at 1024² — its person covers some
        60k pixels, which a 1024² atlas already samples about five times — and
        shown at 2048².
    """

    retouch: bool = True
    margin_px: int = 1
    person_alpha: float = 0.5
    depth_tolerance_m: float = 0.02
    slope_px: float = 2.0
    min_cos: float = 0.1
    mirror_fill: bool = True
    no_mirror_parts: tuple = ("head",)
    bake_size: int = 0

    def __post_init__(self):
        if int(self.margin_px) != self.margin_px or self.margin_px < 0:
            raise HumanModelError(f"margin_px must be a non-negative integer, got {self.margin_px!r}")
        if not 0.0 < self.person_alpha < 1.0:
            raise HumanModelError(f"person_alpha must lie in (0, 1), got {self.person_alpha!r}")
        if self.depth_tolerance_m <= 0 or self.slope_px < 0:
            raise HumanModelError("depth_tolerance_m must be positive and slope_px non-negative, got "
                                  f"{self.depth_tolerance_m!r}, {self.slope_px!r}")
        if not -1.0 <= self.min_cos < 1.0:
            raise HumanModelError(f"min_cos must lie in [-1, 1), got {self.min_cos!r}")
        if int(self.bake_size) != self.bake_size or not (self.bake_size == 0 or 8 <= self.bake_size <= 16384):
            raise HumanModelError(f"bake_size must be 0 (automatic) or 8..16384 texels, got {self.bake_size!r}")
        unknown = set(self.no_mirror_parts) - set(PART_ROOT_BONES) - {TORSO}
        if unknown:
            raise HumanModelError(f"no_mirror_parts: unknown parts {sorted(unknown)}; expected some of "
                                  f"{sorted(PART_ROOT_BONES) + [TORSO]}")




@dataclasses.dataclass(frozen=True)
class TextureResult:
    """The texture stage's output for one capture.

    Attributes
    ----------
    camera_uv : (V, 2) float32
        Per-vertex UVs in the color image, ``u = (x + 0.5) / W``,
        ``v = 1 - (y + 0.5) / H`` (Blender's convention, origin bottom-left),
        retouched (moved inside the person) when ``params.retouch``. Hidden
        vertices get their projection too (the color of what covers them);
        ``visible`` says which are seen.
    visible : (V,) bool
        Vertices the color camera sees (depth test against the model's own
        depth buffer).
    atlas : (S, S, 3) uint8
        RGB in the template's UV layout, row 0 = top (v = 1).
    confidence : (S, S) float32
        0..1: ``cos(viewing angle) * alpha`` on observed texels (visibility is
        the binary third factor), 0 on filled texels and in the gutters.
    observed : (S, S) bool
        Texels whose surface point the camera sees inside the person.
    filled : (S, S) bool
        Texels of the layout that were not observed and got an invented
        colour (mirror or pull-push). ``observed | filled`` is the layout;
        texels in neither are gutter (filled for filtering only).
    mirrored : (S, S) bool
        The filled texels whose colour is a mirrored front colour (subset of
        ``filled``); the rest of ``filled`` is pull-push.
    source_pixel : (S, S) int32
        Flat color-image index ``y * W + x`` of the pixel nearest to each
        texel's (retouched) sample position, for observed and mirrored texels;
        -1 elsewhere (pull-push and gutter). For evaluation and debugging.
    baked : BakeMaps
        The per-texel maps at the side the bake computed them at: ``confidence``,
        ``observed``, ``filled``, ``mirrored`` and ``source_pixel`` are made from
        them (nearest texel) when first read.
    params : TextureParams
    timings : dict of str to float
        Seconds: ``layout`` (the UV rasterisation, or only a hash when cached), ``projection``, ``retouching``,
        ``baking``, ``total``.
    """

    camera_uv: np.ndarray
    visible: np.ndarray
    atlas: np.ndarray
    baked: BakeMaps
    params: TextureParams
    timings: dict

    @property
    def size(self) -> int:
        return int(self.atlas.shape[0])

    @functools.cached_property
    def atlas_png(self) -> bytes:
        """The atlas as the bytes of a PNG file (``stage_images.png_bytes``), encoded on first use and kept: the
        batch writes it as ``texture.png`` and packs it into the .blend, Blender's Apply packs it."""
        from ..stage_images import png_bytes

        return png_bytes(self.atlas)

    # The per-texel maps at the atlas' side, made from ``baked`` on first use (nearest texel): the pipeline
    # delivers the atlas, and only evaluation and debugging read these (tens of megabytes at 2048²).
    @functools.cached_property
    def confidence(self) -> np.ndarray:
        return _nearest_up(self.baked.confidence, self.size)

    @functools.cached_property
    def observed(self) -> np.ndarray:
        return _nearest_up(self.baked.observed, self.size)

    @functools.cached_property
    def filled(self) -> np.ndarray:
        return _nearest_up(self.baked.island & ~self.baked.observed, self.size)

    @functools.cached_property
    def mirrored(self) -> np.ndarray:
        return _nearest_up(self.baked.mirrored, self.size)

    @functools.cached_property
    def source_pixel(self) -> np.ndarray:
        return _nearest_up(self.baked.source_pixel, self.size)


@dataclasses.dataclass(frozen=True)
class BakeMaps:
    """The per-texel maps of a bake at the side it was computed at (``texture.bake_side``), row 0 = top.

    :class:`TextureResult`'s ``confidence``, ``observed``, ``filled``, ``mirrored`` and
    ``source_pixel`` are these resized up to the atlas' side by nearest texel.

    Attributes
    ----------
    confidence : (S, S) float32
    observed, mirrored : (S, S) bool
    island : (S, S) bool
        Texels of the UV layout (``observed`` and the filled texels).
    source_pixel : (S, S) int32
    """

    confidence: np.ndarray
    observed: np.ndarray
    mirrored: np.ndarray
    island: np.ndarray
    source_pixel: np.ndarray



# --------------------------------------------------------------------------------------------------
# camera helpers

def _pixel_index(x: np.ndarray, y: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat index ``y * W + x`` of the pixel nearest to each sample (clamped) and whether it lies in the image."""
    inside = (x > -0.5) & (x < width - 0.5) & (y > -0.5) & (y < height - 0.5)
    ix = np.clip(np.rint(x), 0, width - 1).astype(np.int32)
    iy = np.clip(np.rint(y), 0, height - 1).astype(np.int32)
    return iy * np.int32(width) + ix, inside


def _core_maps(alpha: np.ndarray, mask: np.ndarray, params: TextureParams) -> tuple[np.ndarray, np.ndarray]:
    """The core region and, per pixel, the flat index of the nearest core pixel (itself inside the core).

    Returns
    -------
    core : (H, W) bool
    nearest : (H * W,) int32
    """
    person = mask & (alpha >= params.person_alpha)
    core = person
    if params.margin_px > 0:
        k = 2 * int(params.margin_px) + 1
        eroded = cv2.erode(person.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)),
                           borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
        if eroded.any():  # a person thinner than the margin everywhere keeps its own pixels
            core = eroded
    if not core.any():
        raise HumanModelError("texture: the matte has no person pixels (alpha >= "
                              f"{params.person_alpha}); expected a silhouette that covers the person")
    # Indices of the nearest zero of the input: feed "not core" so the zeros are the core pixels.
    ny, nx = ndimage.distance_transform_edt(~core, return_distances=False, return_indices=True)
    return core, (ny.astype(np.int32) * np.int32(core.shape[1]) + nx.astype(np.int32)).ravel()


def _retouch(x, y, pix, inside, core_flat, nearest, width: int):
    """Move samples whose pixel lies outside the core to the nearest core pixel's centre (Fig. 6.8 retouching).

    Returns the new positions, their pixels and which samples moved. Moving
    to the nearest core pixel is walking inward along the contour's normal
    until the matte is fully the person.
    """
    move = ~(inside & core_flat[pix])
    spix = np.where(move, nearest[pix], pix)
    sx = np.where(move, (spix % width).astype(x.dtype), x)
    sy = np.where(move, (spix // width).astype(y.dtype), y)
    return sx, sy, spix, move


def _depth_lookup(zbuf: np.ndarray) -> np.ndarray:
    """The depth buffer with its empty pixels next to the model given the neighbouring (nearest) depth.

    A surface point on the silhouette may round to a pixel whose centre the
    model does not cover; it is compared with the surface beside it.
    """
    z = zbuf.astype(np.float32)
    big = np.float32(1e6)
    z = np.where(np.isfinite(z), z, big)
    grown = cv2.erode(z, np.ones((3, 3), np.uint8))
    return np.where(z < big, z, grown)



# the stage

def bake_side(size: int, color_shape: tuple, params: "TextureParams" = None) -> int:
    """The atlas side the bake computes for an asked ``size`` and a color image of ``color_shape`` ``(H, W, ...)``.

    ``params.bake_size`` when set, else the power of two at least 1.25 times the
    image's longer side (1024 for 640×480 and for a Kinect v2 frame at the
    pipeline's working size, 739×415; 2048 for 1280×960 or 1920×1080), never
    above ``size``.
    """
    if params is not None and params.bake_size:
        return min(int(size), int(params.bake_size))
    longer = max(int(color_shape[0]), int(color_shape[1]))
    return min(int(size), max(8, 1 << int(np.ceil(np.log2(1.25 * longer)))))


#: Texel types :func:`_nearest_up` resizes with OpenCV (several times faster than two ``np.repeat``).
_NEAREST_CV_TYPES = (np.dtype(bool), np.dtype(np.uint8), np.dtype(np.int32), np.dtype(np.float32))


def _nearest_up(image: np.ndarray, size: int) -> np.ndarray:
    """A square map resized up to ``size`` by nearest texel (each output texel takes the one it lies in);
    the map itself when it has that size."""
    if image.shape[0] == size:
        return image
    if size % image.shape[0] == 0:  # the usual case, a power-of-two factor: whole rows and columns repeated
        f = size // image.shape[0]
        if image.dtype in _NEAREST_CV_TYPES:  # OpenCV's nearest resize by a whole factor repeats them the same way
            src = image.view(np.uint8) if image.dtype == bool else image
            out = cv2.resize(src, (size, size), interpolation=cv2.INTER_NEAREST)
            return out.view(bool) if image.dtype == bool else out
        return np.repeat(np.repeat(image, f, axis=0), f, axis=1)
    idx = (np.arange(size) * image.shape[0]) // size
    return image[idx][:, idx]


def bake_texture(vertices_camera: np.ndarray, face_vertex_counts: np.ndarray, face_vertices: np.ndarray,
                 face_uvs: np.ndarray, color: np.ndarray, camera_matrix: np.ndarray, *,
                 distortion=None, alpha: Optional[np.ndarray] = None, mask: Optional[np.ndarray] = None,
                 parts: Optional[np.ndarray] = None, part_names: tuple = (), size: int = DEFAULT_SIZE,
                 params: TextureParams = TextureParams(), cache_dir=None) -> TextureResult:
    """Project, retouch and bake the color image onto a mesh placed in the color camera frame.

    Parameters
    ----------
    vertices_camera : (V, 3) float64
        The model in the color camera frame, metres, OpenCV axes (z forward).
    face_vertex_counts, face_vertices : Blender polygon layout, counter-clockwise from outside.
    face_uvs : (L, 2) float
        The mesh's own UV map per face corner (origin bottom-left).
    color : (H, W, 3) uint8
        The color image, RGB.
    camera_matrix : (3, 3) float64
        Color intrinsics K.
    distortion : (5,) float, optional
        OpenCV ``(k1, k2, p1, p2, k3)``; zeros when omitted.
    alpha : (H, W) float32, optional
        Matte of the person, 0..1. Default: the model's own rendered coverage.
    mask : (H, W) bool, optional
        The person (e.g. the silhouette's largest component); intersected with
        ``alpha >= params.person_alpha``. Default: ``alpha >= params.person_alpha``.
    parts : (V,) int, optional
        Body part per vertex for the mirror fill (:func:`vertex_parts`);
        without it every vertex is one part.
    part_names : tuple of str
        Names of the part indices (for ``params.no_mirror_parts`` and the
        limb-chain neighbours, :data:`PART_NEIGHBOURS`).
    size : int
        Side of the returned atlas, texels (baked at :func:`bake_side` and resized up to it).
    params : TextureParams
    cache_dir : str or pathlib.Path, optional
        Where the UV layout is cached on disk (:func:`.layout.uv_layout`).

    Returns
    -------
    TextureResult
    """
    t_start = time.perf_counter()
    timings = {}
    cam = np.asarray(vertices_camera, np.float64)
    col = np.asarray(color)
    if cam.ndim != 2 or cam.shape[1] != 3 or not np.all(np.isfinite(cam)):
        raise HumanModelError(f"texture: expected finite (V, 3) camera-frame vertices, got {cam.shape}")
    if col.ndim != 3 or col.shape[2] != 3 or col.dtype != np.uint8:
        raise HumanModelError(f"texture: expected an (H, W, 3) uint8 RGB color image, got {col.shape} {col.dtype}")
    H, W = col.shape[:2]
    K = np.asarray(camera_matrix, np.float64)
    dist = np.zeros(5) if distortion is None else np.asarray(distortion, np.float64).ravel()
    if K.shape != (3, 3) or dist.shape != (5,):
        raise HumanModelError(f"texture: expected a (3, 3) camera matrix and 5 distortion terms, got {K.shape}, "
                              f"{dist.shape}")
    if np.any(cam[:, 2] <= 0):
        raise HumanModelError("texture: part of the model lies behind the color camera; expected the person in "
                              "front of the sensor")
    verts = np.asarray(face_vertices, np.int64)
    if len(verts) and (verts.min() < 0 or verts.max() >= len(cam)):
        raise HumanModelError(f"texture: face vertex indices must lie in [0, {len(cam)})")
    n_v = len(cam)
    part_v = np.zeros(n_v, np.int16) if parts is None else np.asarray(parts, np.int16)
    if part_v.shape != (n_v,):
        raise HumanModelError(f"texture: expected one body part per vertex ({n_v},), got {part_v.shape}")

    t0 = time.perf_counter()
    out_size = int(size)
    layout = uv_layout(face_vertex_counts, verts, face_uvs, size=bake_side(out_size, col.shape, params),
                       cache_dir=cache_dir)
    timings["layout"] = time.perf_counter() - t0  # the rasterisation when not cached, else a hash

    # ---- 1. projection: vertex pixels, the model's depth buffer, vertex visibility
    t0 = time.perf_counter()
    tris = quads_to_triangles(face_vertex_counts, verts)
    xy = project_points(cam, K, dist)
    raster = rasterize(xy, cam[:, 2], tris, width=W, height=H)
    zlook = _depth_lookup(raster.depth).ravel()
    normals = vertex_normals(cam, tris)
    vpix, vin = _pixel_index(xy[:, 0], xy[:, 1], W, H)
    view = -cam / np.linalg.norm(cam, axis=1, keepdims=True)
    cos_v = (normals * view).sum(axis=1)
    tol_v = params.depth_tolerance_m + params.slope_px * cam[:, 2] / K[0, 0] / np.maximum(np.abs(cos_v), 0.1)
    visible = vin & (cam[:, 2] <= zlook[vpix] + tol_v) & (cos_v > 0)
    covered = raster.covered
    if alpha is None:
        alpha_m = raster.coverage().astype(np.float32)
    else:
        alpha_m = np.asarray(alpha, np.float32)
        if alpha_m.shape != (H, W):
            raise HumanModelError(f"texture: alpha matte {alpha_m.shape} differs from the color image {(H, W)}")
    person = alpha_m >= params.person_alpha
    if mask is not None:
        m = np.asarray(mask, bool)
        if m.shape != (H, W):
            raise HumanModelError(f"texture: person mask {m.shape} differs from the color image {(H, W)}")
        person &= m
    timings["projection"] = time.perf_counter() - t0

    # ---- 2. retouching: the core and the nearest-core map; per-vertex camera UVs
    t0 = time.perf_counter()
    if params.retouch:
        core, nearest = _core_maps(alpha_m, person, params)
        vx, vy, _, _ = _retouch(xy[:, 0], xy[:, 1], vpix, vin, core.ravel(), nearest, W)
    else:
        core, nearest = person, None
        vx, vy = xy[:, 0], xy[:, 1]
    camera_uv = pixels_to_uv(np.column_stack([vx, vy]), W, H).astype(np.float32)
    timings["retouching"] = time.perf_counter() - t0

    # ---- 3. bake: per texel surface point and normal, visibility, sample, fill
    t0 = time.perf_counter()
    S = layout.size
    if layout.interpolation.shape[1] > n_v:
        raise HumanModelError(f"texture: the UV layout needs {layout.interpolation.shape[1]} vertices, got {n_v}")
    interp = layout.interpolation
    # Per texel point and normal, one contiguous column each (a sparse matrix-vector product per column).
    cols = np.ascontiguousarray(np.column_stack([cam, normals]).astype(np.float32).T)[:, :interp.shape[1]]
    px, py, pz, nx, ny, nz = (interp @ c for c in cols)
    # cos of the viewing angle: the normal against the direction to the camera.
    cos_t = -(nx * px + ny * py + nz * pz) / np.sqrt((nx * nx + ny * ny + nz * nz) * (px * px + py * py + pz * pz))
    tx, ty = project_columns_float32(px, py, pz, K, dist)
    tpix, tin = _pixel_index(tx, ty, W, H)
    tol_t = np.float32(params.depth_tolerance_m) + np.float32(params.slope_px / K[0, 0]) * pz / np.maximum(
        np.abs(cos_t), np.float32(0.1))
    person_flat = person.ravel()
    alpha_flat = alpha_m.ravel()
    a_t = alpha_flat[tpix]  # the matte at the unretouched sample (nearest pixel)
    observed_t = tin & (pz <= zlook[tpix] + tol_t) & (cos_t >= params.min_cos) & person_flat[tpix]
    if params.retouch:
        sx, sy, spix, _ = _retouch(tx, ty, tpix, tin, core.ravel(), nearest, W)
    else:
        sx = np.clip(tx, 0, W - 1)
        sy = np.clip(ty, 0, H - 1)
        spix = tpix
    # Mirror: an unseen texel takes the colour at its own projection when the front surface there is
    # the same body part (or its neighbour along the limb): the part seen from the front through its back.
    if params.mirror_fill:
        part_t = part_v[layout.texel_vertices[:, 0]]
        part_px = _part_image(raster, part_v, tris, covered).ravel()
        compat = part_compatibility(int(part_v.max()) + 1, part_names, params.no_mirror_parts)
        mirror_t = ~observed_t & tin & compat[part_t, np.maximum(part_px[spix], 0)] & (part_px[spix] >= 0)
        mirror_t &= core.ravel()[spix]
    else:
        mirror_t = np.zeros(len(tx), bool)
    known_t = observed_t | mirror_t
    kidx = np.flatnonzero(known_t)
    sampled = _sample_flat(col, sx[kidx], sy[kidx])  # (n, 3) float32, bilinear
    conf_t = np.where(observed_t, np.clip(cos_t, 0, 1) * np.clip(a_t, 0, 1), np.float32(0)).astype(np.float32)

    flat = layout.texel
    kflat = flat[kidx]
    rgb = np.zeros((S * S, 3), np.float32)
    rgb[kflat] = sampled
    known = np.zeros(S * S, bool)
    known[kflat] = True
    if kidx.size:
        atlas = cv2.convertScaleAbs(fill_islands(layout, rgb.reshape(S, S, 3), known.reshape(S, S)))  # rounds to uint8
    else:  # nothing seen at all: a neutral grey an artist can paint over
        atlas = np.full((S, S, 3), 128, np.uint8)

    def scatter(values, fill, dtype):
        out = np.full(S * S, fill, dtype)
        out[flat] = values
        return out.reshape(S, S)

    observed = scatter(observed_t, False, bool)
    mirrored = scatter(mirror_t, False, bool)
    island = layout.island
    confidence = scatter(conf_t, 0.0, np.float32)
    source = scatter(np.where(known_t, spix, -1).astype(np.int32), -1, np.int32)
    if out_size != S:  # baked at what the camera resolves, shown at the asked size (the maps when read)
        atlas = cv2.resize(atlas, (out_size, out_size), interpolation=cv2.INTER_LINEAR)
    timings["baking"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start
    return TextureResult(camera_uv=camera_uv, visible=visible, atlas=atlas,
                         baked=BakeMaps(confidence=confidence, observed=observed, mirrored=mirrored, island=island,
                                        source_pixel=source),
                         params=params, timings=timings)



def _sample_flat(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples of an image at N positions: (N,) or (N, C) float32 (border replicated)."""
    n = len(x)
    cols = 4096
    rows = max(1, -(-n // cols))
    mx = np.zeros(rows * cols, np.float32)
    my = np.zeros(rows * cols, np.float32)
    mx[:n] = np.nan_to_num(x, nan=-1.0)
    my[:n] = np.nan_to_num(y, nan=-1.0)
    src = image.astype(np.float32) if image.dtype != np.float32 else image
    out = cv2.remap(src, mx.reshape(rows, cols), my.reshape(rows, cols), cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REPLICATE)
    out = out.reshape(rows * cols, *image.shape[2:])
    return out[:n]


def _part_image(raster, part_v: np.ndarray, tris: np.ndarray, covered: np.ndarray) -> np.ndarray:
    """Body part of the front surface at every pixel; pixels off the model take the nearest covered pixel's."""
    part_tri = part_v[tris[:, 0]]
    img = np.where(covered, part_tri[np.maximum(raster.triangle, 0)], -1).astype(np.int16)
    if covered.any() and not covered.all():
        _, (ny, nx) = ndimage.distance_transform_edt(~covered, return_indices=True)
        img = img[ny, nx]
    return img

