"""Operators: thin adapters that call the core and write to Blender once, at the end."""
from __future__ import annotations

import logging

import bpy

from ..core.errors import HumanModelError
from . import template_io

log = logging.getLogger(__name__)


def _active_layer_collection(context) -> bpy.types.Collection:
    return context.view_layer.active_layer_collection.collection


class HUMANMODEL_OT_add_template(bpy.types.Operator):
    """Append the shipped rigged human template (MakeHuman CC0) into the current scene"""

    bl_idname = "humanmodel.add_template"
    bl_label = "Add HumanModel Template"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if context.mode != "OBJECT":
            cls.poll_message_set("Switch to Object Mode to add the template")
            return False
        return True

    def execute(self, context):
        try:
            body, rig = template_io.append_shipped_template(_active_layer_collection(context))
        except HumanModelError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        except Exception as err:  # unexpected: keep the traceback in the log
            log.exception("adding the template failed")
            self.report({"ERROR"}, f"Unexpected error while adding the template: {err}")
            return {"CANCELLED"}
        for o in context.view_layer.objects:
            o.select_set(False)
        body.select_set(True)
        context.view_layer.objects.active = body
        context.scene.humanmodel.status = f"Template added: {body.name} ({len(body.data.vertices)} vertices)"
        return {"FINISHED"}


CLASSES = (HUMANMODEL_OT_add_template,)
