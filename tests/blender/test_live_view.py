"""The live view (§6.1) driven headless by the simulated device: guide drawn, states shown, one capture."""
import bpy
import numpy as np

from humanmodel_addon.blender.live import IMAGE_NAME, LiveView
from humanmodel_addon.blender import image_io
from humanmodel_addon.core.capture_session import SessionState
from humanmodel_addon.core.template import load_template
from humanmodel_addon.devices.simulated import SimulatedDevice, SimulatedScript

SCRIPT = SimulatedScript(walk_seconds=1.0, walk_from_m=0.8, wave_cycles=1, wave_hz=0.7, wave_amplitude_deg=35.0,
                         settle_seconds=0.5)


def test_live_view_draws_the_guide_and_captures_once(scene):
    device = SimulatedDevice(seed=5, script=SCRIPT, fps=10.0, duration=15.0).open()
    view = LiveView(device, load_template(), device="simulated")
    states, captures = [], 0
    try:
        for _ in range(200):
            update = view.tick()
            if update is None:
                continue
            states.append(update.state)
            captures += update.captured is not None
            if captures:
                break
            if len(states) == 1:  # the first frame: the guide is added in dark yellow
                img = image_io.array_from_image(bpy.data.images[IMAGE_NAME])
                assert img.shape[:2] == (480, 640)
    finally:
        device.close()
    assert captures == 1
    assert states[0] is SessionState.ADJUSTING and SessionState.HOLDING in states
    assert "captured" in view.status_text() and "fps" in view.status_text()
    guide = view._mask
    assert guide is not None and (guide > 0.5).sum() > 5000, "the template guide covers a person-sized area"
    live = image_io.array_from_image(bpy.data.images[IMAGE_NAME])
    inside = guide > 0.99
    # captured: the guide's pixels have green added (green never below red there)
    assert np.all(live[inside, 1] >= live[inside, 0] - 1e-6)
