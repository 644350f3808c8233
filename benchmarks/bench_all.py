#!/usr/bin/env python3
"""Every row of docs/speed.md's speed table in one run: baseline and terrainctl interleaved.

Each row runs its baseline and terrainctl alternately (A B, B A, ...) ``--repeat`` times and
prints the median, the range over repeats and the ratio of medians, with the load average
(1 min) before and after the row. The machine's CPU model, core count and load are printed
first. On a shared machine read the ratios: the contenders share the same noise.

Ingest rows run whole processes (``python -m terrainctl ingest`` against a ``python -c``
script doing the plain rosbags loop), start-up included, as a user meets them. Feature rows
run in this process. Inputs are written once under ``benchmarks/out/`` (git-ignored).

Usage: python benchmarks/bench_all.py [--repeat 5] [--quick] [--only ingest,features,...]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_features as bf  # type: ignore[import-not-found, unused-ignore]
import bench_train as bt  # type: ignore[import-not-found, unused-ignore]

OUT = Path(__file__).resolve().parent / "out" / "all"
T0_NS = 1_700_000_000_000_000_000
FT_TOPIC = "/foot/ft"
FT_ROS2 = FT_ROS1 = "geometry_msgs/msg/WrenchStamped"  # rosbags names both the ROS2 way
PY = sys.executable
ROWS: list[dict[str, Any]] = []
TACTILE_BATCHES = (10, 100, 1000, 10_000)  # windows per call: the goal holds for any batch


# --------------------------------------------------------------------------- machine


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"{one:.2f}/{five:.2f}"


# --------------------------------------------------------------------------- inputs


def _wrench_msgs(n: int) -> tuple[list[int], NDArray[np.float64]]:
    rng = np.random.default_rng(7)
    stamps = (T0_NS + np.arange(n, dtype=np.int64) * 1_000_000).tolist()
    values = rng.normal(0.0, 50.0, (n, 6))
    return stamps, values


def ros2_wrench(n: int) -> Path:
    """ROS2 MCAP bag of ``n`` WrenchStamped (rosbags writer, default chunks); its .mcap."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    out = OUT / f"ros2_wrench_{n}"
    found = sorted(out.glob("bag/*.mcap"))
    if found:
        return found[0]
    ts = get_typestore(Stores.ROS2_HUMBLE)
    t = ts.types
    stamps, values = _wrench_msgs(n)
    tmp = Path(tempfile.mkdtemp(dir=OUT.parent if OUT.parent.exists() else None))
    with Writer(tmp / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(FT_TOPIC, FT_ROS2, typestore=ts)
        for s, v in zip(stamps, values.tolist(), strict=True):
            msg = t[FT_ROS2](
                header=t["std_msgs/msg/Header"](
                    stamp=t["builtin_interfaces/msg/Time"](sec=s // 10**9, nanosec=s % 10**9),
                    frame_id="foot",
                ),
                wrench=t["geometry_msgs/msg/Wrench"](
                    force=t["geometry_msgs/msg/Vector3"](x=v[0], y=v[1], z=v[2]),
                    torque=t["geometry_msgs/msg/Vector3"](x=v[3], y=v[4], z=v[5]),
                ),
            )
            writer.write(conn, s, ts.serialize_cdr(msg, FT_ROS2))
    out.parent.mkdir(parents=True, exist_ok=True)
    shutil.rmtree(out, ignore_errors=True)
    tmp.rename(out)
    return sorted(out.glob("bag/*.mcap"))[0]


def ros1_wrench(n: int) -> Path:
    """ROS1 bag of ``n`` WrenchStamped (rosbags writer, default chunks)."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    out = OUT / f"ros1_wrench_{n}.bag"
    if out.is_file():
        return out
    ts = get_typestore(Stores.ROS1_NOETIC)
    t = ts.types
    stamps, values = _wrench_msgs(n)
    tmp = out.with_suffix(".tmp.bag")
    tmp.unlink(missing_ok=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    with Writer(tmp) as writer:
        conn = writer.add_connection(FT_TOPIC, FT_ROS1, typestore=ts)
        for i, (s, v) in enumerate(zip(stamps, values.tolist(), strict=True)):
            msg = t[FT_ROS1](
                header=t["std_msgs/msg/Header"](
                    seq=i,
                    stamp=t["builtin_interfaces/msg/Time"](sec=s // 10**9, nanosec=s % 10**9),
                    frame_id="foot",
                ),
                wrench=t["geometry_msgs/msg/Wrench"](
                    force=t["geometry_msgs/msg/Vector3"](x=v[0], y=v[1], z=v[2]),
                    torque=t["geometry_msgs/msg/Vector3"](x=v[3], y=v[4], z=v[5]),
                ),
            )
            writer.write(conn, s, ts.serialize_ros1(msg, FT_ROS1))
    tmp.rename(out)
    return out


def depth_mcap(n: int) -> Path:
    """ROS2 MCAP bag of ``n`` 320×240 16UC1 depth frames + ``n`` confidence maps."""
    import bench_ingest as bi  # type: ignore[import-not-found, unused-ignore]
    from rosbags.typesys import Stores, get_typestore

    out = OUT / f"depth_{n}"
    found = sorted(out.glob("bag/*.mcap"))
    if found:
        return found[0]
    tmp = Path(tempfile.mkdtemp(dir=OUT))
    bi.write_depth_bag(tmp / "bag", n, get_typestore(Stores.ROS2_HUMBLE))
    shutil.rmtree(out, ignore_errors=True)
    tmp.rename(out)
    return sorted(out.glob("bag/*.mcap"))[0]


# --------------------------------------------------------------------------- processes

PLAIN_LOOP = """
import sys
from pathlib import Path
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
rows = []
with AnyReader([Path(sys.argv[1])], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
    for conn, t, raw in r.messages():
        m = r.deserialize(raw, conn.msgtype)
        f, q = m.wrench.force, m.wrench.torque
        rows.append((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                     f.x, f.y, f.z, q.x, q.y, q.z))
assert rows
"""

RAW_READ = """
import sys
from mcap.reader import NonSeekingReader
n = 0
with open(sys.argv[1], "rb") as f:
    for _s, _c, m in NonSeekingReader(f).iter_messages():
        n += len(m.data)
print(n)
"""

# one child per run; its own peak RSS from the launcher's RUSAGE_CHILDREN (exec keeps the
# parent's high-water mark otherwise, so measuring from this big process would be wrong)
LAUNCH = (
    "import resource, subprocess, sys; r = subprocess.run(sys.argv[1:]); "
    "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.exit(r.returncode)"
)


def run_proc(args: list[str], messages: int | None = None) -> tuple[float, float]:
    """Wall seconds and peak RSS (MiB) of one child process; raises when it fails, or, with
    ``messages``, when the ingest's --json report does not say it read that many."""
    start = time.perf_counter()
    done = subprocess.run([PY, "-c", LAUNCH, *args], capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    if done.returncode:
        msg = f"{' '.join(args[:4])} failed ({done.returncode}): {done.stderr.strip()[-400:]}"
        raise RuntimeError(msg)
    lines = done.stdout.strip().splitlines()
    if messages is not None:
        report = json.loads("\n".join(lines[:-1]))
        (rec,) = report["recordings"]
        if rec["error"] is not None or rec["n_messages"] != messages:
            msg = f"ingest read {rec['n_messages']} messages (want {messages}): {rec['error']}"
            raise RuntimeError(msg)
    return wall, int(lines[-1]) / 1024


def ingest_args(path: Path, out: Path) -> list[str]:
    return [PY, "-m", "terrainctl", "ingest", str(path), "-o", str(out), "--force", "--json"]


# --------------------------------------------------------------------------- rows


def interleave(contenders: dict[str, Callable[[], float]], repeat: int) -> dict[str, list[float]]:
    """Each contender's per-repeat values (seconds), order flipped every repeat."""
    names = list(contenders)
    for name in names:  # warm-up: page cache, imports
        contenders[name]()
    out: dict[str, list[float]] = {n: [] for n in names}
    for r in range(repeat):
        for name in names if r % 2 == 0 else names[::-1]:
            out[name].append(contenders[name]())
    return out


def row(what: str, ours: str, base: str, ratio: float | None, goal: str, met: bool | None,
        load_before: str) -> None:  # fmt: skip
    entry = {"what": what, "terrainctl": ours, "baseline": base, "goal": goal,
             "ratio": ratio, "met": met, "load": f"{load_before} → {load()}"}  # fmt: skip
    ROWS.append(entry)
    r = f"{ratio:.2f}x" if ratio is not None else "-"
    status = "" if met is None else ("met" if met else "NOT met")
    print(f"  {what}: terrainctl {ours} | baseline {base} | ratio {r} | goal {goal} {status} "
          f"| load {entry['load']}", flush=True)  # fmt: skip


def spread(values: list[float], scale: float = 1.0, fmt: str = "{:.3f}") -> str:
    v = sorted(x * scale for x in values)
    return f"{fmt.format(statistics.median(v))} [{fmt.format(v[0])}-{fmt.format(v[-1])}]"


def ingest_row(label: str, path: Path, repeat: int, goal: float, messages: int) -> None:
    before = load()
    scratch = Path(tempfile.mkdtemp(dir=OUT))
    try:
        times = interleave({
            "plain": lambda: run_proc([PY, "-c", PLAIN_LOOP, str(path)])[0],
            "ours": lambda: run_proc(ingest_args(path, scratch / "c"), messages)[0],
        }, repeat)  # fmt: skip
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    ratio = statistics.median(times["plain"]) / statistics.median(times["ours"])
    row(label, spread(times["ours"]) + " s", "rosbags AnyReader deserialize loop "
        + spread(times["plain"]) + " s", ratio, f">= {goal:g}x", ratio >= goal, before)  # fmt: skip


def depth_row(n: int, repeat: int) -> None:
    path = depth_mcap(n)
    payload = 2 * n * 320 * 240 * 2
    before = load()
    scratch = Path(tempfile.mkdtemp(dir=OUT))
    rss: dict[str, list[float]] = {"ours": [], "raw": []}

    def ours() -> float:
        wall, peak = run_proc(ingest_args(path, scratch / "c"), 2 * n)
        rss["ours"].append(peak)
        return wall

    def raw() -> float:
        wall, peak = run_proc([PY, "-c", RAW_READ, str(path)])
        rss["raw"].append(peak)
        return wall

    try:
        times = interleave({"raw": raw, "ours": ours}, repeat)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    ratio = statistics.median(times["raw"]) / statistics.median(times["ours"])
    mbs = [payload / t / 1e6 for t in times["ours"]]
    raw_mbs = [payload / t / 1e6 for t in times["raw"]]
    row(f"ingest {n} depth + {n} confidence 320×240 16UC1, whole process",
        f"{spread(mbs, fmt='{:.0f}')} MB/s, peak RSS {statistics.median(rss['ours']):.0f} MiB",
        f"mcap NonSeekingReader raw read, whole process {spread(raw_mbs, fmt='{:.0f}')} MB/s, "
        f"peak RSS {statistics.median(rss['raw']):.0f} MiB", ratio, ">= 0.5x of raw read",
        ratio >= 0.5, before)  # fmt: skip


def startup_rows(repeat: int) -> None:
    before = load()
    times = interleave({
        "pass": lambda: run_proc([PY, "-c", "pass"])[0],
        "help": lambda: run_proc([PY, "-m", "terrainctl", "ingest", "--help"])[0],
    }, repeat)  # fmt: skip
    row("start-up: terrainctl ingest --help", spread(times["help"]) + " s",
        "python -c pass " + spread(times["pass"]) + " s", None, "-", None, before)  # fmt: skip
    ingest_row("ingest 2,000 WrenchStamped (ROS2 MCAP), whole process", ros2_wrench(2000),
               repeat, 1.0, 2000)  # fmt: skip


def tactile_rows(repeat: int, n: int) -> None:
    from terrainctl.features.tactile import tactile_stats_fft

    def ours(x: NDArray[np.float64]) -> Any:  # as the tactile-stats+fft extractor calls it
        return np.concatenate(tactile_stats_fft(x), axis=1)

    def whole_batch(x: NDArray[np.float64]) -> Any:  # the previous implementation
        d = x - x.mean(axis=2, keepdims=True)
        d2 = d * d
        m2 = d2.mean(axis=2)
        s = np.stack([m2, (d2 * d).mean(axis=2) / m2**1.5,
                      (d2 * d2).mean(axis=2) / (m2 * m2) - 3.0, (d2 * d2 * d).mean(axis=2)],
                     axis=2).reshape(len(x), -1)  # fmt: skip
        f = np.abs(np.fft.rfft(x, axis=2))[:, :, 1:25].reshape(len(x), -1)
        return np.concatenate([s, f], axis=1)

    x = bf.windows(n)
    assert np.array_equal(ours(x[:300]), ours(x[:300]))
    assert np.allclose(ours(x[:300]), whole_batch(x[:300]), rtol=1e-12, atol=0)
    for batch in TACTILE_BATCHES:
        before = load()

        def timed(func: Callable[[Any], Any], b: int = batch) -> float:
            start = time.perf_counter()
            for k in range(0, n, b):
                func(x[k : k + b])
            return time.perf_counter() - start

        times = interleave({"base": lambda: timed(whole_batch), "ours": lambda: timed(ours)},
                           repeat)  # fmt: skip
        ratio = statistics.median(times["base"]) / statistics.median(times["ours"])
        rate = [n / t for t in times["ours"]]
        row(f"tactile-stats+fft, {n:,} windows 6×400 in calls of {batch:,}",
            spread(rate, fmt="{:,.0f}") + " win/s",
            "whole-batch numpy (previous) " + spread([n / t for t in times["base"]],
                                                     fmt="{:,.0f}") + " win/s",
            ratio, ">= 30,000 win/s", statistics.median(rate) >= 30_000, before)  # fmt: skip


def quadtree_rows(repeat: int, n: int) -> None:
    depth, conf = bf.frames(n)
    for level, goal in ((3, 0.1), (5, 0.3)):
        before = load()

        def ours(lv: int = level) -> float:
            start = time.perf_counter()
            bf.quadtree_terrainctl(depth, conf, lv)
            return (time.perf_counter() - start) / n

        def loop(lv: int = level) -> float:
            start = time.perf_counter()
            bf.quadtree_loop(depth[:20], conf[:20], lv)
            return (time.perf_counter() - start) / 20

        times = interleave({"loop": loop, "ours": ours}, repeat)
        ratio = statistics.median(times["loop"]) / statistics.median(times["ours"])
        ms = statistics.median(times["ours"]) * 1e3
        row(f"depth-quadtree L{level} incl. Eq. 4 filter, 320×240",
            spread(times["ours"], 1e3) + " ms/frame",
            "per-region numpy loop " + spread(times["loop"], 1e3) + " ms/frame", ratio,
            f"<= {goal} ms", ms <= goal, before)  # fmt: skip


def open3d_patch_steps() -> tuple[Callable[..., Any], Callable[..., Any]]:
    """The previous cloud-patch steps: Open3D's own ICP (KD-tree correspondences) and
    ``estimate_normals`` of every point of the crop + margin (tests/features/test_cloud.py
    holds the same reference)."""
    from terrainctl.features import cloud
    from terrainctl.features._open3d import open3d

    o3d = open3d()
    reg = o3d.pipelines.registration

    def icp(aligned: Any, max_dist: float, half_extent: float) -> Any:
        source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(aligned))
        criteria = reg.ICPConvergenceCriteria(relative_fitness=cloud.ICP_TOL,
                                              relative_rmse=cloud.ICP_TOL,
                                              max_iteration=cloud.ICP_MAX_ITER)  # fmt: skip
        with cloud._one_thread():
            result = reg.registration_icp(source, cloud._ground_grid(half_extent), max_dist,
                                          np.eye(4), reg.TransformationEstimationPointToPlane(),
                                          criteria)  # fmt: skip
        t = np.asarray(result.transformation)
        return aligned @ t[:3, :3].T + t[:3, 3]

    def normals(local: Any, query: Any, radius: float) -> Any:
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(local))
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamRadius(radius))
        pc.orient_normals_to_align_with_direction(np.array([0.0, 0.0, 1.0]))
        return np.asarray(pc.normals)[query]

    return icp, normals


def cloud_rows(repeat: int, n: int) -> None:
    from terrainctl.core.terrains import TERRAINS
    from terrainctl.features import cloud
    from terrainctl.synthetic.walas12_vision import vision_spot

    clouds = [vision_spot(TERRAINS[k % len(TERRAINS)], session=0, spot=k, light="daylight",
                          seed=0)[0] for k in range(n)]  # fmt: skip
    before = load()
    fast = (cloud._icp_to_ground, cloud._fine_normals)
    previous = open3d_patch_steps()
    normals_time = [0.0]

    def timed_normals(points: Any, query: Any, radius: float) -> Any:
        start = time.perf_counter()
        out = fast[1](points, query, radius)
        normals_time[0] += time.perf_counter() - start
        return out

    total = [0.0]

    def run(steps: tuple[Callable[..., Any], Callable[..., Any]]) -> tuple[float, Any]:
        cloud._icp_to_ground, cloud._fine_normals = steps  # type: ignore[assignment]
        try:
            start = time.perf_counter()
            feats = [cloud.cloud_patch(c) for c in clouds]
            return time.perf_counter() - start, feats
        finally:
            cloud._icp_to_ground, cloud._fine_normals = fast  # type: ignore[assignment]

    def ours() -> float:
        seconds = run((fast[0], timed_normals))[0]
        total[0] += seconds
        return seconds / n

    _, got = run(fast)
    _, want = run(previous)
    worst = max(float(np.abs(a - b).max()) for a, b in zip(got, want, strict=True))
    assert worst <= 1e-9, f"cloud-patch differs from the Open3D path by {worst:.3g}"
    times = interleave({"open3d": lambda: run(previous)[0] / n, "ours": ours}, repeat)
    share = normals_time[0] / total[0]
    ratio = statistics.median(times["open3d"]) / statistics.median(times["ours"])
    row(f"cloud-patch, {n} walas12 Kinect clouds", spread(times["ours"], 1e3) + " ms/patch "
        f"(fine normals {100 * share:.0f} % of it; features within {worst:.1g} of the previous)",
        "previous: Open3D ICP + estimate_normals of crop + margin "
        + spread(times["open3d"], 1e3) + " ms/patch", ratio, "<= 10 ms",
        statistics.median(times["ours"]) * 1e3 <= 10, before)  # fmt: skip


def compile_terrainctl() -> None:
    """Write terrainctl's bytecode before measuring, as an installed package has it. With
    PYTHONDONTWRITEBYTECODE set (or a read-only tree) every child would compile terrainctl
    from source again (0.1-0.25 s), while the baseline's rosbags comes compiled."""
    import compileall

    import terrainctl

    compileall.compile_dir(Path(terrainctl.__file__).parent, quiet=1)


def train_rows(repeat: int, sizes: tuple[int, ...]) -> None:
    """One svm-rbf fit at fixed C, gamma: the saved-model path (selection excluded) against
    plain sklearn (bench_train.py part (f) also times the inner-fold calibration before)."""
    for n in sizes:
        before = load()
        ways = {k: v for k, v in bt.one_fit_ways(n, jobs=2).items() if k != "main"}

        def timed(fn: Callable[[], None]) -> Callable[[], float]:
            def run() -> float:
                start = time.perf_counter()
                fn()
                return time.perf_counter() - start

            return run

        times = interleave({name: timed(fn) for name, fn in ways.items()}, repeat)
        ratio = statistics.median(times["terrainctl"]) / statistics.median(times["sklearn"])
        row(f"train one svm-rbf fit (C 8, gamma 2^-7), {n:,} rows x 168, 12 classes, --jobs 2",
            spread(times["terrainctl"]) + " s (final fit + sigmoid maps on the selection's "
            "out-of-fold decisions)", "MinMaxScaler → SVC fit " + spread(times["sklearn"]) + " s",
            ratio, "<= 1.2x", ratio <= 1.2, before)  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="small inputs, 2 repeats")
    parser.add_argument("--only", default="startup,ingest,depth,tactile,quadtree,cloud,train")
    args = parser.parse_args()
    repeat = 2 if args.quick else args.repeat
    only = set(args.only.split(","))
    OUT.mkdir(parents=True, exist_ok=True)
    compile_terrainctl()
    print(f"date {datetime.now(UTC).isoformat(timespec='seconds')}; {cpu_model()}, "
          f"{os.cpu_count()} CPUs; load average (1/5 min) {load()}; "
          f"python {platform.python_version()}; {repeat} repeats, interleaved; "
          "each row: median [min-max]; terrainctl bytecode compiled first", flush=True)  # fmt: skip
    n_ft = 20_000 if args.quick else 200_000
    if "startup" in only:
        startup_rows(repeat)
    if "ingest" in only:
        ingest_row(f"ingest {n_ft:,} WrenchStamped, ROS2 MCAP, whole process", ros2_wrench(n_ft),
                   repeat, 5.0, n_ft)  # fmt: skip
        ingest_row(f"ingest {n_ft:,} WrenchStamped, ROS1 bag, whole process", ros1_wrench(n_ft),
                   repeat, 4.0, n_ft)  # fmt: skip
    if "depth" in only:
        depth_row(50 if args.quick else 500, repeat)
    if "tactile" in only:
        tactile_rows(repeat, 2000 if args.quick else 10_000)
    if "quadtree" in only:
        quadtree_rows(repeat, 32 if args.quick else 128)
    if "cloud" in only:
        cloud_rows(repeat, 3 if args.quick else 8)
    if "train" in only:
        train_rows(repeat, (1000,) if args.quick else (4000, 16000))
    print(f"done; load average {load()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
