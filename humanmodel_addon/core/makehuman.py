"""Readers for MakeHuman's CC0 assets (as shipped in ``anny/data/mpfb2/``).

MakeHuman stores its base mesh Y-up in decimetres, facing +Z. HumanModel's
template convention is metres, Z up, facing -Y, feet on Z = 0; the mapping is
``(x, y, z)_obj -> 0.1 * (x, -z, y)`` followed by a vertical shift. The rig
files (``rig.*.json``) already hold Blender-space metres (Z up, facing -Y) with
the origin of the unshifted mesh, so they take the same vertical shift.
"""
from __future__ import annotations

import dataclasses
import gzip
import json
import pathlib

import numpy as np

from .errors import HumanModelError

#: Decimetres to metres.
OBJ_SCALE = 0.1


@dataclasses.dataclass(frozen=True)
class ObjMesh:
    """A Wavefront OBJ mesh split into its groups.

    Attributes
    ----------
    vertices : (V, 3) float64
        Positions in the file's own frame and units.
    uvs : (T, 2) float64
        Texture coordinates.
    groups : dict of str to (face_vertex_counts, face_vertices, face_uv_indices)
        Per ``g`` group: (F,) int32 corner counts, (L,) int32 vertex indices and
        (L,) int32 uv indices, zero-based, in file order.
    """

    vertices: np.ndarray
    uvs: np.ndarray
    groups: dict


def read_obj(path: str | pathlib.Path) -> ObjMesh:
    """Read an OBJ file (``v``, ``vt``, ``g``, ``f`` records; others ignored)."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise HumanModelError(f"MakeHuman base mesh not found: {path} (expected anny/data/mpfb2/3dobjs/base.obj)")
    verts, uvs = [], []
    groups: dict[str, tuple[list, list, list]] = {}
    current = groups.setdefault("default", ([], [], []))
    for line in path.read_text().splitlines():
        if line.startswith("v "):
            verts.append([float(t) for t in line.split()[1:4]])
        elif line.startswith("vt "):
            uvs.append([float(t) for t in line.split()[1:3]])
        elif line.startswith("g "):
            current = groups.setdefault(line.split()[1], ([], [], []))
        elif line.startswith("f "):
            corners = line.split()[1:]
            current[0].append(len(corners))
            for c in corners:
                parts = c.split("/")
                current[1].append(int(parts[0]) - 1)
                current[2].append(int(parts[1]) - 1 if len(parts) > 1 and parts[1] else -1)
    out = {
        name: (np.asarray(c, np.int32), np.asarray(v, np.int32), np.asarray(t, np.int32))
        for name, (c, v, t) in groups.items() if c
    }
    return ObjMesh(np.asarray(verts, np.float64), np.asarray(uvs, np.float64), out)


def obj_to_template_frame(points: np.ndarray) -> np.ndarray:
    """Map OBJ points (Y up, decimetres, facing +Z) to metres, Z up, facing -Y (no shift).

    Parameters
    ----------
    points : (N, 3) float64

    Returns
    -------
    (N, 3) float64
    """
    p = np.asarray(points, np.float64)
    return OBJ_SCALE * np.stack([p[:, 0], -p[:, 2], p[:, 1]], axis=1)


def read_rig(path: str | pathlib.Path) -> dict:
    """Read an MPFB ``rig.*.json``: bone name -> {head, tail, parent, roll, use_connect}."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise HumanModelError(f"MakeHuman rig not found: {path} (expected rigs/standard/rig.game_engine.json)")
    rig = json.loads(path.read_text())
    for name, bone in rig.items():
        for key in ("head", "tail", "parent", "roll"):
            if key not in bone:
                raise HumanModelError(f"rig {path.name}: bone {name!r} has no {key!r}")
    return rig


def read_weights(path: str | pathlib.Path) -> dict:
    """Read an MPFB ``weights.*.json``: bone name -> list of (vertex index, weight)."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise HumanModelError(f"MakeHuman weights not found: {path}")
    data = json.loads(path.read_text())
    if "weights" not in data:
        raise HumanModelError(f"{path.name}: expected a top-level 'weights' table")
    return data["weights"]


def read_target(path: str | pathlib.Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a MakeHuman ``.target`` (optionally gzipped): vertex indices and OBJ-frame offsets.

    Returns
    -------
    indices : (K,) int32
    offsets : (K, 3) float64
        In the OBJ frame and units (decimetres, Y up).
    """
    path = pathlib.Path(path)
    opener = gzip.open if path.suffix == ".gz" else open
    idx, off = [], []
    with opener(path, "rt") as fh:
        for line in fh:
            parts = line.split()
            if len(parts) == 4 and not line.startswith("#"):
                idx.append(int(parts[0]))
                off.append([float(t) for t in parts[1:]])
    return np.asarray(idx, np.int32), np.asarray(off, np.float64).reshape(-1, 3)


#: Common joint -> (bone, position along it: 0 = head, 1 = tail) on the game_engine rig.
KINECT_JOINT_BONES = {
    "HipCenter": ("pelvis", 0.0), "Spine": ("spine_02", 0.0), "ShoulderCenter": ("neck_01", 0.0),
    "Head": ("head", 0.5),
    "ShoulderLeft": ("upperarm_l", 0.0), "ElbowLeft": ("lowerarm_l", 0.0), "WristLeft": ("hand_l", 0.0),
    "HandLeft": ("middle_01_l", 0.0),
    "ShoulderRight": ("upperarm_r", 0.0), "ElbowRight": ("lowerarm_r", 0.0), "WristRight": ("hand_r", 0.0),
    "HandRight": ("middle_01_r", 0.0),
    "HipLeft": ("thigh_l", 0.0), "KneeLeft": ("calf_l", 0.0), "AnkleLeft": ("foot_l", 0.0),
    "FootLeft": ("ball_l", 0.0),
    "HipRight": ("thigh_r", 0.0), "KneeRight": ("calf_r", 0.0), "AnkleRight": ("foot_r", 0.0),
    "FootRight": ("ball_r", 0.0),
}

#: Candidates per re-expressed bone rule (nearest body vertices), doubled until
#: the joint is a convex combination of them with no weight above MAX_RULE_WEIGHT.
RULE_CANDIDATES = 24
MAX_RULE_WEIGHT = 0.5

#: A sided bone's weight on a vertex this far (metres) across the midline is a stray.
STRAY_WEIGHT_MARGIN = 0.01


def template_from_makehuman(mpfb_dir: str | pathlib.Path, *, rig_name: str = "game_engine",
                            source: str = "") -> "Template":
    """Build the HumanModel template from MakeHuman's base mesh, rig and weights.

    Keeps only the ``body`` group of ``base.obj`` (helpers and joint cubes
    dropped), converts to metres / Z up / facing -Y with the feet on Z = 0,
    evaluates each bone end from the rig's own rule on the full base mesh and
    re-expresses it as a rule over body vertices only, and keeps the skinning
    weights of body vertices normalised to sum to 1.

    Parameters
    ----------
    mpfb_dir : path
        The ``anny/data/mpfb2`` folder.
    rig_name : str
        Which ``rigs/standard/rig.<name>.json`` / ``weights.<name>.json``.
    source : str
        Provenance text stored in the template metadata.
    """
    from scipy.spatial import cKDTree

    from .skeleton import JOINT_NAMES
    from .template import Template

    mpfb_dir = pathlib.Path(mpfb_dir)
    obj = read_obj(mpfb_dir / "3dobjs" / "base.obj")
    rig = read_rig(mpfb_dir / "rigs" / "standard" / f"rig.{rig_name}.json")
    weights = read_weights(mpfb_dir / "rigs" / "standard" / f"weights.{rig_name}.json")
    if "body" not in obj.groups:
        raise HumanModelError("base.obj has no 'body' group")

    counts, fverts, fuvs = obj.groups["body"]
    body_ids = np.unique(fverts)
    remap = np.full(len(obj.vertices), -1, np.int64)
    remap[body_ids] = np.arange(len(body_ids))
    all_metric = obj_to_template_frame(obj.vertices)
    shift = np.array([0.0, 0.0, -all_metric[body_ids, 2].min()])
    all_metric += shift
    # Rounded to float32 so the pure core and Blender (float32 positions) agree exactly.
    vertices = all_metric[body_ids].astype(np.float32).astype(np.float64)
    face_vertices = remap[fverts].astype(np.int32)
    face_uvs = obj.uvs[fuvs].astype(np.float32)

    names = tuple(rig)  # file order is deterministic (JSON object order)
    index = {n: i for i, n in enumerate(names)}
    parents = np.array([index[rig[n]["parent"]] if rig[n]["parent"] else -1 for n in names], np.int32)
    tree = cKDTree(vertices)
    ends = np.zeros((2 * len(names), 3))
    offsets, rule_idx, rule_w = [0], [], []
    rule_mismatches: dict[str, float] = {}
    for b, name in enumerate(names):
        for e, key in enumerate(("head", "tail")):
            spec = rig[name][key]
            src = _rule_source_vertices(spec, obj)
            point = all_metric[src].mean(axis=0)
            expected = np.asarray(spec["default_position"], np.float64) + shift
            mismatch = float(np.linalg.norm(point - expected))
            if mismatch > 2e-3:  # the rule wins (it is what follows the mesh); keep a record
                rule_mismatches[f"{name}.{key}"] = round(mismatch, 6)
            if np.all(remap[src] >= 0):
                idx = remap[src].astype(np.int32)
                w = np.full(len(idx), 1.0 / len(idx))
            else:
                # Grow the neighbourhood until the joint sits well inside it (no
                # large extrapolating weights), so the rule follows the body's shape.
                idx, w = _surface_rule(point, vertices, tree)
            ends[2 * b + e] = point
            rule_idx.append(idx)
            rule_w.append(w)
            offsets.append(offsets[-1] + len(idx))

    wv, wb, ww = [], [], []
    for name, pairs in weights.items():
        if name not in index:
            raise HumanModelError(f"weights name bone {name!r}, which the rig lacks")
        for vid, w in pairs:
            if remap[vid] >= 0 and w > 0:
                wv.append(remap[vid])
                wb.append(index[name])
                ww.append(w)
    wv, wb, ww = np.asarray(wv, np.int32), np.asarray(wb, np.int32), np.asarray(ww, np.float64)
    # MakeHuman's weights carry a few stray entries of left bones on the right
    # side and vice versa (< 1%); drop them so a limb never pulls the other side.
    side = np.array([1.0 if n.endswith("_l") else -1.0 if n.endswith("_r") else 0.0 for n in names])
    stray = side[wb] * vertices[wv, 0] < -STRAY_WEIGHT_MARGIN
    wv, wb, ww = wv[~stray], wb[~stray], ww[~stray]
    totals = np.bincount(wv, weights=ww, minlength=len(vertices))
    if np.any(totals <= 0):
        raise HumanModelError(f"{int(np.sum(totals <= 0))} body vertices have no skinning weight")
    ww = ww / totals[wv]
    order = np.lexsort((wb, wv))

    heads, tails = ends[0::2], ends[1::2]
    kinect_bones = np.array([index[KINECT_JOINT_BONES[j][0]] for j in JOINT_NAMES], np.int32)
    kinect_t = np.array([KINECT_JOINT_BONES[j][1] for j in JOINT_NAMES], np.float64)
    metadata = {
        "name": "HumanModel template (MakeHuman hm08 body)",
        "source": source,
        "credit": "Base mesh, rig and weights: MakeHuman (makehumancommunity.org), released under CC0 1.0.",
        "rig": rig_name,
        "rule_vs_rig_file_mismatch_m": rule_mismatches,
        "stray_cross_side_weights_dropped": int(stray.sum()),
        "initial_pose": initial_pose_angles(heads, tails, names),
    }
    return Template(
        vertices=vertices, face_vertex_counts=counts.astype(np.int32), face_vertices=face_vertices,
        face_uvs=face_uvs, bone_names=names, bone_parents=parents, bone_heads=heads, bone_tails=tails,
        bone_rolls=np.array([float(rig[n]["roll"]) for n in names]),
        bone_connect=np.array([bool(rig[n].get("use_connect", False)) for n in names]),
        rule_offsets=np.asarray(offsets, np.int64), rule_indices=np.concatenate(rule_idx).astype(np.int32),
        rule_weights=np.concatenate(rule_w), weight_vertex=wv[order], weight_bone=wb[order],
        weight_value=ww[order], kinect_bones=kinect_bones, kinect_t=kinect_t, metadata=metadata)


def _surface_rule(point: np.ndarray, vertices: np.ndarray, tree) -> tuple:
    """A bone end as a weighted mean of nearby body vertices.

    Convex when possible (the joint inside a ring of surface vertices, growing
    the neighbourhood from RULE_CANDIDATES up to 32 times that); for an end
    outside the body (a fingertip, the skull's top, the root between the
    feet) the affine rule over the smallest neighbourhood whose weights stay
    within MAX_RULE_WEIGHT.
    """
    from .template import affine_rule, rule_is_convex

    k = RULE_CANDIDATES
    while k <= 32 * RULE_CANDIDATES:
        _, near = tree.query(point, k=k)
        idx, w = affine_rule(point, vertices[near], near)
        if rule_is_convex(w) and w.max() <= MAX_RULE_WEIGHT:
            return idx, w
        k *= 2
    k = RULE_CANDIDATES
    while True:
        _, near = tree.query(point, k=k)
        idx, w = affine_rule(point, vertices[near], near, convex=False)
        if np.abs(w).max() <= MAX_RULE_WEIGHT or k >= 8 * RULE_CANDIDATES:
            return idx, w
        k *= 2


def _rule_source_vertices(spec: dict, obj: ObjMesh) -> np.ndarray:
    """Full-mesh vertex indices an MPFB bone-end rule averages."""
    strategy = spec.get("strategy")
    if strategy == "CUBE":
        group = obj.groups.get(spec["cube_name"])
        if group is None:
            raise HumanModelError(f"base.obj has no joint cube {spec['cube_name']!r}")
        return np.unique(group[1])
    if strategy == "MEAN":
        return np.asarray(spec["vertex_indices"], np.int64)
    if strategy == "VERTEX":
        return np.asarray([spec["vertex_index"]], np.int64)
    raise HumanModelError(f"unknown bone rule strategy {strategy!r}")


#: Limb segments whose angles define the initial pose: (joint from, joint to) by bone ends.
POSE_SEGMENTS = {
    "upperarm_l": ("upperarm_l", "lowerarm_l"), "lowerarm_l": ("lowerarm_l", "hand_l"),
    "upperarm_r": ("upperarm_r", "lowerarm_r"), "lowerarm_r": ("lowerarm_r", "hand_r"),
    "thigh_l": ("thigh_l", "calf_l"), "calf_l": ("calf_l", "foot_l"),
    "thigh_r": ("thigh_r", "calf_r"), "calf_r": ("calf_r", "foot_r"),
}


def initial_pose_angles(heads: np.ndarray, tails: np.ndarray, names: tuple) -> dict:
    """Arm and leg angles of the rest pose, degrees.

    For each limb segment (head of one bone to head of the next): the angle from
    straight down (-Z) measured in the frontal XZ plane (``abduction``, positive
    away from the body's midline) and the forward tilt toward -Y
    (``flexion``), plus the unit direction in template space.
    """
    out = {}
    index = {n: i for i, n in enumerate(names)}
    for seg, (a, b) in POSE_SEGMENTS.items():
        d = heads[index[b]] - heads[index[a]]
        d = d / np.linalg.norm(d)
        side = 1.0 if seg.endswith("_l") else -1.0
        abduction = np.degrees(np.arctan2(side * d[0], -d[2]))
        flexion = np.degrees(np.arctan2(-d[1], -d[2]))
        out[seg] = {"abduction_deg": round(float(abduction), 4), "flexion_deg": round(float(flexion), 4),
                    "direction": [round(float(c), 6) for c in d]}
    return out
