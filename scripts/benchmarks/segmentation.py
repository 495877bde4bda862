"""Benchmark section: contour segmentation into eight paths (issue 6, dissertation §5.3).

On the 10 participants: the silhouette's contour segmented with the
capture's skeleton; armpits and crotch against the simulator's true corners
(in pixels and in resampling intervals); the path order; the segmentation's
time; the template's anchor sets.

Jittered outlines (issue 23): the simulator's true contour traced by the
evaluation hand of ``scripts/hand_strokes.py`` (6–12 Hz tremor + white noise)
at 1 and 2 px RMS, three draws per participant from the evaluation seeds;
the worst armpit/crotch error of the draws, in resampling intervals, per
participant (every participant, also those the pipeline refuses: the true
contour needs no pipeline), with the segmentation's defaults and with the
dissertation's corner rule (``corner_smoothing=0``).
"""
from __future__ import annotations

import time

import numpy as np

import hand_strokes
from benchmarks.common import Section, md_table
from benchmarks.population import participants
from benchmarks.runs import prepared, results

CORNERS = (("left_armpit", "armpit_left"), ("crotch", "crotch"), ("right_armpit", "armpit_right"))
#: Jitter RMS (px) of the traced outlines, and draws per participant.
JITTER_RMS_PX = (1.0, 2.0)
JITTER_DRAWS = 3


def _segmentation_modes() -> dict:
    """The segmentation measured on jittered outlines: its defaults, and the dissertation's corner rule (no
    smoothing at the contour's jitter)."""
    from humanmodel_addon.core.segmentation import SegmentationParams

    return {"defaults": SegmentationParams(), "dissertation": SegmentationParams(corner_smoothing=0.0)}


def _jittered_errors(capture, truth, participant: int, rms: float, params) -> float:
    """Worst corner error (resampling intervals) over the jittered draws; inf when segmentation fails."""
    from humanmodel_addon.core.errors import HumanModelError
    from humanmodel_addon.core.segmentation import segment_capture_contour

    worst = 0.0
    for draw in range(JITTER_DRAWS):
        seed = hand_strokes.EVALUATION_SEEDS[(participant * JITTER_DRAWS + draw) % len(hand_strokes.EVALUATION_SEEDS)]
        rng = np.random.default_rng([seed, int(rms * 10)])
        contour = hand_strokes.jitter_contour(truth.contour, rng, hand_strokes.EVALUATION_HAND, rms_px=rms)
        try:
            seg = segment_capture_contour(contour, capture, params=params)
        except HumanModelError:
            return float("inf")
        for ours, theirs in CORNERS:
            e = float(np.linalg.norm(seg.corner_xy(ours) - np.asarray(truth.corners[theirs]["xy"])))
            worst = max(worst, e / seg.interval)
    return worst


def _order_ok(seg, neck_x: float) -> bool:
    """Left armpit right of the crotch, right of the right armpit; the left arm's top path right of the neck."""
    la, cr, ra = (seg.corner_xy(n) for n in ("left_armpit", "crotch", "right_armpit"))
    arm_left = seg.path_points(0)[:, 0].mean()
    arm_right = seg.path_points(7)[:, 0].mean()
    return bool(la[0] > cr[0] > ra[0] and arm_left > neck_x > arm_right and cr[1] > la[1])


def run(ctx) -> Section:
    from humanmodel_addon.core.camera import depth_points_to_color
    from humanmodel_addon.core.errors import HumanModelError
    from humanmodel_addon.core.segmentation import PATH_NAMES, segment_capture_contour
    from humanmodel_addon.core.skeleton import JOINT_NAMES

    people = participants(ctx)
    ours = results(ctx, "ours")
    rows, table = [], []
    errors_px, errors_iv, times, errors_true = [], [], [], []
    errors_jittered: dict[str, list[float]] = {}
    for i, (capture, truth) in enumerate(people):
        for mode, params in _segmentation_modes().items():
            for rms in JITTER_RMS_PX:
                errors_jittered.setdefault(f"{mode}/true contour jittered {rms:g} px RMS", []).append(
                    _jittered_errors(capture, truth, i, rms, params))
    for i, ((capture, truth), res) in enumerate(zip(people, ours)):
        jit = {k: v[i] for k, v in errors_jittered.items()}
        if isinstance(res, Exception):
            rows.append({"participant": i + 1, "error": str(res), "corner_error_intervals_max_jittered": jit})
            table.append([i + 1, "FAILED: " + str(res)[:60], "", "", "", "", ""])
            continue
        t0 = time.perf_counter()
        try:
            seg = segment_capture_contour(res.contour, capture)
        except HumanModelError as err:  # a participant the segmentation cannot cut is a result, not a crash
            rows.append({"participant": i + 1, "error": str(err), "corner_error_intervals_max_jittered": jit})
            table.append([i + 1, "FAILED: " + str(err)[:60], "", "", "", "", ""])
            continue
        times.append(time.perf_counter() - t0)
        jxy, _ = depth_points_to_color(capture.joints.positions, capture.calibration)
        neck_x = jxy[JOINT_NAMES.index("ShoulderCenter"), 0]
        errs = {}
        for ours_name, truth_name in CORNERS:
            e = float(np.linalg.norm(seg.corner_xy(ours_name) - np.asarray(truth.corners[truth_name]["xy"])))
            errs[ours_name] = e
            errors_px.append(e)
            errors_iv.append(e / seg.interval)
        ok = len(seg.paths) == 8 and all(len(p) > 0 for p in seg.paths) and _order_ok(seg, neck_x)
        # the same segmentation on the simulator's true contour: the segmentation's own accuracy
        try:
            seg_t = segment_capture_contour(truth.contour, capture)
            errs_t = {n: float(np.linalg.norm(seg_t.corner_xy(n) - np.asarray(truth.corners[tn]["xy"])))
                      for n, tn in CORNERS}
            errors_true.extend(e / seg_t.interval for e in errs_t.values())
        except HumanModelError:
            errs_t = {n: float("nan") for n, _ in CORNERS}
        rows.append({"participant": i + 1, "paths": [len(p) for p in seg.paths], "order_ok": ok,
                     "interval_px": seg.interval, "corner_error_px": errs, "corner_error_px_true_contour": errs_t,
                     "corner_error_intervals_max_jittered": jit, "warnings": list(seg.warnings)})
        table.append([i + 1, "yes" if ok else "NO", f"{seg.interval:.2f}",
                      *(f"{errs[n]:.2f} ({errs_t[n]:.2f})" for n, _ in CORNERS),
                      " ".join(str(len(p)) for p in seg.paths)])
    anchors = prepared(ctx).anchors
    summary = {
        "segmented_in_order": int(sum(1 for r in rows if r.get("order_ok"))),
        "participants": len(people),
        "failed": int(sum(1 for r in rows if "error" in r)),
        "corner_error_px_mean": float(np.mean(errors_px)) if errors_px else None,
        "corner_error_px_max": float(np.max(errors_px)) if errors_px else None,
        "corner_error_intervals_max": float(np.max(errors_iv)) if errors_iv else None,
        "segmentation_seconds_median": float(np.median(times)) if times else None,
        "corner_error_intervals_max_true_contour": float(np.max(errors_true)) if errors_true else None,
        "template_anchor_counts": anchors.counts(),
        "corner_error_intervals_max_jittered": {k: float(np.max(v)) for k, v in errors_jittered.items()},
        "jittered_participants_within_2_intervals": {k: int(np.sum(np.asarray(v) <= 2))
                                                     for k, v in errors_jittered.items()},
    }
    goal_ok = summary["corner_error_intervals_max"] is not None and summary["corner_error_intervals_max"] <= 2
    md = (f"Contour of the full pipeline (silhouette stage) on {len(people)} simulated participants.\n\n"
          + md_table(["#", "8 paths in order", "interval px", "left armpit err px (true contour)",
                      "crotch err px (true contour)", "right armpit err px (true contour)", "points per path"], table)
          + f"\n- segmented into eight paths in the right order: {summary['segmented_in_order']} / {len(people)}"
          f" ({summary['failed']} failed)\n"
          f"- corner error: mean {summary['corner_error_px_mean']:.2f} px, worst {summary['corner_error_px_max']:.2f} px"
          f" = {summary['corner_error_intervals_max']:.2f} resampling intervals (goal <= 2: "
          f"{'met' if goal_ok else 'NOT met'})\n"
          f"- on the simulator's true contour (in brackets above): worst "
          f"{summary['corner_error_intervals_max_true_contour']:.2f} intervals — what the silhouette adds is the rest\n"
          f"- segmentation time (median): {1000 * summary['segmentation_seconds_median']:.1f} ms\n"
          + "".join(f"- {k} ({hand_strokes.EVALUATION_HAND.name}, {JITTER_DRAWS} draws each where "
                    f"jittered): worst corner error per participant "
                    + " ".join(f"{e:.2f}" for e in v) + f" intervals; within 2 on "
                    f"{int(np.sum(np.asarray(v) <= 2))} / {len(v)} (goal: all)\n"
                    for k, v in errors_jittered.items())
          + "\n"
          "Template anchor sets (shipped template):\n\n"
          + md_table(["set", "anchors"], [[n, c] for n, c in zip(PATH_NAMES, anchors.counts().values())]))
    print(f"[segmentation] in order {summary['segmented_in_order']}/{len(people)}; corner error mean "
          f"{summary['corner_error_px_mean']:.2f} px, worst {summary['corner_error_intervals_max']:.2f} intervals")
    return Section("segmentation", {"summary": summary, "participants": rows}, md)
