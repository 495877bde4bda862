"""Joint sets mapped onto the common set, and Kinect skeleton space converted to the depth camera frame."""
import numpy as np
import pytest

from humanmodel_addon.core.capture import (INFERRED, NOT_TRACKED, TRACKED, Joints, joints_from_azure,
                                           joints_from_kinect_skeleton_space)
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.skeleton import (AZURE_JOINT_NAMES, AZURE_TO_COMMON, JOINT_NAMES, JOINT_PARENTS,
                                            JOINT_SETS, KINECT_V2_JOINT_NAMES, KINECT_V2_TO_COMMON, map_to_common)


def test_capture_joint_tables_cover_the_common_set_once():
    for name, (count, table) in JOINT_SETS.items():
        assert sorted(table.values()) == sorted(JOINT_NAMES), name
        assert all(0 <= i < count for i in table), name
    assert len(KINECT_V2_JOINT_NAMES) == 25 and len(AZURE_JOINT_NAMES) == 32
    assert set(JOINT_PARENTS) == set(JOINT_NAMES)


def test_capture_joint_tables_match_names():
    # the v2 and Azure names at the mapped indices say the same body part as the common name
    assert KINECT_V2_TO_COMMON[KINECT_V2_JOINT_NAMES.index("SpineShoulder")] == "ShoulderCenter"
    for index, common in KINECT_V2_TO_COMMON.items():
        if common in KINECT_V2_JOINT_NAMES:
            assert KINECT_V2_JOINT_NAMES[index] == common
    for index, common in AZURE_TO_COMMON.items():
        for part in ("Shoulder", "Elbow", "Wrist", "Hand", "Hip", "Knee", "Ankle", "Foot", "Head"):
            if common.startswith(part) and not common.endswith("Center"):
                side = common[len(part):].upper()
                assert AZURE_JOINT_NAMES[index] == (part.upper() + ("_" + side if side else "")), common


def test_capture_map_to_common_reorders_only():
    rng = np.random.default_rng(0)
    p = rng.normal(size=(25, 3))
    s = rng.integers(0, 3, 25)
    cp, cs = map_to_common(p, s, joint_set="kinect_v2")
    assert cp.shape == (20, 3) and cs.dtype == np.int8
    shoulder_center = JOINT_NAMES.index("ShoulderCenter")
    assert np.array_equal(cp[shoulder_center], p[20]) and cs[shoulder_center] == s[20]
    ident_p, ident_s = map_to_common(p[:20], s[:20], joint_set="kinect_v1")
    assert np.array_equal(ident_p, p[:20]) and np.array_equal(ident_s, s[:20])
    with pytest.raises(HumanModelError, match=r"expected positions \(32, 3\)"):
        map_to_common(p, s, joint_set="azure")
    with pytest.raises(HumanModelError, match="unknown joint set"):
        map_to_common(p, s, joint_set="kinect_v3")


def test_capture_skeleton_space_to_depth_camera_frame():
    # A joint up and to skeleton +X, 2 m away. The SDK projects it to a larger column and a smaller row
    # (x_px = cx + f X / Z, y_px = cy - f Y / Z); in our frame that is +x (right) and -y (up).
    p = np.zeros((20, 3))
    p[:, 2] = 2.0
    p[3] = [0.3, 0.5, 2.0]
    joints = joints_from_kinect_skeleton_space(p, np.full(20, TRACKED))
    f, cx, cy = 571.26, 319.5, 239.5
    head = joints.position("Head")
    x_px, y_px = cx + f * head[0] / head[2], cy + f * head[1] / head[2]
    assert x_px == pytest.approx(cx + f * 0.3 / 2.0) and y_px == pytest.approx(cy - f * 0.5 / 2.0)
    unmirrored = joints_from_kinect_skeleton_space(p, np.full(20, TRACKED), image_mirrored=False)
    assert np.allclose(unmirrored.position("Head"), [-0.3, -0.5, 2.0])
    assert isinstance(joints, Joints) and joints.state("Head") == TRACKED


def test_capture_skeleton_space_v2_maps_and_converts():
    p = np.zeros((25, 3))
    p[:, 2] = 1.0
    p[20] = [0.1, 0.2, 2.5]  # SpineShoulder
    joints = joints_from_kinect_skeleton_space(p, np.full(25, INFERRED), joint_set="kinect_v2")
    assert np.allclose(joints.position("ShoulderCenter"), [0.1, -0.2, 2.5])
    assert joints.state("ShoulderCenter") == INFERRED
    with pytest.raises(HumanModelError, match="joint_set"):
        joints_from_kinect_skeleton_space(p, np.zeros(25), joint_set="azure")


def test_capture_azure_millimetres_and_confidence():
    p = np.full((32, 3), 1000.0)
    p[26] = [100.0, -650.0, 2100.0]  # HEAD
    conf = np.full(32, 2)
    conf[8] = 0   # HAND_LEFT: none
    conf[15] = 1  # HAND_RIGHT: low
    conf[0] = 3
    joints = joints_from_azure(p, conf)
    assert np.allclose(joints.position("Head"), [0.1, -0.65, 2.1])
    assert joints.state("HandLeft") == NOT_TRACKED and joints.state("HandRight") == INFERRED
    assert joints.state("HipCenter") == TRACKED
    with pytest.raises(HumanModelError, match="confidence"):
        joints_from_azure(p, np.full(32, 4))
