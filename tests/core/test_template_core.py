"""The shipped template as plain arrays: contents, rules, skinning."""
import numpy as np
import pytest

from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.skeleton import JOINT_NAMES
from humanmodel_addon.core.template import (
    evaluate_bone_rules, load_template, mesh_hash, pose_transforms, skin)


def test_contents(template):
    assert template.n_vertices == 13380
    assert len(template.bone_names) == 53
    assert template.face_vertex_counts.sum() == len(template.face_vertices) == len(template.face_uvs)
    lo, hi = template.vertices.min(0), template.vertices.max(0)
    assert lo[2] == 0.0, "feet on Z = 0"
    assert 1.5 < hi[2] < 1.9, "a standing adult in metres"
    # facing -Y: the nose (highest-|y| point of the head) is on the -Y side
    head = template.vertices[template.part_vertices("head")]
    assert abs(head[:, 1].min()) > abs(head[:, 1].max())


def test_weights_sum_to_one(template):
    sums = np.bincount(template.weight_vertex, template.weight_value, minlength=template.n_vertices)
    assert np.all(np.abs(sums - 1) <= 1e-4)


def test_bone_rules_reproduce_rig(template):
    heads, tails = evaluate_bone_rules(template, template.vertices)
    assert np.abs(heads - template.bone_heads).max() <= 1e-5
    assert np.abs(tails - template.bone_tails).max() <= 1e-5


def test_bone_rules_follow_a_moved_mesh(template):
    moved = template.vertices * 1.1 + np.array([0.3, -0.2, 0.05])
    heads, _ = evaluate_bone_rules(template, moved)
    np.testing.assert_allclose(heads, template.bone_heads * 1.1 + np.array([0.3, -0.2, 0.05]), atol=1e-9)


def test_kinect_joints_mapped(template):
    joints = template.joint_positions()
    assert joints.shape == (len(JOINT_NAMES), 3)
    left = joints[JOINT_NAMES.index("ShoulderLeft")]
    right = joints[JOINT_NAMES.index("ShoulderRight")]
    assert left[0] > 0 > right[0], "the person's left is +X"
    assert joints[JOINT_NAMES.index("Head")][2] > joints[JOINT_NAMES.index("ShoulderCenter")][2]


def test_initial_pose_is_an_a_pose(template):
    pose = template.metadata["initial_pose"]
    for side in "lr":
        assert 25 < pose[f"upperarm_{side}"]["abduction_deg"] < 60
        assert 0 <= pose[f"thigh_{side}"]["abduction_deg"] < 15


def test_skinning_rest_is_identity_and_rotation_moves_its_part(template):
    n = len(template.bone_names)
    rest = skin(template, np.tile(np.eye(4), (n, 1, 1)))
    np.testing.assert_allclose(rest, template.vertices, atol=1e-12)
    angle = np.radians(30)
    rot = np.array([[1, 0, 0], [0, np.cos(angle), -np.sin(angle)], [0, np.sin(angle), np.cos(angle)]])
    posed = skin(template, pose_transforms(template, {"lowerarm_l": rot}))
    moved = np.linalg.norm(posed - template.vertices, axis=1)
    hand = template.part_vertices("hand_l")
    assert np.all(moved[hand] > 0.05)
    right_arm = template.vertices[:, 0] < -0.2
    assert moved[right_arm].max() < 1e-12


def test_part_vertices_unknown_part(template):
    with pytest.raises(HumanModelError, match="unknown body part"):
        template.part_vertices("tail")


def test_mesh_hash_changes_with_shape(template):
    a = mesh_hash(template.vertices, template.face_vertex_counts, template.face_vertices)
    moved = template.vertices.copy()
    moved[0, 0] += 1e-6
    assert a == mesh_hash(template.vertices.copy(), template.face_vertex_counts, template.face_vertices)
    assert a != mesh_hash(moved, template.face_vertex_counts, template.face_vertices)


def test_missing_template_file(tmp_path):
    with pytest.raises(HumanModelError, match="template file not found"):
        load_template(tmp_path / "nope.npz")
