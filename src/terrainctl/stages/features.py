"""``terrainctl features``: captures → one feature table per extractor (and modality).

Each table ``FEATURES/<extractor>.parquet`` — ``<extractor>@<modality>.parquet`` when the
modality came from ``--modality`` or the automatic choice, so the imu and joints tables
of one extractor sit side by side — has one row per sample: ``sample_id``,
``recording_id``, ``label``, ``group``, ``split``, ``t_start_ns``, ``t_end_ns`` and the
named float64 feature columns; its file metadata names the extractor, its version, its
parameters and a hash of the feature names. Recordings run in parallel (an
:mod:`execution` executor); rows come out in recording order whatever runs them.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from terrainctl import __version__
from terrainctl.errors import (
    ConfigError,
    DatasetError,
    FeatureError,
    OutputError,
)
from terrainctl.features.blocks import FeatureBlock
from terrainctl.features.registry import EXTRACTORS, MULTICHANNEL, Extractor, resolve
from terrainctl.io.capture_reader import check_tables, read_recording, read_recordings
from terrainctl.io.dataset import content_sha256
from terrainctl.io.documents import read_document
from terrainctl.io.feature_tables import KEY_COLUMNS, names_sha256
from terrainctl.io.tables import write_table_atomic

if TYPE_CHECKING:
    from terrainctl.execution import Executor

# the extractor run by default when a recording has this capture modality
AUTO = {"ft": "tactile-stats+fft", "depth": "depth-quadtree", "cloud": "cloud-patch",
        "rgb": "vision-hsv"}  # fmt: skip
SIGNALS = ("ft", "imu", "joints")  # continuous modalities a multichannel extractor reads
SIGNAL_AUTO = {"ft": "tactile-stats+fft", "imu": "signal-window", "joints": "signal-window"}

# why a run wrote no sample → what to change
HINTS = {
    "too_few_samples": "windows hold fewer samples than min_fraction × samples: set samples = 0 "
    "(native rate) or lower min_fraction, or use a longer --window",
    "no_whole_window": "every recording is shorter than one window: use a shorter --window",
    "window_too_short_for_fft": "windows are shorter than 2 × fft_bins + 1 samples: lower "
    "fft_bins, raise samples, or use signal-window (Welch bands follow the window)",
    "non_finite_samples": "every window holds NaN/inf samples: check the recording's values",
    "non_finite_feature": "every window gave a non-finite feature: check the recording's values",
}


@dataclass(frozen=True)
class Job:
    """One table to write: its name (file stem), extractor and parameter overrides."""

    table: str
    extractor: str
    params: dict[str, Any]


@dataclass
class ExtractorSummary:
    """Samples written by one extractor and the samples dropped, by reason."""

    name: str
    path: Path
    recordings: int = 0
    samples: int = 0
    features: int = 0
    dropped: Counter[str] = field(default_factory=Counter)
    skipped: list[dict[str, str]] = field(default_factory=list)  # failed at ingest
    unchanged: bool = False  # an up-to-date table kept as it was (``reuse``)


def load_params(path: Path | None) -> dict[str, dict[str, Any]]:
    """Per-extractor parameters from a ``features.toml`` (validated by its JSON Schema)."""
    if path is None:
        return {}
    doc = read_document(path, "features", "TOML file", toml=True)
    return {name: dict(values) for name, values in doc.items()}


def _present(rows: list[dict[str, Any]]) -> set[str]:
    return {m for r in rows for m, n in (r["tables"] or []) if n}


def _auto(rows: list[dict[str, Any]], modalities: list[str] | None) -> list[Job]:
    """The default extractors: by capture modality, or for each ``modalities`` entry."""
    present = _present(rows)
    if modalities:
        return [Job(f"{SIGNAL_AUTO[m]}@{m}", SIGNAL_AUTO[m], {"modality": m}) for m in modalities]
    jobs = [Job(AUTO[m], AUTO[m], {}) for m in AUTO if m in present and AUTO[m] in EXTRACTORS]
    if "ft" not in present:  # robots without foot F/T: IMU and joints get signal windows
        jobs += [Job(f"signal-window@{m}", "signal-window", {"modality": m})
                 for m in ("imu", "joints") if m in present]  # fmt: skip
    if "imu" in present and "gait" in present and "ft" not in present:
        jobs.append(Job("accel-trial", "accel-trial", {}))
    if not jobs:
        names = ", ".join(sorted(present)) or "none"
        msg = f"no capture table an extractor can read (tables: {names}); name one with --extractor"
        raise ConfigError(msg)
    return jobs


def plan(
    names: list[str] | None,
    rows: list[dict[str, Any]],
    *,
    modalities: list[str] | None = None,
    params: dict[str, dict[str, Any]] | None = None,
) -> list[Job]:
    """The tables to write for ``--extractor`` names (or the defaults) and ``--modality``.

    A multichannel extractor runs once per ``modalities`` entry (tables ``<name>@<m>``); with
    no ``modalities`` it reads its configured modality, or, when that was left at its default
    and the captures lack it, every continuous modality they hold (``<name>@<m>``).
    """
    bad = [m for m in modalities or [] if m not in SIGNALS]
    if bad:
        msg = f"--modality {bad[0]!r}: not a continuous signal (one of: {', '.join(SIGNALS)})"
        raise ConfigError(msg)
    if not names:
        return _auto(rows, modalities)
    unknown = [n for n in names if n not in EXTRACTORS]
    if unknown:
        msg = f"--extractor {unknown[0]!r}: unknown (available: {', '.join(EXTRACTORS)})"
        raise ConfigError(msg)
    present = _present(rows)
    jobs: list[Job] = []
    for name in dict.fromkeys(names):
        if name not in MULTICHANNEL:
            jobs.append(Job(name, name, {}))
            continue
        configured = (params or {}).get(name, {}).get("modality")
        default = EXTRACTORS[name].defaults["modality"]
        if modalities:
            chosen = list(modalities)
        elif configured is not None or default in present or not present & set(SIGNALS):
            jobs.append(Job(name, name, {}))
            continue
        else:
            chosen = [m for m in SIGNALS if m in present]
        jobs += [Job(f"{name}@{m}", name, {"modality": m}) for m in chosen]
    return jobs


def _nothing_written(job: Job, modality: str | None, n_rec: int, dropped: Counter[str],
                     present: set[str]) -> ConfigError:  # fmt: skip
    """The error of a table with no sample: the reasons counted and the parameter to change."""
    what = f"{job.table}: 0 samples from {n_rec} recordings"
    if not dropped:
        where = f"no {modality} table" if modality else "nothing it reads"
        tables = ", ".join(sorted(present)) or "none"
        return ConfigError(f"{what}: {where} in the captures (tables: {tables}); "
                            "choose one with --modality or --extractor")  # fmt: skip
    reasons = ", ".join(f"{k}: {v}" for k, v in sorted(dropped.items()))
    top = max(sorted(dropped), key=lambda k: dropped[k])
    hint = HINTS.get(top, "see the dropped reasons")
    return ConfigError(f"{what} (dropped {reasons}); {hint}")


def _run_one(
    captures: Path, row: dict[str, Any], extractor: Extractor, params: dict[str, Any]
) -> FeatureBlock:
    data = read_recording(captures, row, (*extractor.reads, "camera_info"))
    try:
        return extractor.run(data, params)
    except (ValueError, KeyError) as err:
        where = f"recording {row['source']} ({row['recording_id']})"
        msg = f"extractor {extractor.name} on {where}: {err}"
        raise FeatureError(msg) from None


def _table(blocks: list[FeatureBlock], rows: list[dict[str, Any]], names: list[str]) -> pa.Table:
    ids, rec, label, group, split, t0, t1, values = [], [], [], [], [], [], [], []
    for block, row in zip(blocks, rows, strict=True):
        n = len(block.ordinals)
        ids += block.sample_ids(row["recording_id"])
        rec += [row["recording_id"]] * n
        label += [row["label"]] * n
        group += [row["group"]] * n
        split += [row["split"]] * n
        t0.append(block.segments[:, 0])
        t1.append(block.segments[:, 1])
        values.append(block.values)
    matrix = np.concatenate(values) if values else np.zeros((0, len(names)))
    columns: dict[str, Any] = {
        "sample_id": pa.array(ids, pa.string()),
        "recording_id": pa.array(rec, pa.string()),
        "label": pa.array(label, pa.string()),
        "group": pa.array(group, pa.string()),
        "split": pa.array(split, pa.string()),
        "t_start_ns": pa.array(np.concatenate(t0) if t0 else [], pa.int64()),
        "t_end_ns": pa.array(np.concatenate(t1) if t1 else [], pa.int64()),
    }
    for k, name in enumerate(names):
        columns[name] = pa.array(matrix[:, k], pa.float64())
    return pa.table(columns)


def _cached(path: Path, name: str, meta: dict[str, str]) -> ExtractorSummary | None:
    """The summary of ``path`` when its metadata matches ``meta``, else ``None``."""
    import pyarrow.parquet as pq

    try:
        schema = pq.read_schema(path)
    except (OSError, pa.ArrowException):
        return None
    stored = {k.decode(): v.decode() for k, v in (schema.metadata or {}).items()}
    if any(stored.get(k) != v for k, v in meta.items()):
        return None
    rows = pq.read_metadata(path).num_rows
    names = [n for n in schema.names if n not in KEY_COLUMNS]
    recordings = pq.read_table(path, columns=["recording_id"]).column(0).unique()
    return ExtractorSummary(name, path, len(recordings), rows, len(names), unchanged=True)


def skipped_recordings(captures: Path) -> list[dict[str, str]]:
    """Recordings of ``captures`` that failed at ingest: source and error line."""
    return [{"source": r["source"], "error": r["error"]} for r in read_recordings(captures)
            if r["error"] is not None]  # fmt: skip


def extract_features(
    captures: Path,
    out: Path,
    *,
    extractors: list[str] | None = None,
    params: dict[str, dict[str, Any]] | None = None,
    modalities: list[str] | None = None,
    window_s: float | None = None,
    hop_s: float | None = None,
    jobs: int = 1,
    on_extractor: Callable[[str, int], None] | None = None,
    reuse: bool = False,
    executor: Executor | None = None,
    on_recording: Callable[[], None] | None = None,
) -> list[ExtractorSummary]:
    """Run the chosen extractors over every ingested recording of ``captures``.

    ``modalities`` runs each multichannel extractor once per modality (see :func:`plan`);
    ``window_s`` / ``hop_s`` cut their signals into time windows (hop = window when only
    the window is given). A table that would hold no sample is an error (ConfigError)
    naming the reasons and the parameter to change; it is not written. With ``reuse``, a
    table already in ``out`` made by the same extractor version and parameters from the
    same ``recordings.parquet`` (by hash) is kept as it is.
    ``executor`` runs the recordings (default: ``jobs`` local processes).
    """
    from terrainctl.execution import open_executor

    if executor is None:
        with open_executor(jobs, None) as local:
            return extract_features(
                captures, out, extractors=extractors, params=params, modalities=modalities,
                window_s=window_s, hop_s=hop_s, on_extractor=on_extractor, reuse=reuse,
                executor=local, on_recording=on_recording,
            )  # fmt: skip
    rows, skipped = _ingested(captures)
    _make_output(out)
    inputs = content_sha256(captures / "recordings.parquet")
    windows = _windows(window_s, hop_s)
    summaries = []
    for job in plan(extractors, rows, modalities=modalities, params=params):
        extractor, merged = _resolved(job, params, windows)
        path = out / f"{job.table}.parquet"
        meta = {
            "terrainctl.extractor": job.extractor,
            "terrainctl.extractor_version": extractor.version,
            "terrainctl.params": json.dumps(merged, sort_keys=True),
            "terrainctl.inputs_sha256": inputs,
        }
        if reuse and (cached := _cached(path, job.table, meta)) is not None:
            cached.skipped = skipped
            summaries.append(cached)
            continue
        if on_extractor is not None:
            on_extractor(job.table, len(rows))
        blocks = _blocks(captures, rows, extractor, merged, executor, on_recording)
        summary = _write(job, blocks, rows, path, meta, merged, skipped)
        summaries.append(summary)
    return summaries


def _ingested(captures: Path) -> tuple[list[dict[str, Any]], list[dict[str, str]]]:
    """The recordings ingested without error (all their tables present), and the others."""
    rows = [r for r in read_recordings(captures) if r["error"] is None]
    if not rows:
        msg = f"{captures}: no recording was ingested without error; nothing to extract"
        raise DatasetError(msg)
    for row in rows:
        check_tables(captures, row)  # a table lost since ingest is an error, never a silent drop
    return rows, skipped_recordings(captures)


def _make_output(out: Path) -> None:
    """``out`` made before any work is done, or OutputError."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        reason = err.strerror or type(err).__name__
        raise OutputError(f"{out}: cannot be created ({reason}); choose another output") from None


def _windows(window_s: float | None, hop_s: float | None) -> dict[str, Any]:
    """The multichannel extractors' parameters of ``--window`` / ``--hop``."""
    windows: dict[str, Any] = {}
    if window_s is not None or hop_s is not None:
        windows["segmentation"] = "window"
    if window_s is not None:
        windows["window_s"] = window_s
        windows["hop_s"] = window_s
    if hop_s is not None:
        windows["hop_s"] = hop_s
    return windows


def _resolved(
    job: Job, params: dict[str, dict[str, Any]] | None, windows: dict[str, Any]
) -> tuple[Extractor, dict[str, Any]]:
    """The job's extractor and its parameters: defaults < features.toml < job < windows."""
    overrides = {**(params or {}).get(job.extractor, {}), **job.params}
    if job.extractor in MULTICHANNEL:
        overrides.update(windows)
    try:
        extractor, merged = resolve(job.extractor, overrides)
    except KeyError as err:
        raise ConfigError(str(err.args[0])) from None
    if merged.get("segmentation") == "window" and merged["hop_s"] <= 0:
        raise ConfigError(f"{job.table}: hop {merged['hop_s']} s must be positive")
    return extractor, merged


def _blocks(
    captures: Path,
    rows: list[dict[str, Any]],
    extractor: Extractor,
    merged: dict[str, Any],
    executor: Executor,
    on_recording: Callable[[], None] | None,
) -> list[FeatureBlock]:
    """One block per recording (in recording order), then the extractor's ``finish``."""
    from terrainctl.execution import ordered

    calls = [(captures.absolute(), row, extractor, merged) for row in rows]  # for workers
    done = None if on_recording is None else (lambda _: on_recording())
    blocks: list[FeatureBlock] = list(ordered(executor, _run_one, calls, on_done=done))
    if extractor.finish is None:
        return blocks
    has_train = any(r["split"] == "train" for r in rows)
    fit = [r["split"] == "train" or not has_train for r in rows]
    try:
        return extractor.finish(blocks, fit, merged)
    except (ValueError, KeyError) as err:
        raise FeatureError(f"extractor {extractor.name}: {err}") from None


def _write(
    job: Job,
    blocks: list[FeatureBlock],
    rows: list[dict[str, Any]],
    path: Path,
    meta: dict[str, str],
    merged: dict[str, Any],
    skipped: list[dict[str, str]],
) -> ExtractorSummary:
    """The job's table written (with its metadata), or the error of a table with no sample."""
    names = blocks[0].names if blocks else []
    used = [(b, r) for b, r in zip(blocks, rows, strict=True) if len(b.ordinals) or b.dropped]
    table = _table([b for b, _ in used], [r for _, r in used], names)
    summary = ExtractorSummary(job.table, path, len(used), table.num_rows, len(names))
    summary.skipped = skipped
    for block in blocks:
        summary.dropped.update(block.dropped)
    if table.num_rows == 0:
        raise _nothing_written(job, merged.get("modality"), len(rows), summary.dropped,
                               _present(rows))  # fmt: skip
    meta = meta | {
        "terrainctl.feature_names_sha256": names_sha256(names),
        "terrainctl.version": __version__,
        "terrainctl.skipped_recordings": json.dumps(skipped, sort_keys=True),
    }
    write_table_atomic(table.replace_schema_metadata(meta), path)
    return summary
