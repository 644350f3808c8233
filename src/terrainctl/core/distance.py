"""Distance walked over a replayed route against fixed gaits (seed 000 Tables 5–6), pure numpy.

A segment's distance with the supervisor sums, decision by decision, the speed (cm/s) the
gait-grid trials of that terrain achieved at the state's v_down; the best and worst fixed
v_down walk the whole segment at their speed. Results are dataclasses (``to_json()``: the
``simulate --json`` form).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from terrainctl.core.replay import Route
from terrainctl.core.supervisor import Supervisor
from terrainctl.errors import ConfigError, DatasetError


@dataclass
class SegmentDistance:
    """One route segment: distance (cm) and speed (cm/s) with the supervisor, and with the
    best / worst fixed v_down of its terrain."""

    terrain: str
    duration_s: float
    controller_cm: float
    best_cm: float
    best_v_down: float
    worst_cm: float
    worst_v_down: float
    controller_cm_s: float
    best_cm_s: float
    worst_cm_s: float


def _walked(
    states: list[str], sup: Supervisor, options: dict[float, float], terrain: str, rate: float
) -> float:
    """cm walked over one segment's states, each decision at its state's v_down speed."""
    walked = 0.0
    for state in states:
        setting = sup.speed[state]
        if isinstance(setting, str):
            msg = "trials: the distance table needs a v_down (speed) controller, not a gait one"
            raise ConfigError(msg, param="trials")
        v = round(setting, 6)
        if v not in options:
            msg = f"trials: no trial of {terrain!r} at v_down {v:g} (the supervisor uses it)"
            raise DatasetError(msg, param="trials")
        walked += options[v] / rate
    return walked


def distance_table(
    states: list[str],
    route: Route,
    sup: Supervisor,
    speeds: dict[tuple[str, float], float],
) -> list[SegmentDistance]:
    """Per route segment: distance walked with the supervisor (its (N,) ``states``), and with
    the best / worst fixed v_down of that terrain (seed 000 Tables 5–6); ``speeds``:
    (terrain, v_down) → cm/s of the gait-grid trials."""
    rows, start = [], 0
    for terrain, n in zip(route.terrains, route.samples, strict=True):
        options = {v: s for (t, v), s in speeds.items() if t == terrain}
        if not options:
            msg = f"trials: no gait-grid trial of {terrain!r}; the distance table needs one"
            raise DatasetError(msg, param="trials")
        walked = _walked(states[start : start + n], sup, options, terrain, route.rate_hz)
        seconds = n / route.rate_hz
        best_v = max(options, key=lambda v: options[v])
        worst_v = min(options, key=lambda v: options[v])
        rows.append(
            SegmentDistance(
                terrain=terrain,
                duration_s=seconds,
                controller_cm=walked,
                best_cm=options[best_v] * seconds,
                best_v_down=best_v,
                worst_cm=options[worst_v] * seconds,
                worst_v_down=worst_v,
                controller_cm_s=walked / seconds,
                best_cm_s=options[best_v],
                worst_cm_s=options[worst_v],
            )
        )
        start += n
    return rows


@dataclass
class Stats:
    """min, max, mean and σ (sample standard deviation, N − 1; 0 for one value)."""

    min: float
    max: float
    mean: float
    std: float

    @classmethod
    def of(cls, values: list[float]) -> Stats:
        v = np.asarray(values, dtype=np.float64)
        std = float(v.std(ddof=1)) if len(v) > 1 else 0.0
        return cls(float(v.min()), float(v.max()), float(v.mean()), std)


@dataclass
class Differences:
    """Over the segments: best − worst fixed gait, and best − the supervisor."""

    best_minus_worst: Stats
    best_minus_controller: Stats


@dataclass
class DifferenceSummary:
    """Seed 000 Table 5 (distance, cm) and Table 6 (speed, cm/s) over the route's segments."""

    segments: int
    distance_cm: Differences
    speed_cm_s: Differences

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def difference_summary(rows: list[SegmentDistance]) -> DifferenceSummary:
    """Seed 000 Tables 5 (distance, cm) and 6 (speed, cm/s): min, max, μ and σ over the
    route's segments of best − worst and best − controller."""
    tables = {}
    for unit in ("cm", "cm_s"):
        best = np.array([getattr(r, f"best_{unit}") for r in rows])
        worst = np.array([getattr(r, f"worst_{unit}") for r in rows])
        controller = np.array([getattr(r, f"controller_{unit}") for r in rows])
        tables[unit] = Differences(
            Stats.of((best - worst).tolist()), Stats.of((best - controller).tolist())
        )
    return DifferenceSummary(len(rows), tables["cm"], tables["cm_s"])
