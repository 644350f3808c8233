"""``terrainctl energy``: motor current of every run → energy and J/cm per gait and terrain.

A run is a recording whose joint states carry the motor current in ``effort`` (A) and
whose manifest params give ``distance_cm`` (and, when known, ``gait``, ``cycles`` and
``voltage_v``; ``--voltage`` overrides or supplies the supply voltage). The table is seed
001 Table V: energy for ``cycles`` gait cycles (default 3) and J/cm, averaged over runs.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from terrainctl.core.energy import run_energy
from terrainctl.errors import ConfigError, DatasetError
from terrainctl.io.capture_reader import read_recording, read_recordings
from terrainctl.io.tables import write_table_atomic


@dataclass
class EnergyTable:
    """Rows (terrain, gait) with runs, J per ``cycles`` cycles, W and J/cm (means)."""

    rows: list[dict[str, Any]]
    cycles: float
    skipped: dict[str, str]

    def cheapest(self) -> dict[str, str]:
        """terrain → the gait of least J/cm."""
        best: dict[str, tuple[float, str]] = {}
        for r in self.rows:
            if r["terrain"] not in best or r["joules_per_cm"] < best[r["terrain"]][0]:
                best[r["terrain"]] = (r["joules_per_cm"], r["gait"])
        return {t: g for t, (_, g) in sorted(best.items())}


def _currents(values: np.ndarray[Any, Any], channels: list[str]) -> np.ndarray[Any, Any]:
    columns = [i for i, c in enumerate(channels) if c.endswith("_effort")]
    return values[:, columns]


def energy_table(
    captures: Path, *, voltage: float | None = None, cycles: float = 3.0
) -> EnergyTable:
    """Eqs. 7–8 for every run of ``captures``, averaged per (terrain, gait)."""
    if cycles <= 0:
        msg = f"--cycles {cycles}: must be positive"
        raise ConfigError(msg)
    cells: dict[tuple[str, str], list[Any]] = {}
    skipped: dict[str, str] = {}
    for row in read_recordings(captures):
        if row["error"] is not None:
            continue
        params = json.loads(row["params"] or "{}")
        volts = voltage if voltage is not None else params.get("voltage_v")
        if "distance_cm" not in params or volts is None:
            skipped[row["source"]] = "no distance_cm or voltage (manifest params / --voltage)"
            continue
        joints = read_recording(captures, row, ("joints",)).signals.get("joints")
        currents = None if joints is None else _currents(joints.values, joints.channels)
        if currents is None or currents.shape[1] == 0:
            skipped[row["source"]] = "no joint effort (motor current) samples"
            continue
        run = run_energy(joints.t_ns, currents, float(volts), float(params["distance_cm"]))  # type: ignore[union-attr]
        per = run.joules / float(params["cycles"]) * cycles if "cycles" in params else run.joules
        key = (str(row["label"]), str(params.get("gait", "-")))
        cells.setdefault(key, []).append((per, run.watts, run.joules_per_cm))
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
            {
                "terrain": terrain,
                "gait": gait,
                "runs": len(runs),
                "joules": float(a[:, 0].mean()),
                "watts": float(a[:, 1].mean()),
                "joules_per_cm": float(a[:, 2].mean()),
            }
        )
    return EnergyTable(rows, cycles, skipped)


def write_energy(table: EnergyTable, path: Path) -> None:
    """The table as Parquet (terrain, gait, runs, joules, watts, joules_per_cm)."""
    columns = {k: [r[k] for r in table.rows] for k in table.rows[0]}
    meta = {"terrainctl.kind": "energy", "terrainctl.cycles": str(table.cycles)}
    write_table_atomic(pa.table(columns).replace_schema_metadata(meta), path)


def read_energy_choice(path: Path) -> dict[str, str]:
    """terrain → cheapest gait (least J/cm) from an ``energy`` Parquet table."""
    import pyarrow.parquet as pq

    try:
        rows = pq.read_table(path).to_pylist()
    except (OSError, pa.ArrowException) as err:
        msg = f"--energy {path}: not a readable energy table ({err}); see `terrainctl energy`"
        raise DatasetError(msg) from None
    needed = {"terrain", "gait", "joules_per_cm"}
    if not rows or not needed <= set(rows[0]):
        msg = f"--energy {path}: needs columns terrain, gait, joules_per_cm"
        raise DatasetError(msg)
    return EnergyTable(rows, 0.0, {}).cheapest()
