"""The speed paths of issue 22 give the same results as the plain code they replace."""
import dataclasses
import pickle

import numpy as np

from humanmodel_addon.core import rough_mask
from humanmodel_addon.core.capture import Calibration, Capture, Intrinsics
from humanmodel_addon.core.texture.fill import masked_copy, pull_push


def _capture(rng, *, shift=0.0):
    intr = Intrinsics(fx=300.0, fy=300.0, cx=31.5, cy=23.5, width=64, height=48, distortion=(0.05, -0.01, 0, 0, 0))
    cal = Calibration(color=intr, depth=intr, rotation=np.eye(3), translation=np.array([0.025 + shift, 0.0, 0.0]))
    depth = rng.integers(800, 3000, (48, 64)).astype(np.uint16)
    depth[rng.random((48, 64)) < 0.1] = 0
    return Capture(color=np.zeros((48, 64, 3), np.uint8), depth=depth, body_index=np.zeros((48, 64), bool),
                   calibration=cal, device="test")


def test_speed_depth_to_color_mapping_reused_only_for_the_same_inputs():
    rng = np.random.default_rng(5)
    cap = _capture(rng)
    xy, z = rough_mask.map_depth_to_color(cap, fallback_depth=1.5)
    again = rough_mask.map_depth_to_color(cap, fallback_depth=1.5)
    assert again[0] is xy and again[1] is z and not xy.flags.writeable
    rough_mask._LAST_MAPPING.clear()
    fresh = rough_mask.map_depth_to_color(cap, fallback_depth=1.5)
    assert np.array_equal(fresh[0], xy, equal_nan=True) and np.array_equal(fresh[1], z, equal_nan=True)
    # another depth image, calibration or fallback depth is mapped anew
    other_depth = dataclasses.replace(cap, depth=cap.depth + np.uint16(7))
    other_cal = _capture(np.random.default_rng(5), shift=0.01)
    for capture, fallback in ((other_depth, 1.5), (other_cal, 1.5), (cap, 2.0)):
        got = rough_mask.map_depth_to_color(capture, fallback_depth=fallback)
        rough_mask._LAST_MAPPING.clear()
        want = rough_mask.map_depth_to_color(capture, fallback_depth=fallback)
        assert np.array_equal(got[0], want[0], equal_nan=True) and np.array_equal(got[1], want[1], equal_nan=True)
        assert not np.array_equal(got[0], xy, equal_nan=True) or not np.array_equal(got[1], z, equal_nan=True)


def test_speed_masked_copy_writes_into_a_view_like_copyto():
    rng = np.random.default_rng(9)
    for channels in (1, 3, 6):
        big = rng.uniform(0, 255, (40, 50, channels)).astype(np.float32)
        src = rng.uniform(0, 255, (20, 30, channels)).astype(np.float32)
        mask = rng.random((20, 30)) < 0.4
        want = big.copy()
        np.copyto(want[5:25, 10:40], src, where=mask[..., None])
        got = big.copy()
        out = masked_copy(src, mask, got[5:25, 10:40])
        assert np.array_equal(got, want) and np.array_equal(out, want[5:25, 10:40])


def test_speed_pull_push_single_channel_matches_three_identical_channels():
    # (OpenCV resizes one and three channels on different vector paths: equal to float32 rounding.)
    rng = np.random.default_rng(4)
    grey = rng.uniform(0, 255, (33, 20, 1)).astype(np.float32)
    known = rng.random((33, 20)) < 0.15
    one = pull_push(grey, known)
    three = pull_push(np.repeat(grey, 3, axis=2), known)
    assert one.shape == (33, 20, 1)
    for k in range(3):
        np.testing.assert_allclose(three[..., k], one[..., 0], rtol=1e-6)
    np.testing.assert_array_equal(one[known], grey[known])


def _meshes():
    import importlib.util
    import pathlib

    spec = importlib.util.spec_from_file_location(
        "mv_meshes_speed", pathlib.Path(__file__).with_name("test_mean_value_meshes.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_speed_decode_split_cache_and_carried_gradient_change_nothing():
    from humanmodel_addon.core import mean_value as mv
    from humanmodel_addon.core.mean_value import decoding

    V, c, f = _meshes().quad_sphere(5)
    rng = np.random.default_rng(2)
    anchors = np.unique(np.concatenate([np.nonzero(V[:, 0] > 0.7 * V[:, 0].max())[0],
                                        rng.choice(len(V), 12, replace=False)]))
    enc = mv.encode(V, c, f, anchors)
    A = V[anchors] * np.array([1.2, 0.9, 1.05])
    params = mv.MeanValueParams(schedule="fast", direct=True, final_gn_iterations=8, refactor_steps=2,
                                secant_memory=4)
    first = mv.decode(enc, A, params=params)
    kept = enc.full_objective
    again = mv.decode(enc, A, params=params)          # the objective and its split are kept with the encoding
    assert enc.full_objective is kept and kept.split() is kept.split()
    assert np.array_equal(first.vertices, again.vertices) and first.g == again.g
    sent = pickle.loads(pickle.dumps(enc))            # a copy sent to a worker carries no objective...
    assert "full_objective" not in vars(sent) and "full_objective" in vars(enc)
    third = mv.decode(sent, A, params=params)         # ... and makes the same one
    assert np.array_equal(first.vertices, third.vertices) and first.g == third.g
    free = np.ones(len(V), bool)
    free[anchors] = False
    assert np.array_equal(kept.free, free) and not kept.free.flags.writeable
    X = first.vertices + 0.01 * rng.normal(size=V.shape) * free[:, None]
    one = kept.restricted(X)
    two = kept.restricted(first.vertices)
    assert one.rs is two.rs and one.constant == two.constant   # the anchors' own rings did not move
    fresh = decoding.Objective(enc.full_rings(), free).restricted(X)
    assert np.array_equal(fresh.rs.owners, one.rs.owners) and fresh.value(X) == one.value(X)
    # a line search that brings the gradient back gives the same step and the gradient at it
    step = 0.01 * rng.normal(size=(int(free.sum()), 3))
    got: list = []
    X1, g1, a1 = decoding.line_search(one, X, step, one.value(X) + 1.0, halvings=3, gradient=got)
    X2, g2, a2 = decoding.line_search(one, X, step, one.value(X) + 1.0, halvings=3)
    assert np.array_equal(X1, X2) and g1 == g2 and a1 == a2 == 1.0
    assert len(got) == 1 and np.array_equal(got[0], one.gradient(X1)[1])


def test_speed_png_bytes_round_trip():
    import cv2

    from humanmodel_addon.core import stage_images

    rng = np.random.default_rng(12)
    img = rng.integers(0, 256, (20, 30, 3), dtype=np.uint8)
    decoded = cv2.cvtColor(cv2.imdecode(np.frombuffer(stage_images.png_bytes(img), np.uint8), cv2.IMREAD_COLOR),
                           cv2.COLOR_BGR2RGB)
    assert np.array_equal(decoded, img)
    rgba = rng.integers(0, 256, (5, 6, 4), dtype=np.uint8)
    back = cv2.imdecode(np.frombuffer(stage_images.png_bytes(rgba), np.uint8), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(cv2.cvtColor(back, cv2.COLOR_BGRA2RGBA), rgba)
