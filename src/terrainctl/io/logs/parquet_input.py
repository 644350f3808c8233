"""Parquet inputs: tables already in canonical columns, or mapped to them by the config.

``[parquet] modality = "ft"`` and ``[parquet.columns] fx = "force_x"`` in ``terrainctl.toml``
say which modality a Parquet file holds and which of its columns is which; without them
the modality is the one whose required columns the file has. ``t_ns`` (int ns) is required;
``log_time_ns`` defaults to it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from terrainctl.errors import ReaderError
from terrainctl.io.dataset import DatasetConfig, RecordingSpec
from terrainctl.io.logs.capture import CaptureResult, TopicCount
from terrainctl.io.tables import MODALITY_FIELDS, TableWriter

REQUIRED: dict[str, tuple[str, ...]] = {
    "ft": ("fx", "fy", "fz", "tx", "ty", "tz"),
    "imu": ("gx", "gy", "gz", "ax", "ay", "az"),
    "joints": ("name", "position"),
    "camera_info": ("height", "width", "k"),
}
NAN_DEFAULT = ("qx", "qy", "qz", "qw")


def _modality(path: Path, names: set[str], config: DatasetConfig) -> str:
    if config.parquet_modality:
        return config.parquet_modality
    matches = [m for m, cols in REQUIRED.items() if set(cols) <= names]
    if len(matches) != 1:
        msg = (
            f"{path}: cannot tell which modality this Parquet file holds (columns: "
            f"{', '.join(sorted(names))}); set [parquet] modality and [parquet.columns] "
            "in terrainctl.toml"
        )
        raise ReaderError(msg)
    return matches[0]


def capture_parquet(
    spec: RecordingSpec, config: DatasetConfig, writers: Callable[[str], TableWriter]
) -> CaptureResult:
    """Copy a Parquet input into its canonical capture table, batch by batch."""
    try:
        parquet = pq.ParquetFile(spec.path)
    except (OSError, pa.ArrowException) as err:
        msg = f"{spec.path}: not a readable Parquet file ({err}); re-export it"
        raise ReaderError(msg) from None
    rename = {source: canonical for canonical, source in config.parquet_columns.items()}
    names = {rename.get(n, n) for n in parquet.schema_arrow.names}
    modality = _modality(spec.path, names, config)
    missing = [c for c in ("t_ns", *REQUIRED[modality]) if c not in names]
    if missing:
        msg = (
            f"{spec.path}: Parquet {modality} table lacks column(s) {', '.join(missing)}; "
            "map them with [parquet.columns] in terrainctl.toml"
        )
        raise ReaderError(msg)
    topic = f"parquet:{spec.path.name}"
    writer = writers(modality)
    result = CaptureResult()
    counter = result.topics[topic] = TopicCount(topic, "parquet", modality)
    counter.index_count = parquet.metadata.num_rows
    lo, hi = spec.start_s, spec.end_s
    try:
        for batch in parquet.iter_batches(batch_size=65_536):
            table = pa.Table.from_batches([batch]).rename_columns(
                [rename.get(n, n) for n in batch.schema.names]
            )
            counter.count += table.num_rows
            t = table["t_ns"].cast(pa.int64())
            if lo is not None or hi is not None:
                t0 = result.t_start_ns if result.t_start_ns is not None else pc.min(t).as_py()
                mask = pc.greater_equal(t, t0 + round((lo or 0) * 1e9))
                if hi is not None:
                    mask = pc.and_(mask, pc.less(t, t0 + round(hi * 1e9)))
                table, t = table.filter(mask), t.filter(mask)
            n = table.num_rows
            counter.in_range += n
            if n == 0:
                continue
            start, end = pc.min(t).as_py(), pc.max(t).as_py()
            result.t_start_ns = (
                start if result.t_start_ns is None else min(start, result.t_start_ns)
            )
            result.t_end_ns = end if result.t_end_ns is None else max(end, result.t_end_ns)
            columns = {"topic": [topic] * n, "t_ns": t, "frame_id": [""] * n}
            columns["log_time_ns"] = table["log_time_ns"] if "log_time_ns" in names else t
            for fld in MODALITY_FIELDS[modality]:
                if fld.name in table.column_names:
                    columns[fld.name] = table[fld.name].cast(fld.type)
                elif fld.name in NAN_DEFAULT:
                    columns[fld.name] = np.full(n, np.nan)
                else:
                    columns[fld.name] = pa.nulls(n, fld.type)
            writer.add_columns(columns, n)
    except (pa.ArrowException, OSError) as err:
        msg = f"{spec.path}: Parquet data cannot be read or cast ({err})"
        raise ReaderError(msg) from None
    return result
