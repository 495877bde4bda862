"""Invariants of the mean-value encoding and decoding (dissertation §3.5)."""
import importlib.util
import pathlib

import numpy as np
import pytest

from humanmodel_addon.core import mean_value as mv
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.mean_value import decoding, kernels, topology

_spec = importlib.util.spec_from_file_location(
    "mv_meshes", pathlib.Path(__file__).with_name("test_mean_value_meshes.py"))
meshes = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(meshes)

REPO = pathlib.Path(__file__).resolve().parents[2]
TEMPLATE = REPO / "templates" / "human_template.npz"
FAST = mv.MeanValueParams(schedule="fast", direct=True, final_gn_iterations=4)
SMALL = {
    "quad_sphere": lambda: meshes.quad_sphere(5),
    "icosphere": lambda: meshes.icosphere(2),
    "grid": lambda: meshes.grid(7, 6),
    "cylinder": lambda: meshes.cylinder(10, 6),
}


def _anchors(V, seed=0):
    """A band of vertices plus a few random ones: enough to pin a similarity."""
    rng = np.random.default_rng(seed)
    band = np.nonzero(np.abs(V[:, 0] - V[:, 0].mean()) > 0.8 * np.abs(V[:, 0] - V[:, 0].mean()).max())[0]
    extra = rng.choice(V.shape[0], size=max(3, V.shape[0] // 15), replace=False)
    return np.unique(np.concatenate([band, extra]))


def _size(V):
    return float(np.ptp(V, axis=0).max())


def _random_similarity(seed):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Q *= np.sign(np.linalg.det(Q))
    return 0.5 + rng.random() * 2.0, Q, rng.normal(size=3)


def test_mean_value_ring_order_and_boundary_rings():
    V, c, f = meshes.grid(3, 3, bump=0.0)          # 3x3 vertices, vertex 4 interior
    counts, corners = topology.validate_polygons(9, c, f)
    rings = topology.build_rings(9, counts, corners)
    ring4 = rings.idx[rings.ptr[4]:rings.ptr[5]].tolist()
    assert rings.closed[4] and sorted(ring4) == [1, 3, 5, 7]
    # counter-clockwise seen from +z (the faces' outside)
    ang = [np.arctan2(*(V[j, :2] - V[4, :2])[::-1]) for j in ring4]
    steps = np.mod(np.diff(ang + ang[:1]), 2 * np.pi)
    assert np.allclose(steps, np.pi / 2)
    # a quad-grid corner: open ring across its one face, far corner included
    assert not rings.closed[0]
    assert rings.idx[rings.ptr[0]:rings.ptr[1]].tolist() == [1, 4, 3]


@pytest.mark.parametrize("name", sorted(SMALL))
def test_mean_value_encoding_reproduces_vertices_and_is_similarity_invariant(name):
    V, c, f = SMALL[name]()
    counts, corners = topology.validate_polygons(len(V), c, f)
    rings = topology.build_rings(len(V), counts, corners)
    owners = np.arange(len(V))
    w, b, ok = kernels.encode_rings(V, owners, rings.ptr, rings.idx, rings.closed)
    assert ok.all()
    seg = kernels.ring_layout(rings.ptr)[0]
    assert np.allclose(np.bincount(seg, weights=w), 1.0, atol=1e-12)       # partition of unity
    F = kernels.evaluate(V, owners, rings.ptr, rings.idx, w, b)
    assert np.abs(F - V).max() <= 1e-12 * _size(V)
    s, R, t = _random_similarity(3)
    X = s * V @ R.T + t
    assert np.abs(kernels.evaluate(X, owners, rings.ptr, rings.idx, w, b) - X).max() <= 1e-12 * s * _size(V)


def test_mean_value_jacobian_matches_finite_differences():
    V, c, f = meshes.cylinder(8, 4)
    counts, corners = topology.validate_polygons(len(V), c, f)
    rings = topology.build_rings(len(V), counts, corners)
    owners = np.arange(len(V))
    w, b, _ = kernels.encode_rings(V, owners, rings.ptr, rings.idx, rings.closed)
    rng = np.random.default_rng(5)
    X = V + 0.03 * rng.normal(size=V.shape)
    _, blocks = kernels.evaluate(X, owners, rings.ptr, rings.idx, w, b, jacobian=True)
    seg = kernels.ring_layout(rings.ptr)[0]
    for e in rng.choice(rings.idx.size, size=12, replace=False):
        i, k = seg[e], rings.idx[e]
        J = np.zeros((3, 3))
        for a in range(3):
            Xp, Xm = X.copy(), X.copy()
            Xp[k, a] += 1e-6
            Xm[k, a] -= 1e-6
            J[:, a] = (kernels.evaluate(Xp, owners, rings.ptr, rings.idx, w, b)[i]
                       - kernels.evaluate(Xm, owners, rings.ptr, rings.idx, w, b)[i]) / 2e-6
        assert np.abs(J - blocks[e]).max() < 1e-6


def _schedule(schedule, **kw):
    """"recommended" is mv.RECOMMENDED (fast + secant steps); the others with direct solves."""
    if schedule == "recommended":
        return mv.RECOMMENDED
    return mv.MeanValueParams(schedule=schedule, direct=True, **kw)


@pytest.mark.parametrize("schedule", ["fast", "dissertation", "flat", "recommended"])
@pytest.mark.parametrize("name", sorted(SMALL))
def test_mean_value_decode_unchanged_and_similar_anchors(name, schedule):
    V, c, f = SMALL[name]()
    anchors = _anchors(V)
    enc = mv.encode(V, c, f, anchors)
    params = _schedule(schedule, final_gn_iterations=4)
    same = mv.decode(enc, V[anchors], params=params)
    assert np.abs(same.vertices - V).max() <= 1e-9 * _size(V)
    if schedule == "flat":
        return          # the flat solve starts from the template's pose: a similarity is a large step
    s, R, t = _random_similarity(11)
    moved = mv.decode(enc, s * V[anchors] @ R.T + t, params=params)
    assert np.abs(moved.vertices - (s * V @ R.T + t)).max() <= 1e-6 * s * _size(V)


@pytest.mark.parametrize("schedule", ["fast", "dissertation", "flat", "recommended"])
def test_mean_value_g_never_increases_within_a_phase(schedule):
    V, c, f = meshes.quad_sphere(6)
    anchors = _anchors(V, seed=2)
    enc = mv.encode(V, c, f, anchors)
    A = V[anchors] * np.array([1.2, 1.0, 0.9]) + 0.05 * np.sin(3 * V[anchors])
    res = mv.decode(enc, A, params=_schedule(schedule))
    assert np.allclose(res.vertices[anchors], A)
    phases = {}
    for phase, g in res.g_history:
        phases.setdefault(phase, []).append(g)
    assert phases
    for values in phases.values():
        assert np.all(np.diff(values) <= 0)
    assert res.g == pytest.approx(phases["final"][-1], rel=1e-12)


def test_mean_value_hierarchical_decode_reaches_the_flat_minimum():
    V, c, f = meshes.quad_sphere(6)
    anchors = _anchors(V, seed=4)
    enc = mv.encode(V, c, f, anchors)
    A = V[anchors] * np.array([1.1, 0.95, 1.0])
    flat = mv.decode(enc, A, params=mv.MeanValueParams(schedule="flat", direct=True))
    fast = mv.decode(enc, A, params=mv.MeanValueParams(schedule="fast", direct=True, final_gn_iterations=6))
    assert fast.g <= flat.g * (1 + 1e-6)


def test_mean_value_restricted_objective_has_the_same_value_and_gradient():
    V, c, f = meshes.cylinder(10, 6)
    anchors = _anchors(V, seed=5)
    enc = mv.encode(V, c, f, anchors)
    free = np.ones(len(V), dtype=bool)
    free[anchors] = False
    full = decoding.Objective(enc.full_rings(), free)
    rng = np.random.default_rng(8)
    X = V + 0.02 * _size(V) * rng.normal(size=V.shape)
    live = full.restricted(X)
    assert live.rs.owners.size < full.rs.owners.size       # some rings touch anchors only
    Y = X.copy()
    Y[free] += 0.01 * _size(V) * rng.normal(size=(int(free.sum()), 3))   # anchors stay: the constant holds
    assert live.value(Y) == pytest.approx(full.value(Y), rel=1e-12)
    (r_f, J_f), (r_l, J_l) = full.linearise(Y), live.linearise(Y)
    assert np.allclose(J_l.T @ r_l.ravel(), J_f.T @ r_f.ravel(), rtol=1e-10, atol=1e-14)
    r_g, grad = live.gradient(Y)                                  # J^T r without assembling J
    assert np.allclose(r_g, r_l) and np.allclose(grad, J_l.T @ r_l.ravel(), rtol=1e-12, atol=1e-15)


def test_mean_value_secant_steps_never_raise_g_and_beat_chord_steps():
    V, c, f = meshes.quad_sphere(6)
    anchors = _anchors(V, seed=4)
    enc = mv.encode(V, c, f, anchors)
    A = V[anchors] * np.array([1.25, 0.9, 1.1]) + 0.04 * np.cos(4 * V[anchors])
    kw = dict(schedule="fast", direct=True, final_gn_iterations=12, refactor_steps=1)
    chord = mv.decode(enc, A, params=mv.MeanValueParams(**kw))
    secant = mv.decode(enc, A, params=mv.MeanValueParams(**kw, secant_memory=8))
    g = [v for _, v in secant.g_history]
    assert len(g) >= 2 and np.all(np.diff(g) < 0)
    assert secant.g <= chord.g * (1 + 1e-12)
    assert np.abs(secant.vertices[anchors] - A).max() == 0.0


def test_mean_value_relative_stopping_rule_ends_early():
    V, c, f = meshes.quad_sphere(6)
    anchors = _anchors(V, seed=4)
    enc = mv.encode(V, c, f, anchors)
    A = V[anchors] * np.array([1.1, 0.95, 1.0])
    kw = dict(schedule="fast", direct=True, final_gn_iterations=50, secant_memory=8)
    loose = mv.decode(enc, A, params=mv.MeanValueParams(**kw, rel_tol=1e-3))
    tight = mv.decode(enc, A, params=mv.MeanValueParams(**kw, rel_tol=1e-12))
    g = [v for _, v in loose.g_history]
    assert (g[-2] - g[-1]) <= 1e-3 * g[-1] and np.all(np.diff(g[:-1]) < -1e-3 * np.array(g[1:-1]))
    assert len(tight.g_history) >= len(loose.g_history) and tight.g <= loose.g


def test_mean_value_degenerate_ring_names_the_vertex():
    V, c, f = meshes.grid(4, 4, bump=0.0)
    V = V.copy()
    V[5] = V[6]                        # vertex 5 lands on its neighbour 6
    with pytest.raises(HumanModelError, match=r"vertex (5|6) has a degenerate one-ring"):
        mv.encode(V, c, f, [0, 3, 12, 15])


def test_mean_value_inconsistent_winding_is_refused():
    V, c, f = meshes.grid(3, 3)
    f = f.copy()
    f[:4] = f[:4][::-1].copy()                 # flip the first face only
    f2 = np.concatenate([f[:4], f[:4]])        # and duplicate it: a directed edge twice
    with pytest.raises(HumanModelError, match="vertex"):
        mv.encode(V, np.array([4, 4, 4, 4, 4]), np.concatenate([f2, f[4:]]), [0, 2, 6, 8])


def test_mean_value_bad_anchor_positions_are_refused():
    V, c, f = meshes.quad_sphere(3)
    enc = mv.encode(V, c, f, [0, 1, 2, 3])
    with pytest.raises(HumanModelError, match="expected finite"):
        mv.decode(enc, np.zeros((3, 3)))


def test_mean_value_cache_round_trip_and_stale_hash(tmp_path):
    V, c, f = meshes.icosphere(1)
    anchors = _anchors(V)
    enc = mv.encode(V, c, f, anchors)
    path = tmp_path / "enc.npz"
    mv.save_encoding(enc, path)
    h = mv.mesh_hash(V, c, f)
    assert h == enc.mesh_hash
    loaded = mv.load_encoding(path, mesh_hash=h, anchor_indices=anchors)
    A = V[anchors] * 1.05
    a = mv.decode(enc, A, params=FAST)
    b = mv.decode(loaded, A, params=FAST)
    assert np.array_equal(a.vertices, b.vertices)
    V2 = V.copy()
    V2[0, 0] += 1e-9
    with pytest.raises(HumanModelError, match="not for this mesh"):
        mv.load_encoding(path, mesh_hash=mv.mesh_hash(V2, c, f))
    with pytest.raises(HumanModelError, match="other anchors"):
        mv.load_encoding(path, mesh_hash=h, anchor_indices=anchors[1:])


def test_mean_value_encoding_change_is_zero_on_the_rest_pose():
    V, c, f = meshes.quad_sphere(4)
    enc = mv.encode(V, c, f, _anchors(V))
    change = mv.ring_encoding_change(enc, V)
    assert change["weights_max"] < 1e-12 and change["normal_rms"] < 1e-12


@pytest.fixture(scope="module")
def template_encoding():
    if not TEMPLATE.exists():
        pytest.skip(f"{TEMPLATE} is missing (built by `make template`)")
    z = np.load(TEMPLATE, allow_pickle=False)
    V = z["vertices"]
    # Silhouette-like anchors seen from -Y plus the head, hands and feet by position.
    anchors = np.nonzero((V[:, 2] > 0.9 * V[:, 2].max()) | (V[:, 2] < 0.05 * V[:, 2].max())
                         | (np.abs(V[:, 0]) > 0.85 * np.abs(V[:, 0]).max()))[0]
    enc = mv.encode(V, z["face_vertex_counts"], z["face_vertices"], anchors)
    return V, anchors, enc


@pytest.mark.parametrize("params", [FAST, mv.RECOMMENDED], ids=["fast", "recommended"])
def test_mean_value_template_unchanged_anchors(template_encoding, params):
    V, anchors, enc = template_encoding
    res = mv.decode(enc, V[anchors], params=params)
    assert np.abs(res.vertices - V).max() <= 1e-9 * _size(V)


@pytest.mark.parametrize("params", [FAST, mv.RECOMMENDED], ids=["fast", "recommended"])
def test_mean_value_template_similarity(template_encoding, params):
    V, anchors, enc = template_encoding
    s, R, t = _random_similarity(7)
    res = mv.decode(enc, s * V[anchors] @ R.T + t, params=params)
    assert np.abs(res.vertices - (s * V @ R.T + t)).max() <= 1e-6 * s * _size(V)
