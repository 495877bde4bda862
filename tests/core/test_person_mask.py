"""The person from depth alone, and the whole pipeline on a capture with neither body mask nor skeleton."""
import dataclasses

import numpy as np
import pytest

from humanmodel_addon.core import pipeline, simulator
from humanmodel_addon.core.errors import HumanModelError
from humanmodel_addon.core.person_mask import estimate_body_mask
from humanmodel_addon.core.template import SHIPPED_TEMPLATE


@pytest.fixture(scope="module")
def participant():
    return simulator.simulate_participant(11, params=simulator.SimulatorParams(supersample=1))


def test_the_person_is_found_in_the_depth_image(participant):
    capture, _ = participant
    mask = estimate_body_mask(capture)
    body = capture.body_index
    iou = (mask & body).sum() / (mask | body).sum()
    assert iou > 0.9, iou


def test_an_empty_room_is_a_clear_error(participant):
    capture, _ = participant
    wall = dataclasses.replace(capture, depth=np.full_like(capture.depth, 3500))
    with pytest.raises(HumanModelError, match="no standing person"):
        estimate_body_mask(wall)


def test_a_recording_without_body_mask_or_skeleton_runs_the_whole_pipeline(participant):
    capture, truth = participant
    bare = dataclasses.replace(capture, body_index=None, joints=None, face=None)
    prepared = pipeline.prepare_template(cache_dir=SHIPPED_TEMPLATE.parents[1] / ".cache" / "encodings")
    result = pipeline.run(bare, prepared, texture=False)
    assert any("body mask" in w for w in result.warnings) and any("estimated" in w for w in result.warnings)
    from humanmodel_addon.core.evaluation import contour_diff

    assert contour_diff(result.contour, truth.contour) < 1.0, "the silhouette from the depth-only mask"
