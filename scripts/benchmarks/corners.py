"""Benchmark section: corner-finding accuracy of ShortStraw and IStraw variants, like §4.4 (Tables 4.2, 4.3).

Strokes come from ``scripts/stroke_data.py`` with fixed seeds: a polyline set,
a curve set and a small "stress" set of shapes outside the method's reach
(reported apart, not part of the goal). Two more sets drawn with other seeds
("held-out") check that choices made while looking at the first two carry
over (like the dissertation's dataset two, Table 4.4, though with the same
shapes).

Hand-drawn sets (issue 23, ``scripts/hand_strokes.py``): the polyline and
curve shapes and six closed shapes drawn with tremor, integer pixels, uneven
sampling, hooks and imperfect closure. The ``jittered-*`` sets, measured
against the goal, use the *evaluation* seeds and hand (6–12 Hz tremor); the
``tuning-*`` sets, on which IStraw's noise handling was chosen and its
curve-test rule fitted (``scripts/fit_corner_rule.py``), use the tuning
seeds and hand (AR(1) jitter) and appear only in the ablation table.
Matching tolerance: path distance ≤ 0.05 × bounding-box diagonal
(``evaluation_corners.DEFAULT_TOLERANCE``).
"""
from __future__ import annotations

import collections
import dataclasses
import time

import numpy as np

import hand_strokes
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
#: Hand-drawn sets (label, kind, seed, count): evaluation seeds for the goal, tuning seeds for the ablation.
JITTERED_SETS = [
    ("jittered-polyline", "polyline", 901, 330),
    ("jittered-curve", "curve", 902, 300),
    ("jittered-closed", "closed", 903, 300),
]
TUNING_SETS = [
    ("tuning-polyline", "polyline", 101, 220),
    ("tuning-curve", "curve", 102, 240),
    ("tuning-closed", "closed", 103, 240),
]
GOAL_JITTERED_AON = 0.95
#: Stroke sizes (bounding-box diagonal, px) the jittered sets are also split by: a hand's jitter is the same in
#: pixels whatever the size, so small strokes carry the most of it relative to their shape.
SIZE_BANDS = {"50-120 px": (0.0, 120.0), "120-250 px": (120.0, 250.0), "250-560 px": (250.0, float("inf"))}
#: IStraw with its noise handling switched on one step at a time (the ablation table); the last
#: cumulative row is the default ``IStrawParams()``; the alternatives below it were measured and left off.
_P = C.PUBLISHED_ISTRAW
_MEDIAN = 0.5  # the straightness deficit's median, before the lower quartile
_ARC = dict(sample_sigma=0.0)  # the rows before the smoothing over samples (this session's default)
ABLATION = [
    ("as published", _P),
    ("+ best-first triplet passes", dataclasses.replace(_P, best_first=True)),
    ("+ noise allowance 4 × straightness deficit (median)",
     dataclasses.replace(_P, best_first=True, noise_allowance=4.0, deficit_quantile=_MEDIAN)),
    ("+ smoothing σ = 8 × jitter",
     C.IStrawParams(curve=C.CurveParams(), curve_test="alpha-beta", deficit_quantile=_MEDIAN, **_ARC)),
    ("+ α/β test: β against its neighbours'",
     C.IStrawParams(curve_test="alpha-beta", deficit_quantile=_MEDIAN, **_ARC)),
    ("+ curve test: the turn rule (TURN_RULE)", C.IStrawParams(deficit_quantile=_MEDIAN, **_ARC)),
    ("+ deficit: lower quartile, not median (last session's default)", C.IStrawParams(**_ARC)),
    ("+ smoothing over samples σ = 2 (default)", C.IStrawParams()),
    ("alt: published + fixed smoothing σ = S", dataclasses.replace(_P, smooth_spacing=1.0)),
    ("alt: default + noise-aware spacing S ≥ jitter / 0.1", C.IStrawParams(noise_spacing=0.1)),
    ("alt: default with the α/β test", C.IStrawParams(curve_test="alpha-beta")),
]
#: The independent test on 3,024 real stylus strokes (issue 23), corner-count criterion.
REAL_STROKES = {"polygons": {"istraw": 0.610, "shortstraw": 0.774}, "curves": {"istraw": 0.611, "shortstraw": 0.0}}


def _accuracy_row(acc, med) -> dict:
    return {"strokes": acc.strokes, "true_corners": acc.true_corners,
            "false_positives": acc.false_positives, "false_negatives": acc.false_negatives,
            "false_strokes": acc.false_strokes,
            "correct_corners_accuracy": acc.correct_corners_accuracy,
            "all_or_nothing_accuracy": acc.all_or_nothing_accuracy,
            "median_ms_per_stroke": med * 1e3}


def _evaluate(strokes, variant, counts=None, correct=None, **kw):
    """Accuracy, median seconds per stroke, per-shape [correct, total]; ``counts`` collects
    whether each stroke got the right number of corners (the issue 23 real-data criterion), ``correct`` whether
    each stroke was segmented without error (for splits of the same run)."""
    matches, times = [], []
    per_shape = collections.defaultdict(lambda: [0, 0])
    for s in strokes:
        t0 = time.perf_counter()
        found = C.find_corners(s.points, s.times, variant=variant, **kw)
        times.append(time.perf_counter() - t0)
        if counts is not None:
            counts.append(len(found) == len(s.corners))
        # Hand-drawn strokes: the tolerance along the designed path (see stroke_data.Stroke.arc).
        m = match_corners(s.points, found, s.corners, tolerance=DEFAULT_TOLERANCE, arc=s.arc)
        matches.append(m)
        if correct is not None:
            correct.append(m.correct)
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
            rows[f"{kind}/{v.value}"] = _accuracy_row(acc, med)
            paper = PAPER_AON.get(generator_kind, {}).get(v.value) if generator_kind != "stress" else None
            table.append([v.value, acc.false_positives, acc.false_negatives, acc.false_strokes,
                          f"{acc.correct_corners_accuracy:.3f}", f"{acc.all_or_nothing_accuracy:.3f}",
                          "—" if paper is None else f"{paper:.3f}", f"{med * 1e3:.2f}"])
            if v is C.Variant.ISTRAW:
                per_shape_tables[kind] = per_shape
        # Reading comparison for §4.3.8 (how the two resamplings merge) and a single resampling.
        # "literal special case": §4.3.7's close-candidate test only for gaps < 3 (never
        # reached after §4.3.6), i.e. the curve detection before close_shift_fraction.
        literal = dataclasses.replace(C.IStrawParams().curve, close_shift_fraction=0.0)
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
    md.append(_jittered(rows))
    md.append(_ablation(rows))
    return Section(name="corners", rows=rows, markdown="".join(md))


def _hand_sets(sets):
    return [(label, kind, seed, hand_strokes.make_hand_dataset(kind, count=count, seed=seed))
            for label, kind, seed, count in sets]


def _jittered(rows: dict) -> str:
    """The hand-drawn evaluation sets: every variant, per class, with and without timestamps."""
    md = [f"\n### Hand-drawn strokes (issue 23): {hand_strokes.EVALUATION_HAND.name}, evaluation seeds\n\n"
          "Drawn by `scripts/hand_strokes.py`: 50–500 px, jitter 0.5–2 px RMS, integer pixels on "
          f"{hand_strokes.EVALUATION_HAND.integer_share:.0%} of strokes, timestamps on "
          f"{hand_strokes.EVALUATION_HAND.timestamp_share:.0%}, hooks, gap or overshoot at closure. "
          f"Seeds {[s for _, _, s, _ in JITTERED_SETS]} (evaluation, {hand_strokes.EVALUATION_HAND.spectrum} "
          "spectrum); thresholds were chosen on the tuning sets (seeds "
          f"{[s for _, _, s, _ in TUNING_SETS]}, {hand_strokes.TUNING_HAND.name}) and are only measured here. "
          "A found corner matches a true one within the tolerance measured along the *designed* path "
          "(where the pen was meant to be), since jitter while the pen slows at a corner piles up raw path "
          "length. `corner_count_accuracy` is the real-data test's criterion (as many corners as the "
          "truth). On 3,024 real stylus strokes that test measured, for the published algorithms: "
          + "; ".join(f"{k} IStraw {v['istraw']:.3f}, ShortStraw {v['shortstraw']:.3f}" for k, v in REAL_STROKES.items())
          + " (the 'as published' ablation row below is that IStraw on these sets).\n"]
    for label, _, seed, strokes in _hand_sets(JITTERED_SETS):
        table, aon, classes = [], {}, {}
        ok = []  # IStraw's per-stroke result, split below by timestamps and size
        for v in VARIANTS:
            counts = []
            acc, med, per_shape = _evaluate(strokes, v, counts, ok if v is C.Variant.ISTRAW else None)
            aon[v.value] = acc.all_or_nothing_accuracy
            rows[f"{label}/{v.value}"] = _accuracy_row(acc, med)
            rows[f"{label}/{v.value}"]["corner_count_accuracy"] = float(np.mean(counts))
            classes[v.value] = {name: ok / n for name, (ok, n) in per_shape.items()}
            table.append([v.value, acc.false_positives, acc.false_negatives, acc.false_strokes,
                          f"{acc.correct_corners_accuracy:.3f}", f"{acc.all_or_nothing_accuracy:.3f}",
                          f"{np.mean(counts):.3f}", f"{med * 1e3:.2f}"])
        ok = np.asarray(ok, bool)
        timed = np.asarray([s.times is not None for s in strokes])
        split = {name: float(ok[part].mean()) for name, part in (("with_timestamps", timed),
                                                                  ("without_timestamps", ~timed)) if part.any()}
        rows[f"{label}/istraw_by_timestamps"] = split
        diagonal = np.asarray([np.linalg.norm(np.ptp(s.points, axis=0)) for s in strokes])
        by_size = {name: float(ok[(diagonal >= lo) & (diagonal < hi)].mean())
                   for name, (lo, hi) in SIZE_BANDS.items() if np.any((diagonal >= lo) & (diagonal < hi))}
        rows[f"{label}/istraw_by_size"] = by_size
        per_class = {name: {"istraw": classes["istraw"][name], "shortstraw": classes["shortstraw"][name]}
                     for name in sorted(classes["istraw"])}
        rows[f"{label}/per_class_all_or_nothing"] = per_class
        beats = all(c["istraw"] >= c["shortstraw"] for c in per_class.values())
        goal = aon["istraw"] >= GOAL_JITTERED_AON
        rows[f"{label}/goal_istraw_aon_met"] = goal
        rows[f"{label}/istraw_ge_shortstraw_every_class"] = beats
        md.append(f"\n#### {label}: {len(strokes)} strokes, "
                  f"{sum(len(s.corners) for s in strokes)} true corners, seed {seed}\n\n")
        md.append(md_table(["variant", "false positives", "false negatives", "false strokes",
                            "correct corners", "all-or-nothing", "corner count", "median ms/stroke"], table))
        md.append("\n" + md_table(["class", "istraw", "shortstraw"],
                                   [[n, f"{c['istraw']:.3f}", f"{c['shortstraw']:.3f}"]
                                    for n, c in per_class.items()]))
        md.append(f"\nIStraw all-or-nothing with timestamps / without: " + " / ".join(
            f"{split[k]:.3f}" for k in ("with_timestamps", "without_timestamps") if k in split)
            + "; by bounding-box diagonal " + ", ".join(f"{k} {v:.3f}" for k, v in by_size.items())
            + f". Goal IStraw ≥ {GOAL_JITTERED_AON}: measured {aon['istraw']:.3f} → "
            f"{'met' if goal else 'NOT met'}; IStraw ≥ ShortStraw on every class: {'yes' if beats else 'no'}.\n")
    return "".join(md)


def _ablation(rows: dict) -> str:
    """IStraw's noise handling one step at a time, on the clean, tuning and evaluation sets."""
    clean = [(label, stroke_data.make_dataset(kind, count=count, seed=seed))
             for label, kind, seed, count in SETS if label in ("polyline", "curve")]
    hand = [(label, strokes) for label, _, _, strokes in _hand_sets(TUNING_SETS + JITTERED_SETS)]
    columns = clean + hand
    table = []
    for label, params in ABLATION:
        cells = {}
        for set_label, strokes in columns:
            acc, _, _ = _evaluate(strokes, C.Variant.ISTRAW, istraw_params=params)
            cells[set_label] = acc.all_or_nothing_accuracy
        rows[f"ablation/{label}"] = cells
        table.append([label] + [f"{cells[c]:.3f}" for c, _ in columns])
    return ("\n### Ablation: IStraw all-or-nothing as its noise handling is added (cumulative)\n\n"
            "Clean sets (stroke_data, seeds 2014/2015); tuning sets (tuning hand and seeds: where the "
            "choices were made); jittered sets (evaluation hand and seeds: measured only).\n\n"
            + md_table(["IStraw"] + [c for c, _ in columns], table))
