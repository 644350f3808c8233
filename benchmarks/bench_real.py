#!/usr/bin/env python3
"""Real terrain data: terrainctl's extractors × models beside the moments+SVM baseline, one run.

For each real set of ``../shared/realterrain`` (vulpi: wheeled robot, IMU 50 Hz + wheel
joints 15 Hz, 1.7 s windows; hapmat: hand-held IMU stick, 100 Hz, 2 s windows; both
non-overlapping, as that README), terrainctl's side is the CLI: ``python -m terrainctl
ingest`` then ``features --modality ... --window W`` (and ``--extractor`` for the others);
its tables are joined on ``sample_id`` (early fusion, as ``train`` does). The baseline of
``realterrain/baseline.py`` (per-channel mean, std, skew, Pearson kurtosis, optionally
plus |rfft| bins 1.., → StandardScaler → SVC(RBF, C = 10, gamma = scale)) is
re-implemented here on the *same* windows (their t_start_ns / t_end_ns), read from the
same captures.

Scores: accuracy pooled over folds of GroupKFold(5) by run (the honest number) and of
StratifiedKFold(5, shuffle, seed 0) over windows (leaky: windows of one run on both
sides; the number papers publish). ``fit s`` is the median wall time of one fit on all
windows (3 repeats). vulpi's DIRT_ROAD has a single run, so it is dropped (grouped CV
cannot score it). Models: see :func:`models`. MiniRocket's transform is fitted without
labels on all windows (as ``features`` does without a train split), its ridge per fold.

Usage: python benchmarks/bench_real.py [--data ../shared/realterrain] [--work DIR]
       [--sets vulpi,hapmat] [--models svm-rbf,...] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from terrainctl.io.capture_reader import read_recording, read_recordings
from terrainctl.io.feature_tables import FeatureTable, join_tables, read_feature_table

HERE = Path(__file__).resolve().parent
SETS: dict[str, dict[str, Any]] = {
    "vulpi": {"window": 1.7, "modalities": ["imu", "joints"], "drop": ["DIRT_ROAD"]},
    "hapmat": {"window": 2.0, "modalities": ["imu"], "drop": []},
}
# feature sets: name → (table stems, extra `features` arguments)
FEATURE_SETS: dict[str, list[str]] = {
    "signal-window": ["signal-window@{m}"],
}


def cli(*args: str) -> None:
    """``python -m terrainctl ARGS`` with this checkout's sources first; fail loudly."""
    env = {**os.environ, "PYTHONPATH": str(HERE.parent / "src")}
    done = subprocess.run([sys.executable, "-m", "terrainctl", *args], env=env,
                          capture_output=True, text=True, check=False)  # fmt: skip
    if done.returncode != 0:
        sys.exit(f"terrainctl {' '.join(args)} failed ({done.returncode}): {done.stderr.strip()}")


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


def models(names: list[str], seed: int) -> dict[str, Any]:
    """terrainctl's model pipelines (``terrainctl.models``) at fixed parameters: svm-rbf at
    the baseline's C = 10, gamma = scale (so the rows differ by their features only); a
    name terrainctl does not have yet is the scikit-learn estimator of that name."""
    from sklearn.ensemble import ExtraTreesClassifier, HistGradientBoostingClassifier
    from sklearn.linear_model import RidgeClassifierCV
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    from terrainctl.models import MODELS, build_pipeline

    fallback = {
        "extra-trees": lambda: ExtraTreesClassifier(500, random_state=seed, n_jobs=-1),
        "hgb": lambda: HistGradientBoostingClassifier(random_state=seed),
        "ridge": lambda: make_pipeline(StandardScaler(), RidgeClassifierCV(np.logspace(-3, 3, 10))),
    }
    out = {}
    for name in names:
        if name in MODELS and name != "ridge":
            pipe = build_pipeline(MODELS[name], scaler="standard", seed=seed)
            if name == "svm-rbf":
                pipe.set_params(clf__C=10.0, clf__gamma="scale")
            out[name] = pipe
        else:
            out[name] = fallback[name]()
    return out


def score(model: Any, x: NDArray[np.float64], y: NDArray[Any], groups: NDArray[Any],
          seed: int) -> dict[str, float]:  # fmt: skip
    from sklearn.base import clone
    from sklearn.model_selection import GroupKFold, StratifiedKFold, cross_val_predict

    out = {}
    folds = {"grouped": GroupKFold(5),
             "stratified": StratifiedKFold(5, shuffle=True, random_state=seed)}  # fmt: skip
    for key, cv in folds.items():
        pred = cross_val_predict(clone(model), x, y, cv=cv,
                                 groups=groups if key == "grouped" else None)  # fmt: skip
        out[key] = float(np.mean(pred == y))
    times = []
    for _ in range(3):
        start = time.perf_counter()
        clone(model).fit(x, y)
        times.append(time.perf_counter() - start)
    out["fit_s"] = statistics.median(times)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=HERE.parent.parent / "shared" / "realterrain")
    parser.add_argument("--work", type=Path, default=HERE / "out" / "real")
    parser.add_argument("--sets", default="vulpi,hapmat")
    parser.add_argument("--models", default="svm-rbf,logistic,extra-trees")  # also: hgb
    parser.add_argument("--minirocket", action="store_true", help="Also the minirocket extractor.")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    results = []
    for name in args.sets.split(","):
        spec = SETS[name]
        features = prepare(name, args.data, args.work, args.minirocket)
        captures = args.work / name / "captures"
        tables = {p.stem: read_feature_table(p) for p in sorted(features.glob("*.parquet"))}
        sig = join_tables([tables[f"signal-window@{m}"] for m in spec["modalities"]])
        keep = ~np.isin(sig.keys["label"], spec["drop"])
        sig = sig.take(np.flatnonzero(keep))
        y, groups = sig.keys["label"].astype(str), sig.keys["group"].astype(str)
        candidates: dict[str, NDArray[np.float64]] = {
            "baseline moments": baseline_matrix(captures, sig, spec["modalities"], fft=False),
            "baseline moments+fft": baseline_matrix(captures, sig, spec["modalities"], fft=True),
            "signal-window": sig.X,
        }
        if args.minirocket:
            mr = join_tables([tables[f"minirocket@{m}"] for m in spec["modalities"]])
            index = {s: i for i, s in enumerate(mr.keys["sample_id"])}
            candidates["minirocket"] = mr.X[[index[s] for s in sig.keys["sample_id"]]]
        print(f"{name}: {len(y)} windows, {len(set(groups))} runs, {len(set(y))} classes "
              f"(dropped: {', '.join(spec['drop']) or 'none'})", file=sys.stderr)  # fmt: skip
        for features_name, x in candidates.items():
            names = ["svm-rbf"] if features_name.startswith("baseline") else args.models.split(",")
            if features_name == "minirocket":
                names = ["ridge"]
            for model_name, model in models(names, args.seed).items():
                got = score(model, x, y, groups, args.seed)
                row = {"set": name, "features": features_name, "model": model_name,
                       "n_features": x.shape[1], **got}  # fmt: skip
                results.append(row)
                print(f"  {features_name:24s} {model_name:12s} d={x.shape[1]:4d} "
                      f"grouped {got['grouped']:.3f} stratified {got['stratified']:.3f} "
                      f"fit {got['fit_s']:.2f} s", file=sys.stderr)  # fmt: skip
    header = "| set | features | model | d | grouped | stratified | fit s |"
    print(header + "\n|---|---|---|---|---|---|---|")
    for r in results:
        print(f"| {r['set']} | {r['features']} | {r['model']} | {r['n_features']} | "
              f"{r['grouped']:.3f} | {r['stratified']:.3f} | {r['fit_s']:.2f} |")  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
