"""The orchestrator: every stage of ``STAGES`` is its own step, with progress, its seconds and a cancel point."""
import dataclasses

import numpy as np

from humanmodel_addon.core import pipeline, reshaping


def _steps(capture, prepared, contour, params=pipeline.PipelineParams()):
    gen = pipeline.run_steps(capture, prepared, params=params, contour=contour, texture=False)
    seen = []
    while True:
        try:
            seen.append(next(gen))
        except StopIteration as stop:
            return seen, stop.value


def test_one_progress_step_per_stage_in_order_and_the_timings_sum_to_the_run(prepared, template_capture):
    capture, contour = template_capture
    steps, result = _steps(capture, prepared, contour)
    names = [name for name, _ in pipeline.STAGES]
    assert [p.stage for p in steps] == names
    assert [p.fraction for p in steps] == [(i + 1) / len(names) for i in range(len(names))]
    assert [p.message for p in steps[:-1]] == [text for _, text in pipeline.STAGES[1:]]
    assert list(result.timings) == names and all(s >= 0 for s in result.timings.values())
    assert [p.seconds for p in steps] == [result.timings[n] for n in names]
    assert list(result.reshape.timings)[:len(pipeline.RESHAPE_STAGES)] == list(pipeline.RESHAPE_STAGES)


def test_closing_the_steps_between_matching_and_decoding_decodes_nothing(prepared, template_capture, monkeypatch):
    capture, contour = template_capture
    decoded = []
    monkeypatch.setattr(reshaping, "decode_shape", lambda *a, **k: decoded.append(1))
    gen = pipeline.run_steps(capture, prepared, contour=contour, texture=False)
    for progress in gen:
        if progress.stage == "targets":
            break
    gen.close()  # what the modal Build's cancel does at the worker's next stage boundary
    assert decoded == []


def test_the_stages_hand_on_plain_data(prepared, template_capture):
    capture, contour = template_capture
    t, anchors = prepared.template, prepared.anchors
    seg = reshaping.segment(t, anchors, capture, contour)
    ends = reshaping.refit_end_parts(anchors, capture, seg)
    matches = reshaping.match_anchors(t, anchors, capture, contour, seg, ends.guide_joints)
    targets = reshaping.place_anchor_targets(t, anchors, capture, seg, ends, matches)
    for value in (seg, ends, matches):
        assert dataclasses.is_dataclass(value) and type(value).__dataclass_params__.frozen
    assert seg.cam.shape == (t.n_vertices, 3) and seg.joints_cam.shape == (20, 3)
    assert len(matches.sets) == len(matches.target_xy) == 8
    assert targets.shape == (len(prepared.encoding.anchor_indices), 3) and np.all(np.isfinite(targets))
    # the pipeline's run gives the same targets: the orchestrator only calls these functions in order
    result = pipeline.run(capture, prepared, contour=contour, texture=False)
    np.testing.assert_array_equal(result.reshape.anchor_targets, targets)


def test_reposed_is_recorded_not_inferred(prepared, template_capture):
    capture, contour = template_capture
    plain = pipeline.run(capture, prepared, contour=contour, texture=False)
    assert plain.reshape.reposed is False
    params = pipeline.PipelineParams(reshape=reshaping.ReshapeParams(repose=True))
    posed = pipeline.run(capture, prepared, contour=contour, params=params, texture=False)
    assert posed.reshape.reposed is True
    # the model meets its capture posed the way it was matched, by default
    np.testing.assert_array_equal(reshaping.model_camera_vertices(posed.reshape, prepared.template, capture),
                                  reshaping.model_camera_vertices(posed.reshape, prepared.template, capture,
                                                                  repose=True))
