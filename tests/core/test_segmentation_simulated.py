"""Segmentation of simulated participants: corners near the truth, and a cloth fold is not an armpit (Fig. 5.10)."""
import numpy as np
import pytest

from humanmodel_addon.core import simulator
from humanmodel_addon.core.segmentation import segment_capture_contour


@pytest.mark.parametrize("side", ["left", "right"])
def test_a_cloth_fold_near_the_armpit_is_not_the_armpit(side):
    params = simulator.SimulatorParams(fold_near_armpit=side, supersample=2)
    capture, truth = simulator.simulate_participant(3, params=params)
    seg = segment_capture_contour(truth.contour, capture)
    for ours, theirs in (("left_armpit", "armpit_left"), ("crotch", "crotch"), ("right_armpit", "armpit_right")):
        err = np.linalg.norm(seg.corner_xy(ours) - np.asarray(truth.corners[theirs]["xy"]))
        assert err <= 2 * seg.interval, f"{ours} found {err:.1f} px from the truth"
    assert [len(p) > 0 for p in seg.paths] == [True] * 8


@pytest.mark.parametrize("seed", [1, 4])
def test_a_hand_hanging_beside_the_thigh_is_not_taken_for_the_thigh(seed):
    """Arms 18° from the body, straight: the thigh's outline passes within the hand's radius of the wrist. The hand
    is the stretch through the hand, the side's path runs on to the armpit, and all three corners are found."""
    params = simulator.SimulatorParams(pose_model="cooperative", arm_angle_deg=(18.0, 18.5),
                                       elbow_bend_deg=(0.0, 0.5), supersample=2)
    capture, truth = simulator.simulate_participant(seed, params=params)
    seg = segment_capture_contour(truth.contour, capture)
    for ours, theirs in (("left_armpit", "armpit_left"), ("crotch", "crotch"), ("right_armpit", "armpit_right")):
        err = np.linalg.norm(seg.corner_xy(ours) - np.asarray(truth.corners[theirs]["xy"]))
        assert err <= 2 * seg.interval, f"{ours} found {err:.1f} px from the truth"
