"""The gait-speed control law of seed 000 §5 (Eq. 9), pure numpy.

Performance(v) = (1 − v + Std_z_norm(v)) / 2, with v the leg-lowering speed v_down as a
fraction of the servo's maximum and Std_z_norm the standard deviation of the
bias-compensated z acceleration of a trial, min–max normalised to [0, 1] over every trial
of the same lift speed. Per terrain the optimal v_down minimises the mean performance of
its trials; ties go to the faster speed (the robot should move as fast as possible).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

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


def speed_tables(
    terrains: NDArray[Any],
    v_lift: NDArray[np.float64],
    v_down: NDArray[np.float64],
    std_z: NDArray[np.float64],
) -> dict[float, SpeedTable]:
    """One :func:`speed_table` per lift speed present in the trials."""
    lifts = sorted({round(float(x), 6) for x in v_lift})
    tables = {}
    for lift in lifts:
        rows = np.isclose(v_lift, lift)
        tables[lift] = speed_table(terrains[rows], v_down[rows], std_z[rows], lift=lift)
    return tables


def state_name(speed: float | str) -> str:
    """0.8 → ``V08`` (the seed's state names); 0.75 → ``V075``; a gait name stays itself."""
    if isinstance(speed, str):
        return speed
    tenths = speed * 10
    if abs(tenths - round(tenths)) < 1e-9:
        return f"V{round(tenths):02d}"
    return "V" + f"{speed:g}".replace(".", "")


@dataclass
class Supervisor:
    """S = (X, E, f, x0, Xm) of seed 000 Eqs. 10–12.

    ``states`` are the distinct optimal settings — v_down speeds (``V08``…), or gait names
    when the controller minimises energy — ``events`` name terrain classes (or groups of
    them); ``f`` sends every state on an event to that event's state. ``speed`` maps a
    state to its setting; ``terrain_event`` maps each terrain to the event it raises.
    """

    states: list[str]
    speed: dict[str, float | str]
    events: list[str]
    target: dict[str, str]
    terrain_event: dict[str, str]
    initial: str
    marked: list[str]

    def transitions(self) -> list[tuple[str, str, str]]:
        """(from state, event, to state) for every state and event: f is total."""
        return [(x, e, self.target[e]) for x in self.states for e in self.events]

    def step(self, state: str, terrain: str) -> str:
        """The state after the event ``terrain`` raises."""
        return self.target[self.terrain_event[terrain]]


def build_supervisor(
    optimum: dict[str, float] | dict[str, str],
    *,
    events: str = "per-class",
    abbrev: dict[str, str] | None = None,
    initial: str | None = None,
) -> Supervisor:
    """The supervisor of an optimum table (terrain → v_down, or terrain → gait name).

    ``events="per-class"``: one event per terrain (its abbreviation when known).
    ``"grouped"``: one event per terrain whose speed differs from the default group (the
    speed most terrains share; ties to the faster) and one neutral event ``nt`` for the rest.
    ``initial`` defaults to the default group's state (where most terrains are walked).
    """
    if not optimum:
        msg = "no terrains in the speed table"
        raise ConfigError(msg)
    names = abbrev or {}
    settings: list[Any] = list(optimum.values())
    # fastest speed first; gait names in name order
    speeds = sorted(set(settings), reverse=not isinstance(settings[0], str))
    counts = {v: settings.count(v) for v in speeds}
    default = max(speeds, key=lambda v: (counts[v], -speeds.index(v)))
    state_of = {v: state_name(v) for v in speeds}
    terrain_event, target = _events(optimum, events, names, default, state_of)
    states = [state_of[v] for v in speeds]
    start = state_of[default] if initial is None else initial
    if start not in states:
        msg = f"initial state {start!r}: not a state (states: {', '.join(states)})"
        raise ConfigError(msg, param="initial state")
    return Supervisor(
        states,
        {state_of[v]: v for v in speeds},
        sorted(target),
        target,
        terrain_event,
        start,
        list(states),
    )


def _events(
    optimum: dict[str, Any],
    events: str,
    names: dict[str, str],
    default: Any,
    state_of: dict[Any, str],
) -> tuple[dict[str, str], dict[str, str]]:
    """terrain → event and event → target state, per the ``events`` mode."""
    terrain_event: dict[str, str] = {}
    target: dict[str, str] = {}
    for terrain in sorted(optimum):
        v = optimum[terrain]
        if events == "grouped" and v == default:
            event = "nt"
        elif events in ("grouped", "per-class"):
            event = names.get(terrain, terrain)
        else:
            msg = f"events {events!r}: unknown (use per-class or grouped)"
            raise ConfigError(msg, param="events")
        if target.get(event, state_of[v]) != state_of[v]:
            msg = (
                f"event {event!r} would lead to both {target[event]} and {state_of[v]} "
                f"(terrain {terrain!r}); give the terrains distinct abbreviations"
            )
            raise ConfigError(msg)
        terrain_event[terrain] = event
        target[event] = state_of[v]
    if len(set(terrain_event.values())) < len(terrain_event) and events == "per-class":
        msg = "two terrains share an abbreviation; event names must be distinct"
        raise ConfigError(msg)
    return terrain_event, target
