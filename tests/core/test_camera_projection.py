"""Camera projection: the one place pixels come from camera points, and its inverse."""
import cv2
import numpy as np

from humanmodel_addon.core.camera import back_project, intrinsics_matrix, project_points

K = intrinsics_matrix(525.0, 524.0, 319.5, 239.5)


def _points(seed=0, n=200):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-0.8, 0.8, n), rng.uniform(-1.0, 1.0, n), rng.uniform(1.5, 4.0, n)])


def test_pinhole_matches_opencv():
    p = _points()
    xy, _ = cv2.projectPoints(p.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, np.zeros(5))
    np.testing.assert_allclose(project_points(p, K), xy.reshape(-1, 2), atol=1e-9)
    np.testing.assert_allclose(project_points(p, K, np.zeros(5)), xy.reshape(-1, 2), atol=1e-9)


def test_back_project_inverts_project_with_and_without_distortion():
    p = _points(1)
    for dist in (None, np.array([0.05, -0.02, 0.001, -0.001, 0.0])):
        xy = project_points(p, K, dist)
        np.testing.assert_allclose(back_project(xy, p[:, 2], K, dist), p, atol=1e-6)


def test_pixel_centres_map_to_uv_texel_centres():
    from humanmodel_addon.core.camera import pixels_to_uv

    uv = pixels_to_uv(np.array([[0.0, 0.0], [639.0, 479.0], [-0.5, -0.5]]), 640, 480)
    np.testing.assert_allclose(uv, [[0.5 / 640, 1 - 0.5 / 480], [1 - 0.5 / 640, 0.5 / 480], [0.0, 1.0]])


def test_uv_to_pixels_inverts_pixels_to_uv_and_keeps_the_dtype():
    from humanmodel_addon.core.camera import pixels_to_uv, uv_to_pixels

    rng = np.random.default_rng(7)
    xy = rng.uniform(-0.5, 639.5, (50, 2)) * [1.0, 0.75]
    np.testing.assert_allclose(uv_to_pixels(pixels_to_uv(xy, 640, 480), 640, 480), xy, atol=1e-9)
    grid = pixels_to_uv(xy, 640, 480).reshape(5, 10, 2).astype(np.float32)  # an (H, W, 2) UV image
    back = uv_to_pixels(grid, 640, 480)
    assert back.shape == (5, 10, 2) and back.dtype == np.float32
    np.testing.assert_allclose(back.reshape(-1, 2), xy, atol=1e-3)
