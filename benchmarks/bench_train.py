"""Training time: fast vs full svm-rbf selection at 2.7k x 200, the seed-000-scale grid
search, and a 20,000-sample table.

    python benchmarks/bench_train.py [--repeats 3] [--jobs 2] [--only-fast] [--parts s,a,b,j,f]

(s) 2,720 windows x 200 features x 5 classes from 68 runs (the issue-11 wheeled-robot
    table's shape), + 680 windows of 17 held-out runs: ``train``'s svm-rbf selection with
    grouped 5-fold CV, ``--search fast`` (coarse-to-fine, cached kernels) vs ``--search
    full`` (all 110 points, cached kernels) vs scikit-learn's ``GridSearchCV(SVC())`` over
    the same 110 points and the same folds (the pre-issue-11 path): wall time of the whole
    fit (selection + the calibrated final fit; GridSearchCV: selection + refit), the chosen
    point, its CV accuracy, and the held-out accuracy of each choice.

(a) 360 samples × 168 features × 12 classes (seed 000's 30 training steps per terrain,
    Eq. 2's stat+Fourier vector), 60 runs of 6 steps: the default svm-rbf grid (LIBSVM's
    110 points of C × gamma) with 5 grouped folds, through ``terrainctl.core.models.fit_model``
    (grid + the final sigmoid-calibrated fit), side by side with scikit-learn's own
    ``GridSearchCV(SVC())`` over the same grid and folds (no calibration): medians and the
    ratio, alternating repeats.
(b) 20,000 samples (+ 5,000 held out) of the same shape: fit time and held-out accuracy
    of one svm-rbf fit at fixed C, gamma (with its calibration folds), svm-rbf-approx
    (Nystroem 500 + linear SVM) and svm-linear — one repeat each (minutes).
(j) train's default --jobs against --jobs 1, --jobs 2 and plain scikit-learn
    (cross_val_score on the same folds + one fit, in-process): lda on 400 windows of 80
    runs (a Table 2 cell's size: the default fits the folds on threads) and hgb (50
    iterations, 2 grid points) on 6,000 windows (the default uses loky processes, as
    before). Each timing is a fresh process (worker start-up counted, interpreter start
    not); medians of --repeats, variants interleaved.
(f) one svm-rbf fit at fixed C = 8, gamma = 2^-7 on 4,000 and 16,000 rows x 168 features x
    12 classes (runs of 6 rows, grouped 5-fold): the saved-model path as ``train`` builds it
    after selection (``fit_model`` given the selection: the final fit + sigmoid maps on the
    selection's out-of-fold decisions), main's path before it (``final_pipeline``:
    CalibratedClassifierCV's 5 grouped inner fits + the final fit, --jobs threads) and plain
    scikit-learn ``MinMaxScaler → SVC`` with the same params; interleaved, median [min-max].
    The selection runs once per size, untimed.
Data: scikit-learn's make_classification (seeded) with a per-run offset, so grouped
folds mean something. This machine is shared: read ratios, not absolute seconds.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np


def _table(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from sklearn.datasets import make_classification

    x, y = make_classification(
        n_samples=n,
        n_features=168,
        n_informative=24,
        n_redundant=24,
        n_classes=12,
        n_clusters_per_class=1,
        class_sep=1.2,
        random_state=seed,
    )
    order = np.argsort(y, kind="stable")
    x, y = x[order], y[order]
    groups = np.array([f"{c}/{i // 6}" for c, i in zip(y, range(n), strict=True)])
    rng = np.random.default_rng(seed)
    for g in np.unique(groups):
        x[groups == g] += rng.normal(0, 0.3, x.shape[1])
    return x, np.array([f"t{c:02d}" for c in y]), groups


def _runs_table(n_runs: int, per_run: int, seed: int) -> tuple[np.ndarray, ...]:
    """(n_runs * per_run, 200) windows of 5 classes; each run adds its own offset."""
    from sklearn.datasets import make_classification

    x, y = make_classification(
        n_samples=n_runs * per_run, n_features=200, n_informative=30, n_redundant=30,
        n_classes=5, n_clusters_per_class=2, class_sep=1.5, flip_y=0.0, random_state=seed,
    )  # fmt: skip
    order = np.argsort(y, kind="stable")
    x, y = x[order], y[order]
    groups = np.array([f"{c}/{i // per_run}" for c, i in zip(y, range(len(y)), strict=True)])
    rng = np.random.default_rng(seed)
    for g in np.unique(groups):
        x[groups == g] += rng.normal(0, 0.4, x.shape[1])
    return x, np.array([f"t{c}" for c in y]), groups


def selection_speed(repeats: int, jobs: int, only_fast: bool) -> None:
    import os

    from sklearn.model_selection import GridSearchCV
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import MinMaxScaler
    from sklearn.svm import SVC

    from terrainctl.core.model_selection import cv_splits, fit_model
    from terrainctl.core.models import MODELS

    x, y, groups = _runs_table(85, 40, 2)
    held = np.isin(groups, np.unique(groups)[::5])  # every 5th run: 17 runs held out
    x_fit, y_fit, g_fit = x[~held], y[~held], groups[~held]
    spec = MODELS["svm-rbf"]
    splits = cv_splits("grouped", y_fit, g_fit, folds=5, seed=0)
    print(
        f"(s) {len(y_fit)} x {x.shape[1]}, 5 classes, {len(set(g_fit))} runs, grouped 5-fold, "
        f"--jobs {jobs}; held out: {int(held.sum())} windows of {len(set(groups[held]))} runs; "
        f"load average before: {os.getloadavg()[0]:.2f}"
    )
    from joblib import parallel_config

    ways = ["fast"] if only_fast else ["fast", "full", "GridSearchCV"]
    times: dict[str, list[float]] = {w: [] for w in ways}
    cpu: dict[str, list[float]] = {w: [] for w in ways}
    chosen: dict[str, tuple[dict, float, float]] = {}
    for r in range(repeats):
        for way in ways if r == 0 else ["fast"]:  # the full grids once: minutes each
            t, c = time.perf_counter(), time.process_time()
            if way == "GridSearchCV":
                # threads (LIBSVM releases the GIL), so that process_time counts every fit
                with parallel_config(backend="threading"):
                    search = GridSearchCV(
                        Pipeline([("scale", MinMaxScaler()), ("clf", SVC())]),
                        spec.grid, cv=splits, scoring="accuracy", n_jobs=jobs,
                    ).fit(x_fit, y_fit)  # fmt: skip
                times[way].append(time.perf_counter() - t)
                cpu[way].append(time.process_time() - c)
                params, cv = search.best_params_, float(search.best_score_)
                held_acc = float(np.mean(search.predict(x[held]) == y[held]))
            else:
                result = fit_model(spec, x_fit, y_fit, g_fit, seed=0, search=way, jobs=jobs)
                times[way].append(time.perf_counter() - t)
                cpu[way].append(time.process_time() - c)
                params, cv = result.best_params, result.cv["mean"]
                held_acc = float(np.mean(result.pipeline.predict(x[held]) == y[held]))
                n = len(result.candidates)
                params = params | {"points": n}
            chosen[way] = (params, cv, held_acc)
    for way in ways:
        params, cv, held_acc = chosen[way]
        ts = ", ".join(f"{v:.1f}" for v in times[way])
        print(
            f"    {way:13s} wall median {statistics.median(times[way]):6.1f} s [{ts}], CPU "
            f"{statistics.median(cpu[way]):6.1f} s  chosen {params}  CV {cv:.4f}  "
            f"held-out {held_acc:.4f}"
        )
    if not only_fast:
        fast = statistics.median(times["fast"])
        fast_cpu = statistics.median(cpu["fast"])
        print(
            f"    wall: full / fast {statistics.median(times['full']) / fast:.1f}x, "
            f"GridSearchCV / fast {statistics.median(times['GridSearchCV']) / fast:.1f}x; CPU: "
            f"full / fast {statistics.median(cpu['full']) / fast_cpu:.1f}x, GridSearchCV / "
            f"fast {statistics.median(cpu['GridSearchCV']) / fast_cpu:.1f}x; "
            f"load average after: {os.getloadavg()[0]:.2f}"
        )


def grid_scale(repeats: int) -> None:
    from sklearn.model_selection import GridSearchCV
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import MinMaxScaler
    from sklearn.svm import SVC

    from terrainctl.core.model_selection import cv_splits, fit_model
    from terrainctl.core.models import MODELS

    x, y, groups = _table(360, 0)
    spec = MODELS["svm-rbf"]
    splits = cv_splits("grouped", y, groups, folds=5, seed=0)
    grid = {k: v for k, v in spec.grid.items()}
    ours, theirs = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        result = fit_model(spec, x, y, groups, seed=0, search="full")
        ours.append(time.perf_counter() - t)
        t = time.perf_counter()
        search = GridSearchCV(
            Pipeline([("scale", MinMaxScaler()), ("clf", SVC())]),
            grid,
            cv=splits,
            scoring="accuracy",
        ).fit(x, y)
        theirs.append(time.perf_counter() - t)
    same = result.best_params == search.best_params_
    print(f"(a) grid {len(result.candidates)} points x {len(splits)} grouped folds, 360 x 168:")
    print(f"    terrainctl fit_model   median {statistics.median(ours):7.2f} s  {ours}")
    print(f"    sklearn GridSearchCV   median {statistics.median(theirs):7.2f} s  {theirs}")
    ratio = statistics.median(ours) / statistics.median(theirs)
    print(
        f"    ratio {ratio:.2f} (ours includes the calibrated final fit); same choice: {same} "
        f"{result.best_params}; CV accuracy {result.cv['mean']:.4f}"
    )


def large() -> None:
    from sklearn.metrics import accuracy_score

    from terrainctl.core.model_selection import fit_model
    from terrainctl.core.models import MODELS

    x, y, groups = _table(25_000, 1)
    rng = np.random.default_rng(1)
    held = np.zeros(len(y), dtype=bool)
    held[rng.choice(len(y), 5_000, replace=False)] = True
    print("(b) 20,000 training samples x 168, 12 classes (5,000 held out), one repeat:")
    fixed = {
        "svm-rbf": {"clf__C": [8.0], "clf__gamma": [2.0**-7]},
        "svm-rbf-approx": {"clf__C": [8.0], "map__gamma": [2.0**-7]},
        "svm-linear": {},
    }
    for name, grid in fixed.items():
        t = time.perf_counter()
        result = fit_model(
            MODELS[name], x[~held], y[~held], groups[~held], grid=grid, folds=2, seed=0
        )
        elapsed = time.perf_counter() - t
        accuracy = accuracy_score(y[held], result.pipeline.predict(x[held]))
        print(
            f"    {name:15s} {elapsed:8.1f} s (2-fold CV + calibrated fit)  "
            f"held-out accuracy {accuracy:.4f}"
        )


_JOBS_CASES = {"lda": (80, 5, {}), "hgb": (240, 25, {"clf__max_iter": [50]})}


def _one_jobs_fit(model: str, variant: str) -> float:
    """Seconds of one selection + final fit (``variant``: default, 1, 2 or sklearn)."""
    from sklearn.base import clone
    from sklearn.model_selection import cross_val_score

    from terrainctl.core.model_selection import cv_splits, fit_model
    from terrainctl.core.models import MODELS, build_pipeline
    from terrainctl.execution import fold_parallelism

    n_runs, per_run, grid = _JOBS_CASES[model]
    x, y, groups = _runs_table(n_runs, per_run, seed=0)
    spec = MODELS[model]
    start = time.perf_counter()
    if variant == "sklearn":
        base = build_pipeline(spec, scaler="minmax", seed=0)
        splits = cv_splits("grouped", y, groups, folds=5, seed=0)
        points = [{"clf__max_leaf_nodes": v} | {k: w[0] for k, w in grid.items()}
                  for v in spec.grid.get("clf__max_leaf_nodes", [None])]  # fmt: skip
        for params in points:
            one = clone(base).set_params(**{k: v for k, v in params.items() if v is not None})
            cross_val_score(one, x, y, cv=splits, n_jobs=1)
        clone(one).fit(x, y)
    else:
        jobs = None if variant == "default" else int(variant)
        full = {k: list(v) for k, v in spec.grid.items()} | grid
        with fold_parallelism(jobs, len(y)) as n_jobs:
            fit_model(spec, x, y, groups, seed=0, grid=full, jobs=n_jobs)
    return time.perf_counter() - start


def jobs_default(repeats: int) -> None:
    import subprocess
    import sys

    variants = ("default", "1", "2", "sklearn")
    print("(j) train's default --jobs vs --jobs 1 / 2 vs plain sklearn (fresh process each)")
    for model, (n_runs, per_run, _) in _JOBS_CASES.items():
        times: dict[str, list[float]] = {v: [] for v in variants}
        for _ in range(repeats):
            for v in variants:
                out = subprocess.run(
                    [sys.executable, __file__, "--one-jobs", model, v],
                    check=True, capture_output=True, text=True,
                )  # fmt: skip
                times[v].append(float(out.stdout.split()[-1]))
        med = {v: statistics.median(t) for v, t in times.items()}
        cells = "  ".join(
            f"{v if v in ('default', 'sklearn') else '--jobs ' + v} {med[v]:5.2f} s "
            f"({min(times[v]):.2f}-{max(times[v]):.2f})"
            for v in variants
        )
        print(f"    {model} {n_runs * per_run:5d} rows: {cells}  "
              f"default/sklearn {med['default'] / med['sklearn']:.2f}x")  # fmt: skip


ONE_FIT = {"clf__C": 8.0, "clf__gamma": 2.0**-7}


def one_fit_ways(n: int, jobs: int) -> dict[str, Callable[[], None]]:
    """The ways of fitting one svm-rbf of (f) on ``n`` rows: sklearn, terrainctl, main."""
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import MinMaxScaler
    from sklearn.svm import SVC

    from terrainctl.core import model_selection as ms
    from terrainctl.core.models import MODELS

    x, y, groups = _table(n, 3)
    spec = MODELS["svm-rbf"]
    grid = {k: [v] for k, v in ONE_FIT.items()}
    selection = ms.select(spec, x, y, groups, grid=grid, folds=5, seed=0, jobs=jobs)

    def ours() -> None:
        ms.fit_model(spec, x, y, groups, seed=0, jobs=jobs, selection=selection)

    def main_path() -> None:  # fit_model's calibrated fit before: inner folds + final
        final, _ = ms.final_pipeline(spec, ONE_FIT, y, groups, scaler="minmax", seed=0, jobs=jobs)
        with ms._quiet_fit(), ms._threads():
            final.fit(x, y)

    def plain() -> None:
        params = {"C": ONE_FIT["clf__C"], "gamma": ONE_FIT["clf__gamma"]}
        Pipeline([("scale", MinMaxScaler()), ("clf", SVC(**params))]).fit(x, y)

    return {"sklearn": plain, "terrainctl": ours, "main": main_path}


def one_fit(n: int, repeats: int, jobs: int) -> dict[str, list[float]]:
    """Seconds per repeat of each way of fitting one svm-rbf (see (f)), interleaved."""
    ways = one_fit_ways(n, jobs)
    times: dict[str, list[float]] = {w: [] for w in ways}
    for r in range(repeats):
        for way in list(ways) if r % 2 == 0 else list(ways)[::-1]:
            start = time.perf_counter()
            ways[way]()
            times[way].append(time.perf_counter() - start)
    return times


def one_fit_rows(repeats: int, jobs: int) -> None:
    import os

    print(f"(f) one svm-rbf fit, C = 8, gamma = 2^-7, 168 features, 12 classes, --jobs {jobs}:")
    for n in (4000, 16000):
        before = os.getloadavg()[0]
        times = one_fit(n, repeats, jobs)
        med = {w: statistics.median(t) for w, t in times.items()}
        cells = "  ".join(
            f"{w} {med[w]:6.2f} s [{min(t):.2f}-{max(t):.2f}]" for w, t in times.items()
        )
        ratio = med["terrainctl"] / med["sklearn"]
        print(
            f"    {n:6d} rows: {cells}  terrainctl/sklearn {ratio:.2f}x"
            f"  main/sklearn {med['main'] / med['sklearn']:.2f}x  load {before:.2f} -> "
            f"{os.getloadavg()[0]:.2f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--parts", default="s,a,b,j,f", help="which of (s), (a), (b), (j), (f) to run"
    )
    parser.add_argument("--one-jobs", nargs=2, help=argparse.SUPPRESS)  # (j)'s child process
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--only-fast", action="store_true", help="(s) without the full grids")
    args = parser.parse_args()
    if args.one_jobs:
        print(f"{_one_jobs_fit(*args.one_jobs):.4f}")
        return
    parts = args.parts.split(",")
    if "s" in parts:
        selection_speed(args.repeats, args.jobs, args.only_fast)
    if "a" in parts:
        grid_scale(args.repeats)
    if "b" in parts:
        large()
    if "j" in parts:
        jobs_default(args.repeats)
    if "f" in parts:
        one_fit_rows(args.repeats, args.jobs)


if __name__ == "__main__":
    main()
