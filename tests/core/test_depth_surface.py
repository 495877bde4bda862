"""The depth fit (core/depth_surface.py): the model's front follows the depth image, its outline stays."""
import dataclasses

import numpy as np
import pytest

from humanmodel_addon.core import depth_surface, pipeline, reshaping
from humanmodel_addon.core.raster import quads_to_triangles, rasterize


def _belly(template, amplitude_m):
    """The template with its belly pushed toward the front (-Y) by a bump of ``amplitude_m``."""
    v = template.vertices
    spine = template.bone_heads[template.bone_index("spine_01")]
    centre = np.array([0.0, v[:, 1].min(), spine[2]])
    front = (v[:, 1] < spine[1]) & (np.abs(v[:, 0]) < 0.2)
    d2 = ((v[:, [0, 2]] - centre[[0, 2]]) ** 2).sum(axis=1)
    bump = amplitude_m * np.exp(-d2 / (2 * 0.07 ** 2)) * front
    out = v.copy()
    out[:, 1] -= bump
    return out, bump


@pytest.fixture(scope="module")
def belly_capture(prepared, template_capture):
    """The template's capture (same outline), but with the depth image of a body with a thicker belly."""
    capture, contour = template_capture
    t, cam = prepared.template, prepared.anchors.camera
    fat, bump = _belly(t, 0.04)
    p = cam.to_camera(fat)
    xy, _ = cam.project(fat)
    tris = quads_to_triangles(t.face_vertex_counts, t.face_vertices)
    r = rasterize(xy, p[:, 2], tris, width=cam.width, height=cam.height, supersample=1)
    depth = np.where(r.covered, np.round(1000 * r.depth), 0).astype(np.uint16)
    rng = np.random.default_rng(3)
    noisy = np.where(depth > 0, depth + np.round(rng.normal(0, 3, depth.shape)), 0).astype(np.uint16)
    # a light person on a dark room, so the depth-to-color shift measures 0 (color and depth frames are equal)
    color = np.where(r.covered[..., None], 180, 30).astype(np.uint8).repeat(3, axis=2)
    return dataclasses.replace(capture, color=color, depth=noisy, body_index=r.covered), contour, bump


def test_a_thicker_belly_in_the_depth_gives_a_model_with_that_belly(prepared, belly_capture):
    capture, contour, bump = belly_capture
    t = prepared.template
    belly = bump > 0.03
    with_depth = pipeline.run(capture, prepared, contour=contour, texture=False)
    params = pipeline.PipelineParams(reshape=reshaping.ReshapeParams(depth_surface=False))
    contour_only = pipeline.run(capture, prepared, contour=contour, texture=False, params=params)
    forward = lambda r: float(np.median(t.vertices[belly, 1] - r.vertices[belly, 1]))  # noqa: E731
    assert forward(with_depth) > 0.025, forward(with_depth)          # of the 4 cm the depth shows
    assert abs(forward(contour_only)) < 0.01, forward(contour_only)
    assert forward(with_depth) - forward(contour_only) > 0.018
    # the back behind the belly does not follow it: the body got thicker
    back = (t.vertices[:, 1] > 0.05) & (np.abs(t.vertices[:, 0]) < 0.1) & (np.abs(
        t.vertices[:, 2] - t.bone_heads[t.bone_index("spine_01")][2]) < 0.05)
    assert abs(float(np.median(t.vertices[back, 1] - with_depth.vertices[back, 1]))) < 0.01
    # the contour-only shape (as decoded, before the untangle stage that ends both runs) is kept beside it
    params = pipeline.PipelineParams(reshape=reshaping.ReshapeParams(depth_surface=False, untangle=False))
    decoded = pipeline.run(capture, prepared, contour=contour, texture=False, params=params)
    np.testing.assert_allclose(with_depth.reshape.contour_vertices, decoded.vertices, atol=1e-9)


def test_moves_along_the_rays_keep_every_projection():
    rng = np.random.default_rng(0)
    p = rng.uniform([-1, -1, 2], [1, 1, 3], (50, 3))
    moved = depth_surface.move_along_rays(p, rng.normal(0, 0.05, 50))
    np.testing.assert_allclose(moved[:, :2] / moved[:, 2:], p[:, :2] / p[:, 2:], atol=1e-12)


def test_a_uniform_offset_of_the_front_moves_the_whole_body(prepared, template_capture):
    """The placement's depth was off by 3 cm: the front reads +3 cm, and the unseen back follows it."""
    capture, contour = template_capture
    t, cam = prepared.template, prepared.anchors.camera
    p = cam.to_camera(t.vertices)
    xy, _ = cam.project(t.vertices)
    tris = quads_to_triangles(t.face_vertex_counts, t.face_vertices)
    r = rasterize(xy, p[:, 2] + 0.03, tris, width=cam.width, height=cam.height, supersample=1)
    shifted = dataclasses.replace(capture, depth=np.where(r.covered, np.round(1000 * r.depth), 0).astype(np.uint16),
                                  body_index=r.covered)
    fit = depth_surface.fit_depth_surface(shifted, p, tris)
    assert fit.n_read > 1000
    body = np.setdiff1d(np.arange(t.n_vertices), prepared.anchors.end_indices)
    assert np.median(np.abs(fit.offsets[body] - 0.03)) < 0.004, np.median(fit.offsets[body])


def test_no_person_pixels_means_no_move(prepared, template_capture):
    capture, _ = template_capture
    t, cam = prepared.template, prepared.anchors.camera
    tris = quads_to_triangles(t.face_vertex_counts, t.face_vertices)
    fit = depth_surface.fit_depth_surface(capture, cam.to_camera(t.vertices), tris)   # an empty body mask
    assert fit.n_read == 0 and not fit.offsets.any()


def test_unread_feet_keep_their_depth_when_their_readings_are_off(prepared, template_capture):
    """Readings of the feet (grazing, by the floor) 4 cm too far: left unread, the feet stay where they were."""
    capture, _ = template_capture
    t, cam, anchors = prepared.template, prepared.anchors.camera, prepared.anchors
    p = cam.to_camera(t.vertices)
    xy, _ = cam.project(t.vertices)
    feet = np.concatenate([anchors.end_sets["foot_l"], anchors.end_sets["foot_r"]])
    z = p[:, 2].copy()
    z[feet] += 0.04
    tris = quads_to_triangles(t.face_vertex_counts, t.face_vertices)
    r = rasterize(xy, z, tris, width=cam.width, height=cam.height, supersample=1)
    far_feet = dataclasses.replace(capture, depth=np.where(r.covered, np.round(1000 * r.depth), 0).astype(np.uint16),
                                   body_index=r.covered)
    basis = depth_surface.rigid_groups_basis(t.n_vertices, list(anchors.end_sets.values()))
    read = depth_surface.fit_depth_surface(far_feet, p, tris, basis=basis)
    unread = depth_surface.fit_depth_surface(far_feet, p, tris, basis=basis, unread=feet)
    assert np.median(read.offsets[feet]) > 0.02, np.median(read.offsets[feet])
    assert np.abs(unread.offsets[feet]).max() < 0.005, np.abs(unread.offsets[feet]).max()
    assert not (unread.weights[feet] > 0).any() and np.isnan(unread.observed[feet]).all()


def test_mesh_laplacian_is_degree_minus_adjacency_over_unique_edges():
    from humanmodel_addon.core.depth_surface import mesh_laplacian

    rng = np.random.default_rng(7)
    tris = np.array([[0, 1, 2], [0, 2, 3], [2, 1, 4], [3, 2, 5]])[rng.permutation(4)]  # shared edges, any order
    n = 7                                                                              # vertex 6 in no face
    L = mesh_laplacian(n, tris).toarray()
    A = np.zeros((n, n))
    for a, b, c in tris:
        for i, j in ((a, b), (b, c), (c, a)):
            A[i, j] = A[j, i] = 1.0
    assert np.array_equal(L, np.diag(A.sum(axis=1)) - A)
