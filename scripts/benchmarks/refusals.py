"""Benchmark section: the captures the pipeline must refuse, and whether it says so clearly (issue 16).

Five captures no model should come out of, made from the evaluation
generator (``simulator.evaluation_params()``, seeds of their own):

- ``arms_down``: arms hanging against the body (3-6 degrees from it);
- ``hands_at_chest``: hands together in front of the chest;
- ``cut_by_border``: the person stands so far to the side that the image border cuts them;
- ``two_people``: a second person beside the first (their pixels, depth and body mask added);
- ``wrong_calibration``: a participant of the population with the color intrinsics of the
  1280 x 1024 mode (twice the focal length and principal point).

Each runs through ``pipeline.run`` (texture off). *Refused clearly* means it
ends in a ``HumanModelError`` whose message is about the capture
(``core.evaluation.refusal_clarity``: no internal identifiers such as
``left_wrist_to_left_ankle``, no code); an internal exception, an unclear
message or a model made anyway do not count.
"""
from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from benchmarks.common import Section, md_table

#: The must-refuse cases, in report order.
CASES = ("arms_down", "hands_at_chest", "cut_by_border", "two_people", "wrong_calibration")
#: Seed of the must-refuse participants (not the evaluation population's, not the tuning one's).
REFUSAL_SEED = 1616


def _simulate(seed, **kw):
    from humanmodel_addon.core.simulator import evaluation_params, simulate_participant
    from simulate import EVALUATION_PHOTOS, photo_background_provider, shape_targets

    return simulate_participant(seed, params=dataclasses.replace(evaluation_params(), no_face_fraction=0.0),
                                background=photo_background_provider(EVALUATION_PHOTOS), targets=shape_targets(),
                                **kw)[0]


def _pose(arm_deg, *, forward=0.0, elbow=0.0, swing=0.0):
    return {"arm_from_body_deg": [arm_deg, arm_deg], "arm_forward_deg": [forward, forward],
            "elbow_bend_deg": [elbow, elbow], "forearm_swing_deg": [swing, swing],
            "leg_from_vertical_deg": [5.0, 5.0], "lean_forward_deg": 0.0, "lean_side_deg": 0.0}


def _shifted(capture, dx_color: int):
    """The capture moved sideways by ``dx_color`` color pixels (depth and mask by the matching depth pixels)."""
    cal = capture.calibration
    dx_depth = int(round(dx_color * cal.depth.fx / cal.color.fx))

    def move(img, dx, border):
        h, w = img.shape[:2]
        m = np.float32([[1, 0, dx], [0, 1, 0]])
        return cv2.warpAffine(img, m, (w, h), flags=cv2.INTER_NEAREST, borderMode=border, borderValue=0)

    color = move(capture.color, dx_color, cv2.BORDER_REFLECT)
    depth = move(capture.depth, dx_depth, cv2.BORDER_REFLECT)
    body = move(capture.body_index.astype(np.uint8), dx_depth, cv2.BORDER_CONSTANT).astype(bool)
    return color, depth, body, dx_depth


def _cases(ctx) -> dict:
    from humanmodel_addon.core.capture import Intrinsics, Joints
    from benchmarks.population import participants

    people = participants(ctx)
    base = people[0][0]
    out = {}
    out["arms_down"] = _simulate(REFUSAL_SEED, pose_targets=_pose(4.0))
    # upper arms down and a little forward, forearms turned forward, up and in: the hands meet before the chest
    out["hands_at_chest"] = _simulate(REFUSAL_SEED + 1, pose_targets=_pose(10.0, forward=15.0, elbow=100.0,
                                                                           swing=-55.0))
    out["cut_by_border"] = _simulate(REFUSAL_SEED + 2, camera={"lateral_m": 0.75, "distance_m": 2.3},
                                     fit_in_frame=False)
    # a second person (another participant of the population) beside the first, in front of the same room
    other, other_truth = people[1]
    color_a, depth_a, body_a, dx_a = _shifted(base, -110)
    color_b, depth_b, body_b, _ = _shifted(other, 170)
    alpha_b = _shifted_alpha(other_truth.alpha, 170)[..., None]
    body_b &= ~body_a
    j = base.joints
    dx_m = dx_a / base.calibration.depth.fx * j.positions[:, 2]
    out["two_people"] = dataclasses.replace(
        base, color=np.round(alpha_b * color_b + (1 - alpha_b) * color_a).astype(np.uint8),
        depth=np.where(body_b, depth_b, depth_a).astype(np.uint16), body_index=body_a | body_b,
        joints=Joints(positions=j.positions + np.stack([dx_m, 0 * dx_m, 0 * dx_m], 1), states=j.states))
    # the calibration of the 1280 x 1024 color mode reported for a 640 x 480 image
    c = base.calibration.color
    wrong = dataclasses.replace(base.calibration, color=Intrinsics(2 * c.fx, 2 * c.fy, 2 * c.cx, 2 * c.cy,
                                                                   c.width, c.height))
    out["wrong_calibration"] = dataclasses.replace(base, calibration=wrong)
    return out


def _shifted_alpha(alpha, dx):
    h, w = alpha.shape
    return cv2.warpAffine(alpha.astype(np.float32), np.float32([[1, 0, dx], [0, 1, 0]]), (w, h),
                          flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def run(ctx) -> Section:
    from humanmodel_addon.core import pipeline
    from humanmodel_addon.core.evaluation import refusal_clarity
    from benchmarks.runs import prepared

    prep = prepared(ctx)
    rows, table = {}, []
    for name, capture in _cases(ctx).items():
        error = None
        try:
            pipeline.run(capture, prep, texture=False)
        except Exception as err:  # noqa: BLE001 - an internal error is what this section counts
            error = err
        clear, why = refusal_clarity(error)
        message = "" if error is None else f"{type(error).__name__}: {error}"
        rows[name] = {"refused": error is not None, "refused_clearly": clear, "message": message, "why_not": why}
        table.append([name, "yes" if error is not None else "no", "yes" if clear else "no",
                      message.replace("|", "/").replace("\n", " ")[:300] or "(a model was made)", why])
        print(f"[refusals] {name}: {'clear' if clear else 'NOT clear'} {message[:160]}", flush=True)
    summary = {"cases": len(rows), "refused": sum(r["refused"] for r in rows.values()),
               "refused_clearly": sum(r["refused_clearly"] for r in rows.values())}
    md = ("Captures that must be refused (`scripts/benchmarks/refusals.py`), each through `pipeline.run`. "
          "*Clear*: a HumanModelError about the capture, naming no internal identifier and carrying no code "
          "(`core.evaluation.refusal_clarity`).\n\n"
          + md_table(["case", "refused", "clearly", "message", "why not clear"], table)
          + f"\nRefused clearly: {summary['refused_clearly']} / {summary['cases']} (refused at all: "
            f"{summary['refused']}). Goal: {summary['cases']} / {summary['cases']} — "
            f"{'met' if summary['refused_clearly'] == summary['cases'] else 'NOT met'}.\n")
    return Section("refusals", {**summary, "per_case": rows}, md)
