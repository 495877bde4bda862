"""The body-shape prior (core/body_prior.py) on a synthetic shape space over the template."""
import numpy as np
import pytest

from humanmodel_addon.core import body_prior
from humanmodel_addon.core.depth_surface import mesh_laplacian
from humanmodel_addon.core.raster import quads_to_triangles
from humanmodel_addon.core.template import mesh_hash


@pytest.fixture(scope="module")
def space(template):
    """Three smooth body-wide offsets (thicker front to back, wider, taller legs), orthonormalised."""
    v = template.vertices
    cols = [np.column_stack([0 * v[:, 0], v[:, 1], 0 * v[:, 2]]),
            np.column_stack([v[:, 0], 0 * v[:, 1], 0 * v[:, 2]]),
            np.column_stack([0 * v[:, 0], 0 * v[:, 1], np.minimum(v[:, 2], 0.9)])]
    u, s, _ = np.linalg.svd(np.array([c.ravel() for c in cols]).T, full_matrices=False)
    return body_prior.ShapeSpace(basis=u.astype(np.float32), singular_values=s,
                                 mesh_hash=mesh_hash(template.vertices, template.face_vertex_counts,
                                                     template.face_vertices))


def test_fit_recovers_a_body_of_the_space(template, space):
    rng = np.random.default_rng(2)
    c = rng.normal(0, 0.05, space.basis.shape[1])
    body = 1.07 * template.vertices + np.array([0.01, -0.02, 0.0]) + (space.basis @ c).reshape(-1, 3)
    w = np.ones(template.n_vertices)
    fitted = body_prior.fit_shape(space, template.vertices, body, w, params=body_prior.PriorParams(ridge=0.0))
    assert np.abs(fitted - body).max() < 1e-5


def test_the_unseen_back_takes_the_fitted_shape_and_the_seen_body_stays(template, prepared, space):
    """A body 10 % thicker front to back whose back was left as the template's: the prior gives it its back."""
    v = template.vertices
    thick = v * np.array([1.0, 1.1, 1.0])
    back = v[:, 1] > 0.02                         # template faces -Y: the back is +Y
    body = np.where(back[:, None], v, thick)       # only the front followed the person
    seen = ~back
    tris = quads_to_triangles(template.face_vertex_counts, template.face_vertices)
    out, fitted = body_prior.prior_back(space, template, body, seen, prepared.anchors.end_indices,
                                        mesh_laplacian(template.n_vertices, tris))
    np.testing.assert_array_equal(out[seen], body[seen])
    w = body_prior.fit_weights(template, prepared.anchors.end_indices)
    deep = back & (w > 0) & (v[:, 1] > 0.08)
    before = np.median(np.abs(body[deep, 1] - thick[deep, 1]))
    after = np.median(np.abs(out[deep, 1] - thick[deep, 1]))
    assert after < 0.5 * before, (before, after)


def test_the_shipped_space_loads_without_the_wheel(template, prepared, monkeypatch):
    """Committed beside the template: no ``.cache/anny`` (an installed extension, a fresh clone) is needed."""
    from humanmodel_addon.core.simulation import shape

    monkeypatch.setattr(shape, "find_anny_wheel", lambda *a, **k: pytest.fail("the wheel was looked for"))
    space = body_prior.shipped_shape_space(template)
    assert space is not None
    w = body_prior.fit_weights(template, prepared.anchors.end_indices)
    np.testing.assert_array_equal(space.vertices, np.nonzero(w > 0)[0])
    assert space.basis.shape == (3 * len(space.vertices), 60)
    gram = space.basis.astype(np.float64).T @ space.basis
    assert np.abs(gram - np.eye(gram.shape[0])).max() < 0.02     # orthonormal up to the 8-bit storage
    assert prepared.shape_space is not None                       # what the pipeline runs with


def test_another_mesh_gets_no_space(template, tmp_path):
    moved = template.vertices.copy()
    moved[0, 0] += 1e-3
    from humanmodel_addon.core.template import mesh_hash

    h = mesh_hash(moved, template.face_vertex_counts, template.face_vertices)
    assert body_prior.load_shape_space(body_prior.SHIPPED_SHAPE_SPACE, mesh_hash=h) is None
    assert body_prior.load_shape_space(tmp_path / "missing.npz", mesh_hash="x") is None
    (tmp_path / "damaged.npz").write_bytes(b"PK\x03\x04 not a zip")
    assert body_prior.load_shape_space(tmp_path / "damaged.npz", mesh_hash="x") is None


def test_a_space_over_some_vertices_round_trips_and_fits(template, space, tmp_path):
    """Rows restricted to part of the mesh, stored in 8 bits: the fit still recovers a body of the space there."""
    rows = np.nonzero(template.vertices[:, 2] < 0.9)[0]
    b = space.basis.reshape(template.n_vertices, 3, -1)[rows].reshape(3 * len(rows), -1).astype(np.float64)
    q, _ = np.linalg.qr(b)
    part = body_prior.ShapeSpace(basis=q.astype(np.float32), singular_values=space.singular_values,
                                 mesh_hash=space.mesh_hash, vertices=rows)
    body_prior.save_shape_space(part, tmp_path / "s.npz")
    back = body_prior.load_shape_space(tmp_path / "s.npz", mesh_hash=space.mesh_hash)
    np.testing.assert_array_equal(back.vertices, rows)
    assert np.abs(back.basis - part.basis).max() <= np.abs(part.basis).max() / 127
    rng = np.random.default_rng(4)
    body = 1.05 * template.vertices + np.array([0.0, 0.01, 0.02])
    body[rows] += (part.basis.astype(np.float64) @ rng.normal(0, 0.05, 3)).reshape(-1, 3)
    fitted = body_prior.fit_shape(back, template.vertices, body, np.ones(template.n_vertices),
                                  params=body_prior.PriorParams(ridge=0.0))
    assert np.abs(fitted[rows] - body[rows]).max() < 1e-3        # the 8-bit basis, not the fit, limits it
