"""Read one recording's canonical capture tables back into numpy containers."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from terrainctl.errors import DatasetError
from terrainctl.features.inputs import (
    Clouds,
    Events,
    Frames,
    Intrinsics,
    RecordingData,
    Signal,
)
from terrainctl.io.cache import cache_dir, captures_cache
from terrainctl.io.tables import confidence_array, row_array

SIGNAL_COLUMNS = {
    "ft": ["fx", "fy", "fz", "tx", "ty", "tz"],
    "imu": ["ax", "ay", "az", "gx", "gy", "gz"],
}


def read_recordings(captures: Path) -> list[dict[str, Any]]:
    """Rows of ``captures/recordings.parquet`` (DatasetError when it is missing)."""
    path = captures / "recordings.parquet"
    if not path.is_file():
        msg = f"{captures}: no recordings.parquet; run `terrainctl ingest` into it first"
        raise DatasetError(msg)
    try:
        rows: list[dict[str, Any]] = _read_parquet(path).to_pylist()
    except (OSError, pa.ArrowException) as err:
        raise _unreadable(path, err) from None
    return rows


def _unreadable(path: Path, err: Exception) -> DatasetError:
    text = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
    msg = f"{path}: cannot be read ({text}); re-run `terrainctl ingest --force` into its folder"
    return DatasetError(msg)


def check_tables(captures: Path, row: dict[str, Any]) -> None:
    """Every table ``row`` of recordings.parquet lists must exist (DatasetError if not)."""
    for modality, n in row["tables"] or []:
        path = captures / modality / f"{row['recording_id']}.parquet"
        if n and not path.is_file():
            msg = (
                f"{path}: listed in recordings.parquet for {row['source']} ({n} rows) but "
                "missing; re-run `terrainctl ingest` into the folder"
            )
            raise DatasetError(msg)


def _read_parquet(path: Path, columns: list[str] | None = None) -> pa.Table:
    """One Parquet file (pq.read_table goes through pyarrow.dataset: ~1 s of imports)."""
    with pq.ParquetFile(path) as parquet:
        missing = sorted(set(columns or ()) - set(parquet.schema_arrow.names))
        if missing:
            msg = f"no column(s) {', '.join(missing)}"
            raise pa.ArrowInvalid(msg)
        return parquet.read(columns=columns)


def _table(captures: Path, modality: str, rid: str, columns: list[str] | None = None) -> Any:
    path = captures / modality / f"{rid}.parquet"
    if not path.is_file():
        return None
    try:
        table = _read_parquet(path, columns)
    except (OSError, pa.ArrowException) as err:
        raise _unreadable(path, err) from None
    if table.num_rows == 0:
        return None
    return table.sort_by([("t_ns", "ascending")]) if "t_ns" in table.column_names else table


def _main_topic(table: Any) -> Any:
    """Rows of the topic with the most messages (a modality may come from several topics)."""
    topics = table["topic"].to_pylist()
    if len(set(topics)) == 1:
        return table
    main = max(sorted(set(topics)), key=topics.count)
    import pyarrow.compute as pc

    return table.filter(pc.equal(table["topic"], main))


def _signal(captures: Path, modality: str, rid: str) -> Signal | None:
    if modality == "joints":
        return _joints(captures, rid)
    columns = SIGNAL_COLUMNS[modality]
    table = _table(captures, modality, rid, ["t_ns", "topic", *columns])
    if table is None:
        return None
    table = _main_topic(table)
    values = np.column_stack([table[c].to_numpy(zero_copy_only=False) for c in columns])
    return Signal(table["t_ns"].to_numpy(), values.astype(np.float64), list(columns))


def _joints(captures: Path, rid: str) -> Signal | None:
    table = _table(captures, "joints", rid)
    if table is None:
        return None
    table = _main_topic(table)
    rows = table.to_pylist()
    names = rows[0]["name"]
    fields = [f for f in ("position", "velocity", "effort") if len(rows[0][f]) == len(names)]
    channels = [f"{n}_{f}" for f in fields for n in names]
    values = np.full((len(rows), len(channels)), np.nan)
    for i, row in enumerate(rows):
        if row["name"] == names:
            values[i] = [v for f in fields for v in (row[f] or [np.nan] * len(names))]
    return Signal(table["t_ns"].to_numpy(), values, channels)


def _events(captures: Path, rid: str) -> Events | None:
    table = _table(captures, "gait", rid)
    if table is None:
        return None
    return Events(
        table["t_ns"].to_numpy(),
        table["event"].to_pylist(),
        table["index"].to_numpy().astype(np.int64),
        table["leg"].to_numpy().astype(np.int64),
    )


def _frames(captures: Path, modality: str, rid: str) -> Frames | None:
    table = _table(captures, modality, rid)
    if table is None:
        return None
    rows = table.to_pylist()  # every topic: each frame is its own sample
    column = "depth" if modality == "depth" else "rgb"
    data = [row_array(r, column, modality) for r in rows]
    confidence = [confidence_array(r) for r in rows] if modality == "depth" else []
    return Frames(table["t_ns"].to_numpy(), data, confidence)


def _clouds(captures: Path, rid: str) -> Clouds | None:
    table = _table(captures, "cloud", rid)
    if table is None:
        return None
    rows = table.to_pylist()
    return Clouds(table["t_ns"].to_numpy(), [row_array(r, "points", "cloud") for r in rows])


def _intrinsics(captures: Path, rid: str) -> Intrinsics | None:
    table = _table(captures, "camera_info", rid, ["t_ns", "k"])
    if table is None:
        return None
    k = table["k"][0].as_py()
    return Intrinsics(fx=k[0], fy=k[4], cx=k[2], cy=k[5])


def read_recording(captures: Path, row: dict[str, Any], needs: tuple[str, ...]) -> RecordingData:
    """The captures of recording ``row`` (from recordings.parquet) that ``needs`` names."""
    rid = row["recording_id"]
    check_tables(captures, row)
    signals: dict[str, Signal] = {}
    for modality in ("ft", "imu", "joints"):
        if modality in needs and (sig := _signal(captures, modality, rid)) is not None:
            signals[modality] = sig
    frames: dict[str, Frames] = {}
    for modality in ("depth", "rgb"):
        if modality in needs and (fr := _frames(captures, modality, rid)) is not None:
            frames[modality] = fr
    return RecordingData(
        recording_id=rid,
        t_start_ns=int(row["t_start_ns"] or 0),
        t_end_ns=int(row["t_end_ns"] or 0),
        signals=signals,
        events=_events(captures, rid) if "gait" in needs else None,
        frames=frames,
        clouds=_clouds(captures, rid) if "cloud" in needs else None,
        intrinsics=_intrinsics(captures, rid) if "camera_info" in needs else None,
    )


def find_captures(table: Path, explicit: Path | None, why: str) -> Path:
    """The captures a feature table was made from: ``explicit``, else the cache's captures
    beside it (``features`` given a raw dataset) or ``../captures`` (also the cache's, for
    a table of the cache's ``features/``); ``why`` says what needs them."""
    if explicit is not None:
        return explicit
    beside = captures_cache(cache_dir(table.parent))
    for guess in (beside, table.parent.parent / "captures"):
        if (guess / "recordings.parquet").is_file():
            return guess
    msg = f"{table}: {why} are in the captures' manifest params; pass --captures CAPTURES_DIR"
    raise DatasetError(msg)


def recording_params(captures: Path) -> dict[str, dict[str, Any]]:
    """recording_id → its manifest params."""
    import json

    return {r["recording_id"]: json.loads(r["params"] or "{}") for r in read_recordings(captures)}
