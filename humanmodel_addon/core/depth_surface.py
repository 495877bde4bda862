"""The front surface from the depth image: per-vertex moves along the color camera's rays (beyond the dissertation).

The dissertation fits the outline only, so the front-to-back profile (belly,
chest, buttocks, thigh thickness) stays the template's. A Kinect's depth pixels
are samples of the person's front surface: this stage reads them at the model's
sensor-facing vertices and moves the whole model along the color camera's rays
so its front meets them.

Why along the rays: a point moved along the ray through the camera centre keeps
its projection, so the model's outline (the contour fit) is unchanged, exactly,
whatever the depth says.

How the moves are found: per vertex ``i`` an observed ray offset ``r_i`` (the
measured surface depth minus the vertex's, read in the depth image at the
vertex's own depth pixel: the median of the person's valid pixels in a small
window) with a weight ``w_i`` (facing the sensor, visible in the model's own
z-buffer, inside the eroded body mask so flying pixels and edge holes are not
read), then the smooth field ``t`` minimising

    sum_i w_i rho(t_i - r_i) + lam * sum_(i,j) edges (t_i - t_j)^2 + eps * sum_i t_i^2

(a membrane over the mesh's edges; ``rho`` Huber by iteratively reweighted
least squares, so a window that saw another body part counts little). The
membrane carries a uniform offset of the front to the whole body (the depth of
the placement was wrong: the body moves, its thickness stays), and lets a local
bulge of the front (a belly) fade out toward the sides and the unseen back
(the body gets thicker there).

Frames: the model in the color camera frame (metres, OpenCV axes); the depth
image's pixels ``(x, y)``; the calibration's ``P_c = R P_d + t``; the
silhouette stage's depth→color shift (eq. 5.1) undone before reading a pixel.
"""
from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .camera import project_points
from .mesh import vertex_normals
from .untangle import unique_edges


@dataclasses.dataclass(frozen=True)
class DepthSurfaceParams:
    """Options of the depth fit.

    Attributes
    ----------
    window_px : int
        Half-width of the depth-image window read per vertex (1: 3x3).
    erode_px : int
        The body mask is eroded by this many pixels before reading (flying
        pixels and the simulator's and Kinect's edge holes sit along the outline).
    min_facing : float
        Smallest cosine between a vertex's normal and its view ray (grazing
        surfaces are read badly).
    visible_tolerance_m : float
        A vertex further behind the model's own z-buffer than this is hidden.
    zbuffer_px : int
        Half-width of the min filter that closes the vertex z-buffer's gaps.
    max_offset_m : float
        An observed offset larger than this is a miss (another body part, the background).
    smoothness : float
        ``lam``, relative to the data weights.
    huber_m : float
        The Huber threshold of the reweighting.
    iterations : int
        Reweighting passes.
    eps : float
        Weight of the pull toward no move (keeps unseen islands of the mesh put).
    """

    window_px: int = 1
    erode_px: int = 2
    min_facing: float = 0.3
    visible_tolerance_m: float = 0.01
    zbuffer_px: int = 2
    max_offset_m: float = 0.06
    smoothness: float = 1.0
    huber_m: float = 0.02
    iterations: int = 2
    eps: float = 1e-4


@dataclasses.dataclass(frozen=True)
class DepthSurface:
    """The depth fit's result.

    Attributes
    ----------
    offsets : (V,) float64
        Per-vertex move along its color camera ray, metres of camera z
        (negative: toward the sensor).
    observed : (V,) float64
        The observed offset ``r_i`` (NaN where the vertex read no depth).
    weights : (V,) float64
        The final data weights (0 where not read).
    residual_mm : float
        Median ``|t_i - r_i|`` over the vertices read, millimetres.
    """

    offsets: np.ndarray
    observed: np.ndarray
    weights: np.ndarray
    residual_mm: float

    @property
    def n_read(self) -> int:
        return int(np.count_nonzero(self.weights > 0))


def move_along_rays(points_cam: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Each point moved along its ray through the camera centre to camera depth ``z + offset``: (N, 3)."""
    p = np.asarray(points_cam, np.float64)
    return p * ((p[:, 2] + offsets) / p[:, 2])[:, None]


def mesh_laplacian(n_vertices: int, triangles: np.ndarray) -> sp.csr_matrix:
    """The mesh's graph Laplacian ``D - A`` over its unique edges, (V, V) CSR."""
    e = unique_edges(triangles)
    a = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_vertices, n_vertices))
    a = (a + a.T).tocsr()
    return (sp.diags(np.asarray(a.sum(axis=1)).ravel()) - a).tocsr()


def observed_offsets(capture, model_cam: np.ndarray, triangles: np.ndarray, *, shift_line=None,
                     params: DepthSurfaceParams = DepthSurfaceParams()) -> tuple[np.ndarray, np.ndarray]:
    """Per vertex, the depth image's surface depth minus the vertex's, and its weight.

    Parameters
    ----------
    capture : Capture
        Needs ``depth``, ``body_index`` and ``calibration``.
    model_cam : (V, 3) float64
        The model, color camera frame, aligned with the color image.
    triangles : (T, 3) int64
    shift_line : (a, b), optional
        The silhouette stage's depth→color shift (see ``reshaping.color_frame_joints``).

    Returns
    -------
    observed : (V,) float64
        Metres along the depth camera's z (NaN where not read).
    weight : (V,) float64
        ``facing^2`` where read, else 0.
    """
    cal = capture.calibration
    R, t = np.asarray(cal.rotation, np.float64), np.asarray(cal.translation, np.float64)
    kd, kc = cal.depth, cal.color
    V = len(model_cam)
    observed = np.full(V, np.nan)
    weight = np.zeros(V)
    p = np.array(model_cam, np.float64)
    if shift_line is not None and any(shift_line):
        # the depth image's surface lands (a + b x) color pixels right of the color image's: go there first
        x = project_points(p, kc.matrix())[:, 0]
        p[:, 0] += (shift_line[0] + shift_line[1] * x) * p[:, 2] / kc.fx
    p_d = (p - t) @ R
    xy = project_points(p_d, kd.matrix(), kd.distortion)
    depth = capture.depth.astype(np.float64) / 1000.0
    h, w = depth.shape
    body = capture.body_index.astype(np.uint8)
    if params.erode_px > 0:
        body = cv2.erode(body, np.ones((2 * params.erode_px + 1,) * 2, np.uint8))
    ok_px = (body > 0) & (depth > 0)
    normals = vertex_normals(p_d, triangles)
    view = -p_d / np.linalg.norm(p_d, axis=1, keepdims=True)
    facing = np.einsum("ij,ij->i", normals, view)
    u = np.round(xy[:, 0]).astype(np.int64)
    v = np.round(xy[:, 1]).astype(np.int64)
    r = params.window_px
    inside = (u >= r) & (v >= r) & (u < w - r) & (v < h - r)
    # visibility: the model's own z-buffer in the depth image, from its vertices (a few
    # pixels apart at Kinect distances) spread by a min filter over the gaps
    zb = np.full((h, w), np.inf, np.float32)
    np.minimum.at(zb, (v[inside], u[inside]), p_d[inside, 2].astype(np.float32))
    k = 2 * params.zbuffer_px + 1
    zb = cv2.erode(zb, np.ones((k, k), np.uint8))
    cand = (facing >= params.min_facing) & inside
    ids = np.nonzero(cand)[0]
    zbuf = zb[v[ids], u[ids]]
    ids = ids[p_d[ids, 2] <= zbuf + params.visible_tolerance_m]
    offs = np.arange(-r, r + 1)
    dv, du = np.meshgrid(offs, offs, indexing="ij")
    vv = v[ids, None] + dv.ravel()[None]
    uu = u[ids, None] + du.ravel()[None]
    z = np.where(ok_px[vv, uu], depth[vv, uu], np.nan)
    enough = np.sum(np.isfinite(z), axis=1) >= max(1, (2 * r + 1) ** 2 // 2)
    ids, z = ids[enough], z[enough]
    dz = np.nanmedian(z, axis=1) - p_d[ids, 2]
    keep = np.abs(dz) <= params.max_offset_m
    ids, dz = ids[keep], dz[keep]
    observed[ids] = dz
    weight[ids] = facing[ids] ** 2
    return observed, weight


def rigid_groups_basis(n_vertices: int, groups=()) -> sp.csr_matrix:
    """(V, U) 0/1 matrix: one unknown per vertex, except that each group's vertices share one.

    ``groups`` are disjoint arrays of vertex indices (the template's rigid end
    parts: head, hands, feet), so the fit moves each of them as a whole and the
    sensor's noise cannot ripple a face.
    """
    col = np.full(n_vertices, -1, np.int64)
    for k, g in enumerate(groups):
        col[np.asarray(g, np.int64)] = k
    single = col < 0
    n_groups = len(groups)
    col[single] = n_groups + np.arange(int(single.sum()))
    return sp.csr_matrix((np.ones(n_vertices), (np.arange(n_vertices), col)),
                         shape=(n_vertices, n_groups + int(single.sum())))


def fit_depth_surface(capture, model_cam: np.ndarray, triangles: np.ndarray, *, shift_line=None,
                      laplacian: sp.csr_matrix | None = None, basis: sp.csr_matrix | None = None,
                      unread: np.ndarray | None = None,
                      params: DepthSurfaceParams = DepthSurfaceParams()) -> DepthSurface:
    """The smooth per-vertex ray offsets that put the model's front on the depth image (module docstring).

    Parameters
    ----------
    capture, model_cam, triangles, shift_line
        As for :func:`observed_offsets`.
    laplacian : (V, V) sparse, optional
        :func:`mesh_laplacian` of the mesh (pass it to reuse it across captures).
    basis : (V, U) sparse, optional
        :func:`rigid_groups_basis`: vertices sharing an unknown move together.
    unread : (n,) int64, optional
        Vertices whose depth readings are not used (they move with their
        neighbours through the membrane).

    Returns
    -------
    DepthSurface
        All-zero offsets when no vertex could be read.
    """
    V = len(model_cam)
    observed, w0 = observed_offsets(capture, model_cam, triangles, shift_line=shift_line, params=params)
    if unread is not None and len(unread):
        w0[np.asarray(unread, np.int64)] = 0.0
        observed[np.asarray(unread, np.int64)] = np.nan
    read = w0 > 0
    if not read.any():
        return DepthSurface(np.zeros(V), observed, w0, float("nan"))
    L = mesh_laplacian(V, triangles) if laplacian is None else laplacian
    P = sp.identity(V, format="csr") if basis is None else basis
    r = np.where(read, observed, 0.0)
    w = w0.copy()
    t = np.zeros(V)
    scale = float(w0[read].mean())
    # a group's rows of the regulariser count once per group, not once per vertex
    A_reg = P.T @ (params.smoothness * scale * L) @ P + params.eps * scale * sp.identity(P.shape[1], format="csr")
    for _ in range(max(1, params.iterations)):
        A = (A_reg + P.T @ sp.diags(w) @ P).tocsc()
        t = P @ spla.spsolve(A, P.T @ (w * r))
        e = np.abs(t - r)
        w = np.where(read, w0 * np.minimum(1.0, params.huber_m / np.maximum(e, 1e-12)), 0.0)
    return DepthSurface(offsets=t, observed=observed, weights=w,
                        residual_mm=1000.0 * float(np.median(np.abs(t - r)[read])))
