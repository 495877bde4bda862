"""Tests of the shared triangle rasteriser (humanmodel_addon/core/raster.py)."""
import numpy as np
import pytest

from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.raster import quads_to_triangles, rasterize


def _area(p):
    return 0.5 * abs((p[1, 0] - p[0, 0]) * (p[2, 1] - p[0, 1]) - (p[1, 1] - p[0, 1]) * (p[2, 0] - p[0, 0]))


def test_raster_single_triangle_coverage_matches_area():
    rng = np.random.default_rng(3)
    for _ in range(20):
        p = rng.uniform(5, 55, (3, 2))
        for s in (1, 4):
            r = rasterize(p, np.ones(3), [[0, 1, 2]], width=60, height=60, supersample=s)
            count = r.coverage().sum()
            # Coverage count differs from the area by at most ~ the perimeter of one sample spacing.
            perimeter = sum(np.linalg.norm(p[i] - p[(i + 1) % 3]) for i in range(3))
            assert abs(count - _area(p)) <= perimeter / s + 1.0


def test_raster_unit_square_two_triangles_cover_each_sample_once():
    # Square with corners on half-integers covers exactly the 10x10 pixels inside; the diagonal is shared.
    sq = np.array([[4.5, 4.5], [14.5, 4.5], [14.5, 14.5], [4.5, 14.5]])
    tris = quads_to_triangles([4], [0, 1, 2, 3])
    r = rasterize(sq, np.ones(4), tris, width=20, height=20, supersample=1)
    assert r.covered.sum() == 100
    # Sample (5..14) inclusive; pixel (4, 4) lies on the boundary corner and belongs to one side's rule.
    assert r.covered[5:15, 5:15].all()
    assert (r.triangle[r.covered] >= 0).all()


def test_raster_shared_edge_no_double_counting():
    # Two triangles sharing an edge through integer sample positions: coverage is the union, no overlap.
    pts = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    tris = np.array([[0, 1, 2], [0, 2, 3]])
    one = [rasterize(pts, np.ones(4), tris[i:i + 1], width=12, height=12).covered for i in range(2)]
    both = rasterize(pts, np.ones(4), tris, width=12, height=12).covered
    assert not (one[0] & one[1]).any()
    assert ((one[0] | one[1]) == both).all()


def test_raster_depth_ordering_of_overlapping_triangles():
    a = np.array([[2.0, 2.0], [30.0, 2.0], [2.0, 30.0]])
    b = a + 3.0
    xy = np.concatenate([a, b])
    z = np.array([2.0, 2.0, 2.0, 1.0, 1.0, 1.0])  # b is nearer
    for order in ([[0, 1, 2], [3, 4, 5]], [[3, 4, 5], [0, 1, 2]]):
        r = rasterize(xy, z, order, width=40, height=40)
        near = order.index([3, 4, 5])
        assert r.triangle[10, 10] == near
        assert r.depth[10, 10] == pytest.approx(1.0)
        assert r.triangle[3, 3] == 1 - near  # only a covers (3, 3)
        assert r.depth[3, 3] == pytest.approx(2.0)
    assert np.isinf(r.depth[39, 39]) and r.triangle[39, 39] == -1


def test_raster_barycentric_interpolation_is_exact_for_affine_attributes():
    rng = np.random.default_rng(7)
    xy = np.array([[3.0, 4.0], [50.0, 9.0], [20.0, 45.0]])
    r = rasterize(xy, np.ones(3), [[0, 1, 2]], width=60, height=60, supersample=2, perspective=False)
    # An affine function of the vertex positions interpolates to the same function of the sample position.
    a, b, c = rng.normal(size=3)
    values = a * xy[:, 0] + b * xy[:, 1] + c
    got = r.interpolate(values)
    ys, xs = np.nonzero(r.covered)
    px = (xs + 0.5) / 2 - 0.5
    py = (ys + 0.5) / 2 - 0.5
    assert np.allclose(got[ys, xs], a * px + b * py + c, atol=1e-4)
    assert np.allclose(r.barycentric[r.covered].sum(axis=1), 1.0, atol=1e-5)


def test_raster_perspective_depth_is_exact_on_a_plane():
    # A plane z = 2 + 0.5 X seen by a pinhole (f = 100, c = 32): perspective interpolation gives its exact depth.
    f, c = 100.0, 32.0
    P = np.array([[-0.5, -0.4, 0.0], [0.5, -0.4, 0.0], [0.0, 0.5, 0.0]])
    P[:, 2] = 2.0 + 0.5 * P[:, 0]
    xy = f * P[:, :2] / P[:, 2:3] + c
    r = rasterize(xy, P[:, 2], [[0, 1, 2]], width=64, height=64)
    ys, xs = np.nonzero(r.covered)
    # Ray through (x, y): X = (x - c) z / f;  z = 2 + 0.5 X  =>  z = 2 / (1 - 0.5 (x - c) / f)
    expected = 2.0 / (1.0 - 0.5 * (xs - c) / f)
    assert np.allclose(r.depth[ys, xs], expected, rtol=1e-9)


def test_raster_skips_triangles_behind_the_camera_and_rejects_bad_indices():
    xy = np.array([[1.0, 1.0], [9.0, 1.0], [1.0, 9.0]])
    r = rasterize(xy, np.array([1.0, -1.0, 1.0]), [[0, 1, 2]], width=10, height=10)
    assert not r.covered.any()
    with pytest.raises(HumanModelError):
        rasterize(xy, np.ones(3), [[0, 1, 3]], width=10, height=10)


def test_raster_quads_to_triangles_fan_and_mixed():
    tris = quads_to_triangles([3, 4, 5], [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11])
    assert tris.tolist() == [[0, 1, 2], [3, 4, 5], [3, 5, 6], [7, 8, 9], [7, 9, 10], [7, 10, 11]]


def test_raster_downsample_and_large_triangle():
    xy = np.array([[-100.0, -100.0], [500.0, -100.0], [-100.0, 500.0]])
    r = rasterize(xy, np.ones(3), [[0, 1, 2]], width=64, height=48, supersample=3)
    assert r.coverage().shape == (48, 64)
    assert r.coverage().min() == 1.0


def test_raster_coverage_only_path_equals_the_z_buffer_coverage():
    # The coverage matte without the z-buffer covers exactly the samples rasterize covers (overlaps included).
    from humanmodel_addon.core.raster import coverage

    rng = np.random.default_rng(11)
    xy = rng.uniform(-5, 45, (60, 2))
    z = rng.uniform(0.5, 2.0, 60)
    z[3] = -1.0  # triangles through a vertex behind the camera are skipped by both
    tris = rng.integers(0, 60, (40, 3))
    for s in (1, 3):
        ref = rasterize(xy, z, tris, width=40, height=30, supersample=s).coverage()
        got = coverage(xy, z, tris, width=40, height=30, supersample=s)
        assert got.shape == (30, 40) and np.array_equal(got, ref)
