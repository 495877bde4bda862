"""Decoding: least squares of eq. 3.21 by Gauss-Newton with line search, vertex splits, Gauss-Seidel.

All sums and Jacobians are vectorised over rings (see :mod:`.kernels`); the only
Python loops run over solver iterations, hierarchy rounds and colour classes.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import kernels
from .hierarchy import RingSet


class Objective:
    """G(V') of eq. 3.21 for one ring set, with the non-anchor vertices ``free`` as unknowns.

    Parameters
    ----------
    rs : RingSet
        The encoded rings; residuals run over all its owners (anchors included).
    free : (V,) bool
        Unknown vertices.
    """

    def __init__(self, rs: RingSet, free: np.ndarray, *, constant: float = 0.0):
        self.rs = rs
        self.free = free
        #: Part of G that no unknown touches (see :meth:`restricted`), added by :meth:`value`.
        self.constant = float(constant)
        self.layout = kernels.ring_layout(rs.ptr)
        self.free_idx = np.nonzero(free)[0]
        col = np.full(free.size, -1, dtype=np.int64)
        col[self.free_idx] = np.arange(self.free_idx.size)
        self._col = col
        self._shape = (3 * rs.owners.size, 3 * self.free_idx.size)
        self._pattern = None
        self._split = None

    def _csr_pattern(self):
        """The Jacobian's CSR pattern, fixed per objective and built on first use."""
        if self._pattern is None:
            rs, col = self.rs, self._col
            seg = self.layout[0]
            ent = np.nonzero(col[rs.ring] >= 0)[0]
            tri = np.arange(3)
            rows_b = (3 * seg[ent])[:, None, None] + tri[None, :, None] + 0 * tri[None, None, :]
            cols_b = (3 * col[rs.ring[ent]])[:, None, None] + 0 * tri[None, :, None] + tri[None, None, :]
            diag_rows = np.nonzero(col[rs.owners] >= 0)[0]
            rows_d = (3 * diag_rows)[:, None] + tri
            cols_d = (3 * col[rs.owners[diag_rows]])[:, None] + tri
            rows = np.concatenate([rows_b.ravel(), rows_d.ravel()])
            cols = np.concatenate([cols_b.ravel(), cols_d.ravel()])
            order = np.lexsort((cols, rows))
            counts = np.bincount(rows, minlength=self._shape[0])
            indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
            # ent: ring entries with a free neighbour; n_diag: unit entries of free owners
            self._pattern = (ent, rows_d.size, order, cols[order].astype(np.int32), indptr)
        return self._pattern

    def residual(self, X: np.ndarray) -> np.ndarray:
        """r_i = v_i - F_i(V) for every owner, (n, 3)."""
        rs = self.rs
        return X[rs.owners] - kernels.evaluate(X, rs.owners, rs.ptr, rs.ring, rs.w, rs.b, layout=self.layout)

    def value(self, X: np.ndarray) -> float:
        r = self.residual(X)
        return self.constant + 0.5 * float(np.einsum("ij,ij->", r, r))

    def gradient(self, X: np.ndarray):
        """Residual (n, 3) and dG/dV' = J^T r over the free vertices, (3 * n_free,), without assembling J."""
        rs = self.rs
        F, blocks = kernels.evaluate(X, rs.owners, rs.ptr, rs.ring, rs.w, rs.b, jacobian=True, layout=self.layout)
        r = X[rs.owners] - F
        ent = self._csr_pattern()[0]
        seg = self.layout[0]
        n = self.free_idx.size
        # eq. 3.22: r_i for each free owner, minus (dF_j/dv_i)^T r_j over the rings j holding v_i
        contrib = -np.einsum("eji,ej->ei", blocks[ent], r[seg[ent]])
        cols = self._col[rs.ring[ent]]
        own = self._col[rs.owners]
        has = own >= 0
        grad = np.empty((n, 3))
        for k in range(3):
            grad[:, k] = (np.bincount(cols, weights=contrib[:, k], minlength=n)
                          + np.bincount(own[has], weights=r[has, k], minlength=n))
        return r, grad.ravel()

    def restricted(self, X: np.ndarray) -> "Objective":
        """The same G with only the residuals that depend on an unknown; the rest become a constant.

        A residual r_i whose vertex and whole ring are fixed (anchors) does not
        change while the free vertices move: its share of eq. 3.21 is evaluated
        once at ``X`` and kept as :attr:`constant`. On the template (9.6k of
        13.4k vertices anchored) this leaves a third of the rings, so every
        evaluation and linearisation costs a third.
        """
        parts = self.split()
        if parts is None:
            return self
        live, dead = parts
        return live.with_constant(dead.with_constant(self.constant).value(X))

    def with_constant(self, constant: float) -> "Objective":
        """The same objective (sharing its arrays and Jacobian pattern) with another :attr:`constant`."""
        other = object.__new__(Objective)
        other.__dict__.update(self.__dict__)
        other.constant = float(constant)
        return other

    def linearise(self, X: np.ndarray):
        """Residual and the sparse Jacobian dr/dV' = (I' - dF)[:, free] (eq. 3.23)."""
        rs = self.rs
        F, blocks = kernels.evaluate(X, rs.owners, rs.ptr, rs.ring, rs.w, rs.b, jacobian=True, layout=self.layout)
        ent, n_diag, order, indices, indptr = self._csr_pattern()
        data = np.concatenate([-blocks[ent].ravel(), np.ones(n_diag)])[order]
        J = sp.csr_matrix((data, indices, indptr), shape=self._shape)
        return X[rs.owners] - F, J

    def split(self):
        """``(live, dead)`` objectives of :meth:`restricted` (constants 0), or None when all rings are live.

        Made on first use and kept with this objective (so with the encoding that keeps its
        ``full_objective``): it depends only on the rings and on which vertices are free.
        """
        if self._split is None:
            rs = self.rs
            live = self.free[rs.owners].copy()
            np.logical_or.at(live, self.layout[0], self.free[rs.ring])
            parts = None
            if not live.all():
                parts = (Objective(rs.subset(np.nonzero(live)[0]), self.free),
                         Objective(rs.subset(np.nonzero(~live)[0]), self.free))
                parts[0]._csr_pattern()
            self._split = (parts,)
        return self._split[0]


def line_search(obj: Objective, X, step, g0, *, halvings: int, gradient: list | None = None):
    """Bisection line search on alpha in {1, 1/2, ...}; returns (X, G, alpha), alpha 0 if none helps.

    Accepts the first alpha that lowers G (``halvings`` halvings at most), so an
    accepted step never raises G. With a list ``gradient``, the full step is
    evaluated with :meth:`Objective.gradient` (the same G) and, when it is
    accepted, its gradient is appended: the next step needs it, and one
    evaluation of the rings then serves both.
    """
    for k in range(halvings + 1):
        alpha = 0.5 ** k
        Xt = X.copy()
        Xt[obj.free_idx] += alpha * step
        if gradient is not None and k == 0:
            r, grad = obj.gradient(Xt)
            gt = obj.constant + 0.5 * float(np.einsum("ij,ij->", r, r))   # = obj.value(Xt)
        else:
            gt, grad = obj.value(Xt), None
        if gt < g0:
            if grad is not None:
                gradient.append(grad)
            return Xt, gt, alpha
    return X, g0, 0.0


def gauss_newton(obj: Objective, X, *, iterations: int, cg_iterations: int, cg_tol: float,
                 halvings: int, direct: bool = False, reuse_factorisation: bool = True,
                 refactor_steps: int = 1, secant_memory: int = 0, rel_tol: float = 0.0,
                 history: list | None = None, tol: float = 0.0):
    """Gauss-Newton iterations H delta = -J (eq. 3.24–3.25) with bisection line search.

    The linear system is solved by conjugate gradients (as in the dissertation),
    warm-started at zero and capped at ``cg_iterations``; ``direct=True`` uses a
    sparse LU factorisation of H; with ``reuse_factorisation`` the first
    ``refactor_steps`` steps refactor H and the later ones reuse the last
    factors (chord steps), otherwise H is refactored at every step (plain
    Gauss-Newton).

    With ``direct`` and ``secant_memory`` m > 0 the steps are limited-memory
    BFGS steps whose initial inverse Hessian is the Gauss-Newton one (the LU
    factors): the last m pairs (step, change of gradient) add the curvature
    that J^T J leaves out (the residual times the second derivatives of F,
    non-zero here because G does not reach 0). Plain Gauss-Newton then converges
    only linearly; the secant pairs make the later steps much better than
    chord steps at the cost of one linearisation and one LU solve each. Pairs
    without positive curvature are skipped, so every direction is a descent
    direction; when the line search finds no decrease along a secant
    direction, the memory is dropped and the Gauss-Newton direction is tried.

    Stops after ``iterations`` steps, when G <= ``tol``, when the line search
    finds no decrease, or when a step lowers G by at most ``rel_tol`` * G.
    G never increases: every accepted step lowers it.
    """
    g = obj.value(X)
    lu = None
    pairs: list = []                    # (s, y, 1 / y.s), oldest first
    prev = None                         # (X[free] before the last step, gradient there)
    carried: list = []                  # the gradient at X when the line search made it
    for it in range(iterations):
        if g <= tol:
            break
        refactor = direct and (lu is None or not reuse_factorisation or it < refactor_steps)
        if refactor or not direct:
            r, J = obj.linearise(X)
            grad = J.T @ r.ravel()
        elif carried:
            grad = carried.pop()
        else:
            r, grad = obj.gradient(X)       # chord and secant steps need no new J
        if direct and secant_memory > 0 and prev is not None:
            s_k = (X[obj.free_idx] - prev[0]).ravel()
            y_k = grad - prev[1]
            sy = float(s_k @ y_k)
            if sy > 1e-12 * np.linalg.norm(s_k) * np.linalg.norm(y_k):
                pairs.append((s_k, y_k, 1.0 / sy))
                del pairs[:-secant_memory]
        if refactor:
            H = (J.T @ J).tocsc()
            # H is symmetric positive definite: symmetric mode, no pivoting off the diagonal.
            lu = spla.splu(H, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options=dict(SymmetricMode=True))
        while True:
            if direct:
                # Later chord steps reuse older factors: exact gradient, older Hessian;
                # still a descent direction.
                delta = _lbfgs_direction(grad, pairs, lu.solve)
            else:
                H = (J.T @ J).tocsr()
                diag = H.diagonal()
                M = sp.diags(1.0 / np.where(diag > 0, diag, 1.0))
                delta, _ = spla.cg(H, -grad, rtol=cg_tol, maxiter=cg_iterations, M=M)
            # the next step reuses the factors (no new J): its gradient comes with the line search's G
            wants = direct and reuse_factorisation and it + 1 >= refactor_steps and it + 1 < iterations
            carried.clear()
            X_new, g_new, alpha = line_search(obj, X, delta.reshape(-1, 3), g, halvings=halvings,
                                              gradient=carried if wants else None)
            if alpha > 0.0 or not pairs:
                break
            pairs = []
        if alpha == 0.0:
            break
        if history is not None:
            history.append(g_new)
        prev = (X[obj.free_idx], grad)
        X, g_old, g = X_new, g, g_new
        if g_old - g <= rel_tol * g:
            break
    return X, g


def _lbfgs_direction(grad, pairs, solve_h0):
    """-H^-1 grad by the L-BFGS two-loop recursion with H0^-1 = ``solve_h0``; plain -H0^-1 grad without pairs."""
    q = -grad
    coef = []
    for s_k, y_k, rho in reversed(pairs):
        a = rho * float(s_k @ q)
        q = q - a * y_k
        coef.append(a)
    z = solve_h0(q)
    for (s_k, y_k, rho), a in zip(pairs, reversed(coef)):
        z = z + (a - rho * float(y_k @ z)) * s_k
    return z


def colour_classes(rs: RingSet, free: np.ndarray, n_vertices: int, seed: int = 0) -> list[np.ndarray]:
    """Split the free vertices into classes whose members share no residual (eq. 3.22 couples them).

    Two vertices conflict when some residual r_j depends on both (each is j or in
    ring(j)). Greedy vectorised colouring by random priorities (Luby-style).
    """
    seg = kernels.ring_layout(rs.ptr)[0]
    rows = np.concatenate([seg, np.arange(rs.owners.size)])
    cols = np.concatenate([rs.ring, rs.owners])
    inc = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(rs.owners.size, n_vertices))
    conflict = (inc.T @ inc).tocoo()
    off = conflict.row != conflict.col
    ci, cj = conflict.row[off], conflict.col[off]
    rng = np.random.default_rng(seed)
    prio = rng.permutation(n_vertices).astype(np.float64)
    left = free.copy()
    classes = []
    while left.any():
        p = np.where(left, prio, -1.0)
        # a vertex joins when it beats every uncoloured vertex it conflicts with
        nb_max = np.full(n_vertices, -1.0)
        np.maximum.at(nb_max, ci, p[cj])
        pick = left & (p > nb_max)
        classes.append(np.nonzero(pick)[0])
        left &= ~pick
    return classes


def gauss_seidel(obj: Objective, X, classes, *, sweeps: int, halvings: int, history: list | None = None):
    """Block Gauss-Seidel on eq. 3.22 = 0: each vertex takes its own 3x3 Gauss-Newton step.

    Members of one colour class are independent, so a class moves at once; the
    update of a class is accepted with a bisection line search so G never rises.
    """
    rs = obj.rs
    seg = obj.layout[0]
    g = obj.value(X)
    owner_of = np.full(X.shape[0], -1, dtype=np.int64)
    owner_of[rs.owners] = np.arange(rs.owners.size)
    for _ in range(sweeps):
        for cls in classes:
            F, blocks = kernels.evaluate(X, rs.owners, rs.ptr, rs.ring, rs.w, rs.b, jacobian=True,
                                         layout=obj.layout)
            r = X[rs.owners] - F
            in_cls = np.zeros(X.shape[0], dtype=bool)
            in_cls[cls] = True
            ent = np.nonzero(in_cls[rs.ring])[0]
            # gradient of eq. 3.22 and the 3x3 Gauss-Newton block for every member
            grad = np.zeros((X.shape[0], 3))
            Hd = np.zeros((X.shape[0], 3, 3))
            own = owner_of[cls]
            has = own >= 0
            grad[cls[has]] += r[own[has]]
            Hd[cls] += np.eye(3)
            np.add.at(grad, rs.ring[ent], -np.einsum("eji,ej->ei", blocks[ent], r[seg[ent]]))
            np.add.at(Hd, rs.ring[ent], np.einsum("eji,ejk->eik", blocks[ent], blocks[ent]))
            step = -np.linalg.solve(Hd[cls], grad[cls][:, :, None])[:, :, 0]
            for k in range(halvings + 1):
                Xt = X.copy()
                Xt[cls] += 0.5 ** k * step
                gt = obj.value(Xt)
                if gt < g:
                    X, g = Xt, gt
                    break
        if history is not None:
            history.append(g)
    return X, g


def similarity_fit(src: np.ndarray, dst: np.ndarray):
    """Least-squares similarity dst ~ s R src + t (Umeyama); returns (s, R, t)."""
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    A, B = src - mu_s, dst - mu_d
    U, S, Vt = np.linalg.svd(B.T @ A)
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(U @ Vt)) or 1.0
    R = U @ D @ Vt
    var = float(np.einsum("ij,ij->", A, A))
    s = float(np.trace(np.diag(S) @ D)) / var if var > 0 else 1.0
    return s, R, mu_d - s * (R @ mu_s)
