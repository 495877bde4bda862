"""The evaluation generator (issue 16): camera-like edges, sensor depth models, cooperative poses."""
import dataclasses

import numpy as np
import pytest

from humanmodel_addon.core.evaluation import fractional_alpha_per_contour_point
from humanmodel_addon.core.simulation.realism import (KINECT_V1_BASELINE_M, KINECT_V1_SUBPIXEL, filter_downsample,
                                                      sample_realism, sensor_depth)
from humanmodel_addon.core.simulator import (SimulatorParams, evaluation_params, population_strata,
                                             simulate_participant)
from humanmodel_addon.core.skeleton import JOINT_NAMES

FX = 594.2


def _scene():
    """A 60 x 120 px person at 2.5 m in front of a wall at 3.5 m."""
    z = np.full((120, 200), 3.5)
    person = np.zeros(z.shape, bool)
    person[30:90, 70:130] = True
    z[person] = 2.5
    return z, person


def test_kinect_v1_depth_steps_grow_with_distance_and_shadow_the_wall():
    z, person = _scene()
    d = sensor_depth(z, person, "kinect_v1", np.random.default_rng(0), fx=FX)
    inner = d[35:85, 75:125]
    steps = np.diff(np.unique(inner[inner > 0]).astype(float))
    expected = 2.5 ** 2 / (KINECT_V1_SUBPIXEL * FX * KINECT_V1_BASELINE_M) * 1000  # mm between disparity steps
    assert np.median(steps) == pytest.approx(expected, rel=0.15)
    far = d[:, :50]
    wall = np.diff(np.unique(far[far > 0]).astype(float))
    assert np.median(wall) > 1.6 * np.median(steps)  # (3.5 / 2.5)^2 = 1.96 times coarser
    # the projector's shadow: a band of holes right of the person, f b (1/2.5 - 1/3.5) ~ 5 px wide
    rows = slice(40, 80)
    holes = (d[rows, 130:145] == 0).mean(axis=0)
    assert holes[:4].min() > 0.9 and holes[8:].max() < 0.2
    assert (d[rows, 55:68] == 0).mean() < 0.2  # none on the left


def test_time_of_flight_depth_has_flying_pixels_at_edges():
    z, person = _scene()
    d = sensor_depth(z, person, "kinect_v2", np.random.default_rng(1), fx=FX).astype(float)
    between = (d > 2600) & (d < 3400)
    assert between.sum() > 20
    ys, xs = np.nonzero(between)
    near_edge = (np.abs(xs - 69.5) < 2) | (np.abs(xs - 129.5) < 2) | (np.abs(ys - 29.5) < 2) | (np.abs(ys - 89.5) < 2)
    assert near_edge.all()
    inside = d[40:80, 80:120]
    assert np.all(np.abs(inside - 2500) < 20) and np.ptp(inside) > 3  # mm noise, 1 mm steps


def test_pixel_filter_keeps_full_and_empty_exact_and_widens_edges():
    cov = np.zeros((64, 64))
    cov[:, 30:] = 1.0  # a vertical edge at sample 30 (pixel 7.5 at 4 samples per pixel)
    box = cov.reshape(16, 4, 16, 4).mean(axis=(1, 3))
    soft = filter_downsample(cov, 4, 1.5)
    assert np.all(soft[:, :6] == 0) and np.allclose(soft[2:-2, 10:-2], 1.0, rtol=0, atol=1e-12)  # border: empty
    assert ((soft > 0) & (soft < 1)).sum() > ((box > 0) & (box < 1)).sum()
    assert soft[0, 7] == pytest.approx(box[0, 7], abs=0.1)  # same edge position


def test_tuning_generator_draws_nothing_new():
    real = sample_realism(np.random.default_rng(0), SimulatorParams())
    assert real == {"face_tracked": True}


@pytest.fixture(scope="module")
def evaluated():
    params = dataclasses.replace(evaluation_params(), supersample=2, depth_model="kinect_v1", no_face_fraction=1.0)
    return simulate_participant(4, params=params)


def test_evaluation_participant_is_softer_posed_and_untracked_face(evaluated):
    capture, truth = evaluated
    assert capture.face is None and capture.device == "simulator-kinect-v1"
    assert fractional_alpha_per_contour_point(truth.alpha, truth.contour) > 1.0
    targets = truth.participant["realism"]["pose_targets"]
    j = truth.joints  # depth camera frame: x right, y down
    for side, i in (("Left", 0), ("Right", 1)):
        arm = j[JOINT_NAMES.index(f"Elbow{side}")] - j[JOINT_NAMES.index(f"Shoulder{side}")]
        angle = np.degrees(np.arctan2(abs(arm[0]), arm[1]))
        assert angle == pytest.approx(targets["arm_from_body_deg"][i], abs=8.0)
        # the elbow's bend is absolute (0 = straight), not added to the template's rest bend
        fore = j[JOINT_NAMES.index(f"Wrist{side}")] - j[JOINT_NAMES.index(f"Elbow{side}")]
        bend = np.degrees(np.arccos(arm @ fore / np.linalg.norm(arm) / np.linalg.norm(fore)))
        assert bend == pytest.approx(targets["elbow_bend_deg"][i], abs=8.0)
    assert 1.40 <= truth.participant["stature_m"] <= 2.30


def test_a_stratified_population_spans_the_statures_both_sexes_and_untracked_faces():
    params = evaluation_params()
    strata = population_strata(16, 10, params)
    assert sum(s.female for s in strata) == 5
    for sex in (True, False):
        q = sorted(s.stature_quantile for s in strata if s.female == sex)
        assert q[0] == 0.0 and q[-1] == 1.0          # the shortest and the tallest of each sex's range
    assert sum(not s.face_tracked for s in strata) == round(10 * params.no_face_fraction + 1e-9)
    assert {s.female for s in strata if not s.face_tracked} == {True, False}
    assert population_strata(16, 10, SimulatorParams()) == [None] * 10   # the tuning population draws them
