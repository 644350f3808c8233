"""The gait-speed control law of seed 000 §5 (Eq. 9), pure numpy.

Performance(v) = (1 − v + Std_z_norm(v)) / 2, with v the leg-lowering speed v_down as a
fraction of the servo's maximum and Std_z_norm the standard deviation of the
bias-compensated z acceleration of a trial, min–max normalised to [0, 1] over every trial
of the same lift speed. Per terrain the optimal v_down minimises the mean performance of
its trials; ties go to the faster speed (the robot should move as fast as possible).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from terrainctl.errors import ConfigError


@dataclass
class SpeedTable:
    """Per terrain: the mean performance at each v_down, and the optimum.

    ``performance`` is (n_terrains, n_speeds) over ``terrains`` × ``speeds`` (ascending).
    """

    lift: float
    terrains: list[str]
    speeds: list[float]
    performance: NDArray[np.float64]

    def optimum(self) -> dict[str, float]:
        """terrain → the v_down of least performance, ties to the faster speed."""
        best = {}
        for i, terrain in enumerate(self.terrains):
            row = self.performance[i]
            # reversed so argmin's first-of-ties picks the fastest tied speed
            k = len(row) - 1 - int(np.argmin(row[::-1]))
            best[terrain] = self.speeds[k]
        return best


def normalise(std_z: NDArray[np.float64]) -> NDArray[np.float64]:
    """Min–max over the given trials to [0, 1]; all equal → zeros."""
    low, high = float(np.min(std_z)), float(np.max(std_z))
    if high == low:
        return np.zeros_like(std_z)
    return (std_z - low) / (high - low)


def speed_table(
    terrains: NDArray[np.str_] | list[str],
    v_down: NDArray[np.float64],
    std_z: NDArray[np.float64],
    *,
    lift: float,
) -> SpeedTable:
    """Eq. 9 over the trials of one lift speed: ``terrains``, ``v_down``, ``std_z`` are (n,)."""
    names = np.asarray(terrains, dtype=object)
    v = np.asarray(v_down, dtype=np.float64)
    s = np.asarray(std_z, dtype=np.float64)
    if not (len(names) == len(v) == len(s)) or len(s) == 0:
        msg = f"lift {lift}: terrains, v_down and std_z must be non-empty and of one length"
        raise ConfigError(msg)
    bad = ~np.isfinite(s) | ~np.isfinite(v)
    if bad.any():
        msg = f"lift {lift}: {int(bad.sum())} trial(s) with a NaN std(a_z) or v_down; drop them"
        raise ConfigError(msg)
    speeds = sorted({round(float(x), 6) for x in v})
    if len(speeds) < 2:
        msg = f"lift {lift}: only one v_down ({speeds[0]}); Eq. 9 needs a grid of speeds"
        raise ConfigError(msg)
    order = sorted({str(t) for t in names})
    norm = normalise(s)
    table = np.empty((len(order), len(speeds)))
    for i, terrain in enumerate(order):
        for k, speed in enumerate(speeds):
            cell = (names == terrain) & np.isclose(v, speed)
            if not cell.any():
                msg = f"lift {lift}: no trial of {terrain!r} at v_down {speed}; the grid has a hole"
                raise ConfigError(msg)
            table[i, k] = (1.0 - speed + float(np.mean(norm[cell]))) / 2.0
    return SpeedTable(lift, order, speeds, table)
