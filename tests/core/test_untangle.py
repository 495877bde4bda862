"""Untangling (issue 20): inside-out faces and spikes smoothed away, nothing else touched."""
import numpy as np

from humanmodel_addon.core.untangle import UntangleParams, regularity, unique_edges, untangle


def _sphere(n_lat=16, n_lon=24, radius=0.1):
    """A closed triangulated UV sphere, counter-clockwise from outside: (V, 3), (T, 3)."""
    lat = np.linspace(0, np.pi, n_lat + 1)[1:-1]
    lon = np.linspace(0, 2 * np.pi, n_lon, endpoint=False)
    ring = np.stack([np.outer(np.sin(lat), np.cos(lon)), np.outer(np.sin(lat), np.sin(lon)),
                     np.outer(np.cos(lat), np.ones_like(lon))], axis=-1).reshape(-1, 3)
    v = radius * np.vstack([[0, 0, 1], ring, [0, 0, -1]])
    tris = []
    idx = lambda i, j: 1 + i * n_lon + (j % n_lon)  # noqa: E731
    for j in range(n_lon):
        tris.append([0, idx(0, j), idx(0, j + 1)])
        tris.append([len(v) - 1, idx(n_lat - 2, j + 1), idx(n_lat - 2, j)])
    for i in range(n_lat - 2):
        for j in range(n_lon):
            a, b, c, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            tris += [[a, b, c], [a, c, d]]
    return v, np.asarray(tris, np.int64)


def test_the_sphere_is_outward():
    v, t = _sphere()
    n = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    assert np.all(np.einsum("ij,ij->i", n, v[t].mean(axis=1)) > 0)


def test_a_smooth_deformation_is_left_exactly_as_it_is():
    rng = np.random.default_rng(0)
    v, t = _sphere()
    a = np.eye(3) + 0.2 * rng.normal(size=(3, 3))
    deformed = v @ a.T * 1.7 + [0.3, -0.1, 2.0]  # affine: no face turns, every edge scales alike
    out = untangle(v, deformed, t)
    np.testing.assert_array_equal(out.vertices, deformed)
    assert len(out.smoothed) == 0 and out.flipped_after == 0


def test_a_spike_is_smoothed_and_far_vertices_stay():
    v, t = _sphere()
    spiked = v * 2.0  # the person's size: the median ratio takes it out
    tip = 5 * 24 + 7
    spiked[tip] *= 3.0
    ratio, flipped = regularity(v, spiked, t)
    assert ratio > 3.0
    out = untangle(v, spiked, t)
    assert out.edge_ratio_after <= UntangleParams().max_edge_ratio and out.flipped_after == 0
    assert tip in out.smoothed
    far = np.setdiff1d(np.arange(len(v)), out.smoothed)
    assert len(far) > 0.6 * len(v)
    np.testing.assert_array_equal(out.vertices[far], spiked[far])


def test_faces_turned_inside_out_are_turned_back():
    rng = np.random.default_rng(1)
    v, t = _sphere()
    dented = v + 1e-4 * rng.normal(size=v.shape)
    inner = 8 * 24 + 3
    dented[inner] *= -0.2  # pushed through the sphere: its fan faces turn inside out
    assert regularity(v, dented, t)[1] > 0
    out = untangle(v, dented, t)
    assert out.flipped_before > 0 and out.flipped_after == 0
    assert regularity(v, out.vertices, t) == (out.edge_ratio_after, 0)


def test_a_loose_part_wholly_bad_is_moved_by_one_map_and_the_rest_mended():
    v1, t1 = _sphere()
    v = np.vstack([v1, v1 + [1.0, 0, 0]])
    t = np.vstack([t1, t1 + len(v1)])
    deformed = v.copy()
    deformed[len(v1):] = v1[:, [1, 0, 2]] * 1.2 + [1.0, 0, 0]  # the second sphere mirrored: inside out
    deformed[5 * 24 + 7] *= 3.0  # and a spike on the first
    out = untangle(v, deformed, t)
    assert out.flipped_before > len(t1) // 2 and out.flipped_after == 0 and out.edge_ratio_after <= 2.5
    second = out.vertices[len(v1):]
    from humanmodel_addon.core.mean_value.decoding import similarity_fit

    s, r, tr = similarity_fit(v1, second)
    np.testing.assert_allclose(s * v1 @ r.T + tr, second, atol=1e-9)  # one rigid-and-scale map, not a fill
    assert s > 0 and np.linalg.det(r) > 0


def test_unique_edges_lists_each_edge_once():
    _, t = _sphere(4, 5)
    e = unique_edges(t)
    assert np.all(e[:, 0] < e[:, 1])
    assert len(np.unique(e, axis=0)) == len(e)
    v = len(np.unique(t))
    assert v - len(e) + len(t) == 2  # Euler: a closed genus-0 surface


def test_a_loose_vertex_after_the_faces_is_carried_through():
    v, t = _sphere()
    v = np.vstack([v, [[0.5, 0.5, 0.5]]])  # the last vertex is in no face (a user's template can have one)
    spiked = v.copy()
    spiked[5] *= 3.0
    out = untangle(v, spiked, t)
    assert out.vertices.shape == v.shape
    np.testing.assert_array_equal(out.vertices[-1], spiked[-1])
    assert out.edge_ratio_after < out.edge_ratio_before


def test_faces_left_bad_by_the_last_round_get_a_fresh_pass():
    v, t = _sphere()
    dented = v.copy()
    cap = v[:, 2] > 0.05
    dented[cap, 2] = 0.05 - 2.7 * (v[cap, 2] - 0.05)  # the top cap pushed through the sphere
    assert regularity(v, dented, t)[1] > 50
    one = untangle(v, dented, t, params=UntangleParams(max_rounds=1, passes=1))
    two = untangle(v, dented, t, params=UntangleParams(max_rounds=1, passes=2))
    assert one.flipped_after > 50 and two.flipped_after == 0
    assert set(one.smoothed) <= set(two.smoothed)
    far = np.setdiff1d(np.arange(len(v)), two.smoothed)
    np.testing.assert_array_equal(two.vertices[far], dented[far])  # still only the patches move
