"""Two-tier registration: the preferences always register and say which wheel is missing.

Each case runs in a fresh Python with the bpy wheel, where an import hook makes
the named bundled libraries fail to import as a missing or broken wheel would.
"""
import json
import pathlib
import subprocess
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]

_PROBE = r"""
import importlib.abc, json, sys
BLOCKED, ERROR = sys.argv[1].split(",") if sys.argv[1] else [], sys.argv[2]

class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in BLOCKED:
            raise {"ImportError": ImportError, "OSError": OSError}[ERROR](f"{name} blocked by the test")
        return None

sys.meta_path.insert(0, Block())
sys.path.insert(0, sys.argv[3])
import bpy
import humanmodel_addon
from humanmodel_addon.blender import dependencies, preferences, registration
humanmodel_addon.register()
out = {
    "preferences": preferences.HumanModelPreferences.is_registered,
    "panel": hasattr(bpy.types, "HUMANMODEL_PT_main"),
    "build": hasattr(bpy.types, "HUMANMODEL_OT_build"),
    "missing": sorted(dependencies.missing()),
    "advice": [dependencies.advice(n) for n in sorted(dependencies.missing())],
    "tier_two_error": dependencies.tier_two_error(),
}
humanmodel_addon.unregister()
out["preferences_after_unregister"] = preferences.HumanModelPreferences.is_registered
print("RESULT " + json.dumps(out))
"""


def _register_with(blocked: str, error: str = "ImportError") -> dict:
    run = subprocess.run([sys.executable, "-c", _PROBE, blocked, error, str(REPO)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    (line,) = [ln for ln in run.stdout.splitlines() if ln.startswith("RESULT ")]
    return json.loads(line[len("RESULT "):])


def test_everything_registers_when_the_wheels_import():
    out = _register_with("")
    assert out["preferences"] and out["panel"] and out["build"]
    assert out["missing"] == [] or out["missing"] == ["usb"]  # pyusb is optional for the pipeline
    assert out["tier_two_error"] == ""
    assert not out["preferences_after_unregister"]


@pytest.mark.parametrize("blocked, named", [("cv2", "opencv-contrib-python-headless"), ("scipy", "scipy")])
def test_a_missing_core_wheel_leaves_the_preferences_saying_which(blocked, named):
    out = _register_with(blocked)
    assert out["preferences"], "the preferences must register whatever is missing"
    assert not out["panel"] and not out["build"]
    assert blocked in out["missing"]
    (advice,) = [a for a in out["advice"] if named in a]
    assert "Reinstall the HumanModel extension" in advice
    assert named in out["tier_two_error"]
    assert not out["preferences_after_unregister"]


def test_a_broken_wheel_that_raises_something_else_is_reported_too():
    out = _register_with("cv2,scipy", error="OSError")
    assert out["preferences"] and not out["build"]
    assert {"cv2", "scipy"} <= set(out["missing"])
    assert "OSError" in " ".join(out["advice"])
