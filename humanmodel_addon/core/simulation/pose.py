"""The participant's pose: the template's A-pose with small changes, or the angles a cooperative person holds.

Posed through the template's own skinning weights; then the body is turned
about the vertical and centred on the origin, feet on the floor.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ..template import Template, pose_transforms, skin
from .body import Body


@dataclasses.dataclass(frozen=True)
class Posed:
    """The posed participant, in the room (template axes, metres; centred on the origin, feet on Z = 0).

    Attributes
    ----------
    vertices : (V, 3) float64
    joints : (20, 3) float64
        The Kinect joints (``skeleton.JOINT_NAMES``) of the posed rig.
    yaw : (3, 3) float64
        The body's turn about the vertical.
    """

    vertices: np.ndarray
    joints: np.ndarray
    yaw: np.ndarray


def rotation(axis, angle_rad: float) -> np.ndarray:
    """Rotation matrix about a unit axis (Rodrigues)."""
    k = np.asarray(axis, np.float64)
    k = k / np.linalg.norm(k)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle_rad) * kx + (1 - np.cos(angle_rad)) * kx @ kx


def cooperative_pose(template: Template, heads: np.ndarray, tails: np.ndarray, targets: dict,
                      body_yaw_deg: float) -> dict:
    """The pose dict (as ``population.sample_participant`` makes it) for absolute angles a cooperative person holds.

    ``targets`` (``realism.sample_realism``): each arm's angle from the body
    and elbow bend, each leg's angle from the vertical, the torso lean; the
    rest angles are measured on this body's rest pose, so the posed angles
    are the targets whatever the template's A-pose is.
    """
    def frontal_angle(bone):
        b = template.bone_index(bone)
        d = tails[b] - heads[b]
        return float(np.degrees(np.arctan2(abs(d[0]), -d[2])))

    def elbow(side):
        """The rest elbow's bend (degrees, 0 = straight) and its hinge axis (upper arm x forearm)."""
        u = tails[template.bone_index(f"upperarm_{side}")] - heads[template.bone_index(f"upperarm_{side}")]
        f = tails[template.bone_index(f"lowerarm_{side}")] - heads[template.bone_index(f"lowerarm_{side}")]
        cos = float(u @ f / (np.linalg.norm(u) * np.linalg.norm(f)))
        axis = np.cross(u, f)
        return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))), axis / max(float(np.linalg.norm(axis)), 1e-12)

    pose = {}
    for i, side in enumerate(("l", "r")):
        pose[f"upperarm_{side}"] = {"abduction_deg": targets["arm_from_body_deg"][i]
                                    - frontal_angle(f"upperarm_{side}"),
                                    "flexion_deg": targets.get("arm_forward_deg", (0.0, 0.0))[i]}
        # The elbow's bend is absolute (0 = straight), whatever the template's rest bend: turn about the hinge.
        rest_bend, hinge = elbow(side)
        pose[f"lowerarm_{side}"] = {"abduction_deg": targets["forearm_swing_deg"][i], "flexion_deg": 0.0,
                                    "hinge_deg": targets["elbow_bend_deg"][i] - rest_bend,
                                    "hinge_axis": hinge.tolist()}
        pose[f"thigh_{side}"] = {"abduction_deg": targets["leg_from_vertical_deg"][i]
                                 - frontal_angle(f"thigh_{side}"), "flexion_deg": 0.0}
    pose["torso_lean"] = {"forward_deg": targets["lean_forward_deg"], "side_deg": targets["lean_side_deg"]}
    pose["body_yaw_deg"] = body_yaw_deg
    return pose


def pose_body(template: Template, body: Body, part: dict, real: dict) -> Posed:
    """Pose the body: ``part["pose"]``'s angle changes, or ``real["pose_targets"]``'s absolute angles.

    With pose targets (the cooperative pose model), ``part["pose"]`` is
    replaced by the angle changes that reach them (:func:`cooperative_pose`).
    """
    shaped, heads, tails = body.shaped, body.heads, body.tails
    if "pose_targets" in real:
        part["pose"] = cooperative_pose(template, heads, tails, real["pose_targets"], part["pose"]["body_yaw_deg"])
    rotations = {}
    for bone_name, angles in part["pose"].items():
        if bone_name == "torso_lean":
            rotations["spine_01"] = (rotation([0, 1, 0], np.radians(angles["side_deg"]))
                                     @ rotation([1, 0, 0], -np.radians(angles["forward_deg"])))
            continue
        if bone_name == "body_yaw_deg":
            continue
        s = 1.0 if bone_name.endswith("_l") else -1.0
        r = np.eye(3)
        if "hinge_deg" in angles:  # the elbow's bend, about its hinge (upper arm x forearm), positive = more bent
            r = rotation(angles["hinge_axis"], np.radians(angles["hinge_deg"]))
        r = rotation([0, 1, 0], -s * np.radians(angles["abduction_deg"])) @ r  # away from the midline
        r = rotation([1, 0, 0], -np.radians(angles["flexion_deg"])) @ r  # forward (toward -Y)
        rotations[bone_name] = r
    T = pose_transforms(template, rotations, heads=heads)
    posed = skin(template, T, vertices=shaped)
    posed_heads = np.einsum("bij,bj->bi", T[:, :3, :3], heads) + T[:, :3, 3]
    posed_tails = np.einsum("bij,bj->bi", T[:, :3, :3], tails) + T[:, :3, 3]
    joints_world = template.joint_positions(posed_heads, posed_tails)
    yaw = rotation([0, 0, 1], np.radians(part["pose"]["body_yaw_deg"]))
    pelvis = posed_heads[template.bone_index("pelvis")] * np.array([1, 1, 0])
    place = lambda p: (p - pelvis) @ yaw.T  # noqa: E731  person centred on the origin, feet on the floor
    posed, joints_world = place(posed), place(joints_world)
    return Posed(vertices=posed, joints=joints_world, yaw=yaw)
