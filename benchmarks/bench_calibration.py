#!/usr/bin/env python3
"""Calibration of a saved SVM / ridge model on held-out groups: the sigmoid maps fit on the
selection's out-of-fold decisions (``train`` now) against CalibratedClassifierCV's own
grouped inner folds (``train`` before, main's ``final_pipeline``), from the same selection.

    python benchmarks/bench_calibration.py TABLE.parquet [TABLE2 ...] [--model svm-rbf]
        [--outer 5] [--search fast] [--folds 5] [--seed 0] [--jobs 2] [--holdout]

Default: outer StratifiedGroupKFold(--outer, shuffle, seed) over the groups (classes with
fewer than 3 groups are left out: each outer training part needs two for the grouped
selection); ``--holdout``: fit on the ``train`` split, score the ``test`` split (``train
--cv split`` then ``evaluate --split test``, as the demo does). On each training part
``train``'s selection (``select``, grouped folds where every class has two groups, as
``train`` chooses) runs once and both calibrations are built from it; the held-out rows'
probabilities are pooled: top-label ECE (core.calibration, 15 bins), accuracy, log loss,
Brier score, the share of rows whose argmax agrees, and each final fit's seconds.
Groups are the manifest's group, else the recording (as ``train``).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrainctl.core import model_selection as ms
from terrainctl.core.calibration import expected_calibration_error
from terrainctl.core.models import model_spec
from terrainctl.io.feature_tables import join_tables, read_feature_table


def _groups(keys: dict[str, Any]) -> NDArray[Any]:
    return np.array(
        [
            g if g is not None else r
            for g, r in zip(keys["group"], keys["recording_id"], strict=True)
        ],
        dtype=object,
    )


def _fit_both(
    name: str,
    x: NDArray[np.float64],
    y: NDArray[Any],
    groups: NDArray[Any],
    args: argparse.Namespace,
) -> tuple[Any, Any, dict[str, Any], float, float]:
    """(model now, model before, the now model's probability info, seconds now, before)."""
    spec = model_spec(name)
    enough = min(ms.groups_per_class(y, groups).values()) >= 2
    protocol = "grouped" if enough else "stratified"
    selection = ms.select(
        spec, x, y, groups, protocol=protocol, folds=args.folds, seed=args.seed,
        search=args.search, jobs=args.jobs,
    )  # fmt: skip
    start = time.perf_counter()
    now = ms.fit_model(
        spec, x, y, groups, protocol=protocol, folds=args.folds, seed=args.seed,
        jobs=args.jobs, selection=selection,
    )  # fmt: skip
    t_now = time.perf_counter() - start
    start = time.perf_counter()
    before, _ = ms.final_pipeline(
        spec, selection.chosen.params, y, groups, scaler="minmax", seed=args.seed, jobs=args.jobs
    )
    with ms._quiet_fit(), ms._threads():
        before.fit(x, y)
    t_before = time.perf_counter() - start
    return now.pipeline, before, now.probability, t_now, t_before


def _scores(proba: NDArray[np.float64], truth: NDArray[np.intp]) -> dict[str, float]:
    from sklearn.metrics import log_loss

    k = proba.shape[1]
    onehot = np.eye(k)[truth]
    return {
        "ece": expected_calibration_error(proba, truth),
        "accuracy": float(np.mean(np.argmax(proba, axis=1) == truth)),
        "confidence": float(np.mean(proba.max(axis=1))),
        "log_loss": float(log_loss(truth, proba, labels=list(range(k)))),
        "brier": float(np.mean(np.sum((proba - onehot) ** 2, axis=1))),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tables", nargs="+", type=Path)
    parser.add_argument("--model", default="svm-rbf")
    parser.add_argument("--outer", type=int, default=5, help="0: leave one group out")
    parser.add_argument("--folds", type=int, default=5)
    parser.add_argument("--search", default="fast")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--holdout", action="store_true", help="train split -> test split")
    args = parser.parse_args()
    table = join_tables([read_feature_table(p) for p in args.tables])
    x, y, groups = table.X, table.labels().astype(str), _groups(table.keys)
    print(f"{', '.join(str(p) for p in args.tables)}: {len(y)} rows x {x.shape[1]}, "
          f"model {args.model}, load average {os.getloadavg()[0]:.2f}")  # fmt: skip
    if args.holdout:
        split = table.keys["split"]
        parts = [(np.flatnonzero(split == "train"), np.flatnonzero(split == "test"))]
    else:
        from sklearn.model_selection import LeaveOneGroupOut, StratifiedGroupKFold

        per_class = ms.groups_per_class(y, groups)
        keep = np.isin(y, [c for c, n in per_class.items() if n >= 3])
        left = sorted(c for c, n in per_class.items() if n < 3)
        x, y, groups = x[keep], y[keep], groups[keep]
        print(f"  left out (fewer than 3 groups): {left or 'none'}; {len(y)} rows, "
              f"{len(set(groups.tolist()))} groups")  # fmt: skip
        outer: Any = (
            LeaveOneGroupOut()
            if args.outer == 0
            else StratifiedGroupKFold(n_splits=args.outer, shuffle=True, random_state=args.seed)
        )
        parts = list(outer.split(x, y, groups))
    classes = sorted(set(y.tolist()))
    proba = {"now": np.zeros((len(y), len(classes))), "before": np.zeros((len(y), len(classes)))}
    scored = np.zeros(len(y), dtype=bool)
    seconds: dict[str, list[float]] = {"now": [], "before": []}
    info: dict[str, Any] = {}
    for train, test in parts:
        now, before, info, t_now, t_before = _fit_both(
            args.model, x[train], y[train], groups[train], args
        )
        for way, model in (("now", now), ("before", before)):
            columns = [classes.index(str(c)) for c in model.classes_]
            proba[way][np.ix_(test, columns)] = model.predict_proba(x[test])
        seconds["now"].append(t_now)
        seconds["before"].append(t_before)
        scored[test] = True
    truth = np.array([classes.index(c) for c in y[scored]], dtype=np.intp)
    mode = "train -> test split" if args.holdout else f"outer grouped {args.outer}-fold"
    mode = "leave one group out" if args.outer == 0 and not args.holdout else mode
    print(f"  {mode}: {int(scored.sum())} held-out rows; calibration now: {info}")
    for way in ("before", "now"):
        s = _scores(proba[way][scored], truth)
        print(f"  {way:6s} ECE {s['ece']:.4f}  accuracy {s['accuracy']:.4f}  mean confidence "
              f"{s['confidence']:.4f}  log loss "
              f"{s['log_loss']:.4f}  Brier {s['brier']:.4f}  final fit "
              f"{sum(seconds[way]):.2f} s in all")  # fmt: skip
    agree = np.mean(proba["now"][scored].argmax(1) == proba["before"][scored].argmax(1))
    print(f"  argmax agrees on {agree:.4f} of the held-out rows; load average "
          f"{os.getloadavg()[0]:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
