"""Body measurements defined on the template and the real-size model (core/measurements.py)."""
import numpy as np
import pytest
from scipy.spatial import ConvexHull

from humanmodel_addon.core import measurements as M


@pytest.fixture(scope="module")
def measures(template):
    return M.derive_measures(template)


def test_tape_girth_of_a_tilted_polygon_is_its_perimeter():
    rng = np.random.default_rng(4)
    n, r = 24, 0.15
    a = 2 * np.pi * np.arange(n) / n
    ring = np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(n)])
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    inner = 0.5 * ring[::3]            # points inside the hull do not lengthen the tape
    pts = np.vstack([ring, inner]) @ q.T + rng.normal(size=3)
    assert M.tape_girth(pts) == pytest.approx(2 * n * r * np.sin(np.pi / n), rel=1e-9)


def test_measurements_on_the_template_equal_hand_computed_values(template, measures):
    v = template.vertices
    got = M.measure_body(measures, v)
    lm = measures.landmarks
    assert got["height"] == pytest.approx(v[:, 2].max() - v[:, 2].min(), abs=1e-9)
    assert got["shoulder_width"] == pytest.approx(np.linalg.norm(v[lm["shoulder_l"]] - v[lm["shoulder_r"]]))
    assert got["arm_length"] == pytest.approx(np.linalg.norm(v[lm["shoulder_l"]] - v[lm["wrist_l"]]))
    assert got["inseam"] == pytest.approx(v[lm["crotch"], 2] - v[:, 2].min())
    for name in ("chest", "waist", "hip"):
        xy = v[measures.loops[name], :2]      # the loops are horizontal bands: their tape in the XY plane
        hull = xy[ConvexHull(xy).vertices]
        hand = np.linalg.norm(hull - np.roll(hull, 1, axis=0), axis=1).sum()
        assert got[name] == pytest.approx(hand, abs=5e-4), name
    # plausible for MakeHuman's 1.67 m base body, in cm
    cm = M.in_cm(got)
    assert 160 < cm["height"] < 175 and 25 < cm["shoulder_width"] < 45 and cm["waist"] < cm["chest"]
    assert cm["waist"] < cm["hip"] and 60 < cm["inseam"] < 90 and 40 < cm["arm_length"] < 65


def test_rules_are_deterministic(template, measures):
    again = M.derive_measures(template)
    assert again.landmarks == measures.landmarks
    for k in measures.loops:
        np.testing.assert_array_equal(again.loops[k], measures.loops[k])


def test_real_size_scales_the_body_and_stands_it_on_the_floor(template, measures):
    v = template.vertices + np.array([0.0, 0.0, -0.03])        # decoded 3 cm below the floor
    sized = M.model_at_size(template, v, 1.1, feet=measures.foot_vertices)
    assert sized.scale == 1.1 and sized.real_scale == 1.1
    assert sized.vertices[measures.foot_vertices, 2].min() == pytest.approx(0.0, abs=1e-12)
    base = M.measure_body(measures, template.vertices)
    got = M.measure_body(measures, sized.vertices)
    for k in M.MEASUREMENT_NAMES:
        assert got[k] == pytest.approx(1.1 * base[k], rel=1e-9), k
    # the rig follows the body (bone rules over the sized vertices)
    assert np.ptp(sized.bone_heads[:, 2]) == pytest.approx(1.1 * np.ptp(template.bone_heads[:, 2]), rel=0.02)
    kept = M.model_at_size(template, v, 1.1, feet=measures.foot_vertices, keep_template_size=True)
    assert kept.scale == 1.0
    assert M.measure_body(measures, kept.vertices)["height"] == pytest.approx(base["height"], abs=1e-12)
    assert kept.vertices[measures.foot_vertices, 2].min() == pytest.approx(0.0, abs=1e-12)


def test_the_floor_of_another_frame(template, measures):
    """Body space sits 0.5 m above the armature's origin and is turned about Z: feet at the armature's Z = 0."""
    c, s = np.cos(0.4), np.sin(0.4)
    m = np.array([[c, -s, 0, 0.2], [s, c, 0, 0.0], [0, 0, 1, 0.5], [0, 0, 0, 1.0]])
    sized = M.model_at_size(template, template.vertices, 1.0, feet=measures.foot_vertices, body_to_floor=m)
    feet = sized.vertices[measures.foot_vertices] @ m[:3, :3].T + m[:3, 3]
    assert feet[:, 2].min() == pytest.approx(0.0, abs=1e-12)


def test_a_bad_scale_is_refused(template, measures):
    from humanmodel_addon.core.errors import HumanModelError

    with pytest.raises(HumanModelError, match="scale"):
        M.model_at_size(template, template.vertices, float("nan"))


def test_a_long_color_focal_length_is_undone_at_real_size(template, measures):
    """Fitted through a color camera whose reported focal length is 2 % long (f = (1 + s) f_true), the model is
    1 / (1 + s) times the person across the view and true along it; the real size measures the person."""
    from humanmodel_addon.core.camera import FRONT_VIEW_ROTATION

    s = 0.0196
    r = FRONT_VIEW_ROTATION
    seen = template.vertices @ (r.T @ np.diag([1 / (1 + s), 1 / (1 + s), 1.0]) @ r).T
    stretch = M.camera_stretch(r, s)
    sized = M.model_at_size(template, seen, 1.0, feet=measures.foot_vertices, stretch=stretch)
    got, want = M.measure_body(measures, sized.vertices), M.measure_body(measures, template.vertices)
    for k in M.MEASUREMENT_NAMES:
        assert got[k] == pytest.approx(want[k], rel=1e-9), k
    np.testing.assert_allclose(M.camera_stretch(r, None), np.eye(3))
    np.testing.assert_allclose(M.camera_stretch(r, 0.0), np.eye(3))
    kept = M.model_at_size(template, seen, 1.0, feet=measures.foot_vertices, stretch=stretch, keep_template_size=True)
    assert M.measure_body(measures, kept.vertices)["height"] == pytest.approx(
        M.measure_body(measures, seen)["height"], abs=1e-12)


def _outline_capture(s, shift_px, rng):
    """A person-like outline (a disc on a body with two legs and two arms, hollows between them) at 2.5 m, seen
    by a depth camera whose intrinsics are true and a color camera whose reported focal length is (1 + s) times
    its true one and whose principal point is ``shift_px`` right of its true one. Returns the capture (reported
    calibration) and the color outline the true color camera sees, (K, 2) pixels, 1 px apart, ordered."""
    from humanmodel_addon.core.capture import Calibration, Capture, Intrinsics
    from humanmodel_addon.core.contour import order_contour

    # the outline in normalised image coordinates (X/Z, Y/Z), y down: a union of discs and boxes, as a mask
    # drawn at 8x the depth resolution and traced once, so both cameras see the same shape
    depth_k = Intrinsics(fx=580.0, fy=580.0, cx=319.5, cy=239.5, width=640, height=480)
    big = np.zeros((480 * 8, 640 * 8), np.uint8)
    to_big = lambda x, y: (int(round(8 * (depth_k.fx * x + depth_k.cx))), int(round(8 * (depth_k.fy * y + depth_k.cy))))  # noqa: E731
    import cv2
    cv2.circle(big, to_big(0.0, -0.30), int(8 * 580 * 0.045), 1, -1)                      # head
    cv2.rectangle(big, to_big(-0.09, -0.24), to_big(0.09, 0.05), 1, -1)                  # torso
    for side in (-1, 1):
        cv2.rectangle(big, to_big(side * 0.02, 0.05), to_big(side * 0.08, 0.36), 1, -1)  # legs
        arm = np.array([to_big(side * 0.09, -0.22), to_big(side * 0.24, 0.02), to_big(side * 0.21, 0.04),
                        to_big(side * 0.09, -0.14)], np.int32)
        cv2.fillPoly(big, [arm], 1)                                                       # arms
    # the depth mask: pixel centres inside the shape
    mask = big[4::8, 4::8].astype(bool)
    traced, _ = cv2.findContours(big, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    norm = (max(traced, key=cv2.contourArea).reshape(-1, 2) / 8.0 - [depth_k.cx, depth_k.cy]) / [depth_k.fx, depth_k.fy]
    color_k = Intrinsics(fx=525.0 * (1 + s), fy=525.0 * (1 + s), cx=320.0, cy=250.0, width=640, height=480)
    true_xy = norm * 525.0 + [320.0 - shift_px, 250.0]
    step = np.linalg.norm(np.diff(true_xy, axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(step)])
    keep = np.searchsorted(along, np.arange(0.0, along[-1], 1.0))
    contour = order_contour(true_xy[keep] + rng.normal(0, 0.1, (len(keep), 2)))
    depth = np.where(mask, 2500, 0).astype(np.uint16)
    cal = Calibration(color=color_k, depth=depth_k, rotation=np.eye(3), translation=np.zeros(3))
    capture = Capture(color=np.zeros((480, 640, 3), np.uint8), depth=depth, body_index=mask, calibration=cal,
                      device="test")
    return capture, contour


@pytest.mark.parametrize("s", [0.0, 0.02, -0.015])
def test_color_focal_error_is_measured_from_the_depth_outline(s):
    rng = np.random.default_rng(18)
    capture, contour = _outline_capture(s, 4.0, rng)
    assert M.color_focal_error(capture, contour) == pytest.approx(s, abs=0.002)


def test_color_focal_error_needs_the_depth_outline():
    import dataclasses

    rng = np.random.default_rng(3)
    capture, contour = _outline_capture(0.02, 4.0, rng)
    assert M.color_focal_error(dataclasses.replace(capture, body_index=None), contour) is None
    empty = dataclasses.replace(capture, body_index=np.zeros_like(capture.body_index))
    assert M.color_focal_error(empty, contour) is None
    # an outline elsewhere in the image (not this person's) is not read as a focal error
    assert M.color_focal_error(capture, contour + [150.0, 0.0]) is None


def test_color_focal_error_reads_a_per_pixel_depth_to_color_map():
    import dataclasses

    from humanmodel_addon.core.rough_mask import map_depth_to_color

    capture, contour = _outline_capture(0.02, 4.0, np.random.default_rng(5))
    xy, _ = map_depth_to_color(capture)
    mapped = dataclasses.replace(capture, depth_to_color=xy.astype(np.float32))
    assert M.color_focal_error(mapped, contour) == pytest.approx(0.02, abs=0.002)
