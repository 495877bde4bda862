"""Turning a user's own rigged mesh into a :class:`~.template.Template` the pipeline can use.

The Blender layer reads the mesh and its armature into plain arrays; this
module checks them (non-manifold edges, the pose against the shipped template's
initial pose, weights), maps the 20 Kinect joints onto the rig's bones by the
naming conventions of common rigs, derives bone rules when the mesh has none
(as ``makehuman.template_from_makehuman`` re-expresses MakeHuman's rules: an
affine combination of the nearest body vertices, ``template.affine_rule``) and
assembles the Template.

Names inside the core
---------------------
The core finds end parts (head, hands, feet) and limb bones by the shipped
template's bone names (``template.END_PART_BONES``, ``reshaping.REPOSE_BONES``).
A user's rig has its own names, so the Template handed to the core carries
*core names*: each bone a Kinect joint sits on is renamed to the shipped rig's
name for that joint ("mixamorig:LeftHand" -> "hand_l"); every other bone keeps
its own name. :attr:`UserTemplate.rig_bone_names` keeps the rig's real names,
in the same order, for writing back.

Frames: everything is in the body's object space (metres, Z up, facing -Y,
as the shipped template); the caller converts bone ends from armature space.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np

from . import user_files
from .body_parts import END_PARTS
from .errors import HumanModelError
from .makehuman import KINECT_JOINT_BONES
from .skeleton import JOINT_NAMES
from .template import Template, affine_rule, evaluate_rules, mesh_hash, shortest_arc_rotation

#: The shipped (MakeHuman game_engine) rig: joint -> (bone, position along it, 0 = head, 1 = tail);
#: the core names of the joints' bones.
GAME_ENGINE_JOINTS = KINECT_JOINT_BONES


def _options(value) -> list:
    """A table entry as its list of (bone, t) options, first found wins."""
    return [value] if isinstance(value, tuple) else list(value)


def _sided(left: dict, right_of) -> dict:
    out = dict(left)
    for joint, value in left.items():
        if joint.endswith("Left"):
            right = [(right_of(bone), t) for bone, t in _options(value)]
            out[joint[:-4] + "Right"] = right[0] if isinstance(value, tuple) else right
    return out


#: Mixamo rigs ("mixamorig:LeftArm"; the prefix before ":" varies and is ignored).
MIXAMO_JOINTS = _sided({
    "HipCenter": ("Hips", 0.0), "Spine": ("Spine1", 0.0), "ShoulderCenter": ("Neck", 0.0), "Head": ("Head", 0.5),
    "ShoulderLeft": ("LeftArm", 0.0), "ElbowLeft": ("LeftForeArm", 0.0), "WristLeft": ("LeftHand", 0.0),
    "HandLeft": ("LeftHandMiddle1", 0.0),
    "HipLeft": ("LeftUpLeg", 0.0), "KneeLeft": ("LeftLeg", 0.0), "AnkleLeft": ("LeftFoot", 0.0),
    "FootLeft": ("LeftToeBase", 0.0),
}, lambda b: b.replace("Left", "Right"))

def _prefixed(table: dict, prefix: str) -> dict:
    return {j: [(prefix + b, t) for b, t in _options(v)] for j, v in table.items()}


#: Blender's human metarig (Add > Armature > Human (Meta-Rig)), before Rigify generates the rig.
RIGIFY_METARIG_JOINTS = _sided({
    "HipCenter": ("spine", 0.0), "Spine": ("spine.002", 0.0), "ShoulderCenter": ("spine.004", 0.0),
    "Head": ("spine.006", 0.5),
    "ShoulderLeft": ("upper_arm.L", 0.0), "ElbowLeft": ("forearm.L", 0.0), "WristLeft": ("hand.L", 0.0),
    "HandLeft": [("f_middle.01.L", 0.0), ("hand.L", 1.0)],
    "HipLeft": ("thigh.L", 0.0), "KneeLeft": ("shin.L", 0.0), "AnkleLeft": ("foot.L", 0.0),
    "FootLeft": ("toe.L", 0.0),
}, lambda b: b.replace(".L", ".R"))

#: Rigify's generated deform bones ("DEF-upper_arm.L"; the ".001" halves of split limbs are not joints).
RIGIFY_JOINTS = _prefixed(RIGIFY_METARIG_JOINTS, "DEF-")

#: Character Creator 3/4 and iClone rigs ("CC_Base_L_Upperarm").
CHARACTER_CREATOR_JOINTS = _sided({
    "HipCenter": [("CC_Base_Hip", 0.0), ("CC_Base_Pelvis", 0.0)], "Spine": ("CC_Base_Spine01", 0.0),
    "ShoulderCenter": [("CC_Base_NeckTwist01", 0.0), ("CC_Base_Neck", 0.0)], "Head": ("CC_Base_Head", 0.5),
    "ShoulderLeft": ("CC_Base_L_Upperarm", 0.0), "ElbowLeft": ("CC_Base_L_Forearm", 0.0),
    "WristLeft": ("CC_Base_L_Hand", 0.0), "HandLeft": [("CC_Base_L_Mid1", 0.0), ("CC_Base_L_Hand", 1.0)],
    "HipLeft": ("CC_Base_L_Thigh", 0.0), "KneeLeft": ("CC_Base_L_Calf", 0.0), "AnkleLeft": ("CC_Base_L_Foot", 0.0),
    "FootLeft": ("CC_Base_L_ToeBase", 0.0),
}, lambda b: b.replace("_L_", "_R_"))

#: Conventions tried when the rig carries no stored mapping; the one that maps the most joints wins (the first on
#: a tie). "makehuman" is MakeHuman's game_engine rig, whose names are the Unreal Engine mannequin's (UE4 and UE5).
RIG_CONVENTIONS = {"makehuman": GAME_ENGINE_JOINTS, "mixamo": MIXAMO_JOINTS, "rigify": RIGIFY_JOINTS,
                   "rigify_metarig": RIGIFY_METARIG_JOINTS, "character_creator": CHARACTER_CREATOR_JOINTS}
#: How the conventions are named to the user.
CONVENTION_LABELS = {"makehuman": "MakeHuman / UE mannequin", "mixamo": "Mixamo", "rigify": "Rigify (DEF- bones)",
                     "rigify_metarig": "Rigify metarig", "character_creator": "Character Creator",
                     "stored": "the rig's stored mapping"}

#: Limb segments compared with the initial pose: name in the shipped metadata -> (joint from, joint to).
POSE_SEGMENT_JOINTS = {
    "upperarm_l": ("ShoulderLeft", "ElbowLeft"), "lowerarm_l": ("ElbowLeft", "WristLeft"),
    "upperarm_r": ("ShoulderRight", "ElbowRight"), "lowerarm_r": ("ElbowRight", "WristRight"),
    "thigh_l": ("HipLeft", "KneeLeft"), "calf_l": ("KneeLeft", "AnkleLeft"),
    "thigh_r": ("HipRight", "KneeRight"), "calf_r": ("KneeRight", "AnkleRight"),
}

#: End-part bones the core looks up by name, with the joint whose bone carries each name.
#: (``ball_*`` may also be any child of the foot bone, see :func:`core_bone_names`.)
CORE_NAME_JOINTS = {core: joint for joint, (core, _) in GAME_ENGINE_JOINTS.items()}


@dataclasses.dataclass(frozen=True)
class PrepareParams:
    """Options of the preparation.

    Attributes
    ----------
    rule_candidates : int
        Nearest body vertices a derived bone-end rule starts from (24, as the
        shipped template's rules); doubled while a weight exceeds
        ``max_rule_weight`` in magnitude, up to 8x.
    max_rule_weight : float
        Largest rule weight magnitude accepted (0.5): a joint well inside its
        vertices follows the body's shape instead of extrapolating.
    pose_tolerance_deg : float
        Largest angle left between a limb segment of the template handed to
        the core and the shipped template's initial pose (25°, checked after
        the pose normalisation).
    normalise_limit_deg : float
        Largest angle between a limb segment of the rig's *rest* pose and the
        initial pose that :func:`normalise_pose` turns (60°: an A-pose with
        straight elbows is ~47° off at the forearms, a T-pose ~50° at the upper
        arms); beyond it the rig is refused, naming the bone.
    normalise_min_deg : float
        Segments closer than this (1°) are left as they are (the shipped
        template itself is not touched).
    """

    rule_candidates: int = 24
    max_rule_weight: float = 0.5
    pose_tolerance_deg: float = 25.0
    normalise_limit_deg: float = 60.0
    normalise_min_deg: float = 1.0


@dataclasses.dataclass(frozen=True)
class PoseNormalisation:
    """A rig's rest pose turned into the initial pose for fitting, and the way back.

    Attributes
    ----------
    vertex_linear : (V, 3, 3) float64
    vertex_offset : (V, 3) float64
        Each vertex's blended skinning transform, rest -> initial pose:
        ``posed = vertex_linear @ rest + vertex_offset`` (template space, metres).
    turned_deg : dict of str to float
        The rig's bone name -> how far it was turned, degrees.
    """

    vertex_linear: np.ndarray
    vertex_offset: np.ndarray
    turned_deg: dict

    def to_rest(self, points: np.ndarray) -> np.ndarray:
        """(V, 3) positions of the posed mesh's vertices (e.g. a fitted result) -> the rig's rest pose."""
        p = np.asarray(points, np.float64) - self.vertex_offset
        return np.linalg.solve(self.vertex_linear, p[:, :, None])[:, :, 0]


def normalise_pose(vertices, heads, tails, parents, kinect_bones, kinect_t, weight_vertex, weight_bone,
                   weight_value, initial_pose: dict, bone_names, *, params: PrepareParams = PrepareParams()):
    """Turn the rig's limbs into the initial pose by skinning (upper limbs first, then the lower).

    Each limb segment (``POSE_SEGMENT_JOINTS``) further than
    ``params.normalise_min_deg`` from the initial pose's direction is turned
    about its first joint by the smallest rotation onto that direction,
    together with every bone below it; the mesh follows by linear blend
    skinning with its own weights.

    Parameters
    ----------
    vertices : (V, 3) float64
    heads, tails : (B, 3) float64
        Rest pose, template space.
    parents : (B,) int
    kinect_bones : (20,) int, kinect_t : (20,) float
    weight_vertex, weight_bone : (W,) int, weight_value : (W,) float
        Normalised skinning weights.
    initial_pose : dict
    bone_names : sequence of str
        The rig's names (for messages).

    Returns
    -------
    vertices, heads, tails : ndarray
        The posed mesh and rig (the inputs themselves when nothing needed turning).
    normalisation : PoseNormalisation or None

    Raises
    ------
    HumanModelError
        When a segment is more than ``params.normalise_limit_deg`` off, naming its bone and the angle.
    """
    v = np.asarray(vertices, np.float64)
    heads = np.asarray(heads, np.float64)
    tails = np.asarray(tails, np.float64)
    n_bones = len(heads)
    children = [[] for _ in range(n_bones)]
    for b, p in enumerate(np.asarray(parents)):
        if p >= 0:
            children[p].append(b)

    def below(bone):
        out, stack = [], [bone]
        while stack:
            x = stack.pop()
            out.append(x)
            stack.extend(children[x])
        return out

    rot = np.repeat(np.eye(3)[None], n_bones, axis=0)
    off = np.zeros((n_bones, 3))
    cur_h, cur_t = heads.copy(), tails.copy()

    def joint(j):
        i = JOINT_NAMES.index(j)
        b, t = int(kinect_bones[i]), float(kinect_t[i])
        return (1 - t) * cur_h[b] + t * cur_t[b]

    far, turned = [], {}
    order = [seg for seg in POSE_SEGMENT_JOINTS if not seg.startswith(("lowerarm", "calf"))] + \
            [seg for seg in POSE_SEGMENT_JOINTS if seg.startswith(("lowerarm", "calf"))]
    for seg in order:
        if seg not in initial_pose:
            continue
        a, b = POSE_SEGMENT_JOINTS[seg]
        pivot = joint(a)
        d = joint(b) - pivot
        ref = np.asarray(initial_pose[seg]["direction"], np.float64)
        if np.linalg.norm(d) < 1e-9:
            continue
        angle = float(np.degrees(np.arccos(np.clip(d @ ref / (np.linalg.norm(d) * np.linalg.norm(ref)), -1, 1))))
        bone = int(kinect_bones[JOINT_NAMES.index(a)])
        if angle > params.normalise_limit_deg:  # refused below; still turned so the segments below it are
            far.append((bone_names[bone], seg, angle))  # measured against it, as the user sees them
        if angle < params.normalise_min_deg or angle > 179.0:
            continue
        r = shortest_arc_rotation(d, ref)
        for x in below(bone):
            rot[x] = r @ rot[x]
            off[x] = r @ (off[x] - pivot) + pivot
            cur_h[x] = r @ (cur_h[x] - pivot) + pivot
            cur_t[x] = r @ (cur_t[x] - pivot) + pivot
        turned[bone_names[bone]] = angle
    if far:
        listed = "; ".join(f"{name!r} is {ang:.0f}° from it" for name, _, ang in far)
        what = {"upperarm": "upper arm", "lowerarm": "forearm", "thigh": "thigh", "calf": "shin"}
        segs = ", ".join(sorted({what[s.rsplit('_', 1)[0]] for _, s, _ in far}))
        raise HumanModelError(
            f"the rig's rest pose is too far from the initial pose to be turned into it ({segs}): {listed}, at "
            f"most {params.normalise_limit_deg:.0f}° can be turned. The initial pose has the arms about 40° down "
            "from horizontal with the elbows bent about 57° forward, and the legs nearly straight (A-pose and "
            "T-pose rest poses both work); pose the rig closer to it and apply the pose as the rest pose")
    if not turned:
        return v, heads, tails, None
    wv, wb, ww = (np.asarray(x) for x in (weight_vertex, weight_bone, weight_value))
    lin = np.zeros((len(v), 3, 3))
    shift = np.zeros((len(v), 3))
    np.add.at(lin, wv, ww[:, None, None] * rot[wb])
    np.add.at(shift, wv, ww[:, None] * off[wb])
    total = np.bincount(wv, weights=ww, minlength=len(v))
    lin[total <= 0] = np.eye(3)
    posed = np.einsum("vij,vj->vi", lin, v) + shift
    return posed, cur_h, cur_t, PoseNormalisation(vertex_linear=lin, vertex_offset=shift, turned_deg=turned)


@dataclasses.dataclass(frozen=True)
class UserTemplate:
    """A prepared user template.

    Attributes
    ----------
    template : Template
        With core bone names (see the module docstring).
    rig_bone_names : tuple of str
        The rig's own bone names, in the template's bone order.
    convention : str
        "stored", "makehuman", "mixamo" or "rigify": where the joint mapping came from.
    rules_derived : bool
        True when the bone rules were derived here (the mesh had none stored).
    warnings : list of str
    pose : PoseNormalisation or None
        How the template's vertices and bones were turned from the rig's rest
        pose into the initial pose (None: the rest pose is the initial pose).
        The bone rules refer to the rest pose: a fitted result goes back with
        ``pose.to_rest`` and the rig is the rules over it.
    """

    template: Template
    rig_bone_names: tuple
    convention: str
    rules_derived: bool
    warnings: list
    pose: PoseNormalisation | None = None


# --------------------------------------------------------------------------------------------------
# checks


def non_manifold_edges(face_vertex_counts: np.ndarray, face_vertices: np.ndarray) -> np.ndarray:
    """Edges shared by more than two faces.

    Parameters
    ----------
    face_vertex_counts : (F,) int
    face_vertices : (L,) int
        Blender's polygon layout.

    Returns
    -------
    (E, 2) int64
        Vertex pairs (smaller index first) of every edge used by three or more faces.
    """
    counts = np.asarray(face_vertex_counts, np.int64)
    loops = np.asarray(face_vertices, np.int64)
    if counts.sum() != len(loops):
        raise HumanModelError(f"face vertex counts sum to {counts.sum()}, but there are {len(loops)} face corners")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    nxt = np.arange(len(loops)) + 1
    ends = starts + counts  # one past each face's last corner
    last = ends - 1
    nxt[last] = starts  # each face closes on itself
    a, b = loops, loops[nxt]
    edges = np.sort(np.column_stack([a, b]), axis=1)
    uniq, n = np.unique(edges, axis=0, return_counts=True)
    return uniq[n > 2]


def pose_deviation(joints: np.ndarray, initial_pose: dict) -> dict:
    """Angle in degrees between each limb segment and the initial pose's.

    Parameters
    ----------
    joints : (20, 3) float64
        The rig's Kinect joints in its rest pose (``Template.joint_positions``), template space.
    initial_pose : dict
        The shipped template's ``metadata["initial_pose"]`` (segment -> {"direction": [x, y, z], ...}).

    Returns
    -------
    dict of str to float
        Segment name (``POSE_SEGMENT_JOINTS``) -> degrees.
    """
    out = {}
    for seg, (a, b) in POSE_SEGMENT_JOINTS.items():
        if seg not in initial_pose:
            continue
        d = joints[JOINT_NAMES.index(b)] - joints[JOINT_NAMES.index(a)]
        n = np.linalg.norm(d)
        if not np.isfinite(n) or n < 1e-9:
            out[seg] = 180.0
            continue
        ref = np.asarray(initial_pose[seg]["direction"], np.float64)
        c = float(np.clip(d @ ref / (n * np.linalg.norm(ref)), -1.0, 1.0))
        out[seg] = float(np.degrees(np.arccos(c)))
    return out


def check_pose(joints: np.ndarray, initial_pose: dict, *, params: PrepareParams = PrepareParams()) -> dict:
    """:func:`pose_deviation`, raising when a segment is further than the tolerance.

    Raises
    ------
    HumanModelError
        Naming the segments and their angles.
    """
    dev = pose_deviation(joints, initial_pose)
    far = {s: a for s, a in dev.items() if a > params.pose_tolerance_deg}
    if far:
        listed = ", ".join(f"{s} {a:.0f}°" for s, a in sorted(far.items()))
        raise HumanModelError(
            f"the rig's rest pose is too far from the initial pose (A-pose: arms about 40° from the body, "
            f"legs nearly straight): {listed} off, tolerance {params.pose_tolerance_deg:.0f}°. "
            "Apply a pose close to the A-pose as the rest pose first")
    return dev


# --------------------------------------------------------------------------------------------------
# joint mapping and names


def _strip_prefix(name: str) -> str:
    return name.rsplit(":", 1)[-1]


def map_kinect_joints(bone_names, *, stored: dict | None = None) -> tuple[np.ndarray, np.ndarray, str, list]:
    """Which bone each of the 20 Kinect joints sits on.

    Parameters
    ----------
    bone_names : sequence of str
        The rig's bones.
    stored : dict, optional
        joint -> [bone name, t] as stored on a prepared rig
        (``humanmodel_kinect_joints``); used as is when given.

    Returns
    -------
    bones : (20,) int32
        Bone index per joint (``skeleton.JOINT_NAMES`` order), -1 where unmapped.
    t : (20,) float64
        Position along the bone (0 = head, 1 = tail).
    convention : str
        "stored" or the ``RIG_CONVENTIONS`` key that mapped the most joints.
    unmapped : list of str
        Joints no bone was found for.
    """
    names = list(bone_names)
    if stored is not None:
        index = {n: i for i, n in enumerate(names)}
        bones = np.array([index.get(stored.get(j, [None])[0], -1) for j in JOINT_NAMES], np.int32)
        t = np.array([float(stored[j][1]) if j in stored else 0.0 for j in JOINT_NAMES])
        return bones, t, "stored", [j for j, b in zip(JOINT_NAMES, bones) if b < 0]
    stripped = {}
    for i, n in enumerate(names):
        stripped.setdefault(_strip_prefix(n).lower(), i)
    best = None
    for convention, table in RIG_CONVENTIONS.items():
        found = [next(((stripped[b.lower()], t) for b, t in _options(table[j]) if b.lower() in stripped),
                      (-1, _options(table[j])[0][1])) for j in JOINT_NAMES]
        bones = np.array([b for b, _ in found], np.int32)
        t = np.array([t for _, t in found], np.float64)
        score = int(np.sum(bones >= 0))
        if best is None or score > best[0]:
            best = (score, bones, t, convention)
    _, bones, t, convention = best
    return bones, t, convention, [j for j, b in zip(JOINT_NAMES, bones) if b < 0]


def core_bone_names(bone_names, bone_parents: np.ndarray, kinect_bones: np.ndarray) -> tuple:
    """The names the core uses for a rig's bones (see the module docstring).

    Each bone a Kinect joint sits on takes the shipped rig's name for that
    joint; a bone already called by a name that is now taken is suffixed
    ``.user``. ``ball_l``/``ball_r`` fall back to the first child of the foot
    bone when the toe joint shares the ankle's bone.

    Raises
    ------
    HumanModelError
        When the head, a hand or a foot cannot be told apart (two joints on one bone).
    """
    names = list(bone_names)
    wanted: dict[int, str] = {}
    for joint, (core, _) in GAME_ENGINE_JOINTS.items():
        b = int(kinect_bones[JOINT_NAMES.index(joint)])
        if b < 0 or b in wanted:
            continue
        wanted[b] = core
    for side, ankle in (("l", "AnkleLeft"), ("r", "AnkleRight")):
        if f"ball_{side}" not in wanted.values():
            foot = int(kinect_bones[JOINT_NAMES.index(ankle)])
            children = [c for c in np.flatnonzero(np.asarray(bone_parents) == foot).tolist() if c not in wanted]
            if not children:
                raise HumanModelError(f"the {'left' if side == 'l' else 'right'} foot bone {names[foot]!r} "
                                      "has no toe bone below it; the rig needs a toe bone under each foot")
            wanted[children[0]] = f"ball_{side}"
    for core in END_PARTS:  # each end part is the bone of its name
        if core not in wanted.values():
            raise HumanModelError(f"no bone of the rig could serve as {core!r}: two Kinect joints share its bone")
    taken = set(wanted.values())
    out = []
    for i, n in enumerate(names):
        if i in wanted:
            out.append(wanted[i])
        elif n in taken:
            out.append(n + ".user")
        else:
            out.append(n)
    if len(set(out)) != len(out):
        raise HumanModelError("the rig's bone names collide with HumanModel's after renaming; rename the bones")
    return tuple(out)


# --------------------------------------------------------------------------------------------------
# bone rules


def derive_bone_rules(vertices: np.ndarray, heads: np.ndarray, tails: np.ndarray, *,
                      params: PrepareParams = PrepareParams()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bone rules over body vertices reproducing the given bone ends exactly.

    Each end gets the closest-to-uniform affine combination
    (``template.affine_rule``) of its nearest ``rule_candidates`` vertices,
    the neighbourhood doubled until no weight exceeds ``max_rule_weight``
    (so the joint sits inside its vertices and follows the body's shape).

    Parameters
    ----------
    vertices : (V, 3) float64
    heads, tails : (B, 3) float64
        Bone ends in the same space, metres.

    Returns
    -------
    offsets : (2B + 1,) int64
    indices : (R,) int32
    weights : (R,) float64
        Rule ``k = 2 * bone + end`` as in ``Template.rule_offsets``.
    """
    from scipy.spatial import cKDTree

    v = np.asarray(vertices, np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) < 4:
        raise HumanModelError(f"bone rules need (V >= 4, 3) vertices, got shape {v.shape}")
    ends = np.empty((2 * len(heads), 3))
    ends[0::2], ends[1::2] = heads, tails
    tree = cKDTree(v)
    offsets, idx_all, w_all = [0], [], []
    for point in ends:
        k = min(params.rule_candidates, len(v))
        while True:
            _, near = tree.query(point, k=k)
            near = np.atleast_1d(near)
            idx, w = affine_rule(point, v[near], near)
            if np.abs(w).max() <= params.max_rule_weight or k >= min(8 * params.rule_candidates, len(v)):
                break
            k = min(2 * k, len(v))
        idx_all.append(idx)
        w_all.append(w)
        offsets.append(offsets[-1] + len(idx))
    return np.asarray(offsets, np.int64), np.concatenate(idx_all).astype(np.int32), np.concatenate(w_all)


def rules_from_json(raw: str, bone_names) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stored rules (``humanmodel_bone_rules``) reordered to ``bone_names``.

    Raises
    ------
    HumanModelError
        When the JSON is damaged or names bones the rig lacks (or misses some).
    """
    try:
        data = user_files.parse_json(raw, "humanmodel_bone_rules", "the bone rules HumanModel stored")  # bounded
        stored = list(data["bones"])
        offsets = np.asarray(data["offsets"], np.int64)
        indices = np.asarray(data["indices"], np.int64)
        weights = np.asarray(data["weights"], np.float64)
    except (HumanModelError, ValueError, KeyError, TypeError, OverflowError) as err:
        raise HumanModelError(f"the stored bone rules are damaged ({err}); delete humanmodel_bone_rules "
                              "to derive them again") from None
    missing = sorted(set(bone_names) - set(stored))
    if missing:
        raise HumanModelError(f"the stored bone rules lack bones {missing[:5]}; delete humanmodel_bone_rules "
                              "to derive them again")
    pos = {n: i for i, n in enumerate(stored)}
    new_off, new_idx, new_w = [0], [], []
    for n in bone_names:
        for e in (0, 1):
            k = 2 * pos[n] + e
            sl = slice(offsets[k], offsets[k + 1])
            new_idx.append(indices[sl])
            new_w.append(weights[sl])
            new_off.append(new_off[-1] + offsets[k + 1] - offsets[k])
    return (np.asarray(new_off, np.int64), np.concatenate(new_idx).astype(np.int32),
            np.concatenate(new_w).astype(np.float64))


#: Farthest a stored rule may put a bone end from the rig's rest pose and still count as made for this mesh
#: and rig (metres; a float32 round trip through Blender is ~1e-6 m, a remeshed copy is off by decimetres).
STALE_RULE_TOLERANCE_M = 0.005


def stale_rules(offsets: np.ndarray, indices: np.ndarray, weights: np.ndarray, vertices: np.ndarray,
                heads: np.ndarray, tails: np.ndarray, *, bone_names=None,
                tolerance_m: float = STALE_RULE_TOLERANCE_M) -> str:
    """Why stored bone rules were not made for this mesh and rig, or '' when they were.

    Rules made for a mesh reproduce its rig's rest pose over its rest
    vertices (to float precision); rules carried over to another mesh (a
    remeshed, decimated or edited copy) or kept after the rig was edited do not.

    Parameters
    ----------
    offsets : (2B + 1,) int, indices : (R,) int, weights : (R,) float
        Rules in the order of ``heads``/``tails`` (rule ``2 b + end``).
    vertices : (V, 3) float64
        The mesh's rest vertices, body space, metres.
    heads, tails : (B, 3) float64
        The rig's rest bone ends, same space.
    bone_names : sequence of str, optional
        The rig's names of those bones, for the message.

    Returns
    -------
    str
        Empty, or what does not fit (in the rig's terms: which bone, how far).
    """
    idx = np.asarray(indices, np.int64)
    v = np.asarray(vertices, np.float64)
    if len(offsets) != 2 * len(heads) + 1:
        return f"they hold {(len(offsets) - 1) // 2} bones, the rig {len(heads)}"
    if len(idx) and (idx.max() >= len(v) or idx.min() < 0):
        return f"they point at vertex {int(idx.max())}, the mesh has {len(v)}"
    ends = evaluate_rules(offsets, idx, weights, v)
    off = np.maximum(np.linalg.norm(ends[0::2] - heads, axis=1), np.linalg.norm(ends[1::2] - tails, axis=1))
    worst = int(np.argmax(off)) if len(off) else 0
    if len(off) and off[worst] > tolerance_m:
        name = repr(bone_names[worst]) if bone_names is not None else f"#{worst}"
        return f"they put bone {name} {off[worst]:.2f} m from its rest position"
    return ""


def rules_to_json(bone_names, offsets: np.ndarray, indices: np.ndarray, weights: np.ndarray) -> str:
    """The inverse of :func:`rules_from_json` (the format ``humanmodel_bone_rules`` stores)."""
    return json.dumps({"bones": list(bone_names), "offsets": np.asarray(offsets).tolist(),
                       "indices": np.asarray(indices).tolist(), "weights": np.asarray(weights).tolist()})


# --------------------------------------------------------------------------------------------------
# assembling


def template_from_rig(*, vertices, face_vertex_counts, face_vertices, face_uvs, bone_names, bone_parents,
                      bone_heads, bone_tails, bone_rolls, bone_connect, weight_vertex, weight_bone, weight_value,
                      initial_pose: dict, kinect: dict | None = None, rules_json: str | None = None,
                      metadata: dict | None = None, params: PrepareParams = PrepareParams()) -> UserTemplate:
    """Check a user's rigged mesh and assemble its :class:`Template`.

    Parameters
    ----------
    vertices : (V, 3) float64
        Body object space, metres, Z up, facing -Y.
    face_vertex_counts : (F,) int, face_vertices : (L,) int
    face_uvs : (L, 2) float or None
        None when the mesh has no UV map (a warning; the texture then has no layout).
    bone_names : sequence of str, bone_parents : (B,) int (-1 = root)
    bone_heads, bone_tails : (B, 3) float64
        Rest-pose bone ends in the body's object space.
    bone_rolls : (B,) float64, bone_connect : (B,) bool
    weight_vertex, weight_bone : (W,) int, weight_value : (W,) float
        Skinning weights as triples (only groups named after bones).
    initial_pose : dict
        The shipped template's ``metadata["initial_pose"]``.
    kinect : dict, optional
        A stored joint mapping (``map_kinect_joints``'s ``stored``).
    rules_json : str, optional
        Stored bone rules; derived when None.

    Raises
    ------
    HumanModelError
        No weights, non-manifold edges, unmapped joints, or a pose too far
        from the initial pose -- each message says which and what to do.
    """
    warnings: list[str] = []
    v = np.asarray(vertices, np.float64)
    counts = np.asarray(face_vertex_counts, np.int32)
    loops = np.asarray(face_vertices, np.int32)
    names = tuple(str(n) for n in bone_names)
    if len(names) == 0:
        raise HumanModelError("the armature has no bones")
    if len(counts) == 0:
        raise HumanModelError("the mesh has no faces")
    bad = non_manifold_edges(counts, loops)
    if len(bad):
        raise HumanModelError(f"the mesh has {len(bad)} non-manifold edges (shared by more than two faces), "
                              f"e.g. between vertices {bad[0].tolist()}; separate or remove those parts")
    wv = np.asarray(weight_vertex, np.int32)
    wb = np.asarray(weight_bone, np.int32)
    ww = np.asarray(weight_value, np.float64)
    keep = ww > 0
    wv, wb, ww = wv[keep], wb[keep], ww[keep]
    if len(wv) == 0:
        raise HumanModelError("the mesh has no skinning weights: add vertex groups named after the bones "
                              "(e.g. Ctrl+P > With Automatic Weights)")
    totals = np.bincount(wv, weights=ww, minlength=len(v))
    unweighted = int(np.sum(totals <= 0))
    if unweighted:
        warnings.append(f"{unweighted} vertices have no skinning weight; they stay where the nearest "
                        "weighted body part takes them only if an artist weights them")
    ww = ww / totals[wv]
    order = np.lexsort((wb, wv))
    wv, wb, ww = wv[order], wb[order], ww[order]

    kb, kt, convention, unmapped = map_kinect_joints(names, stored=kinect)
    if unmapped and kinect is not None:  # a stored mapping naming bones the rig no longer has
        kb, kt, convention, unmapped = map_kinect_joints(names)
        if not unmapped:
            warnings.append(f"the stored joint mapping (humanmodel_kinect_joints) names bones the rig lacks; "
                            f"the {convention} names of the rig were used instead")
    if unmapped:
        found = len(JOINT_NAMES) - len(unmapped)
        closest = (f"closest naming: {CONVENTION_LABELS.get(convention, convention)}, {found} of "
                   f"{len(JOINT_NAMES)} joints" if found else "no known naming matched any joint")
        raise HumanModelError(
            f"no bone found for the Kinect joints {', '.join(unmapped)} ({closest}); name the bones as a "
            f"{', '.join(v for k, v in CONVENTION_LABELS.items() if k != 'stored')} rig does, or map the joints "
            "to your bones in the panel (Template > Joint Mapping; stored in the rig's humanmodel_kinect_joints "
            "property, see the README)")
    parents = np.asarray(bone_parents, np.int32)
    core_names = core_bone_names(names, parents, kb)
    heads = np.asarray(bone_heads, np.float64)
    tails = np.asarray(bone_tails, np.float64)

    rules_derived = rules_json is None
    if not rules_derived:
        try:
            offsets, r_idx, r_w = rules_from_json(rules_json, names)
            why = stale_rules(offsets, r_idx, r_w, v, heads, tails, bone_names=names)
        except HumanModelError as err:
            why = str(err)
        if why:  # made for another mesh or rig: derived again from this rig's rest pose
            rules_derived = True
            warnings.append(f"the stored bone rules (humanmodel_bone_rules) were not made for this mesh and rig "
                            f"({why}); new rules were derived from the rig's rest pose")
    if rules_derived:
        offsets, r_idx, r_w = derive_bone_rules(v, heads, tails, params=params)
    fit_v, fit_heads, fit_tails, pose = normalise_pose(v, heads, tails, parents, kb, kt, wv, wb, ww, initial_pose,
                                                       names, params=params)
    if pose is not None:
        listed = ", ".join(f"{n} {a:.0f}°" for n, a in sorted(pose.turned_deg.items()))
        warnings.append(f"the rig's rest pose differs from the initial pose; for fitting its limbs were turned into "
                        f"it ({listed}) and the result is brought back to your rest pose")
    uvs = np.zeros((len(loops), 2), np.float32) if face_uvs is None else np.asarray(face_uvs, np.float32)
    if face_uvs is None:
        warnings.append("the mesh has no UV map; the baked texture has no layout to use")
    meta = dict(metadata or {})
    meta.setdefault("name", "user template")
    meta["rig_convention"] = convention
    template = Template(
        vertices=fit_v, face_vertex_counts=counts, face_vertices=loops, face_uvs=uvs, bone_names=core_names,
        bone_parents=parents, bone_heads=fit_heads, bone_tails=fit_tails,
        bone_rolls=np.asarray(bone_rolls, np.float64), bone_connect=np.asarray(bone_connect, bool),
        rule_offsets=offsets, rule_indices=r_idx, rule_weights=r_w, weight_vertex=wv, weight_bone=wb,
        weight_value=ww, kinect_bones=kb, kinect_t=kt, metadata=meta)
    meta["initial_pose_deviation_deg"] = check_pose(template.joint_positions(), initial_pose, params=params)
    return UserTemplate(template=template, rig_bone_names=names, convention=convention,
                        rules_derived=rules_derived, warnings=warnings, pose=pose)


def prepared_key(template: Template) -> str:
    """Cache key of a prepared template: its mesh plus its bones, 16 hex digits."""
    h = hashlib.sha256(mesh_hash(template.vertices, template.face_vertex_counts, template.face_vertices).encode())
    h.update(repr(template.bone_names).encode())
    h.update(np.ascontiguousarray(template.bone_heads, np.float64).tobytes())
    h.update(np.ascontiguousarray(template.bone_tails, np.float64).tobytes())
    return h.hexdigest()[:16]
