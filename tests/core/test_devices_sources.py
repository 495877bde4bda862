"""Frame sources without their libraries: clean imports, discovery, clear messages; replay and recorder."""
import importlib.util
import pathlib
import subprocess
import sys
import types

import numpy as np
import pytest

from humanmodel_addon.core.capture import TRACKED, Capture, Joints, load_capture, save_capture
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.skeleton import JOINT_NAMES
from humanmodel_addon.devices import SOURCES, DeviceUnavailable, discover, open_source
from humanmodel_addon.devices.azure import AzureKinect
from humanmodel_addon.devices.kinect_v1 import KinectV1
from humanmodel_addon.devices.kinect_v2 import KinectV2
from humanmodel_addon.devices.recorder import CaptureRecorder
from humanmodel_addon.devices.replay import ReplayDevice
from humanmodel_addon.devices.simulated import SimulatedScript

OPTIONAL = ("freenect", "pylibfreenect2", "pyk4a")


def _capture(value=10):
    color = np.full((16, 20, 3), value, np.uint8)
    depth = np.full((16, 20), 2000 + value, np.uint16)
    body = np.zeros((16, 20), bool)
    body[4:12, 6:14] = True
    joints = Joints(positions=np.tile([0.0, 0.0, 2.0], (len(JOINT_NAMES), 1)),
                    states=np.full(len(JOINT_NAMES), TRACKED, np.int8))
    return Capture(color=color, depth=depth, body_index=body, joints=joints, timestamps={"color": 1.5},
                   device="test")


def test_devices_package_imports_without_device_libraries():
    # a fresh interpreter where the optional libraries cannot be imported even if installed
    code = (
        "import sys, importlib.abc\n"
        "class Block(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        f"        if name.split('.')[0] in {OPTIONAL!r}: raise ImportError('blocked ' + name)\n"
        "sys.meta_path.insert(0, Block())\n"
        "import humanmodel_addon.devices as d\n"
        "import humanmodel_addon.devices.kinect_v1, humanmodel_addon.devices.kinect_v2\n"
        "import humanmodel_addon.devices.azure, humanmodel_addon.devices.kinect_v1_usb\n"
        "import humanmodel_addon.devices.simulated, humanmodel_addon.devices.replay, humanmodel_addon.devices.recorder\n"
        f"assert not any(m.split('.')[0] in {OPTIONAL + ('usb', 'bpy')!r} for m in sys.modules), 'imported early'\n"
        "infos = d.discover()\n"
        "print(','.join(i.key + ('+' if i.available else '-') for i in infos))\n"
    )
    root = pathlib.Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    line = out.stdout.strip().splitlines()[-1]
    assert line.startswith("kinect_v1-,kinect_v1_motor-,kinect_v2-,azure-,simulated+,replay+"), line


def test_devices_discover_says_why_and_how():
    infos = {i.key: i for i in discover()}
    assert list(infos) == list(SOURCES)
    if "freenect" not in sys.modules:
        try:
            import freenect  # noqa: F401
        except ImportError:
            assert not infos["kinect_v1"].available
            assert "`freenect` is not installed" in infos["kinect_v1"].reason
            assert "sudo apt install libfreenect-dev" in infos["kinect_v1"].reason
            assert "pip install freenect" in infos["kinect_v1"].install
    motor = infos["kinect_v1_motor"]
    assert not motor.available and "no Kinect motor found (VID 045E, PID 02B0)" in motor.reason
    for key, lib in (("kinect_v2", "pylibfreenect2"), ("azure", "pyk4a")):
        assert not infos[key].available and f"`{lib}` is not installed" in infos[key].reason
        assert f"pip install {lib}" in infos[key].install
    assert infos["simulated"].available and infos["replay"].available


def test_devices_discover_finds_a_motor_on_a_fake_bus():
    spec = importlib.util.spec_from_file_location("devices_fake_usb",
                                                  pathlib.Path(__file__).with_name("test_devices_kinect_usb.py"))
    fake = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fake)
    infos = {i.key: i for i in discover(usb_backend=fake.FakeBackend(products=(0x02AE, 0x02B0)))}
    assert infos["kinect_v1_motor"].available
    denied = {i.key: i for i in discover(usb_backend=fake.FakeBackend(deny=True))}["kinect_v1_motor"]
    assert not denied.available and denied.reason.startswith("access to the Kinect motor")


def test_devices_missing_libraries_raise_device_unavailable():
    for cls, lib in ((KinectV1, "freenect"), (KinectV2, "pylibfreenect2"), (AzureKinect, "pyk4a")):
        try:
            __import__(lib)
            continue  # installed here: nothing to check
        except ImportError:
            pass
        with pytest.raises(DeviceUnavailable, match=f"`{lib}`") as info:
            cls().open()
        assert info.value.missing == "library" and info.value.install
    with pytest.raises(DeviceUnavailable, match="unknown frame source"):
        open_source("webcam")


def _fake_freenect(present=True):
    calls = []

    def sync_get_depth(index=0, format=0):
        calls.append(("depth", index, format))
        if not present:
            return None
        return np.full((480, 640), 1500 if format != 0 else 600, np.uint16), 123

    def sync_get_video(index=0, format=0):
        calls.append(("video", index, format))
        return (np.full((480, 640, 3), 7, np.uint8), 124) if present else None

    mod = types.SimpleNamespace(DEPTH_11BIT=0, DEPTH_REGISTERED=4, DEPTH_MM=5, VIDEO_RGB=0,
                                sync_get_depth=sync_get_depth, sync_get_video=sync_get_video,
                                sync_stop=lambda: calls.append(("stop",)))
    return mod, calls


def test_devices_kinect_v1_with_a_fake_freenect():
    mod, calls = _fake_freenect(present=False)
    with pytest.raises(DeviceUnavailable, match="no Kinect v1 found by libfreenect"):
        KinectV1(module=mod).open()
    assert calls[-1] == ("stop",)
    mod, calls = _fake_freenect()
    ticks = iter(range(100))
    with KinectV1(module=mod, clock=lambda: float(next(ticks))) as dev:
        assert dev.capabilities.registered_depth and not dev.capabilities.skeleton
        frame = dev.read()
        assert frame.color.shape == (480, 640, 3) and frame.depth.dtype == np.uint16
        assert int(frame.depth[0, 0]) == 1500 and frame.joints is None
        assert frame.timestamps["depth"] < frame.timestamps["color"]
        assert dev.calibration.color == dev.calibration.depth  # registered
    assert calls[0] == ("depth", 0, 4) and calls[-1] == ("stop",)
    # an 11-bit-only wrapper: disparity converted to millimetres
    mod, _ = _fake_freenect()
    with KinectV1(module=mod, registered=False) as dev:
        # one Kinect v1 calibration for the live device and fakenect imports (Burrus's, with distortion)
        from humanmodel_addon.core.importers import KINECT_V1_BURRUS
        assert dev.calibration == KINECT_V1_BURRUS
    raw_only = types.SimpleNamespace(**{k: v for k, v in vars(mod).items() if k not in ("DEPTH_MM",)})
    raw_only.sync_get_depth = lambda index=0, format=0: (np.full((480, 640), 600, np.uint16), 1) \
        if format == 0 else (_ for _ in ()).throw(ValueError("unsupported"))
    with KinectV1(module=raw_only, registered=False) as dev:
        d = dev.read().depth
        assert 500 < int(d[0, 0]) < 800  # 600 disparity is about 0.65 m


def test_devices_azure_with_a_fake_pyk4a():
    class FakeCapture:
        color = np.zeros((720, 1280, 4), np.uint8)
        transformed_depth = np.full((720, 1280), 1800, np.uint16)

    class FakeK4A:
        def __init__(self, config):
            self.config = config
            self.calibration = types.SimpleNamespace(
                get_camera_matrix=lambda kind: np.array([[600.0, 0, 640], [0, 600, 360], [0, 0, 1]]))

        def start(self):
            pass

        def stop(self):
            pass

        def get_capture(self):
            c = FakeCapture()
            c.color = c.color.copy()
            c.color[..., 2] = 200  # BGRA red
            return c

    enum = types.SimpleNamespace
    mod = types.SimpleNamespace(connected_device_count=lambda: 1, Config=lambda **kw: kw, PyK4A=FakeK4A,
                                ColorResolution=enum(RES_720P=1), DepthMode=enum(NFOV_UNBINNED=2),
                                CalibrationType=enum(COLOR=1))
    with AzureKinect(module=mod) as dev:
        frame = dev.read()
    assert frame.color[0, 0].tolist() == [200, 0, 0] and frame.depth[0, 0] == 1800
    assert dev.calibration.color.fx == 600.0
    mod.connected_device_count = lambda: 0
    with pytest.raises(DeviceUnavailable, match="no Azure Kinect"):
        AzureKinect(module=mod).open()


def test_devices_replay_and_recorder_round_trip(tmp_path):
    rec = CaptureRecorder(tmp_path / "session")
    first, _ = rec.save(_capture(10))
    second, _ = rec.save(_capture(20))
    assert first != second and first.parent == second.parent and first.name.startswith("capture-")
    assert load_capture(first) == _capture(10)
    with ReplayDevice(tmp_path / "session", fps=10) as dev:
        frames = list(dev.frames())
        assert len(dev) == 2 and dev.capabilities.skeleton and dev.capabilities.body_index
    assert [int(f.color[0, 0, 0]) for f in frames] == [10, 20]
    assert frames[1].timestamps["color"] == pytest.approx(0.1) and frames[0].timestamps["recorded_color"] == 1.5
    one = tmp_path / "one"
    save_capture(_capture(30), one)
    with ReplayDevice(one, loop=True) as dev:
        assert [int(dev.read().depth[0, 0]) for _ in range(3)] == [2030] * 3
    with pytest.raises(DeviceUnavailable, match="not a folder"):
        ReplayDevice(tmp_path / "missing").open()
    (tmp_path / "junk").mkdir()
    with pytest.raises(DeviceUnavailable, match="holds no capture.json"):
        ReplayDevice(tmp_path / "junk").open()
    with pytest.raises(HumanModelError, match="folder name"):
        rec.save(_capture(), name="../escape")


def test_devices_simulated_script_phases():
    s = SimulatedScript(walk_seconds=2.0, walk_from_m=1.0, wave_cycles=2, wave_hz=0.5, wave_amplitude_deg=35.0,
                        settle_seconds=0.8)
    assert s.settled_at == pytest.approx(6.8)
    assert s.scene(0.0) == (-1.0, -35.0)  # starts a metre to the image's left, arms hanging
    assert s.scene(2.0)[0] == 0.0
    arms = [s.scene(t)[1] for t in np.arange(2.0, 6.0, 0.05)]
    assert max(arms) == pytest.approx(35.0, abs=0.5) and min(arms) == pytest.approx(-35.0, abs=0.5)
    assert s.scene(6.4)[1] == pytest.approx(-17.5)
    assert s.scene(6.8) == (0.0, 0.0) and s.scene(100.0) == (0.0, 0.0)


def test_devices_kinect_v2_frames_are_un_mirrored_with_a_fake_pylibfreenect2():
    # libfreenect2 delivers mirrored frames (as the Windows SDK does): the source flips them back, and the
    # principal point with them, so the person's left is on the image's right as every stage expects
    class FakeFrame:
        def __init__(self, w, h, bpp, data=None):
            self.data = np.zeros((h, w), np.float32) if data is None else data

        def asarray(self, dtype=None):
            return self.data

    bgrx = np.zeros((1080, 1920, 4), np.uint8)
    bgrx[:, :100, 2] = 255  # red on the delivered image's left = the person's left as a mirror shows it
    big = np.zeros((1082, 1920), np.float32)
    big[1:-1, :100] = 1500.0

    class FakeRegistration:
        def __init__(self, ir, color):
            pass

        def apply(self, color, depth, undistorted, registered, bigdepth=None):
            bigdepth.data[...] = big

    class FakeListener:
        def __init__(self, types_):
            pass

        def waitForNewFrame(self):
            return {"color": FakeFrame(1920, 1080, 4, bgrx), "depth": FakeFrame(512, 424, 4)}

        def release(self, frames):
            pass

    params = types.SimpleNamespace(fx=1081.37, fy=1081.37, cx=959.5 + 10.0, cy=539.5)

    class FakeDevice:
        def setColorFrameListener(self, listener):
            pass

        def setIrAndDepthFrameListener(self, listener):
            pass

        def start(self):
            pass

        def stop(self):
            pass

        def close(self):
            pass

        def getIrCameraParams(self):
            return params

        def getColorCameraParams(self):
            return params

    mod = types.SimpleNamespace(
        Freenect2=lambda: types.SimpleNamespace(enumerateDevices=lambda: 1,
                                                openDefaultDevice=lambda pipeline=None: FakeDevice()),
        CpuPacketPipeline=lambda: None, FrameType=types.SimpleNamespace(Color=1, Ir=2, Depth=4),
        SyncMultiFrameListener=FakeListener, Registration=FakeRegistration, Frame=FakeFrame)
    with KinectV2(module=mod) as dev:
        frame = dev.read()
        assert frame.color[0, -1].tolist() == [255, 0, 0] and frame.color[0, 0].tolist() == [0, 0, 0]
        assert frame.depth[0, -1] == 1500 and frame.depth[0, 0] == 0
        assert dev.calibration.color.cx == pytest.approx(1919 - 969.5)  # the principal point flipped too
