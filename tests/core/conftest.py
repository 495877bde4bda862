"""The pure core must work without Blender: block Blender modules for these tests."""
import importlib.abc
import sys

import pytest

BLENDER_MODULES = ("bpy", "bmesh", "mathutils", "gpu", "bpy_extras")


class _BlockBlender(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLENDER_MODULES:
            raise ImportError(f"{name} is blocked in core tests: the core must not import Blender")
        return None


@pytest.fixture(autouse=True, scope="session")
def _no_blender():
    saved = {k: sys.modules.pop(k) for k in list(sys.modules) if k.split(".")[0] in BLENDER_MODULES}
    finder = _BlockBlender()
    sys.meta_path.insert(0, finder)
    yield
    sys.meta_path.remove(finder)
    sys.modules.update(saved)
