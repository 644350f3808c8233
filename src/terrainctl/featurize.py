"""``terrainctl features``: captures → one feature table per extractor.

Each table ``FEATURES/<extractor>.parquet`` has one row per sample: ``sample_id``,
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
from terrainctl.errors import ConfigError, FeatureError, IngestFailuresError
from terrainctl.features.blocks import FeatureBlock
from terrainctl.features.registry import EXTRACTORS, Extractor, resolve
from terrainctl.io.capture_reader import check_tables, read_recording, read_recordings
from terrainctl.io.dataset import content_sha256, read_document
from terrainctl.io.feature_tables import KEY_COLUMNS, names_sha256
from terrainctl.io.tables import write_table_atomic

if TYPE_CHECKING:
    from terrainctl.execution import Executor

# the extractor run by default when a recording has this capture modality
AUTO = {"ft": "tactile-stats+fft", "depth": "depth-quadtree", "cloud": "cloud-patch",
        "rgb": "vision-hsv"}  # fmt: skip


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


def load_params(path: Path | None) -> dict[str, dict[str, Any]]:
    """Per-extractor parameters from a ``features.toml`` (validated by its JSON Schema)."""
    if path is None:
        return {}
    doc = read_document(path, "features", "TOML file", toml=True)
    return {name: dict(values) for name, values in doc.items()}


def _choose(names: list[str] | None, rows: list[dict[str, Any]]) -> list[str]:
    if names:
        unknown = [n for n in names if n not in EXTRACTORS]
        if unknown:
            msg = f"--extractor {unknown[0]!r}: unknown (available: {', '.join(EXTRACTORS)})"
            raise ConfigError(msg)
        return list(dict.fromkeys(names))
    present = {m for r in rows for m, n in (r["tables"] or []) if n}
    chosen = [AUTO[m] for m in AUTO if m in present and AUTO[m] in EXTRACTORS]
    if "imu" in present and "gait" in present and "ft" not in present:
        chosen.append("accel-trial")
    if not chosen:
        msg = "no capture table an extractor can read; name one with --extractor"
        raise ConfigError(msg)
    return chosen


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


def _cached(path: Path, meta: dict[str, str]) -> ExtractorSummary | None:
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
    return ExtractorSummary(meta["terrainctl.extractor"], path, len(recordings), rows, len(names))


def ensure_captures(
    source: Path, out: Path, *, keep_going: bool = False, executor: Executor | None = None
) -> Path:
    """``source`` if it holds captures, else ingest the dataset into ``out/.captures``.

    The cache is an ordinary captures folder: a re-run ingests only what changed. A
    recording that fails to ingest raises IngestFailuresError (every failure, one line each)
    unless ``keep_going``; its row then stays in the cache's recordings.parquet, and the
    feature tables made from it list it as skipped.
    """
    if (source / "recordings.parquet").is_file():
        return source
    from terrainctl.ingest import ingest

    cache = out / ".captures"
    summary = ingest(source, cache, keep_going=True, executor=executor)
    if summary.failed and not keep_going:
        lines = [str(row["error"]) for row in summary.failed]
        raise IngestFailuresError(lines, "fix them, or pass --keep-going to go on without them")
    return cache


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
    jobs: int = 1,
    on_extractor: Callable[[str, int], None] | None = None,
    reuse: bool = False,
    executor: Executor | None = None,
    on_recording: Callable[[], None] | None = None,
) -> list[ExtractorSummary]:
    """Run the chosen extractors over every ingested recording of ``captures``.

    With ``reuse``, a table already in ``out`` made by the same extractor version and
    parameters from the same ``recordings.parquet`` (by hash) is kept as it is.
    ``executor`` runs the recordings (default: ``jobs`` local processes).
    """
    from terrainctl.execution import open_executor

    if executor is None:
        with open_executor(jobs, None) as local:
            return extract_features(
                captures, out, extractors=extractors, params=params,
                on_extractor=on_extractor, reuse=reuse, executor=local,
                on_recording=on_recording,
            )  # fmt: skip
    from terrainctl.execution import ordered

    rows = [r for r in read_recordings(captures) if r["error"] is None]
    for row in rows:
        check_tables(captures, row)  # a table lost since ingest is an error, never a silent drop
    skipped = skipped_recordings(captures)
    inputs = content_sha256(captures / "recordings.parquet")
    chosen = _choose(extractors, rows)
    summaries = []
    for name in chosen:
        try:
            extractor, merged = resolve(name, (params or {}).get(name))
        except KeyError as err:
            raise ConfigError(str(err.args[0])) from None
        path = out / f"{name}.parquet"
        meta = {
            "terrainctl.extractor": name,
            "terrainctl.extractor_version": extractor.version,
            "terrainctl.params": json.dumps(merged, sort_keys=True),
            "terrainctl.inputs_sha256": inputs,
        }
        if reuse and (cached := _cached(path, meta)) is not None:
            cached.skipped = skipped
            summaries.append(cached)
            continue
        if on_extractor is not None:
            on_extractor(name, len(rows))
        calls = [(captures.absolute(), row, extractor, merged) for row in rows]  # for workers
        done = None if on_recording is None else (lambda _: on_recording())
        blocks: list[FeatureBlock] = list(ordered(executor, _run_one, calls, on_done=done))
        names = blocks[0].names if blocks else []
        used = [(b, r) for b, r in zip(blocks, rows, strict=True) if len(b.ordinals) or b.dropped]
        table = _table([b for b, _ in used], [r for _, r in used], names)
        meta["terrainctl.feature_names_sha256"] = names_sha256(names)
        meta["terrainctl.version"] = __version__
        meta["terrainctl.skipped_recordings"] = json.dumps(skipped, sort_keys=True)
        write_table_atomic(table.replace_schema_metadata(meta), path)
        summary = ExtractorSummary(name, path, len(used), table.num_rows, len(names))
        summary.skipped = skipped
        for block in blocks:
            summary.dropped.update(block.dropped)
        summaries.append(summary)
    return summaries
