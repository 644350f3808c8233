"""Throughput and memory of ``terrainctl.stages.ingest`` beside the simplest code that does the job.

Two workloads, generated once and cached under ``benchmarks/out/`` (git-ignored):

(a) Fixed-layout messages: a ROS2 MCAP bag of ``geometry_msgs/msg/WrenchStamped`` at 1 kHz.
    Contenders: a plain ``rosbags.highlevel.AnyReader`` loop that deserializes every message
    and appends the stamp and the six values to Python lists, against ``ingest`` (which also
    writes Parquet). Reported in messages per second.

(b) Images: a ROS2 MCAP bag of 320x240 16UC1 depth images plus confidence maps with the same
    header stamps, at 30 Hz. Contenders: two raw reads that decode nothing and sum payload
    bytes (``mcap``'s ``NonSeekingReader.iter_messages()`` and a plain rosbags
    ``AnyReader([path]).messages()`` loop), against ``ingest``. Reported in MB/s of message
    payload (1 MB = 10**6 bytes).

(b') Peak RSS, each measured in a fresh child process: ingest of that bag and of a 5x larger
    bag from the same generator (does peak memory grow with the bag?), the raw read, and
    the import and interpreter floors.

(b'') Where the time goes: in-process timings of the passes over the depth bag (file read,
    sha256, terrainctl's own container pass, numpy decode, Parquet write, full ingest). The
    passes that read the file run once with its pages evicted from the page cache first
    ("cold-ish") and once warm; decode and write work from memory and run once.

Every repeat runs each contender once, the order flipping from one repeat to the next; one
untimed warm-up run of each precedes the repeats. Medians and ratios of medians are
reported (the machine may be shared and noisy); ``--json`` also writes every raw timing.

Run: ``.venv/bin/python benchmarks/bench_ingest.py [--quick] [--repeat N] [--json OUT.json]``
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import importlib.metadata
import json
import mmap
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from mcap.reader import NonSeekingReader
from numpy.typing import NDArray
from rich.console import Console
from rich.table import Table
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from terrainctl.io.dataset import content_sha256  # type: ignore[import-untyped, unused-ignore]
from terrainctl.io.logs.sources import (  # type: ignore[import-untyped, unused-ignore]
    ChunkMessages,
    open_source,
)
from terrainctl.stages.ingest import ingest  # type: ignore[import-untyped, unused-ignore]

BENCH_DIR = Path(__file__).resolve().parent
OUT_DIR = BENCH_DIR / "out"
GENERATOR_VERSION = 1  # bump when the generated content changes, to invalidate the cache

FT_TOPIC = "/foot/ft"
FT_TYPE = "geometry_msgs/msg/WrenchStamped"
FT_RATE_HZ = 1000.0
DEPTH_TOPIC = "/ds325/depth"
CONF_TOPIC = "/ds325/confidence"
IMAGE_TYPE = "sensor_msgs/msg/Image"
IMAGE_RATE_HZ = 30.0
IMAGE_H, IMAGE_W = 240, 320
T0_NS = 1_700_000_000 * 1_000_000_000

FULL = {"n_ft": 200_000, "n_images": 200, "n_images_large": 1000, "repeat": 5}
QUICK = {"n_ft": 20_000, "n_images": 40, "n_images_large": 200, "repeat": 2}
TARGET_FT_RATIO = 5.0  # terrainctl msg/s over the AnyReader loop's
TARGET_IMAGE_RATIO = 0.70  # terrainctl MB/s over the raw container read rate (NonSeekingReader)
PAYLOAD_ROW_GROUP_BYTES = 32 * 2**20  # the write floor's row groups, like terrainctl's cap

Contender = Callable[[], tuple[float, Any]]  # () -> (seconds, result)


# --------------------------------------------------------------------------- generation


def _cached_bag(name: str, params: dict[str, Any], write: Callable[[Path], None]) -> Path:
    """Path of the ``.mcap`` storage file of a cached bag, writing the bag first if needed.

    The bag lives in ``OUT_DIR/<name>/bag/``; ``params.json`` beside it records what was
    generated, and a cache whose parameters differ is rewritten. The bag is written into a
    staging directory that is renamed into place, so an interrupted run leaves no half bag.
    """
    final = OUT_DIR / name
    marker = final / "params.json"
    if marker.is_file() and json.loads(marker.read_text()) == params:
        found = sorted((final / "bag").glob("*.mcap"))
        if len(found) == 1:
            return found[0]
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=OUT_DIR))
    staging.chmod(0o755)
    try:
        write(staging / "bag")
        (staging / "params.json").write_text(json.dumps(params, indent=2) + "\n")
        shutil.rmtree(final, ignore_errors=True)
        staging.rename(final)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return next((final / "bag").glob("*.mcap"))


def wrench_series(n: int, seed: int = 7) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Header stamps (ns) and ``fx fy fz tx ty tz`` of ``n`` foot force/torque samples at 1 kHz.

    A walking foot: stride frequency wandering around 1.1 Hz, 60 % stance with a half-sine
    normal load of about 260 N, braking-then-propulsion shear, small torques, a slow offset
    drift and sensor noise, so no two messages are alike.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FT_RATE_HZ
    stride_hz = 1.1 + 0.1 * np.sin(2 * np.pi * t / 20.0)
    phase = np.cumsum(stride_hz) / FT_RATE_HZ % 1.0
    stance = phase < 0.6
    s = np.where(stance, phase / 0.6, 0.0)
    load = np.where(stance, np.sin(np.pi * s), 0.0)
    drift = 0.8 * np.sin(2 * np.pi * t / 60.0)
    fz = 260.0 * load + drift + rng.normal(0.0, 0.8, n)
    fx = -35.0 * load * np.cos(np.pi * s) + rng.normal(0.0, 0.5, n)
    fy = 9.0 * load * np.sin(2 * np.pi * s) + rng.normal(0.0, 0.5, n)
    tx = 0.04 * fy + rng.normal(0.0, 0.02, n)
    ty = -0.04 * fx + rng.normal(0.0, 0.02, n)
    tz = 0.3 * load * np.sin(np.pi * s) + rng.normal(0.0, 0.01, n)
    stamps = T0_NS + np.round(np.arange(n) * 1e9 / FT_RATE_HZ).astype(np.int64)
    return stamps, np.column_stack([fx, fy, fz, tx, ty, tz])


def write_wrench_bag(bag: Path, n: int, typestore: Typestore) -> None:
    """Write ``n`` WrenchStamped messages (frame_id ``foot``) as a ROS2 MCAP bag at ``bag``."""
    types = typestore.types
    header_t, time_t = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    wrench_t, vector_t, stamped_t = (
        types["geometry_msgs/msg/Wrench"],
        types["geometry_msgs/msg/Vector3"],
        types[FT_TYPE],
    )
    stamps, values = wrench_series(n)
    latency = 300_000 + np.random.default_rng(8).integers(0, 200_000, n)  # 0.3-0.5 ms
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(FT_TOPIC, FT_TYPE, typestore=typestore)
        for stamp, row, lag in zip(stamps.tolist(), values.tolist(), latency.tolist(), strict=True):
            msg = stamped_t(
                header=header_t(
                    stamp=time_t(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000),
                    frame_id="foot",
                ),
                wrench=wrench_t(
                    force=vector_t(x=row[0], y=row[1], z=row[2]),
                    torque=vector_t(x=row[3], y=row[4], z=row[5]),
                ),
            )
            writer.write(conn, stamp + lag, typestore.serialize_cdr(msg, FT_TYPE))


def depth_frame(i: int, rng: np.random.Generator) -> tuple[NDArray[np.uint16], NDArray[np.uint16]]:
    """Depth (mm, 300..3000, 0 = no return) and confidence (16UC1) of frame ``i``.

    A tilted camera over the ground (near at the bottom rows, far at the top) with a box
    obstacle sweeping across, range-proportional noise, dropouts and out-of-range pixels.
    """
    rows = np.arange(IMAGE_H, dtype=np.float64)[:, None]
    cols = np.arange(IMAGE_W, dtype=np.float64)[None, :]
    ground = 450.0 + 2900.0 * (1.0 - rows / (IMAGE_H - 1)) ** 1.8 + 0.0 * cols
    depth = ground.copy()
    cx = (40 + 6 * i) % (IMAGE_W + 80) - 40
    box = (np.abs(cols - cx) < 35) & (rows > 90) & (rows < 200)
    depth = np.where(box, 900.0 + 40.0 * np.sin(i / 7.0), depth)
    depth = depth * (1.0 + rng.normal(0.0, 0.006, depth.shape))
    confidence = 1800.0 * (600.0 / depth) ** 2 + rng.normal(0.0, 25.0, depth.shape)
    invalid = (depth > 3000.0) | (rng.random(depth.shape) < 0.03)
    depth_mm = np.where(invalid, 0.0, np.clip(depth, 300.0, 3000.0))
    confidence = np.where(invalid, 0.0, np.clip(confidence, 1.0, 4095.0))
    return np.rint(depth_mm).astype(np.uint16), np.rint(confidence).astype(np.uint16)


def write_depth_bag(bag: Path, n: int, typestore: Typestore) -> None:
    """Write ``n`` depth images and ``n`` confidence maps (same stamps, 30 Hz) at ``bag``."""
    types = typestore.types
    header_t, time_t = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    image_t = types[IMAGE_TYPE]
    rng = np.random.default_rng(11)

    def image(stamp: int, pixels: NDArray[np.uint16]) -> Any:
        return image_t(
            header=header_t(
                stamp=time_t(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000),
                frame_id="ds325_depth_optical_frame",
            ),
            height=IMAGE_H,
            width=IMAGE_W,
            encoding="16UC1",
            is_bigendian=0,
            step=IMAGE_W * 2,
            data=pixels.astype("<u2").view(np.uint8).ravel(),
        )

    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        depth_conn = writer.add_connection(DEPTH_TOPIC, IMAGE_TYPE, typestore=typestore)
        conf_conn = writer.add_connection(CONF_TOPIC, IMAGE_TYPE, typestore=typestore)
        for i in range(n):
            stamp = T0_NS + round(i * 1e9 / IMAGE_RATE_HZ)
            depth, confidence = depth_frame(i, rng)
            raw_depth = typestore.serialize_cdr(image(stamp, depth), IMAGE_TYPE)
            raw_conf = typestore.serialize_cdr(image(stamp, confidence), IMAGE_TYPE)
            writer.write(depth_conn, stamp + 5_000_000, raw_depth)
            writer.write(conf_conn, stamp + 6_000_000, raw_conf)


def depth_bag(n: int, typestore: Typestore) -> Path:
    """The cached ``.mcap`` file of the ``n``-image depth bag (written on first use)."""
    params = {"version": GENERATOR_VERSION, "n": n, "rate_hz": IMAGE_RATE_HZ,
              "size": [IMAGE_W, IMAGE_H]}  # fmt: skip
    return _cached_bag(f"depth_{n}", params, lambda bag: write_depth_bag(bag, n, typestore))


# --------------------------------------------------------------------------- contenders


class IngestFailedError(RuntimeError):
    """terrainctl raised, or returned an error row or an unexpected message count."""


def anyreader_wrench(path: Path, typestore: Typestore) -> int:
    """Baseline (a): AnyReader loop appending the stamp and six values to lists; message count."""
    stamps: list[int] = []
    fx: list[float] = []
    fy: list[float] = []
    fz: list[float] = []
    tx: list[float] = []
    ty: list[float] = []
    tz: list[float] = []
    with AnyReader([path], default_typestore=typestore) as reader:
        for conn, _log_time, raw in reader.messages():
            msg: Any = reader.deserialize(raw, conn.msgtype)
            stamp = msg.header.stamp
            stamps.append(stamp.sec * 1_000_000_000 + stamp.nanosec)
            force, torque = msg.wrench.force, msg.wrench.torque
            fx.append(force.x)
            fy.append(force.y)
            fz.append(force.z)
            tx.append(torque.x)
            ty.append(torque.y)
            tz.append(torque.z)
    return len(stamps)


def raw_mcap_payload(path: Path) -> int:
    """Baseline (b): bytes of message payload in the file, read with mcap, nothing decoded."""
    total = 0
    with path.open("rb") as stream:
        for _schema, _channel, message in NonSeekingReader(stream).iter_messages():
            total += len(message.data)
    return total


def anyreader_payload(path: Path) -> int:
    """Baseline (b): the plain rosbags raw read, ``len(rawdata)`` summed, nothing deserialized."""
    total = 0
    with AnyReader([path]) as reader:
        for _conn, _log_time, rawdata in reader.messages():
            total += len(rawdata)
    return total


def terrainctl_ingest(path: Path, captures: Path, expected: int) -> int:
    """Run ``ingest(path, captures, force=True)``; its message count, or IngestFailedError."""
    try:
        summary = ingest(path, captures, force=True)
    except Exception as err:
        raise IngestFailedError(f"ingest raised {type(err).__name__}: {err}") from err
    row = summary.recordings[0]
    if row["error"] is not None:
        raise IngestFailedError(f"ingest returned an error row: {row['error']}")
    if row["n_messages"] != expected:
        msg = f"ingest read {row['n_messages']} messages, the file holds {expected}"
        raise IngestFailedError(msg)
    return int(row["n_messages"])


@contextlib.contextmanager
def scratch_dir() -> Any:
    """A fresh, empty captures directory under ``OUT_DIR/scratch``, removed afterwards."""
    base = OUT_DIR / "scratch"
    base.mkdir(parents=True, exist_ok=True)
    path = Path(tempfile.mkdtemp(dir=base))
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


def timed(func: Callable[[], Any]) -> Contender:
    """A contender that times the whole call of ``func``."""

    def run() -> tuple[float, Any]:
        start = time.perf_counter()
        result = func()
        return time.perf_counter() - start, result

    return run


def ingest_contender(path: Path, expected: int) -> Contender:
    """A contender that ingests ``path`` into a fresh scratch directory (its removal untimed)."""

    def run() -> tuple[float, int]:
        with scratch_dir() as captures:
            start = time.perf_counter()
            n = terrainctl_ingest(path, captures, expected)
            elapsed = time.perf_counter() - start
        return elapsed, n

    return run


# --------------------------------------------------------------------------- timing


@dataclass
class Series:
    """Timings of one contender: seconds per repeat, or the error that stopped it."""

    name: str
    seconds: list[float] = field(default_factory=list)
    order: list[int] = field(default_factory=list)  # position (0 = first) in each repeat
    result: int | None = None
    error: str | None = None

    @property
    def median_s(self) -> float | None:
        """Median wall time in seconds, None when nothing was timed."""
        return statistics.median(self.seconds) if self.seconds else None


def run_alternating(
    contenders: dict[str, Contender], repeat: int, console: Console, label: str
) -> dict[str, Series]:
    """One untimed warm-up of each, then ``repeat`` rounds with the order flipped every round.

    A contender that raises is not run again; its error message is kept in its Series.
    """
    series = {name: Series(name) for name in contenders}
    names = list(contenders)
    for name in names:
        try:
            series[name].result = contenders[name]()[1]
        except Exception as err:  # reported; the other contenders go on
            series[name].error = str(err) if isinstance(err, IngestFailedError) else repr(err)
            console.print(f"  [red]{label} {name}: {series[name].error}[/red]")
    for r in range(repeat):
        order = names if r % 2 == 0 else names[::-1]
        parts = []
        for pos, name in enumerate(order):
            s = series[name]
            if s.error is not None:
                continue
            try:
                elapsed, s.result = contenders[name]()
            except Exception as err:  # reported; the other contenders go on
                s.error = str(err) if isinstance(err, IngestFailedError) else repr(err)
                console.print(f"  [red]{label} {name}: {s.error}[/red]")
                continue
            s.seconds.append(elapsed)
            s.order.append(pos)
            parts.append(f"{name} {elapsed:.3f} s")
        console.print(f"  {label} repeat {r + 1}/{repeat}: " + ", ".join(parts))
    return series


# --------------------------------------------------------------------------- peak RSS

INGEST_CHILD = """
import json, sys, time
t0 = time.perf_counter()
from pathlib import Path
from terrainctl.stages.ingest import ingest  # type: ignore[import-untyped, unused-ignore]
t1 = time.perf_counter()
summary = ingest(Path(sys.argv[1]), Path(sys.argv[2]), force=True)
t2 = time.perf_counter()
row = summary.recordings[0]
print(json.dumps({"import_s": t1 - t0, "run_s": t2 - t1,
                  "n_messages": row["n_messages"], "error": row["error"]}))
"""

RAW_CHILD = """
import json, sys, time
t0 = time.perf_counter()
from mcap.reader import NonSeekingReader
t1 = time.perf_counter()
total = 0
with open(sys.argv[1], "rb") as stream:
    for _schema, _channel, message in NonSeekingReader(stream).iter_messages():
        total += len(message.data)
t2 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "run_s": t2 - t1, "payload_bytes": total}))
"""

IMPORT_CHILD = "import terrainctl.stages.ingest"
PASS_CHILD = "pass"
# name -> (code, argv templates); measured in this order, reversed every other repeat.
# {small} is the (b) depth bag, {large} the bag with n_images_large images.
RSS_CHILDREN: dict[str, tuple[str, tuple[str, ...]]] = {
    "ingest": (INGEST_CHILD, ("{small}", "{captures}")),
    "ingest_large": (INGEST_CHILD, ("{large}", "{captures}")),
    "raw_read": (RAW_CHILD, ("{small}",)),
    "raw_read_large": (RAW_CHILD, ("{large}",)),
    "import_only": (IMPORT_CHILD, ()),
    "python_only": (PASS_CHILD, ()),
}

LAUNCHER = """
import json, resource, subprocess, sys
proc = subprocess.run(sys.argv[1:], capture_output=True, text=True)
usage = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"returncode": proc.returncode, "ru_maxrss": usage.ru_maxrss,
                  "stdout": proc.stdout, "stderr": proc.stderr[-2000:]}))
"""


@dataclass
class ChildRun:
    """One child process: its own peak RSS (MiB), exit code, and the JSON it printed."""

    maxrss_mib: float
    returncode: int
    report: dict[str, Any]
    stderr_tail: str


def _rss_mib(ru_maxrss: int) -> float:
    """``ru_maxrss`` in MiB (Linux reports KiB, macOS bytes)."""
    return ru_maxrss / 2**20 if sys.platform == "darwin" else ru_maxrss / 1024


def run_child(code: str, *args: str) -> ChildRun:
    """Run ``python -c code args`` in a fresh process and return its own peak RSS.

    The child is started by a small launcher process that reads
    ``getrusage(RUSAGE_CHILDREN).ru_maxrss`` once its only child has exited. Measuring a
    direct child of this process would be wrong on Linux: ``exec`` carries the RSS
    high-water mark of the forked parent into the child, so every child would report at
    least this (large) benchmark process's peak. The launcher is a bare Python whose own
    footprint is the floor of what can be measured (see the ``python -c pass`` row).
    """
    proc = subprocess.run(
        [sys.executable, "-c", LAUNCHER, sys.executable, "-c", code, *args],
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        return ChildRun(0.0, proc.returncode, {}, f"launcher failed: {proc.stderr[-2000:]}")
    launched = json.loads(proc.stdout.strip().splitlines()[-1])
    lines = launched["stdout"].strip().splitlines()
    ok = launched["returncode"] == 0 and lines
    report = json.loads(lines[-1]) if ok else {}
    return ChildRun(
        _rss_mib(launched["ru_maxrss"]), launched["returncode"], report, launched["stderr"]
    )


def child_error(run: ChildRun, expected: int | None) -> str | None:
    """Why a child run failed (the exact message), or None; ``expected``: ingest's count."""
    if run.returncode != 0:
        last = run.stderr_tail.strip().splitlines()
        return f"child exited {run.returncode}: {last[-1] if last else '(no stderr)'}"
    if expected is None:
        return None
    if run.report.get("error") is not None:
        return f"ingest returned an error row: {run.report['error']}"
    if run.report.get("n_messages") != expected:
        return f"ingest read {run.report.get('n_messages')} messages, the file holds {expected}"
    return None


def measure_rss(
    small: Path, large: Path, expected: dict[str, int], repeat: int, console: Console
) -> dict[str, Any]:
    """Peak RSS of ingest and the raw read of both bags, importing terrainctl and bare Python.

    One fresh child process per measurement; ``expected`` maps the ingest children to the
    message count their bag holds.
    """
    runs: dict[str, list[ChildRun]] = {name: [] for name in RSS_CHILDREN}
    errors: dict[str, str] = {}
    for r in range(repeat):
        order = list(runs) if r % 2 == 0 else list(runs)[::-1]
        for name in order:
            if name in errors:
                continue
            with scratch_dir() as captures:
                code, args = RSS_CHILDREN[name]
                argv = (a.format(small=small, large=large, captures=captures) for a in args)
                run = run_child(code, *argv)
            problem = child_error(run, expected.get(name))
            if problem is not None:
                errors[name] = problem
                console.print(f"  [red]rss {name}: {problem}[/red]")
                continue
            runs[name].append(run)
        console.print(
            f"  rss repeat {r + 1}/{repeat}: "
            + ", ".join(f"{n} {v[-1].maxrss_mib:.0f} MiB" for n, v in runs.items() if v),
            soft_wrap=True,
        )
    return {"runs": {k: [asdict(x) for x in v] for k, v in runs.items()}, "errors": errors}


# --------------------------------------------------------------------------- where the time goes


def evict_from_page_cache(path: Path) -> bool:
    """Ask the kernel to drop the file's cached pages (``posix_fadvise`` DONTNEED).

    Affects only this file; False where the call does not exist (macOS). The pages are
    clean, so the kernel may drop them all; ``page_cache_fraction`` checks that it did.
    """
    if not hasattr(os, "posix_fadvise"):
        return False
    fd = os.open(path, os.O_RDONLY)
    try:
        os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
    finally:
        os.close(fd)
    return True


def page_cache_fraction(path: Path) -> float | None:
    """Fraction of the file's pages in the page cache (Linux ``mincore``), None if unknown."""
    size = path.stat().st_size
    if not sys.platform.startswith("linux") or size == 0:
        return None
    pages = (size + mmap.PAGESIZE - 1) // mmap.PAGESIZE
    vec = (ctypes.c_ubyte * pages)()
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        with (
            path.open("rb") as stream,
            mmap.mmap(stream.fileno(), size, prot=mmap.PROT_READ) as mapped,
        ):
            view = np.frombuffer(mapped, dtype=np.uint8)
            rc = libc.mincore(ctypes.c_void_p(view.ctypes.data), ctypes.c_size_t(size), vec)
            del view  # the mapping cannot close while a view of it exists
    except (OSError, AttributeError, ValueError):
        return None
    if rc != 0:
        return None
    return float(np.count_nonzero(np.frombuffer(bytes(vec), dtype=np.uint8) & 1)) / pages


def read_file_bytes(path: Path) -> int:
    """Floor of any pass over the file: read it in 4 MiB blocks into one reused buffer."""
    buffer = bytearray(4 * 2**20)
    total = 0
    with path.open("rb", buffering=0) as stream:
        while n := stream.readinto(buffer):
            total += n
    return total


def source_payload(path: Path) -> int:
    """terrainctl's container pass, ``open_source(path).items()``: payload bytes, no decoding."""
    total = 0
    with open_source(path) as source:
        for item in source.items():
            if isinstance(item, ChunkMessages):
                total += int(item.batch.lengths.sum())
            else:
                total += len(item.data)
    return total


def depth_frames(
    path: Path, typestore: Typestore
) -> tuple[list[int], list[NDArray[np.uint16]], list[NDArray[np.uint16]]]:
    """Stamps, depth and confidence pixels of the depth bag, decoded by rosbags (untimed)."""
    stamps: list[int] = []
    frames: dict[str, list[NDArray[np.uint16]]] = {DEPTH_TOPIC: [], CONF_TOPIC: []}
    with AnyReader([path], default_typestore=typestore) as reader:
        for conn, _t, raw in reader.messages():
            msg: Any = reader.deserialize(raw, conn.msgtype)
            pixels = np.frombuffer(msg.data, dtype="<u2").reshape(msg.height, msg.width)
            frames[conn.topic].append(pixels)
            if conn.topic == DEPTH_TOPIC:
                stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
    return stamps, frames[DEPTH_TOPIC], frames[CONF_TOPIC]


def decode_floor(frames: list[NDArray[np.uint16]]) -> list[NDArray[np.float32]]:
    """uint16 mm → float32 metres with NaN for 0, frame by frame: terrainctl's arithmetic."""
    out = []
    for pixels in frames:
        depth = pixels.astype(np.float32) * np.float32(0.001)
        depth[pixels == 0] = np.nan
        out.append(depth)
    return out


def _binary_column(arrays: list[NDArray[Any]]) -> pa.Array:
    """A large_binary column holding each array's bytes, built with one copy."""
    sizes = np.fromiter((a.nbytes for a in arrays), np.int64, len(arrays))
    offsets = np.zeros(len(arrays) + 1, dtype=np.int64)
    np.cumsum(sizes, out=offsets[1:])
    data = np.concatenate([a.reshape(-1).view(np.uint8) for a in arrays])
    return pa.LargeBinaryArray.from_buffers(
        pa.large_binary(), len(arrays), [None, pa.py_buffer(offsets), pa.py_buffer(data)]
    )


def write_floor(
    out: Path,
    stamps: list[int],
    depth: list[NDArray[np.float32]],
    confidence: list[NDArray[np.uint16]],
) -> int:
    """Write t_ns, float32 depth and uint16 confidence uncompressed to Parquet; file bytes."""
    table = pa.table(
        {
            "t_ns": pa.array(stamps, pa.int64()),
            "depth": _binary_column(depth),
            "confidence": _binary_column(confidence),
        }
    )
    row_bytes = depth[0].nbytes + confidence[0].nbytes
    rows = max(1, PAYLOAD_ROW_GROUP_BYTES // row_bytes)
    pq.write_table(table, out, compression="none", use_dictionary=False, row_group_size=rows)
    return out.stat().st_size


def _dir_bytes(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


# name -> (label, reads the bag file); the order of the rows in the report
STAGES: dict[str, tuple[str, bool]] = {
    "file_read": ("read the file's bytes (4 MiB readinto)", True),
    "sha256": ("sha256 of the file (content_sha256)", True),
    "source_pass": ("terrainctl container pass (open_source .items())", True),
    "decode": ("decode depth u16 mm -> f32 m (numpy, in memory)", False),
    "write": ("write Parquet f32 depth + u16 conf (pyarrow)", False),
    "ingest": ("full ingest (+ Parquet)", True),
}


def stage_breakdown(
    path: Path, payload: int, n_images: int, typestore: Typestore, repeat: int, console: Console
) -> dict[str, Any]:
    """(b''): each pass over the depth bag timed in-process, cold-ish and warm, per repeat.

    A stage that reads the bag runs twice per repeat: once right after the file's pages
    were evicted from the page cache (cold-ish: on a VM the virtual disk may still be
    served from the host's cache), then again at once (warm). The decode and write stages
    work on data already in memory and run once. The order of the stages flips from one
    repeat to the next, as elsewhere; one untimed warm-up of each comes first.
    """
    stamps, depth_u16, conf_u16 = depth_frames(path, typestore)
    decoded = decode_floor(depth_u16)
    file_bytes = path.stat().st_size
    reference_sha = content_sha256(path)
    facts: dict[str, Any] = {
        "file_bytes": file_bytes,
        "payload_bytes": payload,
        "depth_u16_bytes": sum(a.nbytes for a in depth_u16),
        "depth_f32_bytes": sum(a.nbytes for a in decoded),
        "confidence_bytes": sum(a.nbytes for a in conf_u16),
    }

    def check(name: str, value: Any) -> None:
        wanted = {"file_read": file_bytes, "sha256": reference_sha, "source_pass": payload}
        if name in wanted and value != wanted[name]:
            msg = f"{name} returned {value!r}, expected {wanted[name]!r}"
            raise IngestFailedError(msg)

    def write_stage() -> tuple[float, Any]:  # the file's removal is not timed
        with scratch_dir() as out:
            start = time.perf_counter()
            size = write_floor(out / "depth.parquet", stamps, decoded, conf_u16)
            return time.perf_counter() - start, size

    def ingest_stage() -> tuple[float, Any]:  # nor is the removal of the captures
        with scratch_dir() as captures:
            start = time.perf_counter()
            terrainctl_ingest(path, captures, 2 * n_images)
            return time.perf_counter() - start, _dir_bytes(captures)

    stages: dict[str, Callable[[], tuple[float, Any]]] = {
        "file_read": timed(lambda: read_file_bytes(path)),
        "sha256": timed(lambda: content_sha256(path)),
        "source_pass": timed(lambda: source_payload(path)),
        "decode": timed(lambda: len(decode_floor(depth_u16))),
        "write": write_stage,
        "ingest": ingest_stage,
    }
    record: dict[str, dict[str, Any]] = {
        name: {"cold_s": [], "warm_s": [], "resident_after_evict": []} for name in stages
    }
    errors: dict[str, str] = {}
    for name, func in stages.items():  # warm-up, and the output sizes
        try:
            value = func()[1]
            check(name, value)
        except Exception as err:  # reported; the other stages go on
            errors[name] = str(err) if isinstance(err, IngestFailedError) else repr(err)
            console.print(f"  [red](b'') {name}: {errors[name]}[/red]")
            continue
        if name == "write":
            facts["write_floor_file_bytes"] = value
        elif name == "ingest":
            facts["ingest_output_bytes"] = value
    names = list(stages)
    for r in range(repeat):
        order = names if r % 2 == 0 else names[::-1]
        parts = []
        for name in order:
            if name in errors:
                continue
            func, rec, reads_file = stages[name], record[name], STAGES[name][1]
            try:
                if reads_file:
                    evict_from_page_cache(path)
                    rec["resident_after_evict"].append(page_cache_fraction(path))
                    elapsed, value = func()
                    check(name, value)
                    rec["cold_s"].append(elapsed)
                elapsed, value = func()
                check(name, value)
                rec["warm_s"].append(elapsed)
            except Exception as err:  # reported; the other stages go on
                errors[name] = str(err) if isinstance(err, IngestFailedError) else repr(err)
                console.print(f"  [red](b'') {name}: {errors[name]}[/red]")
                continue
            cold = f"{1e3 * rec['cold_s'][-1]:.1f}/" if reads_file else ""
            parts.append(f"{name} {cold}{1e3 * rec['warm_s'][-1]:.1f}")
        console.print(
            f"  (b'') repeat {r + 1}/{repeat} (ms, cold-ish/warm): " + ", ".join(parts),
            soft_wrap=True,
        )
    return {"stages": record, "facts": facts, "errors": errors}


# --------------------------------------------------------------------------- checks


def check_ft_table(path: Path, n: int, typestore: Typestore) -> str | None:
    """Ingest once and compare the ft table with the values AnyReader decodes (untimed)."""
    with scratch_dir() as captures:
        try:
            terrainctl_ingest(path, captures, n)
        except IngestFailedError as err:
            return str(err)
        files = list((captures / "ft").glob("*.parquet"))
        if len(files) != 1:
            return f"expected one ft table, found {len(files)}"
        table = pq.read_table(files[0], columns=["t_ns", "fx", "tz", "frame_id"])
    got_fx = np.asarray(table.column("fx"))
    got_t = np.asarray(table.column("t_ns"))
    ref_t: list[int] = []
    ref_fx: list[float] = []
    with AnyReader([path], default_typestore=typestore) as reader:
        for conn, _t, raw in reader.messages():
            msg: Any = reader.deserialize(raw, conn.msgtype)
            ref_t.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            ref_fx.append(msg.wrench.force.x)
    if (
        table.num_rows != n
        or not np.array_equal(got_t, ref_t)
        or not np.array_equal(got_fx, ref_fx)
    ):
        return "ft table differs from the decoded messages"
    if set(table.column("frame_id").to_pylist()) != {"foot"}:
        return "ft table frame_id is not 'foot'"
    return None


def check_depth_table(path: Path, n_images: int) -> str | None:
    """Ingest once and check the depth table has every frame, each with its confidence map."""
    with scratch_dir() as captures:
        try:
            terrainctl_ingest(path, captures, 2 * n_images)
        except IngestFailedError as err:
            return str(err)
        files = list((captures / "depth").glob("*.parquet"))
        if len(files) != 1:
            return f"expected one depth table, found {len(files)}"
        table = pq.read_table(files[0], columns=["t_ns", "confidence"])
    if table.num_rows != n_images:
        return f"depth table has {table.num_rows} rows, expected {n_images}"
    if table.column("confidence").null_count:
        return f"{table.column('confidence').null_count} depth rows have no confidence map"
    return None


# --------------------------------------------------------------------------- report


def machine_facts() -> dict[str, Any]:
    """Python, CPU, platform, package versions and the git state of the checkout."""
    cpu_model = ""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu_model = line.split(":", 1)[1].strip()
                break
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    versions: dict[str, str | None] = {}
    for pkg in ("terrainctl", "rosbags", "mcap", "pyarrow", "numpy"):
        try:
            versions[pkg] = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            versions[pkg] = None
    git: dict[str, Any] = {}
    with contextlib.suppress(OSError, subprocess.CalledProcessError):
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=BENCH_DIR, capture_output=True, text=True, check=True,
        ).stdout.strip()  # fmt: skip
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--", "src"],
            cwd=BENCH_DIR.parent, capture_output=True, text=True, check=True,
        ).stdout.strip()  # fmt: skip
        git = {"commit": head, "src_modified": bool(dirty), "src_status": dirty.splitlines()}
    return {
        "date_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "python": sys.version.split()[0],
        "implementation": platform.python_implementation(),
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu_model": cpu_model,
        "cpu_count": os.cpu_count(),
        "cpus_usable": affinity,
        "packages": versions,
        "git": git,
    }


def print_machine(console: Console, facts: dict[str, Any]) -> None:
    """The machine facts, one short line each."""
    pkgs = ", ".join(f"{k} {v}" for k, v in facts["packages"].items())
    git = facts["git"]
    rows = [
        ("date", facts["date_utc"]),
        ("python", f"{facts['python']} ({facts['implementation']})"),
        ("platform", f"{facts['platform']} ({facts['machine']})"),
        ("cpu", f"{facts['cpu_model'] or '?'}, {facts['cpu_count']} CPUs, "
                f"{facts['cpus_usable']} usable by this process"),
        ("packages", pkgs),
        ("git", f"{git.get('commit', '?')}, uncommitted in src/: "
                f"{' '.join(git.get('src_status', [])) or 'none'}"),
    ]  # fmt: skip
    for key, value in rows:
        console.print(f"{key:>9}: {value}", soft_wrap=True)


def _fmt(value: float | None, unit: str, digits: int = 0) -> str:
    return "n/a" if value is None else f"{value:,.{digits}f} {unit}"


def _spread(values: list[float]) -> str:
    return f"{min(values):,.0f}-{max(values):,.0f}" if values else ""


def _median(values: list[float]) -> float | None:
    return statistics.median(values) if values else None


def _ratio(num: float | None, den: float | None) -> float | None:
    return num / den if num and den else None


def summarize(results: dict[str, Any]) -> dict[str, Any]:
    """Medians, throughputs and ratios from the raw timings (stored under ``summary``)."""
    ft, img, stages = results["ft"], results["images"], results["stages"]
    n_ft, payload = ft["n_messages"], img["payload_bytes"]
    base_s, tc_s = ft["series"]["anyreader"].median_s, ft["series"]["terrainctl"].median_s
    series = img["series"]
    raw_s, any_s = series["raw_read"].median_s, series["anyreader_read"].median_s
    ing_s = series["terrainctl"].median_s
    base_rate = n_ft / base_s if base_s else None
    tc_rate = n_ft / tc_s if tc_s else None
    raw_mbs = payload / raw_s / 1e6 if raw_s else None
    any_mbs = payload / any_s / 1e6 if any_s else None
    ing_mbs = payload / ing_s / 1e6 if ing_s else None
    ft_ratio = _ratio(tc_rate, base_rate)
    img_ratio = _ratio(ing_mbs, raw_mbs)
    runs = img["rss"]["runs"]
    rss = {name: _median([r["maxrss_mib"] for r in v]) for name, v in runs.items()}
    cold = {name: _median([r["report"]["run_s"] for r in runs[name]]) for name in
            ("ingest", "ingest_large")}  # fmt: skip

    st = stages["stages"]
    cold_ms = {k: _median(v["cold_s"]) for k, v in st.items()}
    warm_ms = {k: _median(v["warm_s"]) for k, v in st.items()}
    per_round_rest = [
        i - h - p
        for i, h, p in zip(
            st["ingest"]["warm_s"], st["sha256"]["warm_s"], st["source_pass"]["warm_s"],
            strict=False,
        )
    ]  # fmt: skip
    isolated = [warm_ms[k] for k in ("sha256", "source_pass", "decode", "write")]
    sum_isolated = sum(x for x in isolated if x is not None) if None not in isolated else None
    sha_bound = payload / warm_ms["sha256"] / 1e6 if warm_ms["sha256"] else None
    return {
        "ft_anyreader_msg_per_s": base_rate,
        "ft_terrainctl_msg_per_s": tc_rate,
        "ft_ratio": ft_ratio,
        "ft_target_met": ft_ratio is not None and ft_ratio >= TARGET_FT_RATIO,
        "img_raw_mb_per_s": raw_mbs,
        "img_anyreader_mb_per_s": any_mbs,
        "img_terrainctl_mb_per_s": ing_mbs,
        "img_ratio": img_ratio,
        "img_ratio_anyreader": _ratio(ing_mbs, any_mbs),
        "img_target_met": img_ratio is not None and img_ratio >= TARGET_IMAGE_RATIO,
        "rss_median_mib": rss,
        "rss_ingest_large_over_small": _ratio(rss["ingest_large"], rss["ingest"]),
        "rss_raw_read_large_over_small": _ratio(rss["raw_read_large"], rss["raw_read"]),
        "img_cold_ingest_median_s": cold["ingest"],
        "img_large_cold_ingest_median_s": cold["ingest_large"],
        "stage_cold_median_s": cold_ms,
        "stage_warm_median_s": warm_ms,
        "stage_rest_of_ingest_median_s": _median(per_round_rest),
        "stage_sum_isolated_s": sum_isolated,
        "sha256_bound_mb_per_s": sha_bound,
        "sha256_bound_ratio_raw": _ratio(sha_bound, raw_mbs),
        "sha256_bound_ratio_anyreader": _ratio(sha_bound, any_mbs),
    }


def _pct(ratio: float | None) -> str:
    return "n/a" if ratio is None else f"{100 * ratio:.0f} %"


def print_report(console: Console, results: dict[str, Any], summary: dict[str, Any]) -> None:
    """The tables of medians, ratios and targets, then any errors."""
    ft, img = results["ft"], results["images"]
    n_ft, payload = ft["n_messages"], img["payload_bytes"]
    n_small, n_large = img["n_images"], img["n_images_large"]

    def rates(series: Series, scale: float) -> str:
        return _spread([scale / s for s in series.seconds])

    def met(flag: bool, value: float | None) -> str:
        if value is None:
            return "[red]n/a[/red]"
        return "[green]yes[/green]" if flag else "[red]no[/red]"

    table = Table(title=f"terrainctl ingest benchmark ({results['repeat']} repeats, medians)")
    for col in ("measurement", "median", "range over repeats", "ratio", "target", "met"):
        table.add_column(col, justify="left" if col == "measurement" else "right")
    s = ft["series"]
    table.add_row(
        f"(a) AnyReader loop, {n_ft:,} WrenchStamped",
        _fmt(summary["ft_anyreader_msg_per_s"], "msg/s"),
        rates(s["anyreader"], n_ft), "", "", "",
    )  # fmt: skip
    table.add_row(
        "(a) terrainctl ingest (+ Parquet)",
        _fmt(summary["ft_terrainctl_msg_per_s"], "msg/s"),
        rates(s["terrainctl"], n_ft),
        _fmt(summary["ft_ratio"], "x", 2),
        f">= {TARGET_FT_RATIO:g}x",
        met(summary["ft_target_met"], summary["ft_ratio"]),
    )
    s = img["series"]
    mb = payload / 1e6
    table.add_row(
        f"(b) NonSeekingReader raw read, {img['n_messages']} images, {mb:.1f} MB",
        _fmt(summary["img_raw_mb_per_s"], "MB/s", 1),
        rates(s["raw_read"], mb), "", "", "",
    )  # fmt: skip
    table.add_row(
        "(b) rosbags AnyReader raw read (no deserialize)",
        _fmt(summary["img_anyreader_mb_per_s"], "MB/s", 1),
        rates(s["anyreader_read"], mb), "", "", "",
    )  # fmt: skip
    ratio = summary["img_ratio"]
    table.add_row(
        "(b) terrainctl ingest, ratio to NonSeekingReader",
        _fmt(summary["img_terrainctl_mb_per_s"], "MB/s", 1),
        rates(s["terrainctl"], mb),
        _pct(ratio),
        f">= {100 * TARGET_IMAGE_RATIO:.0f} %",
        met(summary["img_target_met"], ratio),
    )
    table.add_row(
        "    terrainctl ingest, ratio to AnyReader raw read", "", "",
        _pct(summary["img_ratio_anyreader"]), "", "",
    )  # fmt: skip
    rss_runs = img["rss"]["runs"]
    rss_median = summary["rss_median_mib"]
    labels = {
        "ingest": (f"(b') peak RSS, ingest {n_small} images, fresh process", None),
        "ingest_large": (f"(b') peak RSS, ingest {n_large} images, fresh process",
                         summary["rss_ingest_large_over_small"]),
        "raw_read": (f"(b') peak RSS, NonSeekingReader {n_small} images (ref.)", None),
        "raw_read_large": (f"(b') peak RSS, NonSeekingReader {n_large} images (ref.)",
                           summary["rss_raw_read_large_over_small"]),
        "import_only": ("     peak RSS, python -c 'import terrainctl.stages.ingest'", None),
        "python_only": ("     peak RSS, python -c pass (measurement floor)", None),
    }  # fmt: skip
    for name, (label, growth) in labels.items():
        values = [r["maxrss_mib"] for r in rss_runs[name]]
        table.add_row(
            label,
            _fmt(rss_median[name], "MiB"),
            _spread(values),
            "" if growth is None else f"{growth:.2f} x",
            "",
            "",
        )
    for name, n_img, key in (
        ("ingest", n_small, "img_cold_ingest_median_s"),
        ("ingest_large", n_large, "img_large_cold_ingest_median_s"),
    ):
        cold = summary[key]
        size = img["payload_bytes"] if name == "ingest" else img["payload_bytes_large"]
        table.add_row(
            f"(b') ingest {n_img} images, first call, fresh process",
            _fmt(size / cold / 1e6 if cold else None, "MB/s", 1),
            _spread([size / r["report"]["run_s"] / 1e6 for r in rss_runs[name]]),
            "", "", "",
        )  # fmt: skip
    console.print(table)
    print_stages(console, results, summary)
    errors = [
        f"{part} {name}: {series.error}"
        for part in ("ft", "images")
        for name, series in results[part]["series"].items()
        if series.error
    ]
    errors += [f"rss {k}: {v}" for k, v in img["rss"]["errors"].items()]
    errors += [f"(b'') {k}: {v}" for k, v in results["stages"]["errors"].items()]
    errors += [f"check {k}: {v}" for k, v in results["checks"].items() if v]
    for line in errors:
        console.print(f"[red]ERROR[/red] {line}")


def print_stages(console: Console, results: dict[str, Any], summary: dict[str, Any]) -> None:
    """(b''): the table of passes over the depth bag, then what follows from it."""
    stages, img = results["stages"], results["images"]
    facts, record = stages["facts"], stages["stages"]
    cold, warm = summary["stage_cold_median_s"], summary["stage_warm_median_s"]
    ingest_s = warm["ingest"]
    sizes = {
        "file_read": facts["file_bytes"],
        "sha256": facts["file_bytes"],
        "source_pass": facts["file_bytes"],
        "decode": facts["depth_u16_bytes"],
        "write": facts.get("write_floor_file_bytes"),
        "ingest": facts["payload_bytes"],
    }
    table = Table(
        title=f"(b'') where the time goes: {img['n_images']} depth + {img['n_images']} "
        f"confidence images, file {facts['file_bytes'] / 1e6:.1f} MB "
        f"({results['repeat']} repeats, medians)"
    )
    for col in ("pass", "MB", "cold-ish", "warm", "warm MB/s", "% of ingest"):
        table.add_column(col, justify="left" if col == "pass" else "right")

    def ms(value: float | None) -> str:
        return "" if value is None else f"{1e3 * value:,.1f} ms"

    for name, (label, _reads) in STAGES.items():
        size, w = sizes[name], warm[name]
        table.add_row(
            label,
            "" if size is None else f"{size / 1e6:.1f}",
            ms(cold[name]),
            ms(w),
            _fmt(size / w / 1e6 if size and w else None, "MB/s", 0),
            _pct(_ratio(w, ingest_s)),
        )
    rest = summary["stage_rest_of_ingest_median_s"]
    table.add_row(
        "rest of ingest = ingest - sha256 - container pass", "", "", ms(rest), "",
        _pct(_ratio(rest, ingest_s)),
    )  # fmt: skip
    total = summary["stage_sum_isolated_s"]
    table.add_row(
        "sum of isolated sha256 + container pass + decode + write", "", "", ms(total), "",
        _pct(_ratio(total, ingest_s)),
    )  # fmt: skip
    console.print(table)
    resident = [x for v in record.values() for x in v["resident_after_evict"] if x is not None]
    if resident:
        console.print(
            f"  cold-ish: after each eviction {100 * min(resident):.0f}-"
            f"{100 * max(resident):.0f} % of the file's pages were still in the page cache"
        )
    else:
        console.print("  cold-ish: page-cache residency unknown on this platform")
    out = facts.get("ingest_output_bytes")
    if out:
        console.print(
            f"  ingest wrote {out / 1e6:.1f} MB ({out / facts['payload_bytes']:.2f} x the payload; "
            f"depth {facts['depth_u16_bytes'] / 1e6:.1f} MB as u16 in, "
            f"{facts['depth_f32_bytes'] / 1e6:.1f} MB as f32 out)",
            soft_wrap=True,
        )
    bound = summary["sha256_bound_mb_per_s"]
    if bound:
        console.print(
            f"  sha256 alone takes {ms(warm['sha256'])}: an ingest that hashes every byte on one "
            f"thread stays below {bound:,.0f} MB/s = {_pct(summary['sha256_bound_ratio_raw'])} of "
            f"the NonSeekingReader median, {_pct(summary['sha256_bound_ratio_anyreader'])} of "
            "the AnyReader read",
            soft_wrap=True,
        )


# --------------------------------------------------------------------------- main


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Command-line options."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument(
        "--quick", action="store_true", help="20,000 messages / 40 images (200 for RSS)"
    )
    parser.add_argument("--repeat", type=int, default=None, help="timed rounds (default 5; 2)")
    parser.add_argument("--json", type=Path, default=None, help="write raw timings here")
    args = parser.parse_args(argv)
    if args.repeat is not None and args.repeat < 1:
        parser.error("--repeat must be at least 1")
    return args


def main(argv: list[str] | None = None) -> int:
    """Run every workload, print the report; 1 when a contender or a check failed."""
    args = parse_args(argv)
    preset = QUICK if args.quick else FULL
    repeat = args.repeat or preset["repeat"]
    n_ft, n_images, n_large = preset["n_ft"], preset["n_images"], preset["n_images_large"]
    console = Console(highlight=False)
    if not console.is_terminal:
        console = Console(highlight=False, width=120)  # a log file: do not wrap at 80
    facts = machine_facts()
    print_machine(console, facts)
    typestore = get_typestore(Stores.ROS2_HUMBLE)

    start = time.perf_counter()
    ft_path = _cached_bag(
        f"wrench_{n_ft}",
        {"version": GENERATOR_VERSION, "n": n_ft, "rate_hz": FT_RATE_HZ},
        lambda bag: write_wrench_bag(bag, n_ft, typestore),
    )
    img_path = depth_bag(n_images, typestore)
    large_path = depth_bag(n_large, typestore)
    console.print(
        f"inputs ready in {time.perf_counter() - start:.1f} s: "
        + ", ".join(
            f"{path} ({path.stat().st_size / 1e6:.1f} MB)"
            for path in (ft_path, img_path, large_path)
        ),
        soft_wrap=True,
    )

    checks = {
        "ft_table": check_ft_table(ft_path, n_ft, typestore),
        "depth_table": check_depth_table(img_path, n_images),
    }
    console.print("checks: " + json.dumps(checks))

    console.print(f"(a) {n_ft:,} WrenchStamped messages")
    ft_series = run_alternating(
        {
            "anyreader": timed(lambda: anyreader_wrench(ft_path, typestore)),
            "terrainctl": ingest_contender(ft_path, n_ft),
        },
        repeat,
        console,
        "(a)",
    )
    console.print(f"(b) {n_images} depth images + {n_images} confidence maps")
    payload = raw_mcap_payload(img_path)
    img_series = run_alternating(
        {
            "raw_read": timed(lambda: raw_mcap_payload(img_path)),
            "anyreader_read": timed(lambda: anyreader_payload(img_path)),
            "terrainctl": ingest_contender(img_path, 2 * n_images),
        },
        repeat,
        console,
        "(b)",
    )
    for name in ("raw_read", "anyreader_read"):
        s = img_series[name]
        if s.error is None and s.result != payload:
            s.error = f"read {s.result} payload bytes, expected {payload}"
            console.print(f"  [red](b) {name}: {s.error}[/red]")
    console.print(f"(b') peak RSS: {n_images} and {n_large} images, one fresh process each")
    rss = measure_rss(
        img_path,
        large_path,
        {"ingest": 2 * n_images, "ingest_large": 2 * n_large},
        repeat,
        console,
    )
    console.print(f"(b'') where the time goes, {n_images} images")
    stages = stage_breakdown(img_path, payload, n_images, typestore, repeat, console)

    results: dict[str, Any] = {
        "machine": facts,
        "quick": args.quick,
        "repeat": repeat,
        "checks": checks,
        "ft": {"path": str(ft_path), "n_messages": n_ft, "file_bytes": ft_path.stat().st_size,
               "series": ft_series},
        "images": {"path": str(img_path), "n_images": n_images, "n_messages": 2 * n_images,
                   "payload_bytes": payload, "file_bytes": img_path.stat().st_size,
                   "large_path": str(large_path), "n_images_large": n_large,
                   "payload_bytes_large": raw_mcap_payload(large_path),
                   "file_bytes_large": large_path.stat().st_size,
                   "series": img_series, "rss": rss},
        "stages": stages,
    }  # fmt: skip
    summary = summarize(results)
    print_report(console, results, summary)

    if args.json is not None:
        doc = dict(
            results,
            summary=summary,
            targets={"ft_ratio": TARGET_FT_RATIO, "img_ratio": TARGET_IMAGE_RATIO},
        )
        for part in ("ft", "images"):
            doc[part] = dict(results[part], series={
                k: asdict(v) | {"median_s": v.median_s} for k, v in results[part]["series"].items()
            })  # fmt: skip
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=2) + "\n")
        console.print(f"raw timings written to {args.json}")

    failed = (
        any(v for v in checks.values())
        or rss["errors"]
        or stages["errors"]
        or any(s.error for part in (ft_series, img_series) for s in part.values())
    )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
