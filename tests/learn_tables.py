"""Helpers for the train / evaluate / fuse tests: synthetic feature tables and a CLI runner.

A plain module (not a conftest): tests import what they need from it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from typer.testing import CliRunner

from terrainctl.io.feature_tables import KEY_COLUMNS, names_sha256

CLASSES = ("grass", "gravel", "sand")
FEATURES = ("f0", "f1", "f2", "f3")
PARAMS: dict[str, Any] = {"window_s": 1.0, "hop_s": 0.5}
EXTRACTOR = "synthetic"


@dataclass
class Samples:
    """Samples × features and their key columns (as KEY_COLUMNS names)."""

    X: np.ndarray
    names: list[str]
    keys: dict[str, np.ndarray]

    def take(self, rows: np.ndarray) -> Samples:
        return Samples(self.X[rows], self.names, {k: v[rows] for k, v in self.keys.items()})

    @property
    def labels(self) -> np.ndarray:
        return self.keys["label"]

    @property
    def groups(self) -> np.ndarray:
        return self.keys["group"]


def make_samples(
    *,
    seed: int = 2,
    classes: tuple[str, ...] = CLASSES,
    n_groups: int = 4,
    per_group: int = 6,
    separation: float = 1.0,
    group_offset: float = 0.3,
    noise: float = 0.15,
    names: tuple[str, ...] = FEATURES,
) -> Samples:
    """``len(classes)`` classes × ``n_groups`` groups (runs) × ``per_group`` samples.

    Class c has mean ``separation * e_c`` (one axis per class, cyclic), each group adds an
    offset drawn with std ``group_offset``, each sample noise with std ``noise``. The last
    group of every class is the ``test`` split, the others ``train``. The defaults give an
    svm-rbf whose test accuracy is below 0.9 (grouped CV visibly under stratified CV);
    ``group_offset=1.0`` makes the gap large.
    """
    rng = np.random.default_rng(seed)
    d = len(names)
    rows: list[np.ndarray] = []
    keys: dict[str, list[Any]] = {k: [] for k in KEY_COLUMNS}
    for c, label in enumerate(classes):
        mean = np.zeros(d)
        mean[c % d] = separation
        for g in range(n_groups):
            offset = rng.normal(0.0, group_offset, d)
            for i in range(per_group):
                rows.append(mean + offset + rng.normal(0.0, noise, d))
                keys["sample_id"].append(f"{label}-g{g}-{i:02d}")
                keys["recording_id"].append(f"rec-{label}-{g}")
                keys["label"].append(label)
                keys["group"].append(f"run-{label}-{g}")
                keys["split"].append("test" if g == n_groups - 1 else "train")
                keys["t_start_ns"].append(i * 1_000_000_000)
                keys["t_end_ns"].append(i * 1_000_000_000 + 500_000_000)
    arrays = {
        k: np.asarray(v, dtype=np.int64 if k.endswith("_ns") else object) for k, v in keys.items()
    }
    return Samples(np.asarray(rows, dtype=np.float64), list(names), arrays)


def write_feature_table(
    path: Path,
    samples: Samples,
    *,
    extractor: str = EXTRACTOR,
    params: dict[str, Any] | None = None,
    version: str = "1",
) -> Path:
    """A feature table as ``terrainctl features`` writes it (key columns, floats, metadata)."""
    columns: dict[str, pa.Array] = {}
    for key in KEY_COLUMNS:
        typ = pa.int64() if key.endswith("_ns") else pa.string()
        columns[key] = pa.array(list(samples.keys[key]), typ)
    for j, name in enumerate(samples.names):
        columns[name] = pa.array(samples.X[:, j], pa.float64())
    meta = {
        b"terrainctl.extractor": extractor.encode(),
        b"terrainctl.extractor_version": version.encode(),
        b"terrainctl.params": json.dumps(PARAMS if params is None else params).encode(),
        b"terrainctl.feature_names_sha256": names_sha256(samples.names).encode(),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(columns).replace_schema_metadata(meta), path)
    return path


runner = CliRunner()


def invoke(*args: str | Path) -> tuple[int, str, str]:
    """Run the CLI app as the console script does: a TerrainctlError → its exit code.

    Returns (exit code, stdout, message): the message is the error's text (the line the
    entry point prints on stderr) when one was raised, else the captured stderr.
    """
    from terrainctl.cli import app
    from terrainctl.errors import TerrainctlError

    result = runner.invoke(app, [str(a) for a in args], catch_exceptions=True)
    if isinstance(result.exception, TerrainctlError):
        return result.exception.exit_code, result.stdout, str(result.exception)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result.exit_code, result.stdout, result.stderr
