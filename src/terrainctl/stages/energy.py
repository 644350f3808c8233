"""``terrainctl energy``: motor current of every run → energy and J/cm per gait and terrain.

A run is a recording whose joint states carry the motor current in ``effort`` (A) and
whose manifest params give ``distance_cm`` (and, when known, ``gait``, ``cycles`` and
``voltage_v``; ``--voltage`` overrides or supplies the supply voltage). The table is seed
001 Table V: energy for a number of gait cycles (default 3) and J/cm, averaged over runs.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from terrainctl.core.energy import run_energy
from terrainctl.errors import ConfigError, DatasetError
from terrainctl.io.capture_reader import read_recording, read_recordings
from terrainctl.io.tables import write_table_atomic


@dataclass
class EnergyRow:
    """One (terrain, gait): runs, J per the table's gait cycles, W and J/cm (means)."""

    terrain: str
    gait: str
    runs: int
    joules: float
    watts: float
    joules_per_cm: float


@dataclass
class EnergyTable:
    """Rows (terrain, gait) with runs, J per ``cycles`` gait cycles, W and J/cm (means), and
    the recordings skipped (source → why)."""

    rows: list[EnergyRow]
    cycles: float
    skipped: dict[str, str]

    def cheapest(self) -> dict[str, str]:
        """terrain → the gait of least J/cm."""
        best: dict[str, tuple[float, str]] = {}
        for r in self.rows:
            if r.terrain not in best or r.joules_per_cm < best[r.terrain][0]:
                best[r.terrain] = (r.joules_per_cm, r.gait)
        return {t: g for t, (_, g) in sorted(best.items())}

    def to_json(self) -> dict[str, Any]:
        """``energy --json``: cycles, rows, the cheapest gait per terrain, skipped runs."""
        return {
            "cycles": self.cycles,
            "rows": [asdict(r) for r in self.rows],
            "cheapest": self.cheapest(),
            "skipped": self.skipped,
        }


def _currents(values: np.ndarray[Any, Any], channels: list[str]) -> np.ndarray[Any, Any]:
    columns = [i for i, c in enumerate(channels) if c.endswith("_effort")]
    return values[:, columns]


def _run_cell(
    captures: Path, row: dict[str, Any], voltage: float | None, cycles: float
) -> tuple[tuple[str, str], tuple[float, float, float]] | str:
    """(terrain, gait) and (J per ``cycles`` cycles, W, J/cm) of one run, or why it is
    skipped."""
    params = json.loads(row["params"] or "{}")
    volts = voltage if voltage is not None else params.get("voltage_v")
    if "distance_cm" not in params or volts is None:
        return "no distance_cm or voltage (manifest params / --voltage)"
    joints = read_recording(captures, row, ("joints",)).signals.get("joints")
    currents = None if joints is None else _currents(joints.values, joints.channels)
    if currents is None or currents.shape[1] == 0:
        return "no joint effort (motor current) samples"
    run = run_energy(joints.t_ns, currents, float(volts), float(params["distance_cm"]))  # type: ignore[union-attr]
    per = run.joules / float(params["cycles"]) * cycles if "cycles" in params else run.joules
    key = (str(row["label"]), str(params.get("gait", "-")))
    return key, (per, run.watts, run.joules_per_cm)


def energy_table(
    captures: Path, *, voltage: float | None = None, cycles: float = 3.0
) -> EnergyTable:
    """Eqs. 7–8 for every run of ``captures``, averaged per (terrain, gait); energy for
    ``cycles`` gait cycles (a run's params ``cycles``: how many it walked)."""
    if cycles <= 0:
        msg = f"gait cycles {cycles}: must be positive"
        raise ConfigError(msg, param="gait cycles")
    cells: dict[tuple[str, str], list[Any]] = {}
    skipped: dict[str, str] = {}
    for row in read_recordings(captures):
        if row["error"] is not None:
            continue
        cell = _run_cell(captures, row, voltage, cycles)
        if isinstance(cell, str):
            skipped[row["source"]] = cell
            continue
        cells.setdefault(cell[0], []).append(cell[1])
    if not cells:
        msg = (
            f"{captures}: no run with joint effort and distance_cm (+ voltage) to compute "
            "energy from"
        )
        raise DatasetError(msg)
    rows = []
    for (terrain, gait), runs in sorted(cells.items()):
        a = np.array(runs)
        rows.append(
            EnergyRow(
                terrain=terrain,
                gait=gait,
                runs=len(runs),
                joules=float(a[:, 0].mean()),
                watts=float(a[:, 1].mean()),
                joules_per_cm=float(a[:, 2].mean()),
            )
        )
    return EnergyTable(rows, cycles, skipped)


def write_energy(table: EnergyTable, path: Path) -> None:
    """The table as Parquet (terrain, gait, runs, joules, watts, joules_per_cm)."""
    columns = {f.name: [getattr(r, f.name) for r in table.rows] for f in fields(EnergyRow)}
    meta = {"terrainctl.kind": "energy", "terrainctl.cycles": str(table.cycles)}
    write_table_atomic(pa.table(columns).replace_schema_metadata(meta), path)


def read_energy_choice(path: Path) -> dict[str, str]:
    """terrain → cheapest gait (least J/cm) from an ``energy`` Parquet table."""
    import pyarrow.parquet as pq

    try:
        rows = pq.read_table(path).to_pylist()
    except (OSError, pa.ArrowException) as err:
        msg = f"energy table {path}: not a readable Parquet table ({err}); see `terrainctl energy`"
        raise DatasetError(msg, param="energy table") from None
    needed = {"terrain", "gait", "joules_per_cm"}
    if not rows or not needed <= set(rows[0]):
        msg = f"energy table {path}: needs columns terrain, gait, joules_per_cm"
        raise DatasetError(msg, param="energy table")
    cells = [EnergyRow(r["terrain"], r["gait"], 0, 0.0, 0.0, r["joules_per_cm"]) for r in rows]
    return EnergyTable(cells, 0.0, {}).cheapest()
