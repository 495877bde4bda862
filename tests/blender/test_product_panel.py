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
            if name == "panel":
                return _Layout(self.log), _Layout(self.log)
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
    assert any(t.startswith("decoding:") for t in labels)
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
    params.texture_retouch = False
    params.texture_margin_px = 3
    assert params.to_params().silhouette.trimap_window == 11
    assert not params.to_params().texture.retouch and params.to_params().texture.margin_px == 3
    assert bpy.ops.humanmodel.reset_params() == {"FINISHED"}
    assert params.to_params() == PipelineParams()


def test_refusal_stays_in_the_panel_until_the_next_success(template_objects):
    import pytest

    from humanmodel_addon.blender import runtime

    ctx = bpy.context
    assert bpy.ops.humanmodel.load_sample() == {"FINISHED"}
    with pytest.raises(RuntimeError, match="Nothing to apply"):
        bpy.ops.humanmodel.apply()
    labels = " ".join(_labels(_draw_all(ctx)))
    assert "Nothing to apply" in labels and "refused" in ctx.scene.humanmodel.status
    assert bpy.ops.humanmodel.load_sample() == {"FINISHED"}
    assert runtime.state(ctx.scene).refusal == ""
    assert "Capture loaded" in ctx.scene.humanmodel.status


def test_check_template_keeps_every_row_on_screen_and_cache_clears(template_objects, tmp_path, monkeypatch):
    from humanmodel_addon.blender import runtime, user_template

    monkeypatch.setenv("HUMANMODEL_CACHE_DIR", str(tmp_path))
    ctx = bpy.context
    assert bpy.ops.humanmodel.clear_template_cache() == {"FINISHED"}  # also forgets it in memory
    assert bpy.ops.humanmodel.check_template() == {"FINISHED"}
    rows = runtime.state(ctx.scene).check
    levels = dict((text.split(":")[0], level) for level, text in rows)
    assert {"Mesh", "Weights", "Bone names", "Pose", "Bone rules", "Cached data"} <= set(levels)
    assert all(level == user_template.CHECK_OK for level in levels.values()), rows
    labels = " ".join(_labels(_draw_all(ctx)))
    assert "all 20 joints mapped" in labels and "Cached data: none yet" in labels

    st = user_template.read_scene_template(ctx)
    folder = user_template.cache_folder(st, tmp_path)
    folder.mkdir(parents=True)
    (folder / "anchors.npz").write_bytes(b"x" * 1000)
    assert bpy.ops.humanmodel.clear_template_cache() == {"FINISHED"}
    assert not folder.exists() and "0.0 MB" in ctx.scene.humanmodel.status
