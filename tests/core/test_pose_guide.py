"""The pose guide: the template drawn where the participant should stand (§6.1)."""
import numpy as np
import pytest

from humanmodel_addon.core.capture import Intrinsics
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.pose_guide import GuideParams, guide_camera_points, guide_mask

KINECT = Intrinsics(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=640, height=480)


def test_guide_fits_the_frame_and_stands_in_the_middle(template):
    mask = guide_mask(template, KINECT)
    rows, cols = np.nonzero(mask > 0.5)
    assert rows.min() > 0 and rows.max() < 479, "head and feet inside the frame"
    assert abs(0.5 * (cols.min() + cols.max()) - 319.5) < 3
    assert 300 < rows.max() - rows.min() < 400, "a 1.67 m template at 2.5 m is ~350 px tall"
    assert set(np.unique(mask)) <= set(np.linspace(0, 1, 5)), "coverage of 2x2 samples"


def test_the_persons_left_is_on_the_images_right(template):
    p = guide_camera_points(template)
    left_hand = template.part_vertices("hand_l")
    assert np.all(p[left_hand, 0] > 0)


def test_farther_is_smaller_and_tilting_up_moves_the_person_down(template):
    near = guide_mask(template, KINECT, GuideParams(distance_m=2.5)).sum()
    far = guide_mask(template, KINECT, GuideParams(distance_m=3.5)).sum()
    assert far < near
    level = np.nonzero(guide_mask(template, KINECT).any(axis=1))[0]
    up = np.nonzero(guide_mask(template, KINECT, GuideParams(tilt_deg=5.0)).any(axis=1))[0]
    assert up.mean() > level.mean()


def test_bad_distance_is_refused(template):
    with pytest.raises(HumanModelError, match="distance"):
        guide_mask(template, KINECT, GuideParams(distance_m=0.2))
