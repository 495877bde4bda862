"""End to end in background mode: the simulated Kinect drives the capture session until it captures.

The participant walks in, moves the arms up and down through the pose (Fig. 6.5),
settles; the session must capture once, after a 3 s hold, from frames taken
after the hold; the capture is saved, loaded back, and (once the pipeline
lands) built into a model. The LED of a (fake) Kinect motor mirrors the states.
"""
import importlib.util
import pathlib

import numpy as np
import pytest

from humanmodel_addon.core.capture import load_capture
from humanmodel_addon.core.capture_session import CaptureSession, SessionState, overlay
from humanmodel_addon.core.pose import template_pose_ranges
from humanmodel_addon.devices.recorder import CaptureRecorder
from humanmodel_addon.devices.simulated import SimulatedDevice, SimulatedScript

SCRIPT = SimulatedScript(walk_seconds=1.0, walk_from_m=0.8, wave_cycles=1, wave_hz=0.7, wave_amplitude_deg=35.0,
                         settle_seconds=0.5)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One scripted session, 10 frames per second, with a fake motor's LED following the states."""
    device = SimulatedDevice(seed=5, script=SCRIPT, fps=10.0, duration=15.0)
    device.open()
    renderer = device.renderer
    session = CaptureSession(template_pose_ranges(renderer.template), calibration=device.calibration,
                             device=device.name)
    spec = importlib.util.spec_from_file_location(
        "devices_fake_usb_e2e", pathlib.Path(__file__).with_name("test_devices_kinect_usb.py"))
    fake = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fake)
    backend = fake.FakeBackend()
    from humanmodel_addon.devices.kinect_v1_usb import find_motor
    motor = find_motor(backend=backend)
    backend.transfers.clear()
    updates, frames, last_state, after = [], [], None, 0
    for frame in device.frames():
        update = session.step(device.now(), frame=frame)
        updates.append((device.now(), update))
        frames.append(frame)
        if motor is not None and update.state is not last_state:
            motor.show_session_state(update.state)
        last_state = update.state
        after += update.state is SessionState.CAPTURED
        if after > 5:  # a few frames more: the session must stay captured, without a second capture
            break
    device.close()
    folder = tmp_path_factory.mktemp("e2e")
    captured = [(t, u) for t, u in updates if u.captured is not None]
    saved = None
    if captured:
        saved, _ = CaptureRecorder(folder).save(captured[0][1].captured)
    return {"device": device, "renderer": renderer, "updates": updates, "frames": frames, "captured": captured,
            "saved": saved, "backend": backend}


def test_devices_simulated_session_captures_once_after_settling(run):
    assert len(run["captured"]) == 1
    t_cap, update = run["captured"][0]
    capture = update.captured
    ts = capture.timestamps
    assert ts["hold_start"] >= SCRIPT.walk_seconds  # never while walking in
    assert ts["hold_end"] - ts["hold_start"] == pytest.approx(3.0)
    # the walk and the arm movements never held 3 s
    assert all(u.state is not SessionState.CAPTURED for t, u in run["updates"] if t < SCRIPT.settled_at)
    for stream in ("color", "depth", "skeleton"):
        assert ts[stream] >= ts["hold_end"]
    assert capture.device == "simulator-kinect-v1"


def test_devices_simulated_capture_is_the_settled_participant(run):
    capture = run["captured"][0][1].captured
    settled = run["renderer"].capture
    # color and depth are the simulator's own settled images, the skeleton the settled one plus jitter
    assert np.array_equal(capture.color, settled.color)
    assert np.array_equal(capture.depth, settled.depth)
    assert np.array_equal(capture.body_index, settled.body_index)
    assert np.abs(capture.joints.positions - settled.joints.positions).max() < 0.03
    assert capture.calibration == settled.calibration


def test_devices_simulated_moving_frames_show_the_motion(run):
    frames, updates = run["frames"], run["updates"]
    times = np.array([t for t, _ in updates])
    first, settled_i = frames[0], int(np.searchsorted(times, SCRIPT.settled_at + 0.5))
    # walking in from the image's left: the person's pixels start left of where they end
    x0 = np.nonzero(first.body_index)[1].mean()
    x1 = np.nonzero(frames[settled_i].body_index)[1].mean()
    assert x0 < x1 - 40
    # wrists move up and down by tens of centimetres while waving
    wrist_y = np.array([f.joints.position("WristLeft")[1] for f in frames])
    waving = (times >= SCRIPT.walk_seconds) & (times < SCRIPT.walk_seconds + 1 / SCRIPT.wave_hz)
    assert np.ptp(wrist_y[waving]) > 0.3


def test_devices_simulated_led_mirrors_the_session(run):
    leds = [t[2] for t in run["backend"].transfers if t[:2] == (0x40, 0x06)]
    assert leds[0] == 3 and leds[-1] == 1  # yellow adjusting ... green captured
    assert 2 in leds  # red while holding
    assert leds.count(1) == 1


def test_devices_simulated_capture_saved_and_loaded(run):
    loaded = load_capture(run["saved"])
    assert loaded == run["captured"][0][1].captured


def test_devices_simulated_overlay_in_each_state(run):
    frame = run["frames"][-1]
    mask = run["renderer"].truth.alpha > 0.5  # the template's place: here the participant's own silhouette
    for state, rgb in ((SessionState.ADJUSTING, (60, 60, 0)), (SessionState.HOLDING, (255, 0, 0)),
                       (SessionState.CAPTURED, (0, 255, 0))):
        out = overlay(frame.color, mask, state)
        diff = out.astype(int) - frame.color.astype(int)
        assert np.all(diff[~mask] == 0)
        assert np.all(diff[mask] <= np.array(rgb)) and np.all(diff[mask] >= 0)


def test_devices_simulated_capture_builds_a_model(run):
    """The fully automatic flow: the capture the session saved goes through the whole pipeline."""
    from humanmodel_addon.core import pipeline
    from humanmodel_addon.core.template import SHIPPED_TEMPLATE

    prepared = pipeline.prepare_template(cache_dir=SHIPPED_TEMPLATE.parents[1] / ".cache" / "encodings")
    result = pipeline.run(load_capture(run["saved"]), prepared, texture=False)
    assert result.vertices.shape == prepared.template.vertices.shape
    assert np.all(np.isfinite(result.vertices))
    height = result.vertices[:, 2].max() - result.vertices[:, 2].min()
    assert 1.3 < height * result.reshape.placement.scale < 2.2, "a person's height in metres"
