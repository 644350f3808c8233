#!/usr/bin/env python3
"""MiniRocket from aeon and from sktime on the same real windows, side by side in one run.

Step 1 (terrainctl's environment) writes vulpi's 1.7 s windows (IMU 6 × 85, wheels 4 × 26,
from ``minirocket``'s per-recording step) to an ``.npz``; step 2 (any environment holding
aeon and/or sktime: aeon 1.6 needs numpy < 2.4, so it may be a scratch venv) measures each
library found: import time, the first fit + transform (numba compiles), a warm one, the
same bytes for the same seed, and accuracy of RidgeClassifierCV on the MiniRocket features
with the transform fitted on each fold's training windows — GroupKFold(5) by run and
StratifiedKFold(5) over windows; DIRT_ROAD (one run) dropped.

Usage: python benchmarks/bench_minirocket.py dump CAPTURES OUT.npz
       python benchmarks/bench_minirocket.py measure OUT.npz [--kernels 10000]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray


def dump(captures: Path, out: Path) -> None:
    """Windows of imu and joints per recording, as ``minirocket`` cuts them, to ``out``."""
    from terrainctl.features.extractors import run_rocket_windows
    from terrainctl.features.registry import resolve
    from terrainctl.io.capture_reader import read_recording, read_recordings

    arrays: dict[str, Any] = {}
    for modality in ("imu", "joints"):
        _, params = resolve("minirocket", {"modality": modality})
        cubes, labels, groups, ids = [], [], [], []
        for row in (r for r in read_recordings(captures) if r["error"] is None):
            block = run_rocket_windows(read_recording(captures, row, (modality,)), params)
            assert block.window_shape is not None
            c, n = block.window_shape
            cubes.append(block.values.reshape(-1, c, n))
            labels += [row["label"]] * len(block.ordinals)
            groups += [row["recording_id"]] * len(block.ordinals)
            ids += block.sample_ids(row["recording_id"])
        n = max(x.shape[2] for x in cubes)  # one length: stretch the few one sample shorter
        same = [_stretch(x, n) for x in cubes]
        arrays |= {f"{modality}_x": np.concatenate(same), f"{modality}_y": np.array(labels),
                   f"{modality}_g": np.array(groups), f"{modality}_id": np.array(ids)}  # fmt: skip
    np.savez(out, **arrays)


def _stretch(x: NDArray[Any], n: int) -> NDArray[Any]:
    """(W, C, M) windows linearly resampled to (W, C, n)."""
    if x.shape[2] == n:
        return x
    old, new = np.linspace(0.0, 1.0, x.shape[2]), np.linspace(0.0, 1.0, n)
    return np.apply_along_axis(lambda v: np.interp(new, old, v), 2, x)


def _factory(lib: str, kernels: int) -> Any:
    if lib == "aeon":
        from aeon.transformations.collection.convolution_based import MiniRocket

        return lambda seed: MiniRocket(n_kernels=kernels, random_state=seed)
    from sktime.transformations.panel.rocket import MiniRocketMultivariate

    return lambda seed: MiniRocketMultivariate(num_kernels=kernels, random_state=seed)


def _features(make: Any, train: list[NDArray[Any]], test: list[NDArray[Any]],
              seed: int = 0) -> tuple[NDArray[Any], NDArray[Any]]:  # fmt: skip
    """MiniRocket per modality, fitted on ``train``; features side by side."""
    a, b = [], []
    for x_train, x_test in zip(train, test, strict=True):
        t = make(seed).fit(x_train)
        a.append(np.asarray(t.transform(x_train), dtype=np.float64))
        b.append(np.asarray(t.transform(x_test), dtype=np.float64))
    return np.hstack(a), np.hstack(b)


def measure(path: Path, kernels: int) -> None:
    from sklearn.linear_model import RidgeClassifierCV
    from sklearn.model_selection import GroupKFold, StratifiedKFold
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    d = np.load(path)
    index = {s: i for i, s in enumerate(d["joints_id"])}
    both = [i for i, s in enumerate(d["imu_id"]) if s in index]  # the joined windows
    xi, xj = d["imu_x"][both], d["joints_x"][[index[s] for s in d["imu_id"][both]]]
    y, g = d["imu_y"][both], d["imu_g"][both]
    keep = y != "DIRT_ROAD"
    xs, y, g = [xi[keep], xj[keep]], y[keep], g[keep]
    print(f"{len(y)} windows, imu {xs[0].shape[1:]}, joints {xs[1].shape[1:]}, {kernels} kernels")
    for lib in ("aeon", "sktime"):
        start = time.perf_counter()
        try:
            make = _factory(lib, kernels)
        except ImportError as err:
            print(f"{lib}: not installed here ({err})")
            continue
        line = f"{lib}: import {time.perf_counter() - start:.2f} s"
        for what in ("first", "warm"):
            start = time.perf_counter()
            one, _ = _features(make, xs, [x[:1] for x in xs])
            line += f", {what} fit+transform {time.perf_counter() - start:.2f} s"
        two, _ = _features(make, xs, [x[:1] for x in xs])
        line += f", same seed same bytes {one.tobytes() == two.tobytes()}"
        folds = {"grouped": GroupKFold(5),
                 "stratified": StratifiedKFold(5, shuffle=True, random_state=0)}  # fmt: skip
        for name, cv in folds.items():
            pred = np.empty(len(y), dtype=object)
            for tr, te in cv.split(xs[0], y, g):
                a, b = _features(make, [x[tr] for x in xs], [x[te] for x in xs])
                model = make_pipeline(StandardScaler(), RidgeClassifierCV(np.logspace(-3, 3, 10)))
                pred[te] = model.fit(a, y[tr]).predict(b)
            line += f", {name} {np.mean(pred == y):.3f}"
        print(line)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="step", required=True)
    d = sub.add_parser("dump")
    d.add_argument("captures", type=Path)
    d.add_argument("out", type=Path)
    m = sub.add_parser("measure")
    m.add_argument("npz", type=Path)
    m.add_argument("--kernels", type=int, default=10_000)
    args = parser.parse_args()
    if args.step == "dump":
        dump(args.captures, args.out)
    else:
        measure(args.npz, args.kernels)


if __name__ == "__main__":
    main()
