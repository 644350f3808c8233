#!/usr/bin/env python3
"""Real terrain data: terrainctl from its CLI beside the moments+SVM baseline, same folds, one run.

For each real set of ``../shared/realterrain`` (vulpi: wheeled robot, IMU 50 Hz + wheel
joints 15 Hz, 1.7 s windows; hapmat: hand-held IMU stick, 100 Hz, 2 s windows; both
non-overlapping, as that README), terrainctl's side is the CLI a user runs: ``python -m
terrainctl ingest``, ``features --window W`` (signal-window of each modality), then
``train FEAT --extractor signal-window@imu [--extractor signal-window@joints] --model auto
--drop-small-classes --oof-probs OOF``. Its grouped score (the row ``CLI: train --model
auto``) is read from the model card; so are the scores of every portfolio model (svm-rbf
with the fast search, hgb, extra-trees, logistic, ridge: terrainctl.core.models through
``train``'s selection), each on train's StratifiedGroupKFold(5, shuffle, seed) folds. With
``--minirocket``, minirocket@each modality → ``train --model ridge`` the same way.

The baseline of ``realterrain/baseline.py`` (per-channel mean, std, skew, Pearson
kurtosis, optionally plus |rfft| bins 1.., → StandardScaler → SVC(RBF, C = 10, gamma =
scale)) is re-implemented here on the *same* windows (the OOF table's rows: the rows train
fit on, their t_start_ns / t_end_ns), read from the same captures, and scored on the *same*
folds: ``terrainctl.core.model_selection.cv_splits`` rebuilt on those rows, checked by re-scoring
logistic at its chosen parameters and matching the card's fold scores exactly.

Columns: ``train folds`` mean fold accuracy on train's grouped folds (what the card
reports); ``GroupKFold`` pooled accuracy over GroupKFold(5) by run; ``stratified`` pooled
over StratifiedKFold(5, shuffle, seed) over windows (leaky: windows of one run on both sides;
the number papers publish) — those two at each model's chosen parameters. ``select s``:
train's search + CV time from the card; ``fit s``: one fit on all rows at the chosen
parameters. The machine's load average is printed beside the table.

Usage: python benchmarks/bench_real.py [--data ../shared/realterrain] [--work DIR]
       [--sets vulpi,hapmat] [--minirocket] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import stats
from threadpoolctl import threadpool_limits

from terrainctl.io.capture_reader import read_recording, read_recordings
from terrainctl.io.feature_tables import FeatureTable, join_tables, read_feature_table
from terrainctl.io.probs import ProbTable, read_probs

HERE = Path(__file__).resolve().parent
SETS: dict[str, dict[str, Any]] = {
    "vulpi": {"window": 1.7, "modalities": ["imu", "joints"]},
    "hapmat": {"window": 2.0, "modalities": ["imu"]},
}


def cli(*args: str) -> float:
    """``python -m terrainctl ARGS`` with this checkout's sources first; fail loudly; wall s."""
    env = {**os.environ, "PYTHONPATH": str(HERE.parent / "src")}
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "terrainctl", *args], env=env,
                          capture_output=True, text=True, check=False)  # fmt: skip
    if done.returncode != 0:
        sys.exit(f"terrainctl {' '.join(args)} failed ({done.returncode}): {done.stderr.strip()}")
    return time.perf_counter() - start


def prepare(name: str, data: Path, work: Path, minirocket: bool) -> Path:
    """Ingest ``data/name`` and compute its feature tables from the CLI; the features folder."""
    spec = SETS[name]
    captures, features = work / name / "captures", work / name / "features"
    cli("ingest", str(data / name), "-o", str(captures))
    mods = [a for m in spec["modalities"] for a in ("--modality", m)]
    window = ["--window", str(spec["window"])]
    cli("features", str(captures), "-o", str(features), *mods, *window)
    if minirocket:
        cli("features", str(captures), "-o", str(features), "--extractor", "minirocket",
            *mods, *window)  # fmt: skip
    return features


def baseline_matrix(captures: Path, table: FeatureTable, modalities: list[str],
                    fft: bool) -> NDArray[np.float64]:  # fmt: skip
    """baseline.py's features on ``table``'s windows: moments (+ |rfft| bins) per channel."""
    rows = {r["recording_id"]: r for r in read_recordings(captures)}
    out = np.zeros((len(table), 0))
    for modality in modalities:
        blocks, bins = [], None
        per_rec: dict[str, Any] = {}
        for rid in dict.fromkeys(table.keys["recording_id"].tolist()):
            per_rec[rid] = read_recording(captures, rows[rid], (modality,)).signals[modality]
        windows = []
        for rid, t0, t1 in zip(table.keys["recording_id"], table.keys["t_start_ns"],
                               table.keys["t_end_ns"], strict=True):  # fmt: skip
            sig = per_rec[rid]
            windows.append(sig.values[(sig.t_ns >= t0) & (sig.t_ns < t1)])
        bins = min(len(w) for w in windows) // 2
        for s in windows:
            moments = [s.mean(0), s.std(0), stats.skew(s, 0, bias=False),
                       stats.kurtosis(s, 0, fisher=False)]  # fmt: skip
            if fft:
                moments.append(np.abs(np.fft.rfft(s, axis=0))[1 : bins + 1].T.ravel())
            blocks.append(np.concatenate(moments))
        out = np.hstack([out, np.nan_to_num(np.array(blocks))])
    return out


def train_cli(features: Path, extractor: str, modalities: list[str], model: str,
              out: Path, seed: int) -> tuple[dict[str, Any], ProbTable, float]:  # fmt: skip
    """``train`` from the CLI on ``extractor@modality`` tables: its card, OOF table, wall s."""
    tables = [a for m in modalities for a in ("--extractor", f"{extractor}@{m}")]
    skops, oof = out / f"{extractor}-{model}.skops", out / f"{extractor}-{model}.oof.parquet"
    wall = cli("train", str(features), *tables, "--model", model, "--drop-small-classes",
               "--oof-probs", str(oof), "-o", str(skops), "--seed", str(seed))  # fmt: skip
    card = json.loads(skops.with_suffix(".card.json").read_text())
    return card, read_probs(oof), wall


def aligned(table: FeatureTable, oof: ProbTable) -> FeatureTable:
    """``table``'s rows in the order of ``oof``'s (the rows ``train`` fit on, in its order)."""
    index = {s: i for i, s in enumerate(table.keys["sample_id"])}
    return table.take(np.array([index[s] for s in oof.keys["sample_id"]], dtype=np.intp))


def groups_of(table: FeatureTable) -> NDArray[Any]:
    """Group ids as ``train`` takes them: the manifest's group, else the recording."""
    return np.array([g if g is not None else r for g, r in
                     zip(table.keys["group"], table.keys["recording_id"], strict=True)],
                    dtype=object)  # fmt: skip


def pipeline(name: str, params: dict[str, Any], scaler: str, seed: int) -> Any:
    """terrainctl's pipeline of ``name`` (core.models) at ``params``: what train scored."""
    from terrainctl.core.models import build_pipeline, model_spec

    pipe = build_pipeline(model_spec(name), scaler=scaler, seed=seed)
    return pipe.set_params(**params)


def baseline_svc() -> Any:
    """baseline.py's classifier: StandardScaler → SVC(RBF, C = 10, gamma = scale)."""
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    return make_pipeline(StandardScaler(), SVC(C=10.0, gamma="scale"))


def fold_scores(model: Any, x: NDArray[np.float64], y: NDArray[Any],
                splits: list[tuple[Any, Any]]) -> list[float]:  # fmt: skip
    """Accuracy of ``model`` on each (train, test) split."""
    from sklearn.base import clone

    out = []
    with threadpool_limits(1):  # as train: one OpenMP / BLAS thread per fit
        for train, test in splits:
            fitted = clone(model).fit(x[train], y[train])
            out.append(float(np.mean(fitted.predict(x[test]) == y[test])))
    return out


def other_scores(model: Any, x: NDArray[np.float64], y: NDArray[Any], groups: NDArray[Any],
                 seed: int) -> dict[str, float]:  # fmt: skip
    """Pooled GroupKFold(5) and StratifiedKFold(5) accuracy, and one fit's wall time."""
    from sklearn.base import clone
    from sklearn.model_selection import GroupKFold, StratifiedKFold, cross_val_predict

    out = {}
    folds = {"groupkfold": GroupKFold(5),
             "stratified": StratifiedKFold(5, shuffle=True, random_state=seed)}  # fmt: skip
    with threadpool_limits(1):  # as train: one OpenMP / BLAS thread per fit, folds on 2 jobs
        for key, cv in folds.items():
            pred = cross_val_predict(clone(model), x, y, cv=cv, n_jobs=2,
                                     groups=groups if key == "groupkfold" else None)  # fmt: skip
            out[key] = float(np.mean(pred == y))
        start = time.perf_counter()
        clone(model).fit(x, y)
        out["fit_s"] = time.perf_counter() - start
    return out


def run_set(name: str, args: argparse.Namespace) -> list[dict[str, Any]]:
    """Every row of one data set: the CLI's auto and its portfolio, then the baseline."""
    from terrainctl.core.model_selection import cv_splits

    spec, seed = SETS[name], args.seed
    features = prepare(name, args.data, args.work, args.minirocket)
    captures, models_dir = args.work / name / "captures", args.work / name / "models"
    models_dir.mkdir(parents=True, exist_ok=True)
    tables = {p.stem: read_feature_table(p) for p in sorted(features.glob("*.parquet"))}
    card, oof, wall = train_cli(features, "signal-window", spec["modalities"], "auto",
                                models_dir, seed)  # fmt: skip
    sig = aligned(join_tables([tables[f"signal-window@{m}"] for m in spec["modalities"]]), oof)
    y, groups = sig.keys["label"].astype(str), groups_of(sig)
    splits = cv_splits("grouped", y, groups, folds=card["cv"]["n_folds"], seed=seed)
    dropped = card["training"]["dropped_classes"]
    print(f"{name}: {len(y)} windows, {len(set(groups))} runs, {len(set(y))} classes "
          f"(dropped: {', '.join(dropped) or 'none'}); train --model auto {wall:.1f} s wall",
          file=sys.stderr)  # fmt: skip
    by_model = {c["model"]: c for c in card["auto"]["candidates"] if "error" not in c}
    # the folds are train's: logistic at its chosen parameters gives the card's fold scores
    check = by_model["logistic"]
    got = fold_scores(pipeline("logistic", check["params"], card["scaler"], seed), sig.X, y, splits)
    if not np.allclose(got, check["per_fold"]):
        sys.exit(f"{name}: folds differ from train's (logistic {got} vs card {check['per_fold']})")
    rows = []

    def add(features_name: str, model: str, d: int, folds_mean: float, x: NDArray[np.float64],
            estimator: Any, select_s: float | None) -> None:  # fmt: skip
        row = {"set": name, "features": features_name, "model": model, "n_features": d,
               "train_folds": folds_mean, "select_s": select_s,
               **other_scores(estimator, x, y, groups, seed)}  # fmt: skip
        rows.append(row)
        print(f"  {features_name:22s} {model:28s} d={d:5d} train folds {folds_mean:.3f} "
              f"GroupKFold {row['groupkfold']:.3f} stratified {row['stratified']:.3f}",
              file=sys.stderr)  # fmt: skip

    for model, cand in by_model.items():
        add("signal-window", model, sig.X.shape[1], cand["mean"], sig.X,
            pipeline(model, cand["params"], card["scaler"], seed), cand["time_s"])  # fmt: skip
    # the CLI's row: the chosen model at the card's parameters (its portfolio row's scores)
    same = next(r for r in rows if r["model"] == card["model"])
    if by_model[card["model"]]["params"] != card["params"]:
        sys.exit(f"{name}: the card's parameters are not its auto candidate's")
    rows.insert(0, {**same, "model": f"CLI: train --model auto → {card['model']}",
                    "train_folds": card["cv"]["mean"], "select_s": card["fit_time_s"]})  # fmt: skip
    if args.minirocket:
        mr_card, mr_oof, _ = train_cli(features, "minirocket", spec["modalities"], "ridge",
                                       models_dir, seed)  # fmt: skip
        mr = join_tables([tables[f"minirocket@{m}"] for m in spec["modalities"]])
        mr = aligned(mr, mr_oof)
        if not np.array_equal(mr.keys["sample_id"], sig.keys["sample_id"]):
            sys.exit(f"{name}: minirocket's rows differ from signal-window's")
        add("minirocket", "ridge", mr.X.shape[1], mr_card["cv"]["mean"], mr.X,
            pipeline("ridge", mr_card["params"], mr_card["scaler"], seed),
            mr_card["fit_time_s"])  # fmt: skip
    for fft in (False, True):
        x = baseline_matrix(captures, sig, spec["modalities"], fft=fft)
        model = baseline_svc()
        add(
            "baseline moments" + ("+fft" if fft else ""),
            "svm-rbf C=10 (baseline.py)",
            x.shape[1],
            float(np.mean(fold_scores(model, x, y, splits))),
            x,
            model,
            None,
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=HERE.parent.parent / "shared" / "realterrain")
    parser.add_argument("--work", type=Path, default=HERE / "out" / "real")
    parser.add_argument("--sets", default="vulpi,hapmat")
    parser.add_argument("--minirocket", action="store_true",
                        help="Also minirocket@each modality → train --model ridge.")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    start, load0 = time.perf_counter(), os.getloadavg()
    results = [row for name in args.sets.split(",") for row in run_set(name, args)]
    load1 = os.getloadavg()
    columns = ["set", "features", "model", "d", "train folds", "GroupKFold", "stratified",
               "select s", "fit s"]  # fmt: skip
    print("| " + " | ".join(columns) + " |\n" + "|---" * len(columns) + "|")
    for r in results:
        select_s = "" if r["select_s"] is None else f"{r['select_s']:.1f}"
        print(f"| {r['set']} | {r['features']} | {r['model']} | {r['n_features']} | "
              f"{r['train_folds']:.3f} | {r['groupkfold']:.3f} | {r['stratified']:.3f} | "
              f"{select_s} | {r['fit_s']:.2f} |")  # fmt: skip
    print(
        f"\n{len(os.sched_getaffinity(0))} cores; load average (1, 5, 15 min) "
        f"{' '.join(f'{v:.1f}' for v in load0)} at start, "
        f"{' '.join(f'{v:.1f}' for v in load1)} at end; {time.perf_counter() - start:.0f} s"
    )
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
