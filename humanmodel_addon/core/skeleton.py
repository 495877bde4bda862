"""Joint sets: Kinect v1's 20 joints as the common set, with v2 (25) and Azure (32) mapped onto it.

Joint names follow the Kinect SDK 1.x ``JointType`` names. "Left" is the
person's left: for a camera facing the person it appears on the image's right.
"""
from __future__ import annotations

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
