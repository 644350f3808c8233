"""How hard is preset ``bounce5`` to classify with seed 001's pipeline? And its energy table.

For every run of the preset (generated in memory with :func:`bounce5.run_recording`, the same
arrays the log files hold) the paper's pipeline, :mod:`terrainctl.features.bounce`
(``track_markers``, ``roll_bounce``, ``cycle_features``), is applied to the camera images:

1. find the two markers in the first frame (Otsu threshold, the two largest blobs) and track
   them with SSD template matching (``cv2.matchTemplate`` TM_SQDIFF in a window around the
   last position, parabolic sub-pixel peak, template refreshed every ``REFRESH`` frames);
2. roll φ from the angle of the feature line (Eq. 1) minus its run mean (Eq. 2); the line
   centre relative to the image centre (Eq. 3) rotated by −φ̂ (Eq. 4); bounce
   θ = −arctan(y / f) (Eq. 5), f and the image centre from the CameraInfo;
3. cut θ into gait cycles at the ``cycle_start`` / ``cycle_end`` events, remove each cycle's
   least-squares line (Eq. 6), low-pass it (4th-order Butterworth, zero phase, ``CUTOFF_HZ``);
4. features per cycle: FFT-all = |FFT| of bins 1..15 (bin 0 is ~0 after Eq. 6) divided by the
   cycle length; Raw = the cycle resampled to 20 points.

Classifiers (scikit-learn): QDA, LDA, RBF-SVM (standardised), each on FFT-all and Raw, scored by
per-cycle accuracy on held-out data, 50/50 splits repeated ``--splits`` times: *grouped* (whole
runs held out, GroupShuffleSplit) and, for comparison with the paper's protocol, *random*
(cycles split at random, so cycles of one run land on both sides). Also: 3-cycle decisions
(sum of QDA log posteriors over 3 consecutive cycles of a held-out run), and the energy table
(Eqs. 7-8: E = V·Σ i / f over three cycles, J/cm) beside seed 001 Table V.

``--truth`` skips images and tracking and uses the simulated pitch at the camera frames
(an upper bound that shows what the camera and tracker cost).

Run: ``.venv/bin/python benchmarks/calibrate_bounce5.py [--scale paper] [--runs N]
[--seed 0] [--splits 20] [--jobs 2] [--truth]``
"""

from __future__ import annotations

import argparse
import sys
import time
from multiprocessing import Pool
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis, QuadraticDiscriminantAnalysis
from sklearn.model_selection import GroupShuffleSplit, ShuffleSplit
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
from terrainctl.features.bounce import cycle_features, roll_bounce, track_markers
from terrainctl.synthetic import bounce5

CUTOFF_HZ = 5.0
N_FFT = 15
N_RAW = 20
REFRESH = 15
SEARCH_PX = 20
# seed 001 Table V: energy J over three cycles and J/cm, per gait (S1 = gait_a, S2 = gait_b)
PAPER_TABLE_V = {
    "carpet": ((63.6, 3.70), (71.9, 1.43)),
    "woodchips": ((62.4, 2.12), (75.4, 3.57)),
    "foam": ((63.7, 1.76), (90.3, 1.59)),
}
PAPER_QDA_FFT = "Table II, QDA FFT-all: total 83, carpet 96, BB 89, chip 70, foam 92, rock 67"


def one_run(job: tuple[int, str, str, str, int, bool]) -> dict[str, Any]:
    """Features, labels and energy of one run."""
    seed, scale, terrain, gait, run, truth = job
    n_cycles = bounce5.SCALE_CYCLES[scale][1]
    if truth:
        motion = bounce5.run_motion(seed, terrain, gait, run, n_cycles)
        step = int(bounce5.SIM_HZ / bounce5.CAMERA_HZ)
        theta, roll = motion.pitch[::step], motion.roll[::step]
        t_ns = np.round(motion.t_s[::step] * 1e9).astype(np.int64)
        edges = np.round(motion.cycle_s * 1e9).astype(np.int64)
        cycles = np.stack([edges[:-1], edges[1:]], axis=1)
        energy, distance = np.nan, float(motion.x_m[-1])
    else:
        rec, _ = bounce5.run_recording(seed, scale, terrain, gait, run)
        s = {st.topic: st for st in rec.streams}
        img, k = s["/camera/image"], s["/camera/camera_info"].fields["k"]
        t_ns = img.t_ns
        ev = s["/gait/events"]
        starts = {int(i): int(t) for e, i, t in
                  zip(ev.fields["event"], ev.fields["index"], ev.t_ns, strict=True)
                  if e == "cycle_start"}  # fmt: skip
        ends = {int(i): int(t) for e, i, t in
                zip(ev.fields["event"], ev.fields["index"], ev.t_ns, strict=True)
                if e == "cycle_end"}  # fmt: skip
        cycles = np.array([(starts[i], ends[i]) for i in sorted(starts)], dtype=np.int64)
        points = track_markers(img.fields["data"], search_px=SEARCH_PX, refresh=REFRESH)
        roll, theta = roll_bounce(points, fx=float(k[0]), fy=float(k[4]), cx=float(k[2]),
                                  cy=float(k[5]))  # fmt: skip
        mot = s["/motors"]
        inside = (mot.t_ns >= cycles[0, 0]) & (mot.t_ns < cycles[-1, 1])
        current = mot.fields["effort"][inside].sum(axis=1)
        energy = float(rec.params["voltage_v"]) * current.sum() / bounce5.MOTOR_HZ  # Eq. 7
        distance = float(rec.params["distance_cm"]) / 100.0
    feats = cycle_features(theta, roll, t_ns, cycles, raw_points=N_RAW, fft_bins=N_FFT,
                           lowpass_hz=CUTOFF_HZ, rate_hz=bounce5.CAMERA_HZ)  # fmt: skip
    if not feats["valid"].all():
        msg = f"{terrain}-{gait}-{run}: cycles of {feats['frames'].tolist()} frames, some invalid"
        raise RuntimeError(msg)
    fft, raw, bounds = feats["fft_all"], feats["raw"], cycles
    return {"terrain": terrain, "gait": gait, "run": f"{terrain}-{gait}-{run}", "fft": fft,
            "raw": raw, "energy": energy, "distance": distance, "cycles": len(bounds)}  # fmt: skip


def _classifiers() -> dict[str, Any]:
    return {
        "QDA": make_pipeline(StandardScaler(), QuadraticDiscriminantAnalysis(reg_param=0.01)),
        "LDA": LinearDiscriminantAnalysis(),
        "SVM-RBF": make_pipeline(StandardScaler(), SVC(C=10.0, gamma="scale")),
    }


def evaluate(x: np.ndarray, y: np.ndarray, groups: np.ndarray, splits: int, grouped: bool,
             names: list[str]) -> dict[str, tuple[float, float, list[float]]]:  # fmt: skip
    """Mean and std of held-out per-cycle accuracy, and mean per-class recall, per classifier."""
    splitter = (GroupShuffleSplit(splits, test_size=0.5, random_state=0) if grouped
                else ShuffleSplit(splits, test_size=0.5, random_state=0))  # fmt: skip
    scores: dict[str, list[float]] = {k: [] for k in _classifiers()}
    recalls: dict[str, list[list[float]]] = {k: [] for k in _classifiers()}
    for train, test in splitter.split(x, y, groups if grouped else None):
        if any(len(set(groups[train][y[train] == c])) < 2 for c in names):
            continue  # a class with fewer than two training runs (only with few --runs)
        for name, clf in _classifiers().items():
            pred = clf.fit(x[train], y[train]).predict(x[test])
            scores[name].append(float(np.mean(pred == y[test])))
            recalls[name].append([float(np.mean(pred[y[test] == c] == c)) for c in names])
    return {k: (float(np.mean(v)), float(np.std(v)), list(np.mean(recalls[k], axis=0)))
            for k, v in scores.items()}  # fmt: skip


def multi_cycle(rows: list[dict[str, Any]], names: list[str], splits: int, n: int = 3) -> float:
    """Accuracy of n-cycle decisions: summed QDA log posteriors of n consecutive cycles."""
    x = np.vstack([r["fft"] for r in rows])
    y = np.concatenate([[r["terrain"]] * len(r["fft"]) for r in rows])
    g = np.concatenate([[r["run"]] * len(r["fft"]) for r in rows])
    accs = []
    for train, _ in GroupShuffleSplit(splits, test_size=0.5, random_state=0).split(x, y, g):
        clf = _classifiers()["QDA"].fit(x[train], y[train])
        held = set(g) - set(g[train])
        for r in rows:
            if r["run"] not in held:
                continue
            logp = clf.predict_log_proba(r["fft"])
            for k in range(0, len(logp) - n + 1, n):
                accs.append(clf.classes_[np.argmax(logp[k : k + n].sum(0))] == r["terrain"])
    return float(np.mean(accs))


def _short(label: str) -> str:
    """``woodchips/gait_a`` → ``woodc/a``."""
    terrain, _, gait = label.partition("/")
    return terrain[:5] + ("/" + gait[-1] if gait else "")


def report(rows: list[dict[str, Any]], splits: int) -> None:
    names = list(bounce5.TERRAINS)
    print(f"paper {PAPER_QDA_FFT}")
    for title, subset, label in [
        ("gait_a only, 5 terrains (Tables I-III)", ["gait_a"], "terrain"),
        ("gait_b only, 5 terrains", ["gait_b"], "terrain"),
        ("both gaits, 5 terrains (Table IV: QDA 78)", ["gait_a", "gait_b"], "terrain"),
        ("both gaits, 10 terrain-gait classes (Table IV: QDA 82)", ["gait_a", "gait_b"], "pair"),
    ]:
        sel = [r for r in rows if r["gait"] in subset]
        if not sel:
            continue
        lab = [r["terrain"] if label == "terrain" else f"{r['terrain']}/{r['gait']}" for r in sel]
        classes = sorted(set(lab), key=lambda c: (names.index(c.split("/")[0]), c))
        y = np.concatenate([[c] * len(r["fft"]) for c, r in zip(lab, sel, strict=True)])
        g = np.concatenate([[r["run"]] * len(r["fft"]) for r in sel])
        print(f"\n{title}: {len(y)} cycles, {len(set(g))} runs")
        for feat in ("fft", "raw"):
            x = np.vstack([r[feat] for r in sel])
            for grouped in (True, False):
                res = evaluate(x, y, g, splits, grouped, classes)
                how = "runs held out" if grouped else "random cycles"
                for clf, (mean, std, rec) in res.items():
                    pairs = zip(classes, rec, strict=True)
                    per = " ".join(f"{_short(c)} {100 * v:3.0f}" for c, v in pairs)
                    print(f"  {feat.upper():4s} {clf:8s} {how:14s} {100 * mean:5.1f} ± "
                          f"{100 * std:4.1f} | {per}")  # fmt: skip
        if label == "terrain":
            acc3 = 100 * multi_cycle(sel, names, splits)
            print(f"  FFT  QDA 3-cycle decisions, runs held out: {acc3:.1f}"
                  "  (paper meta-classifier over 3 cycles: 90)")  # fmt: skip
    print("\nenergy over three cycles (Eq. 7) and J/cm (Eq. 8), mean over runs; paper Table V")
    for terrain in names:
        for gi, gait in enumerate(bounce5.GAITS):
            sel = [r for r in rows if r["terrain"] == terrain and r["gait"] == gait]
            if not sel or np.isnan(sel[0]["energy"]):
                continue
            e3 = np.mean([3 * r["energy"] / r["cycles"] for r in sel])
            jcm = np.mean([r["energy"] / (100 * r["distance"]) for r in sel])
            paper = PAPER_TABLE_V.get(terrain)
            ref = f"paper {paper[gi][0]:5.1f} J {paper[gi][1]:4.2f} J/cm" if paper else ""
            print(f"  {terrain:9s} {gait}: {e3:5.1f} J {jcm:4.2f} J/cm  {ref}")


def save(path: Path, rows: list[dict[str, Any]]) -> None:
    """Features and energies of every run as one .npz (no pickle)."""
    names = {k: np.array([r[k] for r in rows]) for k in ("terrain", "gait", "run")}
    values = {k: np.array([r[k] for r in rows], dtype=float) for k in ("energy", "distance")}
    features = {k: np.vstack([r[k] for r in rows]) for k in ("fft", "raw")}
    np.savez(path, cycles=np.array([r["cycles"] for r in rows]), **names, **values, **features)


def load(path: Path) -> list[dict[str, Any]]:
    """Rows written by :func:`save`."""
    z = np.load(path)
    ends = np.cumsum(z["cycles"])
    rows = []
    for i, end in enumerate(ends):
        cut = slice(end - z["cycles"][i], end)
        rows.append({"terrain": str(z["terrain"][i]), "gait": str(z["gait"][i]),
                     "run": str(z["run"][i]), "energy": float(z["energy"][i]),
                     "distance": float(z["distance"][i]), "cycles": int(z["cycles"][i]),
                     "fft": z["fft"][cut], "raw": z["raw"][cut]})  # fmt: skip
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", default="paper", choices=["paper", "small"])
    ap.add_argument("--runs", type=int, default=None, help="runs per terrain × gait (default all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--splits", type=int, default=20)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--truth", action="store_true", help="simulated pitch instead of images")
    ap.add_argument("--save", type=Path, help="also write the per-cycle features to this .npz")
    ap.add_argument("--load", type=Path, help="report on features saved by --save")
    args = ap.parse_args()
    if args.load:
        report(load(args.load), args.splits)
        return 0
    cycles, per_run = bounce5.SCALE_CYCLES[args.scale]
    runs = args.runs if args.runs is not None else cycles // per_run
    jobs = [(args.seed, args.scale, t, g, r, args.truth)
            for t in bounce5.TERRAINS for g in bounce5.GAITS for r in range(runs)]  # fmt: skip
    start = time.perf_counter()
    with Pool(args.jobs) as pool:
        rows = pool.map(one_run, jobs, chunksize=1)
    print(f"bounce5 seed {args.seed} scale {args.scale}: {len(jobs)} runs, "
          f"{sum(r['cycles'] for r in rows)} cycles, {'truth' if args.truth else 'camera'} "
          f"bounce, {time.perf_counter() - start:.0f} s")  # fmt: skip
    if args.save:
        save(args.save, rows)
    report(rows, args.splits)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
