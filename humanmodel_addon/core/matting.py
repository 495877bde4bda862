"""Global sampling matting with a depth cost (dissertation §3.3; He et al., CVPR 2011).

Every unknown pixel of the trimap looks for the pair of one foreground and one
background *boundary sample* (known pixels touching the unknown band) that best
explains its color. A pair ``(F^i, B^j)`` gives an alpha (eq. 3.1) and a cost
(eq. 3.5) made of the color fit (eq. 3.2), the spatial distance of each sample
relative to the nearest one (eq. 3.3) and the depth agreement (eq. 3.4).

The samples are sorted by intensity, so pairs form the ``n_F x n_B`` *FB
search space*. SampleMatch (§3.3.2) starts every pixel at its spatially closest
F and B samples, then alternates propagation (take a first-order neighbour's
pair if it is cheaper here) and random search (eq. 3.6, ``beta = 0.5``, window
from the size of the search space down to 1). Both steps run over all unknown
pixels at once as array operations: propagation reads the neighbours' pairs
through a precomputed neighbour index, one direction at a time, so a pair
travels up to four pixels per iteration.

Units
-----
Colours are RGB in 0..1, so ``eps_c`` (eq. 3.2) is in 0..sqrt(3) and is about
0.01-0.05 for a good pair on camera noise. ``eps_s`` (eq. 3.3) is unitless,
``>= 1``, 1 for the nearest sample. Depth is in metres, so ``eps_d`` (eq. 3.4)
is 0 when the unknown pixel sits at the depth of either sample and about the
person-to-background gap (0.5-2 m) when it sits at neither; a pixel without a
registered depth (or a sample without one) contributes no depth cost.

Default weights (eq. 3.5, ``w_c + 2 w_s + w_d = 1``)
-----------------------------------------------------
``w_c = 0.972, w_s = 0.004, w_d = 0.02``. He et al. add the colour cost in
0..255 units to unit-weight spatial costs, i.e. one spatial unit is worth
1/255 of the colour range. With colours in 0..1, ``w_c / w_s = 243`` keeps
that balance: a sample twice as far as the nearest one must explain the
colour about one grey level better to win, so the colour fit decides and the
spatial terms break ties (heavier spatial weights, tried on the benchmark
population, pin pixels to nearby look-alike samples and lose accuracy).
``w_d = 0.02`` makes a 1 m depth disagreement cost about 5 grey levels of
colour misfit: a tie-breaker only, because the registered depth is the very
thing that is misaligned near the contour.
"""
from __future__ import annotations

import dataclasses

import cv2
import numpy as np
from scipy import ndimage

from .errors import HumanModelError
from .trimap import UNKNOWN, boundary_samples

#: First-order neighbourhood (dy, dx) used by propagation.
_NEIGHBOURS = ((-1, 0), (1, 0), (0, -1), (0, 1))


def estimate_alpha(color_i: np.ndarray, color_f: np.ndarray, color_b: np.ndarray) -> np.ndarray:
    """Alpha of a pixel explained by a foreground/background color pair (eq. 3.1), clamped to [0, 1].

    Parameters
    ----------
    color_i, color_f, color_b : (..., 3) float
        RGB colours of the unknown pixel, the foreground and the background
        sample (any consistent units).

    Returns
    -------
    (...) float
        ``(C_I - C_B) . (C_F - C_B) / |C_F - C_B|^2`` clamped to [0, 1]; a pair
        of identical colours (zero denominator) gives 0.
    """
    d = color_f - color_b
    den = (d * d).sum(axis=-1)
    num = ((color_i - color_b) * d).sum(axis=-1)
    alpha = num / np.maximum(den, 1e-12)
    return np.clip(alpha, 0.0, 1.0)


def color_cost(color_i: np.ndarray, color_f: np.ndarray, color_b: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Color cost of a pair (eq. 3.2): ``|C_I - (alpha C_F + (1 - alpha) C_B)|`` (Euclidean norm over RGB)."""
    a = alpha[..., None]
    r = color_i - (a * color_f + (1.0 - a) * color_b)
    return np.sqrt((r * r).sum(axis=-1))


def spatial_cost(x_sample: np.ndarray, x_pixel: np.ndarray, nearest: np.ndarray) -> np.ndarray:
    """Spatial cost of a sample (eq. 3.3): ``|X_S - X_I| / M`` with ``M`` the nearest sample's distance.

    Parameters
    ----------
    x_sample, x_pixel : (..., 2) float
        ``(x, y)`` pixels.
    nearest : (...) float
        ``M_F`` (or ``M_B``): distance from the pixel to the nearest sample, > 0.
    """
    d = x_sample - x_pixel
    return np.sqrt((d * d).sum(axis=-1)) / nearest


def depth_cost(depth_i: np.ndarray, depth_f: np.ndarray, depth_b: np.ndarray) -> np.ndarray:
    """Depth cost of a pair (eq. 3.4): ``min(|D_F - D_I|, |D_B - D_I|)``; NaN depths contribute 0."""
    with np.errstate(invalid="ignore"):
        c = np.fmin(np.abs(depth_f - depth_i), np.abs(depth_b - depth_i))
    return np.nan_to_num(c, nan=0.0)


@dataclasses.dataclass(frozen=True)
class MattingResult:
    """Output of :func:`global_sampling_matting`.

    Attributes
    ----------
    alpha : (H, W) float32
        0..1; 1 on known foreground, 0 on known background.
    cost : (H, W) float32
        Eq. 3.5 cost of the chosen pair on unknown pixels, NaN elsewhere.
    fg_xy, bg_xy : (N, 2) int64
        ``(x, y)`` of the chosen foreground / background sample per unknown
        pixel, in the order of ``unknown_xy``.
    unknown_xy : (N, 2) int64
        ``(x, y)`` of the unknown pixels (row-major order).
    n_fg, n_bg : int
        Number of foreground / background boundary samples.
    """

    alpha: np.ndarray
    cost: np.ndarray
    fg_xy: np.ndarray
    bg_xy: np.ndarray
    unknown_xy: np.ndarray
    n_fg: int
    n_bg: int


class SampleMatchProblem:
    """The FB search space of one image and trimap, and the eq. 3.5 cost of any pairs in it.

    Parameters
    ----------
    color : (H, W, 3) uint8 or float
        RGB; uint8 is scaled to 0..1, floats are taken as 0..1.
    trimap : (H, W) uint8
        0 / 128 / 255.
    depth : (H, W) float or None
        Registered depth in metres (NaN = none); None disables eq. 3.4.
    w_c, w_s, w_d : float
        Weights of eq. 3.5; ``w_c + 2 w_s + w_d`` must be 1.

    Attributes
    ----------
    unknown_yx : (N, 2) int64
        Unknown pixels (row, column), row-major.
    fg_yx, bg_yx : (n_F, 2), (n_B, 2) int64
        Samples (row, column), sorted by intensity (sum of RGB).
    nearest_fg, nearest_bg : (N,) int64
        Index of each pixel's spatially closest sample (the initial guess).
    """

    def __init__(self, color: np.ndarray, trimap: np.ndarray, depth: np.ndarray | None, *,
                 w_c: float, w_s: float, w_d: float):
        if abs(w_c + 2.0 * w_s + w_d - 1.0) > 1e-6:
            raise HumanModelError(f"matting weights must satisfy w_c + 2 w_s + w_d = 1 (eq. 3.5); "
                                  f"got {w_c} + 2*{w_s} + {w_d} = {w_c + 2 * w_s + w_d}")
        if min(w_c, w_s, w_d) < 0:
            raise HumanModelError(f"matting weights must be non-negative, got w_c={w_c}, w_s={w_s}, w_d={w_d}")
        if color.shape[:2] != trimap.shape:
            raise HumanModelError(f"color {color.shape[:2]} and trimap {trimap.shape} sizes differ")
        img = color.astype(np.float32)
        if color.dtype == np.uint8:
            img /= 255.0
        self.w_c, self.w_s, self.w_d = np.float32(w_c), np.float32(w_s), np.float32(w_d)
        fg, bg = boundary_samples(trimap)
        unknown = trimap == UNKNOWN
        self.shape = trimap.shape
        self.unknown_yx = np.argwhere(unknown)
        self.fg_yx = self._sorted_samples(fg, img)
        self.bg_yx = self._sorted_samples(bg, img)
        uy, ux = self.unknown_yx.T
        fy, fx = self.fg_yx.T
        by, bx = self.bg_yx.T
        self.use_depth = depth is not None and w_d > 0
        d = np.asarray(depth, dtype=np.float32) if self.use_depth else np.zeros(self.shape, np.float32)
        # M_F, M_B of eq. 3.3 and the spatially closest samples (initial guess)
        mf, self.nearest_fg = self._nearest(fg, self.fg_yx)
        mb, self.nearest_bg = self._nearest(bg, self.bg_yx)
        # channel-first packed rows, so one gather fetches a sample and the sums over RGB and (x, y)
        # are row adds. Samples: r, g, b, x, y, depth (NaN = none).
        self.f_rows = np.vstack([img[fy, fx].T, fx, fy, d[fy, fx]]).astype(np.float32)
        self.b_rows = np.vstack([img[by, bx].T, bx, by, d[by, bx]]).astype(np.float32)
        # Unknown pixels: r, g, b, x, y, depth (0 where none), w_s / M_F, w_s / M_B, w_d (0 where no depth).
        di = d[uy, ux]
        has_depth = np.isfinite(di)
        self.p_rows = np.vstack([img[uy, ux].T, ux, uy, np.where(has_depth, di, 0.0),
                                 w_s / mf, w_s / mb, np.where(has_depth, w_d, 0.0)]).astype(np.float32)

    @staticmethod
    def _sorted_samples(sel: np.ndarray, img: np.ndarray) -> np.ndarray:
        yx = np.argwhere(sel)
        intensity = img[yx[:, 0], yx[:, 1]].sum(axis=1)
        return yx[np.argsort(intensity, kind="stable")]

    def _nearest(self, sel: np.ndarray, yx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance to and index of each unknown pixel's nearest sample (EDT over the band's bounding box)."""
        uy, ux = self.unknown_yx.T
        y0, y1 = max(min(uy.min(), yx[:, 0].min()) - 1, 0), max(uy.max(), yx[:, 0].max()) + 2
        x0, x1 = max(min(ux.min(), yx[:, 1].min()) - 1, 0), max(ux.max(), yx[:, 1].max()) + 2
        dist, (iy, ix) = ndimage.distance_transform_edt(~sel[y0:y1, x0:x1], return_indices=True)
        lookup = np.full(dist.shape, -1, dtype=np.int64)
        lookup[yx[:, 0] - y0, yx[:, 1] - x0] = np.arange(len(yx))
        ly, lx = uy - y0, ux - x0
        return np.maximum(dist[ly, lx], 1.0).astype(np.float32), lookup[iy[ly, lx], ix[ly, lx]]

    @property
    def n_pixels(self) -> int:
        return len(self.unknown_yx)

    def cost(self, p, fi: np.ndarray, bj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Eq. 3.5 cost and eq. 3.1 alpha of pairs ``(fi, bj)`` at unknown pixels ``p``.

        Parameters
        ----------
        p : index array or slice into the unknown pixels
        fi, bj : int arrays
            Sample indices (into the sorted sets), broadcastable to ``p``'s length.

        Returns
        -------
        cost, alpha : float32 arrays
        """
        # the sums over RGB and (x, y) are row adds in place (the same order as a sum over axis 0)
        f = self.f_rows.take(fi, axis=1)
        b = self.b_rows.take(bj, axis=1)
        q = self.p_rows[:, p]
        fb = f[:3] - b[:3]
        res = q[:3] - b[:3]
        t = fb[1] * fb[1]
        den = fb[0] * fb[0]
        den += t
        np.multiply(fb[2], fb[2], out=t)
        den += t
        np.maximum(den, np.float32(1e-12), out=den)
        alpha = res[0] * fb[0]
        for k in (1, 2):
            np.multiply(res[k], fb[k], out=t)
            alpha += t
        alpha /= den
        np.clip(alpha, 0.0, 1.0, out=alpha)  # eq. 3.1
        fb *= alpha
        res -= fb  # C_I - (alpha C_F + (1 - alpha) C_B)
        res *= res
        c = res[0] + res[1]
        c += res[2]
        np.sqrt(c, out=c)
        c *= self.w_c  # eq. 3.2
        for s, w in ((f, 6), (b, 7)):  # eq. 3.3, F and B: w_s |X_S - X_I| / M_S
            d = s[3:5] - q[3:5]
            d *= d
            np.add(d[0], d[1], out=t)
            np.sqrt(t, out=t)
            t *= q[w]
            c += t
        if self.use_depth:
            e = np.fmin(np.abs(f[5] - q[5]), np.abs(b[5] - q[5]))  # eq. 3.4, a missing sample depth ignored
            e[np.isnan(e)] = 0.0  # no sample depth at all: no term
            e *= q[8]
            c += e
        return c, alpha

    def neighbours(self) -> list[np.ndarray]:
        """Per first-order direction, the index of each unknown pixel's neighbour (-1 if not unknown)."""
        H, W = self.shape
        grid = np.full((H + 2, W + 2), -1, dtype=np.int64)
        uy, ux = self.unknown_yx.T
        grid[uy + 1, ux + 1] = np.arange(self.n_pixels)
        return [grid[uy + 1 + dy, ux + 1 + dx] for dy, dx in _NEIGHBOURS]


def sample_match(problem: SampleMatchProblem, *, iterations: int = 10, beta: float = 0.5,
                 seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Search the FB space for each unknown pixel's cheapest pair (§3.3.2).

    Parameters
    ----------
    problem : SampleMatchProblem
    iterations : int
        Rounds of propagation + random search.
    beta : float
        Window decay of eq. 3.6 (0.5).
    seed : int
        Seed of ``np.random.default_rng``; the result is a function of the
        inputs and the seed.

    Returns
    -------
    fi, bj : (N,) int64
        Chosen sample indices.
    cost, alpha : (N,) float32
    """
    if not 0.0 < beta < 1.0:
        raise HumanModelError(f"random search beta must be in (0, 1), got {beta}")
    rng = np.random.default_rng(seed)
    n_f, n_b = len(problem.fg_yx), len(problem.bg_yx)
    fi = problem.nearest_fg.copy()
    bj = problem.nearest_bg.copy()
    cost, alpha = problem.cost(slice(None), fi, bj)
    nbrs = problem.neighbours()
    has = [np.nonzero(n >= 0)[0] for n in nbrs]
    # omega, the size of the search space, per axis: n_F along the F samples, n_B along the B samples
    omega = np.array([n_f, n_b], dtype=np.float64)
    radii = []
    k = 0
    while omega.max() * beta ** k >= 1.0:  # eq. 3.6: until the search window radius is below 1
        radii.append(omega * beta ** k)
        k += 1
    hi = (omega - 1.0).astype(np.float32)
    N = problem.n_pixels

    def try_pairs(p, cf, cb):
        c, a = problem.cost(p, cf, cb)
        better = c < cost[p]
        q = p[better] if not isinstance(p, slice) else np.nonzero(better)[0]
        fi[q] = cf[better]
        bj[q] = cb[better]
        cost[q] = c[better]
        alpha[q] = a[better]

    for _ in range(iterations):
        # propagation: the pixel keeps its own pair unless a first-order neighbour's is cheaper
        for n, p in zip(nbrs, has):
            src = n[p]
            try_pairs(p, fi[src], bj[src])
        # random search, eq. 3.6: (i_k, j_k) = (i, j) + omega beta^k R_k, R_k ~ U[-1, 1]^2
        for radius in radii:
            cand = []
            for cur, rad, top in ((fi, radius[0], hi[0]), (bj, radius[1], hi[1])):
                c = rng.random(N, dtype=np.float32)
                c *= np.float32(2.0 * rad)
                c += cur - np.float32(rad)  # (i, j) + omega beta^k R_k, R_k ~ U[-1, 1]
                np.rint(c, out=c)
                # reflect at the ends of the sorted sample lists rather than pile trials up on them
                np.abs(c, out=c)
                c -= top
                np.abs(c, out=c)
                np.subtract(top, c, out=c)
                np.maximum(c, 0.0, out=c)
                cand.append(c.astype(np.int64))
            try_pairs(slice(None), cand[0], cand[1])
    return fi, bj, cost, alpha


def global_sampling_matting(color: np.ndarray, trimap: np.ndarray, depth: np.ndarray | None = None, *,
                            w_c: float = 0.972, w_s: float = 0.004, w_d: float = 0.02, iterations: int = 10,
                            beta: float = 0.5, seed: int = 0) -> MattingResult:
    """Alpha matte of the unknown band by global sampling with a depth cost (§3.3).

    Parameters
    ----------
    color : (H, W, 3) uint8
        RGB image.
    trimap : (H, W) uint8
        0 background, 128 unknown, 255 foreground.
    depth : (H, W) float32 or None
        Registered depth in metres, NaN where unknown; None = no depth cost.
    w_c, w_s, w_d : float
        Eq. 3.5 weights (see the module docstring for the defaults).
    iterations, beta, seed
        See :func:`sample_match`.

    Returns
    -------
    MattingResult

    Raises
    ------
    HumanModelError
        Bad weights, mismatched sizes, or a trimap without unknown pixels or
        without a known foreground / background boundary.
    """
    problem = SampleMatchProblem(color, trimap, depth, w_c=w_c, w_s=w_s, w_d=w_d)
    fi, bj, cost, a = sample_match(problem, iterations=iterations, beta=beta, seed=seed)
    alpha = (trimap > UNKNOWN).astype(np.float32)
    uy, ux = problem.unknown_yx.T
    alpha[uy, ux] = a
    cost_img = np.full(trimap.shape, np.nan, dtype=np.float32)
    cost_img[uy, ux] = cost
    return MattingResult(alpha=alpha, cost=cost_img, fg_xy=problem.fg_yx[fi][:, ::-1].copy(),
                         bg_xy=problem.bg_yx[bj][:, ::-1].copy(), unknown_xy=problem.unknown_yx[:, ::-1].copy(),
                         n_fg=len(problem.fg_yx), n_bg=len(problem.bg_yx))



#: The 3 x 3 window's offsets (dy, dx), row-major, and the 5 x 5 offsets two pixels of one window can be apart.
_WINDOW = np.array([(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)])


def _inverse_sym3(c: np.ndarray) -> np.ndarray:
    """Inverses of symmetric positive definite 3 x 3 matrices, (K, 3, 3) -> (K, 3, 3), by cofactors."""
    a, b, cc = c[:, 0, 0], c[:, 0, 1], c[:, 0, 2]
    d, e, f = c[:, 1, 1], c[:, 1, 2], c[:, 2, 2]
    A, B, C = d * f - e * e, cc * e - b * f, b * e - cc * d
    D, E, F = a * f - cc * cc, b * cc - a * e, a * d - b * b
    det = a * A + b * B + cc * C
    out = np.stack([A, B, C, B, D, E, C, E, F], axis=1).reshape(-1, 3, 3)
    return out / det[:, None, None]


def matting_laplacian_stencil(color: np.ndarray, trimap: np.ndarray, *, eps: float = 1e-6):
    """Levin et al.'s matting Laplacian (closed-form matting, 3 x 3 windows) on the rows of the unknown pixels.

    Window ``k`` adds ``delta_ij - (1 + (I_i - mu_k)^T (Sigma_k + eps/9 I_3)^-1 (I_j - mu_k)) / 9`` to every
    pair ``(i, j)`` of its pixels (Levin, Lischinski and Weiss, PAMI 2008, eq. 12). Only the windows that
    hold an unknown pixel are summed, which makes the rows of the unknown pixels exact; two pixels of one
    window are at most 2 apart, so each row is a 5 x 5 stencil.

    Parameters
    ----------
    color : (H, W, 3) uint8 or float
        RGB; uint8 is scaled to 0..1, floats are taken as 0..1.
    trimap : (H, W) uint8
        Its unknown pixels must lie at least 2 pixels inside the image border
        (:func:`refine_alpha` pads the image).
    eps : float
        Regulariser of the window covariances (colours in 0..1).

    Returns
    -------
    stencil : (25, N) float64
        ``stencil[o, u]`` is ``L[u, u + offset_o]`` for the unknown pixel ``u`` (row-major order, as
        ``np.argwhere(trimap == UNKNOWN)``) and the offset ``o = (dy + 2) * 5 + (dx + 2)``.
    neighbour : (25, N) int64
        Flat (row-major) image index of ``u + offset_o``.
    """
    img = color.astype(np.float64)
    if color.dtype == np.uint8:
        img /= 255.0
    H, W = trimap.shape
    unknown = trimap == UNKNOWN
    # windows with an unknown pixel: centres within one pixel of one (never on the image border)
    near = cv2.dilate(unknown.astype(np.uint8), np.ones((3, 3), np.uint8), borderType=cv2.BORDER_CONSTANT,
                      borderValue=0).astype(bool)
    near[[0, -1], :] = False
    near[:, [0, -1]] = False
    cy, cx = np.nonzero(near)
    K = len(cy)
    wy = cy[:, None] + _WINDOW[None, :, 0]
    wx = cx[:, None] + _WINDOW[None, :, 1]
    d = img[wy, wx]  # (K, 9, 3)
    d -= d.mean(axis=1, keepdims=True)
    dt = np.ascontiguousarray(d.transpose(0, 2, 1))  # (K, 3, 9)
    cov = np.matmul(dt, d)
    cov /= 9.0
    cov[:, [0, 1, 2], [0, 1, 2]] += eps / 9.0
    # vals[k, i, j] = delta_ij - (1 + d_ki^T cov_k^-1 d_kj) / 9, written straight into the (K + 1, 81) table the
    # rows gather from below (its last, zero row stands for a missing window)
    table = np.empty((K + 1, 81))
    table[K] = 0.0
    vals = table[:K].reshape(K, 9, 9)
    np.matmul(np.matmul(d, _inverse_sym3(cov)), dt, out=vals)
    vals += 1.0
    vals /= -9.0
    vals[:, np.arange(9), np.arange(9)] += 1.0
    # row u gathers, from each window k = u - offset_n holding it as its n-th pixel, the pairs (n, m) at the
    # offsets m - n (a missing window is the table's last, zero row)
    window_of = np.full(H * W, K, np.int64)
    window_of[cy * W + cx] = np.arange(K)
    flat = table.ravel()
    uflat = np.flatnonzero(unknown.ravel())
    stencil = np.zeros((25, len(uflat)))
    pairs = np.arange(9)[:, None]
    for n, (dy, dx) in enumerate(_WINDOW):
        # (9, N): the window's pairs (n, m) for m = 0..8, row-major over its 3 x 3; m's offset from u is
        # (my - 1 - dy, mx - 1 - dx), so each of its rows of three lands on three consecutive stencil rows
        block = flat.take(window_of[uflat - (dy * W + dx)] * 81 + 9 * n + pairs)
        for my in range(3):
            first = (my - dy + 1) * 5 + (1 - dx)
            stencil[first:first + 3] += block[3 * my:3 * my + 3]
    offs = np.array([dy * W + dx for dy in range(-2, 3) for dx in range(-2, 3)])
    return stencil, uflat[None, :] + offs[:, None]


def _jacobi_cg(A, b: np.ndarray, x0: np.ndarray, inv_diag: np.ndarray, iterations: int) -> np.ndarray:
    """``iterations`` steps of conjugate gradients on ``A x = b`` (symmetric positive definite) from ``x0``,
    preconditioned by the diagonal (``inv_diag`` = 1 / diag(A)); stops early only on an exact solution.
    Vectors (N,) float32; ``A`` (N, N) sparse."""
    x = x0.copy()
    r = b - A @ x
    z = r * inv_diag
    p = z.copy()
    rho = float(r @ z)
    for _ in range(iterations):
        if rho == 0.0:
            break
        q = A @ p
        step = rho / float(p @ q)
        x += np.float32(step) * p
        r -= np.float32(step) * q
        np.multiply(r, inv_diag, out=z)
        rho, previous = float(r @ z), rho
        p *= np.float32(rho / previous)
        p += z
    return x


def refine_alpha(color: np.ndarray, trimap: np.ndarray, alpha: np.ndarray, confidence: np.ndarray, *,
                 data_weight: float = 0.1, eps: float = 1e-6, iterations: int = 60) -> np.ndarray:
    """The sampled matte smoothed by the matting Laplacian, as global sampling's own post-process (§3.3).

    He et al. refine the per-pixel alpha of the chosen pairs with a
    matting-Laplacian energy whose data term is weighted by each pixel's
    confidence (the scheme of Rhemann et al. / Gastal and Oliveira): the known
    pixels stay fixed and the unknown ones minimise::

        alpha^T L alpha + data_weight * sum_u confidence_u (alpha_u - sampled_u)^2

    so pixels whose colour the pair explains well keep their alpha and
    ambiguous ones take it from their neighbours along the image's colour
    lines. Solved by conjugate gradients with a Jacobi preconditioner, started
    from the sampled matte, in float32.

    Parameters
    ----------
    color : (H, W, 3) uint8 or float
    trimap : (H, W) uint8
    alpha : (H, W) float32
        The sampled matte (1 / 0 on known foreground / background).
    confidence : (H, W) float
        Non-negative weight of each unknown pixel's sampled alpha (ignored elsewhere), 0..1 for the
        pair's confidence alone.
    data_weight : float
        ``data_weight`` above.
    eps : float
        See :func:`matting_laplacian_stencil`.
    iterations : int
        Conjugate-gradient steps.

    Returns
    -------
    (H, W) float32
        0..1; equal to ``alpha`` outside the unknown band.
    """
    from scipy import sparse

    band = trimap == UNKNOWN
    full = np.asarray(alpha, np.float32)
    if not band.any():
        return full.copy()
    # the solve only sees the band and the pixels within 2 of it (a 3 x 3 window's reach): work on that box,
    # padded where it meets the image border (windows there see the border's colours repeated)
    pad = 2
    rows, cols = np.nonzero(band.any(axis=1))[0], np.nonzero(band.any(axis=0))[0]
    H, W = trimap.shape
    y0, y1 = rows[0] - pad, rows[-1] + pad + 1
    x0, x1 = cols[0] - pad, cols[-1] + pad + 1
    box = (slice(max(y0, 0), min(y1, H)), slice(max(x0, 0), min(x1, W)))
    widths = ((max(0, -y0), max(0, y1 - H)), (max(0, -x0), max(0, x1 - W)))
    color = np.pad(color[box], widths + ((0, 0),), mode="edge")
    trimap = np.pad(trimap[box], widths, mode="edge")
    alpha = np.pad(full[box], widths, mode="edge")
    confidence = np.pad(np.asarray(confidence, np.float64)[box], widths, mode="edge")
    ring = np.ones(trimap.shape, bool)
    ring[pad:-pad, pad:-pad] = False
    trimap[ring & (trimap == UNKNOWN)] = 0  # the padding is known, at the edge's sampled alpha
    stencil, nb = matting_laplacian_stencil(color, trimap, eps=eps)
    flat_alpha = np.asarray(alpha, np.float64).ravel()
    unknown = (trimap == UNKNOWN).ravel()
    N = stencil.shape[1]
    lookup = np.full(unknown.size, -1, np.int64)
    lookup[unknown] = np.arange(N)
    col = lookup[nb]  # (25, N): -1 where the neighbour is known
    known_nb = col < 0
    rhs = -(stencil * np.where(known_nb, flat_alpha[nb], 0.0)).sum(axis=0)
    u = np.flatnonzero(unknown)
    conf = data_weight * np.maximum(np.asarray(confidence, np.float64).ravel()[u], 0.0)
    sampled = flat_alpha[u]
    rhs += conf * sampled
    data = np.where(known_nb, 0.0, stencil)
    data[12] += conf  # the centre offset is the diagonal
    col = np.where(known_nb, np.arange(N)[None, :], col)
    # the solve in float32: a matrix-vector product reads a third of the bytes (the stencil itself is built in
    # float64, its window covariances need it); the result is within 5e-4 of the float64 solve's alpha
    A = sparse.csr_matrix((data.T.ravel().astype(np.float32), col.T.ravel().astype(np.int32),
                           np.arange(0, 25 * N + 1, 25, dtype=np.int32)), shape=(N, N))
    sol = _jacobi_cg(A, rhs.astype(np.float32), sampled.astype(np.float32),
                     (1.0 / data[12]).astype(np.float32), iterations)
    solved = alpha.copy()
    solved.ravel()[u] = np.clip(sol, 0.0, 1.0)
    out = full.copy()
    out[y0 + pad:y1 - pad, x0 + pad:x1 - pad] = solved[pad:-pad, pad:-pad]
    return out
