"""A route replayed: classifier stream → temporal filter → supervisor → gait speed (pure numpy).

:func:`replay` makes the stream (``recorded`` or ``drawn``, :mod:`terrainctl.core.simulation`),
filters it, steps the supervisor and summarises (:class:`ReplaySummary`); :func:`sweep_row`
scores one window size (seed 002 Table 4). The distance walked is
:mod:`terrainctl.core.distance`. Results are dataclasses; ``to_json()`` gives the
``simulate --json`` form.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from terrainctl.core.simulation import (
    consecutive_filter,
    detection_delays,
    draw_stream,
    emission_from_confusion,
    hmm_filter,
    recorded_stream,
    route_truth,
    sticky_hmm,
    switches,
    vote_filter,
)
from terrainctl.core.supervisor import Supervisor
from terrainctl.errors import ConfigError, DatasetError

FILTERS = ("vote", "consecutive", "hmm", "none")
STREAMS = ("auto", "recorded", "drawn")


@dataclass
class Route:
    """Terrain segments (class name, decisions each) and the decision rate (Hz)."""

    terrains: list[str]
    samples: list[int]
    rate_hz: float


@dataclass
class Classifier:
    """Class names, pools of real decisions per true class, their confusion counts, and the
    held-out runs per class (each one recording's decisions in time order; empty when the
    rows carry no recording and time)."""

    classes: list[str]
    pools: dict[int, np.ndarray[Any, Any]]
    confusion: np.ndarray[Any, Any]
    source: str
    runs: dict[int, list[np.ndarray[Any, Any]]] = field(default_factory=dict)
    in_sample: bool = False

    @classmethod
    def from_predictions(
        cls,
        classes: list[str],
        truth: np.ndarray[Any, Any],
        predicted: np.ndarray[Any, Any],
        source: str,
        *,
        runs: dict[int, list[np.ndarray[Any, Any]]],
        in_sample: bool = False,
    ) -> Classifier:
        """From (N,) true and predicted class indices: the confusion counts and the pools."""
        k = len(classes)
        confusion = np.zeros((k, k), dtype=np.int64)
        np.add.at(confusion, (truth, predicted), 1)
        pools = {c: predicted[truth == c] for c in range(k) if (truth == c).any()}
        return cls(list(classes), pools, confusion, source, runs, in_sample=in_sample)


def held_out_runs(
    truth: np.ndarray[Any, Any],
    predicted: np.ndarray[Any, Any],
    recording: np.ndarray[Any, Any],
    start: np.ndarray[Any, Any],
    sample_id: np.ndarray[Any, Any],
) -> dict[int, list[np.ndarray[Any, Any]]]:
    """Per true class, each recording's predictions ordered by start time (ns), then id."""
    runs: dict[int, list[np.ndarray[Any, Any]]] = {}
    for rid in sorted({str(r) for r in recording}):
        rows = np.flatnonzero(recording == rid)
        rows = rows[np.lexsort((sample_id[rows].astype(str), start[rows]))]
        for c in np.unique(truth[rows]):  # a run has one label; split it if not
            mine = rows[truth[rows] == c]
            runs.setdefault(int(c), []).append(predicted[mine])
    return runs


def check_names(route: Route, clf: Classifier, sup: Supervisor) -> None:
    """Every route terrain is a class with held-out decisions; every class has an event."""
    unknown = [t for t in route.terrains if t not in clf.classes]
    if unknown:
        msg = (
            f"route terrain {unknown[0]!r} is not a class of the classifier "
            f"({', '.join(clf.classes)})"
        )
        raise ConfigError(msg)
    missing = [t for t in dict.fromkeys(route.terrains) if clf.classes.index(t) not in clf.pools]
    if missing:
        msg = f"no held-out decisions of {missing[0]!r} to draw its classifier stream from"
        raise DatasetError(msg)
    no_event = [c for c in clf.classes if c not in sup.terrain_event]
    if no_event:
        msg = (
            f"the controller has no event for class(es) {', '.join(no_event)}; build it from "
            "trials of every terrain the classifier knows"
        )
        raise ConfigError(msg)


def apply_filter(
    raw: np.ndarray[Any, Any], clf: Classifier, kind: str, window: int, stickiness: float
) -> np.ndarray[Any, Any]:
    """One of :data:`FILTERS` over the raw decisions."""
    if kind == "vote":
        return vote_filter(raw, window)
    if kind == "consecutive":
        return consecutive_filter(raw, window)
    if kind == "hmm":
        model = sticky_hmm(len(clf.classes), stickiness, emission_from_confusion(clf.confusion))
        return hmm_filter(raw, model)
    if kind == "none":
        return raw.copy()
    msg = f"filter {kind!r}: unknown (use {', '.join(FILTERS)})"
    raise ConfigError(msg, param="filter")


def resolve_stream(stream: str, route: Route, clf: Classifier) -> str:
    """``auto`` → ``recorded`` when every route terrain has held-out runs, else ``drawn``."""
    if stream not in STREAMS:
        msg = f"stream {stream!r}: unknown (use {', '.join(STREAMS)})"
        raise ConfigError(msg, param="stream")
    index = {c: i for i, c in enumerate(clf.classes)}
    covered = all(index.get(t) in clf.runs for t in route.terrains)
    if stream == "recorded" and not covered:
        msg = (
            "stream recorded: the classifier's held-out rows carry no recording_id / "
            "t_start_ns for every route terrain (a report's confusion never does); use "
            "the drawn stream"
        )
        raise ConfigError(msg, param="stream")
    if stream == "auto":
        return "recorded" if covered else "drawn"
    return stream


@dataclass
class ChangeReport:
    """One terrain change of the route: when (s), to which terrain, and the filter's delay."""

    at_s: float
    terrain: str
    delay_frames: int | None
    delay_s: float | None


@dataclass
class ReplaySummary:
    """Accuracy raw / filtered, delays per change, switches, time in a wrong gait."""

    stream: str
    samples: int
    rate_hz: float
    duration_s: float
    raw_accuracy: float
    filtered_accuracy: float
    changes: list[ChangeReport]
    mean_delay_frames: float | None
    missed_changes: int
    raw_switches: int
    filtered_switches: int
    gait_switches: int
    wrong_gait_s: float
    wrong_gait_fraction: float

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class Replay:
    """The timeline arrays (one entry per decision) and the summary of the replay."""

    truth: np.ndarray[Any, Any]
    raw: np.ndarray[Any, Any]
    filtered: np.ndarray[Any, Any]
    states: list[str]
    summary: ReplaySummary


def replay(
    route: Route,
    clf: Classifier,
    sup: Supervisor,
    *,
    kind: str = "vote",
    window: int = 13,
    stickiness: float = 0.99,
    seed: int = 0,
    stream: str = "drawn",
) -> Replay:
    """Make the stream (``recorded`` or ``drawn``), filter it, run the supervisor, and
    summarise."""
    check_names(route, clf, sup)
    index = {c: i for i, c in enumerate(clf.classes)}
    truth = route_truth([(index[t], n) for t, n in zip(route.terrains, route.samples, strict=True)])
    if stream == "recorded":
        raw = recorded_stream(truth, clf.runs, seed)
    else:
        raw = draw_stream(truth, clf.pools, seed)
    filtered = apply_filter(raw, clf, kind, window, stickiness)
    states = []
    state = sup.initial
    for c in filtered:
        state = sup.step(state, clf.classes[c])
        states.append(state)
    summary = summarise(truth, raw, filtered, states, route, clf, sup, stream)
    return Replay(truth, raw, filtered, states, summary)


def summarise(
    truth: np.ndarray[Any, Any],
    raw: np.ndarray[Any, Any],
    filtered: np.ndarray[Any, Any],
    states: list[str],
    route: Route,
    clf: Classifier,
    sup: Supervisor,
    stream: str,
) -> ReplaySummary:
    """The replay's (N,) true / raw / filtered classes and supervisor states, summarised."""
    right = [sup.target[sup.terrain_event[clf.classes[c]]] for c in truth]
    wrong = np.array([s != g for s, g in zip(states, right, strict=True)])
    changes = detection_delays(truth, filtered)
    delays = [c.delay for c in changes if c.delay is not None]
    return ReplaySummary(
        stream=stream,
        samples=len(truth),
        rate_hz=route.rate_hz,
        duration_s=len(truth) / route.rate_hz,
        raw_accuracy=float(np.mean(raw == truth)),
        filtered_accuracy=float(np.mean(filtered == truth)),
        changes=[
            ChangeReport(
                at_s=c.at / route.rate_hz,
                terrain=clf.classes[c.true],
                delay_frames=c.delay,
                delay_s=None if c.delay is None else c.delay / route.rate_hz,
            )
            for c in changes
        ],
        mean_delay_frames=float(np.mean(delays)) if delays else None,
        missed_changes=sum(c.delay is None for c in changes),
        raw_switches=switches(raw),
        filtered_switches=switches(filtered),
        gait_switches=switches(np.array(states, dtype=object)),
        wrong_gait_s=float(wrong.sum() / route.rate_hz),
        wrong_gait_fraction=float(wrong.mean()),
    )


@dataclass
class StreamScore:
    """One window size on one stream: filtered accuracy, mean delay, time in a wrong gait."""

    filtered_accuracy: float
    mean_delay_frames: float | None
    mean_delay_s: float | None
    wrong_gait_fraction: float


@dataclass
class SweepRow:
    """One window size: the first stream's score, and every stream's under ``streams``."""

    window: int
    score: StreamScore
    streams: dict[str, StreamScore]

    def to_json(self) -> dict[str, Any]:
        streams = {name: asdict(s) for name, s in self.streams.items()}
        return {"window": self.window, **asdict(self.score), "streams": streams}


def sweep_row(
    route: Route, clf: Classifier, sup: Supervisor, n: int, kind: str, stickiness: float,
    seed: int, streams: tuple[str, ...],
) -> SweepRow:  # fmt: skip
    """The replay at window ``n`` on each of ``streams`` (seed 002 Table 4's row)."""
    per_stream = {}
    for stream in streams:
        s = replay(
            route, clf, sup, kind=kind, window=n, stickiness=stickiness, seed=seed,
            stream=stream,
        ).summary  # fmt: skip
        per_stream[stream] = StreamScore(
            filtered_accuracy=s.filtered_accuracy,
            mean_delay_frames=s.mean_delay_frames,
            mean_delay_s=None
            if s.mean_delay_frames is None
            else s.mean_delay_frames / route.rate_hz,
            wrong_gait_fraction=s.wrong_gait_fraction,
        )
    return SweepRow(n, per_stream[streams[0]], per_stream)
