"""Apply writes the participant at real size, standing on the rig's floor; Keep Template Size keeps the template's."""
import json
import os
import pathlib

import bpy
import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[2]
os.environ.setdefault("HUMANMODEL_CACHE_DIR", str(REPO / ".cache" / "encodings"))

from humanmodel_addon.blender import armature_io, mesh_io, model_io, runtime, template_io  # noqa: E402
from humanmodel_addon.core.measurements import foot_vertices  # noqa: E402


def _armature_space(body, rig):
    """The applied body's vertices in the rig's armature space."""
    return armature_io.body_to_armature(body, rig, mesh_io.read_vertices(body.data).astype(np.float64))


def test_applied_model_has_the_measured_height_and_stands_on_the_floor(template_objects):
    body, rig = template_objects
    rig.location = (0.3, -0.2, 0.4)        # the rig's floor is its own Z = 0, wherever it stands
    body.location = (0.0, 0.0, 0.0)
    bpy.context.view_layer.update()
    assert bpy.ops.humanmodel.load_sample() == {"FINISHED"}
    assert bpy.ops.humanmodel.build() == {"FINISHED"}
    st = runtime.state(bpy.context.scene)
    template = st.scene_template.template
    assert bpy.ops.humanmodel.apply() == {"FINISHED"}
    (body,) = template_io.find_tagged(bpy.context.scene.objects, template_io.ROLE_BODY)
    (rig,) = template_io.find_tagged(bpy.context.scene.objects, template_io.ROLE_RIG)
    v = _armature_space(body, rig)
    feet = foot_vertices(template)
    assert abs(v[feet, 2].min()) < 0.002, v[feet, 2].min()
    height = v[:, 2].max() - v[feet, 2].min()
    assert abs(height - st.result.measurements["height"]) < 0.005, (height, st.result.measurements["height"])
    template_height = np.ptp(template.vertices[:, 2])
    # the participant's size: the scale, with the color camera's focal error undone across the view
    seen = st.result.vertices @ np.asarray(st.result.stretch).T
    assert abs(height / np.ptp(seen[:, 2]) - st.result.scale) < 0.01
    meta = json.loads(body.data[model_io.PROP_META])
    assert meta["scale"] == st.result.scale and meta["real_scale"] == st.result.scale
    assert abs(st.result.scale - 1.0) > 0.01 or abs(height - template_height) < 0.01

    bpy.context.scene.humanmodel.keep_template_size = True
    assert bpy.ops.humanmodel.apply() == {"FINISHED"}
    (body,) = template_io.find_tagged(bpy.context.scene.objects, template_io.ROLE_BODY)
    (rig,) = template_io.find_tagged(bpy.context.scene.objects, template_io.ROLE_RIG)
    v = _armature_space(body, rig)
    assert abs(v[feet, 2].min()) < 0.002
    assert abs((v[:, 2].max() - v[feet, 2].min()) - np.ptp(st.result.vertices[:, 2])) < 0.002
    meta = json.loads(body.data[model_io.PROP_META])
    assert meta["scale"] == 1.0 and meta["real_scale"] == st.result.scale
