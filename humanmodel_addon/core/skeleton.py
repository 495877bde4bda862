"""Joint sets: Kinect v1's 20 joints as the common set, with v2 (25) and Azure (32) mapped onto it.

Joint names follow the Kinect SDK 1.x ``JointType`` names. "Left" is the
person's left: for a camera facing the person it appears on the right of an un-mirrored
image (on the left of the Kinect SDK's mirrored images).
"""
from __future__ import annotations

import numpy as np

from .errors import HumanModelError

#: The common joint set: Kinect v1 (SDK 1.x) order and names.
JOINT_NAMES = (
    "HipCenter", "Spine", "ShoulderCenter", "Head",
    "ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft",
    "ShoulderRight", "ElbowRight", "WristRight", "HandRight",
    "HipLeft", "KneeLeft", "AnkleLeft", "FootLeft",
    "HipRight", "KneeRight", "AnkleRight", "FootRight",
)

#: Parent of each common joint (root HipCenter has None).
JOINT_PARENTS = {
    "HipCenter": None, "Spine": "HipCenter", "ShoulderCenter": "Spine", "Head": "ShoulderCenter",
    "ShoulderLeft": "ShoulderCenter", "ElbowLeft": "ShoulderLeft", "WristLeft": "ElbowLeft",
    "HandLeft": "WristLeft", "ShoulderRight": "ShoulderCenter", "ElbowRight": "ShoulderRight",
    "WristRight": "ElbowRight", "HandRight": "WristRight", "HipLeft": "HipCenter",
    "KneeLeft": "HipLeft", "AnkleLeft": "KneeLeft", "FootLeft": "AnkleLeft",
    "HipRight": "HipCenter", "KneeRight": "HipRight", "AnkleRight": "KneeRight",
    "FootRight": "AnkleRight",
}

#: Kinect v2 (25 joints, by index) → common joint name; joints without a
#: counterpart (hand tips, thumbs) are dropped.
KINECT_V2_TO_COMMON = {
    0: "HipCenter", 1: "Spine", 20: "ShoulderCenter", 3: "Head",
    4: "ShoulderLeft", 5: "ElbowLeft", 6: "WristLeft", 7: "HandLeft",
    8: "ShoulderRight", 9: "ElbowRight", 10: "WristRight", 11: "HandRight",
    12: "HipLeft", 13: "KneeLeft", 14: "AnkleLeft", 15: "FootLeft",
    16: "HipRight", 17: "KneeRight", 18: "AnkleRight", 19: "FootRight",
}

#: Azure Kinect body tracking (32 joints, by index) → common joint name.
AZURE_TO_COMMON = {
    0: "HipCenter", 1: "Spine", 2: "ShoulderCenter", 26: "Head",
    5: "ShoulderLeft", 6: "ElbowLeft", 7: "WristLeft", 8: "HandLeft",
    12: "ShoulderRight", 13: "ElbowRight", 14: "WristRight", 15: "HandRight",
    18: "HipLeft", 19: "KneeLeft", 20: "AnkleLeft", 21: "FootLeft",
    22: "HipRight", 23: "KneeRight", 24: "AnkleRight", 25: "FootRight",
}

#: Kinect v2 (SDK 2.0 ``JointType``) joint names, by index.
KINECT_V2_JOINT_NAMES = (
    "SpineBase", "SpineMid", "Neck", "Head",
    "ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft",
    "ShoulderRight", "ElbowRight", "WristRight", "HandRight",
    "HipLeft", "KneeLeft", "AnkleLeft", "FootLeft",
    "HipRight", "KneeRight", "AnkleRight", "FootRight",
    "SpineShoulder", "HandTipLeft", "ThumbLeft", "HandTipRight", "ThumbRight",
)

#: Azure Kinect body tracking (``k4abt_joint_id_t``) joint names, by index.
AZURE_JOINT_NAMES = (
    "PELVIS", "SPINE_NAVEL", "SPINE_CHEST", "NECK", "CLAVICLE_LEFT", "SHOULDER_LEFT", "ELBOW_LEFT",
    "WRIST_LEFT", "HAND_LEFT", "HANDTIP_LEFT", "THUMB_LEFT", "CLAVICLE_RIGHT", "SHOULDER_RIGHT",
    "ELBOW_RIGHT", "WRIST_RIGHT", "HAND_RIGHT", "HANDTIP_RIGHT", "THUMB_RIGHT", "HIP_LEFT", "KNEE_LEFT",
    "ANKLE_LEFT", "FOOT_LEFT", "HIP_RIGHT", "KNEE_RIGHT", "ANKLE_RIGHT", "FOOT_RIGHT", "HEAD", "NOSE",
    "EYE_LEFT", "EAR_LEFT", "EYE_RIGHT", "EAR_RIGHT",
)

#: Joint set name → (number of joints, index → common name table).
JOINT_SETS = {
    "kinect_v1": (len(JOINT_NAMES), {i: n for i, n in enumerate(JOINT_NAMES)}),
    "kinect_v2": (len(KINECT_V2_JOINT_NAMES), KINECT_V2_TO_COMMON),
    "azure": (len(AZURE_JOINT_NAMES), AZURE_TO_COMMON),
}


def map_to_common(positions, states, *, joint_set: str):
    """Reorder one skeleton's joints onto the common set (``JOINT_NAMES``).

    Only the order changes: positions keep their units and frame.

    Parameters
    ----------
    positions : (J, 3) float
        Joint positions of the source joint set, by its index.
    states : (J,) int
        Tracking state per joint, by the same index.
    joint_set : {"kinect_v1", "kinect_v2", "azure"}
        The source joint set; J must be 20, 25 or 32.

    Returns
    -------
    positions : (20, 3) float64
    states : (20,) int8
    """
    if joint_set not in JOINT_SETS:
        raise HumanModelError(f"unknown joint set {joint_set!r}; expected one of {sorted(JOINT_SETS)}")
    count, table = JOINT_SETS[joint_set]
    p = np.asarray(positions, dtype=np.float64)
    s = np.asarray(states)
    if p.shape != (count, 3) or s.shape != (count,):
        raise HumanModelError(f"{joint_set} skeleton: expected positions ({count}, 3) and states ({count},), "
                              f"got {p.shape} and {s.shape}")
    source = np.empty(len(JOINT_NAMES), dtype=np.intp)
    for index, name in table.items():
        source[JOINT_NAMES.index(name)] = index
    return p[source].copy(), s[source].astype(np.int8)
