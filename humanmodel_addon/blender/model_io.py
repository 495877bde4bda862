"""Writing a pipeline result into the user's template in place, and taking it back out.

Apply (one undo step, see ``HUMANMODEL_OT_apply``) is a transaction:

1. :func:`plan_apply` runs every check that can fail -- the objects can be
   edited (not linked, in the view layer, the rig's edit mode reachable), the
   vertex count and bones match the build, the texture pixels are an image,
   the UV-map limit -- and computes everything to write, without writing;
2. :func:`write_apply` writes, registering how to take back each write in a
   :class:`Journal`; if any write fails, everything written is taken back
   (the mesh, keys, rig, UV maps, materials, images and properties exactly as
   before) and a :class:`~..core.errors.HumanModelError` says what failed.

What is written:

* positions: ``foreach_set("co")``; with shape keys, the basis takes the new
  shape and every other key keeps its offset from the basis (``key - basis``),
  so a smile stays a smile on the new body; one key, ``HumanModel Template``,
  holds the original shape (relative to the new basis, value 0) to compare and
  blend, and to reset from;
* the rig's rest pose: each bone's head and tail from the template's bone
  rules over the new vertices (rolls kept), so the Armature modifier deforms
  the new body with the unchanged weights;
* a material ``HumanModel Texture`` (the baked atlas on the template's UV map,
  or -- without a texture stage -- the capture's color image on the
  camera-projection UV layer ``HumanModel Camera``) and that UV layer.

Vertex groups, weights, the existing UV maps, materials and face
assignments, modifiers and the objects' custom properties are not touched.
Applying again over an applied mesh overwrites in place (the original stays
the one stored by the first apply).

What Reset needs is stored on the *data* blocks, not the objects (so the
objects' custom properties stay exactly the user's): on the mesh,
``humanmodel_original`` (JSON: what was added) and ``humanmodel_original_co``
(every shape key's original coordinates, or the vertices', float32 values
held exactly); on the armature, ``humanmodel_original_bones`` (rest heads and
tails, armature space). :func:`reset_model` restores exactly from those; when
they do not fit the mesh any more (vertices deleted or added since, the
properties removed), it restores the shape from the ``HumanModel Template``
shape key, which Blender keeps consistent with every mesh edit.
"""
from __future__ import annotations

import dataclasses
import json
import logging

import bpy
import numpy as np

from ..core import camera
from ..core.errors import HumanModelError
from ..core.measurements import foot_vertices, model_at_size
from . import armature_io, image_io, mesh_io

log = logging.getLogger(__name__)

PROP_META = "humanmodel_original"
PROP_CO = "humanmodel_original_co"
PROP_BONES = "humanmodel_original_bones"
PROP_FACES = "humanmodel_original_face_materials"
TEMPLATE_KEY = "HumanModel Template"
MATERIAL = "HumanModel Texture"
TEXTURE_IMAGE = "HumanModel Texture"
CAMERA_IMAGE = "HumanModel Capture Color"
CAMERA_UV = "HumanModel Camera"
MAX_UV_LAYERS = 8


def _template_key(mesh: bpy.types.Mesh):
    keys = mesh.shape_keys
    return keys.key_blocks.get(TEMPLATE_KEY) if keys is not None else None


def is_applied(body: bpy.types.Object) -> bool:
    """True when ``body`` holds a HumanModel result (stored originals, or at least the template shape key)."""
    return PROP_META in body.data or _template_key(body.data) is not None


def _meta(mesh: bpy.types.Mesh) -> dict | None:
    try:
        meta = json.loads(mesh[PROP_META])
    except (KeyError, TypeError, ValueError):
        return None
    return meta if isinstance(meta, dict) else None


def _stored_co(mesh: bpy.types.Mesh) -> np.ndarray | None:
    """Stored original coordinates (K, V, 3) float32, or None when missing or made for another vertex count."""
    raw = mesh.get(PROP_CO)
    if raw is None:
        return None
    co = np.asarray(raw, np.float32).ravel()
    n = len(mesh.vertices)
    if n == 0 or co.size == 0 or co.size % (3 * n):
        return None
    return co.reshape(-1, n, 3)


def topology_changed(body: bpy.types.Object) -> str:
    """Why the stored originals no longer fit ``body``'s mesh (vertices added or deleted since Apply), or ''."""
    mesh = body.data
    if PROP_META not in mesh:
        return ""
    meta = _meta(mesh) or {}
    then = meta.get("n_vertices")
    now = len(mesh.vertices)
    if _stored_co(mesh) is not None and (then is None or then == now):
        return ""
    then_text = f"{then} vertices" if then else "another vertex count"
    return (f"{body.name!r} has {now} vertices but had {then_text} when the result was applied (vertices were "
            f"added or deleted since): Reset to Template restores the original shape from the shape key "
            f"{TEMPLATE_KEY!r}, then build again")


def stored_original(body: bpy.types.Object, rig: bpy.types.Object | None) -> dict | None:
    """The template shape stored by the last apply: vertices (V, 3) float64, rest bones (armature space).

    Raises
    ------
    HumanModelError
        When the mesh's topology changed since the apply (:func:`topology_changed`).
    """
    mesh = body.data
    if PROP_META not in mesh:
        return None
    why = topology_changed(body)
    if why:
        raise HumanModelError(why)
    co = _stored_co(mesh)
    out = {"meta": _meta(mesh) or {}, "co": co, "vertices": co[0].astype(np.float64)}
    bones = _stored_bones(rig)
    if bones is not None:
        out["heads_local"], out["tails_local"] = bones
    return out


def _stored_bones(rig):
    if rig is None or PROP_BONES not in rig.data:
        return None
    b = np.asarray(rig.data[PROP_BONES], np.float32).ravel()
    n = len(rig.data.bones)
    if b.size != 6 * n:
        return None
    b = b.reshape(2, n, 3)
    return b[0], b[1]


def _camera_uv(vertices_cam: np.ndarray, capture) -> np.ndarray:
    """Per-vertex UVs of the color image, in the core's one UV convention (``camera.pixels_to_uv``)."""
    k = capture.calibration.color
    xy = camera.project_points(vertices_cam, k.matrix(), k.distortion)
    return camera.pixels_to_uv(xy, k.width, k.height)


def _material(image: bpy.types.Image, uv_map: str) -> bpy.types.Material:
    mat = bpy.data.materials.new(MATERIAL)
    if bpy.app.version < (5, 0, 0):  # 5.0+ materials always have their node tree (use_nodes is deprecated)
        mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    bsdf = next(n for n in nodes if n.type == "BSDF_PRINCIPLED")
    tex = nodes.new("ShaderNodeTexImage")
    tex.image = image
    tex.location = (-400, 300)
    uv = nodes.new("ShaderNodeUVMap")
    uv.uv_map = uv_map
    uv.location = (-650, 300)
    links.new(uv.outputs["UV"], tex.inputs["Vector"])
    links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    return mat


def _material_image(mat) -> bpy.types.Image | None:
    if mat is None or mat.node_tree is None:
        return None
    tex = next((n for n in mat.node_tree.nodes if n.type == "TEX_IMAGE"), None)
    return None if tex is None else tex.image


# --------------------------------------------------------------------------------------------------
# checks (no writes)


def _editable(id_block) -> bool:
    return bool(getattr(id_block, "is_editable", id_block.library is None)) and id_block.library is None


def _in_view_layer(obj, view_layer) -> bool:
    """Whether ``obj`` is in a collection the view layer includes (read from the collections, so also right
    before Blender has synced the view layer's object list, e.g. just after linking in a script)."""
    def included(layer_collection):
        if layer_collection.exclude:
            return
        yield layer_collection.collection
        for child in layer_collection.children:
            yield from included(child)
    cols = set(included(view_layer.layer_collection))
    return any(c in cols for c in obj.users_collection)


def why_not_writable(body: bpy.types.Object, rig: bpy.types.Object | None, view_layer) -> str:
    """Why Apply or Reset could not write ``body`` and ``rig`` (checked before anything is written), or ''."""
    for what, obj in (("mesh", body), ("rig", rig)):
        if obj is None:
            continue
        for block in (obj, obj.data):
            if not _editable(block):
                return (f"the {what} {obj.name!r} is linked from another file and cannot be changed here: "
                        "make it local (Object > Relations > Make Local) first")
    if rig is not None:
        if not _in_view_layer(rig, view_layer):
            return (f"the rig {rig.name!r} is not in the view layer (its collection is excluded): tick its "
                    "collection's checkbox in the Outliner, then try again")
        if rig.mode != "OBJECT" or body.mode != "OBJECT":
            return "Switch to Object Mode first (the mesh and rig cannot be changed in Edit or Pose Mode)"
    return ""


def _image_pixels(pixels, what: str) -> np.ndarray:
    a = np.asarray(pixels)
    if a.ndim not in (2, 3) or a.shape[0] < 1 or a.shape[1] < 1 or (a.ndim == 3 and a.shape[2] not in (3, 4)):
        raise HumanModelError(f"the {what} is not an image (shape {a.shape}); build again")
    if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        raise HumanModelError(f"the {what} holds invalid pixel values; build again")
    return a


@dataclasses.dataclass
class ApplyPlan:
    """Everything an Apply writes, computed and checked before the first write.

    Attributes
    ----------
    body, rig : bpy.types.Object
    vertices : (V, 3) float32
        New vertex positions, body object space.
    bone_names : list of str
        The rig's bones, in the order of ``heads_local``/``tails_local``.
    heads_local, tails_local : (B, 3) float64
        New rest bone ends, armature space.
    camera_uv : (L, 2) float32 or None
        Per-corner UVs of the camera-projection layer, None when not added.
    image_name : str, image_pixels : ndarray or None
        The material's image (row 0 = top), None for no material.
    image_png : bytes or None
        ``image_pixels`` already encoded as a PNG (the baked texture's ``atlas_png``), packed as it is.
    uv_map : str
        The UV map the material reads.
    assign_faces : bool
        True: every face shows the new material (the faces' own material slots are stored for Reset);
        False: the material is only added as a slot (the user's materials stay on the faces).
    warnings : list of str
    scale, real_scale : float
        The scale written (1 with Keep Template Size) and the participant's size over the template's; both are
        stored in the mesh's ``humanmodel_original`` metadata.
    """

    body: bpy.types.Object
    rig: bpy.types.Object
    vertices: np.ndarray
    bone_names: list
    heads_local: np.ndarray
    tails_local: np.ndarray
    camera_uv: np.ndarray | None
    image_name: str
    image_pixels: np.ndarray | None
    uv_map: str
    warnings: list
    assign_faces: bool = True
    scale: float = 1.0
    real_scale: float = 1.0
    image_png: bytes | None = None


def _from_template(scene_template):
    """Template-space points -> the body's object space (the inverse of ``SceneTemplate.to_template``)."""
    m = np.asarray(getattr(scene_template, "to_template", np.eye(3)), np.float64)
    if (m == np.eye(3)).all():
        return lambda p: np.asarray(p, np.float64)
    inv = np.linalg.inv(m)
    return lambda p: np.asarray(p, np.float64) @ inv.T


def _rest_pose_result(scene_template, result) -> tuple:
    """The result's vertices and rig in the user's rest pose (template space).

    When the rig was fitted turned into the initial pose
    (``UserTemplate.pose``), the vertices go back by the inverse skinning
    transform and the bones are the rules (made in the rest pose) over them;
    otherwise they are the result's own.
    """
    pose = getattr(scene_template.user, "pose", None)
    if pose is None:
        return result.vertices, result.bone_heads, result.bone_tails
    from ..core.template import evaluate_rules

    t = scene_template.template
    rest = pose.to_rest(result.vertices)
    ends = evaluate_rules(t.rule_offsets, t.rule_indices, t.rule_weights, rest)
    return rest, ends[0::2], ends[1::2]


def sized_result(body: bpy.types.Object, rig: bpy.types.Object, scene_template, result, *,
                 keep_template_size: bool = False):
    """The rest-pose body and rig as Apply writes them, template space (``core.measurements.SizedModel``).

    At the participant's real size (``result.scale``), or the template's with
    ``keep_template_size``; lifted so the lowest foot vertex is on Z = 0 of the
    rig's armature space.
    """
    fitted, _, _ = _rest_pose_result(scene_template, result)
    m = np.eye(4)
    m[:3, :3] = np.linalg.inv(np.asarray(getattr(scene_template, "to_template", np.eye(3)), np.float64))
    template_to_armature = np.linalg.inv(armature_io.armature_to_body(body, rig)) @ m
    return model_at_size(scene_template.template, fitted, result.scale, feet=foot_vertices(scene_template.template),
                         keep_template_size=keep_template_size, body_to_floor=template_to_armature,
                         stretch=result.stretch)


def plan_apply(body: bpy.types.Object, rig: bpy.types.Object, scene_template, result, capture,
               view_layer=None, *, assign_faces: bool = True, keep_template_size: bool = False) -> ApplyPlan:
    """Check that ``result`` can be written into ``body`` and ``rig`` and compute what to write.

    The body is written at the participant's real size standing on the rig's
    floor, or at the template's size with ``keep_template_size``
    (:func:`sized_result`).

    Raises
    ------
    HumanModelError
        Saying what stops the apply; nothing has been written.
    """
    view_layer = bpy.context.view_layer if view_layer is None else view_layer
    why = why_not_writable(body, rig, view_layer)
    if why:
        raise HumanModelError(why)
    mesh = body.data
    why = topology_changed(body)
    if why:
        raise HumanModelError(why)
    n = len(mesh.vertices)
    from_template = _from_template(scene_template)
    sized = sized_result(body, rig, scene_template, result, keep_template_size=keep_template_size)
    fitted, bone_heads, bone_tails = sized.vertices, sized.bone_heads, sized.bone_tails
    new = np.asarray(from_template(fitted), np.float32)
    if new.shape != (n, 3):
        raise HumanModelError(f"the result has {len(new)} vertices but {body.name!r} has {n}; "
                              "build again for this template")
    if not np.all(np.isfinite(new)):
        raise HumanModelError("the result holds invalid vertex positions; build again")
    names = [b.name for b in rig.data.bones]
    if list(scene_template.user.rig_bone_names) != names:
        raise HumanModelError("the rig's bones changed since the build; build again")
    heads_local = armature_io.body_to_armature(body, rig, from_template(bone_heads))
    tails_local = armature_io.body_to_armature(body, rig, from_template(bone_tails))
    if heads_local.shape != (len(names), 3) or not np.all(np.isfinite([heads_local, tails_local])):
        raise HumanModelError("the result's rig does not fit the rig's bones; build again")
    warnings: list = []

    tex = result.texture
    camera_uv = getattr(tex, "camera_uv", None) if tex is not None else None
    if camera_uv is None and capture is not None:
        camera_uv = _camera_uv(result.reshape.placement.apply(result.vertices), capture)
    if camera_uv is not None:
        if mesh.uv_layers.get(CAMERA_UV) is None and len(mesh.uv_layers) >= MAX_UV_LAYERS:
            warnings.append(f"the mesh already has {MAX_UV_LAYERS} UV maps; the camera-projection UV map "
                            "was not added")
            camera_uv = None
        else:
            camera_uv = np.ascontiguousarray(mesh_io.loop_values(mesh, np.asarray(camera_uv)), np.float32)
    image_name, pixels, png, uv_map = "", None, None, ""
    if tex is not None and getattr(tex, "atlas", None) is not None and scene_template.uv_layer:
        image_name, pixels = TEXTURE_IMAGE, _image_pixels(tex.atlas, "baked texture")
        png = getattr(tex, "atlas_png", None)
        uv_map = scene_template.uv_layer
        if mesh.uv_layers.get(uv_map) is None:
            raise HumanModelError(f"the UV map {uv_map!r} the texture was baked for is gone; build again")
    elif capture is not None and camera_uv is not None:
        image_name, pixels = CAMERA_IMAGE, _image_pixels(capture.color, "capture's color image")
        uv_map = CAMERA_UV
        warnings.append("no baked texture (the texture stage is not available): the material shows the "
                        "capture's color image through the camera-projection UV map")
    return ApplyPlan(body=body, rig=rig, vertices=new, bone_names=names, heads_local=heads_local,
                     tails_local=tails_local, camera_uv=camera_uv, image_name=image_name, image_pixels=pixels,
                     uv_map=uv_map, warnings=warnings, assign_faces=assign_faces, scale=float(sized.scale),
                     real_scale=float(sized.real_scale), image_png=png)


# --------------------------------------------------------------------------------------------------
# the transaction


class Journal:
    """How to take back each write of an Apply or Reset in progress, newest last."""

    def __init__(self):
        self._undo: list = []
        self._commit: list = []

    def undo_with(self, fn) -> None:
        """Register ``fn()``, which takes back the write just made."""
        self._undo.append(fn)

    def on_commit(self, fn) -> None:
        """Register ``fn()`` to run only once every write has succeeded (e.g. removing a replaced image)."""
        self._commit.append(fn)

    def rollback(self) -> list:
        """Take back every write, newest first; returns the errors of steps that could not be taken back."""
        failed = []
        for fn in reversed(self._undo):
            try:
                fn()
            except Exception as err:  # keep taking back the others
                log.exception("taking back a write")
                failed.append(f"{type(err).__name__}: {err}")
        self._undo.clear()
        return failed

    def commit(self) -> None:
        for fn in self._commit:
            try:
                fn()
            except Exception:  # tidying only; the writes stand
                log.exception("finishing a write")
        self._undo.clear()
        self._commit.clear()


def _set_prop(journal: Journal, block, name: str, value) -> None:
    had, old = name in block, block.get(name)
    old = old.to_list() if hasattr(old, "to_list") else old

    def undo():
        if had:
            block[name] = old
        elif name in block:
            del block[name]
    journal.undo_with(undo)
    if value is None:
        if had:
            del block[name]
    else:
        block[name] = value


def _write_vertices(journal: Journal, mesh, co) -> None:
    old = mesh_io.read_vertices(mesh).astype(np.float32)
    journal.undo_with(lambda: mesh_io.write_vertices(mesh, old))  # first: a failing write may have begun
    mesh_io.write_vertices(mesh, co)


def _write_key(journal: Journal, key, co) -> None:
    old, mesh, name = mesh_io.read_key(key).copy(), key.id_data.user, key.name

    def undo():  # by name: a key removed and re-added meanwhile is another object (the old one is freed)
        k = mesh.shape_keys.key_blocks.get(name) if mesh.shape_keys is not None else None
        if k is not None:
            mesh_io.write_key(k, old)
    journal.undo_with(undo)
    mesh_io.write_key(key, co)


def _add_key(journal: Journal, body, name: str):
    mesh = body.data
    first = mesh.shape_keys is None
    key = body.shape_key_add(name=name, from_mix=False)
    kname = key.name

    def undo():
        keys = mesh.shape_keys
        if keys is None:
            return
        if first:
            _clear_keys(body)
        else:
            k = keys.key_blocks.get(kname)
            if k is not None:
                body.shape_key_remove(k)
    journal.undo_with(undo)
    return key


def _clear_keys(body) -> None:
    """Remove every shape key (Blender frees the Key data-block with them, so ``bpy.data`` is as before)."""
    body.shape_key_clear()


def _write_rest(journal: Journal, body, rig, names, heads_local, tails_local) -> None:
    old = armature_io.read_bones(body, rig)
    journal.undo_with(lambda: armature_io.write_rest(rig, list(old["names"]), old["heads_local"],
                                                     old["tails_local"]))
    armature_io.write_rest(rig, names, heads_local, tails_local)


def _removing_new(journal: Journal, collection) -> None:
    """Register removing every data-block that appears in ``collection`` from now on (e.g. ``bpy.data.images``)."""
    before = {b.as_pointer() for b in collection}

    def undo():
        for b in [b for b in collection if b.as_pointer() not in before]:
            collection.remove(b)
    journal.undo_with(undo)


def _new_image(journal: Journal, name: str, pixels, png: bytes | None = None) -> bpy.types.Image:
    _removing_new(journal, bpy.data.images)
    return image_io.image_from_array(name, pixels, pack=True, replace=False, png=png)


def _remove_id(collection, block) -> None:
    if block is not None and block.users == 0 and block.name in collection:
        collection.remove(block)


def _write_camera_uv(journal: Journal, mesh, uv: np.ndarray) -> None:
    active, render = mesh.uv_layers.active_index, _render_uv_index(mesh)
    layer = mesh.uv_layers.get(CAMERA_UV)
    if layer is None:
        layer = mesh.uv_layers.new(name=CAMERA_UV, do_init=False)
        if layer is None:
            raise HumanModelError("Blender refused a new UV map")

        def undo():
            existing = mesh.uv_layers.get(CAMERA_UV)
            if existing is not None:
                mesh.uv_layers.remove(existing)
            _restore_uv_indices(mesh, active, render)
    else:
        old = mesh_io.read_uv(layer, len(mesh.loops)).copy()

        def undo():
            mesh.uv_layers[CAMERA_UV].data.foreach_set("uv", old.ravel())
    journal.undo_with(undo)
    layer.data.foreach_set("uv", np.ascontiguousarray(uv, np.float32).ravel())
    _restore_uv_indices(mesh, active, render)


def _render_uv_index(mesh) -> int:
    return next((i for i, layer in enumerate(mesh.uv_layers) if layer.active_render), -1)


def _restore_uv_indices(mesh, active: int, render: int) -> None:
    if 0 <= active < len(mesh.uv_layers):
        mesh.uv_layers.active_index = active
    if 0 <= render < len(mesh.uv_layers):
        mesh.uv_layers[render].active_render = True


#: What a replaced material's or image's name ends with until the apply is committed.
_REPLACED = " (replaced)"


def _rename_for_replacing(journal: Journal, block) -> None:
    """Give ``block`` (a material or image about to be replaced) a passing name; undo gives it back."""
    if block is None or not _editable(block):
        return
    name = block.name
    block.name = name + _REPLACED

    def undo():
        block.name = name
    journal.undo_with(undo)


def _remove_slot(body: bpy.types.Object, index: int) -> None:
    """Remove material slot ``index`` of ``body``, from its mesh and from every object sharing that mesh.

    ``mesh.materials.pop`` alone takes the material off the mesh but leaves each object's slot count as it was:
    the object keeps an empty slot. Blender's own Remove Material Slot removes both; the active slot index is
    kept where it can be.
    """
    active = body.active_material_index
    body.active_material_index = index
    with bpy.context.temp_override(object=body, active_object=body):
        bpy.ops.object.material_slot_remove()
    body.active_material_index = min(active, max(0, len(body.material_slots) - 1))


def _write_material(journal: Journal, plan: ApplyPlan, previous: dict) -> tuple:
    """The material showing the plan's image: the previous apply's slot reused, else a new slot.

    A previous apply's material and image give up their names first (they are removed on commit), so the new
    ones are called :data:`MATERIAL` and ``plan.image_name`` again, not ``… .001``.
    """
    mesh = plan.body.data
    slot = previous.get("material_slot", -1)
    old = mesh.materials[slot] if slot is not None and 0 <= slot < len(mesh.materials) else None
    ours = old is not None and old.name == previous.get("material")
    if ours:
        _rename_for_replacing(journal, old)
        _rename_for_replacing(journal, _material_image(old))
    image = _new_image(journal, plan.image_name, plan.image_pixels, plan.image_png)
    _removing_new(journal, bpy.data.materials)
    mat = _material(image, plan.uv_map)
    if ours:
        mesh.materials[slot] = mat

        def undo():
            mesh.materials[slot] = old
        journal.undo_with(undo)
        old_image = _material_image(old)

        def commit():  # unused: removed; still used elsewhere (a user's own material): its name back
            for collection, block in ((bpy.data.materials, old), (bpy.data.images, old_image)):
                if block is None or block.name not in collection:
                    continue
                if block.users == 0:
                    collection.remove(block)
                elif block.name.endswith(_REPLACED):
                    block.name = block.name[:-len(_REPLACED)]
        journal.on_commit(commit)
        return mat, slot, False
    had_materials = len(mesh.materials) > 0
    mesh.materials.append(mat)
    journal.undo_with(lambda: _remove_slot(plan.body, len(mesh.materials) - 1))
    return mat, len(mesh.materials) - 1, had_materials


def write_apply(plan: ApplyPlan) -> list:
    """Write a checked :class:`ApplyPlan`; on any failure take every write back and raise.

    Returns
    -------
    list of str
        Warnings for the user.

    Raises
    ------
    HumanModelError
        Naming the step that failed; the mesh, rig and ``bpy.data`` are as before the call.
    """
    journal = Journal()
    try:
        warnings = _write(journal, plan)
    except Exception as err:
        raise _taken_back(journal, "Apply", err) from err
    journal.commit()
    return warnings


def _taken_back(journal: Journal, what: str, err: Exception) -> HumanModelError:
    """Roll ``journal`` back after ``err`` and say so."""
    failed = journal.rollback()
    detail = str(err) if isinstance(err, HumanModelError) else f"{type(err).__name__}: {err}"
    if failed:
        return HumanModelError(f"{what} failed ({detail}) and could not take back everything "
                               f"({'; '.join(failed)}): use Edit > Undo")
    return HumanModelError(f"{what} failed ({detail}); nothing was changed")


def _write(journal: Journal, plan: ApplyPlan) -> list:
    body, rig, new = plan.body, plan.rig, plan.vertices
    mesh = body.data
    warnings = list(plan.warnings)
    previous = _meta(mesh) if PROP_META in mesh else None
    originals = _stored_co(mesh) if previous is not None else None

    # --- positions and shape keys
    keys = mesh.shape_keys
    if previous is not None:  # applied before: overwrite in place, relative to the stored originals
        key_names = list(previous.get("key_names", []))
        had_keys = bool(previous.get("had_shape_keys"))
        stored = originals
        basis = originals[0]
        orig = dict(zip(key_names, originals)) if had_keys else {}
        template_key = _template_key(mesh)
        current_basis = mesh_io.read_key(keys.reference_key) if keys is not None else None
        for k in (keys.key_blocks if keys is not None else []):
            if k == keys.reference_key:
                continue
            if k.name in orig:
                _write_key(journal, k, new + (orig[k.name] - basis))
            elif k != template_key:  # a key the user added since: keeps its offset
                _write_key(journal, k, new + (mesh_io.read_key(k) - current_basis))
        if keys is not None:
            _write_key(journal, keys.reference_key, new)
        if template_key is None:
            if keys is None:
                _add_key(journal, body, "Basis")
            template_key = _add_key(journal, body, TEMPLATE_KEY)
        _write_key(journal, template_key, basis)
    else:
        had_keys = keys is not None and len(keys.key_blocks) > 0
        if had_keys:
            blocks = list(keys.key_blocks)
            ref = keys.reference_key
            old = {k.name: mesh_io.read_key(k) for k in blocks}
            basis = old[ref.name]
            stored = np.stack([old[k.name] for k in blocks])
            for k in blocks:
                if k.name != ref.name:
                    _write_key(journal, k, new + (old[k.name] - basis))  # every key keeps its offset
            _write_key(journal, ref, new)
            key_names = [k.name for k in blocks]
        else:
            basis = np.asarray(mesh_io.read_vertices(mesh), np.float32)
            stored = basis[None]
            key_names = []
            _add_key(journal, body, "Basis")
        template_key = _add_key(journal, body, TEMPLATE_KEY)
        _write_key(journal, template_key, basis)
        template_key.relative_key = mesh.shape_keys.reference_key
        template_key.value = 0.0
    _write_vertices(journal, mesh, new)
    if not had_keys:
        _write_key(journal, mesh.shape_keys.reference_key, new)

    # --- rig rest pose from the bone rules over the new vertices
    original_bones = _stored_bones(rig) if previous is not None else None
    if original_bones is None:
        bones = armature_io.read_bones(body, rig)
        original_bones = (bones["heads_local"], bones["tails_local"])
    _write_rest(journal, body, rig, plan.bone_names, plan.heads_local, plan.tails_local)

    # --- camera-projection UV map, material
    if plan.camera_uv is not None:
        _write_camera_uv(journal, mesh, plan.camera_uv)
    camera_layer = mesh.uv_layers.get(CAMERA_UV) is not None and (
        plan.camera_uv is not None or bool(previous and previous.get("camera_uv")))
    material, slot = (previous or {}).get("material"), (previous or {}).get("material_slot", -1)
    if plan.image_pixels is not None:
        mat, slot, had_materials = _write_material(journal, plan, previous or {})
        material = mat.name
        if had_materials and plan.assign_faces and PROP_FACES not in mesh:
            faces = np.empty(len(mesh.polygons), np.int32)
            mesh.polygons.foreach_get("material_index", faces)
            _set_prop(journal, mesh, PROP_FACES, faces.tolist())
            journal.undo_with(lambda: mesh.polygons.foreach_set("material_index", faces))
            mesh.polygons.foreach_set("material_index", np.full(len(faces), slot, np.int32))
        elif had_materials and not plan.assign_faces:
            warnings.append(f"material {mat.name!r} added as slot {slot + 1}; the faces keep their materials "
                            "(assign it to see the texture)")

    meta = {"had_shape_keys": had_keys, "key_names": key_names, "template_key": template_key.name,
            "camera_uv": camera_layer, "material": material, "material_slot": slot,
            "n_vertices": len(mesh.vertices), "scale": plan.scale, "real_scale": plan.real_scale}
    _set_prop(journal, mesh, PROP_META, json.dumps(meta))
    _set_prop(journal, mesh, PROP_CO, np.asarray(stored, np.float64).ravel())
    _set_prop(journal, rig.data, PROP_BONES,
              np.concatenate([original_bones[0], original_bones[1]]).astype(np.float64).ravel())
    mesh.update()
    return warnings


def apply_result(body: bpy.types.Object, rig: bpy.types.Object, scene_template, result, capture, *,
                 keep_template_size: bool = False) -> list:
    """Check, then write ``result`` (a ``PipelineResult`` for ``scene_template``) into ``body`` and ``rig``.

    Returns
    -------
    list of str
        Warnings for the user.

    Raises
    ------
    HumanModelError
        Before any write when a check fails; after a failed write, once everything written was taken back.
    """
    return write_apply(plan_apply(body, rig, scene_template, result, capture,
                                  keep_template_size=keep_template_size))


# --------------------------------------------------------------------------------------------------
# reset


def reset_model(body: bpy.types.Object, rig: bpy.types.Object | None, view_layer=None) -> list:
    """Restore the template as it was before the last apply.

    Exactly from the stored originals when they fit the mesh; otherwise (the
    mesh's vertices were added or deleted since, or the stored properties are
    gone) from the ``HumanModel Template`` shape key: its shape becomes the
    mesh's again and every other key keeps its offset. Like Apply, Reset takes
    back everything it wrote when a step fails.

    Returns
    -------
    list of str
        Warnings (e.g. restored from the shape key, not exactly).

    Raises
    ------
    HumanModelError
        When the mesh holds no result, or a check fails (nothing written).
    """
    view_layer = bpy.context.view_layer if view_layer is None else view_layer
    mesh = body.data
    if not is_applied(body):
        raise HumanModelError(f"{body.name!r} holds no HumanModel result to reset")
    why = why_not_writable(body, rig, view_layer)
    if why:
        raise HumanModelError(why)
    journal = Journal()
    try:
        warnings = _reset(journal, body, rig)
    except Exception as err:
        raise _taken_back(journal, "Reset", err) from err
    journal.commit()
    mesh.update()
    return warnings


def _remove_key(journal: Journal, body, key) -> None:
    """Remove one shape key; taking it back re-adds it (last) with its values."""
    name, co, value = key.name, mesh_io.read_key(key).copy(), key.value
    rel = key.relative_key.name
    body.shape_key_remove(key)

    def undo():
        k = body.shape_key_add(name=name, from_mix=False)
        mesh_io.write_key(k, co)
        k.value = value
        k.relative_key = body.data.shape_keys.key_blocks.get(rel) or body.data.shape_keys.reference_key
    journal.undo_with(undo)


def _reset(journal: Journal, body, rig) -> list:
    mesh = body.data
    meta = _meta(mesh) or {}
    co = _stored_co(mesh) if not topology_changed(body) else None
    template_key = _template_key(mesh)
    warnings = []
    keys = mesh.shape_keys
    if co is not None and len(co) == max(1, len(meta.get("key_names", [])) if meta.get("had_shape_keys") else 1):
        # exact: every key's original coordinates
        current_basis = mesh_io.read_key(keys.reference_key) if keys is not None else None
        originals = dict(zip(meta.get("key_names", []), co)) if meta.get("had_shape_keys") else {}
        for k in (list(keys.key_blocks) if keys is not None else []):
            if k == template_key or k.name in originals:
                continue
            _write_key(journal, k, co[0] + (mesh_io.read_key(k) - current_basis))  # added since: keeps offset
        if template_key is not None:
            _remove_key(journal, body, template_key)
        for name, c in originals.items():
            k = mesh.shape_keys.key_blocks.get(name) if mesh.shape_keys else None
            if k is not None:
                _write_key(journal, k, c)
        shape = co[0]
    elif template_key is not None:
        shape = mesh_io.read_key(template_key).copy()
        basis = mesh_io.read_key(keys.reference_key).copy()
        for k in list(keys.key_blocks):
            if k != template_key and k != keys.reference_key:
                _write_key(journal, k, shape + (mesh_io.read_key(k) - basis))
        _write_key(journal, keys.reference_key, shape)
        _remove_key(journal, body, template_key)
        why = topology_changed(body) if meta else ""
        warnings.append(f"restored the shape from the shape key {TEMPLATE_KEY!r}"
                        + (" (the mesh's vertices changed since Apply; the added or deleted vertices stay so)"
                           if why else ""))
    else:
        raise HumanModelError(f"{body.name!r} holds no stored template shape (the shape key {TEMPLATE_KEY!r} "
                              "was removed and the vertices changed since Apply): nothing to reset from")
    keys = mesh.shape_keys
    if not meta.get("had_shape_keys", True) and keys is not None and len(keys.key_blocks) == 1:
        old_co = mesh_io.read_key(keys.reference_key).copy()
        _clear_keys(body)

        def undo():
            k = body.shape_key_add(name="Basis", from_mix=False)
            mesh_io.write_key(k, old_co)
        journal.undo_with(undo)
    _write_vertices(journal, mesh, shape)

    if meta.get("camera_uv"):
        layer = mesh.uv_layers.get(CAMERA_UV)
        if layer is not None:
            old = mesh_io.read_uv(layer, len(mesh.loops)).copy()
            mesh.uv_layers.remove(layer)

            def undo_uv():
                new = mesh.uv_layers.new(name=CAMERA_UV, do_init=False)
                new.data.foreach_set("uv", old.ravel())
            journal.undo_with(undo_uv)
    slot = meta.get("material_slot", -1)
    if slot is not None and 0 <= slot < len(mesh.materials):
        mat = mesh.materials[slot]
        if mat is not None and mat.name == meta.get("material"):
            image = _material_image(mat)
            faces = np.empty(len(mesh.polygons), np.int32)
            mesh.polygons.foreach_get("material_index", faces)
            journal.undo_with(lambda: mesh.polygons.foreach_set("material_index", faces))
            _remove_slot(body, slot)

            def undo_mat():
                mesh.materials.append(mat)
            journal.undo_with(undo_mat)
            journal.on_commit(lambda: (_remove_id(bpy.data.materials, mat), _remove_id(bpy.data.images, image)))
    stored_faces = mesh.get(PROP_FACES)
    if stored_faces is not None:
        stored_faces = np.asarray(stored_faces, np.int32)
        if len(stored_faces) == len(mesh.polygons):
            mesh.polygons.foreach_set("material_index", stored_faces)
        else:
            warnings.append("the faces changed since Apply; their material slots were left as they are")
        _set_prop(journal, mesh, PROP_FACES, None)

    bones = _stored_bones(rig)
    if bones is not None:
        _write_rest(journal, body, rig, [b.name for b in rig.data.bones], bones[0], bones[1])
        _set_prop(journal, rig.data, PROP_BONES, None)
    elif rig is not None and PROP_BONES in rig.data:
        warnings.append(f"the rig {rig.name!r} has other bones than when applied; its rest pose was kept")
    _set_prop(journal, mesh, PROP_META, None)
    _set_prop(journal, mesh, PROP_CO, None)
    return warnings
