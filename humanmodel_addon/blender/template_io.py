"""Template <-> Blender objects: build the rigged mesh, find it by tag, read its rules back.

Objects are found by the custom property ``humanmodel_role`` ("body" or
"rig"), never by name, so users may rename them freely.
"""
from __future__ import annotations

import json
import pathlib

import bpy
import numpy as np

from ..core.errors import HumanModelError
from ..core.skeleton import JOINT_NAMES
from ..core.template import SHIPPED_TEMPLATE, Template
from .mesh_io import read_vertices

ROLE = "humanmodel_role"
ROLE_BODY = "body"
ROLE_RIG = "rig"
PROP_RULES = "humanmodel_bone_rules"
PROP_KINECT = "humanmodel_kinect_joints"
PROP_POSE = "humanmodel_initial_pose"
PROP_CREDIT = "humanmodel_credit"

#: The shipped template scene built by scripts/build_template.py.
SHIPPED_BLEND = SHIPPED_TEMPLATE.with_suffix(".blend")


def build_template_objects(template: Template, collection: bpy.types.Collection,
                           name: str = "HumanModel") -> tuple[bpy.types.Object, bpy.types.Object]:
    """Create the body mesh and its armature in ``collection``.

    Returns
    -------
    body, rig : bpy.types.Object
        The mesh (parented to the rig, with an Armature modifier, vertex groups
        named after bones, the template's UV map) and the armature.
    """
    mesh = bpy.data.meshes.new(f"{name}Body")
    counts = template.face_vertex_counts.astype(np.int32)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int32)
    mesh.vertices.add(template.n_vertices)
    mesh.vertices.foreach_set("co", template.vertices.astype(np.float32).ravel())
    mesh.loops.add(len(template.face_vertices))
    mesh.loops.foreach_set("vertex_index", template.face_vertices.astype(np.int32))
    mesh.polygons.add(len(counts))
    mesh.polygons.foreach_set("loop_start", starts)
    mesh.update(calc_edges=True)
    uv = mesh.uv_layers.new(name="UVMap")
    uv.data.foreach_set("uv", template.face_uvs.astype(np.float32).ravel())

    arm = bpy.data.armatures.new(f"{name}Rig")
    rig = bpy.data.objects.new(f"{name}Rig", arm)
    body = bpy.data.objects.new(f"{name}Body", mesh)
    collection.objects.link(rig)
    collection.objects.link(body)
    _build_bones(rig, template)

    for b, bone in enumerate(template.bone_names):
        sel = template.weight_bone == b
        if not np.any(sel):
            continue
        group = body.vertex_groups.new(name=bone)
        for v, w in zip(template.weight_vertex[sel].tolist(), template.weight_value[sel].tolist()):
            group.add([v], w, "REPLACE")
    body.parent = rig
    mod = body.modifiers.new("Armature", "ARMATURE")
    mod.object = rig

    body[ROLE] = ROLE_BODY
    rig[ROLE] = ROLE_RIG
    body[PROP_RULES] = rules_to_json(template)
    body[PROP_CREDIT] = template.metadata.get("credit", "")
    rig[PROP_KINECT] = json.dumps({
        j: [template.bone_names[int(b)], float(t)]
        for j, b, t in zip(JOINT_NAMES, template.kinect_bones, template.kinect_t)})
    rig[PROP_POSE] = json.dumps(template.metadata.get("initial_pose", {}), sort_keys=True)
    return body, rig


def _build_bones(rig: bpy.types.Object, template: Template) -> None:
    """Create edit bones (needs edit mode on the rig, entered and left here)."""
    view_layer = bpy.context.view_layer
    previous = view_layer.objects.active
    view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        bones = rig.data.edit_bones
        made = []
        for b, bone in enumerate(template.bone_names):
            eb = bones.new(bone)
            eb.head = template.bone_heads[b].tolist()
            eb.tail = template.bone_tails[b].tolist()
            eb.roll = float(template.bone_rolls[b])
            made.append(eb)
        for b, eb in enumerate(made):
            p = int(template.bone_parents[b])
            if p >= 0:
                eb.parent = made[p]
                eb.use_connect = bool(template.bone_connect[b])
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
        view_layer.objects.active = previous


def rules_to_json(template: Template) -> str:
    """The bone rules as a JSON string stored on the body object."""
    return json.dumps({
        "bones": list(template.bone_names),
        "offsets": template.rule_offsets.tolist(),
        "indices": template.rule_indices.tolist(),
        "weights": template.rule_weights.tolist(),
    })


def rules_from_object(body: bpy.types.Object) -> tuple[list, np.ndarray, np.ndarray, np.ndarray]:
    """Read the bone rules stored on a body object: (bones, offsets, indices, weights)."""
    raw = body.get(PROP_RULES)
    if raw is None:
        raise HumanModelError(f"mesh {body.name!r} has no HumanModel bone rules; prepare it as a template first")
    data = json.loads(raw)
    return (data["bones"], np.asarray(data["offsets"], np.int64), np.asarray(data["indices"], np.int64),
            np.asarray(data["weights"], np.float64))


def find_tagged(objects, role: str) -> list:
    """Objects whose ``humanmodel_role`` is ``role``."""
    return [o for o in objects if o.get(ROLE) == role]


def append_shipped_template(collection: bpy.types.Collection,
                            path: pathlib.Path = SHIPPED_BLEND) -> tuple[bpy.types.Object, bpy.types.Object]:
    """Append the shipped template's body and rig into ``collection``.

    Raises
    ------
    HumanModelError
        When the file is missing or holds no tagged body and rig.
    """
    if not path.is_file():
        raise HumanModelError(f"the shipped template is missing: {path} (reinstall the extension)")
    with bpy.data.libraries.load(str(path), link=False) as (src, dst):
        dst.objects = list(src.objects)
    loaded = [o for o in dst.objects if o is not None]
    bodies, rigs = find_tagged(loaded, ROLE_BODY), find_tagged(loaded, ROLE_RIG)
    if len(bodies) != 1 or len(rigs) != 1:
        for o in loaded:
            bpy.data.objects.remove(o)
        raise HumanModelError(f"{path.name} should hold one tagged body and one rig, "
                              f"found {len(bodies)} and {len(rigs)}")
    for o in (rigs[0], bodies[0]):
        collection.objects.link(o)
    return bodies[0], rigs[0]


def content_digest(body: bpy.types.Object, rig: bpy.types.Object | None = None) -> str:
    """SHA-256 over what an artist would call the template's content.

    Covers vertex positions, polygons, UV maps, vertex groups and weights,
    shape keys, modifiers, custom properties, and the rig's bone rest ends.
    Blender writes run-specific memory addresses into ``.blend`` files, so two
    saves of equal scenes differ in bytes; this digest is what stays equal.
    """
    import hashlib

    h = hashlib.sha256()
    mesh = body.data
    h.update(read_vertices(mesh).astype(np.float32).tobytes())
    loops = np.empty(len(mesh.loops), np.int32)
    mesh.loops.foreach_get("vertex_index", loops)
    starts = np.empty(len(mesh.polygons), np.int32)
    mesh.polygons.foreach_get("loop_start", starts)
    h.update(loops.tobytes() + starts.tobytes())
    for layer in mesh.uv_layers:
        uv = np.empty(len(mesh.loops) * 2, np.float32)
        layer.data.foreach_get("uv", uv)
        h.update(layer.name.encode() + uv.tobytes())
    h.update(repr([g.name for g in body.vertex_groups]).encode())
    for v in mesh.vertices:
        for g in v.groups:
            h.update(np.array([v.index, g.group, g.weight], np.float64).tobytes())
    if mesh.shape_keys:
        for key in mesh.shape_keys.key_blocks:
            co = np.empty(len(mesh.vertices) * 3, np.float32)
            key.data.foreach_get("co", co)
            h.update(key.name.encode() + co.tobytes() + np.float32(key.value).tobytes())
    # a modifier's target by its role, not its name (an appended copy gets ".001")
    h.update(repr([(m.name, m.type, getattr(m, "object", None) and m.object.get(ROLE))
                   for m in body.modifiers]).encode())
    h.update(repr(sorted((k, str(body[k])) for k in body.keys())).encode())
    if rig is not None:
        for bone in rig.data.bones:
            h.update(bone.name.encode() + np.array([*bone.head_local, *bone.tail_local], np.float32).tobytes())
        h.update(repr(sorted((k, str(rig[k])) for k in rig.keys())).encode())
    return h.hexdigest()
