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


import numpy as np

from benchmarks.common import Section, md_table
from benchmarks.population import participants

GOAL_M = 0.03
#: Readings: the rest-pose rig of the default pipeline, and with the limb guide.
READINGS = (("rest", "ours"), ("rest, limb guide", "ours_guide"))


def run(ctx) -> Section:
    from humanmodel_addon.blender import metrics
    from humanmodel_addon.core.skeleton import JOINT_NAMES

    people = participants(ctx)
    from benchmarks.runs import prepared as shared_prepared

    prepared = shared_prepared(ctx)
    template = prepared.template
    rows, per_joint = [], {label: [] for label, _ in READINGS}
    failures = []
    from benchmarks.runs import results

    runs = {label: results(ctx, mode) for label, mode in READINGS}
    for i, (capture, truth) in enumerate(people):
        true_j = metrics.truth_joints_camera(truth, capture)
        row = [i]
        for label, _ in READINGS:
            result = runs[label][i]
            if isinstance(result, Exception):
                failures.append(f"participant {i} ({label}): {result}")
                row += [np.nan] * 4
                continue
            d = metrics.rig_joints_camera(template, result) - true_j
            err = np.linalg.norm(d, axis=1)
            per_joint[label].append(err)
            row += [float(err.mean()), float(np.linalg.norm(d[:, :2], axis=1).mean()), float(np.abs(d[:, 2]).mean()),
                    float(np.mean(err <= GOAL_M))]
        rows.append(row)
    out = {"goal_m": GOAL_M, "participants": len(rows), "failures": failures}
    md = ["Refit rig joints vs the simulator's true joints (color camera frame), "
          f"{len(rows)} participants; goal: bone heads within {GOAL_M * 100:.0f} cm.\n\n"]
    if rows:
        arr = np.array(rows, dtype=float)
        for k, (label, _) in enumerate(READINGS):
            base = 1 + 4 * k
            out[f"{label}_mean_m"] = float(np.nanmean(arr[:, base]))
            out[f"{label}_xy_mean_m"] = float(np.nanmean(arr[:, base + 1]))
            out[f"{label}_z_mean_m"] = float(np.nanmean(arr[:, base + 2]))
            out[f"{label}_within_goal_fraction"] = float(np.nanmean(arr[:, base + 3]))
            pj = np.array(per_joint[label])
            out[f"{label}_per_joint_mean_m"] = {n: float(v) for n, v in zip(JOINT_NAMES, pj.mean(axis=0))}
        md.append(md_table(["participant"] + [f"{label} {c}" for label, _ in READINGS
                                              for c in ("mean (m)", "xy (m)", "z (m)", "≤3cm")],
                           [[int(r[0]), *r[1:]] for r in rows]))
        md.append("\n" + md_table(["reading", "mean (m)", "goal (m)", "meets goal"],
                                  [[label, out[f"{label}_mean_m"], GOAL_M,
                                    "yes" if out[f"{label}_mean_m"] <= GOAL_M else "no"]
                                   for label, _ in READINGS]))
        md.append("\n" + md_table(["joint"] + [f"{label} mean (m)" for label, _ in READINGS],
                                  [[n] + [out[f"{label}_per_joint_mean_m"][n] for label, _ in READINGS]
                                   for n in JOINT_NAMES]))
        worst = {label: max(out[f"{label}_per_joint_mean_m"].values()) for label, _ in READINGS}
        out["worst_joint_mean_m"] = worst
        md.append("\nWorst joint (mean over participants): " + ", ".join(
            f"{label} {100 * v:.1f} cm" for label, v in worst.items()) + "\n")
    for f in failures:
        md.append(f"\n- failed: {f}")
    return Section(name="rig", rows=out, markdown="".join(md))
