"""Contour segmentation (§5.3.1) and the template's anchors (§5.2.1)."""
import dataclasses

import numpy as np
import pytest

from humanmodel_addon.core.anchors import AnchorParams, anchors_for, find_anchors, remove_false_anchors
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.segmentation import (
    PATH_NAMES, SegmentationParams, pixel_scale, require_enough_points, resample_closed, segment_contour)
from humanmodel_addon.core.skeleton import JOINT_NAMES


@pytest.fixture(scope="module")
def anchors(template):
    return find_anchors(template)


def test_pixel_scale_is_one_at_the_reference_and_inverse_in_depth():
    p = SegmentationParams()
    assert pixel_scale(p.reference_depth_m, p.reference_focal_px) == pytest.approx(1.0)
    assert pixel_scale(2 * p.reference_depth_m, p.reference_focal_px) == pytest.approx(0.5)
    with pytest.raises(HumanModelError, match="positive distance"):
        pixel_scale(0.0, 525.0)


def test_resample_closed_spacing():
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    circle = np.stack([100 + 50 * np.cos(t), 100 + 50 * np.sin(t)], axis=1)
    pts = resample_closed(circle, 3.0)
    gaps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert np.allclose(gaps, 3.0, atol=0.05)
    assert len(pts) == pytest.approx(2 * np.pi * 50 / 3, abs=2)


def test_template_segments_into_eight_ordered_paths(template, anchors):
    counts = anchors.counts()
    assert list(counts) == list(PATH_NAMES)
    assert all(n > 0 for n in counts.values()), counts
    # the person's left is on the image's right for a camera facing them
    cx = anchors.camera.matrix[0, 2]
    assert anchors.corners["left_armpit"][0] > cx > anchors.corners["right_armpit"][0]
    assert abs(anchors.corners["crotch"][0] - cx) < 10
    assert anchors.corners["crotch"][1] > anchors.corners["left_armpit"][1]
    left_arm = template.vertices[anchors.edge_sets[0]]
    right_arm = template.vertices[anchors.edge_sets[7]]
    assert np.all(left_arm[:, 0] > 0) and np.all(right_arm[:, 0] < 0)


def test_anchor_sets_are_contiguous_along_the_silhouette(anchors):
    for k, where in enumerate(anchors.edge_contour_index):
        assert np.all(np.diff(where) >= 0), f"set {PATH_NAMES[k]} is not ordered along the contour"
        # the legs' vertex rings are ~2 cm apart: allow 10 resampling intervals between anchors
        assert np.diff(where).max(initial=0) <= 10, f"set {PATH_NAMES[k]} has a gap"


def test_no_anchor_on_head_hands_or_feet(anchors):
    edge = set(anchors.edge_indices.tolist())
    for part, idx in anchors.end_sets.items():
        assert len(idx) > 100, part
        assert not edge & set(idx.tolist()), part


def test_anchors_do_not_depend_on_where_the_template_stands(template, anchors):
    d = np.array([1.0, 0.0, 0.0])
    moved = dataclasses.replace(template, vertices=template.vertices + d, bone_heads=template.bone_heads + d,
                                bone_tails=template.bone_tails + d)
    again = find_anchors(moved)
    for a, b in zip(anchors.edge_sets, again.edge_sets):
        np.testing.assert_array_equal(a, b)


def test_anchor_cache_round_trip_and_invalidation(template, anchors, tmp_path):
    path = tmp_path / "anchors.npz"
    first = anchors_for(template, cache_path=path)
    assert path.is_file()
    second = anchors_for(template, cache_path=path)
    for a, b in zip(first.edge_sets, second.edge_sets):
        np.testing.assert_array_equal(a, b)
    edited = dataclasses.replace(template, vertices=template.vertices * 1.01)
    from humanmodel_addon.core.anchors import cache_key, load_anchors
    assert load_anchors(path, cache_key(edited, AnchorParams())) is None, "an edited mesh must be recomputed"


def test_false_anchor_behind_a_nearer_one_is_removed():
    # Fig. 5.2: D has candidate neighbours A, B, C; B is nearer the contour; A and C are not connected.
    A, B, C, D = 0, 1, 2, 3
    nb = [{B, D}, {A, C, D}, {B, D}, {A, B, C}]
    kept = remove_false_anchors(np.array([A, B, C, D]), np.array([0.5, 0.1, 0.5, 0.6]), nb)
    assert D not in kept and B in kept


def _template_case(template, anchors):
    cam = anchors.camera
    jxy, _ = cam.project(template.joint_positions())
    return {n: jxy[i] for i, n in enumerate(JOINT_NAMES)}


def test_missing_joint_is_a_clear_error(template, anchors):
    joints = _template_case(template, anchors)
    del joints["WristLeft"]
    with pytest.raises(HumanModelError, match="WristLeft"):
        segment_contour(anchors.contour, joints)


def test_too_few_points_for_the_anchors(anchors, template):
    seg = segment_contour(anchors.contour, _template_case(template, anchors))
    counts = np.array([len(p) for p in seg.paths])
    require_enough_points(seg, counts)  # exactly enough is fine
    counts[3] += 1
    with pytest.raises(HumanModelError, match=PATH_NAMES[3].replace("_to_", " to ").replace("_", " ")):
        require_enough_points(seg, counts)


def test_a_path_without_corner_is_a_clear_error():
    # A round "person": joints around a circle, so the armpit paths are arcs without a corner.
    t = np.linspace(-np.pi / 2, 1.5 * np.pi, 2000, endpoint=False)
    contour = np.stack([320 + 150 * np.cos(t), 240 + 150 * np.sin(t)], axis=1)

    def at(deg, r=150.0):
        a = np.radians(deg)
        return np.array([320 + r * np.cos(a), 240 + r * np.sin(a)])

    joints = {"ShoulderCenter": at(-90, 120), "Head": at(-90, 170),
              "WristLeft": at(-20, 140), "HandLeft": at(-20, 190),
              "AnkleLeft": at(50, 140), "FootLeft": at(50, 190),
              "AnkleRight": at(130, 140), "FootRight": at(130, 190),
              "WristRight": at(200, 140), "HandRight": at(200, 190)}
    with pytest.raises(HumanModelError, match="armpit"):
        segment_contour(contour, joints)


def test_a_hand_missing_from_the_contour_is_cut_at_its_wrist(template, anchors):
    joints = _template_case(template, anchors)
    # The hand's region misses the contour (as when the matte loses a hand): the
    # wrist reads 60 px outside the arm, pointing away from it.
    joints["WristLeft"] = joints["WristLeft"] + np.array([0.0, -60.0])
    joints["HandLeft"] = joints["WristLeft"] + np.array([0.0, -30.0])
    seg = segment_contour(anchors.contour, joints)
    assert len(seg.paths) == 8 and all(len(p) for p in seg.paths)
    assert any("left hand" in w for w in seg.warnings)


def test_an_armpit_below_the_crotch_is_a_clear_error(template, anchors, monkeypatch):
    # A silhouette that lost the lower right leg leaves the right side's path short, and its corner is found
    # down by the foot; the model built from that is wrecked, so the segmentation refuses instead.
    from humanmodel_addon.core import segmentation

    joints = _template_case(template, anchors)
    real = segmentation.find_single_corner
    calls = []

    def corner_near_the_foot_on_the_right_side(path_points, **kw):
        calls.append(1)
        return 3 if len(calls) == 3 else real(path_points, **kw)

    monkeypatch.setattr(segmentation, "find_single_corner", corner_near_the_foot_on_the_right_side)
    with pytest.raises(HumanModelError, match="right armpit would lie below the crotch.*outline of the right side "
                                              "is broken"):
        segment_contour(anchors.contour, joints)


def test_a_template_in_separate_pieces_is_refused_about_the_template(template):
    """A mannequin whose head floats above its neck: the message is about the rig, never the capture."""
    import dataclasses

    from humanmodel_addon.core.anchors import find_anchors

    v = template.vertices.copy()
    on_head = np.zeros(template.n_vertices, bool)
    on_head[template.part_vertices("head")] = True
    v[on_head, 2] += 0.15  # the rig stays: no joint on the floating head
    # the faces joining head and neck removed: two pieces
    counts = template.face_vertex_counts
    face_of = np.repeat(np.arange(len(counts)), counts)
    heads = np.bincount(face_of, weights=on_head[template.face_vertices], minlength=len(counts))
    keep = (heads == 0) | (heads == counts)
    corner = np.repeat(keep, counts)
    floating = dataclasses.replace(template, vertices=v, face_vertex_counts=counts[keep],
                                   face_vertices=template.face_vertices[corner], face_uvs=template.face_uvs[corner])
    with pytest.raises(HumanModelError, match=r"template's mesh, seen from the front, falls into 2 separate pieces "
                                              r"\(one with no joint; one holding HipCenter.*make the body's parts touch") as err:
        find_anchors(floating)
    assert "capture again" not in str(err.value)


def test_silhouette_pieces_name_the_joints_each_holds():
    from humanmodel_addon.core.anchors import silhouette_pieces

    mask = np.zeros((60, 80), bool)
    mask[5:20, 30:50] = True
    mask[25:55, 10:70] = True
    mask[0:2, 0:2] = True  # a speck below the share: not a piece
    pieces = silhouette_pieces(mask, {"Head": np.array([40.0, 10.0]), "HipLeft": np.array([20.0, 40.0]),
                                      "HipRight": np.array([60.0, 40.0]), "FootLeft": np.array([79.0, 0.0])})
    assert pieces == ["one holding Head", "one holding HipLeft, HipRight"]
