"""Benchmark section: the silhouette stage (dissertation §3.3, §5.2.2, evaluated as §6.3.1).

Rows per participant: Diff (generated contour -> true contour, mean nearest
distance in pixels), alpha SAD and MSE over the trimap's unknown band against
the true alpha, for three methods on the same trimaps:

- ``ours``: global sampling matting with the depth cost + eq. 5.2 post-process;
- ``raw_mask``: the rough (shifted, cleaned) body mask's contour, no matting;
- ``pymatting_cf``: pymatting's closed-form matting + the same post-process.

And the time per capture of trimap + matting + post-process (ours) and of
pymatting's ``estimate_alpha_cf`` in the same run.

Participants: the benchmark population every section uses
(``benchmarks.population``, the evaluation generator and seeds).
"""
from __future__ import annotations

import dataclasses
import time

import cv2
import numpy as np

from benchmarks.common import Section, md_table

from humanmodel_addon.core import silhouette as sil
from humanmodel_addon.core.evaluation import contour_diff, contour_gap
from humanmodel_addon.core.trimap import UNKNOWN

#: Issue 19's goals on the evaluation population (issue 16's were 0.8 / 1.2 px).
GOAL_MEAN_DIFF = 0.35
GOAL_MAX_DIFF = 0.6
GOAL_MAX_GAP = 3.0
GOAL_ABS_SIGNED = 0.1
GOAL_SECONDS = 1.0


def participants(ctx):
    """The shared benchmark population as ([(name, capture, truth)], description of the source)."""
    from benchmarks.common import population_note
    from benchmarks.population import participants as shared

    return ([(f"participant #{i + 1}", cap, {"alpha": truth.alpha, "contour": truth.contour,
                                             "device": cap.device})
             for i, (cap, truth) in enumerate(shared(ctx))], population_note(ctx.population))


# --------------------------------------------------------------------------- metrics

def alpha_errors(alpha: np.ndarray, true_alpha: np.ndarray, trimap: np.ndarray) -> tuple[float, float]:
    """SAD (/1000) and MSE over the unknown band, alpha in 0..1 (technical notes §4.3)."""
    u = trimap == UNKNOWN
    e = alpha[u].astype(np.float64) - true_alpha[u]
    return float(np.abs(e).sum() / 1000.0), float((e * e).mean())


def _raw_contour(mask: np.ndarray) -> np.ndarray:
    cs, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return max(cs, key=cv2.contourArea).reshape(-1, 2).astype(np.float64)


def run(ctx) -> Section:
    import pymatting

    people, source = participants(ctx)
    params = sil.SilhouetteParams()
    # pymatting's numba kernels compile on first call: warm up outside the timings
    warm = np.zeros((32, 32, 3)); tri = np.zeros((32, 32)); tri[8:24, 8:24] = 0.5; tri[12:20, 12:20] = 1
    pymatting.estimate_alpha_cf(warm, tri)

    table = []
    rows = {"participants": [], "source": source, "params": dataclasses.asdict(params)}
    for name, capture, truth in people:
        s = sil.extract_silhouette(capture, params=params, seed=0)
        ours_s = s.timings["trimap"] + s.timings["matting"] + s.timings["postprocess"]
        image01 = capture.color.astype(np.float64) / 255.0
        trimap01 = s.trimap.astype(np.float64) / 255.0
        t0 = time.perf_counter()
        a_cf = pymatting.estimate_alpha_cf(image01, trimap01)
        cf_s = time.perf_counter() - t0
        a_cf = np.clip(a_cf, 0, 1).astype(np.float32)
        _, _, cf_contour, _ = sil.contour_from_alpha(a_cf, params=params, head_xy=s.head_xy)
        raw_alpha = s.rough_mask.astype(np.float32)
        alt = sil.SilhouetteParams(subpixel=not params.subpixel)
        _, _, alt_contour, _ = sil.contour_from_alpha(s.alpha, params=alt, head_xy=s.head_xy)
        from skimage.measure import find_contours  # benchmark-only: an independent 0.5 iso-line of the true alpha

        iso = max(find_contours(truth["alpha"], 0.5), key=len)[:, ::-1]
        gap = contour_gap(s.contour, truth["contour"])
        rec = {
            "name": name,
            "truth_check": contour_diff(iso, truth["contour"]),
            "ours_diff": contour_diff(s.contour, truth["contour"]),
            "ours_max_gap": gap["max_gap"], "ours_signed": gap["mean_signed"],
            "raw_max_gap": contour_gap(_raw_contour(s.rough_mask), truth["contour"])["max_gap"],
            "ours_alt_diff": contour_diff(alt_contour, truth["contour"]),
            "raw_diff": contour_diff(_raw_contour(s.rough_mask), truth["contour"]),
            "cf_diff": contour_diff(cf_contour, truth["contour"]),
            "ours_sad_mse": alpha_errors(s.alpha, truth["alpha"], s.trimap),
            "raw_sad_mse": alpha_errors(raw_alpha, truth["alpha"], s.trimap),
            "cf_sad_mse": alpha_errors(a_cf, truth["alpha"], s.trimap),
            "ours_seconds": ours_s, "cf_seconds": cf_s,
            "ours_stage_seconds": s.timings,
            "shift_left_right": [s.shift_left, s.shift_right],
            "unknown_pixels": int((s.trimap == UNKNOWN).sum()),
        }
        rows["participants"].append(rec)
        table.append([name, rec["ours_diff"], rec["ours_max_gap"], rec["ours_signed"], rec["ours_alt_diff"],
                      rec["raw_diff"], rec["cf_diff"],
                      rec["ours_sad_mse"][0], rec["raw_sad_mse"][0], rec["cf_sad_mse"][0],
                      rec["ours_sad_mse"][1], rec["raw_sad_mse"][1], rec["cf_sad_mse"][1],
                      rec["ours_seconds"], rec["cf_seconds"], rec["truth_check"]])
        print(f"[silhouette] {name}: diff ours {rec['ours_diff']:.3f} raw {rec['raw_diff']:.3f} "
              f"cf {rec['cf_diff']:.3f}; {ours_s:.3f} s vs cf {cf_s:.3f} s", flush=True)

    P = rows["participants"]
    mean = lambda key, i=None: float(np.mean([p[key] if i is None else p[key][i] for p in P]))  # noqa: E731
    summary = {
        "ours_mean_diff": mean("ours_diff"), "ours_max_diff": float(max(p["ours_diff"] for p in P)),
        "ours_max_gap_px": float(max(p["ours_max_gap"] for p in P)), "ours_mean_max_gap_px": mean("ours_max_gap"),
        "ours_mean_signed_px": mean("ours_signed"),
        "ours_worst_abs_signed_px": float(max(abs(p["ours_signed"]) for p in P)),
        "participants_gap_within_goal": int(sum(p["ours_max_gap"] <= GOAL_MAX_GAP for p in P)),
        "raw_max_gap_px": float(max(p["raw_max_gap"] for p in P)),
        "ours_alt_mean_diff": mean("ours_alt_diff"),
        "raw_mean_diff": mean("raw_diff"), "cf_mean_diff": mean("cf_diff"),
        "ours_mean_sad": mean("ours_sad_mse", 0), "raw_mean_sad": mean("raw_sad_mse", 0),
        "cf_mean_sad": mean("cf_sad_mse", 0),
        "ours_mean_mse": mean("ours_sad_mse", 1), "raw_mean_mse": mean("raw_sad_mse", 1),
        "cf_mean_mse": mean("cf_sad_mse", 1),
        "ours_mean_seconds": mean("ours_seconds"), "ours_max_seconds": float(max(p["ours_seconds"] for p in P)),
        "cf_mean_seconds": mean("cf_seconds"),
    }
    rows.update(summary)
    table.append(["**mean**", summary["ours_mean_diff"], summary["ours_mean_max_gap_px"],
                  summary["ours_mean_signed_px"],
                  summary["ours_alt_mean_diff"], summary["raw_mean_diff"],
                  summary["cf_mean_diff"],
                  summary["ours_mean_sad"], summary["raw_mean_sad"], summary["cf_mean_sad"],
                  summary["ours_mean_mse"], summary["raw_mean_mse"], summary["cf_mean_mse"],
                  summary["ours_mean_seconds"], summary["cf_mean_seconds"], mean("truth_check")])
    goals = [
        ["mean Diff (ours), px", summary["ours_mean_diff"], f"<= {GOAL_MEAN_DIFF}",
         "met" if summary["ours_mean_diff"] <= GOAL_MEAN_DIFF else "NOT met"],
        ["max Diff (ours), px", summary["ours_max_diff"], f"<= {GOAL_MAX_DIFF}",
         "met" if summary["ours_max_diff"] <= GOAL_MAX_DIFF else "NOT met"],
        ["largest contour gap (ours, every participant), px", summary["ours_max_gap_px"], f"<= {GOAL_MAX_GAP}",
         ("met" if summary["ours_max_gap_px"] <= GOAL_MAX_GAP else
          f"NOT met ({summary['participants_gap_within_goal']} of {len(P)} participants within)")],
        ["worst per-participant |signed bias| (ours), px", summary["ours_worst_abs_signed_px"],
         f"<= {GOAL_ABS_SIGNED}", "met" if summary["ours_worst_abs_signed_px"] <= GOAL_ABS_SIGNED else "NOT met"],
        ["time per capture (ours, trimap+matting+post), s", summary["ours_max_seconds"], f"<= {GOAL_SECONDS} (max)",
         "met" if summary["ours_max_seconds"] <= GOAL_SECONDS else "NOT met"],
        ["ours faster than pymatting cf (mean s)", summary["ours_mean_seconds"],
         f"< {summary['cf_mean_seconds']:.3f}",
         "met" if summary["ours_mean_seconds"] < summary["cf_mean_seconds"] else "NOT met"],
    ]
    for g in goals:
        print(f"[silhouette] {g[0]}: {g[1]:.4g} (goal {g[2]}) {g[3]}", flush=True)
    md = (f"Data: {source}; {len(P)} participants, {capture.color.shape[1]}x{capture.color.shape[0]}. "
          "Dissertation (real Kinect data): mean Diff 1.15 px.\n\n"
          + md_table(["participant", "Diff ours", "largest gap ours", "signed bias ours",
                      f"Diff ours, subpixel={alt.subpixel}", "Diff raw mask", "Diff pymatting cf",
                      "SAD ours", "SAD raw", "SAD cf", "MSE ours", "MSE raw", "MSE cf", "s ours", "s cf",
                      "truth check"], table)
          + "\nDiff in pixels (§6.3.1); SAD (/1000) and MSE over the trimap's unknown band, alpha 0..1; "
            "*Largest gap*: the farthest true-contour point from our contour (truth → contour, one-sided "
            "Hausdorff: a lost hand shows here); *signed bias*: mean distance of our contour to the true one, "
            "negative inside the truth (`core.evaluation.contour_gap`). "
            f"Largest gap over the participants: ours {summary['ours_max_gap_px']:.2f} px, raw mask "
            f"{summary['raw_max_gap_px']:.2f} px. "
            "Time: ours = trimap + matting + post-process, cf = `pymatting.estimate_alpha_cf` alone "
            "(after a JIT warm-up). *Truth check*: Diff from an independent 0.5 iso-line of the true alpha "
            "(scikit-image marching squares) to the true contour; it should be ~0, a larger value means the "
            "ground-truth contour misses part of the silhouette.\n\n"
          + md_table(["goal", "measured", "target", "status"], goals))
    return Section(name="silhouette", rows=rows, markdown=md)
