"""The product as a user drives it: load a capture, build, apply in place, undo, reset, bad input.

Operators that refuse report an ERROR; called from Python, ``bpy.ops`` turns
that report into a RuntimeError carrying the message (the operator itself
returned ``{'CANCELLED'}``), so refusals are asserted with ``pytest.raises``.
"""
import dataclasses
import os
import pathlib
import shutil
import types

import bpy
import numpy as np
import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
os.environ.setdefault("HUMANMODEL_CACHE_DIR", str(REPO / ".cache" / "encodings"))

from humanmodel_addon.blender import (image_io, mesh_io, model_io, runtime, template_io,  # noqa: E402
                                      user_template)
from humanmodel_addon.core import stage_images  # noqa: E402
from humanmodel_addon.core.capture_formats import SAMPLE_CAPTURE  # noqa: E402
from humanmodel_addon.core.template import evaluate_rules  # noqa: E402


def _snapshot(body, rig):
    """Everything Apply must leave exactly as it was."""
    mesh = body.data
    groups = [g.name for g in body.vertex_groups]
    weights = sorted((v.index, g.group, g.weight) for v in mesh.vertices for g in v.groups)
    uvs = {layer.name: mesh_io.read_uv(layer, len(mesh.loops)).copy() for layer in mesh.uv_layers}
    mods = [(m.name, m.type, getattr(m, "object", None) and m.object.name) for m in body.modifiers]
    props = {o.name: {k: str(o[k]) for k in o.keys()} for o in (body, rig)}
    slots = [(slot.link, slot.material and slot.material.name) for slot in body.material_slots]
    return groups, weights, uvs, mods, props, [m.name for m in mesh.materials], slots


def _build(scene):
    assert bpy.ops.humanmodel.load_sample() == {"FINISHED"}
    assert bpy.ops.humanmodel.build() == {"FINISHED"}
    st = runtime.state(scene)
    assert st.result is not None
    return st


def _objects(scene=None):
    scene = bpy.context.scene  # after an undo, older Scene references are gone
    (body,) = template_io.find_tagged(scene.objects, template_io.ROLE_BODY)
    (rig,) = template_io.find_tagged(scene.objects, template_io.ROLE_RIG)
    return body, rig


def _add_smile(body):
    """A user shape key: a basis and one key moving some vertices."""
    body.shape_key_add(name="Basis", from_mix=False)
    key = body.shape_key_add(name="Smile", from_mix=False)
    co = mesh_io.read_key(key)
    co[:500] += np.array([0.0, -0.01, 0.005], np.float32)
    mesh_io.write_key(key, co)
    return key


def test_apply_keeps_everything_but_the_shape(template_objects):
    body, rig = template_objects
    scene = bpy.context.scene
    body["artist_note"] = "keep me"
    _add_smile(body)
    basis0 = mesh_io.read_key(body.data.shape_keys.key_blocks["Basis"]).copy()
    smile_offset = mesh_io.read_key(body.data.shape_keys.key_blocks["Smile"]) - basis0
    before = _snapshot(body, rig)
    n_keys = len(body.data.shape_keys.key_blocks)

    st = _build(scene)
    assert bpy.ops.humanmodel.apply() == {"FINISHED"}
    body, rig = _objects(scene)
    after = _snapshot(body, rig)
    groups, weights, uvs, mods, props, materials, _ = before
    assert after[0] == groups and after[1] == weights  # names and weights, exactly
    for name, uv in uvs.items():
        assert np.array_equal(after[2][name], uv), name
    assert model_io.CAMERA_UV in after[2]
    assert after[3] == mods and after[4] == props
    assert after[5][:len(materials)] == materials and model_io.MATERIAL in after[5][-1]

    keys = body.data.shape_keys.key_blocks
    assert len(keys) == n_keys + 1
    new = np.asarray(model_io.sized_result(body, rig, st.scene_template, st.result).vertices, np.float32)
    assert np.array_equal(mesh_io.read_vertices(body.data).astype(np.float32), new)
    assert np.array_equal(mesh_io.read_key(keys["Basis"]), new)
    assert np.abs((mesh_io.read_key(keys["Smile"]) - new) - smile_offset).max() < 1e-6
    assert np.array_equal(mesh_io.read_key(keys[model_io.TEMPLATE_KEY]), basis0)

    # the rig is the bone rules over the new vertices
    bones, offsets, indices, w = template_io.rules_from_object(body)
    ends = evaluate_rules(offsets, indices, w, mesh_io.read_vertices(body.data))
    for b, name in enumerate(bones):
        assert np.abs(np.array(rig.data.bones[name].head_local) - ends[2 * b]).max() < 1e-5, name
        assert np.abs(np.array(rig.data.bones[name].tail_local) - ends[2 * b + 1]).max() < 1e-5, name


def test_armature_still_deforms_the_new_body(template_objects):
    scene = bpy.context.scene
    _build(scene)
    assert bpy.ops.humanmodel.apply() == {"FINISHED"}
    body, rig = _objects(scene)
    rest = mesh_io.read_evaluated_vertices(body)
    assert np.abs(rest - mesh_io.read_vertices(body.data)).max() < 1e-5  # rest pose = the new shape
    pb = rig.pose.bones["lowerarm_l"]
    pb.rotation_mode = "XYZ"
    pb.rotation_euler = (0.8, 0.0, 0.0)
    moved = np.linalg.norm(mesh_io.read_evaluated_vertices(body) - rest, axis=1)
    hand = body.vertex_groups["hand_l"].index
    ids = [v.index for v in body.data.vertices if any(g.group == hand and g.weight > 0.5 for g in v.groups)]
    assert moved[ids].min() > 0.02 and moved[rest[:, 0] < -0.2].max() < 1e-6


def test_reset_and_undo_restore_exactly(template_objects):
    body, rig = template_objects
    scene = bpy.context.scene
    _add_smile(body)
    digest = template_io.content_digest(body, rig)
    bpy.ops.ed.undo_push(message="user edits")
    _build(scene)
    assert bpy.ops.humanmodel.apply() == {"FINISHED"}
    body, rig = _objects(scene)
    assert template_io.content_digest(body, rig) != digest
    assert bpy.ops.humanmodel.reset() == {"FINISHED"}
    body, rig = _objects(scene)
    assert template_io.content_digest(body, rig) == digest
    assert model_io.PROP_META not in body.data and model_io.PROP_BONES not in rig.data
    assert not bpy.data.materials.get(model_io.MATERIAL)

    # Applying twice resets in between. Undo: the bpy module does not push an undo step after an operator
    # called from Python (Blender's window manager does so for every UNDO operator run from the UI), so the
    # test pushes exactly that step after each operator, then undoes one step at a time.
    assert bpy.ops.humanmodel.apply() == {"FINISHED"}
    bpy.ops.ed.undo_push(message="Apply to Template")
    assert bpy.ops.humanmodel.apply() == {"FINISHED"}
    bpy.ops.ed.undo_push(message="Apply to Template")
    body, rig = _objects(scene)
    assert len(body.data.shape_keys.key_blocks) == 3
    second = template_io.content_digest(body, rig)
    assert bpy.ops.ed.undo() == {"FINISHED"}
    body, rig = _objects(scene)
    assert model_io.is_applied(body)  # back to after the first apply
    assert bpy.ops.ed.undo() == {"FINISHED"}
    body, rig = _objects(scene)
    assert template_io.content_digest(body, rig) == digest and not model_io.is_applied(body)
    assert bpy.ops.ed.redo() == {"FINISHED"}
    assert bpy.ops.ed.redo() == {"FINISHED"}
    body, rig = _objects(scene)
    assert template_io.content_digest(body, rig) == second


def _refused(op, match, **kw):
    with pytest.raises(RuntimeError, match=match):
        op(**kw)


def test_bad_input_cancels_and_changes_nothing(template_objects, tmp_path):
    body, rig = template_objects
    scene = bpy.context.scene
    digest = template_io.content_digest(body, rig)
    _refused(bpy.ops.humanmodel.build, "No capture")
    _refused(bpy.ops.humanmodel.apply, "Nothing to apply")
    _refused(bpy.ops.humanmodel.reset, "no HumanModel result")

    corrupt = tmp_path / "corrupt"
    shutil.copytree(SAMPLE_CAPTURE, corrupt)
    data = (corrupt / "color.png").read_bytes()
    (corrupt / "color.png").write_bytes(data[: len(data) // 3])
    _refused(bpy.ops.humanmodel.import_capture, "Cannot load corrupt", directory=str(corrupt))
    assert runtime.state(scene).capture is None and scene.humanmodel.capture_path == ""
    _refused(bpy.ops.humanmodel.import_capture, "not a capture folder", directory=str(tmp_path))

    assert bpy.ops.humanmodel.load_sample() == {"FINISHED"}
    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.active_object
    cube.vertex_groups.new(name="Bone")
    cube_digest = template_io.content_digest(cube)
    scene.humanmodel.template_body = cube
    _refused(bpy.ops.humanmodel.build, "no Armature modifier")
    assert template_io.content_digest(cube) == cube_digest
    scene.humanmodel.template_body = None

    bpy.context.view_layer.objects.active = body
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        _refused(bpy.ops.humanmodel.build, "Object Mode")
        _refused(bpy.ops.humanmodel.apply, "Object Mode")
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
    assert runtime.state(scene).result is None
    assert template_io.content_digest(body, rig) == digest


def test_invoke_in_background_runs_synchronously_and_makes_previews(template_objects):
    scene = bpy.context.scene
    body, rig = template_objects
    digest = template_io.content_digest(body, rig)
    assert bpy.ops.humanmodel.load_sample() == {"FINISHED"}
    assert bpy.ops.humanmodel.build("INVOKE_DEFAULT") == {"FINISHED"}
    st = runtime.state(scene)
    assert st.result is not None and set(st.result.timings) >= {"prepare", "silhouette", "decoding", "rig"}
    assert template_io.content_digest(body, rig) == digest  # building alone changes nothing
    trimap = bpy.data.images["HumanModel Trimap"]
    assert tuple(trimap.size) == (640, 480)
    core = st.result.silhouette.trimap
    back = image_io.array_from_image(trimap)
    assert np.array_equal(np.round(back[:, :, 0] * 255).astype(np.uint8), core)  # rows flipped both ways
    for name in ("HumanModel Alpha", "HumanModel Contour", "HumanModel Matches"):
        assert name in bpy.data.images


def test_image_io_flips_rows_once(scene):
    img = np.zeros((4, 3, 3), np.uint8)
    img[0] = 255  # the top row, in the core's convention
    b = image_io.image_from_array("flip test", img)
    px = np.empty(4 * 3 * 4, np.float32)
    b.pixels.foreach_get(px)
    px = px.reshape(4, 3, 4)
    assert px[-1, :, :3].min() == 1.0 and px[0, :, :3].max() == 0.0  # Blender's last row is the top


def test_image_io_packed_image_is_the_generated_one_packed(scene):
    # A packed 8-bit image is made from an OpenCV PNG: the same pixels and state as pack() of the float buffer.
    rng = np.random.default_rng(6)
    for channels in (3, 4):
        img = rng.integers(0, 256, (9, 7, channels), dtype=np.uint8)
        fast = image_io.image_from_array("packed fast", img, pack=True, replace=False)
        plain = image_io.image_from_array("packed plain", image_io.BlenderPixels(img), pack=True, replace=False)
        assert fast.packed_file is not None and fast.source == plain.source == "FILE" and not fast.is_dirty
        assert tuple(fast.size) == (7, 9) and fast.packed_file.data[:4] == b"\x89PNG"
        np.testing.assert_array_equal(image_io.array_from_image(fast), image_io.array_from_image(plain))
        bpy.data.images.remove(fast)
        bpy.data.images.remove(plain)


def test_apply_with_baked_texture(template_objects):
    scene = bpy.context.scene
    st = _build(scene)
    n = len(st.result.vertices)
    rng = np.random.default_rng(0)
    atlas = rng.integers(0, 256, (64, 64, 3), dtype=np.uint8)
    camera_uv = rng.random((n, 2))
    png = stage_images.png_bytes(atlas)   # a result's atlas_png: packed as it is, not encoded again
    fake = types.SimpleNamespace(camera_uv=camera_uv, visible=np.ones(n, bool), atlas=atlas, atlas_png=png)
    st.result = dataclasses.replace(st.result, texture=fake)
    assert bpy.ops.humanmodel.apply() == {"FINISHED"}
    body, _ = _objects(scene)
    mat = body.data.materials[-1]
    tex = next(nd for nd in mat.node_tree.nodes if nd.type == "TEX_IMAGE")
    assert tex.image.packed_file is not None and tuple(tex.image.size) == (64, 64)
    assert tex.image.packed_file.size == len(png)
    back = np.round(image_io.array_from_image(tex.image)[:, :, :3] * 255).astype(np.uint8)
    assert np.array_equal(back, atlas)
    uv_node = next(nd for nd in mat.node_tree.nodes if nd.type == "UVMAP")
    assert uv_node.uv_map == "UVMap"
    _, loops = mesh_io.read_faces(body.data)
    cam = mesh_io.read_uv(body.data.uv_layers[model_io.CAMERA_UV], len(loops))
    assert np.abs(cam - camera_uv[loops]).max() < 1e-6


def _mixamo_copy(body, rig):
    """The template as a user's own Mixamo-named rig: no HumanModel tags, rules or mapping."""
    names = {"pelvis": "Hips", "spine_02": "Spine1", "neck_01": "Neck", "head": "Head", "upperarm_l": "LeftArm",
             "lowerarm_l": "LeftForeArm", "hand_l": "LeftHand", "middle_01_l": "LeftHandMiddle1",
             "thigh_l": "LeftUpLeg", "calf_l": "LeftLeg", "foot_l": "LeftFoot", "ball_l": "LeftToeBase"}
    names.update({k[:-2] + "_r": v.replace("Left", "Right") for k, v in names.items() if k.endswith("_l")})
    for bone in list(rig.data.bones):
        bone.name = "mixamorig:" + names.get(bone.name, bone.name)
    for o in (body, rig):
        for k in list(o.keys()):
            if k.startswith("humanmodel_"):
                del o[k]


def test_users_own_rig_is_prepared_and_refit(template_objects):
    body, rig = template_objects
    scene = bpy.context.scene
    _mixamo_copy(body, rig)
    assert "mixamorig:LeftHand" in body.vertex_groups  # the rename carried the weights along
    bpy.context.view_layer.objects.active = body
    st = _build(scene)
    assert st.scene_template.user.convention == "mixamo" and st.scene_template.user.rules_derived
    assert bpy.ops.humanmodel.apply() == {"FINISHED"}
    b = st.scene_template.template.bone_names.index("hand_l")
    head = np.array(rig.data.bones["mixamorig:LeftHand"].head_local)
    sized = model_io.sized_result(body, rig, st.scene_template, st.result)   # at the participant's size
    assert np.abs(head - sized.bone_heads[b]).max() < 1e-5
    assert bpy.ops.humanmodel.reset() == {"FINISHED"}
    assert user_template.why_not_template(bpy.context, body) == ""


def _data_names():
    return {attr: sorted(b.name for b in getattr(bpy.data, attr)) for attr in dir(bpy.data)
            if isinstance(getattr(bpy.data, attr, None), bpy.types.bpy_prop_collection)
            and attr not in ("window_managers", "screens", "workspaces")}


def test_apply_then_reset_leaves_bpy_data_as_it_was(template_objects):
    scene = bpy.context.scene
    st = _build(scene)
    n = len(st.result.vertices)
    fake = types.SimpleNamespace(camera_uv=np.zeros((n, 2)), visible=np.ones(n, bool),
                                 atlas=np.zeros((16, 16, 3), np.uint8))
    st.result = dataclasses.replace(st.result, texture=fake)
    before = _data_names()
    body, rig = _objects(scene)
    digest = template_io.content_digest(body, rig)
    slots = [slot.material for slot in body.material_slots]
    assert bpy.ops.humanmodel.apply() == {"FINISHED"}
    assert bpy.ops.humanmodel.apply() == {"FINISHED"}  # again: the first image and material are replaced
    assert sum(1 for i in bpy.data.images if i.name.startswith(model_io.TEXTURE_IMAGE)) == 1
    body, rig = _objects(scene)
    mat = body.data.materials[-1]  # the second apply's material and image have the first's names, no ".001"
    assert mat.name == model_io.MATERIAL and model_io._material_image(mat).name == model_io.TEXTURE_IMAGE
    assert bpy.ops.humanmodel.apply() == {"FINISHED"}
    assert [m.name for m in bpy.data.materials if m.name.startswith(model_io.MATERIAL)] == [model_io.MATERIAL]
    assert bpy.ops.humanmodel.reset() == {"FINISHED"}
    body, rig = _objects(scene)
    assert _data_names() == before  # no image, material, shape-key block or UV map left behind
    assert template_io.content_digest(body, rig) == digest
    assert [slot.material for slot in body.material_slots] == slots  # no empty slot left on the object


def test_hidden_rig_applies_and_stays_hidden(template_objects):
    body, rig = template_objects
    rig.hide_viewport = True
    rig.hide_set(True)
    _build(bpy.context.scene)
    assert bpy.ops.humanmodel.apply() == {"FINISHED"}
    assert rig.hide_viewport and rig.hide_get()
    assert bpy.ops.humanmodel.reset() == {"FINISHED"}
    assert rig.hide_viewport and rig.hide_get()


def test_topology_change_after_apply_is_explained_and_reset_restores(template_objects):
    import bmesh

    body, rig = template_objects
    scene = bpy.context.scene
    original = mesh_io.read_vertices(body.data)
    bones = {b.name: (tuple(b.head_local), tuple(b.tail_local)) for b in rig.data.bones}
    _build(scene)
    assert bpy.ops.humanmodel.apply() == {"FINISHED"}
    body, rig = _objects(scene)
    bm = bmesh.new()
    bm.from_mesh(body.data)
    bm.verts.ensure_lookup_table()
    doomed = [bm.verts[i] for i in range(0, 40)]
    bmesh.ops.delete(bm, geom=doomed, context="VERTS")
    bm.to_mesh(body.data)
    bm.free()
    kept = np.ones(len(original), bool)
    kept[:40] = False
    _refused(bpy.ops.humanmodel.build, r"vertices were added or deleted since.*Reset to Template")
    _refused(bpy.ops.humanmodel.apply, r"vertices were added or deleted since")
    assert bpy.ops.humanmodel.reset() == {"FINISHED"}
    body, rig = _objects(scene)
    assert np.abs(mesh_io.read_vertices(body.data) - original[kept]).max() < 1e-6
    assert body.data.shape_keys is None and not model_io.is_applied(body)
    assert {b.name: (tuple(b.head_local), tuple(b.tail_local)) for b in rig.data.bones} == bones


def test_failed_apply_leaves_no_empty_material_slot(template_objects, monkeypatch):
    """A body without materials: the apply's material slot is added, then a later write fails and the apply is
    taken back; the object has no slot left (``mesh.materials.pop`` alone would leave it an empty one)."""
    body, rig = template_objects
    scene = bpy.context.scene
    assert len(body.material_slots) == 0
    st = _build(scene)
    n = len(st.result.vertices)
    fake = types.SimpleNamespace(camera_uv=np.zeros((n, 2)), visible=np.ones(n, bool),
                                 atlas=np.zeros((16, 16, 3), np.uint8))
    st.result = dataclasses.replace(st.result, texture=fake)
    real = model_io._set_prop

    def failing(journal, block, key, value):
        if key == model_io.PROP_META:
            raise RuntimeError("injected fault")
        return real(journal, block, key, value)
    monkeypatch.setattr(model_io, "_set_prop", failing)
    _refused(bpy.ops.humanmodel.apply, "nothing was changed")
    body, rig = _objects(scene)
    assert len(body.material_slots) == 0 and len(body.data.materials) == 0


def test_build_without_a_template_says_so_not_that_the_cube_has_no_rig(scene):
    """A new user's first try: Blender's default cube is active and no template was added."""
    bpy.ops.mesh.primitive_cube_add()
    assert bpy.ops.humanmodel.load_sample() == {"FINISHED"}
    _refused(bpy.ops.humanmodel.build, r"No template: add the shipped template, or select your rigged mesh "
                                       r"\(the active object 'Cube' has no rig\)")
    bpy.context.scene.humanmodel.template_body = bpy.context.active_object  # picked on purpose: about the mesh
    _refused(bpy.ops.humanmodel.build, r"'Cube' has no Armature modifier")
