"""Every bad capture, in memory or on disk, is answered by a clear HumanModelError; nothing is written."""
import dataclasses
import json

import cv2
import numpy as np
import pytest

from humanmodel_addon.core.capture import (BODY_INDEX_FILE, BORDER_CUT_PIXELS, COLOR_FILE, DEPTH_FILE,
                                           DEPTH_TO_COLOR_FILE, JSON_FILE, MAX_IMAGE_SIDE, NOT_TRACKED, TRACKED,
                                           Calibration, Capture, Face, Intrinsics, Joints, check_not_cut_by_border,
                                           load_capture, save_capture, validate_capture)
from humanmodel_addon.core.errors import HumanModelError


def good_capture(rng, W=40, H=30):
    color = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    depth = rng.integers(800, 4000, (H, W), dtype=np.uint16)
    body = np.zeros((H, W), bool)
    body[5:25, 12:28] = True
    positions = np.column_stack([rng.normal(0, 0.3, 20), rng.normal(0, 0.5, 20), np.full(20, 2.0)])
    return Capture(color=color, depth=depth, body_index=body,
                   joints=Joints(positions, np.full(20, TRACKED, np.int8)),
                   calibration=Calibration.registered(Intrinsics(fx=35, fy=35, cx=W / 2, cy=H / 2, width=W, height=H)),
                   timestamps={"color": 3.0}, device="kinect-v1")


@pytest.fixture
def saved(tmp_path):
    folder = tmp_path / "cap"
    save_capture(good_capture(np.random.default_rng(0)), folder)
    return folder


# ---------------------------------------------------------------- in memory: structure


@pytest.mark.parametrize("change, message", [
    (dict(color=np.zeros((30, 40, 3), np.float32)), "color: expected dtype uint8"),
    (dict(color=np.zeros((30, 40), np.uint8)), r"color: expected shape \(H, W, 3\)"),
    (dict(depth=np.zeros((30, 40), np.int32)), "depth: expected dtype uint16"),
    (dict(depth=np.ones((30, 41), np.uint16), calibration=None, body_index=None), "color/depth size mismatch"),
    (dict(depth=np.ones((31, 40), np.uint16), body_index=None), "depth/calibration size mismatch"),
    (dict(body_index=np.ones((30, 40), np.uint8)), "body_index: expected dtype bool"),
    (dict(body_index=np.ones((29, 40), bool)), "body_index: expected the depth image's shape"),
    (dict(depth_to_color=np.zeros((30, 40, 2), np.float64)), "depth_to_color: expected"),
    (dict(color=np.zeros((MAX_IMAGE_SIDE + 1, 8, 3), np.uint8), calibration=None, depth=np.ones((8, 8), np.uint16),
          body_index=None, depth_to_color=np.zeros((8, 8, 2), np.float32)), "exceeds the limit"),
    (dict(timestamps={"color": float("nan")}), "timestamps"),
    (dict(joints="HipCenter"), "joints: expected a Joints"),
])
def test_capture_structure_errors(change, message):
    base = good_capture(np.random.default_rng(1))
    with pytest.raises(HumanModelError, match=message):
        dataclasses.replace(base, **change)


def test_capture_part_errors():
    with pytest.raises(HumanModelError, match="positions of shape"):
        Joints(np.zeros((25, 3)), np.zeros(25, np.int8))
    with pytest.raises(HumanModelError, match="states must be"):
        Joints(np.zeros((20, 3)), np.full(20, 3))
    with pytest.raises(HumanModelError, match="orthonormal"):
        Calibration.registered(Intrinsics(1, 1, 0, 0, 8, 8)).__class__(
            color=Intrinsics(1, 1, 0, 0, 8, 8), depth=Intrinsics(1, 1, 0, 0, 8, 8),
            rotation=np.diag([1.0, 1.0, 1.1]), translation=np.zeros(3))
    with pytest.raises(HumanModelError, match="fx must be"):
        Intrinsics(fx=-1, fy=1, cx=0, cy=0, width=8, height=8)
    with pytest.raises(HumanModelError, match="distortion"):
        Intrinsics(fx=1, fy=1, cx=0, cy=0, width=8, height=8, distortion=(0, 0, 0))
    with pytest.raises(HumanModelError, match="scale"):
        Face(position=np.zeros(3), scale=0.0, rotation=np.zeros(3))
    with pytest.raises(HumanModelError, match="face: position"):
        Face(position=np.array([0, np.nan, 1]), scale=1.0, rotation=np.zeros(3))


# ---------------------------------------------------------------- in memory: content


def _with_mask(base, mask):
    return dataclasses.replace(base, body_index=mask)


def test_capture_empty_mask_is_an_error():
    base = good_capture(np.random.default_rng(2))
    with pytest.raises(HumanModelError, match="body mask is empty"):
        validate_capture(_with_mask(base, np.zeros_like(base.body_index)))


@pytest.mark.parametrize("edge, where", [((slice(0, 10), slice(15, 25)), "top"),
                                          ((slice(20, 30), slice(15, 25)), "bottom"),
                                          ((slice(10, 20), slice(0, 5)), "left"),
                                          ((slice(10, 20), slice(35, 40)), "right")])
def test_capture_person_cut_by_border_is_an_error(edge, where):
    base = good_capture(np.random.default_rng(3))
    mask = np.zeros_like(base.body_index)
    mask[edge] = True
    with pytest.raises(HumanModelError, match=f"the person touches the {where} border of the depth image: part of "
                                              "them is out of the sensor's view; expected the whole person in view"):
        validate_capture(_with_mask(base, mask))


def test_capture_a_few_border_pixels_are_tolerated():
    # the one border rule (capture.border_cut_message, also the run's first check): BORDER_CUT_PIXELS person
    # pixels with depth on one edge cut the person; fewer on each edge are noise
    base = good_capture(np.random.default_rng(4))
    mask = base.body_index.copy()
    mask[0, 1:BORDER_CUT_PIXELS] = True
    mask[-1, 3:2 + BORDER_CUT_PIXELS] = True
    mask[10:9 + BORDER_CUT_PIXELS, 0] = True
    validate_capture(_with_mask(base, mask))
    depthless = base.depth.copy()
    depthless[0, :] = 0
    mask[0, :] = True  # the whole top row, but without depth: not the person the sensor saw
    validate_capture(dataclasses.replace(_with_mask(base, mask), depth=depthless))
    mask[0, :] = False
    mask[0, 20:20 + BORDER_CUT_PIXELS] = True
    with pytest.raises(HumanModelError, match="the person touches the top border of the depth image") as err:
        validate_capture(_with_mask(base, mask))
    assert "bottom" not in str(err.value) and "left" not in str(err.value)
    with pytest.raises(HumanModelError, match="the person touches the top border of the depth image"):
        check_not_cut_by_border(_with_mask(base, mask))  # the run's check: the same rule and message


def test_capture_nan_joint_is_an_error():
    base = good_capture(np.random.default_rng(5))
    positions = base.joints.positions.copy()
    positions[3, 1] = np.nan
    bad = dataclasses.replace(base, joints=Joints(positions, base.joints.states))
    with pytest.raises(HumanModelError, match="NaN.*Head"):
        validate_capture(bad)
    # the same NaN on a joint that is not tracked is only a warning
    states = base.joints.states.copy()
    states[3] = NOT_TRACKED
    warnings = validate_capture(dataclasses.replace(base, joints=Joints(positions, states)))
    assert any("not tracked: Head" in w for w in warnings)


def test_capture_joint_behind_camera_is_an_error():
    base = good_capture(np.random.default_rng(6))
    positions = base.joints.positions.copy()
    positions[0, 2] = -1.0
    with pytest.raises(HumanModelError, match="behind the camera.*HipCenter"):
        validate_capture(dataclasses.replace(base, joints=Joints(positions, base.joints.states)))


def test_capture_absent_joints_error_only_when_required():
    base = dataclasses.replace(good_capture(np.random.default_rng(7)), joints=None)
    with pytest.raises(HumanModelError, match="needs a tracked skeleton"):
        validate_capture(base)
    assert any("skeleton" in w for w in validate_capture(base, require=("body_index",)))
    untracked = dataclasses.replace(base, joints=Joints(np.zeros((20, 3)), np.zeros(20, np.int8)))
    with pytest.raises(HumanModelError, match="no joint is tracked"):
        validate_capture(untracked)


def test_capture_all_zero_depth_is_an_error():
    base = good_capture(np.random.default_rng(8))
    with pytest.raises(HumanModelError, match="no pixel has depth"):
        validate_capture(dataclasses.replace(base, depth=np.zeros_like(base.depth)))


def test_capture_require_names_piece_stage_and_origin():
    base = good_capture(np.random.default_rng(9))
    tum = Capture(color=base.color, depth=base.depth, source="TUM RGB-D")
    with pytest.raises(HumanModelError, match=r"the silhouette stage needs a body mask; this capture "
                                              r"\(imported from TUM RGB-D\) has none"):
        tum.require("body_index")
    with pytest.raises(HumanModelError, match="the rig stage needs a tracked skeleton"):
        tum.require("joints", stage="the rig stage")
    with pytest.raises(HumanModelError, match="calibration or a depth_to_color map"):
        tum.require("calibration")
    base.require("body_index", "joints", "calibration")
    with pytest.raises(ValueError):
        base.require("hair")


@pytest.mark.parametrize("bad", [
    lambda c: _with_mask(c, np.zeros_like(c.body_index)),
    lambda c: dataclasses.replace(c, depth=np.zeros_like(c.depth)),
    lambda c: _with_mask(c, np.ones_like(c.body_index)),
])
def test_capture_save_of_invalid_content_writes_nothing(tmp_path, bad):
    capture = bad(good_capture(np.random.default_rng(10)))
    with pytest.raises(HumanModelError):
        save_capture(capture, tmp_path / "out")
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- on disk


def _edit_json(folder, edit):
    path = folder / JSON_FILE
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))


def test_capture_load_roundtrip_fixture_is_valid(saved):
    assert load_capture(saved).device == "kinect-v1"


def test_capture_load_missing_folder_and_json(tmp_path, saved):
    with pytest.raises(HumanModelError, match="not a folder"):
        load_capture(tmp_path / "nope")
    (saved / JSON_FILE).unlink()
    with pytest.raises(HumanModelError, match=f"{JSON_FILE}: missing"):
        load_capture(saved)


def test_capture_load_corrupt_json(saved):
    (saved / JSON_FILE).write_text('{"format": "humanmodel-capture", ')
    with pytest.raises(HumanModelError, match="corrupt JSON at line 1"):
        load_capture(saved)


def test_capture_load_json_nan_literal_refused(saved):
    text = (saved / JSON_FILE).read_text().replace('"color": 3.0', '"color": NaN')
    (saved / JSON_FILE).write_text(text)
    with pytest.raises(HumanModelError, match="NaN is not valid JSON"):
        load_capture(saved)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.pop("device"), "missing key 'device'"),
    (lambda d: d.update(extra=1), "unexpected key 'extra'"),
    (lambda d: d.update(format="something-else"), "format: expected 'humanmodel-capture'"),
    (lambda d: d["joints"].pop("Head"), "joints: missing key 'Head'"),
    (lambda d: d["joints"].update(Tail={"position": [0, 0, 1], "state": "tracked"}), "unexpected key 'Tail'"),
    (lambda d: d["joints"]["Head"].update(state="lost"), "joints.Head.state: expected one of"),
    (lambda d: d["joints"]["Head"].update(position=[0, 1]), r"joints.Head.position: expected 3 items"),
    (lambda d: d["joints"]["Head"].update(position=["0", 1, 2]), r"position\[0\]: expected number"),
    (lambda d: d["joints"]["Head"].update(position=None), "Head are tracked or inferred but have no position"),
    (lambda d: d["calibration"]["color"].update(fx=0), "calibration.color.fx: expected more than 0"),
    (lambda d: d["calibration"]["rotation"].pop(), "calibration.rotation: expected 3 items"),
    (lambda d: d.update(color_size=[40.5, 30]), r"color_size\[0\]: expected integer"),
    (lambda d: d.update(color_size=[MAX_IMAGE_SIDE + 1, 30]), "expected at most"),
    (lambda d: d.update(has_body_index="yes"), "has_body_index: expected boolean"),
    (lambda d: d["timestamps"].update(color="now"), "timestamps.color: expected number"),
    (lambda d: d.update(schema_version=99), "newer than this HumanModel"),
])
def test_capture_load_schema_errors(saved, edit, message):
    _edit_json(saved, edit)
    with pytest.raises(HumanModelError, match=message):
        load_capture(saved)


def test_capture_load_missing_and_corrupt_images(saved, capfd):
    color = (saved / COLOR_FILE).read_bytes()
    (saved / COLOR_FILE).unlink()
    with pytest.raises(HumanModelError, match=f"{COLOR_FILE}: missing; expected a 8-bit RGB PNG"):
        load_capture(saved)
    (saved / COLOR_FILE).write_bytes(b"GIF89a" + color[6:])
    with pytest.raises(HumanModelError, match=f"{COLOR_FILE}: not a PNG file"):
        load_capture(saved)
    (saved / COLOR_FILE).write_bytes(color[:60])
    with pytest.raises(HumanModelError, match=f"{COLOR_FILE}: corrupt PNG"):
        load_capture(saved)
    (saved / COLOR_FILE).write_bytes(color[:len(color) // 2])  # a copy cut short: said without libpng's own line
    with pytest.raises(HumanModelError, match=f"{COLOR_FILE}: corrupt PNG \\(cut short"):
        load_capture(saved)
    assert "libpng" not in capfd.readouterr().err
    flipped = bytearray(color)
    flipped[len(flipped) // 2] ^= 0xFF  # a damaged byte inside the image data (CRC error)
    (saved / COLOR_FILE).write_bytes(bytes(flipped))
    with pytest.raises(HumanModelError, match=f"{COLOR_FILE}: corrupt PNG"):
        load_capture(saved)


def test_capture_load_wrong_bit_depth_and_channels(saved):
    depth = cv2.imread(str(saved / DEPTH_FILE), cv2.IMREAD_ANYDEPTH)
    cv2.imwrite(str(saved / DEPTH_FILE), (depth // 256).astype(np.uint8))
    with pytest.raises(HumanModelError, match=f"{DEPTH_FILE}: is 8-bit grayscale; expected 16-bit grayscale"):
        load_capture(saved)
    cv2.imwrite(str(saved / DEPTH_FILE), depth)
    color = cv2.imread(str(saved / COLOR_FILE))
    cv2.imwrite(str(saved / COLOR_FILE), cv2.cvtColor(color, cv2.COLOR_BGR2BGRA))
    with pytest.raises(HumanModelError, match=f"{COLOR_FILE}: is 8-bit RGBA; expected 8-bit RGB"):
        load_capture(saved)


def test_capture_load_size_mismatch_with_json(saved):
    depth = cv2.imread(str(saved / DEPTH_FILE), cv2.IMREAD_ANYDEPTH)
    cv2.imwrite(str(saved / DEPTH_FILE), depth[:, :-1].copy())
    with pytest.raises(HumanModelError, match=f"{DEPTH_FILE}: is 39x30 pixels; {JSON_FILE} says 40x30"):
        load_capture(saved)


def test_capture_load_color_depth_size_mismatch(saved):
    # consistent files and JSON, but color and depth differ with a calibration that says otherwise
    color = cv2.imread(str(saved / COLOR_FILE))
    cv2.imwrite(str(saved / COLOR_FILE), cv2.resize(color, (48, 36)))
    _edit_json(saved, lambda d: d.update(color_size=[48, 36]))
    with pytest.raises(HumanModelError, match="color/calibration size mismatch"):
        load_capture(saved)


def test_capture_load_image_too_large_refused_before_decoding(saved):
    big = np.zeros((8, MAX_IMAGE_SIDE + 8), np.uint16)
    cv2.imwrite(str(saved / DEPTH_FILE), big)
    with pytest.raises(HumanModelError, match="exceeds the limit"):
        load_capture(saved)


def test_capture_load_body_index_values(saved):
    player = np.zeros((30, 40), np.uint8)
    player[5:25, 12:28] = 2
    cv2.imwrite(str(saved / BODY_INDEX_FILE), player)
    with pytest.raises(HumanModelError, match="expected only 0.*255.*Kinect player index"):
        load_capture(saved)
    (saved / BODY_INDEX_FILE).unlink()
    with pytest.raises(HumanModelError, match=f"{BODY_INDEX_FILE}: missing"):
        load_capture(saved)


def test_capture_load_stray_body_index_refused(saved):
    _edit_json(saved, lambda d: d.update(has_body_index=False))
    with pytest.raises(HumanModelError, match="says has_body_index is false"):
        load_capture(saved)


def test_capture_load_empty_mask_on_disk_refused(saved):
    cv2.imwrite(str(saved / BODY_INDEX_FILE), np.zeros((30, 40), np.uint8))
    with pytest.raises(HumanModelError, match="body mask is empty"):
        load_capture(saved)


def test_capture_load_depth_to_color_checks(saved):
    _edit_json(saved, lambda d: d.update(has_depth_to_color=True))
    with pytest.raises(HumanModelError, match=f"{DEPTH_TO_COLOR_FILE}: missing"):
        load_capture(saved)
    np.save(saved / DEPTH_TO_COLOR_FILE, np.zeros((30, 40, 2), np.float64))
    with pytest.raises(HumanModelError, match=r"expected \(30, 40, 2\) float32"):
        load_capture(saved)
    np.save(saved / DEPTH_TO_COLOR_FILE, np.array([{"evil": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(HumanModelError, match="corrupt .npy"):
        load_capture(saved)
    (saved / DEPTH_TO_COLOR_FILE).write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(HumanModelError, match="corrupt .npy"):
        load_capture(saved)
    np.save(saved / DEPTH_TO_COLOR_FILE, np.zeros((30, 40, 2), np.float32))
    assert load_capture(saved).depth_to_color.shape == (30, 40, 2)
