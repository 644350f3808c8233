"""Does seed 001's HMM meta-classifier beat its parts on the bounce5 world? (issue 15)

The bounce5 world's true pitch at the camera frames (``--truth`` of calibrate_bounce5.py: no
images, no tracking) is cut into gait cycles and mapped to the FFT-seg (8 × 5) and FFT-all
(15) spaces. The last ``--test-runs`` runs of every terrain and gait are held out. Printed,
one decision per cycle and one per 3 consecutive cycles of a held-out run (the product of
the probabilities): QDA on each space at each regularisation, each segment's QDA alone,
``hmm-meta`` (``topology="cycle"``, the default) and ``topology="ergodic"``, through the
same scaler → classifier pipelines ``terrainctl train`` fits.

Run: ``.venv/bin/python benchmarks/bounce5_hmm_meta.py [--runs 20] [--cycles 10]
[--test-runs 6] [--seed 0] [--scaler minmax] [--topology cycle ergodic]``
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from terrainctl.core.models import MODELS, build_pipeline
from terrainctl.features.bounce import cycle_features
from terrainctl.synthetic import bounce5


def cycles(seed: int, runs: int, n_cycles: int) -> dict[str, np.ndarray]:
    out: dict[str, list[object]] = {"fft_seg": [], "fft_all": [], "run": [], "label": []}
    step = int(bounce5.SIM_HZ / bounce5.CAMERA_HZ)
    for terrain in bounce5.TERRAINS:
        for gait in bounce5.GAITS:
            for run in range(runs):
                m = bounce5.run_motion(seed, terrain, gait, run, n_cycles)
                t_ns = np.round(m.t_s[::step] * 1e9).astype(np.int64)
                edges = np.round(m.cycle_s * 1e9).astype(np.int64)
                f = cycle_features(
                    m.pitch[::step], m.roll[::step], t_ns,
                    np.stack([edges[:-1], edges[1:]], axis=1), rate_hz=bounce5.CAMERA_HZ,
                )  # fmt: skip
                out["fft_seg"].append(f["fft_seg"])
                out["fft_all"].append(f["fft_all"])
                out["run"] += [run] * n_cycles
                out["label"] += [f"{terrain}|{gait}|{run}"] * n_cycles
    arrays = {k: np.vstack(v) if k.startswith("fft") else np.array(v) for k, v in out.items()}
    arrays["recording"] = arrays["label"]
    arrays["label"] = np.array([s.split("|")[0] for s in arrays["recording"]])
    return arrays


def rates(proba: np.ndarray, classes: np.ndarray, y: np.ndarray, rec: np.ndarray) -> str:
    one = float(np.mean(classes[proba.argmax(axis=1)] == y))
    log_p, three = np.log(np.clip(proba, 1e-300, None)), []
    for r in dict.fromkeys(rec):
        rows = np.flatnonzero(rec == r)
        for s in range(0, len(rows) - 2, 3):
            w = rows[s : s + 3]
            three.append(classes[log_p[w].sum(axis=0).argmax()] == y[w[0]])
    return f"{one:7.3f} {float(np.mean(three)):9.3f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--cycles", type=int, default=10)
    parser.add_argument("--test-runs", type=int, default=6)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scaler", default="minmax")
    parser.add_argument("--topology", nargs="+", default=["cycle", "ergodic"])
    args = parser.parse_args()
    warnings.filterwarnings("ignore")
    d = cycles(args.seed, args.runs, args.cycles)
    test = d["run"] >= args.runs - args.test_runs
    y, rec = d["label"], d["recording"]
    print(f"{len(y)} cycles, {int(test.sum())} held out (runs >= {args.runs - args.test_runs})")
    print(f"{'classifier':44s} 1 cycle  3 cycles")
    for space in ("fft_all", "fft_seg"):
        for reg in (0.0, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1):
            qda = build_pipeline(MODELS["qda"], scaler=args.scaler, seed=0)
            try:
                qda.set_params(clf__reg_param=reg).fit(d[space][~test], y[~test])
            except (ValueError, np.linalg.LinAlgError):
                print(f"qda {space} reg_param {reg:g}: cannot fit")
                continue
            p = qda.predict_proba(d[space][test])
            print(
                f"{'qda ' + space + ' reg_param ' + format(reg, 'g'):44s}",
                rates(p, qda.classes_, y[test], rec[test]),
            )
    for topology in args.topology:
        t0 = time.perf_counter()
        meta = build_pipeline(MODELS["hmm-meta"], scaler=args.scaler, seed=0)
        meta.set_params(clf__topology=topology).fit(d["fft_seg"][~test], y[~test])
        p = meta.predict_proba(d["fft_seg"][test])
        took = time.perf_counter() - t0
        name = f"hmm-meta topology={topology} ({took:.1f} s)"
        print(f"{name:44s}", rates(p, meta.classes_, y[test], rec[test]))
        if topology == "cycle":
            clf = meta.named_steps["clf"]
            seq = clf.decisions(meta.named_steps["scale"].transform(d["fft_seg"][test]))
            parts = [
                float(np.mean(clf.classes_[seq[:, s]] == y[test])) for s in range(seq.shape[1])
            ]
            print(f"{'  its segment QDAs alone':44s}", " ".join(f"{v:.2f}" for v in parts))


if __name__ == "__main__":
    main()
