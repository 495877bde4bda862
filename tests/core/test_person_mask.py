"""The person from depth alone, and the whole pipeline on a capture with neither body mask nor skeleton."""
import dataclasses

import cv2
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


def _with(capture, region, z_m):
    """The capture's depth with a surface at ``z_m`` metres drawn over ``region`` where it is nearer."""
    depth = capture.depth.astype(np.float64)
    nearer = region & ((depth == 0) | (z_m * 1000 < depth))
    return dataclasses.replace(capture, depth=np.where(nearer, z_m * 1000, depth).astype(np.uint16),
                               body_index=None)


def _person_z(capture):
    return float(np.median(capture.depth[capture.body_index])) / 1000.0


def test_a_pole_nearer_than_the_person_and_touching_top_and_bottom_is_not_chosen(participant):
    capture, _ = participant
    body = capture.body_index
    xs = np.nonzero(body.any(axis=0))[0]
    pole = np.zeros_like(body)
    pole[:, max(xs[0] - 40, 2):max(xs[0] - 40, 2) + 8] = True  # 8 px wide, the image's full height
    cluttered = _with(capture, pole, _person_z(capture) - 0.6)
    mask = estimate_body_mask(cluttered)
    iou = (mask & body).sum() / (mask | body).sum()
    assert iou > 0.9, iou
    assert not (mask & pole).any()


def test_a_second_person_further_back_and_a_cabinet_lose_to_the_participant(participant):
    capture, _ = participant
    body = capture.body_index
    h, w = body.shape
    ys, xs = np.nonzero(body)
    # the same silhouette at 60 % size, 1 m further back, standing beside the participant
    small = np.zeros_like(body)
    sy = (ys.max() - (ys.max() - ys) * 0.6).astype(int) - 40
    sx = (xs * 0.6).astype(int) + (w - int(xs.max() * 0.6)) - 5
    small[sy, sx] = True
    small = cv2.dilate(small.astype(np.uint8), np.ones((2, 2), np.uint8)).astype(bool) & ~body
    cluttered = _with(capture, small, _person_z(capture) + 1.0)
    cabinet = np.zeros_like(body)
    cabinet[h // 2:h - 60, 5:60] = True
    cluttered = _with(cluttered, cabinet & ~body, _person_z(capture) + 0.5)
    mask = estimate_body_mask(cluttered)
    iou = (mask & body).sum() / (mask | body).sum()
    assert iou > 0.9, iou


def test_no_person_like_region_is_refused_naming_what_was_found(participant):
    capture, _ = participant
    body = capture.body_index
    h, w = body.shape
    room = dataclasses.replace(capture, depth=np.where(body, 0, capture.depth).astype(np.uint16))
    pole = np.zeros_like(body)
    pole[:, 100:110] = True
    with pytest.raises(HumanModelError, match=r"no standing person found in the depth image: .*fully in view and "
                                              r"standing on the floor \(found a region .* touches the image's top"):
        estimate_body_mask(_with(dataclasses.replace(room, body_index=body), pole, 2.0))


def test_a_wrong_calibration_is_refused_about_the_capture(participant):
    # (kept here for the simulated participant) colour principal point 25 px off, as a calibration for
    # another device or image size gives: the silhouette refuses instead of cutting the person
    from humanmodel_addon.core.silhouette import extract_silhouette

    capture, _ = participant
    c = capture.calibration.color
    wrong = dataclasses.replace(capture, calibration=dataclasses.replace(
        capture.calibration, color=dataclasses.replace(c, cx=c.cx + 25)))
    with pytest.raises(HumanModelError, match=r"colour and depth do not line up: the person's (left|right) edges .* "
                                              r"check the calibration"):
        extract_silhouette(wrong)
    extract_silhouette(capture)  # the right calibration passes


def test_the_feet_are_not_cut_at_the_floors_band(participant):
    from humanmodel_addon.core.person_mask import PersonMaskParams

    capture, _ = participant
    body = capture.body_index
    bare = dataclasses.replace(capture, body_index=None)
    with_soles = estimate_body_mask(bare)
    cut = estimate_body_mask(bare, params=PersonMaskParams(sole_step_m=0.0))
    ys = np.nonzero(body)[0]
    feet = np.zeros_like(body)
    feet[ys.max() - int(0.08 * (ys.max() - ys.min())):] = True  # the lowest 8 % of the person
    found = lambda m: (m & body & feet).sum() / (body & feet).sum()  # noqa: E731
    assert found(with_soles) > found(cut) + 0.05
    assert (with_soles & ~body & feet).sum() <= 0.1 * (body & feet).sum()  # not the floor around them
    assert not (cut & ~with_soles).any()


def test_with_a_skeleton_the_participant_wins_over_a_nearer_second_person(participant):
    capture, _ = participant
    body = capture.body_index
    h, w = body.shape
    ys, xs = np.nonzero(body)
    # the participant again, beside them and half a metre nearer (their own depth relief), feet on the same row
    dx = (xs.max() - xs.min()) + 10
    if xs.max() + dx >= w - 3:
        dx = -dx
    ok = (xs + dx > 2) & (xs + dx < w - 3)
    depth = capture.depth.astype(np.int64)
    other = np.zeros_like(body)
    other[ys[ok], xs[ok] + dx] = True
    depth[ys[ok], xs[ok] + dx] = depth[ys[ok], xs[ok]] - 500
    other &= ~body
    assert other.sum() > 0.5 * body.sum()
    cluttered = dataclasses.replace(capture, depth=depth.astype(np.uint16), body_index=None)
    mask = estimate_body_mask(cluttered)
    iou = (mask & body).sum() / (mask | body).sum()
    assert iou > 0.9, iou  # the skeleton's joints lie in the participant
    nearest = estimate_body_mask(dataclasses.replace(cluttered, joints=None))
    assert (nearest & other).sum() > 0.8 * nearest.sum()  # without one, the nearest person-like region


def test_a_life_size_cut_out_of_a_person_is_flat_and_refused(participant):
    capture, _ = participant
    body = capture.body_index
    # the participant's outline as a flat board at their depth, facing the sensor: person-shaped, standing,
    # but every point within millimetres of one plane
    board = dataclasses.replace(capture, depth=np.where(body, int(_person_z(capture) * 1000),
                                                        capture.depth).astype(np.uint16), body_index=None, joints=None)
    with pytest.raises(HumanModelError, match=r"no standing person found in the depth image: .*is flat \(its points "
                                              r"lie within 0\.\d cm of a plane: a wall, a door or a board"):
        estimate_body_mask(board)
