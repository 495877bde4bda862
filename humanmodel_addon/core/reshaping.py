"""Reshaping the template to a participant (dissertation §5.2, §3.4–3.5).

Stages, each one step of ``pipeline.STAGES`` (the orchestrator calls the
function named beside it, shows its progress and can cancel after it; plain
data in and out), each result kept for display in :class:`ReshapeResult`
(:func:`reshape_result`):

1. *Placement and segmentation* (:func:`segment`): a similarity (scale, rotation, translation) taking template
   space to the color camera, fitted to the participant's skeleton (torso,
   head and leg joints: height, hip centre, facing). Optionally — beyond the
   dissertation — the template's rig is first posed to the participant's limb
   angles through its own skinning weights (``repose``), so arm and leg angles
   that differ from the A-pose do not become shape; the targets are brought
   back to the rest pose before decoding.
   The contour is cut into eight body-part paths at the projected joints
   (:mod:`.segmentation`, §5.3.1) and the head sized by its skull's outline.
2. *End parts* (:func:`refit_end_parts`, beyond the dissertation): the shoulders',
   knees' and ankles' depth is re-measured on the depth image
   (:mod:`.depth_joints`); the head, hands and feet are placed by their
   stretch of the segmented contour
   (:mod:`.contour_joints`), which refits the skeleton's ends.
3. *Matching* (:func:`match_anchors`): the limbs of a copy of the template
   are turned and stretched onto the refitted joints (``limb_guide``) so
   correspondences are sought where the participant's knees and elbows are;
   the placed (guided) template's edge anchors, projected,
   matched to the eight contour paths by the HMM of §3.4 (or, in the
   ``kraevoy`` baseline, one path and all anchors, as for Table 6.2).
4. *Anchor targets* (:func:`place_anchor_targets`): a matched edge anchor moves to its contour point in the
   image plane at its own depth; end anchors move rigidly (§5.2.1: head by a
   similarity from the neck and head joints, hands and feet by the
   translation of the wrists and ankles), then, with ``contour_joints``, by
   the image shift that puts each on its outline (depth from the joints).
5. *Decoding* (:func:`decode_shape`): the mean-value engine (§3.5) from the targets, in the
   template's rest space; the result is the participant's shape in the
   template's object space, rest pose, same topology.
6. *Front surface from depth* (:func:`fit_front`, beyond the dissertation,
   ``depth_surface``, then ``body_prior``):
   the decoded model's sensor-facing vertices read the depth image and the
   model moves along the color camera's rays onto it
   (:mod:`.depth_surface`), which leaves its outline, hence the contour fit,
   exactly as decoded; ``ReshapeResult.contour_vertices`` keeps the
   contour-only shape. Last (``untangle``, beyond the dissertation, issue
   20), faces these steps turned inside out and edges they stretched are
   smoothed away (:mod:`.untangle`), on any topology.

Frames: template space (metres, Z up, facing -Y); the color camera frame
(OpenCV axes, metres); pixels ``(x, y)`` of the color image.
"""
from __future__ import annotations

import dataclasses
import pathlib
import time
from typing import Optional

import numpy as np

from . import mean_value
from .anchors import Anchors
from .camera import back_project, project_points
from .capture import NOT_TRACKED, Capture
from .body_parts import PART_JOINTS
from .body_prior import PriorParams, ShapeSpace, prior_back
from .contour_joints import ContourJoints, ContourJointsParams, fit_contour_joints
from .depth_joints import DepthJointsParams, joint_depth_offsets
from .depth_surface import (DepthSurface, DepthSurfaceParams, fit_depth_surface, mesh_laplacian, move_along_rays,
                            rigid_groups_basis)
from .contour_matching import (MatchingParams, anchor_targets_2d, match_path, match_spacing_path,
                               path_corner_ends)
from .errors import HumanModelError
from .floor_contact import FloorContact, FloorContactParams, floor_in_color, shin_weights, soles_on_floor
from .mean_value.decoding import similarity_fit
from .mesh import vertex_normals
from .raster import quads_to_triangles
from .segmentation import PATH_NAMES, Segmentation, SegmentationParams, pixel_scale, segment_contour
from .skeleton import JOINT_NAMES
from .template import Template, mesh_hash, pose_transforms, shortest_arc_rotation, skin
from .untangle import UntangleParams, untangle

#: Joints that fix the placement (arms excluded: their angles vary around the A-pose).
PLACEMENT_JOINTS = ("HipCenter", "Spine", "ShoulderCenter", "Head", "ShoulderLeft", "ShoulderRight",
                    "HipLeft", "HipRight", "KneeLeft", "KneeRight", "AnkleLeft", "AnkleRight")

#: Limb bones posed by ``repose``: bone -> (joint at its head, joint at its tail), parents first.
REPOSE_BONES = (("upperarm_l", "ShoulderLeft", "ElbowLeft"), ("lowerarm_l", "ElbowLeft", "WristLeft"),
                ("upperarm_r", "ShoulderRight", "ElbowRight"), ("lowerarm_r", "ElbowRight", "WristRight"),
                ("thigh_l", "HipLeft", "KneeLeft"), ("calf_l", "KneeLeft", "AnkleLeft"),
                ("thigh_r", "HipRight", "KneeRight"), ("calf_r", "KneeRight", "AnkleRight"))

#: End part -> the joint whose motion carries it (the head also turns about the neck);
#: the part's bone of the same name hangs from that joint.
END_PART_JOINTS = {part: joints[0] for part, joints in PART_JOINTS.items()}


@dataclasses.dataclass(frozen=True)
class ReshapeParams:
    """Options of the reshaping.

    Attributes
    ----------
    mode : {"segmented", "kraevoy"}
        "segmented": eight paths (ours); "kraevoy": the baseline of Table 6.2,
        Kraevoy's unsegmented matching: the contour (less the head, hands and
        feet, where the template has no edge anchors) as one path, all edge
        anchors as one set, free ends.
    repose : bool
        Pose the template's limbs to the participant's joint angles first.
    head_scale_from_face : bool
        Scale the head by the face tracker's scale when the capture has one
        (and ``head_from_outline`` could not measure it).
    head_from_outline : bool
        Size the head by the width of the skull on its stretch of the contour
        over the placed template head's (beyond the dissertation, which scales
        it with the body). On the simulator (6 tuning participants, seed 5)
        the head's per-vertex error fell from 14.7 mm with the body's scale
        and 15.2 mm with the face tracker's to 11.7 mm.
    head_tilt_from_joints : bool
        Turn the head about the neck to the sensor's neck→head direction
        (§5.2.1). Off by default: two joints 15 cm apart with 1-3 cm of noise
        tilt the head by up to 10 degrees (the sample's tilted head); the head
        keeps the body's orientation and its outline places it (head error
        28.8 -> 15.2 mm on the tuning participants).
    hands_from_forearm : bool
        Turn each hand about its wrist as the participant's forearm is turned
        from the template's rest pose before its outline places it (beyond
        §5.2.1, which only translates it with the wrist). Not with ``repose``,
        whose posed template already turns them.
    limb_guide : bool
        Look for each anchor's contour point near where it would be if the
        template's limbs had the participant's joint positions (lengths and
        angles from the skeleton; :func:`limb_guide_transforms`). Beyond the
        dissertation: with the similarity placement alone, a participant with
        longer legs than the template has knee anchors matched to thigh points,
        and the mesh slides along the limb. Used for the matching only; the
        decoded shape comes from the template's own encoding as before.
        Not applied with ``repose``, whose posed template already turns the
        limbs (``make bench``: the guide on top of it made the Diff worse).
    contour_joints : bool
        Place the head, hands and feet by their outline and refit the
        skeleton's ends to it (:func:`.contour_joints.fit_contour_joints`)
        before the limb guide and the end anchors use them. Beyond the
        dissertation: §5.2.1 moves them with the sensor's joints, whose noise
        then becomes the rig's (``make bench``, rig section).
    contour_fit : ContourJointsParams
        Its options.
    depth_joints : bool
        Re-measure the shoulders', knees' and ankles' depth on the depth image
        (:func:`.depth_joints.joint_depth_offsets`; needs the body index)
        before the contour fit and the limb guide use them. Beyond the
        dissertation.
    depth_fit : DepthJointsParams
        Its options.
    depth_surface : bool
        Put the decoded model's front on the depth image (needs the depth
        image and the body index; see :mod:`.depth_surface`). False is the
        contour-only fit.
    depth_surface_fit : DepthSurfaceParams
        Its options.
    depth_unread_parts : tuple of str
        End parts whose depth readings the depth fit leaves out; they keep
        the depth the outline fit gave them (their joints' re-measured depth)
        and move only with their neighbours. The feet by default: their
        readings (the top of a foot seen at a grazing angle, next to the
        floor) put them 20-40 mm too far on the tuning population (foot depth
        error -1 mm mean before the depth fit, +25 mm after).
    feet_on_floor : bool
        With the depth fit run (not with ``repose``): each foot moved along
        the floor's normal onto the floor plane the depth image shows, the
        shin following (:mod:`.floor_contact`). On the tuning population the
        contour's soles ran up to 4 px past the true ones (floor the matte
        took for the person): the soles 0-29 mm under the floor.
    floor_contact : FloorContactParams
        Its options.
    body_prior : bool
        With a shape space for the template (the shipped one's MakeHuman
        targets, :mod:`.body_prior`) and the depth fit run (not with
        ``repose``): the torso's and legs' vertices neither the outline nor
        the depth saw (the back) take the depth of the shape fitted to the
        rest, along the camera's rays (so the outline is unchanged).
    prior : PriorParams
        Its options.
    match_anchor_spacing : bool
        Resample each contour path at its anchors' spacing before matching
        (see ``contour_matching.match_spacing_path``); False matches the
        segmentation's 3-px points directly.
    matching, segmentation : the stages' parameters.
    untangle : bool
        Smooth the displacement around faces the previous stages turned inside
        out and edges they stretched (:mod:`.untangle`; beyond the
        dissertation, issue 20).
    untangle_fit : UntangleParams
        Its options.
    mean_value : MeanValueParams
        The decode schedule, ``mean_value.RECOMMENDED``: vertex splits, then
        full-mesh Gauss-Newton steps with secant (L-BFGS) corrections until a
        step gains less than 1e-12 of G; ``make bench`` shows it reaching a
        G(V') no higher than the flat Gauss-Newton's and the dissertation's
        schedule's, in a fraction of their time.
    """

    mode: str = "segmented"
    repose: bool = False
    head_scale_from_face: bool = True
    head_from_outline: bool = True
    head_tilt_from_joints: bool = False
    hands_from_forearm: bool = True
    match_anchor_spacing: bool = True
    limb_guide: bool = True
    contour_joints: bool = True
    contour_fit: ContourJointsParams = ContourJointsParams()
    depth_joints: bool = True
    depth_fit: DepthJointsParams = DepthJointsParams()
    depth_surface: bool = True
    depth_surface_fit: DepthSurfaceParams = DepthSurfaceParams()
    depth_unread_parts: tuple = ("foot_l", "foot_r")
    feet_on_floor: bool = True
    floor_contact: FloorContactParams = FloorContactParams()
    body_prior: bool = True
    prior: PriorParams = PriorParams()
    untangle: bool = True
    untangle_fit: UntangleParams = UntangleParams()
    matching: MatchingParams = MatchingParams()
    segmentation: SegmentationParams = SegmentationParams()
    mean_value: mean_value.MeanValueParams = mean_value.RECOMMENDED

    def __post_init__(self):
        if self.mode not in ("segmented", "kraevoy"):
            raise HumanModelError(f"reshaping mode {self.mode!r} is unknown; expected 'segmented' or 'kraevoy'")


@dataclasses.dataclass(frozen=True)
class Placement:
    """Template space -> color camera: ``x_cam = scale * rotation @ x + translation``."""

    scale: float
    rotation: np.ndarray
    translation: np.ndarray

    def apply(self, points: np.ndarray) -> np.ndarray:
        return self.scale * np.asarray(points) @ self.rotation.T + self.translation

    def inverse(self, points: np.ndarray) -> np.ndarray:
        return (np.asarray(points) - self.translation) @ self.rotation / self.scale


@dataclasses.dataclass(frozen=True)
class ReshapeResult:
    """The participant's shape and every intermediate result.

    Attributes
    ----------
    vertices : (V, 3) float64
        The reshaped template, template object space, rest pose.
    placement : Placement
    posed_rest : (V, 3) float64
        The template as matched (posed when ``repose``), template space.
    segmentation : Segmentation or None
        None in the ``kraevoy`` mode.
    anchor_sets : tuple of (n_k,) int64
        The edge anchors (vertex indices) of each matched set: the eight
        paths' sets, or one set of all edge anchors in the ``kraevoy`` mode.
    anchor_xy : tuple of (n_k, 2) float64
        Projected edge anchors per matched set.
    target_xy : tuple of (n_k, 2) float64
        Their image targets.
    matched : tuple of (n_k,) bool
        Which anchors kept a contour point (the others were interpolated).
    anchor_targets : (A, 3) float64
        Targets of the encoding's anchors, template rest space.
    decode : mean_value.DecodeResult
    timings : dict of str to float
        Seconds per stage.
    reposed : bool
        Whether the template was posed to the participant's limb angles before
        matching (``ReshapeParams.repose``): then the model is posed the same
        way to meet its capture (:func:`model_camera_vertices`).
    joints_cam : (20, 3) float64
        The sensor's skeleton: color camera frame, misregistration removed
        (before the depth and outline refits, whose result is
        ``contour_joints.joints_cam``).
    contour_joints : ContourJoints or None
        The skeleton refitted to the depth image and the outline (None when
        ``contour_joints`` is off or in the ``kraevoy`` mode).
    contour_vertices : (V, 3) float64 or None
        The decoded shape before the depth fit (the contour-only result, as
        decoded: before the untangle stage), template rest space; None when
        the depth fit did not run.
    depth_surface : DepthSurface or None
        The depth fit (None when it did not run).
    prior_body : (V, 3) float64 or None
        The shape-space body fitted by the prior (None when the prior was not used).
    floor_contact : FloorContact or None
        How the feet were put on the floor (``FrontSurface.floor_contact``).
    """

    vertices: np.ndarray
    placement: Placement
    posed_rest: np.ndarray
    segmentation: Optional[Segmentation]
    anchor_sets: tuple
    anchor_xy: tuple
    target_xy: tuple
    matched: tuple
    anchor_targets: np.ndarray
    decode: mean_value.DecodeResult
    timings: dict
    reposed: bool = False
    joints_cam: Optional[np.ndarray] = None
    contour_joints: Optional[ContourJoints] = None
    contour_vertices: Optional[np.ndarray] = None
    depth_surface: Optional[DepthSurface] = None
    prior_body: Optional[np.ndarray] = None
    floor_contact: Optional[FloorContact] = None


def encoding_anchor_indices(anchors: Anchors) -> np.ndarray:
    """The vertices the decode prescribes: every edge and end anchor, sorted."""
    return np.unique(np.concatenate([anchors.edge_indices, anchors.end_indices]))


def template_encoding(template: Template, anchors: Anchors, *, cache_dir: str | pathlib.Path | None = None,
                      params: mean_value.MeanValueParams = mean_value.MeanValueParams()) -> mean_value.Encoding:
    """The template's mean-value encoding over its anchors, from ``cache_dir`` when cached (§5.2)."""
    idx = encoding_anchor_indices(anchors)
    h = mean_value.mesh_hash(template.vertices, template.face_vertex_counts, template.face_vertices)
    path = None
    if cache_dir is not None:
        cache_dir = pathlib.Path(cache_dir)
        cache_dir.mkdir(parents=True, exist_ok=True)
        import hashlib

        tag = hashlib.sha256(h.encode() + idx.tobytes()).hexdigest()[:16]
        path = cache_dir / f"encoding-{tag}.npz"
        if path.is_file():
            try:
                return mean_value.load_encoding(path, mesh_hash=h, anchor_indices=idx)
            except HumanModelError:
                pass  # stale or damaged: re-encode below and overwrite
    enc = mean_value.encode(template.vertices, template.face_vertex_counts, template.face_vertices, idx,
                            params=params)
    if path is not None:
        mean_value.save_encoding(enc, path)
    return enc


def color_frame_joints(capture: Capture, shift_line: tuple | None = None) -> np.ndarray:
    """(20, 3) joints in the color camera frame; untracked joints are NaN.

    Parameters
    ----------
    shift_line : (a, b), optional
        The depth→color misregistration the silhouette stage measured (eq. 5.1:
        a depth pixel mapped to color column ``x`` lands ``a + b * x`` pixels
        too far right). The skeleton comes from the depth camera like the body
        mask, so it carries the same error; each joint is moved left by that
        many pixels at its own depth, so skeleton and image agree. (The slope
        ``b`` is the color camera's focal-length error and stretches rows too;
        moving the joints' rows by it put the feet nearer their outline on the
        tuning participants, but on the evaluation bench it moved the tallest
        participant's neck joint so far that the head's stretch lost the top of
        the head, and the capture was refused: rows are left as measured.)
    """
    capture.require("joints", "calibration", stage="reshaping")
    cal = capture.calibration
    p = capture.joints.positions @ np.asarray(cal.rotation).T + np.asarray(cal.translation)
    p = p.copy()
    if shift_line is not None and any(shift_line):
        k = cal.color
        x = project_points(p, k.matrix())[:, 0]   # the pinhole column, as eq. 5.1 measures the shift
        p[:, 0] -= (shift_line[0] + shift_line[1] * x) * p[:, 2] / k.fx
    p[capture.joints.states == NOT_TRACKED] = np.nan
    return p


def place_template(template: Template, joints_cam: np.ndarray) -> Placement:
    """Similarity from template space to the camera fitted to the placement joints (Umeyama)."""
    idx = [JOINT_NAMES.index(j) for j in PLACEMENT_JOINTS]
    ok = [i for i in idx if np.all(np.isfinite(joints_cam[i]))]
    if len(ok) < 6:
        raise HumanModelError(f"placing the template needs at least 6 of the joints {PLACEMENT_JOINTS}; "
                              f"only {len(ok)} are tracked")
    s, r, t = similarity_fit(template.joint_positions()[ok], joints_cam[ok])
    return Placement(scale=float(s), rotation=r, translation=t)


def limb_world_rotations(template: Template, joints_cam: np.ndarray, placement: Placement) -> dict:
    """Per limb bone, its rotation (template axes) from the rest pose to the participant's limb direction.

    The chain of ``REPOSE_BONES``, parents first: each bone's rest direction,
    turned by its parent's rotation, is turned by the shortest arc onto the
    participant's joint-to-joint direction (so a forearm inherits its upper
    arm's turn about the limb). Bones with an untracked joint keep their
    parent's rotation (identity for the upper limbs).

    Returns
    -------
    dict of str to (3, 3) float64
        World rotations of the limb bones, template space; ``world @ (x - head)``
        turns a rest point about the bone's head.
    """
    rest = template.joint_positions()
    target = placement.inverse(joints_cam)  # participant joints in template space
    world = {}
    for bone, a, b in REPOSE_BONES:
        ia, ib = JOINT_NAMES.index(a), JOINT_NAMES.index(b)
        parent = template.bone_names[template.bone_parents[template.bone_index(bone)]]
        parent_rot = world.get(parent, np.eye(3))
        if not (np.all(np.isfinite(target[ia])) and np.all(np.isfinite(target[ib]))):
            world[bone] = parent_rot
            continue
        world[bone] = shortest_arc_rotation(parent_rot @ (rest[ib] - rest[ia]), target[ib] - target[ia]) @ parent_rot
    return world


def repose_rotations(template: Template, joints_cam: np.ndarray, placement: Placement) -> dict:
    """Per limb bone with both joints tracked, its rotation (template axes, about its head, relative to its
    parent) giving the participant's limb directions (:func:`limb_world_rotations`)."""
    world = limb_world_rotations(template, joints_cam, placement)
    target = placement.inverse(joints_cam)
    rotations = {}
    for bone, a, b in REPOSE_BONES:
        if not np.all(np.isfinite(target[[JOINT_NAMES.index(a), JOINT_NAMES.index(b)]])):
            continue
        parent = template.bone_names[template.bone_parents[template.bone_index(bone)]]
        rotations[bone] = world.get(parent, np.eye(3)).T @ world[bone]
    return rotations


def limb_guide_transforms(template: Template, joints_cam: np.ndarray, placement: Placement) -> np.ndarray:
    """Bone transforms (template space) putting each limb bone's head on the participant's joint.

    Each limb bone (``REPOSE_BONES``) is turned to the participant's limb
    direction, stretched along its length to the participant's, and moved so
    its head lands on the participant's joint; its children (forearm, hand,
    foot) follow and are moved onto their own joints in turn, so limbs take
    the participant's lengths as well as angles (the transforms are affine). The
    torso and head keep the placement. Untracked joints leave their bone as
    its parent moves it.

    Returns
    -------
    (B, 4, 4) float64
    """
    rest = template.joint_positions()
    target = placement.inverse(joints_cam)
    heads = template.bone_heads
    n = len(template.bone_names)
    limb = {bone: (JOINT_NAMES.index(a), JOINT_NAMES.index(b)) for bone, a, b in REPOSE_BONES}
    head_joint = {template.bone_index(bone): ia for bone, (ia, _) in limb.items()}
    for part, joint in END_PART_JOINTS.items():
        if part != "head":
            head_joint[template.bone_index(part)] = JOINT_NAMES.index(joint)
    out = np.tile(np.eye(4), (n, 1, 1))
    rots = np.tile(np.eye(3), (n, 1, 1))  # each bone's rotation, without its stretch
    from .template import _topological_order

    for b in _topological_order(template.bone_parents):
        p = template.bone_parents[b]
        parent = out[p] if p >= 0 else np.eye(4)
        r = rots[p] if p >= 0 else np.eye(3)
        h_new = parent[:3, :3] @ heads[b] + parent[:3, 3]
        name = template.bone_names[b]
        j = head_joint.get(b)
        if j is not None and np.all(np.isfinite(target[j])):
            h_new = target[j]
        lin = r
        if name in limb:
            ia, ib = limb[name]
            if np.all(np.isfinite(target[ia])) and np.all(np.isfinite(target[ib])):
                src, dst = rest[ib] - rest[ia], target[ib] - target[ia]
                r = shortest_arc_rotation(r @ src, dst) @ r
                # stretch along the limb so its far end lands on the far joint too: the
                # vertices about a knee or elbow then sit where both bones put them
                a = src / np.linalg.norm(src)
                k = np.linalg.norm(dst) / np.linalg.norm(src)
                lin = r @ (np.eye(3) + (k - 1.0) * np.outer(a, a))
        rots[b] = r
        out[b, :3, :3] = lin
        out[b, :3, 3] = h_new - lin @ heads[b]
    return out


def blended_transforms(template: Template, transforms: np.ndarray, vertex_ids: np.ndarray) -> np.ndarray:
    """Per vertex, the skinning-weighted blend of its bones' 4x4 transforms: (N, 4, 4)."""
    sel = np.isin(template.weight_vertex, vertex_ids)
    pos = np.full(template.n_vertices, -1, np.int64)
    pos[vertex_ids] = np.arange(len(vertex_ids))
    out = np.zeros((len(vertex_ids), 4, 4))
    np.add.at(out, pos[template.weight_vertex[sel]],
              template.weight_value[sel, None, None] * transforms[template.weight_bone[sel]])
    return out


def _project(points_cam: np.ndarray, capture: Capture) -> np.ndarray:
    k = capture.calibration.color
    return project_points(points_cam, k.matrix(), k.distortion)


def _head_similarity(template: Template, joints_cam: np.ndarray, placement: Placement,
                     capture: Capture, params: ReshapeParams,
                     scale: float | None = None) -> tuple[float, np.ndarray, np.ndarray]:
    """Head transform in camera space: rotate about the neck to the neck→head direction, optionally scale.

    ``scale`` (the head's size over the placed template's) overrides the face tracker's.
    """
    rest_j = template.joint_positions()
    neck_i, head_i = JOINT_NAMES.index("ShoulderCenter"), JOINT_NAMES.index("Head")
    neck_t = placement.apply(rest_j[neck_i:neck_i + 1])[0]
    head_t = placement.apply(rest_j[head_i:head_i + 1])[0]
    neck_p, head_p = joints_cam[neck_i], joints_cam[head_i]
    if not (np.all(np.isfinite(neck_p)) and np.all(np.isfinite(head_p))):
        raise HumanModelError("placing the head needs the ShoulderCenter and Head joints; they are not tracked")
    rot = shortest_arc_rotation(head_t - neck_t, head_p - neck_p)
    if not params.head_tilt_from_joints:
        rot = np.eye(3)
    if scale is not None:
        pass
    elif params.head_scale_from_face and capture.face is not None:
        # the face tracker's scale is the head's size over the template's; the
        # placement has already scaled the whole template by placement.scale
        scale = float(np.clip(capture.face.scale / placement.scale, 0.8, 1.25))
    else:
        scale = 1.0
    return scale, rot, neck_p - scale * rot @ neck_t


#: Hand part -> (its forearm bone, wrist joint, hand joint).
HAND_FOREARMS = {"hand_l": ("lowerarm_l", "WristLeft", "HandLeft"), "hand_r": ("lowerarm_r", "WristRight", "HandRight")}


def _turn_hands(template: Template, anchors: Anchors, joints_cam: np.ndarray, placement: Placement,
                parts_cam: np.ndarray, placed_joints: np.ndarray) -> None:
    """Put each placed hand (in place) on the skeleton's wrist, turned as the participant's forearm is turned.

    The similarity placement leaves the hands in the template's A-pose while
    the participant's arms hang at their own angles: the outline fit then
    measured shifts of 15-35 cm from the placed hand to its outline and gave
    up, and a hand moved only by its wrist's translation (§5.2.1) points where
    the template's forearm pointed. Each hand takes its forearm's rotation
    from the rest pose (:func:`limb_world_rotations`, from the skeleton's
    shoulder, elbow and wrist) about the placed template's wrist, which moves
    onto the skeleton's wrist (when tracked); its outline then places it
    (:func:`refit_end_parts`), starting from there.

    Parameters
    ----------
    parts_cam : (V, 3) float64
        The placed template, color camera frame; the hands' rows are replaced.
    placed_joints : (20, 3) float64
        The placed template's joints, color camera frame; the wrists' and hands' rows are replaced.
    """
    world = limb_world_rotations(template, joints_cam, placement)
    r_place = placement.rotation
    for part, (forearm, wrist, hand) in HAND_FOREARMS.items():
        vids = anchors.end_sets.get(part)
        if vids is None or len(vids) == 0 or forearm not in world:
            continue
        rot = r_place @ world[forearm] @ r_place.T
        iw, ih = JOINT_NAMES.index(wrist), JOINT_NAMES.index(hand)
        pivot = placed_joints[iw].copy()
        to = joints_cam[iw] if np.all(np.isfinite(joints_cam[iw])) else pivot
        parts_cam[vids] = (parts_cam[vids] - pivot) @ rot.T + to
        placed_joints[ih] = rot @ (placed_joints[ih] - pivot) + to
        placed_joints[iw] = to


#: The share of the head's image height, from its top, whose width sizes the head (the skull, above the ears' base).
HEAD_BAND = 0.6


def _head_outline_scale(seg: Segmentation, head_cam: np.ndarray, capture: Capture) -> Optional[float]:
    """The head's width on the contour over the placed template head's projected width (None if unmeasurable).

    Widths are the extents across the image's vertical within the top
    :data:`HEAD_BAND` of the head (the head's stretch of the contour runs from
    one side of the neck over the top to the other, and may reach the
    shoulders below). Clipped to [0.8, 1.25].
    """
    from .contour_joints import part_outlines

    outline = part_outlines(seg).get("head")
    if outline is None or len(outline) < 5:
        return None
    xy = _project(head_cam, capture)
    # only the skull: the top HEAD_BAND of the template head's height (the stretch may reach the shoulders)
    band = HEAD_BAND * float(np.ptp(xy[:, 1]))
    top_t, top_c = float(xy[:, 1].min()), float(outline[:, 1].min())
    w_template = float(np.ptp(xy[xy[:, 1] <= top_t + band, 0]))
    skull = outline[outline[:, 1] <= top_c + band]
    if w_template <= 1.0 or len(skull) < 5:
        return None
    return float(np.clip(np.ptp(skull[:, 0]) / w_template, 0.8, 1.25))


# ----------------------------------------------------------------------------------------------------------------
# The reshaping's stages, each one step of ``pipeline.STAGES`` (the orchestrator calls them in this order, with
# progress and a cancel point after each): segmentation -> end parts -> matching -> targets -> decoding ->
# front surface. Each takes and returns plain data (arrays and the small frozen dataclasses below).


@dataclasses.dataclass(frozen=True)
class Segmented:
    """The segmentation stage's result: the template placed on the skeleton, the contour cut into paths.

    Attributes
    ----------
    joints_cam : (20, 3) float64
        The sensor's skeleton, color camera frame, misregistration removed;
        untracked joints NaN (:func:`color_frame_joints`).
    placement : Placement
    transforms : (B, 4, 4) float64 or None
        The bone transforms posing the template to the participant's limb
        angles (``repose``), template space; None without.
    posed : (V, 3) float64
        The template as matched (posed when ``repose``), template space.
    cam : (V, 3) float64
        ``posed`` placed in the color camera frame, metres.
    parts_cam : (V, 3) float64
        ``cam`` with the head turned and sized about the neck and the hands
        on the skeleton's wrists, turned with the forearms
        (``hands_from_forearm``): where the end anchors start from.
    placed_joints : (20, 3) float64
        The template's joints posed and placed (the neck's and head's with the
        head, the wrists' and hands' with the hands), color camera frame.
    joints_xy : dict of str to (2,) float64
        The sensor's joints projected into the color image, pixels ``(x, y)``;
        NaN where untracked.
    pixel_scale : float
        The segmentation's scale at the body's depth (``segmentation.pixel_scale``).
    segmentation : Segmentation or None
        None in the ``kraevoy`` mode.
    """

    joints_cam: np.ndarray
    placement: Placement
    transforms: Optional[np.ndarray]
    posed: np.ndarray
    cam: np.ndarray
    parts_cam: np.ndarray
    placed_joints: np.ndarray
    joints_xy: dict
    pixel_scale: float
    segmentation: Optional[Segmentation]


@dataclasses.dataclass(frozen=True)
class EndParts:
    """The end-part refits' result: the skeleton re-measured on the depth image and refitted to the outline.

    Attributes
    ----------
    measured : (20, 3) float64
        The sensor's joints (color camera frame) with the shoulders', knees'
        and ankles' depth re-measured on the depth image (``depth_joints``);
        the sensor's own where not re-measured.
    fitted : ContourJoints or None
        The skeleton refitted to the outline (``contour_joints``); None when
        off or in the ``kraevoy`` mode.
    """

    measured: np.ndarray
    fitted: Optional[ContourJoints]

    @property
    def guide_joints(self) -> np.ndarray:
        """(20, 3) float64: the joints the limb guide turns the template's limbs onto, color camera frame."""
        return self.fitted.joints_cam if self.fitted is not None else self.measured


@dataclasses.dataclass(frozen=True)
class Matches:
    """The matching stage's result: per matched anchor set, its anchors' contour targets in the image.

    Attributes
    ----------
    sets : tuple of (n_k,) int64
        The edge anchors (vertex indices) of each matched set: the eight
        paths', or one set of all edge anchors in the ``kraevoy`` mode.
    anchor_xy, target_xy : tuple of (n_k, 2) float64
        The anchors projected, and their image targets, color pixels ``(x, y)``.
    matched : tuple of (n_k,) bool
        Which anchors kept a contour point (the others were interpolated).
    guide : (V, 3) float64
        The template the correspondences were sought on (limbs guided onto the
        refitted joints), color camera frame; its depths are the targets'.
    """

    sets: tuple
    anchor_xy: tuple
    target_xy: tuple
    matched: tuple
    guide: np.ndarray


@dataclasses.dataclass(frozen=True)
class FrontSurface:
    """The front-surface stage's result: the decoded body with its front on the depth image.

    Attributes
    ----------
    vertices : (V, 3) float64
        The body, template rest space: the decoded one moved along the camera's
        rays onto the depth image, its unseen back from the shape space (the
        decoded one as is when the depth fit did not run), then untangled
        (``ReshapeParams.untangle``: faces turned inside out and stretched
        edges smoothed away, :mod:`.untangle`).
    contour_vertices : (V, 3) float64 or None
        The decoded (contour-only) body; None when the depth fit did not run.
    depth_surface : DepthSurface or None
    prior_body : (V, 3) float64 or None
        The shape-space body the prior fitted (None when it was not used).
    timings : dict of str to float
        Seconds of the depth fit (``depth_surface``), the prior (``body_prior``), the floor contact
        (``floor_contact``) and the untangling (``untangle``), when they ran.
    floor_contact : FloorContact or None
        How the feet were put on the floor (None when no floor was found or the step did not run).
    """

    vertices: np.ndarray
    contour_vertices: Optional[np.ndarray]
    depth_surface: Optional[DepthSurface]
    prior_body: Optional[np.ndarray]
    timings: dict
    floor_contact: Optional[FloorContact] = None


def check_encoding(anchors: Anchors, encoding: mean_value.Encoding) -> None:
    """Refuse an encoding made for other anchors than ``anchors`` (before any stage of the reshaping runs)."""
    if not np.array_equal(encoding_anchor_indices(anchors), encoding.anchor_indices):
        raise HumanModelError("the encoding was made for other anchors; re-encode the template")


def segment(template: Template, anchors: Anchors, capture: Capture, contour: np.ndarray, *,
            params: ReshapeParams = ReshapeParams(), shift_line: tuple | None = None) -> Segmented:
    """The segmentation stage: place the template on the skeleton, cut the contour into body-part paths (§5.3.1).

    The similarity placement (optionally the limbs reposed), the head turned
    and sized (by the skull's outline with ``head_from_outline``), and the
    contour segmented at the projected joints.

    Parameters
    ----------
    contour : (K, 2) float64
        The participant's closed outline in color pixels, from the head toward
        the image's right first (the silhouette stage's contour, or the
        simulator's true contour for the "truth contour" comparison).
    shift_line : (a, b), optional
        The silhouette stage's depth→color shift (see :func:`color_frame_joints`).

    Raises
    ------
    HumanModelError
        The capture lacks joints or calibration, too few placement joints are
        tracked, or the segmentation fails.
    """
    joints_cam = color_frame_joints(capture, shift_line)
    placement = place_template(template, joints_cam)
    transforms = None
    posed = template.vertices
    if params.repose:
        transforms = pose_transforms(template, repose_rotations(template, joints_cam, placement))
        posed = skin(template, transforms)
    cam = placement.apply(posed)
    placed_joints = placement.apply(_posed_joints(template, transforms))
    # The head turns about the neck to the skeleton's neck→head direction (§5.2.1).
    head_s, head_r, head_t = _head_similarity(template, joints_cam, placement, capture, params)
    parts_cam = np.array(cam)
    head_vids = anchors.end_sets["head"]
    parts_cam[head_vids] = head_s * cam[head_vids] @ head_r.T + head_t
    head_joints = [JOINT_NAMES.index("ShoulderCenter"), JOINT_NAMES.index("Head")]
    placed_joints[head_joints] = head_s * placed_joints[head_joints] @ head_r.T + head_t
    if params.hands_from_forearm and not params.repose:
        _turn_hands(template, anchors, joints_cam, placement, parts_cam, placed_joints)

    pj = _project(np.nan_to_num(joints_cam, nan=1.0), capture)
    pj[~np.all(np.isfinite(joints_cam), axis=1)] = np.nan
    joints_xy = {n: pj[i] for i, n in enumerate(JOINT_NAMES)}
    depth = float(np.mean(joints_cam[[JOINT_NAMES.index("HipCenter"), JOINT_NAMES.index("ShoulderCenter")], 2]))
    scale = pixel_scale(depth, float(capture.calibration.color.fx), params=params.segmentation)
    seg = None
    if params.mode == "segmented":
        seg = segment_contour(contour, joints_xy, scale=scale, params=params.segmentation)
        if params.head_from_outline:
            # the head sized by its own stretch of the contour, not by the body's scale
            s_head = _head_outline_scale(seg, cam[head_vids] @ head_r.T, capture)
            if s_head is not None:
                placed_joints[head_joints] = (placed_joints[head_joints] - head_t) @ head_r / head_s
                head_s, head_r, head_t = _head_similarity(template, joints_cam, placement, capture, params,
                                                          scale=s_head)
                parts_cam[head_vids] = head_s * cam[head_vids] @ head_r.T + head_t
                placed_joints[head_joints] = head_s * placed_joints[head_joints] @ head_r.T + head_t
    return Segmented(joints_cam=joints_cam, placement=placement, transforms=transforms, posed=posed, cam=cam,
                     parts_cam=parts_cam, placed_joints=placed_joints, joints_xy=joints_xy, pixel_scale=scale,
                     segmentation=seg)


def refit_end_parts(anchors: Anchors, capture: Capture, segmented: Segmented, *,
                    person_mask: Optional[np.ndarray] = None, params: ReshapeParams = ReshapeParams()) -> EndParts:
    """The end-part refits (beyond §5.2.1): joint depths re-measured, head, hands and feet placed by their outline.

    ``depth_joints``: the shoulders', knees' and ankles' depth read on the
    depth image (each joint moves along its ray); ``contour_joints``: the
    skeleton's ends refitted to their stretches of the segmented contour;
    ``person_mask`` ((H, W) bool, the sensor's body mask in the color image,
    optional) tells a hand the silhouette cut short from a short hand.
    """
    fitted = None
    measured = segmented.joints_cam.copy()
    if params.depth_joints and capture.depth is not None:
        # shoulder, knee and ankle depths re-measured on the depth image (see depth_joints)
        for name, dz in joint_depth_offsets(capture, segmented.cam, segmented.placed_joints,
                                            params=params.depth_fit).items():
            i = JOINT_NAMES.index(name)
            measured[i] = measured[i] * (measured[i, 2] + dz) / measured[i, 2]  # along its ray
    if segmented.segmentation is not None and params.contour_joints:
        fitted = fit_contour_joints(segmented.parts_cam, anchors.end_sets, segmented.placed_joints, measured,
                                    segmented.segmentation, capture.calibration.color, person_mask=person_mask,
                                    params=params.contour_fit)
    return EndParts(measured=measured, fitted=fitted)


def match_anchors(template: Template, anchors: Anchors, capture: Capture, contour: np.ndarray,
                  segmented: Segmented, guide_joints: np.ndarray, *,
                  params: ReshapeParams = ReshapeParams()) -> Matches:
    """The matching stage: the placed (guided) template's edge anchors matched to the contour paths (§3.4).

    Parameters
    ----------
    contour : (K, 2) float64
        The outline (color pixels) the ``kraevoy`` mode resamples as one path;
        the segmented mode uses ``segmented.segmentation``'s paths.
    guide_joints : (20, 3) float64
        The joints the limb guide turns the limbs onto (``EndParts.guide_joints``), color camera frame.

    Raises
    ------
    HumanModelError
        A path has fewer contour points than anchors.
    """
    placement, cam, seg = segmented.placement, segmented.cam, segmented.segmentation
    guide = cam
    if params.limb_guide and not params.repose:
        # Only for finding correspondences: the template with its limbs stretched
        # and turned onto the participant's joints, so a knee anchor is looked
        # for near the participant's knee. Shape and targets stay the template's.
        guide = placement.apply(skin(template, limb_guide_transforms(template, guide_joints, placement)))
    normals_cam = vertex_normals(guide, _triangles(template))
    xy_all = _project(guide, capture)
    if params.matching.proximity_unit == "shoulder":
        jxy = _project(segmented.placed_joints, capture)
        unit = float(np.linalg.norm(jxy[JOINT_NAMES.index("ShoulderLeft")] - jxy[JOINT_NAMES.index("ShoulderRight")]))
    else:
        unit = None  # the resampling interval, known once the contour is resampled
    if seg is not None:
        sets = anchors.edge_sets
        paths = [(seg.path_points(k), seg.normals[seg.paths[k]]) for k in range(len(sets))]
        interval = seg.interval
    else:
        # The baseline sees the same contour points (head, hands and feet removed,
        # since the template has no edge anchors there) as one path, and all edge
        # anchors as one set: no split at the wrists, ankles, armpits or crotch.
        from .contour import contour_normals
        from .segmentation import resample_closed, skeleton_paths

        interval = params.segmentation.interval_px * segmented.pixel_scale
        pts = resample_closed(np.asarray(contour, np.float64), interval)
        nrm = contour_normals(pts, step=1)
        keep = np.concatenate(skeleton_paths(pts, segmented.joints_xy, segmented.pixel_scale,
                                             params=params.segmentation))
        sets = (anchors.edge_indices,)
        paths = [(pts[keep], nrm[keep])]
    if unit is None:
        unit = interval
    unit *= params.matching.proximity_scale
    anchor_xy, target_xy, matched = [], [], []
    match_params = params.matching if params.mode == "segmented" else dataclasses.replace(params.matching,
                                                                                          pin_ends=False)
    for k, (vids, (pts, nrm)) in enumerate(zip(sets, paths)):
        a_xy = xy_all[vids]
        if params.match_anchor_spacing:
            pts, nrm = match_spacing_path(pts, nrm, a_xy)
        corner_ends = path_corner_ends(PATH_NAMES[k]) if seg is not None else (False, False)
        m = match_path(pts, nrm, a_xy, normals_cam[vids], unit=unit, params=match_params, corner_ends=corner_ends)
        anchor_xy.append(a_xy)
        target_xy.append(anchor_targets_2d(pts, m, a_xy, outline=None if seg is None else seg.points))
        matched.append(m.point_of_anchor >= 0)
    return Matches(sets=tuple(sets), anchor_xy=tuple(anchor_xy), target_xy=tuple(target_xy), matched=tuple(matched),
                   guide=guide)


def place_anchor_targets(template: Template, anchors: Anchors, capture: Capture, segmented: Segmented,
                         end_parts: EndParts, matches: Matches) -> np.ndarray:
    """The anchor-targets stage: where each of the encoding's anchors goes, template rest space.

    A matched edge anchor moves to its contour point in the image plane at its
    own (guided) depth; the end anchors move rigidly: by the outline's shift
    when refitted, else the head with its similarity and the hands and feet by
    their joint's translation (§5.2.1). With ``repose`` the targets are brought
    back to the rest pose through each anchor's blended bone transform.

    Returns
    -------
    (A, 3) float64
        Targets of ``encoding_anchor_indices(anchors)``, in that order.

    Raises
    ------
    HumanModelError
        A hand or foot is placed by its joint and the joint is not tracked.
    """
    idx = encoding_anchor_indices(anchors)
    cam, parts_cam, fitted, measured = segmented.cam, segmented.parts_cam, end_parts.fitted, end_parts.measured
    targets_cam = np.array(cam)  # start from the placed template; anchors are overwritten below
    k = capture.calibration.color
    for vids, txy in zip(matches.sets, matches.target_xy):
        targets_cam[vids] = back_project(txy, matches.guide[vids, 2], k.matrix(), k.distortion)
    for part, vids in anchors.end_sets.items():
        if fitted is not None and part in fitted.part_shifts:
            targets_cam[vids] = parts_cam[vids] + fitted.part_shifts[part]   # placed by the outline
        elif part == "head":
            targets_cam[vids] = parts_cam[vids]
        else:
            j = JOINT_NAMES.index(END_PART_JOINTS[part])
            if not np.all(np.isfinite(measured[j])):
                raise HumanModelError(f"placing the {part.replace('_', ' ')} needs the {END_PART_JOINTS[part]} "
                                      "joint; it is not tracked")
            targets_cam[vids] = parts_cam[vids] + (measured[j] - segmented.placed_joints[j])
    targets = segmented.placement.inverse(targets_cam[idx])
    if segmented.transforms is not None:  # back to the rest pose through each anchor's own blended bone transform
        m = blended_transforms(template, segmented.transforms, idx)
        targets = np.einsum("nij,nj->ni", np.linalg.inv(m), np.column_stack([targets, np.ones(len(idx))]))[:, :3]
    return targets


def decode_shape(encoding: mean_value.Encoding, targets: np.ndarray, *,
                 params: ReshapeParams = ReshapeParams()) -> mean_value.DecodeResult:
    """The decoding stage: the mean-value engine (§3.5) from the anchor targets, template rest space.

    Parameters
    ----------
    targets : (A, 3) float64
        :func:`place_anchor_targets`' targets of the encoding's anchors.
    """
    return mean_value.decode(encoding, targets, params=params.mean_value)


def fit_front(template: Template, anchors: Anchors, capture: Capture, decoded: np.ndarray, segmented: Segmented, *,
              params: ReshapeParams = ReshapeParams(), shift_line: tuple | None = None,
              shape_space: ShapeSpace | None = None, focal_error: float | None = None) -> FrontSurface:
    """The front-surface stage (beyond the dissertation): the decoded body's front put on the depth image.

    Runs with ``depth_surface`` when the capture has depth and a body index
    (:mod:`.depth_surface`); then, with ``body_prior`` and a ``shape_space``
    made for this mesh (not with ``repose``), the back nobody saw takes the
    depth of the shape-space body fitted to the rest (:mod:`.body_prior`),
    along the camera's rays, so the outline stays the contour fit's.

    Parameters
    ----------
    decoded : (V, 3) float64
        The decoded body, template rest space.
    shape_space : ShapeSpace, optional
        The template's body-shape space; ignored if made for another mesh.
    focal_error : float, optional
        The color camera's focal error (``measurements.color_focal_error``):
        the floor the feet are put on is carried into the model's frame.
    """
    vertices, contour_vertices, surface, prior_body, timings = decoded, None, None, None, {}
    contact = None
    placement, tris = segmented.placement, _triangles(template)
    if params.depth_surface and capture.depth is not None and capture.body_index is not None:
        t0 = time.perf_counter()
        unread = [anchors.end_sets[p] for p in params.depth_unread_parts if p in anchors.end_sets]
        vertices, surface = _fit_front_to_depth(template, anchors, decoded, placement, capture, tris,
                                                segmented.joints_cam if params.repose else None, shift_line,
                                                params.depth_surface_fit,
                                                np.concatenate(unread) if unread else None)
        contour_vertices = decoded
        timings["depth_surface"] = time.perf_counter() - t0
        if (params.body_prior and not params.repose and shape_space is not None
                and shape_space.mesh_hash == mesh_hash(template.vertices, template.face_vertex_counts,
                                                       template.face_vertices)):
            t0 = time.perf_counter()
            seen = surface.weights > 0
            seen[anchors.edge_indices] = True
            backed, prior_body = prior_back(shape_space, template, vertices, seen, anchors.end_indices,
                                            _surface_operators(template, anchors, tris)[0], params=params.prior)
            # only the depth of the prior's move, along the camera's rays: the outline stays the contour fit's
            # (the whole move gave Diff 0.74 px against 0.69 on the bench population)
            before, after = placement.apply(vertices), placement.apply(backed)
            vertices = placement.inverse(move_along_rays(before, after[:, 2] - before[:, 2]))
            timings["body_prior"] = time.perf_counter() - t0
        if params.feet_on_floor and not params.repose:
            t0 = time.perf_counter()
            floor = floor_in_color(capture, params=params.floor_contact)
            feet = {p: anchors.end_sets[p] for p in ("foot_l", "foot_r") if p in anchors.end_sets}
            if floor is not None and feet:
                weights = shin_weights(template.vertices, template.joint_positions(), feet)
                moved, contact = soles_on_floor(placement.apply(vertices), weights, floor, focal_error=focal_error,
                                                params=params.floor_contact)
                vertices = placement.inverse(moved)
            timings["floor_contact"] = time.perf_counter() - t0
    if params.untangle:  # faces the fits turned inside out, edges they stretched: smoothed away (any topology)
        t0 = time.perf_counter()
        vertices = untangle(template.vertices, vertices, tris, params=params.untangle_fit).vertices
        timings["untangle"] = time.perf_counter() - t0
    return FrontSurface(vertices=vertices, contour_vertices=contour_vertices, depth_surface=surface,
                        prior_body=prior_body, timings=timings, floor_contact=contact)


def reshape_result(segmented: Segmented, end_parts: EndParts, matches: Matches, targets: np.ndarray,
                   decoded: mean_value.DecodeResult, front: FrontSurface, timings: dict) -> ReshapeResult:
    """The reshaping stages' results gathered into one :class:`ReshapeResult` (kept for display and evaluation).

    ``timings``: seconds per reshaping stage; the front surface's own split is added to it.
    """
    return ReshapeResult(vertices=front.vertices, placement=segmented.placement, posed_rest=segmented.posed,
                         segmentation=segmented.segmentation, anchor_sets=matches.sets, anchor_xy=matches.anchor_xy,
                         target_xy=matches.target_xy, matched=matches.matched, anchor_targets=targets,
                         decode=decoded, timings={**timings, **front.timings}, reposed=segmented.transforms is not None,
                         joints_cam=segmented.joints_cam, contour_joints=end_parts.fitted,
                         contour_vertices=front.contour_vertices, depth_surface=front.depth_surface,
                         prior_body=front.prior_body, floor_contact=front.floor_contact)


def _triangles(template: Template) -> np.ndarray:
    """The template's faces as triangles, (T, 3) int64."""
    return quads_to_triangles(template.face_vertex_counts, template.face_vertices)


#: The depth fit's mesh Laplacian and rigid-part basis of the last template seen (by mesh hash and anchors).
_SURFACE_OPERATORS: dict = {}


def _surface_operators(template: Template, anchors: Anchors, tris: np.ndarray):
    """The mesh Laplacian and the rigid-part basis of the depth fit, computed once per template."""
    key = (mesh_hash(template.vertices, template.face_vertex_counts, template.face_vertices),
           encoding_anchor_indices(anchors).tobytes())
    if key not in _SURFACE_OPERATORS:
        _SURFACE_OPERATORS.clear()   # one template at a time is the common case
        _SURFACE_OPERATORS[key] = (mesh_laplacian(template.n_vertices, tris),
                                   rigid_groups_basis(template.n_vertices, list(anchors.end_sets.values())))
    return _SURFACE_OPERATORS[key]


def _fit_front_to_depth(template: Template, anchors: Anchors, vertices: np.ndarray, placement: Placement,
                        capture: Capture, tris: np.ndarray, repose_joints: Optional[np.ndarray], shift_line,
                        params: DepthSurfaceParams, unread: Optional[np.ndarray] = None
                        ) -> tuple[np.ndarray, DepthSurface]:
    """The decoded rest-pose model moved along the camera rays onto the depth image, back in rest space.

    With ``repose_joints`` the model is posed to them first (as the texture
    and the evaluation see it) and each vertex is brought back through the
    inverse of its own blended bone transform.
    """
    blend = None
    if repose_joints is not None:
        from .template import evaluate_bone_rules

        heads, _ = evaluate_bone_rules(template, vertices)
        transforms = pose_transforms(template, repose_rotations(template, repose_joints, placement), heads=heads)
        blend = blended_transforms(template, transforms, np.arange(template.n_vertices))
        posed = np.einsum("nij,nj->ni", blend[:, :3, :3], vertices) + blend[:, :3, 3]
    else:
        posed = vertices
    cam = placement.apply(posed)
    laplacian, basis = _surface_operators(template, anchors, tris)
    surface = fit_depth_surface(capture, cam, tris, shift_line=shift_line, laplacian=laplacian, basis=basis,
                                unread=unread, params=params)
    moved = placement.inverse(move_along_rays(cam, surface.offsets))
    if blend is not None:
        h = np.column_stack([moved, np.ones(len(moved))])
        moved = np.einsum("nij,nj->ni", np.linalg.inv(blend), h)[:, :3]
    return moved, surface


def _posed_joints(template: Template, transforms: Optional[np.ndarray]) -> np.ndarray:
    """The template's 20 joints, posed by ``transforms`` (rest when None)."""
    rest = template.joint_positions()
    if transforms is None:
        return rest
    bones = template.kinect_bones
    h = np.column_stack([rest, np.ones(len(rest))])
    return np.einsum("nij,nj->ni", transforms[bones], h)[:, :3]


def model_camera_vertices(result: ReshapeResult, template: Template, capture: Capture, *,
                          repose: Optional[bool] = None) -> np.ndarray:
    """(V, 3) float64: the reshaped model placed (and posed, when reposed) in the color camera frame, metres.

    ``repose`` defaults to ``result.reposed`` (the model is posed the way it was matched).
    """
    v = result.vertices
    if repose is None:
        repose = result.reposed
    if repose:
        from .template import evaluate_bone_rules, skin

        heads, _ = evaluate_bone_rules(template, v)
        joints = result.joints_cam if result.joints_cam is not None else color_frame_joints(capture)
        transforms = pose_transforms(template, repose_rotations(template, joints, result.placement), heads=heads)
        v = skin(template, transforms, vertices=v)
    return result.placement.apply(v)
