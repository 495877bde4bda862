"""blender/dependencies.py: which bundled wheel failed to import, and what the preferences tell the user."""
import importlib

import pytest

from humanmodel_addon.blender import dependencies


@pytest.fixture
def block(monkeypatch):
    """``block(*names, error=ImportError)``: run the wheel check with those imports failing as a broken wheel would."""
    real = importlib.import_module
    saved = dependencies.tier_two_error()

    def run(*names, error=ImportError):
        def fake(name, *args, **kwargs):
            if name in names:
                raise error(f"{name} blocked by the test")
            return real(name, *args, **kwargs)

        monkeypatch.setattr(dependencies.importlib, "import_module", fake)
        return dependencies.check()

    yield run
    monkeypatch.undo()
    dependencies.check()
    dependencies.set_tier_two_error(saved)


def test_dependencies_nothing_missing_when_every_wheel_imports(block):
    assert set(block()) <= {"usb"}  # pyusb is optional for the pipeline
    assert dependencies.pipeline_ready() == (True, "")


@pytest.mark.parametrize("name, wheel, need", [("cv2", "opencv-contrib-python-headless", "the silhouette and texture"),
                                                ("scipy", "scipy", "the whole pipeline")])
def test_dependencies_a_missing_core_wheel_is_named_with_what_to_do(block, name, wheel, need):
    assert set(block(name)) - {"usb"} == {name}
    assert dependencies.missing()[name] == f"ImportError: {name} blocked by the test"
    advice = dependencies.advice(name)
    assert advice.startswith(f"{wheel} failed to import (ImportError: {name} blocked by the test); {need}")
    assert "Reinstall the HumanModel extension for this platform" in advice
    assert dependencies.pipeline_ready() == (False, advice)


def test_dependencies_a_broken_wheel_that_raises_something_else_counts_too(block):
    block("cv2", error=OSError)
    assert dependencies.missing()["cv2"] == "OSError: cv2 blocked by the test"
    assert not dependencies.pipeline_ready()[0]


def test_dependencies_pyusb_missing_leaves_the_pipeline_ready(block):
    block("usb")
    assert "pyusb" in dependencies.advice("usb") and "Kinect motor" in dependencies.advice("usb")
    assert dependencies.pipeline_ready() == (True, "")


def test_dependencies_the_second_tier_failure_is_kept_for_the_preferences(block):
    advice = dependencies.import_failure_advice(RuntimeError("numpy ABI mismatch"))
    assert "RuntimeError: numpy ABI mismatch" in advice and "Reinstall the HumanModel extension" in advice
    dependencies.set_tier_two_error(advice)
    assert dependencies.tier_two_error() == advice
    dependencies.set_tier_two_error("")
    assert dependencies.tier_two_error() == ""
