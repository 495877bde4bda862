"""The dissertation's metrics on hand-made cases with known answers, plus oracles."""
import cv2
import numpy as np
import pytest
from scipy.spatial.distance import cdist

from humanmodel_addon.core import evaluation
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.evaluation import (alpha_errors, contour_diff, contour_diff_masks, contour_pixels,
                                              texture_false_rates)


# ---------------------------------------------------------------- Diff (§6.3.1)


def test_evaluation_contour_diff_known_values():
    assert contour_diff([[0, 0], [3, 4]], [[0, 0]]) == pytest.approx(2.5)
    assert contour_diff([[5, 5], [6, 6]], [[5, 5], [6, 6], [100, 100]]) == 0.0
    # one-sided: the mean is over the generated contour only
    assert contour_diff([[0, 0]], [[0, 0], [10, 0]]) == 0.0
    assert contour_diff([[0, 0], [10, 0]], [[0, 0]]) == pytest.approx(5.0)


def test_evaluation_contour_diff_matches_brute_force():
    rng = np.random.default_rng(0)
    gen = rng.uniform(0, 100, (300, 2))
    real = rng.integers(0, 100, (200, 2))
    assert contour_diff(gen, real) == pytest.approx(cdist(gen, real).min(axis=1).mean(), rel=1e-12)


def test_evaluation_contour_diff_rejects_bad_input():
    with pytest.raises(HumanModelError, match="no contour pixels"):
        contour_diff(np.zeros((0, 2)), [[0, 0]])
    with pytest.raises(HumanModelError, match=r"expected \(N, 2\)"):
        contour_diff([[0, 0, 0]], [[0, 0]])
    with pytest.raises(HumanModelError, match="finite"):
        contour_diff([[np.nan, 0]], [[0, 0]])


def test_evaluation_contour_pixels_square_and_plus():
    mask = np.zeros((5, 5), bool)
    mask[1:4, 1:4] = True
    xy = contour_pixels(mask)
    assert len(xy) == 8 and [2, 2] not in xy.tolist()
    plus = np.zeros((5, 5), bool)
    plus[2, 1:4] = plus[1:4, 2] = True
    assert [2, 2] not in contour_pixels(plus).tolist()           # 4-neighbours all inside
    assert [2, 2] in contour_pixels(plus, neighbours=8).tolist()  # diagonal neighbours outside
    full = np.ones((3, 4), bool)
    assert len(contour_pixels(full)) == 10  # image border counts as outside
    single = np.zeros((3, 3), bool)
    single[0, 2] = True
    assert contour_pixels(single).tolist() == [[2, 0]]  # (x, y)


def test_evaluation_contour_pixels_match_opencv_borders():
    # Suzuki–Abe borders (cv2.findContours) are the foreground pixels with a 4-neighbour in the background.
    mask = np.zeros((60, 80), np.uint8)
    cv2.ellipse(mask, (40, 30), (25, 15), 20, 0, 360, 1, -1)
    cv2.circle(mask, (40, 30), 5, 0, -1)  # a hole: its border counts too
    contours, _ = cv2.findContours(mask, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    expected = {tuple(p) for c in contours for p in c.reshape(-1, 2)}
    assert {tuple(p) for p in contour_pixels(mask.astype(bool))} == expected


def test_evaluation_contour_diff_masks_grown_square():
    real = np.zeros((40, 40), bool)
    real[10:30, 10:30] = True
    grown = np.zeros((40, 40), bool)
    grown[8:32, 8:32] = True
    g, r = contour_pixels(grown), contour_pixels(real)
    expected = cdist(g, r).min(axis=1).mean()
    assert contour_diff_masks(grown, real) == pytest.approx(expected)
    assert 2.0 < contour_diff_masks(grown, real) < 2.2  # straight runs at exactly 2 px, corners a bit more
    assert contour_diff_masks(real, real) == 0.0
    with pytest.raises(HumanModelError, match="generated mask is empty"):
        contour_diff_masks(np.zeros((40, 40), bool), real)
    with pytest.raises(HumanModelError, match="differs"):
        contour_diff_masks(grown, real[:, :39])


# ---------------------------------------------------------------- texture false rates (§6.3.3)


def test_evaluation_texture_rates_shifted_model():
    true = np.zeros((100, 100), bool)
    true[10:20, 10:20] = True  # n_t = 100
    model = np.zeros_like(true)
    model[10:20, 12:22] = True  # 2 columns of background on the model, 2 columns of texture missed
    rates = texture_false_rates(model, true)
    assert rates["n_t"] == 100
    assert rates["false_positives"] == 20 and rates["false_negatives"] == 20
    # both divided by n_t, not by the number of background pixels (9900)
    assert rates["false_positive_rate"] == pytest.approx(0.2)
    assert rates["false_negative_rate"] == pytest.approx(0.2)
    assert rates["total_false_rate"] == pytest.approx(0.4)


def test_evaluation_texture_rates_explicit_lookup_masks():
    true = np.zeros((20, 20), bool)
    true[5:15, 5:15] = True
    model = true.copy()  # geometry exact ...
    background = np.zeros_like(true)
    background[5:15, 5] = True  # ... but the texture of one model column came from the background
    background[0, 0] = True     # outside the model: ignored
    shown = true.copy()
    shown[5:15, 14] = False     # one column of texture never appears on the model
    rates = texture_false_rates(model, true, background_on_model_mask=background, texture_shown_mask=shown)
    assert rates["false_positives"] == 10 and rates["false_negatives"] == 10
    assert rates["false_positive_rate"] == pytest.approx(0.1)
    perfect = texture_false_rates(true, true)
    assert perfect["total_false_rate"] == 0.0


def test_evaluation_texture_rates_errors():
    with pytest.raises(HumanModelError, match="n_t = 0"):
        texture_false_rates(np.ones((4, 4), bool), np.zeros((4, 4), bool))
    with pytest.raises(HumanModelError, match="bool mask"):
        texture_false_rates(np.ones((4, 4), np.uint8), np.ones((4, 4), bool))


# ---------------------------------------------------------------- alpha SAD / MSE (technical notes §4.3)


def test_evaluation_alpha_errors_known_values():
    trimap = np.array([[0, 128, 128], [255, 128, 128]], np.uint8)
    true = np.array([[0.0, 0.5, 1.0], [1.0, 0.0, 0.25]])
    alpha = np.array([[0.9, 0.75, 1.0], [0.0, 0.5, 0.25]])  # errors in known pixels are ignored
    errors = alpha_errors(alpha, true, trimap)
    assert errors["n_unknown"] == 4
    assert errors["sad"] == pytest.approx((0.25 + 0.0 + 0.5 + 0.0) / 1000)
    assert errors["mse"] == pytest.approx((0.0625 + 0.25) / 4)


def test_evaluation_alpha_errors_uint8_equals_float():
    rng = np.random.default_rng(1)
    a = rng.integers(0, 256, (30, 30)).astype(np.uint8)
    t = rng.integers(0, 256, (30, 30)).astype(np.uint8)
    trimap = np.where(rng.random((30, 30)) < 0.5, 128, 255).astype(np.uint8)
    as_uint8 = alpha_errors(a, t, trimap)
    as_float = alpha_errors(a / 255.0, t / 255.0, trimap)
    assert as_uint8["sad"] == pytest.approx(as_float["sad"]) and as_uint8["mse"] == pytest.approx(as_float["mse"])


def test_evaluation_alpha_errors_refuse_bad_input():
    trimap = np.full((4, 4), 128, np.uint8)
    with pytest.raises(HumanModelError, match="no unknown pixels"):
        alpha_errors(np.zeros((4, 4)), np.zeros((4, 4)), np.zeros((4, 4), np.uint8))
    with pytest.raises(HumanModelError, match=r"within \[0, 1\]"):
        alpha_errors(np.full((4, 4), 2.0), np.zeros((4, 4)), trimap)
    with pytest.raises(HumanModelError, match="one shape"):
        alpha_errors(np.zeros((4, 4)), np.zeros((4, 5)), trimap)


# ---------------------------------------------------------------- corner accuracy (§4.4.1), re-exported


def test_evaluation_reexports_corner_accuracy():
    from humanmodel_addon.core import evaluation_corners as corners

    assert {"corner_accuracy", "match_corners"} <= set(corners.__all__)
    for name in corners.__all__:
        assert getattr(evaluation, name) is getattr(corners, name)
