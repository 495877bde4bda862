"""One-rings of a polygon mesh in cyclic order (the connectivity that §3.5.2 encodes).

Conventions
-----------
Meshes arrive in Blender's polygon layout: ``face_vertex_counts`` (F,) holds each
face's corner count (``loop_total``) and ``face_vertices`` (sum of counts,) the
corner vertex indices, counter-clockwise when the face is seen from outside.
Faces may be triangles, quads or larger polygons; nothing is triangulated.

The one-ring of an interior vertex i is the list of its edge neighbours ordered
counter-clockwise around the outward normal (dissertation §3.5.2: "enumerated
counter-clockwise around v_i"). Inside face ``(i, a, ..., c)`` the ring steps
from ``a`` (the corner after i) to ``c`` (the corner before i); the next face
around i is the one holding the half-edge ``i -> c``. A boundary vertex has an
*open* ring made of every other vertex of its faces in fan order: it starts at
the neighbour across the boundary edge leaving i and ends at the neighbour across
the boundary edge entering i. (For triangles this is the edge ring; for quads it
adds each face's far corner, so that a quad-grid corner still spans a plane.)
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import HumanModelError


@dataclasses.dataclass(frozen=True)
class Rings:
    """Cyclically ordered one-rings of every vertex, stored as CSR.

    Attributes
    ----------
    ptr : (V+1,) int64
        Ring of vertex i is ``idx[ptr[i]:ptr[i+1]]``.
    idx : (H,) int64
        Neighbour vertex indices, counter-clockwise around the outward normal.
    closed : (V,) bool
        False for boundary vertices (open ring, first and last neighbours lie
        across boundary edges).
    """

    ptr: np.ndarray
    idx: np.ndarray
    closed: np.ndarray


def validate_polygons(n_vertices: int, face_vertex_counts, face_vertices) -> tuple[np.ndarray, np.ndarray]:
    """Check the polygon layout and return it as int64 arrays.

    Raises
    ------
    HumanModelError
        If counts are below 3, the corner list has the wrong length, or a
        corner index is out of range.
    """
    counts = np.asarray(face_vertex_counts, dtype=np.int64).ravel()
    corners = np.asarray(face_vertices, dtype=np.int64).ravel()
    if counts.size == 0:
        raise HumanModelError("the mesh has no faces; expected at least one polygon")
    if counts.min() < 3:
        bad = int(np.argmin(counts))
        raise HumanModelError(f"face {bad} has {int(counts[bad])} corners; expected at least 3")
    if int(counts.sum()) != corners.size:
        raise HumanModelError(
            f"face_vertices has {corners.size} entries but face_vertex_counts sums to {int(counts.sum())}")
    if corners.min() < 0 or corners.max() >= n_vertices:
        raise HumanModelError(f"face_vertices holds indices outside [0, {n_vertices})")
    return counts, corners


def corner_neighbours(counts: np.ndarray, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For every face corner, the next and the previous corner's vertex in its face."""
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    local = np.arange(corners.size) - starts
    size = np.repeat(counts, counts)
    nxt = corners[starts + (local + 1) % size]
    prv = corners[starts + (local - 1) % size]
    return nxt, prv


def build_rings(n_vertices: int, counts: np.ndarray, corners: np.ndarray, *,
                allow_isolated: bool = False) -> Rings:
    """Order every vertex's edge neighbours counter-clockwise (vectorised).

    Raises
    ------
    HumanModelError
        Naming the vertex, when a vertex is in no face, when two faces hold the
        same directed edge (inconsistent winding or a non-manifold edge), or
        when the faces around a vertex do not form one fan (non-manifold vertex).
    """
    nxt, prv = corner_neighbours(counts, corners)
    vert = corners
    V = n_vertices
    key_out = vert * V + nxt            # directed half-edge vert -> nxt
    order = np.argsort(key_out, kind="stable")
    sorted_keys = key_out[order]
    dup = np.nonzero(sorted_keys[1:] == sorted_keys[:-1])[0]
    if dup.size:
        k = sorted_keys[dup[0]]
        raise HumanModelError(
            f"vertex {int(k // V)}: the directed edge {int(k // V)}->{int(k % V)} belongs to two faces; "
            "expected a manifold mesh with consistent counter-clockwise winding")
    valence = np.bincount(vert, minlength=V)
    if valence.min() == 0 and not allow_isolated:
        raise HumanModelError(f"vertex {int(np.argmin(valence))} belongs to no face; expected every vertex in a face")
    # Successor corner around the same vertex: the corner whose outgoing edge is vert -> prv.
    key_succ = vert * V + prv
    pos = np.searchsorted(sorted_keys, key_succ)
    pos_c = np.minimum(pos, sorted_keys.size - 1)
    has_succ = sorted_keys[pos_c] == key_succ
    succ = np.where(has_succ, order[pos_c], -1)
    has_pred = np.zeros(corners.size, dtype=bool)
    has_pred[succ[has_succ]] = True
    # Each vertex's walk starts at a corner with no predecessor (boundary) or at its first corner.
    by_vert = np.argsort(vert, kind="stable")
    cptr = np.zeros(V + 1, dtype=np.int64)
    cptr[1:] = np.cumsum(valence)
    start = by_vert[np.minimum(cptr[:-1], corners.size - 1)]
    open_starts = np.nonzero(~has_pred)[0]
    n_open = np.bincount(vert[open_starts], minlength=V)
    if n_open.max() > 1:
        bad = int(np.argmax(n_open))
        raise HumanModelError(f"vertex {bad} joins {int(n_open[bad])} separate fans of faces; "
                              "expected a manifold vertex (one fan)")
    start[vert[open_starts]] = open_starts
    closed = n_open == 0
    # Walk all fans in lock-step, one corner per step, recording the corner order.
    ordered = np.full(corners.size, -1, dtype=np.int64)
    cur = start.copy()
    for step in range(int(valence.max())):
        live = np.nonzero(step < valence)[0]
        if live.size == 0:
            break
        c = cur[live]
        if np.any(c < 0):
            bad = int(live[np.nonzero(c < 0)[0][0]])
            raise HumanModelError(f"vertex {bad}: its faces do not form one fan; expected a manifold vertex")
        ordered[cptr[live] + step] = c
        cur[live] = succ[c]
    # A closed fan must come back to its start; otherwise corners were skipped.
    back = closed & (cur != start)
    if np.any(back):
        bad = int(np.nonzero(back)[0][0])
        raise HumanModelError(f"vertex {bad} joins separate fans of faces; expected a manifold vertex (one fan)")
    # Interior vertex: its edge neighbours. Boundary vertex: every other vertex of its
    # faces, in fan order (for triangles the same thing; for quads it adds the far
    # corner, without which a quad-grid corner vertex would have a two-vertex ring).
    fsize = np.repeat(counts, counts)[ordered]
    cvert = vert[ordered]
    emit = np.where(closed[cvert], 1, fsize - 2)
    is_last = np.zeros(corners.size, dtype=bool)
    is_last[cptr[1:][valence > 0] - 1] = True
    emit = emit + (is_last & ~closed[cvert])
    ring_len = np.bincount(cvert, weights=emit, minlength=V).astype(np.int64)
    rptr = np.zeros(V + 1, dtype=np.int64)
    rptr[1:] = np.cumsum(ring_len)
    src = np.repeat(ordered, emit)
    offs = np.arange(src.size) - np.repeat(np.cumsum(emit) - emit, emit)
    fstart = np.repeat(np.cumsum(counts) - counts, counts)
    local = ordered_local = (np.arange(corners.size) - fstart)
    idx = corners[fstart[src] + (local[src] + 1 + offs) % np.repeat(counts, counts)[src]]
    del ordered_local
    owner = np.repeat(np.arange(V), ring_len)
    pair = np.sort(owner * V + idx)
    rep = np.nonzero(pair[1:] == pair[:-1])[0]
    if rep.size:
        bad = int(pair[rep[0]] // V)
        raise HumanModelError(f"vertex {bad} meets neighbour {int(pair[rep[0]] % V)} twice in its one-ring; "
                              "expected a manifold vertex (one fan)")
    return Rings(ptr=rptr, idx=idx, closed=closed)
