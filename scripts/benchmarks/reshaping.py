"""Benchmark section: the reshaped model against the truth (issue 8, dissertation §6.3.2, Table 6.2).

Modes (see benchmarks/runs.py): ours as shipped, Xiong's §5.2 as printed (end
parts by the skeleton, no limb guide), the Kraevoy baseline (no segmentation),
ours on the true contour, and ours with reposing. Rows per participant:
model-contour Diff (the model rendered in the capture camera, the 0.5 line of
its coverage against the true contour; head, hands and feet left out as in
§6.3), 3D distance from the model's vertices to the true posed mesh (mean and
95th percentile, mm, end parts left out), matches more than two resampling
intervals from the truth's corresponding contour point, and the time of
placement + segmentation + matching + targets + decoding.

Metrics that cannot flatter (issue 16, ``core.evaluation``): the template and
the true body share MakeHuman's topology, so each model vertex is compared
with the SAME vertex of the true body (``vertex_*``: mean and p95 over all
vertices, and for the body without end parts, the head, the hands and the
feet), and the nearest-point distances both ways (``chamfer_*``). The mode
``placed`` is the template only placed by the skeleton (the similarity of the
``ours`` run, no deformation): what the deformation has to improve on.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from benchmarks.common import Section, md_table
from humanmodel_addon.core.body_parts import END_PARTS
from humanmodel_addon.core.camera import project_points
from humanmodel_addon.core.simulator import as_reported_camera, rendering_calibration
from benchmarks.population import participants
from benchmarks.runs import prepared, results

MODES = (("ours", "ours (outline ends, limb guide, depth, prior)"), ("ours_depth", "ours, contour + depth"),
         ("ours_contour", "ours, contour only"), ("xiong", "Xiong's (§5.2 as printed)"),
         ("kraevoy", "Kraevoy's"), ("truth", "ours + RC"), ("ours_repose", "ours + reposing"))
#: The placed template (no reshaping), measured from the ``ours`` runs' placement.
PLACED = ("placed", "template, only placed")
#: Vertex subsets with their own same-vertex figures: (key prefix, template end parts or None = the rest).
VERTEX_PARTS = (("body", None), ("head", ("head",)), ("hands", ("hand_l", "hand_r")), ("feet", ("foot_l", "foot_r")))
#: The body (no end parts) split by each vertex's dominant bone: (key prefix, bones).
BODY_REGIONS = (("torso", ("Root", "pelvis", "spine_01", "spine_02", "spine_03", "neck_01", "clavicle_l", "clavicle_r")),
                ("arms", ("upperarm_l", "upperarm_r", "lowerarm_l", "lowerarm_r")),
                ("legs", ("thigh_l", "thigh_r", "calf_l", "calf_r")))
#: Every region with its own figures, in the order bench.md shows them.
REGIONS = ("all", "body", "torso", "arms", "legs", "head", "hands", "feet")
#: Table 6.2 (real data): Xiong's, Kraevoy's, Xiong's + RC.
DISSERTATION_DIFF = {"xiong": 1.3515, "kraevoy": 1.6955, "truth": 1.0298}


def _wrong_matches(res, capture, truth, template) -> tuple[int, int]:
    """Matches farther than 2 intervals from the truth's corresponding contour point.

    The corresponding point of an anchor is where the same vertex of the true
    posed mesh meets the true contour. Only anchors whose true vertex lies on
    the true silhouette (its projection within 1.5 px of the true contour) have
    one; the others (a vertex that is no longer on the rim of a body of
    another shape) are not counted. Returns (wrong, evaluable).
    """
    rs = res.reshape
    interval = rs.segmentation.interval if rs.segmentation is not None else 3.0
    true_xy = project_points(truth.vertices_camera, rendering_calibration(truth).color.matrix())
    tree = cKDTree(truth.contour)
    wrong = evaluable = 0
    for vids, target, matched in zip(rs.anchor_sets, rs.target_xy, rs.matched):
        gap, j = tree.query(true_xy[vids])
        on_rim = matched & (gap <= 1.5)
        d = np.linalg.norm(target - truth.contour[j], axis=1)
        wrong += int(np.sum(on_rim & (d > 2 * interval)))
        evaluable += int(on_rim.sum())
    return wrong, evaluable


def run(ctx) -> Section:
    from humanmodel_addon.core.evaluation import (chamfer, end_part_filter, model_contour_diff, model_coverage,
                                                      vertex_errors)
    from humanmodel_addon.core.mesh import vertex_normals
    from humanmodel_addon.core.raster import quads_to_triangles
    from humanmodel_addon.core.reshaping import model_camera_vertices

    prep = prepared(ctx)
    template = prep.template
    tris = quads_to_triangles(template.face_vertex_counts, template.face_vertices)
    end = np.concatenate([template.part_vertices(p) for p in END_PARTS])
    body = np.setdiff1d(np.arange(template.n_vertices), end)
    parts = {name: (body if bones is None else np.concatenate([template.part_vertices(b) for b in bones]))
             for name, bones in VERTEX_PARTS}
    dominant = np.asarray(template.bone_names)[np.argmax(template.weight_matrix(), axis=1)]
    for name, bones in BODY_REGIONS:
        parts[name] = body[np.isin(dominant[body], bones)]
    people = participants(ctx)
    all_modes = MODES + (PLACED,)
    rows = {m: [] for m, _ in all_modes}
    placed_template = []

    def honest(cam, true_cam) -> dict:
        """Same-vertex and chamfer figures, mm; per region also the error along the true surface's normal
        (``<region>_normal_mm``, mean |e . n|) and across it (``<region>_tangential_mm``: sliding)."""
        ve = vertex_errors(cam, true_cam, parts=parts)
        ch = chamfer(cam, true_cam)
        out = {"vertex_mean_mm": 1000 * ve["all"]["mean"], "vertex_p95_mm": 1000 * ve["all"]["p95"]}
        for name in REGIONS[1:]:
            out[f"{name}_vertex_mean_mm"] = 1000 * ve[name]["mean"]
            out[f"{name}_vertex_p95_mm"] = 1000 * ve[name]["p95"]
        e, normals = cam - true_cam, vertex_normals(true_cam, tris)
        along = np.sum(e * normals, axis=1)
        tangential = np.linalg.norm(e - along[:, None] * normals, axis=1)
        for name in REGIONS:
            idx = slice(None) if name == "all" else parts[name]
            out[f"{name}_normal_mm"] = 1000 * float(np.abs(along[idx]).mean())
            out[f"{name}_tangential_mm"] = 1000 * float(tangential[idx].mean())
        out["chamfer_model_to_truth_mm"] = 1000 * ch["a_to_b"]["mean"]
        out["chamfer_truth_to_model_mm"] = 1000 * ch["b_to_a"]["mean"]
        return out

    for mode, _ in MODES:
        for i, ((capture, truth), res) in enumerate(zip(people, results(ctx, mode))):
            if isinstance(res, Exception):
                rows[mode].append({"participant": i + 1, "error": str(res)})
                if mode == "ours":
                    rows[PLACED[0]].append({"participant": i + 1, "error": str(res)})
                continue
            cam = model_camera_vertices(res.reshape, template, capture, repose=(mode == "ours_repose"))
            exclude = end_part_filter(capture, truth.joints)
            cov = model_coverage(cam, tris, capture.calibration.color)
            diff = model_contour_diff(cov, truth.contour, exclude=exclude)["diff"]
            true_cam = as_reported_camera(truth.vertices_camera, truth, capture)
            d, _ = cKDTree(true_cam).query(cam[body])
            t = res.reshape.timings
            wrong, evaluable = _wrong_matches(res, capture, truth, template)
            rows[mode].append({
                "participant": i + 1, "diff_px": diff, "mean_3d_mm": 1000 * float(d.mean()),
                "p95_3d_mm": 1000 * float(np.percentile(d, 95)),
                "wrong_matches": wrong, "evaluable_matches": evaluable,
                "matches": int(sum(int(m.sum()) for m in res.reshape.matched)),
                "seconds": float(sum(t.values())),
                "g": float(res.reshape.decode.g), **honest(cam, true_cam)})
            if mode == "ours":
                cam0 = res.reshape.placement.apply(template.vertices)
                d0, _ = cKDTree(true_cam).query(cam0[body])
                placed_template.append(1000 * float(d0.mean()))
                cov0 = model_coverage(cam0, tris, capture.calibration.color)
                rows[PLACED[0]].append({
                    "participant": i + 1, "diff_px": model_contour_diff(cov0, truth.contour, exclude=exclude)["diff"],
                    "mean_3d_mm": placed_template[-1], "p95_3d_mm": 1000 * float(np.percentile(d0, 95)),
                    **honest(cam0, true_cam)})

    def mean(mode, key):
        vals = [r[key] for r in rows[mode] if key in r]
        return float(np.mean(vals)) if vals else float("nan")

    keys = ("diff_px", "mean_3d_mm", "p95_3d_mm", "wrong_matches", "seconds", "vertex_mean_mm", "vertex_p95_mm",
            *[f"{n}_vertex_{s}_mm" for n in REGIONS[1:] for s in ("mean", "p95")],
            *[f"{n}_{s}_mm" for n in REGIONS for s in ("tangential", "normal")],
            "chamfer_model_to_truth_mm", "chamfer_truth_to_model_mm")
    summary = {m: {k: mean(m, k) for k in keys if any(k in r for r in rows[m]) or m != PLACED[0]}
               for m, _ in all_modes}
    failures = {m: [r["participant"] for r in rows[m] if "error" in r] for m, _ in all_modes}
    ours_d = [r.get("diff_px", np.inf) for r in rows["ours"]]
    xiong_d = [r.get("diff_px", np.inf) for r in rows["xiong"]]
    kr_d = [r.get("diff_px", np.inf) for r in rows["kraevoy"]]
    better_every = all(a < b for a, b in zip(ours_d, kr_d))
    xiong_better_every = all(a < b for a, b in zip(xiong_d, kr_d))
    goals = [
        ("ours mean Diff <= 1.0 px", summary["ours"]["diff_px"] <= 1.0, summary["ours"]["diff_px"]),
        ("ours + true contour mean Diff <= 0.7 px", summary["truth"]["diff_px"] <= 0.7, summary["truth"]["diff_px"]),
        ("ours better than Kraevoy for every participant", better_every,
         sum(a < b for a, b in zip(ours_d, kr_d))),
        ("Xiong's as printed better than Kraevoy for every participant", xiong_better_every,
         sum(a < b for a, b in zip(xiong_d, kr_d))),
        ("placement + segmentation + matching + decoding <= 1.5 s (mean)", summary["ours"]["seconds"] <= 1.5,
         summary["ours"]["seconds"]),
    ]
    header = ["#"] + [label for _, label in MODES]
    diff_table = [[i + 1] + [f"{rows[m][i]['diff_px']:.3f}" if "diff_px" in rows[m][i] else "failed"
                             for m, _ in MODES] for i in range(len(people))]
    diff_table.append(["mean"] + [f"{summary[m]['diff_px']:.3f}" for m, _ in MODES])
    diff_table.append(["dissertation (real data)"] + [f"{DISSERTATION_DIFF[m]:.3f}" if m in DISSERTATION_DIFF
                                                      else "" for m, _ in MODES])
    mm_table = [[i + 1] + [f"{rows[m][i]['mean_3d_mm']:.1f} / {rows[m][i]['p95_3d_mm']:.1f}"
                           if "mean_3d_mm" in rows[m][i] else "failed" for m, _ in MODES]
                for i in range(len(people))]
    mm_table.append(["mean"] + [f"{summary[m]['mean_3d_mm']:.1f} / {summary[m]['p95_3d_mm']:.1f}"
                                for m, _ in MODES])
    wm_table = [[i + 1] + [f"{rows[m][i]['wrong_matches']} / {rows[m][i]['evaluable_matches']}"
                           if "matches" in rows[m][i] else "failed" for m, _ in MODES]
                for i in range(len(people))]
    side = [PLACED, MODES[1], MODES[0]] + [m for m in MODES[2:]]
    honest_rows = [[label] + [f"{summary[m][f'{n}vertex_mean_mm']:.1f} / {summary[m][f'{n}vertex_p95_mm']:.1f}"
                              for n in ("", "body_", "head_", "hands_", "feet_")]
                   + [f"{summary[m]['chamfer_model_to_truth_mm']:.1f} / {summary[m]['chamfer_truth_to_model_mm']:.1f}",
                      f"{summary[m]['diff_px']:.3f}"] for m, label in side]
    region_rows = [[label] + [f"{summary[m][f'{n}_vertex_mean_mm' if n != 'all' else 'vertex_mean_mm']:.1f} "
                              f"({summary[m][f'{n}_tangential_mm']:.1f} / {summary[m][f'{n}_normal_mm']:.1f})"
                              for n in REGIONS] for m, label in side]
    per_vertex = [[i + 1] + [f"{rows[m][i]['vertex_mean_mm']:.1f} / {rows[m][i]['vertex_p95_mm']:.1f}"
                             if "vertex_mean_mm" in rows[m][i] else "failed" for m, _ in side]
                  for i in range(len(people))]
    honest_md = ("Same-vertex 3D error against the true body (vertex i of the model against vertex i of the truth; "
                 "the template and the truth share MakeHuman's topology), mean / p95, mm, and the nearest-point "
                 "distances both ways (chamfer), mean, mm; means over the participants:\n\n"
                 + md_table(["mode", "all vertices", "body (no end parts)", "head", "hands", "feet",
                             "chamfer model→truth / truth→model", "Diff px"], honest_rows)
                 + "\nPer region (the body without end parts split by each vertex's dominant bone): same-vertex "
                   "error, mean mm (its part across the true surface, i.e. sliding along it / along the true "
                   "surface's normal, mean mm):\n\n"
                 + md_table(["mode", *REGIONS], region_rows)
                 + "\nSame-vertex error per participant, all vertices, mean / p95, mm:\n\n"
                 + md_table(["#"] + [label for _, label in side], per_vertex) + "\n")
    md = ("Model-contour Diff, px (§6.3.2; head, hands, feet excluded):\n\n" + md_table(header, diff_table)
          + "\n3D distance from model vertices to the true posed mesh, mean / 95th percentile, mm "
            "(end parts excluded):\n\n" + md_table(header, mm_table)
          + f"\nThe placed template alone (no reshaping): mean {summary[PLACED[0]]['mean_3d_mm']:.1f} mm.\n\n"
          + honest_md
          + "Matches more than 2 resampling intervals from the truth's corresponding contour point "
            "(wrong / evaluable: matched anchors whose vertex is on the true silhouette too):\n\n" + md_table(header, wm_table)
          + "\nTime for placement + segmentation + matching + targets + decoding, s (mean): "
          + ", ".join(f"{label} {summary[m]['seconds']:.3f}" for m, label in MODES) + "\n\n"
          + "Goals:\n\n" + "".join(f"- {name}: {value:.3f} — {'met' if ok else 'NOT met'}\n"
                                   for name, ok, value in goals)
          + (f"\nFailures: {failures}\n" if any(failures.values()) else ""))
    for name, ok, value in goals:
        print(f"[reshaping] {name}: {value:.3f} {'met' if ok else 'NOT met'}")
    return Section("reshaping", {"summary": summary, "participants": rows, "failures": failures,
                                 "placed_template_mean_3d_mm": float(np.mean(placed_template))
                                 if placed_template else float("nan"),
                                 "goals": {n: bool(ok) for n, ok, _ in goals}}, md)
