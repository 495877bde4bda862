"""Blender-layer tests run Blender headless through the bpy wheel, one fresh scene per test."""
import importlib.util

import pytest

if importlib.util.find_spec("bpy") is None:  # a Python without the wheel (the core tests alone)
    pytest.skip("the Blender-layer tests need the bpy wheel (make test installs it)", allow_module_level=True)
import bpy  # noqa: E402  (installed but broken is an error, not a skip)


@pytest.fixture(scope="session")
def addon():
    import humanmodel_addon

    humanmodel_addon.register()
    yield
    humanmodel_addon.unregister()


@pytest.fixture
def scene(addon):
    """A fresh, empty scene with the add-on registered."""
    bpy.ops.wm.read_homefile(use_empty=True)
    return bpy.context.scene


@pytest.fixture
def template_objects(scene):
    """The shipped template appended through the operator, as a user would."""
    from humanmodel_addon.blender import template_io

    assert bpy.ops.humanmodel.add_template() == {"FINISHED"}
    (body,) = template_io.find_tagged(scene.objects, template_io.ROLE_BODY)
    (rig,) = template_io.find_tagged(scene.objects, template_io.ROLE_RIG)
    return body, rig
