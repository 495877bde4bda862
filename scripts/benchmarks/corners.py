"""Benchmark section: corner-finding accuracy of ShortStraw and IStraw variants, like §4.4 (Tables 4.2, 4.3).

Strokes come from ``scripts/stroke_data.py`` with fixed seeds: a polyline set,
a curve set and a small "stress" set of shapes outside the method's reach
(reported apart, not part of the goal). Two more sets drawn with other seeds
("held-out") check that choices made while looking at the first two carry
over (like the dissertation's dataset two, Table 4.4, though with the same
shapes). Matching tolerance: path distance ≤ 0.05 × bounding-box diagonal
(``evaluation_corners.DEFAULT_TOLERANCE``).
"""
from __future__ import annotations

import collections
import time

import numpy as np

import stroke_data
from benchmarks.common import Section, md_table
from humanmodel_addon.core import corners as C
from humanmodel_addon.core.evaluation_corners import DEFAULT_TOLERANCE, corner_accuracy, match_corners

#: (label, generator kind, seed, count); the goal is checked on the first two.
SETS = [
    ("polyline", "polyline", 2014, 330),
    ("curve", "curve", 2015, 300),
    ("stress", "stress", 2016, 60),
    ("polyline-heldout", "polyline", 2017, 330),
    ("curve-heldout", "curve", 2018, 300),
]
VARIANTS = [C.Variant.SHORTSTRAW, C.Variant.ISTRAW_NO_CURVES, C.Variant.SHORTSTRAW_CURVES, C.Variant.ISTRAW]
#: Dissertation figures, all-or-nothing accuracy (Tables 4.2 and 4.3), for orientation.
PAPER_AON = {
    "polyline": {"shortstraw": 0.837, "istraw-c": 0.979, "shortstraw+c": 0.848, "istraw": 0.997},
    "curve": {"shortstraw": 0.0, "istraw-c": 0.0, "shortstraw+c": 0.827, "istraw": 0.985},
}
GOAL_ISTRAW_AON = 0.97


def _evaluate(strokes, variant, **kw):
    matches, times = [], []
    per_shape = collections.defaultdict(lambda: [0, 0])
    for s in strokes:
        t0 = time.perf_counter()
        found = C.find_corners(s.points, s.times, variant=variant, **kw)
        times.append(time.perf_counter() - t0)
        m = match_corners(s.points, found, s.corners, tolerance=DEFAULT_TOLERANCE)
        matches.append(m)
        per_shape[s.shape][0] += int(m.correct)
        per_shape[s.shape][1] += 1
    return corner_accuracy(matches), float(np.median(times)), per_shape


def run(ctx) -> Section:
    rows: dict = {"tolerance_fraction_of_diagonal": DEFAULT_TOLERANCE}
    md = [f"Synthetic pen strokes (scripts/stroke_data.py); a found corner matches a true one within "
          f"{DEFAULT_TOLERANCE} × bounding-box diagonal of path, one-to-one; start and end count as corners.\n"]
    per_shape_tables = {}
    for kind, generator_kind, seed, count in SETS:
        strokes = stroke_data.make_dataset(generator_kind, count=count, seed=seed)
        true_corners = sum(len(s.corners) for s in strokes)
        table = []
        aon = {}
        for v in VARIANTS:
            acc, med, per_shape = _evaluate(strokes, v)
            aon[v.value] = acc.all_or_nothing_accuracy
            key = f"{kind}/{v.value}"
            rows[key] = {
                "strokes": acc.strokes, "true_corners": acc.true_corners,
                "false_positives": acc.false_positives, "false_negatives": acc.false_negatives,
                "false_strokes": acc.false_strokes,
                "correct_corners_accuracy": acc.correct_corners_accuracy,
                "all_or_nothing_accuracy": acc.all_or_nothing_accuracy,
                "median_ms_per_stroke": med * 1e3,
            }
            paper = PAPER_AON.get(generator_kind, {}).get(v.value) if generator_kind != "stress" else None
            table.append([v.value, acc.false_positives, acc.false_negatives, acc.false_strokes,
                          f"{acc.correct_corners_accuracy:.3f}", f"{acc.all_or_nothing_accuracy:.3f}",
                          "—" if paper is None else f"{paper:.3f}", f"{med * 1e3:.2f}"])
            if v is C.Variant.ISTRAW:
                per_shape_tables[kind] = per_shape
        # Reading comparison for §4.3.8 (how the two resamplings merge) and a single resampling.
        # "literal special case": §4.3.7's close-candidate test only for gaps < 3 (never
        # reached after §4.3.6), i.e. the curve detection before close_shift_fraction.
        literal = C.CurveParams(close_shift_fraction=0.0)
        for label, params in (("istraw (interleave merge)", C.IStrawParams(merge="interleave")),
                              ("istraw (one resampling)", C.IStrawParams(two_resamplings=False)),
                              ("istraw (literal special case)", C.IStrawParams(curve=literal))):
            acc, med, _ = _evaluate(strokes, C.Variant.ISTRAW, istraw_params=params)
            rows[f"{kind}/{label}"] = {"all_or_nothing_accuracy": acc.all_or_nothing_accuracy,
                                       "false_positives": acc.false_positives,
                                       "false_negatives": acc.false_negatives}
            table.append([label, acc.false_positives, acc.false_negatives, acc.false_strokes,
                          f"{acc.correct_corners_accuracy:.3f}", f"{acc.all_or_nothing_accuracy:.3f}",
                          "—", f"{med * 1e3:.2f}"])
        md.append(f"\n### {kind} set: {len(strokes)} strokes, {true_corners} true corners, seed {seed}\n\n")
        md.append(md_table(["variant", "false positives", "false negatives", "false strokes",
                            "correct corners", "all-or-nothing", "dissertation all-or-nothing",
                            "median ms/stroke"], table))
        if generator_kind in PAPER_AON:
            order = [v.value for v in VARIANTS]
            # Tables 4.2/4.3 order: ShortStraw ≤ ShortStraw+C and IStraw-C ≤ IStraw on both sets.
            ordered = (aon["shortstraw"] <= aon["shortstraw+c"] + 1e-12
                       and aon["istraw-c"] <= aon["istraw"] + 1e-12
                       and aon["shortstraw+c"] <= aon["istraw"] + 1e-12
                       and aon["shortstraw"] <= aon["istraw-c"] + 1e-12)
            goal_met = aon["istraw"] >= GOAL_ISTRAW_AON
            rows[f"{kind}/goal_istraw_aon_met"] = goal_met
            rows[f"{kind}/variants_ordered_as_dissertation"] = ordered
            md.append(f"\nGoal: IStraw all-or-nothing ≥ {GOAL_ISTRAW_AON}: measured "
                      f"{aon['istraw']:.3f} → {'met' if goal_met else 'NOT met'}. Variants ordered as in the "
                      f"dissertation ({' / '.join(order)}): {'yes' if ordered else 'no'}.\n")
    for kind, per_shape in per_shape_tables.items():
        md.append(f"\nIStraw all-or-nothing per shape, {kind} set: " + ", ".join(
            f"{name} {ok}/{n}" for name, (ok, n) in sorted(per_shape.items())) + "\n")
    return Section(name="corners", rows=rows, markdown="".join(md))
