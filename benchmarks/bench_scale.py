"""Scale-out benchmark (issue 14): the same work on 1 process, 2 local processes and a
2-worker dask.distributed LocalCluster, measured side by side in one run.

    python benchmarks/bench_scale.py                 # 500 recordings, 3 repeats
    python benchmarks/bench_scale.py --quick         # 100 recordings, 1 repeat
    python benchmarks/bench_scale.py --json benchmarks/out/scale.json

Sections: ingest and features of >= 500 small force/torque recordings (ROS2 MCAP bags,
3 s at 250 Hz each, written once under benchmarks/out/scale_<n>/); per-worker peak RSS
(VmHWM) of ingest + features on depth recordings (the largest modality); the per-task
overhead of each executor (no-op tasks); a grid search (svm-rbf, 2 x 2 grid, 5 grouped
folds) on 10,000 samples through joblib's dask backend and through client.map. The
machine's load average is printed beside every figure: it is shared. Outputs of every
executor are checked to be byte-identical to the serial run's (exit 1 otherwise).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from terrainctl.execution import DaskExecutor, Executor, Inline, LocalPool, joblib_on
from terrainctl.stages.features import extract_features  # type: ignore[import-untyped, unused-ignore]
from terrainctl.stages.ingest import ingest  # type: ignore[import-untyped, unused-ignore]

OUT_DIR = Path(__file__).resolve().parent / "out"
GENERATOR_VERSION = 1
LABELS = ("asphalt", "grass", "gravel", "sand", "tiles")
FT_TYPE, IMAGE_TYPE = "geometry_msgs/msg/WrenchStamped", "sensor_msgs/msg/Image"
RATE_HZ, SECONDS = 250.0, 3.0
T0_NS = 1_700_000_000 * 1_000_000_000
STORE = get_typestore(Stores.ROS2_HUMBLE)


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load {one:.1f} (1 min) {five:.1f} (5 min) on {os.cpu_count()} cores"


# ------------------------------------------------------------------------ dataset


def _move_storage(bagdir: Path, final: Path) -> None:
    (storage,) = bagdir.glob("*.mcap")
    shutil.move(storage, final)
    shutil.rmtree(bagdir)


def write_ft(final: Path, seed: int) -> None:
    """A foot force/torque recording: half-sine stance loads, noise drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    n = int(RATE_HZ * SECONDS)
    t = np.arange(n) / RATE_HZ
    phase = (t * (1.0 + 0.2 * rng.random())) % 1.0
    load = np.where(phase < 0.6, np.sin(np.pi * phase / 0.6), 0.0)
    values = np.column_stack([-30 * load, 8 * load, 250 * load, 0.1 * load, -0.1 * load,
                              0.2 * load]) + rng.normal(0.0, 0.5 + seed % 5, (n, 6))  # fmt: skip
    types = STORE.types
    vec, header, stamp_t = (types["geometry_msgs/msg/Vector3"], types["std_msgs/msg/Header"],
                            types["builtin_interfaces/msg/Time"])  # fmt: skip
    bagdir = final.with_suffix("")
    with Writer(bagdir, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/foot/ft", FT_TYPE, typestore=STORE)
        for i, row in enumerate(values.tolist()):
            ns = T0_NS + round(i * 1e9 / RATE_HZ)
            msg = types[FT_TYPE](
                header=header(stamp=stamp_t(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="foot"),
                wrench=types["geometry_msgs/msg/Wrench"](force=vec(x=row[0], y=row[1], z=row[2]),
                                                         torque=vec(x=row[3], y=row[4], z=row[5])),
            )  # fmt: skip
            writer.write(conn, ns + 400_000, STORE.serialize_cdr(msg, FT_TYPE))
    _move_storage(bagdir, final)


def write_depth(final: Path, seed: int, frames: int) -> None:
    """``frames`` 320x240 16UC1 depth images (a tilted ground with noise) and their
    confidence maps (same stamps) at 30 Hz."""
    rng = np.random.default_rng(seed)
    rows = np.arange(240, dtype=np.float64)[:, None] * np.ones((1, 320))
    types = STORE.types
    header, stamp_t = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    bagdir = final.with_suffix("")
    with Writer(bagdir, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/depth/image", IMAGE_TYPE, typestore=STORE)
        conf = writer.add_connection("/depth/confidence", IMAGE_TYPE, typestore=STORE)
        for i in range(frames):
            ns = T0_NS + round(i * 1e9 / 30.0)
            depth = 500.0 + 2500.0 * (1.0 - rows / 239.0) ** 1.5
            depth *= 1.0 + rng.normal(0.0, 0.004 * (1 + seed % 5), depth.shape)
            confidence = np.clip(1800.0 * (600.0 / depth) ** 2, 1.0, 4095.0)
            for connection, pixels, lag in ((conn, depth, 1_000_000),
                                            (conf, confidence, 2_000_000)):  # fmt: skip
                data = np.rint(pixels).astype("<u2").view(np.uint8).ravel()
                msg = types[IMAGE_TYPE](
                    header=header(stamp=stamp_t(sec=ns // 10**9, nanosec=ns % 10**9),
                                  frame_id="d"),
                    height=240, width=320, encoding="16UC1", is_bigendian=0, step=640, data=data,
                )  # fmt: skip
                writer.write(connection, ns + lag, STORE.serialize_cdr(msg, IMAGE_TYPE))
    _move_storage(bagdir, final)


def dataset(name: str, n: int, write: Callable[[Path, int], None]) -> Path:
    """``OUT_DIR/<name>/dataset/<label>/rec_<k>.mcap`` for k < n, written once (cached)."""
    root = OUT_DIR / name
    marker = root / "params.json"
    params = {"version": GENERATOR_VERSION, "n": n}
    if marker.is_file() and json.loads(marker.read_text()) == params:
        return root / "dataset"
    shutil.rmtree(root, ignore_errors=True)
    start = time.perf_counter()
    for k in range(n):
        path = root / "dataset" / LABELS[k % len(LABELS)] / f"rec_{k:05d}.mcap"
        path.parent.mkdir(parents=True, exist_ok=True)
        write(path, k)
    marker.write_text(json.dumps(params) + "\n")
    print(f"wrote {n} recordings to {root} in {time.perf_counter() - start:.1f} s", flush=True)
    return root / "dataset"


# ------------------------------------------------------------------------ executors


@contextmanager
def executor(kind: str) -> Iterator[tuple[Executor, Callable[[], list[float]], float]]:
    """(executor, per-worker peak RSS in MiB, startup seconds) of ``kind``."""
    start = time.perf_counter()
    if kind == "serial":
        yield Inline(), lambda: [_vmhwm(os.getpid())], 0.0
    elif kind == "2 processes":
        pool = LocalPool(2)
        pool.executor().shutdown(wait=True)  # fresh workers: their peak RSS is this stage's
        list(pool.executor().map(noop, range(2)))  # started
        yield pool, _loky_rss, time.perf_counter() - start
        pool.executor().shutdown(wait=True)
    else:
        import logging

        from distributed import Client, LocalCluster

        logging.getLogger("distributed").setLevel(logging.ERROR)
        with (
            LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                         dashboard_address=":0") as cluster,
            Client(cluster) as client,
        ):  # fmt: skip
            ready = time.perf_counter() - start

            def rss() -> list[float]:
                return sorted(client.run(lambda: _vmhwm(os.getpid())).values())

            yield DaskExecutor(client, "LocalCluster(2)"), rss, ready


def _vmhwm(pid: int) -> float:
    """Peak resident set size of ``pid`` (MiB), from /proc/<pid>/status."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _loky_rss() -> list[float]:
    import psutil

    workers = [p for p in psutil.Process().children(recursive=True)
               if "LokyProcess" in " ".join(p.cmdline())]  # fmt: skip
    return sorted(_vmhwm(p.pid) for p in workers)


def tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != ".terrainctl.lock"}  # fmt: skip


KINDS = ("serial", "2 processes", "LocalCluster(2)")


def stage(
    name: str, repeat: int, run: Callable[[Executor, Path], None], n: int, scratch: Path
) -> tuple[list[dict[str, Any]], bool]:
    """Median seconds of ``run`` per executor kind; whether every output matched serial."""
    rows, reference, same = [], None, True
    for kind in KINDS:
        with executor(kind) as (ex, rss, ready):
            warm = scratch / f"{name}-{kind}-warm".replace(" ", "_")
            t0 = time.perf_counter()
            run(ex, warm)  # workers import terrainctl, pyarrow, rosbags: not timed below
            cold = time.perf_counter() - t0
            shutil.rmtree(warm)
            times = []
            for r in range(repeat):
                out = scratch / f"{name}-{kind}-{r}".replace(" ", "_")
                t0 = time.perf_counter()
                run(ex, out)
                times.append(time.perf_counter() - t0)
                files = tree(out)
                reference = reference or files
                same &= files == reference
                shutil.rmtree(out)
            peaks = rss()
        median = statistics.median(times)
        rows.append({"stage": name, "executor": kind, "median_s": median, "per_s": n / median,
                     "startup_s": ready, "first_run_s": cold, "peak_rss_mib": peaks,
                     "load": load()})  # fmt: skip
    base = rows[0]["median_s"]
    for row in rows:
        row["speedup"] = base / row["median_s"]
    return rows, same


def noop(x: int) -> int:
    return x


def overhead(tasks: int) -> list[dict[str, Any]]:
    """Seconds per no-op task through each executor (the floor a task must beat)."""
    from terrainctl.execution import ordered

    rows = []
    for kind in KINDS:
        with executor(kind) as (ex, _, _):
            list(ordered(ex, noop, [(i,) for i in range(8)]))  # warm
            t0 = time.perf_counter()
            got = list(ordered(ex, noop, [(i,) for i in range(tasks)]))
            per = (time.perf_counter() - t0) / tasks
        assert got == list(range(tasks))
        rows.append({"executor": kind, "per_task_ms": per * 1e3, "load": load()})
    return rows


# ------------------------------------------------------------------------ train


def samples(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` samples, 8 features, 5 classes, 50 groups (runs) with run offsets."""
    rng = np.random.default_rng(seed)
    y = np.array(LABELS)[np.arange(n) % 5]
    groups = np.array([f"run{k}" for k in (np.arange(n) // 5) % 50])
    offset = {g: rng.normal(0.0, 0.4, 8) for g in set(groups.tolist())}
    centers = rng.normal(0.0, 1.0, (5, 8))
    x = centers[np.arange(n) % 5] + np.array([offset[g] for g in groups])
    return x + rng.normal(0.0, 0.8, (n, 8)), y, groups


def fold_score(pipeline: Any, x: Any, y: Any, train: Any, test: Any) -> float:
    model = pipeline.fit(x[train], y[train])
    return float(model.score(x[test], y[test]))


def grid_search(n: int) -> list[dict[str, Any]]:
    from sklearn.base import clone
    from sklearn.model_selection import GroupKFold, ParameterGrid

    from terrainctl.core.model_selection import fit_model
    from terrainctl.core.models import build_pipeline, model_spec

    x, y, groups = samples(n)
    spec = model_spec("svm-rbf")
    grid = {"C": [1.0, 10.0], "gamma": [0.5, 2.0]}
    rows, means = [], {}
    for kind in KINDS:
        with executor(kind) as (ex, _, _), joblib_on(ex, 2 if kind != "serial" else 1) as jobs:
            t0 = time.perf_counter()
            result = fit_model(spec, x, y, groups, grid=grid, folds=5, jobs=jobs)
            seconds = time.perf_counter() - t0
        means[kind] = [repr(c) for c in result.candidates]
        rows.append({"how": f"fit_model n_jobs via joblib ({kind})", "s": seconds, "load": load()})
    with executor("LocalCluster(2)") as (ex, _, _):
        assert isinstance(ex, DaskExecutor)
        client = ex.client
        base = build_pipeline(spec, scaler="minmax", seed=0)
        folds = list(GroupKFold(n_splits=5).split(x, y, groups))
        t0 = time.perf_counter()
        xs, ys = client.scatter([x, y], broadcast=True)
        futures = [client.submit(fold_score, clone(base).set_params(**{f"clf__{k}": v
                                 for k, v in p.items()}), xs, ys, tr, te, pure=False)
                   for p in ParameterGrid(grid) for tr, te in folds]  # fmt: skip
        scores = client.gather(futures)
        seconds = time.perf_counter() - t0
    rows.append({"how": f"client.map of {len(scores)} (grid point, fold) fits, LocalCluster(2)",
                 "s": seconds, "load": load()})  # fmt: skip
    same = len({json.dumps(v) for v in means.values()}) == 1
    rows.append({"how": "fit_model CV means identical across executors", "s": same,
                 "load": load()})  # fmt: skip
    return rows


# ------------------------------------------------------------------------ main


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recordings", type=int, default=500)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--depth", type=int, default=6, help="depth recordings (150 frames)")
    parser.add_argument("--samples", type=int, default=10_000, help="train samples")
    parser.add_argument("--quick", action="store_true", help="100 recordings, 1 repeat")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    if args.quick:
        args.recordings, args.repeat, args.depth, args.samples = 100, 1, 2, 2_000
    print(f"start: {load()}", flush=True)
    ft = dataset(f"scale_{args.recordings}", args.recordings, write_ft)
    depth = dataset(f"scale_depth2_{args.depth}", args.depth,
                    lambda p, k: write_depth(p, k, 150))  # fmt: skip
    doc: dict[str, Any] = {"recordings": args.recordings, "repeat": args.repeat,
                           "cores": os.cpu_count(), "stages": []}  # fmt: skip
    ok = True
    with tempfile.TemporaryDirectory(dir=OUT_DIR) as tmp:
        scratch = Path(tmp)
        captures = scratch / "captures"
        ingest(ft, captures)  # the input of the features stage

        def run_ingest(ex: Executor, out: Path) -> None:
            summary = ingest(ft, out, executor=ex)
            assert not summary.failed, summary.failed[0]["error"]

        def run_features(ex: Executor, out: Path) -> None:
            extract_features(captures, out, extractors=["tactile-stats+fft"], executor=ex)

        depth_captures = scratch / "depth-captures"

        def run_depth(ex: Executor, out: Path) -> None:
            ingest(depth, out / "c", executor=ex)
            extract_features(out / "c", out / "f", extractors=["depth-quadtree"], executor=ex)

        for name, run, n in [("ingest", run_ingest, args.recordings),
                             ("features", run_features, args.recordings),
                             ("depth ingest+features", run_depth, args.depth)]:  # fmt: skip
            rows, same = stage(name, args.repeat, run, n, scratch)
            ok &= same
            doc["stages"] += rows
            for r in rows:
                print(f"{name:22s} {r['executor']:16s} {r['median_s']:7.2f} s  "
                      f"{r['per_s']:7.1f} rec/s  x{r['speedup']:.2f} (ideal x2.00)  startup "
                      f"{r['startup_s']:.1f} s, first run {r['first_run_s']:.2f} s  peak RSS "
                      f"{', '.join(f'{m:.0f}' for m in r['peak_rss_mib'])} MiB  [{r['load']}]"
                      f"{'' if same else '  OUTPUT DIFFERS'}", flush=True)  # fmt: skip
        del depth_captures
    doc["overhead"] = overhead(200)
    for r in doc["overhead"]:
        print(f"per-task overhead {r['executor']:16s} {r['per_task_ms']:.2f} ms  [{r['load']}]")
    doc["train"] = grid_search(args.samples)
    for r in doc["train"]:
        value = f"{r['s']:.1f} s" if isinstance(r["s"], float) else str(r["s"])
        print(f"train {args.samples} samples: {r['how']}: {value}  [{r['load']}]", flush=True)
        ok &= r["s"] is not False
    if args.json:
        args.json.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"end: {load()}; outputs identical across executors: {ok}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
