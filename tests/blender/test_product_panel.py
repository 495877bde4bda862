"""Every panel section draws in every state (no capture, built, applied, edit mode), and disabled buttons say why."""
import os
import pathlib

import bpy

REPO = pathlib.Path(__file__).resolve().parents[2]
os.environ.setdefault("HUMANMODEL_CACHE_DIR", str(REPO / ".cache" / "encodings"))

from humanmodel_addon.blender import panels  # noqa: E402


class _Layout:
    """Records what a panel draws; every layout call returns another recorder."""

    def __init__(self, log):
        self.log = log
        self.enabled = True
        self.alert = False

    def __getattr__(self, name):
        def call(*args, **kw):
            self.log.append((name, kw.get("text", args[0] if args else ""), self.enabled))
            return _Layout(self.log) if name != "operator" else type("Op", (), {})()
        return call


def _draw_all(context):
    log = []
    for cls in panels.CLASSES:
        cls.draw(type("P", (), {"layout": _Layout(log)})(), context)
    return log


def _labels(log):
    return [text for name, text, _ in log if name == "label"]


def test_panels_draw_in_every_state(template_objects):
    ctx = bpy.context
    labels = _labels(_draw_all(ctx))
    assert any("No capture" in t for t in labels)
    assert any("Nothing to apply" in t for t in labels)
    assert bpy.ops.humanmodel.load_sample() == {"FINISHED"}
    assert bpy.ops.humanmodel.build() == {"FINISHED"}
    labels = _labels(_draw_all(ctx))
    assert any(t.startswith("silhouette_contour_diff_px") for t in labels)
    assert any(t.startswith("reshape:") for t in labels)
    assert bpy.ops.humanmodel.apply() == {"FINISHED"}
    _draw_all(ctx)
    body, _ = template_objects
    ctx.view_layer.objects.active = body
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        labels = _labels(_draw_all(ctx))
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
    assert any("Object Mode" in t for t in labels)


def test_reset_parameters_restores_defaults(scene):
    from humanmodel_addon.core.pipeline import PipelineParams

    params = scene.humanmodel.params
    params.trimap_window = 11
    params.sigma_c = 0.5
    assert params.to_params().silhouette.trimap_window == 11
    assert bpy.ops.humanmodel.reset_params() == {"FINISHED"}
    assert params.to_params() == PipelineParams()
