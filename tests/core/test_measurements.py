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
    """Fitted through a color camera whose focal length is 2 % long (slope b of the depth→color shift), the model
    is 1 - b times the person across the view and true along it; the real size measures the person."""
    from humanmodel_addon.core.camera import FRONT_VIEW_ROTATION

    b = 0.0196
    r = FRONT_VIEW_ROTATION
    seen = template.vertices @ (r.T @ np.diag([1 - b, 1 - b, 1.0]) @ r).T
    stretch = M.camera_stretch(r, (-2.5, b))
    sized = M.model_at_size(template, seen, 1.0, feet=measures.foot_vertices, stretch=stretch)
    got, want = M.measure_body(measures, sized.vertices), M.measure_body(measures, template.vertices)
    for k in M.MEASUREMENT_NAMES:
        assert got[k] == pytest.approx(want[k], rel=1e-9), k
    np.testing.assert_allclose(M.camera_stretch(r, None), np.eye(3))
    np.testing.assert_allclose(M.camera_stretch(r, (3.0, 0.0)), np.eye(3))
    kept = M.model_at_size(template, seen, 1.0, feet=measures.foot_vertices, stretch=stretch, keep_template_size=True)
    assert M.measure_body(measures, kept.vertices)["height"] == pytest.approx(
        M.measure_body(measures, seen)["height"], abs=1e-12)
