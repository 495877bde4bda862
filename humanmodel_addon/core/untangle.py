"""Regular results on any topology: faces turned inside out and stretched edges smoothed away (issue 20).

The reshaping moves a template's vertices by anchors, a depth fit and a body
prior; where neighbouring vertices are moved by different amounts at a scale
finer than the template's faces (a nipple's millimetre faces pushed onto the
depth image, a limb's rim anchors pulled one way and its inside another), a
face can turn inside out or an edge stretch into a spike. This stage finds
those faces and edges against the template and replaces the displacement
``deformed - rest`` of a few rings of vertices around them by the harmonic
interpolation of the displacement around that patch (a Laplace equation on
the mesh's edges weighted by their inverse rest length, the patch's border
held). The template's own detail inside
the patch is kept, only the disagreeing motion is smoothed; vertices outside
the patches do not move. If a patch is still bad it grows, up to
``max_rounds`` times. A patch that grows over a whole loose piece (a
mannequin's separate primitives) has no border to interpolate from: the piece
is moved by its least-squares affine map from rest to deformed instead (its
similarity when that map would turn it inside out or stretch it unevenly).

Works on any manifold or non-manifold triangle soup: it needs only the
triangles. Coordinates are whatever the caller uses (template space, metres).
"""
from __future__ import annotations

import dataclasses
import threading

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla



@dataclasses.dataclass(frozen=True)
class UntangleParams:
    """When a face or an edge is bad, and how far the smoothing reaches.

    Attributes
    ----------
    max_edge_ratio : float
        An edge is stretched when its length ratio (deformed / rest) exceeds
        this many times the median ratio of all edges (the median takes out
        the person's size); the rigs bench's goal is 3, this stays below it.
    min_edge_ratio : float
        ... or falls below this many times the median (a collapsed edge).
    rings : int
        One-rings added around the bad faces' and edges' vertices to make the patch.
    max_rounds : int
        Patches still bad after smoothing grow by ``rings`` more rings, at most this many times.
    passes : int
        Faces still bad after the last round: the stage starts again from the smoothed result with fresh
        patches of ``rings`` rings around them, at most this many passes in all. (Growing the patches further
        instead reaches a whole hand, whose displacement the interpolation from the forearm around it cannot
        give: on the evaluation participant with faces left turned between its left fingers, 12 rounds moved
        the hand by 26 cm; a second pass of 6 rounds turned 6 of its 8 faces back, moving no vertex by more
        than 6 mm.)
    """

    max_edge_ratio: float = 2.5
    min_edge_ratio: float = 0.1
    rings: int = 2
    max_rounds: int = 6
    passes: int = 2


@dataclasses.dataclass(frozen=True)
class Untangled:
    """The smoothed result and what was wrong before and after.

    Attributes
    ----------
    vertices : (V, 3) float64
    smoothed : (S,) int64
        Vertices whose displacement was replaced.
    flipped_before, flipped_after : int
        Faces turned against the rest mesh's orientation.
    edge_ratio_before, edge_ratio_after : float
        Largest edge-length ratio over the median ratio.
    """

    vertices: np.ndarray
    smoothed: np.ndarray
    flipped_before: int
    flipped_after: int
    edge_ratio_before: float
    edge_ratio_after: float


def unique_edges(triangles: np.ndarray) -> np.ndarray:
    """(E, 2) int64 sorted vertex pairs of the triangles' edges, each once."""
    t = np.asarray(triangles, np.int64)
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    n = int(e.max()) + 1 if len(e) else 1
    key = np.unique(e[:, 0] * n + e[:, 1])  # one integer per edge: a 1-D unique, far faster than rows
    return np.stack([key // n, key % n], axis=1)


def _normals(v: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])


def regularity(rest: np.ndarray, deformed: np.ndarray, triangles: np.ndarray, *,
               edges: np.ndarray | None = None) -> tuple[float, int]:
    """(largest edge-length ratio deformed / rest over the median ratio, faces turned inside out).

    The rigs bench's spike and flip measures (issue 20: goals ≤ 3 and 0).
    ``edges`` (:func:`unique_edges` of the triangles) saves finding them again.
    """
    rest, deformed = np.asarray(rest, np.float64), np.asarray(deformed, np.float64)
    edges = unique_edges(triangles) if edges is None else edges
    flipped, ratio = _Measure(rest, triangles, edges)(deformed)
    return float(np.nanmax(ratio)), int(flipped.sum())


class _Measure:
    """The rest mesh's normals and edge lengths, kept for measuring many deformed copies."""

    def __init__(self, rest: np.ndarray, triangles: np.ndarray, edges: np.ndarray):
        self.triangles, self.edges = np.asarray(triangles, np.int64), edges
        self.n0 = _normals(rest, self.triangles)
        self.big = np.linalg.norm(self.n0, axis=1) > 1e-12
        self.l0 = np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1)
        self.ok = self.l0 > 1e-9

    def __call__(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T,) flipped triangles, (E,) edge ratios over their median (NaN for zero-length rest edges)."""
        flipped = self.big & (np.einsum("ij,ij->i", self.n0, _normals(v, self.triangles)) < 0)
        ratio = np.full(len(self.edges), np.nan)
        e = self.edges[self.ok]
        ratio[self.ok] = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1) / self.l0[self.ok]
        return flipped, ratio / np.nanmedian(ratio)


def _bad_vertices(flipped: np.ndarray, ratio: np.ndarray, measure: _Measure, params: UntangleParams,
                  n_vertices: int) -> np.ndarray:
    bad = np.zeros(n_vertices, bool)
    bad[measure.triangles[flipped].ravel()] = True
    with np.errstate(invalid="ignore"):
        wrong = (ratio > params.max_edge_ratio) | (ratio < params.min_edge_ratio)
    bad[measure.edges[wrong].ravel()] = True
    return bad


def _grow(mask: np.ndarray, adjacency: sp.csr_matrix, rings: int) -> np.ndarray:
    out = mask.copy()
    for _ in range(rings):
        out = out | (adjacency @ out.astype(np.float64) > 0)
    return out


def _bordered(patch: np.ndarray, adjacency: sp.csr_matrix) -> np.ndarray:
    """``patch`` less its connected pieces that touch no vertex outside it."""
    from scipy.sparse.csgraph import connected_components

    inside = np.flatnonzero(patch)
    if len(inside) == 0:
        return patch
    _, label = connected_components(adjacency[inside][:, inside], directed=False)
    touches = np.asarray(adjacency[inside][:, np.flatnonzero(~patch)].sum(axis=1)).ravel() > 0
    keep = np.isin(label, np.unique(label[touches]))
    out = np.zeros_like(patch)
    out[inside[keep]] = True
    return out


#: A loose part's least-squares affine map is used when it keeps orientation and stretches no direction more
#: than this many times another; else its similarity (rotation, uniform scale, translation).
MAX_AFFINE_ANISOTROPY = 2.0


def _mapped_parts(rest: np.ndarray, deformed: np.ndarray, parts: np.ndarray, adjacency: sp.csr_matrix) -> np.ndarray:
    """The vertices of ``parts`` (a mask of whole loose pieces) moved by each piece's best affine map (or
    similarity) from rest to deformed: (P, 3), in ``np.flatnonzero(parts)`` order."""
    from scipy.sparse.csgraph import connected_components

    from .mean_value.decoding import similarity_fit

    idx = np.flatnonzero(parts)
    _, label = connected_components(adjacency[idx][:, idx], directed=False)
    out = np.empty((len(idx), 3))
    for k in np.unique(label):
        sel = label == k
        src, dst = rest[idx[sel]], deformed[idx[sel]]
        h = np.column_stack([src, np.ones(len(src))])
        a = np.linalg.lstsq(h, dst, rcond=None)[0] if len(src) >= 4 else None
        sv = np.linalg.svd(a[:3].T, compute_uv=False) if a is not None else None
        if a is not None and np.linalg.det(a[:3].T) > 0 and sv[-1] > 0 and sv[0] / sv[-1] <= MAX_AFFINE_ANISOTROPY:
            out[sel] = h @ a
        else:
            s_, r, t = similarity_fit(src, dst)
            out[sel] = s_ * src @ r.T + t
    return out


#: The last rest mesh's operators (:func:`_rest_operators`) with copies of the arrays they were made from.
_OPERATORS: list = []
_OPERATORS_LOCK = threading.Lock()


def _rest_operators(rest: np.ndarray, triangles: np.ndarray, n_vertices: int):
    """The rest mesh's measure, adjacency and weighted Laplacian, (V, V) CSR; the last ones are kept.

    They depend only on the rest mesh (the template, the same for every capture), so a pipeline run
    reuses them when the rest vertices and triangles equal the last call's.
    """
    with _OPERATORS_LOCK:
        for key, ops in _OPERATORS:
            if key[2] == n_vertices and np.array_equal(key[0], rest) and np.array_equal(key[1], triangles):
                return ops
    rest, triangles = rest.copy(), triangles.copy()  # kept: the operators hold these, never the caller's
    edges = unique_edges(triangles)
    measure = _Measure(rest, triangles, edges)
    a = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n_vertices, n_vertices))
    adjacency = (a + a.T).tocsr()
    # weights 1 / rest length: the interpolation is smooth in space, not only along the graph, so on an irregular
    # mesh (a voxel remesh's 0.05-mm edges beside 15-mm ones) the ends of a short edge move together
    w = 1.0 / np.maximum(measure.l0, 1e-6 * np.median(measure.l0))
    wa = sp.coo_matrix((w, (edges[:, 0], edges[:, 1])), shape=(n_vertices, n_vertices))
    wa = (wa + wa.T).tocsr()
    laplacian = (sp.diags(np.asarray(wa.sum(axis=1)).ravel()) - wa).tocsr()  # weighted graph Laplacian
    ops = (measure, adjacency, laplacian)
    with _OPERATORS_LOCK:
        _OPERATORS[:] = [((rest, triangles, n_vertices), ops)]
    return ops


def untangle(rest: np.ndarray, deformed: np.ndarray, triangles: np.ndarray, *,
             params: UntangleParams = UntangleParams()) -> Untangled:
    """Smooth the displacement around the faces turned inside out and the stretched edges.

    Parameters
    ----------
    rest : (V, 3) float64
        The mesh the result is measured against (the template as fitted).
    deformed : (V, 3) float64
        The result, same vertex order.
    triangles : (T, 3) int
        The mesh's triangles (``raster.quads_to_triangles`` of its polygons).

    Returns
    -------
    Untangled
        ``vertices`` equal ``deformed`` outside the smoothed patches.
    """
    rest = np.asarray(rest, np.float64)
    v = np.array(deformed, np.float64)
    measure, adjacency, laplacian = _rest_operators(rest, np.asarray(triangles, np.int64), len(v))
    flipped, ratio = measure(v)
    before = (float(np.nanmax(ratio)), int(flipped.sum()))
    bad = _bad_vertices(flipped, ratio, measure, params, len(v))
    mapped = np.zeros(len(v), bool)  # loose parts put wholly by one affine map
    smoothed = np.zeros(len(v), bool)
    for _ in range(params.passes):
        patch = np.zeros(len(v), bool)
        rings = params.rings
        for _ in range(params.max_rounds):
            bad &= ~mapped
            if not bad.any():
                break
            grown = patch | _grow(bad, adjacency, rings)
            patch = _bordered(grown, adjacency)
            loose = grown & ~patch & ~mapped
            if loose.any():  # a loose part wholly bad has no border to interpolate from: one map moves it all
                v[loose] = _mapped_parts(rest, v, loose, adjacency)
                mapped |= loose
            inside = np.flatnonzero(patch)
            outside = np.flatnonzero(~patch)
            if len(inside) == 0:
                break
            d = v - rest
            # harmonic displacement on the patch, the displacement around it held: L_pp d_p = -L_pb d_b
            rows = laplacian[inside]
            d_p = spla.splu(rows[:, inside].tocsc()).solve(np.asarray(-(rows[:, outside] @ d[outside])))
            v[inside] = rest[inside] + d_p
            flipped, ratio = measure(v)
            bad = _bad_vertices(flipped, ratio, measure, params, len(v))
            rings += params.rings
        smoothed |= patch
        if not (bad & ~mapped).any():
            break
    return Untangled(vertices=v, smoothed=np.flatnonzero(smoothed | mapped), flipped_before=before[1],
                     flipped_after=int(flipped.sum()), edge_ratio_before=before[0],
                     edge_ratio_after=float(np.nanmax(ratio)))
