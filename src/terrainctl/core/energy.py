"""Energy and efficiency of a gait on a terrain (seed 001 §VI, Eqs. 7–8), pure numpy.

Eq. 7: E = Σₜ V·iₜ / f over the n samples of a run, with V the (constant) supply voltage,
iₜ the motor current at sample t (here the sum over the motors) and f the sampling rate
(from the median spacing of the stamps). Power P = E / Δt. Eq. 8: F = E / Δd, the energy
per distance travelled (J/cm) — the seed's efficiency, "although it does not follow the
physics definition".
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrainctl.errors import DatasetError


@dataclass(frozen=True)
class RunEnergy:
    """One run: energy (J), duration (s), power (W), distance (cm), efficiency (J/cm)."""

    joules: float
    seconds: float
    watts: float
    centimetres: float
    joules_per_cm: float


def energy_joules(
    t_ns: NDArray[np.int64], current_a: NDArray[np.float64], voltage_v: float
) -> float:
    """Eq. 7 for (N,) stamps and (N,) or (N, motors) currents in A; NaN samples skipped."""
    if len(t_ns) < 2:
        msg = "a run needs at least two current samples for Eq. 7"
        raise DatasetError(msg)
    rate = 1e9 / float(np.median(np.diff(t_ns)))
    total = np.asarray(current_a, dtype=np.float64)
    if total.ndim == 2:
        total = np.nansum(total, axis=1)
    return float(voltage_v * np.nansum(total) / rate)


def run_energy(
    t_ns: NDArray[np.int64], current_a: NDArray[np.float64], voltage_v: float, distance_cm: float
) -> RunEnergy:
    """Eqs. 7–8 for one run."""
    joules = energy_joules(t_ns, current_a, voltage_v)
    seconds = float((t_ns[-1] - t_ns[0]) / 1e9)
    if distance_cm <= 0:
        msg = f"distance {distance_cm} cm: Eq. 8 needs a positive distance travelled"
        raise DatasetError(msg)
    return RunEnergy(
        joules,
        seconds,
        joules / seconds if seconds > 0 else float("nan"),
        distance_cm,
        joules / distance_cm,
    )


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
