"""Operators: thin adapters that call the core and write to Blender once, at the end.

Input problems (no capture, no template, a mesh that cannot serve, Edit
Mode) are answered by ``{'CANCELLED'}`` with an ``ERROR`` report from
``execute`` rather than a failing ``poll``: scripts and the batch job then get
a clear message instead of a poll exception. The panel shows the same reason
under a greyed button (:func:`why_not_build` and friends), so every disabled
button still says why. ``poll`` itself only refuses what no input can fix
(missing compiled libraries), with ``poll_message_set``.
"""
from __future__ import annotations

import logging
import pathlib

import bpy

from ..core import capture_formats as captures
from ..core import stage_images
from ..core.errors import HumanModelError
from . import (dependencies, image_io, model_io, preferences, properties, runtime, template_cache,
               template_io, user_template)
from .progress import ProgressReporter

log = logging.getLogger(__name__)


def _active_layer_collection(context) -> bpy.types.Collection:
    return context.view_layer.active_layer_collection.collection


def _fail(op, context, message: str) -> set:
    """Report a domain error and cancel (the scene is left as it was); the panel keeps showing it."""
    op.report({"ERROR"}, message)
    st = runtime.state(context.scene)
    st.last_message = st.refusal = message
    context.scene.humanmodel.status = f"{getattr(op, 'bl_label', 'HumanModel')}: refused (see below)"
    log.info("cancelled: %s", message)
    return {"CANCELLED"}


def _status(context, text: str) -> None:
    """A success: the panel's status line, and the last refusal cleared."""
    st = runtime.state(context.scene)
    context.scene.humanmodel.status = st.last_message = text
    st.refusal = ""


def _finished(op, context, warnings, status: str | None = None) -> set:
    """A success: each warning reported, the status line set when given, ``{'FINISHED'}``."""
    for w in warnings:
        op.report({"WARNING"}, w)
    if status is not None:
        _status(context, status)
    return {"FINISHED"}


def _unexpected(op, context, what: str, err: Exception) -> set:
    log.exception("%s failed", what)
    return _fail(op, context, f"Unexpected error while {what}: {type(err).__name__}: {err} (see the console)")


def _cancel(op, context, what: str, err: Exception) -> set:
    """Cancel on any error while ``what``: a domain error's own message, else an unexpected one (logged)."""
    if isinstance(err, HumanModelError):
        return _fail(op, context, str(err))
    return _unexpected(op, context, what, err)


def _pipeline_poll(cls) -> bool:
    ready, why = dependencies.pipeline_ready()
    if not ready:
        cls.poll_message_set(why)
    return ready


# --------------------------------------------------------------------------------------------------
# readiness, shared with the panel


def why_not_build(context) -> str:
    st = runtime.state(context.scene)
    if st.running:
        return "A build is running (Esc cancels it)"
    if st.capture is None:
        return "No capture: load the sample, import a capture folder, or capture live"
    return user_template.why_not_template(context)


def why_not_apply(context) -> str:
    st = runtime.state(context.scene)
    if st.running:
        return "A build is running"
    why = user_template.why_not_template(context)
    if why:
        return why
    if st.result is None:
        return "Nothing to apply yet: Build HumanModel first"
    body = user_template.pick_body(context)
    if st.result_body and body is not None and body.name != st.result_body:
        return f"The result was built for {st.result_body!r}, not {body.name!r}: build again"
    return ""


def why_not_reset(context) -> str:
    if context.mode != "OBJECT":
        return "Switch to Object Mode first"
    body = user_template.pick_body(context)
    if body is None or body.type != "MESH":
        return "No template picked"
    if not model_io.is_applied(body):
        return f"{body.name!r} holds no HumanModel result"
    return ""


# --------------------------------------------------------------------------------------------------
# template and capture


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
        except Exception as err:
            return _cancel(self, context, "adding the template", err)
        for o in context.view_layer.objects:
            o.select_set(False)
        body.select_set(True)
        context.view_layer.objects.active = body
        _status(context, f"Template added: {body.name} ({len(body.data.vertices)} vertices)")
        return {"FINISHED"}


def _set_capture(context, capture, warnings, source: str) -> None:
    st = runtime.state(context.scene)
    st.capture, st.capture_warnings, st.capture_source = capture, list(warnings), source
    st.result = None
    context.scene.humanmodel.capture_path = source
    h, w = capture.color.shape[:2] if capture.color is not None else (0, 0)
    _status(context, f"Capture loaded: {pathlib.Path(source).name} ({w}x{h})")


class HUMANMODEL_OT_load_sample(bpy.types.Operator):
    """Load the sample capture shipped with the add-on (a simulated participant)"""

    bl_idname = "humanmodel.load_sample"
    bl_label = "Load Sample Capture"
    bl_options = {"REGISTER"}

    def execute(self, context):
        try:
            capture, warnings = captures.load_any(captures.SAMPLE_CAPTURE)
        except Exception as err:
            return _cancel(self, context, "loading the sample capture", err)
        _set_capture(context, capture, warnings, str(captures.SAMPLE_CAPTURE))
        return _finished(self, context, warnings)


class HUMANMODEL_OT_import_capture(bpy.types.Operator):
    """Import a capture folder, a TUM RGB-D sequence or a fakenect recording"""

    bl_idname = "humanmodel.import_capture"
    bl_label = "Import Capture"
    bl_options = {"REGISTER"}

    directory: bpy.props.StringProperty(name="Folder", subtype="DIR_PATH")
    format: bpy.props.EnumProperty(name="Format", items=captures.FORMATS, default="AUTO")

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        if not self.directory:
            return _fail(self, context, "No capture folder given")
        folder = pathlib.Path(bpy.path.abspath(self.directory))
        try:
            capture, warnings = captures.load_any(folder, self.format)
        except HumanModelError as err:
            return _fail(self, context, f"Cannot load {folder.name or folder}: {err}")
        except Exception as err:
            return _unexpected(self, context, f"importing {folder}", err)
        _set_capture(context, capture, warnings, str(folder))
        return _finished(self, context, warnings)


_discovered: list = []  # [(time, devices)]: the panel redraws often, USB discovery is not free


def _real_devices() -> list:
    import time

    from .. import devices

    if not _discovered or time.monotonic() - _discovered[0][0] > 5.0:
        found = [d for d in devices.discover() if d.key in ("kinect_v1", "kinect_v2", "azure") and d.available]
        _discovered[:] = [(time.monotonic(), found)]
    return _discovered[0][1]


class HUMANMODEL_OT_capture_live(bpy.types.Operator):
    """Capture from the connected device: stand in the initial pose and hold it until the capture is taken"""

    bl_idname = "humanmodel.capture_live"
    bl_label = "Capture Live"
    bl_options = {"REGISTER"}

    _timer = None
    _source = None
    _view = None
    _progress = None
    _shown = False
    _told = False

    @classmethod
    def device_key(cls, context):
        prefs = preferences.preferences()
        backend = prefs.device_backend if prefs is not None else "AUTO"
        if backend == "SIMULATED":
            return "simulated", ""
        wanted = {"KINECT_V1": "kinect_v1", "KINECT_V2": "kinect_v2", "AZURE": "azure"}.get(backend)
        try:
            found = _real_devices()
        except Exception as err:  # discovery never takes the UI down
            return None, f"device discovery failed: {err}"
        for d in found:
            if wanted in (None, d.key):
                return d.key, ""
        return None, ("No capture device found (set Preferences > Device to Simulated to try the workflow "
                      "without one)")

    @classmethod
    def poll(cls, context):
        if not _pipeline_poll(cls):
            return False
        if bpy.app.background:
            cls.poll_message_set("Live capture needs the Blender window")
            return False
        return True

    def invoke(self, context, event):
        key, why = self.device_key(context)
        if key is None:
            return _fail(self, context, why)
        try:
            from .. import devices
            from ..core.template import load_template
            from .live import LiveView

            self._source = devices.open_source(key)
            self._view = LiveView(self._source, load_template(), device=key)
        except Exception as err:
            self._close()
            return _cancel(self, context, "opening the device", err)
        self._progress = ProgressReporter(context)
        self._timer = context.window_manager.event_timer_add(1 / 30, window=context.window)
        context.window_manager.modal_handler_add(self)
        runtime.state(context.scene).running = True
        return {"RUNNING_MODAL"}

    def _close(self):
        if self._source is not None:
            try:
                self._source.close()
            except Exception:
                log.exception("closing the device")
            self._source = None

    def _finish(self, context):
        if self._timer is not None:
            context.window_manager.event_timer_remove(self._timer)
            self._timer = None
        if self._progress is not None:
            self._progress.end()
        if getattr(context, "workspace", None) is not None:
            context.workspace.status_text_set(None)
        self._close()
        runtime.state(context.scene).running = False

    def modal(self, context, event):
        if event.type == "ESC":
            self._finish(context)
            return _fail(self, context, "Live capture cancelled")
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        try:
            update = self._view.tick()
            if update is None:
                return {"RUNNING_MODAL"}
        except Exception as err:
            self._finish(context)
            return _cancel(self, context, "capturing", err)
        if not self._shown:
            from .live import LiveView

            self._shown = LiveView.show_in_image_editor(context)
            if not self._shown and not self._told:
                self.report({"INFO"}, "Open an Image Editor and pick the image 'HumanModel Live' to see the guide")
                self._told = True
        if getattr(context, "workspace", None) is not None:
            context.workspace.status_text_set(self._view.status_text())
        self._progress.update(update.progress, update.message)
        if update.captured is not None:
            self._finish(context)
            _set_capture(context, update.captured, [], f"live: {self._view.session.device}")
            if context.scene.humanmodel.auto_build:
                bpy.ops.humanmodel.build("INVOKE_DEFAULT")
            return {"FINISHED"}
        return {"RUNNING_MODAL"}


# --------------------------------------------------------------------------------------------------
# build


def _with_stage_images(steps, capture):
    """The pipeline's steps, returning ``(result, stage images)``: the images are drawn where the stages ran,
    already in Blender's pixel order (``image_io.BlenderPixels``), so the main thread only copies them."""
    result = yield from steps
    if result is None:
        return None, None
    if result.texture is not None:
        result.texture.atlas_png  # encoded here too, so Apply packs it without encoding on the main thread
    return result, {k: image_io.BlenderPixels(v) for k, v in stage_images.stage_images(result, capture).items()}


def _store_result(context, scene_template, result, images=None) -> list:
    """Keep a finished result and make its stage previews (the only data written by a build).

    ``images`` are the result's stage images when already drawn (off the main thread).
    """
    st = runtime.state(context.scene)
    st.result, st.scene_template = result, scene_template
    st.result_template_key, st.result_body = scene_template.key, scene_template.body.name
    made = []
    if images is None:
        images = stage_images.stage_images(result, st.capture)
    for key, img in images.items():
        made.append(image_io.image_from_array(stage_images.PREVIEW_NAMES[key], img).name)
    st.previews = made
    st.metrics = None
    total = sum(result.timings.values())
    _status(context, f"Built in {total:.1f} s: Apply to Template to see it")
    return made


class HUMANMODEL_OT_build(bpy.types.Operator):
    """Run the whole pipeline on the current capture for the picked template (Esc cancels).
Nothing in the scene changes until the result is complete; Apply to Template writes it"""

    bl_idname = "humanmodel.build"
    bl_label = "Build HumanModel"
    bl_options = {"REGISTER"}

    _timer = None
    _gen = None
    _run = None
    _progress = None
    _template = None

    @classmethod
    def poll(cls, context):
        return _pipeline_poll(cls)

    def _start(self, context):
        """Check the input and make the stage generator; returns an error message or ''."""
        why = why_not_build(context)
        if why:
            return why
        from ..core.pipeline import run_steps

        st = runtime.state(context.scene)
        self._template = user_template.read_scene_template(context)  # raises HumanModelError
        params = context.scene.humanmodel.params.to_params()
        cache = preferences.cache_dir()
        template = self._template
        def prepare():
            template_cache.wait()  # the shipped template's cache may still be being made
            return user_template.prepare(template, cache, params)

        self._gen = run_steps(st.capture, prepare, params=params)
        self._warnings = list(template.user.warnings)
        return ""

    def _step(self):
        """One stage; returns (progress or None, result or None)."""
        try:
            return next(self._gen), None
        except StopIteration as stop:
            if stop.value is None:
                raise HumanModelError("the pipeline stopped without a result")
            return None, stop.value

    def _complete(self, context, result, images=None) -> set:
        _store_result(context, self._template, result, images)
        runtime.state(context.scene).template_warnings = list(self._warnings)
        return _finished(self, context, [*self._warnings, *result.warnings])

    def execute(self, context):
        """Synchronous: background mode and scripts."""
        try:
            why = self._start(context)
            if why:
                return _fail(self, context, why)
            progress = ProgressReporter(context)
            try:
                while True:
                    p, result = self._step()
                    if result is not None:
                        break
                    progress.update(p.fraction, f"{p.stage} done in {p.seconds:.2f} s; {p.message}")
            finally:
                progress.end()
        except Exception as err:
            return _cancel(self, context, "building the model", err)
        return self._complete(context, result)

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            why = self._start(context)
        except Exception as err:
            return _cancel(self, context, "starting the build", err)
        if why:
            return _fail(self, context, why)
        from ..core.pipeline import STAGES

        from ..core.threaded_run import ThreadedRun

        self._progress = ProgressReporter(context)
        self._progress.update(0.0, STAGES[0][1])
        # The stages run on a worker thread; the timer only polls it, so Blender stays responsive.
        gen, capture, self._gen = self._gen, runtime.state(context.scene).capture, None
        self._run = ThreadedRun(lambda: _with_stage_images(gen, capture), name="HumanModel build")
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.05, window=context.window)
        wm.modal_handler_add(self)
        runtime.state(context.scene).running = True
        return {"RUNNING_MODAL"}

    def _finish(self, context):
        """The one exit path of the modal run: timer, progress bar, status text, generator."""
        if self._timer is not None:
            context.window_manager.event_timer_remove(self._timer)
            self._timer = None
        if self._progress is not None:
            self._progress.end()
            self._progress = None
        if self._gen is not None:
            self._gen.close()
            self._gen = None
        if self._run is not None:
            self._run.cancel()  # a no-op once it finished; else the worker stops at its next stage
            self._run = None
        runtime.state(context.scene).running = False

    def modal(self, context, event):
        if event.type == "ESC":
            self._finish(context)
            return _fail(self, context, "Build cancelled; nothing was changed")
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        for ev in self._run.poll():
            if ev.kind == "progress":
                self._progress.update(ev.value.fraction, ev.value.message)
                continue
            self._finish(context)
            if ev.kind == "error":
                return _cancel(self, context, "building the model", ev.value)
            result, images = ev.value
            if result is None:
                return _fail(self, context, "the pipeline stopped without a result")
            return self._complete(context, result, images)
        return {"RUNNING_MODAL"}


class HUMANMODEL_OT_show_preview(bpy.types.Operator):
    """Show a stage preview image in an Image Editor"""

    bl_idname = "humanmodel.show_preview"
    bl_label = "Show Stage Preview"
    bl_options = {"REGISTER"}

    image: bpy.props.StringProperty(name="Image")

    def execute(self, context):
        img = bpy.data.images.get(self.image)
        if img is None:
            return _fail(self, context, f"No image {self.image!r}: build first")
        screen = context.screen
        areas = [a for a in screen.areas if a.type == "IMAGE_EDITOR"] if screen is not None else []
        if not areas:
            self.report({"INFO"}, f"{img.name} is in the image list; open an Image Editor to see it")
            return {"FINISHED"}
        areas[0].spaces.active.image = img
        return {"FINISHED"}


class HUMANMODEL_OT_check_template(bpy.types.Operator):
    """Run every check a build makes on the picked template (pose, bone names, units, facing, mesh, weights,
stale data) and keep the result in the panel"""

    bl_idname = "humanmodel.check_template"
    bl_label = "Check Template"
    bl_options = {"REGISTER"}

    def execute(self, context):
        st = runtime.state(context.scene)
        body = user_template.pick_body(context)
        try:
            rows = user_template.check_template(context, preferences.cache_dir(), body)
        except Exception as err:
            return _cancel(self, context, "checking the template", err)
        st.check, st.check_body = rows, body.name if body is not None else ""
        errors = [text for level, text in rows if level == user_template.CHECK_ERROR]
        if errors:
            return _fail(self, context, f"The template cannot serve: {errors[0]}")
        warnings = [text for level, text in rows if level == user_template.CHECK_WARNING]
        return _finished(self, context, warnings, f"Template checked: {body.name} can serve"
                         + (f" ({len(warnings)} warnings)" if warnings else ""))


class HUMANMODEL_OT_clear_template_cache(bpy.types.Operator):
    """Delete the prepared data cached for the picked template and rig (anchors, encoding, derived bone rules);
the next build prepares it again"""

    bl_idname = "humanmodel.clear_template_cache"
    bl_label = "Clear Template Cache"
    bl_options = {"REGISTER"}

    def execute(self, context):
        try:
            scene_template = user_template.read_scene_template(context)
            freed = user_template.clear_cache(scene_template, preferences.cache_dir())
        except Exception as err:
            return _cancel(self, context, "clearing the template's cache", err)
        st = runtime.state(context.scene)
        st.check = [row for row in st.check if not row[1].startswith("Cached data")]
        _status(context, f"Cache of {scene_template.body.name} cleared ({freed / 1e6:.1f} MB)")
        return {"FINISHED"}


class HUMANMODEL_OT_set_joint_bone(bpy.types.Operator):
    """Map one Kinect joint to a bone of the rig (stored in the rig's humanmodel_kinect_joints property)"""

    bl_idname = "humanmodel.set_joint_bone"
    bl_label = "Set Joint Bone"
    bl_options = {"REGISTER", "UNDO"}

    joint: bpy.props.StringProperty(name="Joint")
    bone: bpy.props.StringProperty(name="Bone")
    position: bpy.props.FloatProperty(name="Along the Bone", min=0.0, max=1.0, default=0.0,
                                      description="Where on the bone the joint sits: 0 = head, 1 = tail")

    def _rig(self, context):
        body = user_template.pick_body(context)
        return user_template.armature_of(body) if body is not None and body.type == "MESH" else None

    def invoke(self, context, event):
        rig = self._rig(context)
        if rig is None:
            return _fail(self, context, "No rigged template picked")
        current = user_template.joint_mapping(rig).get(self.joint)
        if current:
            self.bone, self.position = current[0], current[1]
        return context.window_manager.invoke_props_dialog(self)

    def draw(self, context):
        rig = self._rig(context)
        self.layout.label(text=self.joint)
        if rig is not None:
            self.layout.prop_search(self, "bone", rig.data, "bones")
        self.layout.prop(self, "position")

    def execute(self, context):
        from ..core.skeleton import JOINT_NAMES

        rig = self._rig(context)
        if rig is None:
            return _fail(self, context, "No rigged template picked")
        if self.joint not in JOINT_NAMES:
            return _fail(self, context, f"{self.joint!r} is not one of the 20 Kinect joints ({', '.join(JOINT_NAMES)})")
        if self.bone not in rig.data.bones:
            return _fail(self, context, f"the rig {rig.name!r} has no bone {self.bone!r}")
        try:
            user_template.store_joint(rig, self.joint, self.bone, self.position)
        except Exception as err:
            return _cancel(self, context, "storing the joint mapping", err)
        _status(context, f"{self.joint} -> {self.bone}")
        return {"FINISHED"}


# --------------------------------------------------------------------------------------------------
# apply and reset


class HUMANMODEL_OT_apply(bpy.types.Operator):
    """Write the built shape, refit rig and texture into the template in place (one undo step).
Weights, UVs, materials, modifiers and custom properties are kept; a shape key keeps the original shape"""

    bl_idname = "humanmodel.apply"
    bl_label = "Apply to Template"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return _pipeline_poll(cls)

    def execute(self, context):
        why = why_not_apply(context)
        if why:
            return _fail(self, context, why)
        st = runtime.state(context.scene)
        try:
            scene_template = user_template.read_scene_template(context)
            if scene_template.key != st.result_template_key:
                return _fail(self, context, "The template changed since the build (mesh or bones differ): "
                                            "build again")
            plan = model_io.plan_apply(scene_template.body, scene_template.rig, scene_template, st.result,
                                       st.capture, context.view_layer,
                                       assign_faces=context.scene.humanmodel.texture_faces == "ASSIGN",
                                       keep_template_size=context.scene.humanmodel.keep_template_size)
            warnings = model_io.write_apply(plan)
        except Exception as err:
            return _cancel(self, context, "applying the result", err)
        return _finished(self, context, warnings, f"Applied to {scene_template.body.name}")


class HUMANMODEL_OT_reset(bpy.types.Operator):
    """Restore the template exactly as it was before Apply to Template"""

    bl_idname = "humanmodel.reset"
    bl_label = "Reset to Template"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        why = why_not_reset(context)
        if why:
            return _fail(self, context, why)
        body = user_template.pick_body(context)
        try:
            warnings = model_io.reset_model(body, user_template.armature_of(body), context.view_layer)
        except Exception as err:
            return _cancel(self, context, "resetting the template", err)
        return _finished(self, context, warnings, f"{body.name} reset to the template")


class HUMANMODEL_OT_reset_params(bpy.types.Operator):
    """Set every pipeline parameter back to the dissertation's default"""

    bl_idname = "humanmodel.reset_params"
    bl_label = "Reset Parameters"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        params = context.scene.humanmodel.params
        for name in properties.PARAM_FIELDS:
            params.property_unset(name)
        return {"FINISHED"}


CLASSES = (HUMANMODEL_OT_add_template, HUMANMODEL_OT_load_sample, HUMANMODEL_OT_import_capture,
           HUMANMODEL_OT_capture_live, HUMANMODEL_OT_build, HUMANMODEL_OT_show_preview,
           HUMANMODEL_OT_check_template, HUMANMODEL_OT_clear_template_cache, HUMANMODEL_OT_set_joint_bone,
           HUMANMODEL_OT_apply,
           HUMANMODEL_OT_reset, HUMANMODEL_OT_reset_params)
