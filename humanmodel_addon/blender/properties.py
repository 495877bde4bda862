"""Scene-level settings and status shown in the sidebar panel."""
from __future__ import annotations

import bpy


class HumanModelSceneProperties(bpy.types.PropertyGroup):
    """State of the HumanModel workflow for one scene."""

    status: bpy.props.StringProperty(name="Status", default="Ready")


CLASSES = (HumanModelSceneProperties,)


def register():
    bpy.types.Scene.humanmodel = bpy.props.PointerProperty(type=HumanModelSceneProperties)


def unregister():
    del bpy.types.Scene.humanmodel
