"""Add-on preferences: cache folder, device backend, log level, dependency status."""
from __future__ import annotations

import bpy

from . import dependencies


def addon_package() -> str:
    """The package name Blender registered us under (extension or legacy add-on)."""
    # humanmodel_addon.blender.preferences -> the extension root package.
    parts = __package__.split(".")
    return ".".join(parts[:-2]) if len(parts) > 2 else parts[0]


class HumanModelPreferences(bpy.types.AddonPreferences):
    bl_idname = addon_package()

    cache_dir: bpy.props.StringProperty(
        name="Cache Folder", subtype="DIR_PATH", default="",
        description="Where prepared templates (anchors, encodings, bone rules) are cached; "
                    "empty = the extension's user folder")
    device_backend: bpy.props.EnumProperty(
        name="Device", items=[("AUTO", "Automatic", "First device found"),
                              ("KINECT_V1", "Kinect v1 (libfreenect)", ""),
                              ("KINECT_V2", "Kinect v2 (libfreenect2)", ""),
                              ("AZURE", "Azure Kinect (pyk4a)", ""),
                              ("SIMULATED", "Simulated", "A scripted synthetic participant")],
        default="AUTO")
    log_level: bpy.props.EnumProperty(
        name="Log Level", items=[(n, n.title(), "") for n in ("DEBUG", "INFO", "WARNING", "ERROR")],
        default="INFO")

    def draw(self, context):
        layout = self.layout
        missing = dependencies.missing()
        if missing:
            box = layout.box()
            box.alert = True
            for name in missing:
                box.label(text=dependencies.advice(name), icon="ERROR")
        layout.prop(self, "cache_dir")
        layout.prop(self, "device_backend")
        layout.prop(self, "log_level")


CLASSES = (HumanModelPreferences,)
