"""Fit IStraw's curve-test rule (``corners.TURN_RULE``) on the hand-drawn *tuning* strokes, and print it.

Usage::

    .venv/bin/python scripts/fit_corner_rule.py

The tuning sets of ``scripts/benchmarks/corners.py`` (``TUNING_SETS``: the tuning hand and seeds of
``scripts/hand_strokes.py``; never the evaluation ones) are run through IStraw up to its curve test
(``corners.rule_candidates``, both resamplings); each candidate is labelled a corner when it lies within the
benchmark's matching tolerance (``evaluation_corners.DEFAULT_TOLERANCE`` x the bounding-box diagonal, along the
designed path) of a true interior corner. A logistic regression (L2 penalty ``PENALTY`` on the standardised
features, Newton's method) over ``corners.RULE_FEATURES`` gives the weights; the rule keeps a candidate where the
fitted probability of a corner exceeds 1/2. The printed ``CornerRule(...)`` is what ``corners.TURN_RULE`` holds.
"""
from __future__ import annotations

import pathlib
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
for _p in (HERE.parent, HERE):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

import hand_strokes  # noqa: E402
from humanmodel_addon.core import corners as C  # noqa: E402
from humanmodel_addon.core.evaluation_corners import DEFAULT_TOLERANCE  # noqa: E402

#: L2 penalty on the standardised weights (keeps the fit stable where features are nearly collinear).
PENALTY = 1e-2


def labelled_candidates(strokes, params: C.IStrawParams = C.IStrawParams()):
    """(K, F) features and (K,) labels (1: within tolerance of a true interior corner) of every candidate."""
    features, labels = [], []
    for s in strokes:
        diag = float(np.linalg.norm(np.ptp(s.points, axis=0)))
        inner = np.asarray(s.corners[1:-1])
        for raw, f in C.rule_candidates(s.points, s.times, params=params):
            for r, row in zip(raw, f):
                near = inner.size and np.min(np.abs(s.arc[inner] - s.arc[r])) <= DEFAULT_TOLERANCE * diag
                features.append(row)
                labels.append(1.0 if near else 0.0)
    return np.asarray(features), np.asarray(labels)


def fit_logistic(x: np.ndarray, y: np.ndarray, *, penalty: float = PENALTY, iterations: int = 50) -> C.CornerRule:
    """Penalised logistic regression by Newton's method on standardised features; the rule at probability 1/2."""
    mean, scale = x.mean(axis=0), x.std(axis=0) + 1e-9
    z = np.column_stack([np.ones(len(x)), (x - mean) / scale])
    w = np.zeros(z.shape[1])
    ridge = penalty * np.diag(np.r_[0.0, np.ones(z.shape[1] - 1)])
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-z @ w))
        step = np.linalg.solve((z * (p * (1 - p))[:, None]).T @ z + ridge, z.T @ (p - y) + ridge @ w)
        w -= step
        if np.max(np.abs(step)) < 1e-10:
            break
    return C.CornerRule(bias=float(w[0]), weights=tuple(float(v) for v in w[1:]),
                        mean=tuple(float(v) for v in mean), scale=tuple(float(v) for v in scale))


def main() -> int:
    from benchmarks.corners import TUNING_SETS

    strokes = [s for _, kind, seed, count in TUNING_SETS
               for s in hand_strokes.make_hand_dataset(kind, count=count, seed=seed)]
    x, y = labelled_candidates(strokes)
    rule = fit_logistic(x, y)
    print(f"# {len(y)} candidates ({int(y.sum())} corners) from {len(strokes)} tuning strokes; "
          f"candidates kept right: {np.mean(rule.keeps(x) == (y > 0)):.4f}")
    fmt = lambda v: "(" + ", ".join(f"{t:.6g}" for t in v) + ")"  # noqa: E731
    print(f"TURN_RULE = CornerRule(\n    bias={rule.bias:.6g},\n    weights={fmt(rule.weights)},\n"
          f"    mean={fmt(rule.mean)},\n    scale={fmt(rule.scale)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
