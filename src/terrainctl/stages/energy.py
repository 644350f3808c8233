"""``terrainctl energy``: motor current of every run → energy and J/cm per gait and terrain.

A run is a recording whose joint states carry the motor current in ``effort`` (A) and
whose manifest params give ``distance_cm`` (and, when known, ``gait``, ``cycles`` and
``voltage_v``; ``--voltage`` overrides or supplies the supply voltage). The table is seed
001 Table V: energy for a number of gait cycles (default 3) and J/cm, averaged over runs.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from terrainctl.core.energy import EnergyRow, EnergyTable, run_energy
from terrainctl.errors import ConfigError, DatasetError
from terrainctl.io.capture_reader import read_recording, read_recordings
from terrainctl.io.energy_table import write_energy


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
    captures: Path,
    *,
    voltage: float | None = None,
    cycles: float = 3.0,
    output: Path | None = None,
) -> EnergyTable:
    """Eqs. 7–8 for every run of ``captures``, averaged per (terrain, gait); energy for
    ``cycles`` gait cycles (a run's params ``cycles``: how many it walked); written to
    ``output`` (Parquet) when given."""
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
    table = EnergyTable(rows, cycles, skipped)
    if output is not None:
        write_energy(table, output)
    return table
