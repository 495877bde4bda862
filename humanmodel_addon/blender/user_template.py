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
    #: (3, 3) float64: body object space -> template space (metres, Z up, facing -Y); see :func:`template_frame`.
    to_template: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(3))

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
    chosen = body is not None or context.scene.humanmodel.template_body is not None
    body = pick_body(context) if body is None else body
    if body is None:
        return "No template: add the shipped template, or select your rigged mesh"
    if body.type != "MESH":
        return f"{body.name!r} is not a mesh; pick the rigged body mesh"
    if armature_of(body) is None:
        if not chosen and not template_io.find_tagged(context.scene.objects, template_io.ROLE_BODY):
            # only the active object was found, e.g. the default scene's cube: the user has picked no template
            return (f"No template: add the shipped template, or select your rigged mesh (the active object "
                    f"{body.name!r} has no rig)")
        return f"{body.name!r} has no Armature modifier with an armature: the template needs a rig"
    if not body.vertex_groups:
        return f"{body.name!r} has no vertex groups: weight it to its bones (Ctrl+P > With Automatic Weights)"
    return ""


def _shipped_mesh_hash() -> str:
    if not _shipped_hash:
        t = load_template()
        _shipped_hash.append(mesh_hash(t.vertices, t.face_vertex_counts, t.face_vertices))
    return _shipped_hash[0]


#: Heights a person's mesh may have, metres (children to very tall adults, with some margin).
PERSON_HEIGHT_M = (0.5, 2.6)
#: Object-space units tried, in order, when the scene's own scale does not give a person's height.
UNITS = ((1.0, "metres"), (0.01, "centimetres"), (0.001, "millimetres"), (0.0254, "inches"))


def template_frame(body, vertices: np.ndarray, heads: np.ndarray, tails: np.ndarray, bone_names) -> tuple:
    """The linear map from the body's object space to template space (metres, Z up, facing -Y).

    Units come from the object's scale when the mesh is a person's height in
    the scene (a centimetre mesh in an object scaled 0.01, as FBX imports
    are), else from the mesh's own size (centimetres, millimetres, inches);
    up from the object's rotation; facing from the rig's feet (ankle to toe),
    turned by a multiple of 90° about Z. The identity (exactly) for a mesh
    already in the template's frame.

    Parameters
    ----------
    body : bpy.types.Object
    vertices : (V, 3) float64
        Object space.
    heads, tails : (B, 3) float64
        Rest bone ends, object space.
    bone_names : sequence of str

    Returns
    -------
    m : (3, 3) float64
        ``p_template = m @ p_object``.
    notes : list of str
        What was converted, for the user.

    Raises
    ------
    HumanModelError
        When the mesh is no person's height in any unit, does not stand along Z, or faces between two axes.
    """
    world = np.array(body.matrix_world.to_3x3(), np.float64)
    scale = float(np.cbrt(abs(np.linalg.det(world)))) or 1.0
    rot = world / scale
    if np.allclose(rot, np.eye(3), atol=1e-6):
        rot = np.eye(3)
    notes = []
    up = vertices @ rot.T
    extent = up.max(axis=0) - up.min(axis=0)
    if int(np.argmax(extent)) != 2:
        axis = "XYZ"[int(np.argmax(extent))]
        raise HumanModelError(f"{body.name!r} stands along the scene's {axis} axis, not Z (Blender's up): rotate it "
                              "upright (for an FBX, import with its up axis set), then try again")
    height = extent[2]
    lo, hi = PERSON_HEIGHT_M
    if lo <= height * scale <= hi:
        unit = 1.0 if abs(scale - 1.0) < 1e-6 else scale
        if unit != 1.0:
            notes.append(f"the mesh's units are scaled by {scale:g} in the scene; read as {height * scale:.2f} m "
                         "tall")
    else:
        unit = next((u for u, _ in UNITS if lo <= height * u <= hi), None)
        if unit is None:
            raise HumanModelError(
                f"{body.name!r} is {height * scale:.3g} m tall in the scene ({height:.3g} units in its own space), "
                f"neither in metres, centimetres, millimetres nor inches a person of {lo}-{hi} m: scale it to a "
                "person's size, then try again")
        if unit != 1.0:
            notes.append(f"the mesh is in {dict(UNITS)[unit]} ({height:.3g} units tall): read as "
                         f"{height * unit:.2f} m")
    m = unit * rot
    yaw = _facing_turn(m, heads, tails, bone_names, body.name)
    if yaw:
        c, s_ = np.cos(yaw), np.sin(yaw)
        m = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]]) @ m
        notes.append(f"the rig faces {_facing_name(-yaw)}; turned by {np.degrees(yaw):.0f}° to face -Y for fitting")
    if np.allclose(m, np.eye(3), atol=1e-12):
        return np.eye(3), notes
    return m, notes


def _facing_name(yaw: float) -> str:
    """The axis a rig faces after turning -Y by ``yaw`` (radians) about Z."""
    d = np.array([np.sin(yaw), -np.cos(yaw)])
    return {(0, -1): "-Y", (0, 1): "+Y", (1, 0): "+X", (-1, 0): "-X"}.get(tuple(np.round(d).astype(int)), "?")


def _facing_turn(m: np.ndarray, heads, tails, bone_names, name: str) -> float:
    """The turn about Z (radians, a multiple of 90°) that makes the rig's toes point along -Y, 0 if unknown."""
    kb, kt, _, unmapped = template_prepare.map_kinect_joints(bone_names)
    if any(j in unmapped for j in ("AnkleLeft", "AnkleRight", "FootLeft", "FootRight")):
        return 0.0
    from ..core.skeleton import JOINT_NAMES

    def joint(j):
        i = JOINT_NAMES.index(j)
        b, t = kb[i], kt[i]
        return m @ ((1 - t) * heads[b] + t * tails[b])

    fwd = sum(joint(f"Foot{s}") - joint(f"Ankle{s}") for s in ("Left", "Right"))[:2]
    if np.linalg.norm(fwd) < 1e-9:
        return 0.0
    angle = np.arctan2(fwd[0], -fwd[1])  # 0 when the toes point along -Y
    quarter = round(angle / (np.pi / 2))
    if abs(angle - quarter * np.pi / 2) > np.radians(30):
        raise HumanModelError(f"{name!r} faces {np.degrees(angle):.0f}° away from -Y (its toes point between two "
                              "axes): rotate it to face -Y (Front view), then try again")
    return float(quarter * np.pi / 2) if quarter % 4 else 0.0


def texture_layer(mesh, picked: str = ""):
    """The UV map the texture is baked into: ``picked`` if the mesh has it, else the one used for rendering."""
    layers = [layer for layer in mesh.uv_layers if layer.name != CAMERA_UV]
    if picked:
        layer = mesh.uv_layers.get(picked)
        if layer is None or layer.name == CAMERA_UV:
            raise HumanModelError(f"the mesh has no UV map {picked!r} to bake the texture into; pick one of "
                                  f"{[x.name for x in layers]} (or leave it empty for the render UV map)")
        return layer
    render = next((layer for layer in layers if layer.active_render), None)
    active = mesh.uv_layers.active
    if render is not None:
        return render
    return active if active is not None and active.name != CAMERA_UV else (layers[0] if layers else None)


def _read_rig(body, rig, uv_map: str = "") -> dict:
    """The body and rig as arrays (template shape: the originals stored by Apply when applied)."""
    mesh = body.data
    original = model_io.stored_original(body, rig)  # raises when the vertices changed since Apply
    vertices = mesh_io.read_vertices(mesh) if original is None else original["vertices"]
    bones = armature_io.read_bones(body, rig)
    if original is not None and "heads_local" in original:
        m = armature_io.armature_to_body(body, rig)
        bones["heads"] = original["heads_local"].astype(np.float64) @ m[:3, :3].T + m[:3, 3]
        bones["tails"] = original["tails_local"].astype(np.float64) @ m[:3, :3].T + m[:3, 3]
    to_template, notes = template_frame(body, vertices, bones["heads"], bones["tails"], bones["names"])
    if to_template is not None and not (to_template == np.eye(3)).all():
        vertices = vertices @ to_template.T
        bones["heads"], bones["tails"] = bones["heads"] @ to_template.T, bones["tails"] @ to_template.T
    counts, loops = mesh_io.read_faces(mesh)
    layer = texture_layer(mesh, uv_map)
    uvs = None if layer is None else mesh_io.read_uv(layer, len(loops))
    vid, gid, w = mesh_io.read_weights(body)
    bone_of_group = np.array([bones["names"].index(g.name) if g.name in bones["names"] else -1
                              for g in body.vertex_groups] or [-1], np.int32)
    wb = bone_of_group[gid] if len(gid) else np.zeros(0, np.int32)
    keep = wb >= 0
    kinect = rig.get(template_io.PROP_KINECT)
    try:
        kinect = json.loads(kinect) if kinect else None
    except (TypeError, ValueError):
        kinect = None
    return dict(vertices=vertices, face_vertex_counts=counts, face_vertices=loops, face_uvs=uvs,
                bone_names=bones["names"], bone_parents=bones["parents"], bone_heads=bones["heads"],
                bone_tails=bones["tails"], bone_rolls=bones["rolls"], bone_connect=bones["connect"],
                weight_vertex=vid[keep], weight_bone=wb[keep], weight_value=w[keep], kinect=kinect,
                rules_json=body.get(template_io.PROP_RULES), uv_layer=layer.name if layer else "",
                to_template=to_template, frame_notes=notes)


def _picked_uv_map(context) -> str:
    """The panel's Texture UV Map ('' when unset, or when the add-on's scene settings are not registered)."""
    props = getattr(context.scene, "humanmodel", None)
    return props.texture_uv_map if props is not None else ""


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
    arrays = _read_rig(body, rig, _picked_uv_map(context))
    uv_layer, to_template, notes = arrays.pop("uv_layer"), arrays.pop("to_template"), arrays.pop("frame_notes")
    user = template_prepare.template_from_rig(**arrays, initial_pose=load_template_metadata(),
                                              metadata={"name": body.name})
    if notes:
        user = dataclasses.replace(user, warnings=[*notes, *user.warnings])
    return SceneTemplate(body=body, rig=rig, user=user, uv_layer=uv_layer,
                         key=template_prepare.prepared_key(user.template), to_template=to_template)


def _folder_size(folder: pathlib.Path) -> int:
    return sum(f.stat().st_size for f in folder.rglob("*") if f.is_file()) if folder.is_dir() else 0


def cache_folder(scene_template: SceneTemplate, cache_dir: pathlib.Path) -> pathlib.Path:
    """Where the prepared data (anchors, encoding, derived bone rules) of this template and rig is cached."""
    return pathlib.Path(cache_dir) / scene_template.key


def clear_cache(scene_template: SceneTemplate, cache_dir: pathlib.Path) -> int:
    """Forget this rig's prepared data, in memory and on disk; returns the bytes freed on disk."""
    import shutil

    _prepared.pop(scene_template.key, None)
    folder = cache_folder(scene_template, cache_dir)
    size = _folder_size(folder)
    if folder.is_dir():
        try:
            shutil.rmtree(folder)
        except OSError as err:
            raise HumanModelError(f"could not delete the cached data in {folder}: {err.strerror}") from None
    return size


def joint_mapping(rig) -> dict:
    """The rig's joint -> [bone, t] mapping: the stored one where it names the rig's bones, else detected."""
    names = [b.name for b in rig.data.bones]
    raw = rig.get(template_io.PROP_KINECT)
    try:
        stored = json.loads(raw) if raw else {}
    except (TypeError, ValueError):
        stored = {}
    kb, kt, _, _ = template_prepare.map_kinect_joints(names)
    from ..core.skeleton import JOINT_NAMES

    out = {j: [names[b], float(t)] for j, b, t in zip(JOINT_NAMES, kb, kt) if b >= 0}
    for j, v in (stored.items() if isinstance(stored, dict) else []):
        if isinstance(v, (list, tuple)) and len(v) == 2 and v[0] in names:
            out[j] = [v[0], float(v[1])]
    return out


def store_joint(rig, joint: str, bone: str, t: float) -> None:
    """Map ``joint`` to ``bone`` at ``t`` in the rig's ``humanmodel_kinect_joints`` (the other joints as now)."""
    mapping = joint_mapping(rig)
    mapping[joint] = [bone, float(t)]
    rig[template_io.PROP_KINECT] = json.dumps(mapping, sort_keys=True)


#: Levels of a Check Template row.
CHECK_OK, CHECK_WARNING, CHECK_ERROR = "OK", "WARNING", "ERROR"


def check_template(context, cache_dir: pathlib.Path, body=None) -> list:
    """Every check a build would make, each reported rather than stopping at the first problem.

    Returns
    -------
    list of (str, str)
        (level, text) rows, level one of ``CHECK_OK``, ``CHECK_WARNING``, ``CHECK_ERROR``.
    """
    body = pick_body(context) if body is None else body
    why = why_not_template(context, body)
    if why:
        return [(CHECK_ERROR, why)]
    rig = armature_of(body)
    rows = []
    try:
        arrays = _read_rig(body, rig, _picked_uv_map(context))
    except HumanModelError as err:
        return [(CHECK_ERROR, str(err))]
    names = list(arrays["bone_names"])
    rows.append((CHECK_OK, "Units and facing: " + ("; ".join(arrays["frame_notes"]) or "metres, Z up, facing -Y")))
    bad = template_prepare.non_manifold_edges(arrays["face_vertex_counts"], arrays["face_vertices"])
    rows.append((CHECK_ERROR, f"Mesh: {len(bad)} non-manifold edges (shared by more than two faces)") if len(bad)
                else (CHECK_OK, f"Mesh: {len(arrays['vertices'])} vertices, no non-manifold edges"))
    weighted = np.unique(arrays["weight_vertex"][arrays["weight_value"] > 0])
    n = len(arrays["vertices"])
    if len(weighted) == 0:
        rows.append((CHECK_ERROR, "Weights: no vertex group named after a bone holds weight"))
    else:
        rows.append((CHECK_WARNING if len(weighted) < n else CHECK_OK,
                     f"Weights: {len(weighted)} of {n} vertices weighted to bones"))
    kb, _, convention, unmapped = template_prepare.map_kinect_joints(names, stored=arrays["kinect"])
    if unmapped and arrays["kinect"] is not None:
        kb, _, convention, unmapped = template_prepare.map_kinect_joints(names)
    rows.append((CHECK_ERROR, f"Bone names: no bone for {', '.join(unmapped)} (closest naming: {convention})")
                if unmapped else (CHECK_OK, "Bone names: " + ("the rig's stored mapping" if convention == "stored"
                                                              else f"{convention} names") + ", all 20 joints mapped"))
    try:
        scene_template = read_scene_template(context, body)
    except HumanModelError as err:
        if not any(level == CHECK_ERROR for level, _ in rows):
            rows.append((CHECK_ERROR, str(err)))
        return rows
    user = scene_template.user
    dev = user.template.metadata.get("initial_pose_deviation_deg", {})
    if dev:
        seg, worst = max(dev.items(), key=lambda kv: kv[1])
        rows.append((CHECK_OK, f"Pose: within {worst:.0f}° of the initial pose (largest: {seg})"))
    if arrays["rules_json"] is None:
        rows.append((CHECK_OK, "Bone rules: derived from the rest pose on first build"))
    elif user.rules_derived:
        rows.append((CHECK_WARNING, "Bone rules: the stored ones do not fit (stale); derived again"))
    else:
        rows.append((CHECK_OK, "Bone rules: stored, fit the mesh and rig"))
    for w in user.warnings:
        if "bone rules" not in w and w not in arrays["frame_notes"]:
            rows.append((CHECK_WARNING, w))
    folder = cache_folder(scene_template, cache_dir)
    if scene_template.key in _prepared or folder.is_dir():
        rows.append((CHECK_OK, f"Cached data: prepared ({_folder_size(folder) / 1e6:.1f} MB on disk)"))
    else:
        rows.append((CHECK_OK, "Cached data: none yet (the first build prepares it)"))
    return rows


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
    folder = cache_folder(scene_template, cache_dir)  # everything of this mesh and rig, so it can be cleared
    folder.mkdir(parents=True, exist_ok=True)
    if mesh_hash(t.vertices, t.face_vertex_counts, t.face_vertices) == _shipped_mesh_hash():
        anchors_path = SHIPPED_ANCHORS
    else:
        anchors_path = folder / "anchors.npz"
        if scene_template.user.rules_derived:
            rules = folder / "bone_rules.json"
            if not rules.is_file():
                rules.write_text(template_prepare.rules_to_json(
                    scene_template.user.rig_bone_names, t.rule_offsets, t.rule_indices, t.rule_weights))
    prepared = prepare_template(t, cache_dir=folder, anchors_path=anchors_path, params=params)
    _prepared[key] = prepared
    return prepared
