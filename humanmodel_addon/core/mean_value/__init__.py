"""Mean-value geometry encoding and hierarchical decoding (dissertation §3.5, Kraevoy & Sheffer).

Encode a template once (:func:`encode`, cached with :func:`save_encoding` /
:func:`load_encoding`), then decode it for every participant from new anchor
positions (:func:`decode`). Works on any manifold polygon mesh (triangles,
quads, mixed; open or closed) in Blender's polygon layout.

Coordinates are whatever the caller uses (the template: metres, Z up, facing
-Y); every result is invariant to rotating, translating and uniformly scaling
the anchors.
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import os
import time

import numpy as np

from ..errors import HumanModelError
from ..npz import NPY_READ_ERRORS
from . import decoding, hierarchy, kernels, topology
from .hierarchy import RingSet

__all__ = ["MeanValueParams", "RECOMMENDED", "Encoding", "DecodeResult", "encode", "decode", "mesh_hash",
           "save_encoding", "load_encoding", "ring_encoding_change"]

#: Version of the cache layout; bump when the stored arrays change meaning.
CACHE_FORMAT = 1


@dataclasses.dataclass(frozen=True)
class MeanValueParams:
    """Options of the encoding and the decoding, defaulting to the dissertation's schedule (§3.5.4).

    Attributes
    ----------
    round_fraction : float
        Vertices collapsed per hierarchy round, as a fraction of all vertices;
        decoding optimises after each round, so this is "once for 3% of the
        vertices".
    angle_weight : float
        Weight of minimal-angle maximisation against volume preservation in the
        collapse cost.
    min_round_fraction : float
        Stop simplifying when a round removes fewer than this fraction of the
        vertices; what is left joins the base mesh.
    schedule : {"dissertation", "fast", "flat"}
        "dissertation": vertex splits, ``gn_iterations`` Gauss-Newton steps after
        every round, then ``gs_sweeps`` Gauss-Seidel sweeps on the full mesh.
        "fast": vertex splits with no intermediate steps, then at most
        ``final_gn_iterations`` Gauss-Newton steps on the full mesh (with
        ``secant_memory`` > 0: Gauss-Newton-preconditioned L-BFGS steps, see
        :func:`.decoding.gauss_newton`; :data:`RECOMMENDED` is the tuned set).
        "flat": no hierarchy; Gauss-Newton from the template's own coordinates
        (the non-hierarchical solve, "9 iterations to converge").
    gn_iterations : int
        Gauss-Newton steps per intermediate optimisation (7).
    gs_sweeps : int
        Final Gauss-Seidel sweeps (4).
    final_gn_iterations : int
        Full-mesh Gauss-Newton steps of the "fast" schedule.
    flat_iterations : int
        Gauss-Newton steps of the "flat" schedule (9).
    cg_iterations, cg_tol : int, float
        Conjugate-gradient cap and relative tolerance for eq. 3.25.
    direct : bool
        Solve eq. 3.25 by sparse LU instead of conjugate gradients.
    reuse_factorisation : bool
        With ``direct``, factor H once per Gauss-Newton run and reuse it
        (chord steps); False refactors at every step.
    refactor_steps : int
        With ``reuse_factorisation``, the first this many steps refactor H; the
        later ones reuse the last factors.
    secant_memory : int
        With ``direct``: number of secant pairs (step, gradient change) that
        correct the Gauss-Newton Hessian, L-BFGS style; 0 gives plain
        Gauss-Newton or chord steps.
    rel_tol : float
        Stop a Gauss-Newton run once a step lowers G by at most ``rel_tol`` * G
        (0: run the full count unless the line search stalls).
    halvings : int
        Bisection steps of the line search.
    g_tol : float
        Stop a Gauss-Newton run once G <= (g_tol * mesh size)^2: the residual
        is then at rounding level.
    """

    round_fraction: float = 0.03
    angle_weight: float = 1.0
    min_round_fraction: float = 0.0
    schedule: str = "dissertation"
    gn_iterations: int = 7
    gs_sweeps: int = 4
    final_gn_iterations: int = 3
    flat_iterations: int = 9
    cg_iterations: int = 200
    direct: bool = False
    reuse_factorisation: bool = True
    refactor_steps: int = 1
    cg_tol: float = 1e-8
    secant_memory: int = 0
    rel_tol: float = 0.0
    halvings: int = 12
    g_tol: float = 1e-13

    def __post_init__(self):
        if self.schedule not in ("dissertation", "fast", "flat"):
            raise HumanModelError(f"schedule {self.schedule!r} is unknown; expected 'dissertation', 'fast' or 'flat'")
        if not 0 < self.round_fraction <= 1:
            raise HumanModelError(f"round_fraction {self.round_fraction} must be in (0, 1]")
        if self.secant_memory < 0 or self.rel_tol < 0:
            raise HumanModelError(f"secant_memory {self.secant_memory} and rel_tol {self.rel_tol} "
                                  "must be >= 0")


#: The schedule this engine recommends (and ``make bench`` measures as "fast"): vertex
#: splits, then up to 24 full-mesh steps: sparse LU of the Gauss-Newton Hessian at
#: steps 1-2, L-BFGS corrections from the last 16 steps on top of it, stopping when a
#: step gains less than 1e-12 of G.
RECOMMENDED = MeanValueParams(schedule="fast", direct=True, final_gn_iterations=24, refactor_steps=2,
                              secant_memory=16, rel_tol=1e-12)


@dataclasses.dataclass(frozen=True)
class Encoding:
    """The mean-value encoding of one mesh with its anchors and hierarchy.

    Attributes
    ----------
    vertices : (V, 3) float64
        Rest positions of the encoded mesh.
    face_vertex_counts, face_vertices : int32
        Its polygons (Blender layout, counter-clockwise from outside).
    anchor_indices : (A,) int64
        Anchor vertices, sorted.
    mesh_hash : str
        :func:`mesh_hash` of the mesh.
    ring_ptr, ring_idx : int64
        One-rings as CSR (counter-clockwise), ``ring_closed`` (V,) bool.
    weights, normal_coeffs : (H,) float64
        w_ij of eq. 3.14 and b_ij of eq. 3.15 per half-edge ``ring_idx``.
    ck_ptr : (T+1,) int64
        Round t's mesh owns ``ck_owners[ck_ptr[t]:ck_ptr[t+1]]``; its rings have
        lengths ``ck_lens`` and entries ``ck_ring``/``ck_w``/``ck_b`` from
        ``ck_ent_ptr[t]``. Round 0's mesh is the full mesh.
    rm_ptr, rm_rows : int64
        Rows (into round t's owners) of the vertices collapsed in round t.
    base_present : (V,) bool
        Vertices of the base mesh.
    """

    vertices: np.ndarray
    face_vertex_counts: np.ndarray
    face_vertices: np.ndarray
    anchor_indices: np.ndarray
    mesh_hash: str
    ring_ptr: np.ndarray
    ring_idx: np.ndarray
    ring_closed: np.ndarray
    weights: np.ndarray
    normal_coeffs: np.ndarray
    ck_ptr: np.ndarray
    ck_owners: np.ndarray
    ck_lens: np.ndarray
    ck_ent_ptr: np.ndarray
    ck_ring: np.ndarray
    ck_w: np.ndarray
    ck_b: np.ndarray
    rm_ptr: np.ndarray
    rm_rows: np.ndarray
    base_present: np.ndarray

    @property
    def n_rounds(self) -> int:
        return int(self.ck_ptr.size - 1)

    def full_rings(self) -> RingSet:
        """The full mesh's encoding as a ring set."""
        V = self.vertices.shape[0]
        return RingSet(np.arange(V), self.ring_ptr, self.ring_idx, self.weights, self.normal_coeffs)

    def round_rings(self, t: int) -> RingSet:
        """The encoding of mesh_t, the mesh before round t's collapses."""
        lens = self.ck_lens[self.ck_ptr[t]:self.ck_ptr[t + 1]]
        ptr = np.concatenate([[0], np.cumsum(lens)])
        e0, e1 = self.ck_ent_ptr[t], self.ck_ent_ptr[t + 1]
        return RingSet(self.ck_owners[self.ck_ptr[t]:self.ck_ptr[t + 1]], ptr,
                       self.ck_ring[e0:e1], self.ck_w[e0:e1], self.ck_b[e0:e1])

    def removed_rows(self, t: int) -> np.ndarray:
        return self.rm_rows[self.rm_ptr[t]:self.rm_ptr[t + 1]]

    @functools.cached_property
    def full_objective(self) -> decoding.Objective:
        """G(V') of eq. 3.21 on the full mesh with every non-anchor vertex free, made on first use and kept
        with this encoding: its split into the rings the unknowns touch and the rest is made once."""
        free = np.ones(self.vertices.shape[0], dtype=bool)
        free[self.anchor_indices] = False
        free.flags.writeable = False
        return decoding.Objective(self.full_rings(), free)

    def __getstate__(self):
        state = dict(self.__dict__)
        state.pop("full_objective", None)   # made again where it is needed, not sent along
        return state


@dataclasses.dataclass(frozen=True)
class DecodeResult:
    """Result of :func:`decode`.

    Attributes
    ----------
    vertices : (V, 3) float64
        Decoded positions; anchors exactly at their targets.
    g : float
        G(V') of eq. 3.21 on the full mesh at the result.
    g_history : list of (str, float)
        G after every accepted solver step, tagged with its phase ("round t"
        for the intermediate mesh of round t, "final" for the full mesh).
    timings : dict of str to float
        Seconds per phase ("setup", "splits", "intermediate", "final").
    """

    vertices: np.ndarray
    g: float
    g_history: list
    timings: dict


def mesh_hash(vertices, face_vertex_counts, face_vertices) -> str:
    """sha256 of the mesh arrays' bytes and shapes (vertices as float64, faces as int64)."""
    h = hashlib.sha256()
    for arr in (np.ascontiguousarray(vertices, dtype=np.float64),
                np.ascontiguousarray(face_vertex_counts, dtype=np.int64),
                np.ascontiguousarray(face_vertices, dtype=np.int64)):
        h.update(str(arr.shape).encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def _check_vertices(vertices) -> np.ndarray:
    X = np.asarray(vertices, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != 3 or X.shape[0] < 4:
        raise HumanModelError(f"vertices have shape {X.shape}; expected (V, 3) with V >= 4")
    if not np.isfinite(X).all():
        raise HumanModelError("vertices contain NaN or infinity; expected finite coordinates")
    return X


def encode(vertices, face_vertex_counts, face_vertices, anchor_indices, *,
           params: MeanValueParams = MeanValueParams()) -> Encoding:
    """Mean-value encode a mesh and build its collapse hierarchy (§3.5.2, §3.5.4).

    Parameters
    ----------
    vertices : (V, 3) float64
        Rest positions.
    face_vertex_counts : (F,) int
        Corners per face (Blender ``loop_total``).
    face_vertices : (sum counts,) int
        Corner vertex indices, counter-clockwise seen from outside.
    anchor_indices : (A,) int
        Vertices whose positions the decoding prescribes (at least 3, not all).
    params : MeanValueParams

    Returns
    -------
    Encoding

    Raises
    ------
    HumanModelError
        For a malformed or non-manifold mesh, bad anchors, or a degenerate
        one-ring (the message names the vertex).
    """
    X = _check_vertices(vertices)
    V = X.shape[0]
    counts, corners = topology.validate_polygons(V, face_vertex_counts, face_vertices)
    anchors = np.unique(np.asarray(anchor_indices, dtype=np.int64).ravel())
    if anchors.size < 3 or anchors.size >= V or anchors.min() < 0 or anchors.max() >= V:
        raise HumanModelError(f"got {anchors.size} anchors; expected at least 3 distinct indices in [0, {V}) "
                              "and at least one vertex that is not an anchor")
    full, rings, _ = hierarchy.encode_mesh(X, counts, corners, strict=True)
    rounds, base_present = hierarchy.build(X, counts, corners, anchors, round_fraction=params.round_fraction,
                                           angle_weight=params.angle_weight,
                                           min_round=max(1, int(params.min_round_fraction * V)))
    # Intermediate meshes keep only the rows that depend on an unknown: a residual
    # whose vertex and ring are all anchors is a constant of G and has no gradient.
    is_free = np.ones(V, dtype=bool)
    is_free[anchors] = False
    ck, removed = [], []
    for rs, rows in rounds:
        seg = kernels.ring_layout(rs.ptr)[0]
        live = is_free[rs.owners].copy()
        np.logical_or.at(live, seg, is_free[rs.ring])
        keep = np.nonzero(live)[0]
        new_row = np.full(rs.owners.size, -1, dtype=np.int64)
        new_row[keep] = np.arange(keep.size)
        ck.append(rs.subset(keep))
        removed.append(new_row[rows])
    rounds = list(zip(ck, removed))
    ck_ptr = np.concatenate([[0], np.cumsum([rs.owners.size for rs in ck])]).astype(np.int64)
    ck_ent_ptr = np.concatenate([[0], np.cumsum([rs.ring.size for rs in ck])]).astype(np.int64)
    cat = (lambda xs, dt: np.concatenate(xs).astype(dt) if xs else np.zeros(0, dt))
    return Encoding(
        vertices=X.copy(), face_vertex_counts=counts.astype(np.int32), face_vertices=corners.astype(np.int32),
        anchor_indices=anchors, mesh_hash=mesh_hash(X, counts, corners),
        ring_ptr=rings.ptr, ring_idx=rings.idx, ring_closed=rings.closed,
        weights=full.w, normal_coeffs=full.b,
        ck_ptr=ck_ptr, ck_owners=cat([rs.owners for rs in ck], np.int64),
        ck_lens=cat([np.diff(rs.ptr) for rs in ck], np.int64), ck_ent_ptr=ck_ent_ptr,
        ck_ring=cat([rs.ring for rs in ck], np.int64), ck_w=cat([rs.w for rs in ck], np.float64),
        ck_b=cat([rs.b for rs in ck], np.float64),
        rm_ptr=np.concatenate([[0], np.cumsum([r.size for _, r in rounds])]).astype(np.int64),
        rm_rows=cat([r for _, r in rounds], np.int64), base_present=base_present)


def save_encoding(enc: Encoding, path) -> None:
    """Write the encoding to an ``.npz`` file (no pickle; uncompressed, since zlib would cost seconds)."""
    arrays = {f.name: getattr(enc, f.name) for f in dataclasses.fields(enc) if f.name != "mesh_hash"}
    tmp = os.fspath(path) + ".tmp.npz"
    np.savez(tmp, mesh_hash=np.array(enc.mesh_hash), format=np.array(CACHE_FORMAT), **arrays)
    os.replace(tmp, path)


def load_encoding(path, *, mesh_hash: str, anchor_indices=None) -> Encoding:
    """Read an encoding written by :func:`save_encoding`, refusing a stale cache.

    Parameters
    ----------
    path : path-like
    mesh_hash : str
        :func:`mesh_hash` of the mesh the caller means to decode.
    anchor_indices : array of int, optional
        If given, the cached anchors must be the same set.

    Raises
    ------
    HumanModelError
        When the file is missing or unreadable, its format is older, or it was
        made for another mesh or other anchors.
    """
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, *NPY_READ_ERRORS) as err:
        raise HumanModelError(f"cannot read mean-value cache {path}: {err}") from err
    if int(data.pop("format", -1)) != CACHE_FORMAT:
        raise HumanModelError(f"mean-value cache {path} has an old format; expected format {CACHE_FORMAT}")
    stored = str(data.pop("mesh_hash"))
    if stored != mesh_hash:
        raise HumanModelError(f"mean-value cache {path} was made for mesh {stored[:12]}..., "
                              f"not for this mesh {mesh_hash[:12]}...; re-encode it")
    names = {f.name for f in dataclasses.fields(Encoding)} - {"mesh_hash"}
    if set(data) != names:
        raise HumanModelError(f"mean-value cache {path} lacks {sorted(names - set(data))}")
    enc = Encoding(mesh_hash=stored, **data)
    if anchor_indices is not None and not np.array_equal(np.unique(np.asarray(anchor_indices)), enc.anchor_indices):
        raise HumanModelError(f"mean-value cache {path} was made for other anchors; re-encode it")
    return enc


def decode(enc: Encoding, anchor_positions, *, params: MeanValueParams = MeanValueParams()) -> DecodeResult:
    """Reconstruct the mesh from new anchor positions (§3.5.3–3.5.4).

    Parameters
    ----------
    enc : Encoding
    anchor_positions : (A, 3) float64
        Targets of ``enc.anchor_indices``, in that order.
    params : MeanValueParams
        ``schedule`` and solver options (encoding options are ignored here).

    Returns
    -------
    DecodeResult
    """
    t0 = time.perf_counter()
    A = np.asarray(anchor_positions, dtype=np.float64)
    if A.shape != (enc.anchor_indices.size, 3) or not np.isfinite(A).all():
        raise HumanModelError(f"anchor_positions have shape {A.shape}; expected finite "
                              f"({enc.anchor_indices.size}, 3) in the order of anchor_indices")
    V = enc.vertices.shape[0]
    full_obj = enc.full_objective
    free = full_obj.free
    timings = {"setup": 0.0, "splits": 0.0, "intermediate": 0.0, "final": 0.0}
    history: list = []
    size = float(np.ptp(enc.vertices, axis=0).max())
    tol = (params.g_tol * size) ** 2

    def gauss_newton(obj, X, iterations, hist):
        # The rings that no free vertex touches are constants of G once the anchors are set.
        return decoding.gauss_newton(obj.restricted(X), X, iterations=iterations,
                                     cg_iterations=params.cg_iterations, cg_tol=params.cg_tol,
                                     halvings=params.halvings, history=hist, tol=tol, direct=params.direct,
                                     reuse_factorisation=params.reuse_factorisation,
                                     refactor_steps=params.refactor_steps, secant_memory=params.secant_memory,
                                     rel_tol=params.rel_tol)
    if params.schedule == "flat":
        X = enc.vertices.copy()                      # the template's own coordinates as the first guess
        X[enc.anchor_indices] = A
        timings["setup"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        hist: list = []
        X, g = gauss_newton(full_obj, X, params.flat_iterations, hist)
        history += [("final", v) for v in hist]
        timings["final"] = time.perf_counter() - t1
        return DecodeResult(X, g, history, timings)
    # Base mesh: anchors at their targets, any leftover vertex by the best similarity.
    s, R, t = decoding.similarity_fit(enc.vertices[enc.anchor_indices], A)
    X = s * enc.vertices @ R.T + t
    X[enc.anchor_indices] = A
    timings["setup"] = time.perf_counter() - t0
    for rnd in range(enc.n_rounds - 1, -1, -1):
        t1 = time.perf_counter()
        rs = enc.round_rings(rnd)
        sub = rs.subset(enc.removed_rows(rnd))
        X[sub.owners] = kernels.evaluate(X, sub.owners, sub.ptr, sub.ring, sub.w, sub.b)   # eq. 3.19 splits
        timings["splits"] += time.perf_counter() - t1
        if params.schedule == "dissertation" and rnd > 0 and params.gn_iterations > 0:
            t1 = time.perf_counter()
            present = np.zeros(V, dtype=bool)
            present[rs.owners] = True
            obj = decoding.Objective(rs, present & free)
            hist = []
            X, _ = gauss_newton(obj, X, params.gn_iterations, hist)
            history += [(f"round {rnd}", v) for v in hist]
            timings["intermediate"] += time.perf_counter() - t1
    t1 = time.perf_counter()
    hist = []
    if params.schedule == "dissertation":
        classes = decoding.colour_classes(full_obj.rs, free, V)
        X, g = decoding.gauss_seidel(full_obj, X, classes, sweeps=params.gs_sweeps,
                                     halvings=params.halvings, history=hist)
    else:
        X, g = gauss_newton(full_obj, X, params.final_gn_iterations, hist)
    history += [("final", v) for v in hist]
    timings["final"] = time.perf_counter() - t1
    return DecodeResult(X, full_obj.value(X), history, timings)


def ring_encoding_change(enc: Encoding, vertices) -> dict:
    """How far a deformed mesh's own mean-value encoding is from the template's (re-encode and compare).

    Returns
    -------
    dict
        ``weights_rms``, ``weights_max``: change of w_ij; ``normal_rms``: change
        of b_ij; ``angle_rms_deg``: change of the angle between each edge and
        its vertex's plane normal, degrees (arctan of b).
    """
    X = _check_vertices(vertices)
    owners = np.arange(X.shape[0])
    w, b, ok = kernels.encode_rings(X, owners, enc.ring_ptr, enc.ring_idx, enc.ring_closed, strict=False)
    seg = kernels.ring_layout(enc.ring_ptr)[0]
    m = ok[seg]
    dw = (w - enc.weights)[m]
    db = (b - enc.normal_coeffs)[m]
    da = np.degrees(np.arctan(b) - np.arctan(enc.normal_coeffs))[m]
    return {"weights_rms": float(np.sqrt(np.mean(dw ** 2))), "weights_max": float(np.abs(dw).max()),
            "normal_rms": float(np.sqrt(np.mean(db ** 2))), "angle_rms_deg": float(np.sqrt(np.mean(da ** 2))),
            "degenerate_rings": int((~ok).sum())}
