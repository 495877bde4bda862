"""The speed paths of issue 22 give the same results as the plain code they replace."""
import dataclasses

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
