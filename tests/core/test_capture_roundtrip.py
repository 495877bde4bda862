"""Capture save/load round trip, atomic writes and overwrite rules."""
import json
import os

import numpy as np
import pytest

from humanmodel_addon.core.capture import (BODY_INDEX_FILE, COLOR_FILE, DEPTH_FILE, DEPTH_TO_COLOR_FILE, INFERRED,
                                           JSON_FILE, NOT_TRACKED, SCHEMA_VERSION, TRACKED, Calibration, Capture,
                                           Face, Intrinsics, Joints, load_capture, save_capture, validate_capture)
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.skeleton import JOINT_NAMES


def make_capture(rng, *, size=(64, 48), depth_size=None, full=True):
    W, H = size
    w, h = depth_size or size
    color = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    depth = rng.integers(0, 65536, (h, w), dtype=np.uint16)
    depth[0, 0] = 0
    body = np.zeros((h, w), bool)
    body[h // 4:3 * h // 4, w // 3:2 * w // 3] = True
    if not full:
        return Capture(color=color, depth=depth)
    positions = rng.normal(size=(20, 3))
    positions[:, 2] = rng.uniform(1.5, 3.0, 20)
    states = np.full(20, TRACKED, np.int8)
    states[5] = INFERRED
    states[7] = NOT_TRACKED
    positions[7] = np.nan
    states[11] = NOT_TRACKED  # not tracked but with a finite position, as the SDK reports (0, 0, 0)
    calibration = Calibration(
        color=Intrinsics(fx=rng.uniform(40, 60), fy=51.25, cx=W / 2 - 0.5, cy=H / 2 - 0.5, width=W, height=H,
                         distortion=tuple(rng.normal(0, 0.1, 5))),
        depth=Intrinsics(fx=55.0, fy=55.5, cx=w / 2, cy=h / 2, width=w, height=h),
        rotation=np.array([[np.cos(0.01), -np.sin(0.01), 0], [np.sin(0.01), np.cos(0.01), 0], [0, 0, 1]]),
        translation=np.array([0.025, -0.001, 0.0003]))
    d2c = rng.uniform(0, W - 1, (h, w, 2)).astype(np.float32)
    d2c[0, :3] = np.nan
    return Capture(color=color, depth=depth, body_index=body, joints=Joints(positions, states),
                   calibration=calibration, depth_to_color=d2c,
                   face=Face(position=np.array([0.01, -0.6, 2.1]), scale=1.0123456789, rotation=np.array([1, -2, 3.5])),
                   timestamps={"color": 1305031102.175304, "depth": 1305031102.160407, "skeleton": 0.1 + 0.2},
                   device="kinect-v1", source="")


def test_capture_roundtrip_is_exact(tmp_path):
    rng = np.random.default_rng(1)
    capture = make_capture(rng)
    save_capture(capture, tmp_path / "p1")
    loaded = load_capture(tmp_path / "p1")
    assert loaded == capture
    assert loaded.joints.positions.dtype == np.float64 and loaded.joints.states.dtype == np.int8
    assert np.isnan(loaded.joints.positions[7]).all()
    assert loaded.timestamps["skeleton"] == 0.1 + 0.2
    assert sorted(os.listdir(tmp_path / "p1")) == sorted([JSON_FILE, COLOR_FILE, DEPTH_FILE, BODY_INDEX_FILE,
                                                            DEPTH_TO_COLOR_FILE])


def test_capture_roundtrip_different_color_and_depth_sizes(tmp_path):
    rng = np.random.default_rng(2)
    capture = make_capture(rng, size=(96, 54), depth_size=(64, 53))
    save_capture(capture, tmp_path / "v2like")
    assert load_capture(tmp_path / "v2like") == capture


def test_capture_roundtrip_minimal_has_warnings_and_no_optional_files(tmp_path):
    rng = np.random.default_rng(3)
    capture = make_capture(rng, full=False)
    warnings = save_capture(capture, tmp_path / "m")
    assert any("body mask" in w for w in warnings) and any("skeleton" in w for w in warnings)
    assert sorted(os.listdir(tmp_path / "m")) == sorted([JSON_FILE, COLOR_FILE, DEPTH_FILE])
    assert load_capture(tmp_path / "m") == capture


def test_capture_files_are_what_the_format_says(tmp_path):
    import cv2
    rng = np.random.default_rng(4)
    capture = make_capture(rng)
    save_capture(capture, tmp_path / "c")
    bgr = cv2.imread(str(tmp_path / "c" / COLOR_FILE), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(bgr[..., ::-1], capture.color)  # cv2 is BGR on disk-reading; the file holds RGB
    depth = cv2.imread(str(tmp_path / "c" / DEPTH_FILE), cv2.IMREAD_ANYDEPTH)
    assert depth.dtype == np.uint16 and np.array_equal(depth, capture.depth)
    body = cv2.imread(str(tmp_path / "c" / BODY_INDEX_FILE), cv2.IMREAD_UNCHANGED)
    assert body.dtype == np.uint8 and set(np.unique(body)) == {0, 255}
    assert np.array_equal(body == 255, capture.body_index)
    d2c = np.load(tmp_path / "c" / DEPTH_TO_COLOR_FILE, allow_pickle=False)
    assert d2c.dtype == np.float32
    doc = json.loads((tmp_path / "c" / JSON_FILE).read_text())
    assert doc["schema_version"] == SCHEMA_VERSION
    assert set(doc["joints"]) == set(JOINT_NAMES)
    assert doc["joints"]["HandLeft"] == {"position": None, "state": "not_tracked"}
    assert doc["joints"]["ElbowLeft"]["state"] == "inferred"


def test_capture_save_refuses_existing_capture_unless_overwrite(tmp_path):
    rng = np.random.default_rng(5)
    first, second = make_capture(rng), make_capture(rng)
    save_capture(first, tmp_path / "p")
    with pytest.raises(HumanModelError, match="overwrite=True"):
        save_capture(second, tmp_path / "p")
    assert load_capture(tmp_path / "p") == first
    save_capture(second, tmp_path / "p", overwrite=True)
    assert load_capture(tmp_path / "p") == second
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p"]  # no temporary or backup folder left


def test_capture_save_overwrite_drops_stale_optional_files(tmp_path):
    rng = np.random.default_rng(6)
    save_capture(make_capture(rng), tmp_path / "p")
    minimal = make_capture(rng, full=False)
    save_capture(minimal, tmp_path / "p", overwrite=True)
    assert not (tmp_path / "p" / BODY_INDEX_FILE).exists()
    assert load_capture(tmp_path / "p") == minimal


def test_capture_save_into_empty_folder_but_never_over_a_foreign_one(tmp_path):
    rng = np.random.default_rng(7)
    (tmp_path / "empty").mkdir()
    save_capture(make_capture(rng), tmp_path / "empty")
    assert (tmp_path / "empty" / JSON_FILE).is_file()
    foreign = tmp_path / "photos"
    foreign.mkdir()
    (foreign / "holiday.jpg").write_bytes(b"x")
    with pytest.raises(HumanModelError, match="not a capture folder"):
        save_capture(make_capture(rng), foreign, overwrite=True)
    assert os.listdir(foreign) == ["holiday.jpg"]


def test_capture_save_invalid_writes_nothing(tmp_path):
    rng = np.random.default_rng(8)
    capture = make_capture(rng)
    empty = Capture(color=capture.color, depth=capture.depth, body_index=np.zeros_like(capture.body_index))
    with pytest.raises(HumanModelError, match="empty"):
        save_capture(empty, tmp_path / "bad")
    assert list(tmp_path.iterdir()) == []


def test_capture_save_failure_midway_leaves_nothing(tmp_path, monkeypatch):
    from humanmodel_addon.core import capture as capture_module
    rng = np.random.default_rng(9)
    calls = []

    def failing_save(*args, **kwargs):
        calls.append(1)
        raise OSError("disk full")

    monkeypatch.setattr(capture_module.np, "save", failing_save)
    with pytest.raises(HumanModelError, match="disk full"):
        save_capture(make_capture(rng), tmp_path / "p")
    assert calls and list(tmp_path.iterdir()) == []


def test_capture_save_needs_existing_parent(tmp_path):
    rng = np.random.default_rng(10)
    with pytest.raises(HumanModelError, match="parent folder"):
        save_capture(make_capture(rng), tmp_path / "missing" / "p")
    assert list(tmp_path.iterdir()) == []


def test_capture_equality_sees_differences():
    rng = np.random.default_rng(11)
    a = make_capture(np.random.default_rng(12))
    b = make_capture(np.random.default_rng(12))
    assert a == b
    b.depth[3, 3] ^= 1
    assert a != b
    assert a != make_capture(rng)


def test_capture_validate_returns_warnings_for_untracked_joints():
    capture = make_capture(np.random.default_rng(13))
    warnings = validate_capture(capture)
    assert any("HandLeft" in w and "HandRight" in w for w in warnings)
