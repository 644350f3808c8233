"""Locomotion-mode selection of the hybrid robot (seed 002 §4, Fig. 6), pure numpy.

Terrain classes select a mode: Level Ground → ``wheeled``, Uneven → ``legged``, Stair Up /
Stair Down → ``stair_ascent`` / ``stair_descent`` (mixed wheel-leg locomotion that starts on
wheels and watches the depth image for the step edge), Nontraversable → ``stop`` and the
control goes to the operator (a manual hand-over). Changing between wheel-based modes and
the legged mode passes through ``wheels_to_legs`` / ``legs_to_wheels`` for one decision.

``stop`` is left only by the operator (§4.1: "the operator directs the hybrid quadruped away
from the Nontraversable region and returns the control to the system"; Fig. 13: "the manual
mode is only disabled by the human operator"): the terrain decisions made meanwhile are
recorded but keep ``stop``, and the operator's event :data:`OPERATOR_RESUME`, uncontrollable
like the terrain events, hands the robot back on wheels (``wheeled``, the mode it is driven
away in); the next decision then selects the mode as usual.

Step detection (§4.3): the mean depth of each row of a band of columns in the lower part of
the image; a step is seen when two consecutive rows differ by more than ``threshold``
relative to the nearer row's depth. The band and threshold are empirical, as in the paper
(defaults chosen on the hybrid5 preset: stairs 0.10–0.32, level ground and uneven ≤ 0.08).
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrainctl.errors import ConfigError

WHEELED = frozenset({"wheeled", "stair_ascent", "stair_descent"})
TRANSITIONS = {("wheeled", "legged"): "wheels_to_legs", ("legged", "wheeled"): "legs_to_wheels"}
STOP = "stop"
OPERATOR_RESUME = "operator_resume"  # the operator returns control: stop → RESUME_MODE
RESUME_MODE = "wheeled"


@dataclass
class LocomotionChart:
    """Class → mode, and the step-detection parameters."""

    modes: dict[str, str] = field(
        default_factory=lambda: {
            "level_ground": "wheeled",
            "uneven": "legged",
            "stair_up": "stair_ascent",
            "stair_down": "stair_descent",
            "nontraversable": "stop",
        }
    )
    rows: tuple[float, float] = (0.5, 1.0)
    columns: tuple[float, float] = (0.35, 0.65)
    threshold: float = 0.08

    def states(self) -> list[str]:
        """Every state of the chart: the modes, then the two transitional controllers."""
        return [*dict.fromkeys(self.modes.values()), *TRANSITIONS.values()]


def _family(mode: str) -> str:
    return "wheeled" if mode in WHEELED else mode


BRIDGE_TARGET = {bridge: target for (_, target), bridge in TRANSITIONS.items()}


def next_state(chart: LocomotionChart, state: str, decision: str) -> str:
    """One step of the chart on a terrain decision: ``stop`` stays (manual control until
    the operator's event); a mode of the other family is reached through its transitional
    controller; a transitional controller completes into the wanted mode, or turns back
    through the reverse one when the decision flips back."""
    if state == STOP:
        return STOP
    wanted = chart.modes[decision]
    here = BRIDGE_TARGET.get(state, state)
    bridge = TRANSITIONS.get((_family(here), _family(wanted)))
    return bridge if bridge is not None else wanted


def chart_events(chart: LocomotionChart) -> list[str]:
    """The chart's events: the terrain classes, then the operator's (all uncontrollable)."""
    return [*chart.modes, OPERATOR_RESUME]


def chart_transitions(chart: LocomotionChart) -> list[tuple[str, str, str]]:
    """(state, event, next state): every state on every class, and ``stop`` on the
    operator's event: the chart as a DES."""
    terrain = [(x, e, next_state(chart, x, e)) for x in chart.states() for e in chart.modes]
    return [*terrain, (STOP, OPERATOR_RESUME, RESUME_MODE)]


def run_chart(
    chart: LocomotionChart, decisions: list[str], resumes: Collection[int] = ()
) -> list[str]:
    """The executed state per decision, starting in the first decision's mode.

    ``resumes``: the decision indices at which the operator's event comes (before that
    decision); it acts only in ``stop``.
    """
    unknown = sorted(set(decisions) - set(chart.modes))
    if unknown:
        msg = f"class(es) {', '.join(unknown)} have no locomotion mode in the chart"
        raise ConfigError(msg)
    states: list[str] = []
    state = chart.modes[decisions[0]] if decisions else STOP
    for i, decision in enumerate(decisions):
        if state == STOP and i in resumes:
            state = RESUME_MODE
        state = next_state(chart, state, decision)
        states.append(state)
    return states


@dataclass
class LocomotionSummary:
    """False locomotion (frames, s, episodes), manual hand-overs (all, and those onto
    Nontraversable ground), transitional frames, and time under manual control."""

    false_locomotion_frames: int
    false_locomotion_s: float
    false_locomotion_episodes: int
    manual_handovers: int
    handovers_on_nontraversable: int
    transitions: int
    manual_frames: int
    manual_s: float


def locomotion_summary(
    chart: LocomotionChart, truth: list[str], states: list[str], rate_hz: float
) -> LocomotionSummary:
    """False locomotion (a mode executed on a terrain that needs another; transitional
    frames excluded), manual hand-overs (entries into ``stop``) and time under manual
    control; a ``stop`` frame on traversable ground counts as false locomotion."""
    wrong = [
        s != chart.modes[t]
        for s, t in zip(states, truth, strict=True)
        if s not in TRANSITIONS.values()
    ]
    episodes, inside = 0, False
    for s, t in zip(states, truth, strict=True):
        bad = s not in TRANSITIONS.values() and s != chart.modes[t]
        episodes += bad and not inside
        inside = bad
    entries = [
        i for i, s in enumerate(states) if s == "stop" and (i == 0 or states[i - 1] != "stop")
    ]
    justified = sum(truth[i] == "nontraversable" for i in entries)
    return LocomotionSummary(
        false_locomotion_frames=int(sum(wrong)),
        false_locomotion_s=float(sum(wrong) / rate_hz),
        false_locomotion_episodes=int(episodes),
        manual_handovers=len(entries),
        handovers_on_nontraversable=int(justified),
        transitions=sum(s in TRANSITIONS.values() for s in states),
        manual_frames=sum(s == STOP for s in states),
        manual_s=float(sum(s == STOP for s in states) / rate_hz),
    )


def row_sum_step(depth: NDArray[np.floating[Any]], chart: LocomotionChart) -> bool:
    """Whether the depth frame (H, W metres, NaN = no return) shows a step edge."""
    h, w = depth.shape
    band = depth[
        int(chart.rows[0] * h) : int(chart.rows[1] * h),
        int(chart.columns[0] * w) : int(chart.columns[1] * w),
    ]
    with np.errstate(all="ignore"):
        valid = np.isfinite(band)
        counts = valid.sum(axis=1)
        rows = np.where(
            counts > 0, np.where(valid, band, 0).sum(axis=1) / np.maximum(counts, 1), np.nan
        )
        jumps = np.abs(np.diff(rows)) / rows[:-1]
    jumps = jumps[np.isfinite(jumps)]
    return bool(jumps.size and jumps.max() > chart.threshold)
