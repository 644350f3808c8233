"""The hybrid robot's locomotion chart over a recorded route's decisions (pure numpy).

:func:`replay_decisions` filters one recording's classifier decisions, runs the chart
(seed 002 Fig. 6, :mod:`terrainctl.core.locomotion`) with the operator's events
(:func:`resume_indices`) and, in the stair modes, looks for the step edge in each depth
frame; :class:`RouteReport` / :class:`ChartReplay` are the result (``to_json()``: the
``simulate --json`` form).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from terrainctl.core.locomotion import (
    LocomotionChart,
    LocomotionSummary,
    locomotion_summary,
    row_sum_step,
    run_chart,
)
from terrainctl.core.replay import Classifier, apply_filter
from terrainctl.core.simulation import detection_delays, switches

STAIR_MODES = ("stair_ascent", "stair_descent")


def resume_indices(
    frame: np.ndarray[Any, Any], truth: list[str], rate_hz: float, script: list[float] | None
) -> tuple[set[int], str]:
    """Decision indices of the operator's event, and where they came from. ``frame``: the
    frame number of each decision; ``script``: seconds after frame 0, or None for the
    simulated operator (every decision off Nontraversable ground: it acts only in stop)."""
    if script is None:
        return {i for i, t in enumerate(truth) if t != "nontraversable"}, "off nontraversable"
    at = np.searchsorted(frame, np.ceil(np.asarray(script) * rate_hz - 1e-9))
    return {int(i) for i in at if i < len(frame)}, "scripted"


@dataclass
class RouteReport:
    """One route recording replayed: accuracy raw / filtered, the filter's mean delay and
    switches, the chart's locomotion summary, the operator's events, the step edges seen."""

    recording: str
    frames: int
    raw_accuracy: float
    filtered_accuracy: float
    mean_delay_frames: float | None
    filtered_switches: int
    locomotion: LocomotionSummary
    operator: str
    operator_resumes: int
    stair_mode_frames: int
    step_edges_seen: int

    def to_json(self) -> dict[str, Any]:
        """One entry of ``routes`` in ``simulate --json`` (the locomotion summary inline)."""
        doc = asdict(self)
        return {**doc.pop("locomotion"), **doc}


@dataclass
class ChartReplay:
    """The filter, its window, the decision rate (Hz) and one report per route recording."""

    filter: str
    window: int
    rate_hz: float
    routes: list[RouteReport]

    def to_json(self) -> dict[str, Any]:
        """The ``simulate --json`` document of a locomotion chart's replay."""
        return {
            "filter": self.filter,
            "window": self.window,
            "rate_hz": self.rate_hz,
            "routes": [r.to_json() for r in self.routes],
        }


@dataclass
class Decisions:
    """One route recording's (N,) decisions: frame number, true and raw class indices."""

    frame: np.ndarray[Any, Any]
    truth: np.ndarray[Any, Any]
    raw: np.ndarray[Any, Any]


def replay_decisions(
    chart: LocomotionChart, d: Decisions, clf: Classifier, depth: Any, source: str, *,
    kind: str, window: int, rate_hz: float, stickiness: float, operator: list[float] | None,
) -> RouteReport:  # fmt: skip
    """Filter one recording's decisions, run the chart, and report; ``depth``: its depth
    frames (H, W metres) by frame number, or None when it has none."""
    filtered = apply_filter(d.raw, clf, kind, window, stickiness)
    names = [clf.classes[c] for c in d.truth]
    resumes, who = resume_indices(d.frame, names, rate_hz, operator)
    states = run_chart(chart, [clf.classes[c] for c in filtered], resumes)
    in_stairs, seen = _steps(chart, states, d.frame, depth)
    resumed = sum(i in resumes and states[i - 1] == "stop" for i in range(1, len(states)))
    delays = [c.delay for c in detection_delays(d.truth, filtered) if c.delay is not None]
    return RouteReport(
        recording=source,
        frames=len(d.truth),
        raw_accuracy=float(np.mean(d.raw == d.truth)),
        filtered_accuracy=float(np.mean(filtered == d.truth)),
        mean_delay_frames=float(np.mean(delays)) if delays else None,
        filtered_switches=switches(filtered),
        locomotion=locomotion_summary(chart, names, states, rate_hz),
        operator=who,
        operator_resumes=int(resumed),
        stair_mode_frames=in_stairs,
        step_edges_seen=seen,
    )


def _steps(
    chart: LocomotionChart, states: list[str], frame: np.ndarray[Any, Any], depth: Any
) -> tuple[int, int]:
    """Frames executed in a stair mode, and those whose depth image shows a step edge."""
    in_stairs = [i for i, s in enumerate(states) if s in STAIR_MODES]
    if depth is None:
        return len(in_stairs), 0
    seen = sum(
        row_sum_step(depth[int(frame[i])], chart) for i in in_stairs if int(frame[i]) < len(depth)
    )
    return len(in_stairs), int(seen)
