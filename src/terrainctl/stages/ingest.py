"""``terrainctl ingest``: a dataset of logs → canonical capture tables + ``recordings.parquet``.

Layout written under CAPTURES::

    recordings.parquet                 one row per recording (counts, hash, error, ...)
    <modality>/<recording_id>.parquet  one file per modality and recording

A recording whose source hash is unchanged since the last run is skipped (``force``
redoes it). A failing recording leaves none of its tables behind; without ``keep_going``
the run stops at the first failure, with it every other recording is still ingested.

Failure behaviour: one run at a time holds the folder's lock (:mod:`io.output_lock`).
A recording's tables are written to temporary files and renamed only once all of them
are complete; ``recordings.parquet`` is rewritten (temp + rename) after an ingested
recording at most every COMMIT_EVERY_S, so a killed run is resumed by the next one,
and tables no longer listed are pruned only after the final swap. An error writing the
output (a full disk) stops the run and leaves every listed table in place; an unexpected
exception inside one recording fails that recording (:class:`InternalError`) and, with
``keep_going``, the run goes on.

Parallel runs (an :mod:`execution` executor other than inline): workers hash and capture
recordings, writing their tables to temporary names in CAPTURES (a filesystem every
worker shares); this process decides skips and duplicates, renames the tables and writes
``recordings.parquet`` in dataset order, so the output is the bytes of a serial run.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import pyarrow as pa
import pyarrow.parquet as pq

from terrainctl import __version__
from terrainctl.errors import InternalError, OutputError, TerrainctlError
from terrainctl.io.dataset import (
    DatasetConfig,
    RecordingSpec,
    content_sha256,
    discover,
    load_config,
    recording_id,
)
from terrainctl.io.logs.capture import CaptureResult, capture_log, describe_error, message_counts
from terrainctl.io.logs.formats import Format, detect_format
from terrainctl.io.output_lock import output_lock, remove_stale_temp
from terrainctl.io.tables import (
    MODALITIES,
    TableWriter,
    table_from_pylist,
    write_table_atomic,
)

if TYPE_CHECKING:
    from terrainctl.execution import Executor, Handle

RECORDINGS_FILE = "recordings.parquet"
# recordings.parquet is rewritten (progress a killed run resumes from) at most this often:
# rewriting it after every recording would cost O(n^2) for n recordings
COMMIT_EVERY_S = 1.0

TOPIC_STRUCT = pa.struct(
    [
        ("topic", pa.string()),
        ("msgtype", pa.string()),
        ("modality", pa.string()),
        ("count", pa.int64()),
        ("in_range", pa.int64()),
        ("index_count", pa.int64()),
    ]
)
RECORDINGS_SCHEMA = pa.schema(
    [
        ("recording_id", pa.string()),
        ("source", pa.string()),
        ("sha256", pa.string()),
        ("format", pa.string()),
        ("label", pa.string()),
        ("split", pa.string()),
        ("group", pa.string()),
        ("start_s", pa.float64()),
        ("end_s", pa.float64()),
        ("params", pa.string()),
        ("topics", pa.list_(TOPIC_STRUCT)),
        ("tables", pa.map_(pa.string(), pa.int64())),
        ("n_messages", pa.int64()),
        ("t_start_ns", pa.int64()),
        ("t_end_ns", pa.int64()),
        ("duration_s", pa.float64()),
        ("warnings", pa.list_(pa.string())),
        ("error", pa.string()),
    ],
    metadata={"terrainctl.version": __version__, "terrainctl.table": "recordings"},
)


class IngestProgress(Protocol):
    """Callbacks the CLI implements to draw progress (the core never prints)."""

    def recording_started(self, index: int, total: int, source: str) -> None: ...

    def messages_read(self, n: int, total: int | None) -> None: ...

    def recording_done(self, status: str) -> None: ...


@dataclass
class IngestSummary:
    """Outcome of one ``ingest`` run: one record per recording, in dataset order."""

    captures: Path
    recordings: list[dict[str, Any]] = field(default_factory=list)
    status: dict[str, str] = field(default_factory=dict)  # recording_id → ingested|skipped|failed
    internal: list[str] = field(default_factory=list)  # recording ids failed by InternalError
    stale_removed: int = 0  # temporary files of killed runs deleted at the start

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [r for r in self.recordings if r["error"] is not None]

    def counts(self) -> dict[str, int]:
        """Number of recordings per status."""
        out = {"ingested": 0, "skipped": 0, "failed": 0}
        for status in self.status.values():
            out[status] += 1
        return out


def _table_path(captures: Path, modality: str, rid: str) -> Path:
    return captures / modality / f"{rid}.parquet"


def _read_previous(captures: Path) -> dict[str, dict[str, Any]]:
    path = captures / RECORDINGS_FILE
    if not path.is_file():
        return {}
    try:
        rows = pq.ParquetFile(path).read().to_pylist()  # read_table imports pyarrow.dataset
    except (OSError, pa.ArrowException):
        return {}  # an unreadable index only costs a re-ingest
    return {row["recording_id"]: row for row in rows}


def _unchanged(row: dict[str, Any] | None, captures: Path) -> bool:
    if row is None or row["error"] is not None:
        return False
    tables = dict(row["tables"] or [])
    return all(_table_path(captures, m, row["recording_id"]).is_file() for m in tables)


def _record(
    spec: RecordingSpec, rid: str, sha: str, fmt: str, result: CaptureResult | None
) -> dict[str, Any]:
    topics = message_counts(result) if result else []
    start = result.t_start_ns if result else None
    end = result.t_end_ns if result else None
    return _spec_columns(spec, rid) | {
        "recording_id": rid,
        "sha256": sha,
        "format": fmt,
        "start_s": spec.start_s,
        "end_s": spec.end_s,
        "topics": topics,
        "tables": sorted(result.tables.items()) if result else [],
        "n_messages": sum(t["count"] for t in topics),
        "t_start_ns": start,
        "t_end_ns": end,
        "duration_s": (end - start) / 1e9 if start is not None and end is not None else None,
        "warnings": result.warnings if result else [],
        "error": None,
    }


def _capture(
    spec: RecordingSpec,
    rid: str,
    fmt: Format,
    config: DatasetConfig,
    captures: Path,
    advance: Callable[[int, int | None], None] | None,
    tag: str | None = None,
) -> tuple[CaptureResult, list[tuple[Path, Path]]]:
    """Ingest one recording; on any error no table of it is left behind.

    Tables are closed as temporary files first (the writes that need disk space) and
    renamed only when every one is complete, so a failure never touches the tables a
    previous run wrote under the same names. With a ``tag`` (a worker's task) they are
    left unrenamed: the (temporary, final) paths are returned for the committer.
    """
    constants = {"recording_id": rid, "label": spec.label, "split": spec.split,
                 "group": spec.group or rid}  # fmt: skip
    writers: dict[str, TableWriter] = {}

    def open_writer(modality: str) -> TableWriter:
        if modality not in writers:
            writers[modality] = TableWriter(
                _table_path(captures, modality, rid), modality, constants, tag=tag or ""
            )
        return writers[modality]

    try:
        if fmt is Format.PARQUET:
            from terrainctl.io.logs.parquet_input import capture_parquet  # pyarrow.compute

            result = capture_parquet(spec, config, open_writer)
        else:
            result = capture_log(spec, fmt, config, open_writer, advance)
        for modality, writer in sorted(writers.items()):
            writer.close()
            result.tables[modality] = writer.rows
    except BaseException:
        for writer in writers.values():
            writer.abort()
        raise
    if tag is not None:
        return result, [(w.temporary, w.final) for _, w in sorted(writers.items())]
    for _, writer in sorted(writers.items()):
        writer.publish()
    return result, []


def ingest(
    dataset: Path,
    captures: Path,
    *,
    topic_overrides: dict[str, str] | None = None,
    keep_going: bool = False,
    force: bool = False,
    ros_distro: str | None = None,
    progress: IngestProgress | None = None,
    executor: Executor | None = None,
    label_from: str | None = None,
) -> IngestSummary:
    """Ingest every recording of ``dataset`` into ``captures``; see the module docstring.

    Raises the first recording's TerrainctlError unless ``keep_going``; failures are then
    listed in the summary (and ``recordings.parquet``) instead. ``executor`` (default:
    this process) runs the recordings; the result is the same whichever runs them.
    """
    specs = discover(dataset, label_from)  # label_from: io.dataset.LabelPattern
    root = dataset if dataset.is_dir() else dataset.parent
    config = load_config(root, topic_overrides, ros_distro)
    with output_lock(captures):
        summary = IngestSummary(captures)
        summary.stale_removed = len(remove_stale_temp(captures))
        _run(specs, config, captures, summary, keep_going, force, progress, executor)
    return summary


def _run(
    specs: list[RecordingSpec],
    config: DatasetConfig,
    captures: Path,
    summary: IngestSummary,
    keep_going: bool,
    force: bool,
    progress: IngestProgress | None,
    executor: Executor | None = None,
) -> None:
    """Ingest ``specs`` in order under the folder's lock, committing progress as it goes."""
    previous = _read_previous(captures)
    # a manifest may list one file several times with other ranges: match on all three
    by_key = {(r["source"], r["start_s"], r["end_s"]): r for r in previous.values()}
    done: dict[int, dict[str, Any]] = {}  # index in specs → this run's row
    sources_by_id: dict[str, str] = {}

    def rows() -> list[dict[str, Any]]:
        # dataset order; a recording not reached yet keeps its previous row
        out = [done.get(i) or by_key.get((s.source, s.start_s, s.end_s))
               for i, s in enumerate(specs)]  # fmt: skip
        return [r for r in out if r is not None]

    if executor is None or executor.workers == 1 or len(specs) < 2:
        outcomes: Generator[tuple[dict[str, Any], str, TerrainctlError | None]] = (
            _one(spec, config, captures, previous, force, sources_by_id, progress) for spec in specs
        )
    else:
        outcomes = _parallel(specs, config, captures, previous, force, sources_by_id, executor)
    finished = False
    committed = time.monotonic()
    try:
        for index, spec in enumerate(specs):
            if progress:
                progress.recording_started(index, len(specs), spec.source)
            row, status, error = next(outcomes)
            summary.recordings.append(row)
            summary.status[row["recording_id"]] = status
            done[index] = row
            if isinstance(error, InternalError):
                summary.internal.append(row["recording_id"])
            if progress:
                progress.recording_done(status)
            if error is not None and not keep_going:
                raise error
            if status != "skipped" and time.monotonic() - committed >= COMMIT_EVERY_S:
                _write_recordings(captures, rows())  # progress a killed run resumes from
                committed = time.monotonic()
        finished = True
    finally:
        outcomes.close()  # a parallel run: temporary tables of recordings not reached go
        _commit(captures, rows(), finished, sys.exc_info()[1])


def _commit(
    captures: Path, rows: list[dict[str, Any]], finished: bool, in_flight: BaseException | None
) -> None:
    """The index written last; tables no row names pruned when that is safe."""
    try:
        _write_recordings(captures, rows)
    except OutputError:
        if in_flight is None:
            raise  # else the first error is the one to report; the old index stays
    else:
        if finished or _is_recording_error(in_flight):
            _prune(captures, rows)


def _is_recording_error(err: BaseException | None) -> bool:
    """An error of one recording (not of the output or the process): pruning is safe."""
    return isinstance(err, TerrainctlError) and not isinstance(err, OutputError)


def _one(
    spec: RecordingSpec,
    config: DatasetConfig,
    captures: Path,
    previous: dict[str, dict[str, Any]],
    force: bool,
    sources_by_id: dict[str, str],
    progress: IngestProgress | None,
) -> tuple[dict[str, Any], str, TerrainctlError | None]:
    """Ingest or skip one recording: (its recordings.parquet row, status, error or None)."""
    sha, fmt_name, rid = "", "", ""
    try:
        fmt = detect_format(spec.path)
        fmt_name = fmt.value
        sha = content_sha256(spec.path)
        rid = recording_id(sha, spec)
        if rid in sources_by_id:
            msg = (
                f"{spec.path}: same content and range as {sources_by_id[rid]}; "
                "remove the copy or give it another range"
            )
            raise TerrainctlError(msg)
        sources_by_id[rid] = spec.source
        prior = previous.get(rid)
        if not force and prior is not None and _unchanged(prior, captures):
            prior.update(_spec_columns(spec, rid))
            return prior, "skipped", None
        advance = progress.messages_read if progress else None
        result, _ = _capture(spec, rid, fmt, config, captures, advance)
        return _record(spec, rid, sha, fmt_name, result), "ingested", None
    except OutputError:
        raise  # the output cannot be written: every later recording would fail too
    except TerrainctlError as err:
        return _failed_row(spec, rid, sha, fmt_name, err), "failed", err
    except Exception as err:  # a bug or an unforeseen input: this recording fails, not the run
        internal = _internal(spec, err)
        return _failed_row(spec, rid, sha, fmt_name, internal), "failed", internal


def _internal(spec: RecordingSpec, err: Exception) -> InternalError:
    text = str(err).strip().splitlines()[0] if str(err).strip() else ""
    return InternalError(
        f"{spec.path}: internal error ({type(err).__name__}: {text}); "
        "the recording was not ingested; please report this with the file"
    )


@dataclass
class _Outcome:
    """What a worker did with one recording (:func:`_work`); paths are (temporary, final)."""

    rid: str = ""
    sha: str = ""
    fmt_name: str = ""
    unchanged: bool = False
    result: CaptureResult | None = None
    pending: list[tuple[Path, Path]] = field(default_factory=list)
    error: TerrainctlError | None = None

    def abort(self) -> None:
        for tmp, _ in self.pending:
            tmp.unlink(missing_ok=True)


def _work(
    spec: RecordingSpec,
    shown: Path,
    config: DatasetConfig,
    captures: Path,
    unchanged: frozenset[str],
    force: bool,
    tag: str,
) -> _Outcome:
    """On a worker: hash one recording and, unless ``unchanged`` lists it, capture it to
    temporary tables (:func:`_one` without the decisions that need the other recordings).

    A worker may run in another directory: ``spec.path`` is absolute, and the messages
    name the path as given (``shown``), like a serial run's.
    """
    out = _Outcome()
    try:
        fmt = detect_format(spec.path)
        out.fmt_name = fmt.value
        out.sha = content_sha256(spec.path)
        out.rid = recording_id(out.sha, spec)
        if not force and out.rid in unchanged:
            out.unchanged = True
            return out
        out.result, out.pending = _capture(spec, out.rid, fmt, config, captures, None, tag)
        out.result.warnings = [w.replace(str(spec.path), str(shown))
                               for w in out.result.warnings]  # fmt: skip
    except OutputError:
        raise
    except TerrainctlError as err:
        out.error = _shown_as(err, spec.path, shown)
    except Exception as err:
        out.error = _internal(replace(spec, path=shown), err)
    return out


def _shown_as(err: TerrainctlError, path: Path, shown: Path) -> TerrainctlError:
    """``err`` with ``path`` written as ``shown`` in its message."""
    if path == shown or str(path) not in str(err):
        return err
    args = [a.replace(str(path), str(shown)) if isinstance(a, str) else a for a in err.args]
    try:
        return type(err)(*args)
    except TypeError:  # a subclass with another signature: keep the class's exit code
        relabelled = TerrainctlError(*args)
        relabelled.exit_code = err.exit_code
        return relabelled


def _parallel(
    specs: list[RecordingSpec],
    config: DatasetConfig,
    captures: Path,
    previous: dict[str, dict[str, Any]],
    force: bool,
    sources_by_id: dict[str, str],
    executor: Executor,
) -> Generator[tuple[dict[str, Any], str, TerrainctlError | None]]:
    """:func:`_one`'s results, in order, from :func:`_work` tasks run by ``executor``.

    At most ``executor.window`` tasks run ahead of the recording being committed. When the
    caller stops early (an error without keep_going, Ctrl-C) the tasks already running
    are waited for and their temporary tables deleted; so are, at the end, the tables of
    a worker that died (Dask ran its tasks again elsewhere): their names carry this run's
    token.
    """
    import secrets
    from collections import deque

    unchanged = frozenset(rid for rid, row in previous.items() if _unchanged(row, captures))
    shared = executor.share(unchanged)
    window = executor.window
    token = secrets.token_hex(4)
    calls = iter(enumerate(specs))
    pending: deque[Handle] = deque()

    def fill() -> None:
        while len(pending) < window:
            index, spec = next(calls, (-1, None))
            if spec is None:
                return
            absolute = replace(spec, path=spec.path.absolute())
            args = (absolute, spec.path, config, captures.absolute(), shared, force,
                    f".{token}-{index}")  # fmt: skip
            pending.append(executor.submit(_work, *args))

    try:
        fill()
        for spec in specs:
            outcome: _Outcome = pending.popleft().result()
            fill()
            yield _settle(spec, outcome, previous, sources_by_id)
    finally:
        from terrainctl.execution import drain

        for left in drain(pending):
            left.abort()
        for orphan in captures.glob(f"*/.*.{token}-*.tmp-*"):
            orphan.unlink(missing_ok=True)


def _settle(
    spec: RecordingSpec,
    out: _Outcome,
    previous: dict[str, dict[str, Any]],
    sources_by_id: dict[str, str],
) -> tuple[dict[str, Any], str, TerrainctlError | None]:
    """In the committer: :func:`_one`'s decisions on a worker's outcome, its tables renamed."""
    error = out.error
    if out.rid:
        if out.rid in sources_by_id:  # checked before the capture in a serial run
            msg = (
                f"{spec.path}: same content and range as {sources_by_id[out.rid]}; "
                "remove the copy or give it another range"
            )
            error = TerrainctlError(msg)
        else:
            sources_by_id[out.rid] = spec.source
    if error is not None:
        out.abort()
        return _failed_row(spec, out.rid, out.sha, out.fmt_name, error), "failed", error
    if out.unchanged:
        prior = previous[out.rid]
        prior.update(_spec_columns(spec, out.rid))
        return prior, "skipped", None
    try:
        for tmp, final in out.pending:
            os.replace(tmp, final)
    except OSError as err:
        out.abort()
        raise OutputError(f"{final}: cannot be written ({err.strerror})") from None
    assert out.result is not None
    return _record(spec, out.rid, out.sha, out.fmt_name, out.result), "ingested", None


def _failed_row(
    spec: RecordingSpec, rid: str, sha: str, fmt_name: str, err: TerrainctlError
) -> dict[str, Any]:
    rid = rid or recording_id(sha or f"unreadable:{spec.source}", spec)
    row = _record(spec, rid, sha, fmt_name, None)
    row["error"] = describe_error(err)
    return row


def _spec_columns(spec: RecordingSpec, rid: str) -> dict[str, Any]:
    """Manifest columns of a skipped recording (they may change without the content)."""
    return {
        "source": spec.source,
        "label": spec.label,
        "split": spec.split,
        "group": spec.group or rid,
        "params": json.dumps(spec.params, sort_keys=True),
    }


def _write_recordings(captures: Path, rows: list[dict[str, Any]]) -> None:
    """Swap in a new recordings.parquet (temp file + rename)."""
    table = table_from_pylist(rows, RECORDINGS_SCHEMA)  # pa.Table.from_pylist imports pandas
    write_table_atomic(table, captures / RECORDINGS_FILE)


def _prune(captures: Path, rows: list[dict[str, Any]]) -> None:
    """Delete the tables no row of the (already written) recordings.parquet points to."""
    keep = {r["recording_id"] for r in rows if r["error"] is None}
    for modality in MODALITIES:
        folder = captures / modality
        if folder.is_dir():
            for path in folder.glob("*.parquet"):
                if path.stem not in keep:
                    path.unlink(missing_ok=True)
