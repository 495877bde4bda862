"""Multi-resolution hierarchy of half-edge collapses over the anchors (§3.5.4).

Non-anchor vertices are removed by half-edge collapses ``r -> u`` (r disappears,
u stays where it is) until no collapse is left, ideally leaving only a base mesh
over the anchors. Collapses are made in *rounds*: each round takes, cheapest
first, at most ``round_fraction`` of the vertices whose collapse regions (all
faces around r and around u) do not touch each other, so that the whole round
can be split back at once, vectorised, during decoding. The cost of a collapse
mixes volume preservation (the volume swept by moving r to u, after Lindstrom
and Turk) with minimal-angle maximisation (the smallest angle of the triangles
fanned around u). Before a round is applied, the mean-value encoding of every
vertex of the current mesh is computed: the removed vertices' entries are what
the vertex splits decode with, the rest is the mesh's own G used by the
dissertation's intermediate Gauss-Newton steps.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from . import kernels, topology


@dataclasses.dataclass(frozen=True)
class RingSet:
    """A CSR list of encoded one-rings (see :mod:`.kernels`).

    Attributes
    ----------
    owners : (n,) int64
        Encoded vertices (global indices).
    ptr : (n+1,) int64
    ring : (H,) int64
        Neighbours (global indices), counter-clockwise.
    w, b : (H,) float64
        Mean-value weights (eq. 3.14) and normal components (eq. 3.15).
    """

    owners: np.ndarray
    ptr: np.ndarray
    ring: np.ndarray
    w: np.ndarray
    b: np.ndarray

    def subset(self, rows: np.ndarray) -> "RingSet":
        """The rings of local rows ``rows`` (indices into ``owners``)."""
        lens = np.diff(self.ptr)[rows]
        ptr = np.zeros(rows.size + 1, dtype=np.int64)
        ptr[1:] = np.cumsum(lens)
        ent = np.repeat(self.ptr[rows], lens) + (np.arange(int(ptr[-1])) - np.repeat(ptr[:-1], lens))
        return RingSet(self.owners[rows], ptr, self.ring[ent], self.w[ent], self.b[ent])


def encode_mesh(X, counts, corners, *, strict: bool, allow_isolated: bool = False, free=None):
    """Encode every vertex that has faces; return (RingSet, Rings, valid mask).

    With ``free`` (V,) bool, only rings that depend on a free vertex (the vertex
    or a neighbour is free) are encoded: the others are constants of G.
    """
    rings = topology.build_rings(X.shape[0], counts, corners, allow_isolated=allow_isolated)
    lens = np.diff(rings.ptr)
    use = lens > 0
    if free is not None:
        own = np.repeat(np.arange(X.shape[0]), lens)
        dep = free.copy()
        np.logical_or.at(dep, own, free[rings.idx])
        use &= dep
    owners = np.nonzero(use)[0]
    full = RingSet(np.arange(X.shape[0]), rings.ptr, rings.idx, rings.idx * 0.0, rings.idx * 0.0)
    sub = full.subset(owners) if free is not None else RingSet(owners, np.concatenate([[0], np.cumsum(lens[owners])]),
                                                               rings.idx, None, None)
    w, b, ok = kernels.encode_rings(X, owners, sub.ptr, sub.ring, rings.closed[owners], strict=strict)
    rs = RingSet(owners, sub.ptr, sub.ring, w, b)
    return rs, rings, ok


def _collapse_costs(X, rs: RingSet, closed, edge_mask, candidate, *, angle_weight, scale):
    """Cost of every half-edge collapse r -> ring entry (inf when it would fold or degenerate).

    Only rows with ``candidate`` true are evaluated; the rest cost inf.
    """
    full_size = rs.ring.size
    rows = np.nonzero(candidate)[0]
    if rows.size == 0:
        return np.full(full_size, np.inf)
    sub = rs.subset(rows)
    ent_map = np.repeat(rs.ptr[rows], np.diff(sub.ptr)) + (np.arange(sub.ring.size) - np.repeat(sub.ptr[:-1], np.diff(sub.ptr)))
    edge_mask = edge_mask[ent_map]
    closed = closed[rows]
    rs = sub
    seg, succ, pred, last = kernels.ring_layout(rs.ptr)
    lens = np.diff(rs.ptr)
    r_pos = X[rs.owners][seg]
    P = X[rs.ring]
    real = ~(last & ~closed[seg])                       # wedge k -> k+1 is a face wedge
    wedge_area = np.cross(P - r_pos, P[succ] - r_pos) * real[:, None]
    S = np.add.reduceat(wedge_area, rs.ptr[:-1], axis=0)
    # Pair every candidate entry e (target u) with every wedge k of the same ring.
    L = lens[seg]
    pe = np.repeat(np.arange(seg.size), L)
    pk = rs.ptr[seg][pe] + (np.arange(pe.size) - np.repeat(np.cumsum(L) - L, L))
    u = P[pe]
    a, c = P[pk], P[succ[pk]]
    touches = (pk == pe) | (succ[pk] == pe) | ~real[pk]
    n_old = np.cross(a - r_pos[pe], c - r_pos[pe])
    n_new = np.cross(a - u, c - u)
    flip = (np.einsum("ij,ij->i", n_old, n_new) <= 0) & ~touches

    def angle(p, q, o):
        v1, v2 = p - o, q - o
        cs = np.einsum("ij,ij->i", v1, v2) / np.maximum(np.linalg.norm(v1, axis=1) * np.linalg.norm(v2, axis=1), 1e-300)
        return np.arccos(np.clip(cs, -1, 1))
    tri_min = np.minimum(np.minimum(angle(a, c, u), angle(u, c, a)), angle(a, u, c))
    tri_min = np.where(touches, np.pi, tri_min)
    starts = np.cumsum(L) - L                           # pairs are grouped by candidate entry
    bad = np.logical_or.reduceat(flip | (tri_min < np.deg2rad(1.0)), starts)
    min_angle = np.minimum.reduceat(tri_min, starts)
    vol = np.abs(np.einsum("ij,ij->i", P - r_pos, S[seg])) / 6.0
    cost = np.cbrt(vol) / scale + angle_weight * np.maximum(0.0, 1.0 - min_angle / (np.pi / 3))
    cost = np.where(bad | ~edge_mask, np.inf, cost)
    # A boundary vertex may only slide along its boundary: to its first or last neighbour.
    pos = np.arange(seg.size) - rs.ptr[seg]
    on_boundary_edge = (pos == 0) | (pos == lens[seg] - 1)
    cost = np.where(~closed[seg] & ~on_boundary_edge, np.inf, cost)
    out = np.full(full_size, np.inf)
    out[ent_map] = cost
    return out


def _vertex_faces(n_vertices, counts, corners):
    face_of = np.repeat(np.arange(counts.size), counts)
    order = np.argsort(corners, kind="stable")
    ptr = np.zeros(n_vertices + 1, dtype=np.int64)
    ptr[1:] = np.cumsum(np.bincount(corners, minlength=n_vertices))
    return ptr, face_of[order]


def build(X, counts, corners, anchors, *, round_fraction: float, angle_weight: float, min_round: int = 1):
    """Simplify the mesh round by round; return the per-round encodings.

    Returns
    -------
    rounds : list of (RingSet, removed)
        For round t: the encoding of mesh_t (the mesh before round t), and the
        local rows (into that RingSet) of the vertices removed in round t.
    base_present : (V,) bool
        Vertices of the base mesh (anchors and any vertex that could not go).
    """
    V = X.shape[0]
    is_anchor = np.zeros(V, dtype=bool)
    is_anchor[anchors] = True
    present = np.ones(V, dtype=bool)
    quota = max(min_round, int(np.ceil(round_fraction * V)))
    scale = float(np.mean(np.linalg.norm(X[corners] - X[topology.corner_neighbours(counts, corners)[0]], axis=1)))
    rounds = []
    while True:
        rs, rings, ok = encode_mesh(X, counts, corners, strict=False, allow_isolated=True, free=~is_anchor)
        # A ring that degenerates in a coarse mesh is left out of that mesh's G and
        # its vertex is not collapsed in this round.
        rs = rs.subset(np.nonzero(ok)[0])
        ok = np.ones(rs.owners.size, dtype=bool)
        closed_local = rings.closed[rs.owners]
        seg = kernels.ring_layout(rs.ptr)[0]
        # Closed rings hold edge neighbours only; open (face-link) rings may hold far corners.
        edge_mask = closed_local[seg].copy()
        look = np.nonzero(~edge_mask)[0]
        if look.size:
            nxt, _ = topology.corner_neighbours(counts, corners)
            key = np.unique(np.concatenate([corners * V + nxt, nxt * V + corners]))
            ekey = rs.owners[seg[look]] * V + rs.ring[look]
            edge_mask[look] = key[np.minimum(np.searchsorted(key, ekey), key.size - 1)] == ekey
        cand_rows = ok & ~is_anchor[rs.owners]
        cost = _collapse_costs(X, rs, closed_local, edge_mask, cand_rows, angle_weight=angle_weight, scale=scale)
        best = np.full(rs.owners.size, np.inf)
        np.minimum.at(best, seg, cost)
        rows = np.nonzero(np.isfinite(best))[0]
        if rows.size == 0:
            break
        rows = rows[np.argsort(best[rows], kind="stable")]
        # arg-best entry per row
        is_best = np.isfinite(cost) & (cost == best[seg])
        best_entry = np.full(rs.owners.size, -1)
        best_entry[seg[is_best][::-1]] = np.nonzero(is_best)[0][::-1]
        vf_ptr, vf = _vertex_faces(V, counts, corners)
        fstart = np.cumsum(counts) - counts
        # Every vertex's face neighbourhood (all corners of its faces), as CSR.
        fsz = counts[vf]
        nb_ptr = np.zeros(V + 1, dtype=np.int64)
        nb_ptr[1:] = np.cumsum(np.bincount(np.repeat(np.arange(V), np.diff(vf_ptr)), weights=fsz, minlength=V))
        nb = corners[np.repeat(fstart[vf], fsz) + (np.arange(int(fsz.sum())) - np.repeat(np.cumsum(fsz) - fsz, fsz))]
        tri_face = counts == 3
        blocked = np.zeros(V, dtype=bool)
        target = np.arange(V)
        removed_rows = []
        edge_nb = {}

        def edge_ring(v):
            if v not in edge_nb:
                lv = np.searchsorted(rs.owners, v)
                ent = np.arange(rs.ptr[lv], rs.ptr[lv + 1])
                edge_nb[v] = set(rs.ring[ent[edge_mask[ent]]].tolist())
            return edge_nb[v]

        for row in rows.tolist():
            r = int(rs.owners[row])
            u = int(rs.ring[best_entry[row]])
            if blocked[r] or blocked[u]:
                continue
            region_r = nb[nb_ptr[r]:nb_ptr[r + 1]]
            region_u = nb[nb_ptr[u]:nb_ptr[u + 1]]
            if blocked[region_r].any() or blocked[region_u].any():
                continue
            faces_r = vf[vf_ptr[r]:vf_ptr[r + 1]]
            # Link condition: every common edge neighbour must close a triangle r, u, x.
            common = edge_ring(r) & edge_ring(u)
            shared_tris = [set(corners[fstart[f]:fstart[f] + 3].tolist()) for f in faces_r[tri_face[faces_r]]]
            shared_tris = [t for t in shared_tris if u in t]
            if any(not any(x in t for t in shared_tris) for x in common):
                continue
            if any(len(edge_ring(x)) <= 3 for t in shared_tris for x in t - {r, u}):
                continue
            if len(edge_ring(u)) + len(edge_ring(r)) - 2 - len(common) < 3:
                continue
            blocked[region_r] = True
            blocked[region_u] = True
            target[r] = u
            removed_rows.append(row)
            if len(removed_rows) >= quota:
                break
        if not removed_rows:
            break
        removed_rows = np.array(sorted(removed_rows), dtype=np.int64)
        rounds.append((rs, removed_rows))
        # Apply the round: replace r by u, drop the corner that became a repeat, drop slivers.
        present[rs.owners[removed_rows]] = False
        mapped = target[corners]
        face_of = np.repeat(np.arange(counts.size), counts)
        prev_idx = np.arange(corners.size) - 1
        prev_idx[fstart] = fstart + counts - 1
        keep = mapped != mapped[prev_idx]
        new_counts = np.bincount(face_of[keep], minlength=counts.size)
        keep &= (new_counts >= 3)[face_of]
        corners = mapped[keep]
        counts = new_counts[new_counts >= 3]
        if not (present & ~is_anchor).any():
            break
    return rounds, present
