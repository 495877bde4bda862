"""libfreenect fakenect import on small recordings written by the test."""
import numpy as np
import pytest

from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.importers import (DISPARITY_NO_DATA, KINECT_V1_BURRUS, disparity_to_mm, import_fakenect,
                                             read_fakenect_index)


def write_pgm(path, depth):
    h, w = depth.shape
    path.write_bytes(f"P5 {w} {h} 65535\n".encode() + depth.astype("<u2").tobytes())  # little-endian, as fakenect


def write_ppm(path, rgb):
    h, w, _ = rgb.shape
    path.write_bytes(f"P6 {w} {h} 255\n".encode() + rgb.astype(np.uint8).tobytes())


def write_fakenect(folder, rng, *, depth_times, color_times, size=(16, 12), accel=True):
    folder.mkdir(parents=True, exist_ok=True)
    W, H = size
    frames, index = {}, []
    events = [("d", t) for t in depth_times] + [("r", t) for t in color_times]
    if accel:
        events += [("a", t + 0.001) for t in depth_times]
    for n, (kind, t) in enumerate(sorted(events, key=lambda e: e[1])):
        name = f"{kind}-{t:.6f}-{1000 + n}.{ {'d': 'pgm', 'r': 'ppm', 'a': 'dump'}[kind] }"
        if kind == "d":
            raw = rng.integers(400, 1000, (H, W)).astype(np.uint16)
            raw[0, 0] = DISPARITY_NO_DATA
            write_pgm(folder / name, raw)
        elif kind == "r":
            raw = rng.integers(0, 256, (H, W, 3)).astype(np.uint8)
            write_ppm(folder / name, raw)
        else:
            raw = bytes(10)
            (folder / name).write_bytes(raw)
        frames[(kind, t)] = raw
        index.append(name)
    (folder / "INDEX.txt").write_text("\n".join(index) + "\n")
    return frames


def test_importers_fakenect_disparity_conversion():
    d = np.array([[0, 759, 2047, 1060, 1084, 1200]], np.uint16)
    mm = disparity_to_mm(d)
    z = 1.0 / (-0.0030711016 * d[0, :2] + 3.3309495161)
    assert mm.dtype == np.uint16
    assert mm[0, :2].tolist() == np.rint(z * 1000).astype(int).tolist()
    assert mm[0, 0] == 300 and abs(int(mm[0, 1]) - 1000) <= 1
    assert mm[0, 2:].tolist() == [0, 0, 0, 0]  # no data, beyond 10 m, at and past the pole


def test_importers_fakenect_last_depth_frame_with_nearest_color(tmp_path):
    rng = np.random.default_rng(0)
    folder = tmp_path / "rec"
    frames = write_fakenect(folder, rng, depth_times=[100.0, 100.2], color_times=[99.99, 100.17, 100.5])
    capture, warnings = import_fakenect(folder, calibration=None)
    assert capture.timestamps == {"depth": 100.2, "color": 100.17}
    assert np.array_equal(capture.color, frames[("r", 100.17)])
    assert np.array_equal(capture.depth, disparity_to_mm(frames[("d", 100.2)]))
    assert capture.depth[0, 0] == 0
    assert capture.source == "fakenect" and capture.device == "kinect-v1"
    assert any("body mask" in w for w in warnings) and any("skeleton" in w for w in warnings)
    first, warnings = import_fakenect(folder, frame=0, calibration=None)
    assert first.timestamps == {"depth": 100.0, "color": 99.99}
    assert not any("nearest color frame" in w for w in warnings)
    with pytest.raises(HumanModelError, match="frame 2 is out of range"):
        import_fakenect(folder, frame=2, calibration=None)


def test_importers_fakenect_depth_is_little_endian(tmp_path):
    rng = np.random.default_rng(1)
    folder = tmp_path / "rec"
    write_fakenect(folder, rng, depth_times=[1.0], color_times=[1.0], accel=False)
    name = next(n for n in (folder / "INDEX.txt").read_text().split() if n.startswith("d-"))
    raw = np.full((12, 16), 0x02F0, np.uint16)  # 752: bytes f0 02 little-endian; big-endian would read 61442
    write_pgm(folder / name, raw)
    capture, _ = import_fakenect(folder, calibration=None)
    assert (capture.depth == disparity_to_mm(raw)).all() and capture.depth[0, 0] > 0


def test_importers_fakenect_full_size_uses_burrus_calibration(tmp_path):
    folder = tmp_path / "rec"
    write_fakenect(folder, np.random.default_rng(2), depth_times=[5.0], color_times=[5.3], size=(640, 480))
    capture, warnings = import_fakenect(folder)
    assert capture.calibration == KINECT_V1_BURRUS
    assert capture.calibration.depth.fx == pytest.approx(594.21434211923247)
    assert any("0.300 s from the depth frame" in w for w in warnings)


def test_importers_fakenect_millimetre_recordings(tmp_path):
    folder = tmp_path / "rec"
    write_fakenect(folder, np.random.default_rng(3), depth_times=[1.0], color_times=[1.0])
    name = next(n for n in (folder / "INDEX.txt").read_text().split() if n.startswith("d-"))
    mm = np.full((12, 16), 2500, np.uint16)
    write_pgm(folder / name, mm)
    with pytest.raises(HumanModelError, match="values up to 2500.*depth_format='mm'"):
        import_fakenect(folder, calibration=None)
    capture, _ = import_fakenect(folder, calibration=None, depth_format="mm")
    assert (capture.depth == 2500).all()


def test_importers_fakenect_index_parsing(tmp_path):
    folder = tmp_path / "rec"
    write_fakenect(folder, np.random.default_rng(4), depth_times=[1.5], color_times=[1.25])
    entries = read_fakenect_index(folder)
    assert [e[0] for e in entries] == ["r", "d", "a"]
    assert entries[1][1] == 1.5 and isinstance(entries[1][2], int)
    text = (folder / "INDEX.txt").read_text()
    (folder / "INDEX.txt").write_text(text + "d-1.7-99.ppm\n")
    with pytest.raises(HumanModelError, match=r"line 4 is 'd-1.7-99.ppm'; expected 'd-<curtime>-<timestamp>.pgm'"):
        import_fakenect(folder, calibration=None)
    (folder / "INDEX.txt").write_text("\n")
    with pytest.raises(HumanModelError, match="lists no frames"):
        import_fakenect(folder, calibration=None)
    (folder / "INDEX.txt").unlink()
    with pytest.raises(HumanModelError, match="INDEX.txt: missing"):
        import_fakenect(folder, calibration=None)


def test_importers_fakenect_bad_files(tmp_path):
    rng = np.random.default_rng(5)
    folder = tmp_path / "rec"
    write_fakenect(folder, rng, depth_times=[1.0], color_times=[1.0])
    names = (folder / "INDEX.txt").read_text().split()
    depth_name = next(n for n in names if n.startswith("d-"))
    color_name = next(n for n in names if n.startswith("r-"))
    good_depth = (folder / depth_name).read_bytes()
    (folder / depth_name).write_bytes(good_depth[:-7])
    with pytest.raises(HumanModelError, match="bytes of pixel data; expected 384.*truncated"):
        import_fakenect(folder, calibration=None)
    (folder / depth_name).write_bytes(b"P2 16 12 65535\n" + good_depth[15:])
    with pytest.raises(HumanModelError, match="corrupt header; expected 'P5"):
        import_fakenect(folder, calibration=None)
    (folder / depth_name).write_bytes(b"P5 99999 12 65535\n")
    with pytest.raises(HumanModelError, match="99999x12 pixels"):
        import_fakenect(folder, calibration=None)
    (folder / depth_name).write_bytes(good_depth)
    (folder / color_name).unlink()
    with pytest.raises(HumanModelError, match="missing; expected the fakenect color"):
        import_fakenect(folder, calibration=None)
    (folder / "INDEX.txt").write_text(depth_name + "\n")
    with pytest.raises(HumanModelError, match=r"lists no color frame \(r-\*.ppm\)"):
        import_fakenect(folder, calibration=None)


def test_importers_fakenect_size_mismatch_without_calibration(tmp_path):
    folder = tmp_path / "rec"
    write_fakenect(folder, np.random.default_rng(6), depth_times=[1.0], color_times=[1.0])
    with pytest.raises(HumanModelError, match="size mismatch"):
        import_fakenect(folder)  # 16x12 images against the 640x480 Burrus calibration


def test_importers_fakenect_capture_saves_and_loads(tmp_path):
    from humanmodel_addon.core.capture import load_capture, save_capture
    folder = tmp_path / "rec"
    write_fakenect(folder, np.random.default_rng(7), depth_times=[2.0], color_times=[2.01], size=(640, 480))
    capture, _ = import_fakenect(folder)
    save_capture(capture, tmp_path / "saved")
    loaded = load_capture(tmp_path / "saved")
    assert loaded == capture and loaded.calibration == KINECT_V1_BURRUS and loaded.source == "fakenect"


def test_importers_fakenect_absurd_file_names_name_the_index(tmp_path):
    folder = tmp_path / "rec"
    folder.mkdir()
    for line in ("d-" + "9" * 400 + "-1.pgm", "d-1.0-" + "9" * 5000 + ".pgm"):
        (folder / "INDEX.txt").write_text(line + "\nr-1.0-1.ppm\n")
        with pytest.raises(HumanModelError, match=r"INDEX\.txt: line 1 names 'd-.*expected a capture time"):
            import_fakenect(folder)
    # a name the file system cannot hold (over 255 bytes), within the index's limits, is a domain error too
    from humanmodel_addon.core.importers import _read_bytes
    with pytest.raises(HumanModelError, match="longer than the file system allows|missing"):
        _read_bytes(folder / ("x" * 300), "fakenect depth")
