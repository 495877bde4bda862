"""Global sampling matting (dissertation §3.3): eq. 3.1-3.5 on hand-computed cases, the search against brute force."""
import numpy as np
import pytest

from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.matting import (SampleMatchProblem, color_cost, depth_cost, estimate_alpha,
                                           global_sampling_matting, sample_match, spatial_cost)
from humanmodel_addon.core.trimap import make_trimap


def test_silhouette_eq31_eq32_hand_computed_pairs():
    I = np.array([0.5, 0.5, 0.5])
    F = np.array([1.0, 1.0, 1.0])
    B = np.array([0.0, 0.0, 0.0])
    a = estimate_alpha(I, F, B)
    assert a == pytest.approx(0.5)
    assert color_cost(I, F, B, a) == pytest.approx(0.0, abs=1e-12)
    # off the F-B line: alpha from the projection, colour cost = distance to the line
    I = np.array([0.6, 0.2, 0.2])
    F = np.array([1.0, 0.0, 0.0])
    a = estimate_alpha(I, F, B)
    assert a == pytest.approx(0.6)
    assert color_cost(I, F, B, a) == pytest.approx(np.sqrt(0.08))
    # F and B not at the origin: I = B + 0.25 (F - B) + e, e orthogonal to F - B
    F = np.array([0.9, 0.3, 0.1])
    B = np.array([0.1, 0.5, 0.3])
    d = F - B
    e = np.cross(d, [0.0, 0.0, 1.0])
    e *= 0.05 / np.linalg.norm(e)
    I = B + 0.25 * d + e
    a = estimate_alpha(I, F, B)
    assert a == pytest.approx(0.25)
    assert color_cost(I, F, B, a) == pytest.approx(0.05)


def test_silhouette_eq31_clamps_and_survives_equal_samples():
    F = np.array([1.0, 1.0, 1.0])
    B = np.array([0.5, 0.5, 0.5])
    assert estimate_alpha(np.array([1.2, 1.2, 1.2]), F, B) == 1.0
    assert estimate_alpha(np.array([0.2, 0.2, 0.2]), F, B) == 0.0
    a = estimate_alpha(np.array([0.3, 0.3, 0.3]), B, B)
    assert np.isfinite(a) and 0.0 <= a <= 1.0
    # clamped alpha: the colour cost is the distance to the nearer endpoint
    I = np.array([1.3, 1.3, 1.3])
    assert color_cost(I, F, B, estimate_alpha(I, F, B)) == pytest.approx(np.sqrt(3) * 0.3)


def test_silhouette_eq33_eq34():
    assert spatial_cost(np.array([3.0, 4.0]), np.array([0.0, 0.0]), np.array(2.5)) == pytest.approx(2.0)
    assert depth_cost(np.array(2.0), np.array(2.1), np.array(3.5)) == pytest.approx(0.1)
    assert depth_cost(np.array(3.4), np.array(2.1), np.array(3.5)) == pytest.approx(0.1)
    assert depth_cost(np.array(np.nan), np.array(2.1), np.array(3.5)) == 0.0


def _disc_scene(rng, n=28, radius=8.0):
    yy, xx = np.mgrid[0:n, 0:n]
    sub = 4
    ys, xs = np.mgrid[0:n * sub, 0:n * sub]
    inside = ((xs + 0.5) / sub - n / 2) ** 2 + ((ys + 0.5) / sub - n / 2) ** 2 <= radius ** 2
    alpha = inside.reshape(n, sub, n, sub).mean(axis=(1, 3))
    fg = np.array([200.0, 60.0, 40.0]) + rng.normal(0, 12, (n, n, 3))
    bg = np.array([40.0, 90.0, 180.0]) + 30 * np.sin(xx / 3.0)[..., None] + rng.normal(0, 12, (n, n, 3))
    img = alpha[..., None] * fg + (1 - alpha[..., None]) * bg
    color = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    depth = np.where(alpha > 0.5, 1.5, 3.0).astype(np.float32)
    return color, alpha, depth


def test_silhouette_problem_cost_composes_eq31_to_eq35():
    rng = np.random.default_rng(0)
    color, alpha, depth = _disc_scene(rng)
    trimap = make_trimap(alpha >= 0.5, window=5)
    prob = SampleMatchProblem(color, trimap, depth, w_c=0.7, w_s=0.1, w_d=0.1)
    fi = rng.integers(0, len(prob.fg_yx), prob.n_pixels)
    bj = rng.integers(0, len(prob.bg_yx), prob.n_pixels)
    cost, a = prob.cost(slice(None), fi, bj)
    img = color.astype(np.float64) / 255
    uy, ux = prob.unknown_yx.T
    fy, fx = prob.fg_yx[fi].T
    by, bx = prob.bg_yx[bj].T
    I, F, B = img[uy, ux], img[fy, fx], img[by, bx]
    a_ref = estimate_alpha(I, F, B)
    xi = np.stack([ux, uy], 1).astype(float)
    mf = np.array([np.min(np.hypot(*(prob.fg_yx[:, ::-1] - p).T)) for p in xi])
    mb = np.array([np.min(np.hypot(*(prob.bg_yx[:, ::-1] - p).T)) for p in xi])
    ref = (0.7 * color_cost(I, F, B, a_ref)
           + 0.1 * spatial_cost(np.stack([fx, fy], 1), xi, mf)
           + 0.1 * spatial_cost(np.stack([bx, by], 1), xi, mb)
           + 0.1 * depth_cost(depth[uy, ux], depth[fy, fx], depth[by, bx]))
    np.testing.assert_allclose(a, a_ref, atol=1e-5)
    np.testing.assert_allclose(cost, ref, rtol=1e-4, atol=1e-5)


def _smooth_scene(rng, n, radius, noise):
    """A disc on smooth colour gradients: intensity order is meaningful, as SampleMatch assumes."""
    yy, xx = np.mgrid[0:n, 0:n]
    sub = 4
    ys, xs = np.mgrid[0:n * sub, 0:n * sub]
    inside = ((xs + 0.5) / sub - n / 2) ** 2 + ((ys + 0.5) / sub - n / 2) ** 2 <= radius ** 2
    alpha = inside.reshape(n, sub, n, sub).mean(axis=(1, 3))
    fg = (np.array([200.0, 60.0, 40.0]) + 40 * np.stack([np.cos(xx / 4.0), np.sin(yy / 5.0), 0 * xx], -1)
          + rng.normal(0, noise, (n, n, 3)))
    bg = (np.array([40.0, 90.0, 180.0]) + 50 * np.stack([np.sin(yy / 4.0), 0 * xx, np.cos(xx / 6.0)], -1)
          + rng.normal(0, noise, (n, n, 3)))
    img = alpha[..., None] * fg + (1 - alpha[..., None]) * bg
    color = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return color, alpha, np.where(alpha > 0.5, 1.5, 3.0).astype(np.float32)


def _brute_force(prob):
    n_f, n_b = len(prob.fg_yx), len(prob.bg_yx)
    ff, bb = np.meshgrid(np.arange(n_f), np.arange(n_b), indexing="ij")
    ff, bb = ff.ravel(), bb.ravel()
    best = np.empty(prob.n_pixels, np.float32)
    for p in range(prob.n_pixels):
        c, _ = prob.cost(np.full(len(ff), p), ff, bb)
        best[p] = c.min()
    return best


def test_silhouette_search_finds_brute_force_best_pair():
    # a few hundred pairs: SampleMatch is a randomised search, so "finds" means all but the odd pixel
    # reach the enumerated optimum and none is worse than where it started
    rng = np.random.default_rng(1)
    color, alpha, depth = _smooth_scene(rng, 14, 3.5, 2.0)
    prob = SampleMatchProblem(color, make_trimap(alpha >= 0.5, window=3), depth, w_c=0.9, w_s=0.04, w_d=0.02)
    assert len(prob.fg_yx) * len(prob.bg_yx) < 1000
    best = _brute_force(prob)
    init, _ = prob.cost(slice(None), prob.nearest_fg, prob.nearest_bg)
    fi, bj, cost, _ = sample_match(prob, iterations=50, seed=3)
    assert np.all(cost >= best - 1e-6)  # nothing beats the enumeration
    assert np.all(cost <= init + 1e-7)
    assert np.mean(cost <= best + 1e-6) >= 0.97
    # the reported cost is the cost of the reported pair
    again, _ = prob.cost(slice(None), fi, bj)
    np.testing.assert_allclose(again, cost, atol=1e-7)


def test_silhouette_search_nearly_optimal_on_larger_problem():
    rng = np.random.default_rng(1)
    color, alpha, depth = _smooth_scene(rng, 24, 7.0, 2.0)
    prob = SampleMatchProblem(color, make_trimap(alpha >= 0.5, window=3), depth, w_c=0.9, w_s=0.04, w_d=0.02)
    best = _brute_force(prob)
    init, _ = prob.cost(slice(None), prob.nearest_fg, prob.nearest_bg)
    _, _, cost, _ = sample_match(prob, iterations=10, seed=3)
    assert np.all(cost <= init + 1e-7)  # never worse than the spatially closest pair it starts from
    assert np.mean(cost <= best + 1e-6) >= 0.85
    assert np.mean(cost - best) < 0.25 * np.mean(init - best)  # closes most of the gap left by the start


def test_silhouette_matting_recovers_alpha_and_is_deterministic():
    rng = np.random.default_rng(2)
    color, alpha, depth = _disc_scene(rng, n=40, radius=12.0)
    trimap = make_trimap(alpha >= 0.5, window=7)
    r1 = global_sampling_matting(color, trimap, depth, seed=5)
    r2 = global_sampling_matting(color, trimap, depth, seed=5)
    np.testing.assert_array_equal(r1.alpha, r2.alpha)
    u = trimap == 128
    assert np.abs(r1.alpha[u] - alpha[u]).mean() < 0.1
    assert np.all(r1.alpha[trimap == 255] == 1) and np.all(r1.alpha[trimap == 0] == 0)
    assert r1.alpha.dtype == np.float32 and r1.alpha.shape == alpha.shape


def test_silhouette_matting_rejects_bad_weights_and_trimaps():
    rng = np.random.default_rng(3)
    color, alpha, depth = _disc_scene(rng)
    trimap = make_trimap(alpha >= 0.5, window=5)
    with pytest.raises(HumanModelError, match="w_c \\+ 2 w_s \\+ w_d = 1"):
        global_sampling_matting(color, trimap, depth, w_c=0.5, w_s=0.5, w_d=0.5)
    no_fg = np.where(trimap == 255, 128, trimap).astype(np.uint8)
    with pytest.raises(HumanModelError, match="no known foreground"):
        global_sampling_matting(color, no_fg, depth)
    no_bg = np.where(trimap == 0, 128, trimap).astype(np.uint8)
    with pytest.raises(HumanModelError, match="no known background"):
        global_sampling_matting(color, no_bg, depth)


def _levin_laplacian_dense(img, eps):
    """Levin et al.'s matting Laplacian over every interior 3x3 window, by loops (the reference)."""
    H, W = img.shape[:2]
    L = np.zeros((H * W, H * W))
    for cy in range(1, H - 1):
        for cx in range(1, W - 1):
            ids = [(cy + dy) * W + cx + dx for dy in (-1, 0, 1) for dx in (-1, 0, 1)]
            I = img.reshape(-1, 3)[ids]
            mu = I.mean(axis=0)
            S = np.linalg.inv((I - mu).T @ (I - mu) / 9 + eps / 9 * np.eye(3))
            L[np.ix_(ids, ids)] += np.eye(9) - (1 + (I - mu) @ S @ (I - mu).T) / 9
    return L


def test_silhouette_laplacian_stencil_matches_levin_on_unknown_rows():
    from humanmodel_addon.core.matting import matting_laplacian_stencil

    rng = np.random.default_rng(4)
    color = rng.integers(0, 256, (11, 12, 3)).astype(np.uint8)
    trimap = np.zeros((11, 12), np.uint8)
    trimap[2:9, 6:10] = 255
    trimap[3:8, 4:7] = 128
    L = _levin_laplacian_dense(color / 255.0, 1e-4)
    stencil, nb = matting_laplacian_stencil(color, trimap, eps=1e-4)
    x = rng.random(color.shape[0] * color.shape[1])
    u = np.flatnonzero(trimap.ravel() == 128)
    np.testing.assert_allclose((stencil * x[nb]).sum(axis=0), (L @ x)[u], atol=1e-9)
    # constants are in its null space
    np.testing.assert_allclose(stencil.sum(axis=0), 0.0, atol=1e-9)


def test_silhouette_refine_alpha_denoises_low_confidence_pixels_and_keeps_known():
    from humanmodel_addon.core.matting import refine_alpha

    rng = np.random.default_rng(5)
    color, alpha, _ = _smooth_scene(rng, 30, 9.0, 1.0)
    trimap = make_trimap(alpha >= 0.5, window=5)
    u = trimap == 128
    noisy = np.where(trimap == 255, 1.0, 0.0).astype(np.float32)
    noisy[u] = np.clip(alpha[u] + rng.normal(0, 0.3, u.sum()), 0, 1)
    confidence = np.full(alpha.shape, 0.05)
    out = refine_alpha(color, trimap, noisy, confidence, data_weight=0.1)
    assert out.shape == alpha.shape and out.dtype == np.float32
    np.testing.assert_array_equal(out[~u], noisy[~u])
    assert out.min() >= 0 and out.max() <= 1
    assert np.abs(out[u] - alpha[u]).mean() < 0.5 * np.abs(noisy[u] - alpha[u]).mean()
    # fully confident pixels keep their sampled alpha (the data term dominates)
    kept = refine_alpha(color, trimap, noisy, np.full(alpha.shape, 1e6), data_weight=1.0)
    np.testing.assert_allclose(kept[u], noisy[u], atol=1e-3)


def test_silhouette_refine_alpha_band_on_the_image_border():
    from humanmodel_addon.core.matting import refine_alpha

    rng = np.random.default_rng(6)
    color, alpha, _ = _smooth_scene(rng, 24, 8.0, 1.0)
    trimap = make_trimap(alpha >= 0.5, window=5)
    trimap[:, :2] = 128  # the band touches the left border
    sampled = np.where(trimap == 255, 1.0, 0.0).astype(np.float32)
    out = refine_alpha(color, trimap, sampled, np.full(alpha.shape, 0.5))
    assert np.all(np.isfinite(out)) and out.min() >= 0 and out.max() <= 1


def test_silhouette_refine_alpha_sees_only_the_band_and_its_two_pixel_surroundings():
    from humanmodel_addon.core.matting import refine_alpha

    rng = np.random.default_rng(7)
    color, alpha, _ = _smooth_scene(rng, 30, 9.0, 1.0)
    trimap = make_trimap(alpha >= 0.5, window=5)
    u = trimap == 128
    rows, cols = np.nonzero(u.any(axis=1))[0], np.nonzero(u.any(axis=0))[0]
    assert rows[0] >= 2 and cols[0] >= 2 and rows[-1] <= 27 and cols[-1] <= 27  # the band stays off the border
    sampled = np.where(trimap == 255, 1.0, 0.0).astype(np.float32)
    sampled[u] = np.clip(alpha[u] + rng.normal(0, 0.3, u.sum()), 0, 1)
    confidence = rng.random(alpha.shape)
    alone = refine_alpha(color, trimap, sampled, confidence)
    # the same scene inside a larger image of unrelated colours, known background around it
    big_color = rng.integers(0, 256, (60, 70, 3)).astype(np.uint8)
    big_trimap = np.zeros((60, 70), np.uint8)
    big_sampled = np.zeros((60, 70), np.float32)
    big_conf = rng.random((60, 70))
    box = (slice(13, 43), slice(21, 51))
    big_color[box], big_trimap[box], big_sampled[box], big_conf[box] = color, trimap, sampled, confidence
    inside = refine_alpha(big_color, big_trimap, big_sampled, big_conf)
    np.testing.assert_allclose(inside[box], alone, atol=1e-6)
    outside = np.ones((60, 70), bool)
    outside[box] = False
    np.testing.assert_array_equal(inside[outside], big_sampled[outside])


def test_silhouette_refinement_solver_matches_a_dense_solve():
    from scipy import sparse

    from humanmodel_addon.core.matting import _jacobi_cg

    rng = np.random.default_rng(8)
    n = 40
    m = rng.normal(size=(n, n))
    dense = m @ m.T + n * np.eye(n)  # symmetric positive definite
    b = rng.normal(size=n)
    x = _jacobi_cg(sparse.csr_matrix(dense.astype(np.float32)), b.astype(np.float32), np.zeros(n, np.float32),
                   (1.0 / np.diag(dense)).astype(np.float32), 60)
    assert x.dtype == np.float32
    np.testing.assert_allclose(x, np.linalg.solve(dense, b), atol=1e-4)
    # an exact start stays put
    exact = np.linalg.solve(dense, b).astype(np.float32)
    again = _jacobi_cg(sparse.csr_matrix(dense.astype(np.float32)), (dense @ exact).astype(np.float32), exact,
                       (1.0 / np.diag(dense)).astype(np.float32), 5)
    np.testing.assert_allclose(again, exact, atol=1e-5)
