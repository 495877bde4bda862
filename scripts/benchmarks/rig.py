"""Rig fit: joints of the refit rig against the simulator's true joints, on the benchmark population.

For each participant the pipeline runs (texture stage off: it does not move
the rig), the rig is recomputed from the template's bone rules over the new
vertices (``PipelineResult.bone_heads/tails``), its 20 Kinect joints
(``Template.joint_positions``) are placed into the color camera by the
reshaping's similarity (``result.reshape.placement``) and compared with the
true joints (depth camera frame, brought to the color frame with the capture's
calibration). Two readings:

* ``rest``: the refit rig in its rest pose (the initial pose), placed;
(Without the ``repose`` option the reshaping already fits the participant's
limb angles into the rest shape, so turning the refit rig to the skeleton
again would count those angles twice; only the rest reading is measured.)

The error is also split into the image plane (x, y) and depth (z) to show
where it comes from. Goal: 3 cm (issue 10).
"""
from __future__ import annotations

import time

import numpy as np

from benchmarks.common import Section, md_table
from benchmarks.population import participants

GOAL_M = 0.03


def run(ctx) -> Section:
    from humanmodel_addon.blender import metrics
    from humanmodel_addon.core.pipeline import prepare_template, run as run_pipeline
    from humanmodel_addon.core.skeleton import JOINT_NAMES

    people = participants(ctx)
    prepared = prepare_template(cache_dir=ctx.repo_root / ".cache" / "encodings")
    template = prepared.template
    rows, per_joint = [], {"rest": []}
    t_total = 0.0
    failures = []
    for i, (capture, truth) in enumerate(people):
        t0 = time.perf_counter()
        try:
            result = run_pipeline(capture, prepared, texture=False)
        except Exception as err:  # one participant failing is a finding, not a crash
            failures.append(f"participant {i}: {type(err).__name__}: {err}")
            continue
        t_total += time.perf_counter() - t0
        true_j = metrics.truth_joints_camera(truth, capture)
        row = [i]
        for label, posed in (("rest", False),):
            d = metrics.rig_joints_camera(template, result, capture, posed=posed) - true_j
            err = np.linalg.norm(d, axis=1)
            per_joint[label].append(err)
            row += [float(err.mean()), float(np.linalg.norm(d[:, :2], axis=1).mean()), float(np.abs(d[:, 2]).mean()),
                    float(np.mean(err <= GOAL_M))]
        rows.append(row)

    out = {"goal_m": GOAL_M, "participants": len(rows), "failures": failures,
           "pipeline_seconds_mean": t_total / max(len(rows), 1)}
    md = ["Refit rig joints vs the simulator's true joints (color camera frame), "
          f"{len(rows)} participants; goal: bone heads within {GOAL_M * 100:.0f} cm.\n\n"]
    if rows:
        arr = np.array(rows, dtype=float)
        for k, label in enumerate(("rest",)):
            base = 1 + 4 * k
            out[f"{label}_mean_m"] = float(arr[:, base].mean())
            out[f"{label}_xy_mean_m"] = float(arr[:, base + 1].mean())
            out[f"{label}_z_mean_m"] = float(arr[:, base + 2].mean())
            out[f"{label}_within_goal_fraction"] = float(arr[:, base + 3].mean())
            pj = np.array(per_joint[label])
            out[f"{label}_per_joint_mean_m"] = {n: float(v) for n, v in zip(JOINT_NAMES, pj.mean(axis=0))}
        md.append(md_table(["participant", "rest mean (m)", "rest xy (m)", "rest z (m)", "rest ≤3cm"],
                           [[int(r[0]), *r[1:]] for r in rows]))
        md.append("\n" + md_table(["reading", "mean (m)", "goal (m)", "meets goal"],
                                  [[label, out[f"{label}_mean_m"], GOAL_M,
                                    "yes" if out[f"{label}_mean_m"] <= GOAL_M else "no"]
                                   for label in ("rest",)]))
        md.append("\n" + md_table(["joint", "rest mean (m)"],
                                  [[n, out["rest_per_joint_mean_m"][n]] for n in JOINT_NAMES]))
    for f in failures:
        md.append(f"\n- failed: {f}")
    return Section(name="rig", rows=out, markdown="".join(md))
