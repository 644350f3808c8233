"""Feature tables (``terrainctl features`` output) read back into numpy, and joined.

A table's rows are samples; its key columns are :data:`KEY_COLUMNS`, every other column
is a float feature. Its file metadata names the extractor, its version, its parameters
and the sha256 of the feature names, which a model card checks against.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from terrainctl.errors import ConfigError, DatasetError, ReaderError

KEY_COLUMNS = ("sample_id", "recording_id", "label", "group", "split", "t_start_ns", "t_end_ns")


def names_sha256(names: list[str]) -> str:
    """sha256 of the feature names in order (the model card's check)."""
    return hashlib.sha256("\n".join(names).encode()).hexdigest()


@dataclass
class TableInfo:
    """Where one feature table came from: the provenance a model card records."""

    path: str
    extractor: str
    extractor_version: str
    params: dict[str, Any]
    feature_names_sha256: str
    n_features: int
    skipped: list[dict[str, str]] = field(default_factory=list)  # failed at ingest

    def as_dict(self) -> dict[str, Any]:
        extra = {"skipped_recordings": self.skipped} if self.skipped else {}
        return extra | {
            "path": self.path,
            "extractor": self.extractor,
            "extractor_version": self.extractor_version,
            "params": self.params,
            "feature_names_sha256": self.feature_names_sha256,
            "n_features": self.n_features,
        }


@dataclass
class FeatureTable:
    """Samples × features with their keys.

    ``X`` is (n, d) float64; ``keys`` maps each of :data:`KEY_COLUMNS` to an (n,) array
    (strings as object arrays, ``None`` where unknown; times int64 ns).
    """

    X: NDArray[np.float64]
    names: list[str]
    keys: dict[str, NDArray[Any]]
    sources: list[TableInfo] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.X.shape[0])

    @property
    def name(self) -> str:
        """The extractor name, or ``a+b`` for a joined table."""
        return "+".join(s.extractor for s in self.sources)

    def labels(self) -> NDArray[Any]:
        return self.keys["label"]

    def take(self, rows: NDArray[np.intp] | NDArray[np.bool_]) -> FeatureTable:
        """The subset of rows (an index or a boolean mask)."""
        keys = {k: v[rows] for k, v in self.keys.items()}
        return FeatureTable(self.X[rows], self.names, keys, self.sources)


def read_feature_table(path: Path) -> FeatureTable:
    """Read one ``FEATURES/<extractor>.parquet``; refuse what is not one."""
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as err:
        msg = f"{path}: not a readable Parquet feature table ({err})"
        raise ReaderError(msg) from None
    meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
    if "terrainctl.extractor" not in meta:
        msg = (
            f"{path}: no terrainctl.extractor metadata — not a feature table; "
            "write one with `terrainctl features`"
        )
        raise DatasetError(msg)
    missing = [c for c in KEY_COLUMNS if c not in table.column_names]
    if missing:
        msg = f"{path}: key column(s) {', '.join(missing)} missing; re-run `terrainctl features`"
        raise DatasetError(msg)
    names = [c for c in table.column_names if c not in KEY_COLUMNS]
    not_float = [n for n in names if not pa.types.is_floating(table.schema.field(n).type)]
    if not_float:
        msg = f"{path}: feature column {not_float[0]!r} is not float; re-run `terrainctl features`"
        raise DatasetError(msg)
    stored = meta.get("terrainctl.feature_names_sha256")
    if stored is not None and stored != names_sha256(names):
        msg = (
            f"{path}: feature names do not match the table's feature_names_sha256 "
            "(the file was edited); re-run `terrainctl features`"
        )
        raise DatasetError(msg)
    matrix = (
        np.column_stack([table[n].to_numpy(zero_copy_only=False) for n in names])
        if names
        else np.zeros((table.num_rows, 0))
    )
    keys: dict[str, NDArray[Any]] = {}
    for column in KEY_COLUMNS:
        values = table[column].to_numpy(zero_copy_only=False)
        keys[column] = values.astype(np.int64) if column.endswith("_ns") else values.astype(object)
    info = TableInfo(
        str(path),
        meta["terrainctl.extractor"],
        meta.get("terrainctl.extractor_version", ""),
        json.loads(meta.get("terrainctl.params", "{}")),
        names_sha256(names),
        len(names),
        json.loads(meta.get("terrainctl.skipped_recordings", "[]")),
    )
    return FeatureTable(np.asarray(matrix, dtype=np.float64), names, keys, [info])


def join_tables(tables: list[FeatureTable]) -> FeatureTable:
    """Early fusion: an inner join on ``sample_id``, rows in the first table's order.

    Feature names become ``<extractor>:<name>`` so two tables may share a column name.
    Labels (and groups, splits) of one sample must agree across the tables.
    """
    if len(tables) == 1:
        return tables[0]
    first = tables[0]
    index = [{sid: i for i, sid in enumerate(t.keys["sample_id"])} for t in tables]
    for t, idx in zip(tables, index, strict=True):
        if len(idx) != len(t):
            msg = f"{t.sources[0].path}: duplicate sample_id values; cannot join on them"
            raise DatasetError(msg)
    shared = [sid for sid in first.keys["sample_id"] if all(sid in idx for idx in index[1:])]
    if not shared:
        paths = ", ".join(t.sources[0].path for t in tables)
        msg = (
            f"{paths}: no sample_id in common; early fusion needs tables cut at the same "
            "boundaries (use `terrainctl fuse --align nearest` for late fusion)"
        )
        raise DatasetError(msg)
    rows = [np.array([idx[sid] for sid in shared], dtype=np.intp) for idx in index]
    for t, r in zip(tables[1:], rows[1:], strict=True):
        if not np.array_equal(t.keys["label"][r], first.keys["label"][rows[0]]):
            msg = f"{t.sources[0].path}: labels differ from {first.sources[0].path} (same samples)"
            raise DatasetError(msg)
    names = [f"{t.sources[0].extractor}:{n}" for t in tables for n in t.names]
    if len(set(names)) != len(names):
        msg = "the same extractor is given twice; name each feature table once"
        raise ConfigError(msg)
    matrix = np.hstack([t.X[r] for t, r in zip(tables, rows, strict=True)])
    keys = {k: v[rows[0]] for k, v in first.keys.items()}
    return FeatureTable(matrix, names, keys, [s for t in tables for s in t.sources])


def find_nan(table: FeatureTable) -> str | None:
    """A one-line description of the first non-finite feature column, or ``None``."""
    bad = ~np.isfinite(table.X)
    if not bad.any():
        return None
    columns = np.flatnonzero(bad.any(axis=0))
    name = table.names[int(columns[0])]
    rows = np.flatnonzero(bad[:, columns[0]])
    sample = table.keys["sample_id"][rows[0]]
    return (
        f"{table.name}: {int(bad.sum())} non-finite value(s) in {len(columns)} column(s), "
        f"first {name!r} of sample {sample}"
    )
