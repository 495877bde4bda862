"""Vectorised mean-value encoding of one-rings and the decoding map F_i (§3.5.2–3.5.3).

A *ring set* is a CSR list of one-rings: owner vertices ``owners`` (n,), ring
pointers ``ptr`` (n+1,) and neighbour indices ``ring`` (H,), each ring in
counter-clockwise order. Every function here works on all rings at once; the
only Python loops are over equations, never over vertices.

The projection-plane normal of eq. 3.9 is taken over the *closed* ring polygon
(for an open boundary ring the polygon is closed by the virtual edge from the
last neighbour back to the first). For a closed polygon the sum of eq. 3.9 does
not depend on the Laplacian centre l of eq. 3.10, which makes F_i exactly
invariant under rotation, translation and uniform scale. With the ring
counter-clockwise seen from outside, eq. 3.9 as written points *inward*; only
consistency matters, since b_ij (eq. 3.15) changes sign with it.
"""
from __future__ import annotations

import numpy as np

from ..errors import HumanModelError

#: Relative tolerances below which a ring is called degenerate.
_EPS_AREA = 1e-12
_EPS_LEN = 1e-9
_EPS_COS = 1e-12


def ring_layout(ptr: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per ring entry: its ring's local index, and the cyclic successor/predecessor entry.

    Returns
    -------
    seg, succ, pred : (H,) int64
    last : (H,) bool
        True at each ring's last entry (the wedge last -> first closes the ring).
    """
    lens = np.diff(ptr)
    seg = np.repeat(np.arange(lens.size), lens)
    pos = np.arange(int(ptr[-1])) - ptr[seg]
    L = lens[seg]
    succ = ptr[seg] + (pos + 1) % L
    pred = ptr[seg] + (pos - 1) % L
    return seg, succ, pred, pos == L - 1


def _segsum(values: np.ndarray, ptr: np.ndarray) -> np.ndarray:
    return np.add.reduceat(values, ptr[:-1], axis=0)


def _rowdot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays (np.cross without its axis handling)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def plane_normals(P: np.ndarray, ptr: np.ndarray, seg: np.ndarray, succ: np.ndarray, *, scale: bool = True):
    """Eq. 3.9–3.10: unnormalised Laplacian-mesh normal, its length and the ring scale (None without ``scale``)."""
    lens = np.diff(ptr)
    centre = _segsum(P, ptr) / lens[:, None]          # eq. 3.10
    Xc = P - centre[seg]
    a = _segsum(_cross(Xc[succ], Xc), ptr)            # eq. 3.9 numerator
    a_len = np.sqrt(_rowdot(a, a))
    scale2 = _segsum(_rowdot(Xc, Xc), ptr) / lens if scale else None
    return a, a_len, scale2


def encode_rings(X: np.ndarray, owners: np.ndarray, ptr: np.ndarray, ring: np.ndarray,
                 closed: np.ndarray, *, strict: bool = True):
    """Mean-value encoding (w_ij, b_ij) of every ring (eq. 3.9–3.16).

    Parameters
    ----------
    X : (V, 3) float64
        Vertex positions.
    owners : (n,) int64
        The encoded vertices.
    ptr : (n+1,) int64
        Ring pointers into ``ring``.
    ring : (H,) int64
        Neighbours, counter-clockwise.
    closed : (n,) bool
        False for open (boundary) rings.
    strict : bool
        Raise on the first degenerate ring; otherwise report them in ``valid``.

    Returns
    -------
    w : (H,) float64
        Mean-value weights (eq. 3.14), summing to 1 per ring with exact linear
        precision: sum_j w_ij v'_j = v'_i.
    b : (H,) float64
        Normal components (eq. 3.15–3.16).
    valid : (n,) bool
        False for degenerate rings (their w, b are zero).

    Notes
    -----
    The tangent of each half angle uses the robust half-angle forms
    ``tan(a/2) = 2A / (r r' + D) = (r r' - D) / (2A)`` (technical-notes §3), picking
    the one whose denominator cannot cancel. For an open ring the virtual
    closing wedge is left out (it is not a face) and the weights are then moved
    by the smallest change that restores partition of unity and linear
    precision; this keeps them intrinsic, so F_i stays similarity-invariant and
    reproduces the vertex exactly.
    """
    seg, succ, pred, last = ring_layout(ptr)
    P = X[ring]
    vi = X[owners]
    a, a_len, scale2 = plane_normals(P, ptr, seg, succ)
    ok = (a_len > _EPS_AREA * scale2) & (np.diff(ptr) >= 2)
    n = a / np.where(a_len > 0, a_len, 1.0)[:, None]
    d = -_segsum(_rowdot(P, n[seg]), ptr) / np.diff(ptr)                 # eq. 3.11
    Pp = P - (d[seg] + _rowdot(P, n[seg]))[:, None] * n[seg]             # eq. 3.13
    vip = vi - (d + _rowdot(vi, n))[:, None] * n                         # eq. 3.12
    D = Pp - vip[seg]
    r = np.linalg.norm(D, axis=1)
    scale = np.sqrt(scale2)
    ok &= np.minimum.reduceat(r, ptr[:-1]) > _EPS_LEN * scale
    Dn = D[succ]
    twoA = _rowdot(np.cross(D, Dn), -n[seg])
    dot = _rowdot(D, Dn)
    rr = r * r[succ]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dot >= 0, twoA / (rr + dot), (rr - dot) / twoA)     # tan(alpha/2)
        t = np.where(last & ~closed[seg], 0.0, t)
        wp = (t[pred] + t) / r                                           # eq. 3.14, w'_ij
    wsum = _segsum(wp, ptr)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = wp / wsum[seg]
    finite = np.isfinite(w)
    ok &= np.logical_and.reduceat(finite, ptr[:-1]) & (np.abs(wsum) > 0)
    w = np.where(ok[seg] & finite, w, 0.0)
    opened = np.nonzero(~closed & ok)[0]
    if opened.size:
        w = _restore_linear_precision(w, D, n, ptr, seg, opened, scale)
    # eq. 3.15-3.16
    e = vi[seg] - P
    e_len = np.linalg.norm(e, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = _rowdot(e, n[seg]) / e_len
        sin2 = 1.0 - c * c
        ok &= np.logical_and.reduceat(sin2 > _EPS_COS, ptr[:-1])
        b = np.where(ok[seg], c / np.sqrt(np.maximum(sin2, _EPS_COS)), 0.0)
    w = np.where(ok[seg], w, 0.0)
    if strict and not ok.all():
        bad = int(np.nonzero(~ok)[0][0])
        raise HumanModelError(
            f"vertex {int(owners[bad])} has a degenerate one-ring (ring {ring[ptr[bad]:ptr[bad + 1]].tolist()}): "
            "its projected neighbours coincide with it, are collinear, or an edge is parallel to the plane "
            "normal; expected a ring that spans a plane around the vertex")
    return w, b, ok


def _restore_linear_precision(w, D, n, ptr, seg, rows, scale):
    """Smallest change of w on open rings so that sum w = 1 and sum w D = 0."""
    # In-plane frame per ring; D is already in the plane.
    nr = n[rows]
    helper = np.where(np.abs(nr[:, [0]]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    e1 = np.zeros_like(n)
    e1[rows] = np.cross(nr, helper)
    e1[rows] /= np.linalg.norm(e1[rows], axis=1)[:, None]
    e2 = np.cross(n, e1)
    sel = np.isin(seg, rows)
    ent = np.nonzero(sel)[0]
    s = seg[ent]
    A = np.stack([np.ones(ent.size), _rowdot(D[ent], e1[s]) / scale[s], _rowdot(D[ent], e2[s]) / scale[s]], axis=1)
    local_ptr = np.concatenate([[0], np.cumsum(np.diff(ptr)[rows])])
    M = np.add.reduceat(A[:, :, None] * A[:, None, :], local_ptr[:-1], axis=0)
    rhs = np.array([1.0, 0.0, 0.0]) - np.add.reduceat(A * w[ent, None], local_ptr[:-1], axis=0)
    lam = np.linalg.solve(M, rhs[:, :, None])[:, :, 0]
    lam_ent = np.repeat(lam, np.diff(local_ptr), axis=0)
    w = w.copy()
    w[ent] += _rowdot(A, lam_ent)
    return w


def evaluate(X: np.ndarray, owners: np.ndarray, ptr: np.ndarray, ring: np.ndarray,
             w: np.ndarray, b: np.ndarray, *, jacobian: bool = False, layout=None):
    """Decode every ring: F_i(V) of eq. 3.19, optionally with its analytic derivatives.

    F_i = c_i + h_i n_i with c_i = sum_j w_ij v_j and
    h_i = sum_j w_ij b_ij ||N_i (c_i - v_j)|| (eq. 3.17–3.20 rearranged; the
    projected vertex of eq. 3.17 is N_i c_i up to the plane offset).

    Parameters
    ----------
    X : (V, 3) float64
        Current vertex positions.
    owners, ptr, ring, w, b
        A ring set and its encoding (see :func:`encode_rings`).
    jacobian : bool
        Also return dF_i/dv_j for every ring entry.

    Returns
    -------
    F : (n, 3) float64
    blocks : (H, 3, 3) float64, only with ``jacobian``
        ``blocks[e] = dF_i / dv_{ring[e]}`` (F_i does not depend on v_i itself).
    """
    seg, succ, pred, _ = layout if layout is not None else ring_layout(ptr)
    P = X[ring]
    c = _segsum(w[:, None] * P, ptr)
    a, a_len, _ = plane_normals(P, ptr, seg, succ, scale=False)
    n = a / a_len[:, None]
    nn = n[seg]
    e = c[seg] - P
    ne = _rowdot(nn, e)
    q = e - ne[:, None] * nn
    s = np.sqrt(_rowdot(q, q))
    wb = w * b
    h = _segsum(wb * s, ptr)
    F = c + h[:, None] * n                                               # eq. 3.19
    if not jacobian:
        return F
    qh = q / np.where(s > 0, s, 1.0)[:, None]
    Q = _segsum(wb[:, None] * qh, ptr)
    R = _segsum((wb * ne)[:, None] * qh, ptr)
    tk = P[succ] - P[pred]
    inv_a = (1.0 / a_len)[seg]
    grad_h = w[:, None] * (Q[seg] - b[:, None] * qh) - _cross(R[seg], tk) * inv_a[:, None]
    # dn/dv_k = N [t_k]_x / |a| (derivative of eq. 3.9 normalised), N = I - n n^T, and
    # n^T [t]_x = (n x t)^T, so h dn/dv_k = (h/|a|) ([t_k]_x - n (n x t_k)^T): the block is
    # (h/|a|) [t_k]_x + n (grad_h - (h/|a|) n x t_k)^T + w I, built without 3x3 products.
    ha = h[seg] * inv_a
    tks = tk * ha[:, None]
    blocks = nn[:, :, None] * (grad_h - _cross(nn, tks))[:, None, :]
    blocks[:, 0, 1] -= tks[:, 2]
    blocks[:, 0, 2] += tks[:, 1]
    blocks[:, 1, 0] += tks[:, 2]
    blocks[:, 1, 2] -= tks[:, 0]
    blocks[:, 2, 0] -= tks[:, 1]
    blocks[:, 2, 1] += tks[:, 0]
    blocks[:, 0, 0] += w
    blocks[:, 1, 1] += w
    blocks[:, 2, 2] += w
    return F, blocks
