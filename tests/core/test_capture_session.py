"""The capture session (§6.1): scripted participants through adjust -> hold -> capture."""
import math

import numpy as np
import pytest

from humanmodel_addon.core.capture import TRACKED, Joints, load_capture, save_capture
from humanmodel_addon.core.capture_session import (CaptureSession, Frame, SessionParams, SessionState,
                                                   overlay)
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.pose import swing_limbs, upright_to_camera
from humanmodel_addon.core.skeleton import JOINT_NAMES

FPS = 30.0
CAMERA = np.array([0.0, -2.5, 0.9])  # template frame
#: Arrival latency of each stream (s): color fastest, then depth, then the skeleton (§6.1).
LATENCY = {"color": 0.03, "depth": 0.07, "skeleton": 0.12}


def _joints_at(template, swings, offset_x=0.0):
    j = swing_limbs(template.joint_positions(), swings) + [offset_x, 0.0, 0.0]
    return Joints(positions=upright_to_camera(j - CAMERA), states=np.full(len(JOINT_NAMES), TRACKED, np.int8))


def _run(session, template, script, duration, *, fps=FPS, seed=0, noise=0.01):
    """Drive ``session`` with a participant following ``script(scene_time) -> swings``.

    Every stream arrives ``LATENCY`` after the instant it shows and is stamped with its arrival
    time; the images hold the (integer, ms) scene time they show, so a test can tell which
    instant each captured stream saw.
    """
    rng = np.random.default_rng(seed)
    updates = []
    for i in range(int(duration * fps)):
        t = i / fps
        scene = {s: t - LATENCY[s] for s in LATENCY}
        ms = {s: int(round(1000 * max(scene[s], 0.0))) for s in scene}
        joints = _joints_at(template, script(max(scene["skeleton"], 0.0)))
        joints = Joints(positions=joints.positions + rng.normal(0, noise, (20, 3)), states=joints.states)
        color = np.zeros((12, 16, 3), np.uint8)
        color[..., 0], color[..., 1] = ms["color"] // 256 % 256, ms["color"] % 256
        depth = np.full((12, 16), ms["depth"] + 1, np.uint16)
        body = np.zeros((12, 16), bool)
        body[3:9, 5:11] = True
        frame = Frame(color=color, depth=depth, body_index=body, joints=joints,
                      timestamps={s: t for s in LATENCY})
        updates.append((t, session.step(t, frame=frame)))
    return updates


def _scene_ms(capture):
    color_ms = int(capture.color[0, 0, 0]) * 256 + int(capture.color[0, 0, 1])
    return color_ms, int(capture.depth[0, 0]) - 1


def _arms_waving(t):
    # Fig. 6.5: arms moving up and down through the pose, 0.5 Hz, +-40 degrees, starting raised
    a = 40.0 * math.cos(2 * math.pi * 0.5 * t)
    return {"upperarm_l": a, "upperarm_r": a}


def test_capture_session_moving_arms_never_trigger(template, ranges):
    session = CaptureSession(ranges)
    updates = _run(session, template, _arms_waving, 12.0)
    assert all(u.captured is None for _, u in updates)
    assert all(u.state is not SessionState.CAPTURED for _, u in updates)
    held = [u for _, u in updates if u.state is SessionState.HOLDING]
    # the arms pass through the pose: holds begin, but each is broken well before 3 s
    assert held and max(u.progress for u in held) < 0.5
    assert any("pose lost" in u.message or "moved" in u.message for _, u in updates)


def test_capture_session_held_pose_captures_exactly_once(template, ranges):
    session = CaptureSession(ranges, device="test")
    updates = _run(session, template, lambda t: {}, 8.0)
    captured = [(t, u) for t, u in updates if u.captured is not None]
    assert len(captured) == 1
    t_cap, u = captured[0]
    assert u.state is SessionState.CAPTURED and u.overlay_color == (0, 255, 0) and u.progress == 1.0
    assert all(v.state is SessionState.CAPTURED and v.captured is None for t, v in updates if t > t_cap)
    assert updates[0][1].state is SessionState.HOLDING and updates[0][1].overlay_color == (255, 0, 0)
    assert session.capture is u.captured and u.captured.device == "test"
    # the hold lasted its 3 s
    ts = u.captured.timestamps
    assert ts["hold_end"] - ts["hold_start"] == pytest.approx(3.0)


def test_capture_session_adjusting_state_shows_dark_yellow(template, ranges):
    session = CaptureSession(ranges)
    u = session.step(0.0, _joints_at(template, {"upperarm_l": 50.0}))
    assert u.state is SessionState.ADJUSTING and u.overlay_color == (60, 60, 0)
    assert "lower your left arm" in u.message and u.progress == 0.0


def test_capture_session_broken_pose_restarts_the_hold(template, ranges):
    def script(t):  # in pose from the start, arm up between 1.5 and 2.0 s, back in pose after
        return {"upperarm_l": 45.0} if 1.5 <= t < 2.0 else {}

    session = CaptureSession(ranges)
    updates = _run(session, template, script, 8.0)
    captured = [(t, u) for t, u in updates if u.captured is not None]
    assert len(captured) == 1
    ts = captured[0][1].captured.timestamps
    # the first hold (from 0 s) was broken; the hold that captured began after the arm came down
    assert ts["hold_start"] >= 2.0 + LATENCY["skeleton"] - 1e-9
    assert captured[0][0] >= ts["hold_start"] + 3.0
    states = [u.state for _, u in updates]
    first_break = states.index(SessionState.ADJUSTING)
    assert all(s is SessionState.HOLDING for s in states[:first_break])
    assert updates[first_break][0] == pytest.approx(1.5 + LATENCY["skeleton"], abs=1.5 / FPS)


def test_capture_session_moving_while_in_range_breaks_the_hold(template, ranges):
    # a slow drift inside the angle range (an arm creeping up by 14 of the 15 degrees) is still movement
    session = CaptureSession(ranges)
    updates = _run(session, template, lambda t: {"upperarm_l": min(14.0, 7.0 * max(t - 1.0, 0.0))}, 3.5,
                   noise=0.0)
    assert any("you moved" in u.message for _, u in updates)
    assert all(u.captured is None for _, u in updates)


def test_capture_session_saved_capture_is_from_after_the_hold(template, ranges, tmp_path):
    session = CaptureSession(ranges)
    updates = _run(session, template, lambda t: {}, 6.0)
    capture = next(u.captured for _, u in updates if u.captured is not None)
    ts = capture.timestamps
    for stream in ("color", "depth", "skeleton"):
        assert ts[stream] >= ts["hold_end"], stream
        assert ts[stream] < ts["hold_end"] + 1.0 / FPS + 1e-9, stream  # the *first* frame after the hold
    color_ms, depth_ms = _scene_ms(capture)
    # what each image shows happened during the hold, when the participant stood still
    assert ts["hold_start"] * 1000 <= color_ms and ts["hold_start"] * 1000 <= depth_ms
    folder = tmp_path / "cap"
    save_capture(capture, folder)
    assert load_capture(folder) == capture


def test_capture_session_without_hold_saves_what_fig_6_5_shows(template, ranges):
    # Fig. 6.5: with no hold, the first data after the match come from different instants
    session = CaptureSession(ranges, params=SessionParams(hold_seconds=0.0))
    updates = _run(session, template, _arms_waving, 6.0, noise=0.0)
    capture = next(u.captured for _, u in updates if u.captured is not None)
    color_ms, depth_ms = _scene_ms(capture)
    skeleton_scene_ms = 1000 * (capture.timestamps["skeleton"] - LATENCY["skeleton"])
    assert color_ms - skeleton_scene_ms == pytest.approx(1000 * (LATENCY["skeleton"] - LATENCY["color"]), abs=1)
    assert color_ms != depth_ms


def test_capture_session_waits_for_every_stream_after_the_hold(template, ranges):
    session = CaptureSession(ranges, params=SessionParams(hold_seconds=1.0))
    pose = _joints_at(template, {})
    color = np.zeros((12, 16, 3), np.uint8)
    depth = np.ones((12, 16), np.uint16)
    assert session.step(0.0, pose).state is SessionState.HOLDING
    # after the hold, frames arrive stamped before its end (late streams), then fresh ones, one stream at a time
    u = session.step(1.1, pose, Frame(color=color, depth=depth, timestamps={"color": 0.9, "depth": 0.9}),
                     joints_time=1.1)
    assert u.captured is None and "color, depth" in u.message
    u = session.step(1.2, pose, Frame(color=color + 7, timestamps={"color": 1.15}), joints_time=1.2)
    assert u.captured is None and "depth" in u.message and u.progress == 1.0
    u = session.step(1.3, pose, Frame(depth=depth + 5, timestamps={"depth": 1.25}), joints_time=1.3)
    assert u.captured is not None
    assert u.captured.color[0, 0, 0] == 7 and u.captured.depth[0, 0] == 6
    assert u.captured.timestamps["skeleton"] == 1.1  # the first skeleton after the hold
    assert u.captured.body_index is None


def test_capture_session_reset_and_clock_checks(template, ranges):
    session = CaptureSession(ranges, params=SessionParams(hold_seconds=0.5))
    pose = _joints_at(template, {})
    frame = Frame(color=np.zeros((12, 16, 3), np.uint8), depth=np.ones((12, 16), np.uint16))
    session.step(0.0, pose, frame)
    assert session.step(0.6, pose, frame).captured is not None
    with pytest.raises(HumanModelError, match="backwards"):
        session.step(0.1, pose, frame)
    session.reset()
    assert session.state is SessionState.ADJUSTING and session.capture is None
    session.step(1.0, pose, frame)
    assert session.step(1.5, pose, frame).captured is not None
    with pytest.raises(HumanModelError, match="hold_seconds"):
        SessionParams(hold_seconds=-1)
    with pytest.raises(HumanModelError, match="RGB"):
        SessionParams(holding_color=(300, 0, 0))


def test_capture_session_overlay_is_a_saturating_sum():
    img = np.full((4, 5, 3), 200, np.uint8)
    img[0, 0] = (10, 20, 30)
    mask = np.zeros((4, 5), bool)
    mask[:2, :2] = True
    out = overlay(img, mask, SessionState.ADJUSTING)
    assert out[0, 0].tolist() == [70, 80, 30]
    assert out[1, 1].tolist() == [255, 255, 200]  # saturates, never wraps
    assert np.array_equal(out[2:], img[2:]) and img[0, 0].tolist() == [10, 20, 30]
    assert overlay(img, mask, "holding")[0, 0].tolist() == [255, 20, 30]
    half = overlay(img, np.where(mask, 0.5, 0.0), (0, 100, 0))
    assert half[0, 0].tolist() == [10, 70, 30]
    with pytest.raises(HumanModelError, match="mask"):
        overlay(img, mask[:3], SessionState.CAPTURED)


def test_capture_session_hold_margin_keeps_an_edge_pose(template, ranges):
    # a participant standing just inside a range edge, jittering across it, keeps the hold thanks to the margin
    edge = next(r for r in ranges if r.name == "upperarm_l").tolerance_deg - 0.5
    def script(t):
        return {"upperarm_l": edge + (1.5 if int(t * FPS) % 2 else 0.0)}

    for margin, expect in ((3.0, 1), (0.0, 0)):
        session = CaptureSession(ranges, params=SessionParams(hold_margin_deg=margin))
        updates = _run(session, template, script, 5.0, noise=0.0)
        assert sum(u.captured is not None for _, u in updates) == expect, margin
