"""The sidebar panel: View3D > Sidebar > HumanModel."""
from __future__ import annotations

import bpy

from . import dependencies, template_io


class HUMANMODEL_PT_main(bpy.types.Panel):
    bl_label = "HumanModel"
    bl_idname = "HUMANMODEL_PT_main"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "HumanModel"

    def draw(self, context):
        layout = self.layout
        ready, why = dependencies.pipeline_ready()
        if not ready:
            layout.label(text=why, icon="ERROR")
        box = layout.box()
        box.label(text="Template", icon="OUTLINER_OB_ARMATURE")
        box.operator("humanmodel.add_template", icon="ADD")
        bodies = template_io.find_tagged(context.scene.objects, template_io.ROLE_BODY)
        box.label(text=f"{len(bodies)} template body in the scene" if bodies else "No template in the scene")
        layout.label(text=context.scene.humanmodel.status, icon="INFO")


CLASSES = (HUMANMODEL_PT_main,)
