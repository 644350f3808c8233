"""The ``energy`` table on disk: Parquet rows (terrain, gait, runs, joules, watts,
joules_per_cm), metadata ``terrainctl.kind = energy`` and ``terrainctl.cycles``."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import pyarrow as pa

from terrainctl.core.energy import EnergyRow, EnergyTable
from terrainctl.errors import DatasetError
from terrainctl.io.tables import write_table_atomic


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
