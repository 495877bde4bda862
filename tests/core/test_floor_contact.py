"""The soles put on the floor the depth image shows (core/floor_contact.py)."""
import numpy as np
import pytest

from humanmodel_addon.core import floor_contact as F
from humanmodel_addon.core.capture import Calibration, Capture, Intrinsics
from humanmodel_addon.core.skeleton import JOINT_NAMES

BASELINE = np.array([0.025, 0.0, 0.0])


def _floor_capture(rng, *, height=0.9, pitch_deg=8.0, noise_mm=4.0):
    """A depth camera ``height`` m above a floor, looking down by ``pitch_deg``, with a person (a box of pixels
    at 2.5 m) standing in the middle; the color camera 25 mm to its right. Returns the capture and the floor's
    plane in the color camera frame, ``(normal up, offset)``."""
    k = Intrinsics(fx=580.0, fy=580.0, cx=319.5, cy=239.5, width=640, height=480)
    a = np.radians(pitch_deg)
    up = np.array([0.0, -np.cos(a), -np.sin(a)])        # the world's up in a camera looking down by a
    ys, xs = np.mgrid[0:480, 0:640].astype(np.float64)
    rays = np.stack([(xs - k.cx) / k.fx, (ys - k.cy) / k.fy, np.ones_like(xs)], axis=-1)
    with np.errstate(divide="ignore"):
        z = height / -(rays @ up)                          # up . (z ray) = -height on the floor
    z = np.where((z > 0) & (z < 6.0), z, 8.0)                # the far wall where the floor is not seen
    z += rng.normal(0, noise_mm * 1e-3, z.shape) * z ** 2
    person = np.zeros((480, 640), bool)
    person[60:330, 270:370] = True
    z[person] = 2.5
    depth = np.round(1000 * z).astype(np.uint16)
    cal = Calibration(color=k, depth=k, rotation=np.eye(3), translation=BASELINE.copy())
    capture = Capture(color=np.zeros((480, 640, 3), np.uint8), depth=depth, body_index=person, calibration=cal,
                      device="test")
    return capture, (up, height - float(up @ BASELINE))


def test_the_floor_is_found_in_the_color_camera_frame():
    rng = np.random.default_rng(1)
    capture, (up, offset) = _floor_capture(rng)
    n, d = F.floor_in_color(capture)
    assert np.degrees(np.arccos(np.clip(n @ up, -1, 1))) < 0.3
    assert d == pytest.approx(offset, abs=0.003)


def test_no_floor_no_plane():
    rng = np.random.default_rng(2)
    capture, _ = _floor_capture(rng, pitch_deg=-40.0)      # looking up: no floor in the image
    assert F.floor_in_color(capture) is None
    import dataclasses
    assert F.floor_in_color(dataclasses.replace(capture, body_index=None)) is None


def _standing(template, rng, *, drop=(0.02, -0.015)):
    """The template in a level camera 2.6 m in front of it, its floor (Z = 0) as the camera's plane; the left
    foot (with its shin) sunk ``drop[0]`` m into the floor, the right one lifted ``-drop[1]``."""
    from humanmodel_addon.core.camera import FRONT_VIEW_ROTATION

    r = FRONT_VIEW_ROTATION
    t = np.array([0.0, 0.9, 2.6])                      # the template's origin 0.9 m below the camera's axis
    feet = {p: template.part_vertices(p) for p in ("foot_l", "foot_r")}
    weights = F.shin_weights(template.vertices, template.joint_positions(), feet)
    v = template.vertices.copy()
    v[:, 2] -= drop[0] * weights["foot_l"] + drop[1] * weights["foot_r"]
    up = r @ np.array([0.0, 0.0, 1.0])
    floor = (up, -float(up @ t))                          # the template's Z = 0, in the camera
    return v @ r.T + t, template.vertices @ r.T + t, weights, floor


def test_sunken_and_lifted_feet_are_put_on_the_floor_and_the_rest_stays(template):
    rng = np.random.default_rng(3)
    cam, truth, weights, floor = _standing(template, rng)
    moved, contact = F.soles_on_floor(cam, weights, floor)
    assert contact.moves["foot_l"] == pytest.approx(0.02, abs=1e-9)
    assert contact.moves["foot_r"] == pytest.approx(-0.015, abs=1e-9)
    np.testing.assert_allclose(moved, truth, atol=1e-9)
    knees = [JOINT_NAMES.index(j) for j in ("KneeLeft", "KneeRight")]
    above = template.vertices[:, 2] > template.joint_positions()[knees, 2].max()
    np.testing.assert_array_equal(moved[above], cam[above])
    # a shin weight falls from the ankle to the knee
    w = weights["foot_l"]
    assert w.max() == 1.0 and w[above].max() == 0.0 and 0 < np.count_nonzero((w > 0) & (w < 1))


def test_a_foot_far_from_the_floor_is_left_alone(template):
    rng = np.random.default_rng(4)
    cam, _, weights, floor = _standing(template, rng, drop=(0.09, 0.0))
    moved, contact = F.soles_on_floor(cam, weights, floor)
    assert contact.moves["foot_l"] == 0.0
    np.testing.assert_allclose(moved[weights["foot_l"] > 0], cam[weights["foot_l"] > 0], atol=1e-9)


def test_the_floor_is_carried_into_the_frame_of_a_long_focal_length(template):
    """A model fitted through a color focal length reported 2 % long is the person shrunk across the view:
    standing on the floor, it is not moved once the floor is carried into its frame (and would be without)."""
    rng = np.random.default_rng(5)
    _, truth, weights, floor = _standing(template, rng, drop=(0.0, 0.0))
    s = 0.02
    seen = truth / np.array([1 + s, 1 + s, 1.0])
    moved, contact = F.soles_on_floor(seen, weights, floor, focal_error=s)
    assert max(abs(m) for m in contact.moves.values()) < 1e-9
    _, naive = F.soles_on_floor(seen, weights, floor)
    assert min(abs(m) for m in naive.moves.values()) > 0.01
