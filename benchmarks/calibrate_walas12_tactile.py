"""How hard is the simulated foot F/T data of preset ``walas12``? Seed 000 Table 1 as the target.

Generates the ``/foot/ft`` streams of :func:`terrainctl.synthetic.walas12_tactile.tactile_run`
in memory (no files), cuts them into steps at the ``step_start`` / ``step_end`` events,
computes the paper's F/T features (Eq. 2) and scores an RBF SVM:

- ``stat``: per channel variance, skewness, kurtosis (Fisher) and 5th central moment, all
  population moments → 24 features;
- ``fft``: |FFT| bins 1..24 of each channel's 400 samples (DC dropped) → 144 features;
- ``stat+fft``: both → 168 features.

Classifier: ``make_pipeline(StandardScaler(), SVC(kernel="rbf"))`` with a grid over C and
gamma (``GridSearchCV``). ``grouped``: outer leave-one-run-out (every terrain's run r is
held out together, so steps of one run never sit in train and test), inner 5-fold
``GroupKFold`` over the training runs. ``stratified`` (reference only): step-level
``StratifiedKFold`` outer and inner, which lets a run's steps leak across the split.

    .venv/bin/python benchmarks/calibrate_walas12_tactile.py              # 6 runs x 7 steps
    .venv/bin/python benchmarks/calibrate_walas12_tactile.py --runs 3 --steps 5 --no-confusion

Target (Table 1, its "precision" = overall accuracy): stat 0.7639, Fourier 0.8611, both 0.8611.
Measured (grouped, 6 runs x 7 steps, seeds 0-7; accuracy mean ± std [min, max]):
stat 0.741 ± 0.020 [0.706, 0.776], fft 0.852 ± 0.024 [0.808, 0.879], stat+fft 0.857 ±
0.026 [0.819, 0.881]; macro precision / recall within 0.003 of the accuracy. Seed 0
stratified (reference): 0.855 / 0.885 / 0.911. Green and black rubber tiles share their
tactile parameters, so they split about evenly; grit, pebbles and rocks mix among
themselves; grass, sand and carpet mix on the statistics only.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.metrics import accuracy_score, confusion_matrix, precision_score, recall_score
from sklearn.model_selection import GridSearchCV, GroupKFold, StratifiedKFold
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from terrainctl.core.terrains import ABBREV, TERRAINS
from terrainctl.features.tactile import tactile_fft, tactile_stats
from terrainctl.synthetic.walas12_tactile import tactile_run

T0_NS = 1_700_000_000 * 10**9
N_BINS = 24
C_GRID = (1.0, 10.0, 100.0, 1000.0)
GAMMA_GRID = (0.25, 1.0, 4.0)  # × 1/n_features ("scale" after standardisation)


def run_steps(terrain: str, run: int, n_steps: int, seed: int) -> NDArray[np.float64]:
    """The steps of one run as (S, 400, 6) [Fx, Fy, Fz, Tx, Ty, Tz], cut at the gait events."""
    ft, events = tactile_run(terrain, run=run, n_steps=n_steps, seed=seed, t0_ns=T0_NS)
    wrench = np.concatenate([ft.fields["force"], ft.fields["torque"]], axis=1)
    names = events.fields["event"]
    starts = [t for t, e in zip(events.t_ns, names, strict=True) if e == "step_start"]
    ends = [t for t, e in zip(events.t_ns, names, strict=True) if e == "step_end"]
    i0 = np.searchsorted(ft.t_ns, starts)
    i1 = np.searchsorted(ft.t_ns, ends)
    return np.stack([wrench[a : b + 1] for a, b in zip(i0, i1, strict=True)])


def stat_features(steps: NDArray[np.float64]) -> NDArray[np.float64]:
    """Eq. 2 with the product extractor (tactile-stats): (S, 400, 6) → (S, 24)."""
    return tactile_stats(np.swapaxes(steps, 1, 2))[0]


def fft_features(steps: NDArray[np.float64]) -> NDArray[np.float64]:
    """|FFT| bins 1..24 per channel with the product extractor (tactile-fft) → (S, 144)."""
    return tactile_fft(np.swapaxes(steps, 1, 2), bins=N_BINS)


def dataset(runs: int, n_steps: int, seed: int) -> dict[str, Any]:
    """Features, labels (terrain index) and groups (run index) of every step."""
    steps, y, groups = [], [], []
    for label, terrain in enumerate(TERRAINS):
        for run in range(runs):
            s = run_steps(terrain, run, n_steps, seed)
            steps.append(s)
            y += [label] * len(s)
            groups += [run] * len(s)
    x = np.concatenate(steps)
    xs, xf = stat_features(x), fft_features(x)
    return {
        "X": {"stat": xs, "fft": xf, "stat+fft": np.concatenate([xs, xf], axis=1)},
        "y": np.array(y),
        "groups": np.array(groups),
    }


def _model(n_features: int, inner: Any) -> GridSearchCV:
    grid = {"svc__C": list(C_GRID), "svc__gamma": [g / n_features for g in GAMMA_GRID]}
    pipe = make_pipeline(StandardScaler(), SVC(kernel="rbf"))
    return GridSearchCV(pipe, grid, cv=inner, n_jobs=1)


def evaluate(
    x: NDArray[np.float64], y: NDArray[np.int64], groups: NDArray[np.int64], *, grouped: bool
) -> dict[str, Any]:
    """Out-of-fold predictions → accuracy, macro precision / recall, confusion (rows = true)."""
    pred = np.empty_like(y)
    if grouped:
        folds = [(groups != g, groups == g) for g in np.unique(groups)]
    else:
        skf = StratifiedKFold(5, shuffle=True, random_state=0)
        folds = [(np.isin(np.arange(len(y)), tr), np.isin(np.arange(len(y)), te))
                 for tr, te in skf.split(x, y)]  # fmt: skip
    for train, test in folds:
        n_groups = len(np.unique(groups[train]))
        if grouped:
            model = _model(x.shape[1], GroupKFold(min(5, n_groups)))
            model.fit(x[train], y[train], groups=groups[train])
        else:
            model = _model(x.shape[1], StratifiedKFold(5, shuffle=True, random_state=1))
            model.fit(x[train], y[train])
        pred[test] = model.predict(x[test])
    return {
        "accuracy": float(accuracy_score(y, pred)),
        "precision": float(precision_score(y, pred, average="macro", zero_division=0)),
        "recall": float(recall_score(y, pred, average="macro", zero_division=0)),
        "confusion": confusion_matrix(y, pred, labels=np.arange(len(TERRAINS))),
    }


def _print_confusion(cm: NDArray[np.int64]) -> None:
    names = [ABBREV[t] for t in TERRAINS]
    print("      " + " ".join(f"{n:>4s}" for n in names) + "  recall")
    for name, row in zip(names, cm, strict=True):
        rec = row[names.index(name)] / max(row.sum(), 1)
        print(f"{name:>5s} " + " ".join(f"{v:4d}" for v in row) + f"  {rec:.2f}")


def main() -> None:
    """Print the Table 1 comparison for stat, FFT and stat+FFT features."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=6, help="runs per terrain (groups)")
    ap.add_argument("--steps", type=int, default=7, help="steps per run")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-confusion", action="store_true")
    ap.add_argument("--no-stratified", action="store_true")
    args = ap.parse_args()
    t = time.perf_counter()
    data = dataset(args.runs, args.steps, args.seed)
    print(f"{len(data['y'])} steps ({args.runs} runs x {args.steps} steps x 12 terrains), "
          f"seed {args.seed}, generated in {time.perf_counter() - t:.1f} s")  # fmt: skip
    target = {"stat": 0.7639, "fft": 0.8611, "stat+fft": 0.8611}
    modes = [True] if args.no_stratified else [True, False]
    for grouped in modes:
        print(f"\n== {'grouped (leave one run out)' if grouped else 'stratified steps (ref.)'} ==")
        for name, x in data["X"].items():
            r = evaluate(x, data["y"], data["groups"], grouped=grouped)
            print(f"{name:9s} acc {r['accuracy']:.3f}  macro-P {r['precision']:.3f}  "
                  f"macro-R {r['recall']:.3f}   (Table 1: {target[name]:.4f})")  # fmt: skip
            if grouped and not args.no_confusion:
                _print_confusion(r["confusion"])
    print(f"\ntotal {time.perf_counter() - t:.1f} s")


if __name__ == "__main__":
    main()
