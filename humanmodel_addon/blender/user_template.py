"""The rigged mesh in the scene -> a prepared template for the pipeline.

Any mesh with an Armature modifier and vertex groups named after its bones can
serve, in a pose close to the initial pose. Its anchors, encoding and bone
rules are prepared on first use and cached under the cache folder by a hash of
the mesh and bones (:func:`..core.template_prepare.prepared_key`); the shipped
template's mesh uses the anchors shipped with it.

After "Apply to Template" the mesh holds a participant's shape; preparing it
again starts from the original template shape stored by the apply (see
:mod:`.model_io`), so the cache key, the bone rules and every later build
refer to the template, not to the last result.
"""
from __future__ import annotations

import dataclasses
import json
import pathlib

import bpy
import numpy as np

from ..core import template_prepare
from ..core.errors import HumanModelError
from ..core.template import SHIPPED_ANCHORS, load_template, mesh_hash
from . import armature_io, mesh_io, model_io, template_io

#: The camera-projection UV layer added by "Apply to Template" (never the template's own layout).
CAMERA_UV = "HumanModel Camera"

_prepared: dict = {}  # prepared_key -> PreparedTemplate, for this Blender session
_shipped_hash: list = []


@dataclasses.dataclass
class SceneTemplate:
    """A template found in the scene, read into arrays (nothing prepared yet)."""

    body: bpy.types.Object
    rig: bpy.types.Object
    user: template_prepare.UserTemplate
    uv_layer: str
    key: str

    @property
    def template(self):
        return self.user.template


def armature_of(body: bpy.types.Object):
    """The armature object deforming ``body`` through an Armature modifier, or None."""
    for m in body.modifiers:
        if m.type == "ARMATURE" and m.object is not None and m.object.type == "ARMATURE":
            return m.object
    return None


def pick_body(context) -> bpy.types.Object | None:
    """The template body the operators act on: the panel's pick, else the active mesh, else the one tagged body."""
    props = context.scene.humanmodel
    if props.template_body is not None:
        return props.template_body
    obj = context.view_layer.objects.active
    if obj is not None and obj.type == "MESH":
        return obj
    if obj is not None and obj.type == "ARMATURE":
        kids = [c for c in obj.children if c.type == "MESH" and armature_of(c) == obj]
        if len(kids) == 1:
            return kids[0]
    bodies = template_io.find_tagged(context.scene.objects, template_io.ROLE_BODY)
    return bodies[0] if len(bodies) == 1 else None


def why_not_template(context, body=None) -> str:
    """Why the picked mesh cannot serve as a template (cheap checks only); empty when it can."""
    if context.mode != "OBJECT":
        return "Switch to Object Mode first (the mesh and rig cannot be changed in Edit or Pose Mode)"
    body = pick_body(context) if body is None else body
    if body is None:
        return "No template: add the shipped template, or select your rigged mesh"
    if body.type != "MESH":
        return f"{body.name!r} is not a mesh; pick the rigged body mesh"
    if armature_of(body) is None:
        return f"{body.name!r} has no Armature modifier with an armature: the template needs a rig"
    if not body.vertex_groups:
        return f"{body.name!r} has no vertex groups: weight it to its bones (Ctrl+P > With Automatic Weights)"
    return ""


def _shipped_mesh_hash() -> str:
    if not _shipped_hash:
        t = load_template()
        _shipped_hash.append(mesh_hash(t.vertices, t.face_vertex_counts, t.face_vertices))
    return _shipped_hash[0]


def read_scene_template(context, body=None) -> SceneTemplate:
    """Read and check the picked template (mesh, rig, weights, joint mapping, bone rules).

    Raises
    ------
    HumanModelError
        Saying why the mesh cannot serve.
    """
    body = pick_body(context) if body is None else body
    why = why_not_template(context, body)
    if why:
        raise HumanModelError(why)
    rig = armature_of(body)
    mesh = body.data
    original = model_io.stored_original(body, rig)
    vertices = mesh_io.read_vertices(mesh) if original is None else original["vertices"]
    bones = armature_io.read_bones(body, rig)
    if original is not None:
        m = armature_io.armature_to_body(body, rig)
        bones["heads"] = original["heads_local"].astype(np.float64) @ m[:3, :3].T + m[:3, 3]
        bones["tails"] = original["tails_local"].astype(np.float64) @ m[:3, :3].T + m[:3, 3]
    counts, loops = mesh_io.read_faces(mesh)
    layers = [layer for layer in mesh.uv_layers if layer.name != CAMERA_UV]
    active = mesh.uv_layers.active
    layer = active if active is not None and active.name != CAMERA_UV else (layers[0] if layers else None)
    uvs = None if layer is None else mesh_io.read_uv(layer, len(loops))
    vid, gid, w = mesh_io.read_weights(body)
    bone_of_group = np.array([bones["names"].index(g.name) if g.name in bones["names"] else -1
                              for g in body.vertex_groups] or [-1], np.int32)
    wb = bone_of_group[gid] if len(gid) else np.zeros(0, np.int32)
    keep = wb >= 0
    kinect = rig.get(template_io.PROP_KINECT)
    kinect = json.loads(kinect) if kinect else None
    rules = body.get(template_io.PROP_RULES)
    shipped = load_template_metadata()
    user = template_prepare.template_from_rig(
        vertices=vertices, face_vertex_counts=counts, face_vertices=loops, face_uvs=uvs,
        bone_names=bones["names"], bone_parents=bones["parents"], bone_heads=bones["heads"],
        bone_tails=bones["tails"], bone_rolls=bones["rolls"], bone_connect=bones["connect"],
        weight_vertex=vid[keep], weight_bone=wb[keep], weight_value=w[keep], initial_pose=shipped,
        kinect=kinect, rules_json=rules, metadata={"name": body.name})
    return SceneTemplate(body=body, rig=rig, user=user, uv_layer=layer.name if layer else "",
                         key=template_prepare.prepared_key(user.template))


_initial_pose: list = []


def load_template_metadata() -> dict:
    """The shipped template's initial pose angles (the reference for every user rig)."""
    if not _initial_pose:
        _initial_pose.append(load_template().metadata["initial_pose"])
    return _initial_pose[0]


def prepare(scene_template: SceneTemplate, cache_dir: pathlib.Path, params):
    """The prepared template (anchors, encoding), from memory, the cache folder, or computed now."""
    from ..core.pipeline import prepare_template

    key = scene_template.key
    if key in _prepared:
        return _prepared[key]
    t = scene_template.template
    folder = pathlib.Path(cache_dir)
    if mesh_hash(t.vertices, t.face_vertex_counts, t.face_vertices) == _shipped_mesh_hash():
        anchors_path = SHIPPED_ANCHORS
    else:
        (folder / key).mkdir(parents=True, exist_ok=True)
        anchors_path = folder / key / "anchors.npz"
        if scene_template.user.rules_derived:
            rules = folder / key / "bone_rules.json"
            if not rules.is_file():
                rules.write_text(template_prepare.rules_to_json(
                    scene_template.user.rig_bone_names, t.rule_offsets, t.rule_indices, t.rule_weights))
    prepared = prepare_template(t, cache_dir=folder, anchors_path=anchors_path, params=params)
    _prepared[key] = prepared
    return prepared
