"""Probability tables: the language ``evaluate`` and ``fuse`` speak (DESIGN.md).

One row per sample: the sample key columns (``sample_id`` required; ``recording_id``,
``label``, ``group``, ``split``, ``t_start_ns``, ``t_end_ns`` when known), ``predicted``,
and one ``p_<class>`` float64 column per class, each row summing to 1. File metadata:
``terrainctl.kind = probabilities``, ``terrainctl.source`` (the modality or fused set the
probabilities come from) and ``terrainctl.provenance`` (JSON: model, rule, pairing...).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from terrainctl.errors import DatasetError, ReaderError
from terrainctl.io.feature_tables import KEY_COLUMNS
from terrainctl.io.tables import write_table_atomic

PREFIX = "p_"
SUM_TOLERANCE = 1e-4


@dataclass
class ProbTable:
    """``P`` is (n, k) probabilities over ``classes``; ``keys`` the sample key columns."""

    P: NDArray[np.float64]
    classes: list[str]
    keys: dict[str, NDArray[Any]]
    source: str
    provenance: dict[str, Any] = field(default_factory=dict)
    path: str = ""

    def __len__(self) -> int:
        return int(self.P.shape[0])

    def labels(self) -> NDArray[Any] | None:
        labels = self.keys.get("label")
        if labels is None or any(v is None for v in labels):
            return None
        return labels


def write_probs(table: ProbTable, path: Path) -> None:
    """Write the table atomically (temp file + rename)."""
    n = len(table)
    columns: dict[str, Any] = {}
    for key in KEY_COLUMNS:
        if key in table.keys:
            typ = pa.int64() if key.endswith("_ns") else pa.string()
            columns[key] = pa.array(list(table.keys[key]), typ)
    predicted = np.asarray(table.classes, dtype=object)[np.argmax(table.P, axis=1)] if n else []
    columns["predicted"] = pa.array(list(predicted), pa.string())
    for k, name in enumerate(table.classes):
        columns[f"{PREFIX}{name}"] = pa.array(table.P[:, k], pa.float64())
    meta = {
        "terrainctl.kind": "probabilities",
        "terrainctl.source": table.source,
        "terrainctl.provenance": json.dumps(table.provenance, sort_keys=True),
    }
    write_table_atomic(pa.table(columns).replace_schema_metadata(meta), path)


def read_probs(path: Path) -> ProbTable:
    """Read and check a probability table: finite, in [0, 1], rows summing to 1."""
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as err:
        msg = f"{path}: not a readable Parquet probability table ({err})"
        raise ReaderError(msg) from None
    meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
    prob_columns = [c for c in table.column_names if c.startswith(PREFIX)]
    if "sample_id" not in table.column_names or len(prob_columns) < 2:
        msg = (
            f"{path}: not a probability table (needs sample_id and two or more p_<class> "
            "columns); write one with `terrainctl evaluate --probs-out`"
        )
        raise DatasetError(msg)
    proba = np.column_stack(
        [table[c].to_numpy(zero_copy_only=False).astype(np.float64) for c in prob_columns]
    )
    bad = ~np.isfinite(proba)
    if bad.any():
        column = prob_columns[int(np.flatnonzero(bad.any(axis=0))[0])]
        msg = f"{path}: {int(bad.sum())} NaN/infinite probabilities (first in {column}); fix them"
        raise DatasetError(msg)
    if (proba < 0).any() or (proba > 1 + SUM_TOLERANCE).any():
        msg = f"{path}: probabilities outside [0, 1]; these are not probabilities"
        raise DatasetError(msg)
    sums = proba.sum(axis=1)
    off = np.flatnonzero(np.abs(sums - 1) > SUM_TOLERANCE)
    if off.size:
        msg = (
            f"{path}: {off.size} row(s) do not sum to 1 (first: {sums[off[0]]:.6f}); "
            "normalise each row before fusing"
        )
        raise DatasetError(msg)
    keys: dict[str, NDArray[Any]] = {}
    for key in KEY_COLUMNS:
        if key in table.column_names:
            values = table[key].to_numpy(zero_copy_only=False)
            keys[key] = values.astype(np.int64) if key.endswith("_ns") else values.astype(object)
    provenance = json.loads(meta.get("terrainctl.provenance", "{}"))
    source = meta.get("terrainctl.source", path.stem)
    classes = [c.removeprefix(PREFIX) for c in prob_columns]
    return ProbTable(proba, classes, keys, source, provenance, str(path))
