"""Calibrate preset ``hybrid5`` against seed 002 (Saudabayev et al. 2015), Tables 2-4.

Generates the preset's scans in memory (no files), runs the paper's pipeline with a plain
numpy implementation, and prints per-frame test accuracies:

1. optional Eq. 4 filter: D_filt = Σ₃ₓ₃ D·C / Σ₃ₓ₃ C (zero padding at the border; 0 where
   the 3×3 confidence sum is 0);
2. quadtree features of depth in mm (invalid pixels count as 0, as the sensor wrote them):
   min, max, mean, std of every region of levels 1..L (L = 2, 3, 4, 5 → 20, 84, 340, 1364);
3. [0, 1] min-max scaling fitted on the training set;
4. LDA (sklearn, svd solver) and a linear SVM (``SVC(kernel="linear")``: LIBSVM defaults,
   one-vs-one, as in the paper), trained on ``train``, tested on ``test`` (other scenes);
5. the majority-voting filter (Table 4) on the ``vote`` set with the level-3 filtered SVM:
   a causal window of the last w decisions; a class with ≥ 50 % of the votes is the
   decision, otherwise the previous decision stays.

Measured (paper scale, 3 × 9000 frames, SVC; test accuracy %, levels 2 / 3 / 4 / 5)::

                  seed 0                    seed 1                    paper (Table 2)
    unfilt. LDA   75.6 89.0 88.2 89.5       80.4 90.2 90.0 89.6       70.2 93.0 94.6 92.7
    unfilt. SVM   90.5 94.9 96.2 95.7       90.7 96.4 98.7 98.9       77.7 90.9 95.3 96.3
    filt.   LDA   86.2 92.8 91.8 90.0       88.9 91.9 91.4 92.2       83.5 94.8 96.7 95.1
    filt.   SVM   94.4 96.9 96.6 96.5       94.7 96.5 97.4 97.5       92.8 97.0 98.1 98.5

Level-3 filtered SVM per class (seed 0 / 1): level ground 99.8 / 99.9, nontraversable
94.0 / 100, stair down 99.8 / 99.6, stair up 98.5 / 99.9, uneven 92.2 / 83.2 (uneven goes
to level ground and stair down; paper: 90.6, to level ground and stair up). Vote set,
w = 1 → 13: 98.5 → 98.6 / 93.6 → 94.0 (paper 95.1 → 96.4). Errors come in whole scans
(a scene unlike the training scenes) more than in single frames, so voting gains little.

Run::

    .venv/bin/python benchmarks/calibrate_hybrid5.py                  # paper scale: 3 × 9000 frames
    .venv/bin/python benchmarks/calibrate_hybrid5.py --stride 6       # quicker: every 6th frame
    .venv/bin/python benchmarks/calibrate_hybrid5.py --scale small    # the small preset (64×48)
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.metrics import confusion_matrix
from sklearn.preprocessing import MinMaxScaler
from sklearn.svm import SVC, LinearSVC

from terrainctl.features.depth import confidence_filter_frames, quadtree_features
from terrainctl.synthetic.hybrid5 import CLASSES, ScanSpec, plan, scan

LEVELS = (2, 3, 4, 5)
PAPER = {  # seed 002 Table 2, per-frame test accuracy (%)
    ("unfiltered", "LDA"): (70.16, 92.99, 94.57, 92.72),
    ("unfiltered", "SVM"): (77.65, 90.86, 95.27, 96.32),
    ("filtered", "LDA"): (83.46, 94.78, 96.71, 95.12),
    ("filtered", "SVM"): (92.78, 97.02, 98.13, 98.46),
}


def eq4(depth: NDArray[np.uint16], conf: NDArray[np.uint16]) -> NDArray[np.float32]:
    """Seed 002 Eq. 4 on (n, H, W) frames, with the product extractor's filter."""
    return confidence_filter_frames(depth.astype(np.float32), conf)[0]


def quadtree(img: NDArray[Any], level: int) -> NDArray[np.float32]:
    """(n, H, W) → min, max, mean, std of every region of levels 1..level (product code)."""
    return quadtree_features(img, level=level).astype(np.float32)


def features(
    job: tuple[int, int, ScanSpec],
) -> tuple[ScanSpec, NDArray[np.float32], NDArray[np.float32]]:
    """Level-5 features of one scan, unfiltered and filtered (levels 2-4 are prefixes)."""
    seed, stride, sp = job
    depth, conf, _ = scan(seed, sp.cls, sp.scene, 0, sp.frames, sp.binning, stride)
    top = max(LEVELS)
    return sp, quadtree(depth, top), quadtree(eq4(depth, conf), top)


def n_features(level: int) -> int:
    return int(4 * sum(4 ** (k - 1) for k in range(1, level + 1)))


def vote(pred: NDArray[np.int64], window: int) -> NDArray[np.int64]:
    """Causal majority filter over one scan's decisions."""
    out = np.empty_like(pred)
    current = pred[0]
    for i in range(len(pred)):
        counts = np.bincount(pred[max(0, i - window + 1) : i + 1], minlength=len(CLASSES))
        if counts.max() * 2 >= min(window, i + 1):
            current = int(np.argmax(counts))
        out[i] = current
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", default="paper", choices=["paper", "small"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--stride", type=int, default=1, help="use every k-th frame of each scan")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--svm", default="svc", choices=["svc", "linearsvc"])
    ap.add_argument("--levels", default="2,3,4,5")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--per-scan", action="store_true", help="print each test scan's accuracy")
    args = ap.parse_args()
    levels = [int(x) for x in args.levels.split(",")]
    specs, _ = plan(args.scale)
    t0 = time.perf_counter()
    data: dict[str, dict[str, list[Any]]] = {}
    with ProcessPoolExecutor(args.jobs) as pool:
        for sp, unf, filt in pool.map(features, [(args.seed, args.stride, sp) for sp in specs]):
            d = data.setdefault(sp.split, {"unfiltered": [], "filtered": [], "y": [], "scan": []})
            d["unfiltered"].append(unf)
            d["filtered"].append(filt)
            d["y"].append(np.full(len(unf), sp.cls))
            d["scan"].append(np.full(len(unf), len(d["scan"])))
            d.setdefault("groups", []).append(sp.group)
    groups = {s: d.pop("groups") for s, d in data.items()}
    arr = {s: {k: np.concatenate(v) for k, v in d.items()} for s, d in data.items()}
    print(f"generated {sum(len(a['y']) for a in arr.values())} frames in "
          f"{time.perf_counter() - t0:.0f} s ({args.scale}, seed {args.seed}); "
          + ", ".join(f"{s}: {len(a['y'])}" for s, a in arr.items()))  # fmt: skip
    results: dict[str, Any] = {}
    models: dict[tuple[str, str, int], Any] = {}
    print(f"\n{'accuracy %':<18}" + "".join(f"{f'L{lv} ({n_features(lv)})':>13}" for lv in levels))
    for variant in ("unfiltered", "filtered"):
        for name in ("LDA", "SVM"):
            row = []
            for lv in levels:
                k = n_features(lv)
                scaler = MinMaxScaler().fit(arr["train"][variant][:, :k])
                x_tr = scaler.transform(arr["train"][variant][:, :k])
                x_te = scaler.transform(arr["test"][variant][:, :k])
                if name == "LDA":
                    clf: Any = LinearDiscriminantAnalysis()
                elif args.svm == "svc":
                    clf = SVC(kernel="linear")
                else:
                    clf = LinearSVC(dual="auto", max_iter=5000)
                clf.fit(x_tr, arr["train"]["y"])
                acc = float((clf.predict(x_te) == arr["test"]["y"]).mean() * 100)
                row.append(acc)
                models[(variant, name, lv)] = (scaler, clf)
                results[f"{variant}/{name}/L{lv}"] = acc
            paper = " ".join(f"{PAPER[(variant, name)][LEVELS.index(lv)]:.1f}" for lv in levels)
            print(f"{variant[:5] + ' ' + name:<18}" + "".join(f"{a:>13.1f}" for a in row)
                  + "   paper: " + paper)  # fmt: skip
    if 3 in levels:
        scaler, clf = models[("filtered", "SVM", 3)]
        pred = clf.predict(scaler.transform(arr["test"]["filtered"][:, : n_features(3)]))
        cm = confusion_matrix(arr["test"]["y"], pred, labels=range(len(CLASSES)))
        print("\nconfusion, filtered level-3 SVM on test (rows: actual, cols: predicted)")
        print(f"{'':<16}" + "".join(f"{c[:10]:>11}" for c in CLASSES))
        for i, c in enumerate(CLASSES):
            print(
                f"{c:<16}"
                + "".join(f"{v:>11d}" for v in cm[i])
                + f"   {cm[i, i] / cm[i].sum() * 100:5.1f} %"
            )
        results["confusion_L3_filtered_SVM"] = cm.tolist()
        if args.per_scan:
            for k, group in enumerate(groups["test"]):
                sel = arr["test"]["scan"] == k
                hist = np.bincount(pred[sel], minlength=len(CLASSES))
                acc = (pred[sel] == arr["test"]["y"][sel]).mean() * 100
                print(f"  {group}: {acc:5.1f} %", dict(zip(CLASSES, hist.tolist(), strict=True)))
        if "vote" in arr:
            v = arr["vote"]
            raw = clf.predict(scaler.transform(v["filtered"][:, : n_features(3)]))
            line = []
            for w in (1, 3, 5, 7, 13, 25):
                out = np.concatenate([vote(raw[v["scan"] == s], w) for s in np.unique(v["scan"])])
                y = np.concatenate([v["y"][v["scan"] == s] for s in np.unique(v["scan"])])
                acc = float((out == y).mean() * 100)
                results[f"vote/{w}"] = acc
                line.append(f"w={w}: {acc:.1f}")
            print(
                "\nvote set, majority filter (paper Table 4: 95.1 at w=1 → 96.4 at 13):",
                ", ".join(line),
            )
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
