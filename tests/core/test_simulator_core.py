"""Tests of the Kinect v1 simulator (humanmodel_addon/core/simulator.py and core/simulation/)."""
import dataclasses

import numpy as np
import pytest

from humanmodel_addon.core.camera import project_points
from humanmodel_addon.core.capture import load_capture, validate_capture
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.simulation.kinect import (CameraPlacement, Misregistration, burrus_calibration,
                                                     template_to_camera, true_calibration)
from humanmodel_addon.core.simulation.shape import MacroSliders, macro_target_weights, parse_target
from humanmodel_addon.core.simulation.truth import iso_contour
from humanmodel_addon.core.simulator import (SimulatorParams, load_truth, measure_misregistration,
                                             participant_seeds, simulate_participant, write_participant)
from humanmodel_addon.core.skeleton import JOINT_NAMES


@pytest.fixture(scope="module")
def simulated():
    # Template shape only (no MakeHuman wheel needed); one participant with a fold.
    return simulate_participant(12345, params=SimulatorParams(fold_near_armpit="left"))


def _bilinear(img, pts):
    x, y = pts[:, 0], pts[:, 1]
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    x1, y1 = np.minimum(x0 + 1, img.shape[1] - 1), np.minimum(y0 + 1, img.shape[0] - 1)
    fx, fy = x - x0, y - y0
    return ((1 - fx) * (1 - fy) * img[y0, x0] + fx * (1 - fy) * img[y0, x1] + (1 - fx) * fy * img[y1, x0]
            + fx * fy * img[y1, x1])


def test_simulator_template_to_camera_axes():
    pl = CameraPlacement(position=(0.0, -2.5, 1.0))
    p = template_to_camera(np.array([[0, 0, 1.0], [0.3, 0, 1.0], [0, 0, 1.5], [0, 0.5, 1.0]]), pl)
    assert np.allclose(p[0], [0, 0, 2.5])
    # The person's left (+X) is on the image's right, up is -y, away from the camera is +z.
    assert p[1, 0] > 0 and abs(p[1, 1]) < 1e-12
    assert p[2, 1] < 0
    assert p[3, 2] == pytest.approx(3.0)
    k = burrus_calibration().depth
    xy = project_points(p, k.matrix())
    assert xy[1, 0] > k.cx and xy[2, 1] < k.cy
    # Looking down tilts the view: a point at the camera's height appears above the image centre.
    down = template_to_camera(np.array([[0, 0, 1.0]]), CameraPlacement(position=(0, -2.5, 1.0), pitch_deg=5))
    assert down[0, 1] < 0


def test_simulator_macro_weights_split_each_category():
    w = macro_target_weights(MacroSliders(gender=0.8, age=0.6, muscle=0.7, weight=0.3, height=0.9,
                                          proportions=0.2))
    universal = sum(v for k, v in w.items() if k.startswith("universal-"))
    assert universal == pytest.approx(1.0)
    race = sum(v for k, v in w.items() if "-" in k and k.split("-")[0] in ("african", "asian", "caucasian"))
    assert race == pytest.approx(1.0)
    assert sum(v for k, v in w.items() if k.startswith("height/")) == pytest.approx(0.8)
    assert sum(v for k, v in w.items() if k.startswith("proportions/")) == pytest.approx(0.6)
    assert w["universal-male-young-maxmuscle-minweight"] == pytest.approx(0.8 * 0.8 * 0.4 * 0.4)
    with pytest.raises(HumanModelError):
        MacroSliders(age=0.3)


def test_simulator_parse_target_skips_comments():
    idx, off = parse_target("# comment\n3 0.1 -0.2 0.3\n\n7 1 2 3\n")
    assert idx.tolist() == [3, 7] and np.allclose(off, [[0.1, -0.2, 0.3], [1, 2, 3]])


def test_simulator_iso_contour_disc_orientation_and_level():
    yy, xx = np.mgrid[0:60, 0:70]
    alpha = np.clip(12.5 - np.hypot(xx - 33.3, yy - 28.1), 0, 1)
    c = iso_contour(alpha)
    r = np.hypot(c[:, 0] - 33.3, c[:, 1] - 28.1)
    assert np.abs(r - 12.0).max() < 0.1
    area = 0.5 * np.sum(c[:, 0] * np.roll(c[:, 1], -1) - np.roll(c[:, 0], -1) * c[:, 1])
    assert area > 0  # head first, toward the image's right
    assert c[0, 1] == c[:, 1].min()
    assert np.allclose(_bilinear(alpha, c), 0.5, atol=1e-9)


def test_simulator_truth_contour_lies_on_half_alpha(simulated):
    capture, truth = simulated
    c = truth.contour
    assert c.ndim == 2 and c.shape[1] == 2 and len(c) > 500
    assert np.allclose(_bilinear(truth.alpha.astype(np.float64), c), 0.5, atol=1e-6)
    # Sub-pixel and antialiased: fractional alpha along the silhouette.
    frac = (truth.alpha > 0) & (truth.alpha < 1)
    assert frac.sum() > 0.5 * len(c)
    # Ordered from the head toward the image's right (the person's left side first).
    area = 0.5 * np.sum(c[:, 0] * np.roll(c[:, 1], -1) - np.roll(c[:, 0], -1) * c[:, 1])
    assert area > 0
    assert c[0, 1] < c[:, 1].min() + 3
    assert np.mean(c[1:30, 0] - c[0, 0]) > 0


def test_simulator_misregistration_present_in_body_mask(simulated):
    capture, truth = simulated
    m = measure_misregistration(capture, truth)
    assert m["rows"] > 200
    assert 1.0 < m["left_px"] < 6.0
    assert 2.0 < m["right_px"] < 9.0
    assert m["right_px"] > m["left_px"]  # grows with the column (eq. 5.1's form)
    # The depth itself is consistent: with the true calibration the mask lands on the silhouette.
    true_cal = true_calibration(capture.calibration, Misregistration())
    fixed = dataclasses.replace(capture, calibration=true_cal)
    m0 = measure_misregistration(fixed, truth)
    assert abs(m0["left_px"]) < 1.5 and abs(m0["right_px"]) < 1.5


def test_simulator_capture_is_valid_and_kinect_like(simulated):
    capture, truth = simulated
    validate_capture(capture)
    assert capture.color.shape == (480, 640, 3) and capture.depth.shape == (480, 640)
    assert capture.body_index.dtype == bool and capture.body_index.sum() > 5000
    person = capture.depth[capture.body_index]
    assert 2000 < np.median(person) < 3200
    assert (capture.depth == 0).sum() > 100  # holes along edges
    err = np.linalg.norm(capture.joints.positions - truth.joints, axis=1)
    assert 0.003 < err.mean() < 0.08
    # Corners: armpits above the crotch; the left armpit on the image's right.
    c = truth.corners
    assert c["armpit_left"]["xy"][1] < c["crotch"]["xy"][1]
    assert c["armpit_left"]["xy"][0] > c["crotch"]["xy"][0] > c["armpit_right"]["xy"][0]
    assert truth.vertices_camera.shape[1] == 3 and truth.joints.shape == (len(JOINT_NAMES), 3)
    assert truth.participant["fold"]["side"] == "left"


def test_simulator_write_and_load_round_trip(simulated, tmp_path):
    capture, truth = simulated
    folder = write_participant(tmp_path / "p", capture, truth)
    assert load_capture(folder) == capture
    back = load_truth(folder)
    assert np.array_equal(back.alpha, truth.alpha) and np.array_equal(back.contour, truth.contour)
    assert np.array_equal(back.surface_color, truth.surface_color)
    assert back.corners == truth.corners
    assert back.participant["seed"] == 12345


def test_simulator_deterministic_by_seed():
    seeds = participant_seeds(1, 3)
    assert seeds == participant_seeds(1, 3) and len(set(seeds)) == 3
    params = SimulatorParams(supersample=1)
    a, ta = simulate_participant(7, params=params)
    b, tb = simulate_participant(7, params=params)
    assert a == b and np.array_equal(ta.alpha, tb.alpha)


def test_simulator_compact_alpha_round_trip(simulated, tmp_path):
    capture, truth = simulated
    folder = write_participant(tmp_path / "c", capture, truth, compact=True)
    assert not (folder / "truth" / "alpha.npy").exists()
    assert np.array_equal(load_truth(folder).alpha, truth.alpha)


def test_simulator_committed_sample_loads():
    import pathlib

    sample = pathlib.Path(__file__).resolve().parents[2] / "humanmodel_addon" / "data" / "sample_capture"
    capture = load_capture(sample)
    truth = load_truth(sample)
    validate_capture(capture)
    assert truth.alpha.shape == capture.color.shape[:2]
    assert np.allclose(_bilinear(truth.alpha.astype(np.float64), truth.contour), 0.5, atol=1e-6)
    size = sum(p.stat().st_size for p in sample.rglob("*") if p.is_file())
    assert size < 2_000_000


def test_simulator_makehuman_shapes_differ():
    from humanmodel_addon.core.simulation.shape import WheelTargets, find_anny_wheel, shape_offsets
    from humanmodel_addon.core.template import load_template

    wheel = find_anny_wheel()
    if wheel is None:
        pytest.skip("anny wheel not cached (.cache/anny); fetch it with scripts/build_template.py")
    tpl = load_template()
    targets = WheelTargets(wheel)
    thin = tpl.vertices + shape_offsets(MacroSliders(gender=0.0, weight=0.1, muscle=0.3), targets, tpl.n_vertices)
    heavy = tpl.vertices + shape_offsets(MacroSliders(gender=1.0, weight=1.0, muscle=0.7), targets, tpl.n_vertices)
    # Waist depth (front-to-back extent of the torso band) is clearly larger for the heavy male.
    def depth_at(v, frac):
        z = v[:, 2] - v[:, 2].min()
        band = np.abs(z - frac * z.max()) < 0.02
        band &= np.abs(v[:, 0]) < 0.2
        return np.ptp(v[band, 1])
    assert depth_at(heavy, 0.6) > 1.15 * depth_at(thin, 0.6)
