"""Register and unregister the Blender layer, in two tiers.

Tier one (preferences, properties, panel) always loads so the user sees what is
wrong; tier two (operators) loads too, and operators whose libraries are missing
grey out with the reason (see :mod:`.dependencies`).
"""
from __future__ import annotations

import bpy

from . import dependencies, operators, panels, preferences, properties

_CLASSES = (*preferences.CLASSES, *properties.CLASSES, *operators.CLASSES, *panels.CLASSES)


def register():
    dependencies.check()
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    properties.register()


def unregister():
    properties.unregister()
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
