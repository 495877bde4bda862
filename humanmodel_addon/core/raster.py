"""Vectorised triangle rasterisation with a z-buffer, barycentrics and coverage.

The one rasteriser of the project: the simulator renders the person with it,
and later stages reuse it to render the template (anchors, texture, the
model-contour evaluation of §6.3.2).

Conventions
-----------
- Pixel coordinates are OpenCV's ``(x, y)``: origin at the top-left, x right,
  y down, and pixel ``(x, y)`` has its *centre* at ``(x, y)``; it covers
  ``[x - 0.5, x + 0.5) x [y - 0.5, y + 0.5)``.
- With ``supersample = s`` every pixel holds ``s x s`` samples at
  ``x - 0.5 + (i + 0.5) / s`` (and likewise in y); the buffers of the
  :class:`Raster` are at sample resolution ``(s H, s W)``.
- A sample is inside a triangle when all three edge functions are positive;
  a sample exactly on an edge belongs to only one of the two triangles sharing
  that edge (a fixed tie rule on the edge direction), so a closed mesh covers
  every sample once and coverage counts add up.
- Both windings are drawn (no back-face culling); the z-buffer keeps the
  nearest fragment. Depth is interpolated perspective-correctly (``1 / z`` is
  linear in screen space) unless ``perspective=False``; barycentrics are the
  perspective-correct ones in the same way.

Algorithm
---------
Triangles are bucketed by the size of their sample-grid bounding box (powers of
two). Each bucket is processed in batches: every triangle of the batch tests all
samples of its ``k x k`` box at once with broadcasting. The fragments of all
buckets are then resolved with one sort by (sample, depth). No Python loop runs
per pixel or per triangle.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .errors import HumanModelError

#: Largest number of (triangle, sample) tests held in memory at once.
_BATCH_TESTS = 1 << 21


@dataclasses.dataclass(frozen=True)
class Raster:
    """The result of :func:`rasterize`, at sample resolution.

    Attributes
    ----------
    depth : (sH, sW) float64
        Nearest depth per sample, ``inf`` where no triangle covers it.
    triangle : (sH, sW) int32
        Index of the nearest triangle, -1 where empty.
    barycentric : (sH, sW, 3) float32
        Barycentric coordinates of the sample in its triangle (weights of the
        triangle's three corners, summing to 1); 0 where empty.
    triangles : (T, 3) int64
        The triangles that were drawn (for :meth:`interpolate`).
    supersample : int
        Samples per pixel side, ``s``.
    width, height : int
        Output image size in pixels (``W``, ``H``).
    """

    depth: np.ndarray
    triangle: np.ndarray
    barycentric: np.ndarray
    triangles: np.ndarray
    supersample: int
    width: int
    height: int

    @property
    def covered(self) -> np.ndarray:
        """(sH, sW) bool: samples covered by some triangle."""
        return self.triangle >= 0

    def coverage(self) -> np.ndarray:
        """Fraction of each pixel's samples covered: (H, W) float64 in [0, 1] (an alpha matte)."""
        return self.downsample(self.covered.astype(np.float64))

    def downsample(self, values: np.ndarray) -> np.ndarray:
        """Box-filter sample-resolution values to pixels.

        Parameters
        ----------
        values : (sH, sW, ...) array

        Returns
        -------
        (H, W, ...) float64
            Mean over each pixel's ``s x s`` samples.
        """
        s = self.supersample
        v = np.asarray(values, np.float64)
        if v.shape[:2] != self.depth.shape:
            raise HumanModelError(f"downsample: expected values of shape {self.depth.shape} + (...), got {v.shape}")
        return v.reshape(self.height, s, self.width, s, *v.shape[2:]).mean(axis=(1, 3))

    def interpolate(self, attributes: np.ndarray, *, empty: float = 0.0) -> np.ndarray:
        """Interpolate per-vertex attributes at every sample with the barycentrics.

        Parameters
        ----------
        attributes : (V, C) or (V,) array
            One value (or vector) per vertex.
        empty : float
            Value at uncovered samples.

        Returns
        -------
        (sH, sW, C) or (sH, sW) float64
        """
        a = np.asarray(attributes, np.float64)
        flat = a.reshape(len(a), -1)
        tri = self.triangle
        hit = tri >= 0
        out = np.full(tri.shape + (flat.shape[1],), float(empty))
        corners = self.triangles[tri[hit]]  # (N, 3)
        bary = self.barycentric[hit]  # (N, 3)
        out[hit] = np.einsum("nk,nkc->nc", bary, flat[corners])
        return out.reshape(tri.shape + a.shape[1:])


def quads_to_triangles(face_vertex_counts: np.ndarray, face_vertices: np.ndarray) -> np.ndarray:
    """Fan-triangulate polygons given in Blender's flat layout.

    Parameters
    ----------
    face_vertex_counts : (F,) int
        Corners per polygon (3 or more).
    face_vertices : (L,) int
        Vertex indices of all polygons, concatenated, ``L = sum(counts)``.

    Returns
    -------
    (sum(counts - 2), 3) int64
        Triangles with the polygons' winding: polygon ``(a, b, c, d)`` gives
        ``(a, b, c)`` and ``(a, c, d)``.
    """
    counts = np.asarray(face_vertex_counts, np.int64)
    verts = np.asarray(face_vertices, np.int64)
    if counts.ndim != 1 or verts.ndim != 1 or counts.sum() != len(verts):
        raise HumanModelError(f"quads_to_triangles: counts sum to {int(counts.sum())} but there are "
                              f"{len(verts)} face vertices")
    if len(counts) and counts.min() < 3:
        raise HumanModelError(f"quads_to_triangles: every polygon needs at least 3 corners, got {int(counts.min())}")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    n_tri = counts - 2
    poly = np.repeat(np.arange(len(counts)), n_tri)
    k = np.arange(n_tri.sum()) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri)  # fan index within its polygon
    first = starts[poly]
    return np.stack([verts[first], verts[first + k + 1], verts[first + k + 2]], axis=1)


def _edge_owns_ties(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    # An edge and its reverse never both own their samples: one of (d, -d) passes.
    return (dy > 0) | ((dy == 0) & (dx < 0))


def rasterize(vertices_px_xy: np.ndarray, depth: np.ndarray, triangles: np.ndarray, *, width: int, height: int,
              supersample: int = 1, perspective: bool = True) -> Raster:
    """Draw triangles into a z-buffer.

    Parameters
    ----------
    vertices_px_xy : (V, 2) float64
        Projected vertices, ``(x, y)`` pixels of the output image (not of the
        supersampled grid).
    depth : (V,) float64
        Depth per vertex (camera z, positive in front). Triangles with any
        corner at ``depth <= 0`` or non-finite coordinates are skipped.
    triangles : (T, 3) int
        Vertex indices.
    width, height : int
        Output image size in pixels.
    supersample : int
        Samples per pixel side (1 = one sample at the pixel centre).
    perspective : bool
        Interpolate ``1 / depth`` (true perspective) rather than ``depth``.

    Returns
    -------
    Raster
    """
    tris = np.asarray(triangles, np.int64).reshape(-1, 3)
    W, H = _check(vertices_px_xy, depth, tris, width, height, supersample)
    s = int(supersample)
    frag_sample, frag_depth, frag_tri, frag_bary = [], [], [], []
    for t, (sx, sy, fz, which, bary) in _batches(vertices_px_xy, depth, tris, W, H, s, perspective):
        frag_sample.append(sy * W + sx)
        frag_depth.append(fz)
        frag_tri.append(t[which])
        frag_bary.append(bary)

    depth_buf = np.full(H * W, np.inf)
    tri_buf = np.full(H * W, -1, np.int32)
    bary_buf = np.zeros((H * W, 3), np.float32)
    if frag_sample:
        sample = np.concatenate(frag_sample)
        fdepth = np.concatenate(frag_depth)
        ftri = np.concatenate(frag_tri)
        fbary = np.concatenate(frag_bary)
        order = np.lexsort((fdepth, sample))  # per sample, nearest first (stable: equal depths keep draw order)
        sample, fdepth, ftri, fbary = sample[order], fdepth[order], ftri[order], fbary[order]
        first = np.ones(len(sample), bool)
        first[1:] = sample[1:] != sample[:-1]
        depth_buf[sample[first]] = fdepth[first]
        tri_buf[sample[first]] = ftri[first]
        bary_buf[sample[first]] = fbary[first]
    return Raster(depth=depth_buf.reshape(H, W), triangle=tri_buf.reshape(H, W),
                  barycentric=bary_buf.reshape(H, W, 3), triangles=tris, supersample=s,
                  width=int(width), height=int(height))


def coverage(vertices_px_xy: np.ndarray, depth: np.ndarray, triangles: np.ndarray, *, width: int, height: int,
             supersample: int = 1) -> np.ndarray:
    """``rasterize(...).coverage()`` without the z-buffer: the fraction of each pixel's samples some triangle covers.

    The same inside tests as :func:`rasterize` (so the same samples are covered), without depths,
    barycentrics or the per-sample depth sort, which a coverage matte does not need.

    Parameters
    ----------
    vertices_px_xy, depth, triangles, width, height, supersample
        As for :func:`rasterize` (``depth`` only decides which triangles are drawn).

    Returns
    -------
    (H, W) float64 in [0, 1]
    """
    tris = np.asarray(triangles, np.int64).reshape(-1, 3)
    W, H = _check(vertices_px_xy, depth, tris, width, height, supersample)
    s = int(supersample)
    covered = np.zeros(H * W, bool)
    for _, (sx, sy) in _batches(vertices_px_xy, depth, tris, W, H, s, None):
        covered[sy * W + sx] = True
    return covered.reshape(int(height), s, int(width), s).mean(axis=(1, 3))


def _check(vertices_px_xy, depth, tris, width, height, supersample) -> tuple[int, int]:
    """Validate :func:`rasterize`'s arguments; the sample grid's size ``(sW, sH)``."""
    xy = np.asarray(vertices_px_xy)
    z = np.asarray(depth)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise HumanModelError(f"rasterize: expected (V, 2) vertex pixels, got {xy.shape}")
    if z.shape != (len(xy),):
        raise HumanModelError(f"rasterize: expected {len(xy)} depths, got {z.shape}")
    if len(tris) and (tris.min() < 0 or tris.max() >= len(xy)):
        raise HumanModelError(f"rasterize: triangle indices must lie in [0, {len(xy)}), got "
                              f"[{int(tris.min())}, {int(tris.max())}]")
    s = int(supersample)
    if s < 1 or width < 1 or height < 1:
        raise HumanModelError(f"rasterize: need width, height, supersample >= 1, got {width}, {height}, {s}")
    return int(width) * s, int(height) * s


def _batches(vertices_px_xy, depth, tris, W: int, H: int, s: int, perspective):
    """The covered fragments, batch by batch: ``(triangle indices t, _fragments(...))`` (see the module docstring).

    ``perspective=None`` yields only the covered samples ``(sx, sy)`` of each batch.
    """
    xy = np.asarray(vertices_px_xy, np.float64)
    z = np.asarray(depth, np.float64)
    # Sample (i, j) sits at pixel coordinate (i + 0.5) / s - 0.5: in sample units u = s x + (s - 1) / 2.
    uv = xy * s + (s - 1) / 2.0
    p = uv[tris]  # (T, 3, 2)
    zt = z[tris]
    ok = np.all(np.isfinite(p), axis=(1, 2)) & np.all(np.isfinite(zt) & (zt > 0), axis=1)
    area2 = ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
             - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
    ok &= area2 != 0
    lo = np.ceil(np.where(ok[:, None], p.min(axis=1), 0)).astype(np.int64)
    hi = np.floor(np.where(ok[:, None], p.max(axis=1), 0)).astype(np.int64)
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, [W - 1, H - 1])
    ok &= np.all(hi >= lo, axis=1)
    extent = hi - lo + 1  # (T, 2) samples in x and y
    idx_all = np.flatnonzero(ok)
    if not len(idx_all):
        return
    # Buckets by the box's width and height rounded up to powers of two.
    bx = np.ceil(np.log2(extent[idx_all, 0])).astype(np.int64)
    by = np.ceil(np.log2(extent[idx_all, 1])).astype(np.int64)
    key = bx * 64 + by
    for kb in np.unique(key):
        kx, ky = 1 << int(kb // 64), 1 << int(kb % 64)
        members = idx_all[key == kb]
        oy, ox = np.divmod(np.arange(kx * ky), kx)
        per_batch = max(1, _BATCH_TESTS // (kx * ky))
        for start in range(0, len(members), per_batch):
            t = members[start:start + per_batch]
            out = _fragments(p[t], zt[t], area2[t], lo[t], hi[t], ox, oy, perspective)
            if out is not None:
                yield t, out


def _fragments(p, zt, area2, lo, hi, ox, oy, perspective):
    """Inside tests of a batch of triangles over their k x k boxes; returns the covered fragments."""
    sx = lo[:, 0:1] + ox[None, :]  # (n, k*k)
    sy = lo[:, 1:2] + oy[None, :]
    valid = (sx <= hi[:, 0:1]) & (sy <= hi[:, 1:2])
    # Edge functions as affine forms e = A x + B y + C, normalised to positive
    # area so "inside" is all three >= 0 (ties go to the owning edge).
    sign = np.sign(area2)
    px, py = sx.astype(np.float64), sy.astype(np.float64)
    w = []
    for a, b in ((1, 2), (2, 0), (0, 1)):  # edge opposite corner 0, 1, 2
        ax, ay = p[:, a, 0], p[:, a, 1]
        dx, dy = sign * (p[:, b, 0] - ax), sign * (p[:, b, 1] - ay)
        e = dx[:, None] * py - dy[:, None] * px + (dy * ax - dx * ay)[:, None]
        owns = _edge_owns_ties(dx, dy)[:, None]
        valid &= (e > 0) | ((e == 0) & owns)
        w.append(e)
    if not valid.any():
        return None
    tri_i, samp_i = np.nonzero(valid)
    if perspective is None:  # coverage only
        return sx[tri_i, samp_i], sy[tri_i, samp_i]
    bary = np.stack([w[0][tri_i, samp_i], w[1][tri_i, samp_i], w[2][tri_i, samp_i]], axis=1)
    bary /= np.abs(area2)[tri_i, None]
    z = zt[tri_i]
    if perspective:
        inv = bary / z
        inv_sum = inv.sum(axis=1)
        fz = 1.0 / inv_sum
        bary = inv / inv_sum[:, None]
    else:
        fz = (bary * z).sum(axis=1)
    return sx[tri_i, samp_i], sy[tri_i, samp_i], fz, tri_i, bary
