"""``terrainctl simulate``: a route replayed through a classifier, a filter and the supervisor.

The classifier stream comes from real held-out predictions per terrain (the test split of
a probability table, or of a model on feature tables): ``recorded`` (the default when the
rows carry their recording and time) replays consecutive predictions of one test run in
their time order, so errors keep their clustering; ``drawn`` draws each decision
independently (with replacement), as from a report's confusion matrix. A table without a
test split is refused unless ``in_sample`` is allowed, and the result then says so. Each decision
is filtered, turned into the supervisor's event, and the supervisor's state gives the gait
speed. With gait-grid captures (``--trials``) the speed each v_down achieved on each
terrain turns the timeline into distance walked, against the best and worst fixed gait.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from terrainctl.core.supervisor import Supervisor
from terrainctl.errors import ConfigError, DatasetError
from terrainctl.io.controller_store import read_controller
from terrainctl.io.documents import read_document
from terrainctl.io.tables import write_table_atomic

if TYPE_CHECKING:
    from terrainctl.execution import Executor

from terrainctl.core.simulation import (
    confusion_pools,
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

FILTERS = ("vote", "consecutive", "hmm", "none")
STREAMS = ("auto", "recorded", "drawn")


@dataclass
class Route:
    """Terrain segments and the decision rate (Hz)."""

    terrains: list[str]
    samples: list[int]
    rate_hz: float


def load_route(path: Path, rate_hz: float) -> Route:
    """A ``ROUTE.toml`` (schema ``route``); ``rate_hz`` unless the file names its own."""
    doc = read_document(path, "route", "route TOML file", toml=True)
    if "segment" not in doc or "operator" in doc:
        msg = (
            f"{path}: a gait-speed controller walks the route's [[segment]]s and has no "
            "operator; [[operator]] events script a locomotion chart's replay"
        )
        raise ConfigError(msg)
    rate = float(doc.get("rate_hz", rate_hz))
    samples = [
        int(s["samples"]) if "samples" in s else max(1, round(s["duration_s"] * rate))
        for s in doc["segment"]
    ]
    return Route([s["terrain"] for s in doc["segment"]], samples, rate)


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


def _runs(probs: Any, truth: np.ndarray[Any, Any], predicted: np.ndarray[Any, Any]) -> Any:
    """Per true class, each recording's predictions ordered by ``t_start_ns``."""
    recording, start = probs.keys.get("recording_id"), probs.keys.get("t_start_ns")
    if recording is None or start is None:
        return {}
    runs: dict[int, list[np.ndarray[Any, Any]]] = {}
    for rid in sorted({str(r) for r in recording}):
        rows = np.flatnonzero(recording == rid)
        rows = rows[np.lexsort((probs.keys["sample_id"][rows].astype(str), start[rows]))]
        for c in np.unique(truth[rows]):  # a run has one label; split it if not
            mine = rows[truth[rows] == c]
            runs.setdefault(int(c), []).append(predicted[mine])
    return runs


def classifier_from_probs(probs: Any, *, allow_in_sample: bool = False) -> Classifier:
    """Pools and runs from a probability table's labelled test rows; a table without a
    test split is refused (its predictions include training rows) unless allowed."""
    from terrainctl.stages.evaluate import select_split

    probs, split = select_split(probs, "auto")
    if split != "test" and not allow_in_sample:
        msg = (
            f"{probs.path or probs.source}: no test split, so the stream would replay "
            "in-sample predictions (training rows included) and look better than it is; "
            "give held-out predictions, or --in-sample to accept that"
        )
        raise DatasetError(msg)
    labels = probs.labels()
    if labels is None:
        msg = f"{probs.path}: the classifier stream is drawn per true terrain: rows need labels"
        raise DatasetError(msg)
    index = {c: i for i, c in enumerate(probs.classes)}
    unknown = sorted(set(labels.tolist()) - set(index))
    if unknown:
        msg = f"{probs.path}: label(s) {', '.join(unknown)} are not classes of the classifier"
        raise DatasetError(msg)
    truth = np.array([index[label] for label in labels], dtype=np.intp)
    predicted = np.argmax(probs.P, axis=1).astype(np.intp)
    k = len(probs.classes)
    confusion = np.zeros((k, k), dtype=np.int64)
    np.add.at(confusion, (truth, predicted), 1)
    pools = {c: predicted[truth == c] for c in range(k) if (truth == c).any()}
    runs = _runs(probs, truth, predicted)
    return Classifier(
        list(probs.classes), pools, confusion, probs.source, runs, in_sample=split != "test"
    )


def classifier_from_report(path: Path) -> Classifier:
    """Pools from an ``evaluate --json`` report's confusion matrix."""
    doc = read_document(path, "report", "JSON report", label=f"--confusion {path}")
    confusion = np.asarray(doc["confusion"], dtype=np.int64)
    k = len(doc["classes"])
    if confusion.shape != (k, k):
        msg = f"--confusion {path}: confusion is {confusion.shape}, not {k} x {k} for its classes"
        raise DatasetError(msg)
    return Classifier(list(doc["classes"]), confusion_pools(confusion), confusion, doc["source"])


@dataclass
class Replay:
    """The timeline arrays (one entry per decision) and the summary of the replay."""

    truth: np.ndarray[Any, Any]
    raw: np.ndarray[Any, Any]
    filtered: np.ndarray[Any, Any]
    states: list[str]
    summary: dict[str, Any] = field(default_factory=dict)


def _check_names(route: Route, clf: Classifier, sup: Supervisor) -> None:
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
    msg = f"--filter {kind!r}: unknown (use {', '.join(FILTERS)})"
    raise ConfigError(msg)


def resolve_stream(stream: str, route: Route, clf: Classifier) -> str:
    """``auto`` → ``recorded`` when every route terrain has held-out runs, else ``drawn``."""
    if stream not in STREAMS:
        msg = f"--stream {stream!r}: unknown (use {', '.join(STREAMS)})"
        raise ConfigError(msg)
    index = {c: i for i, c in enumerate(clf.classes)}
    covered = all(index.get(t) in clf.runs for t in route.terrains)
    if stream == "recorded" and not covered:
        msg = (
            "--stream recorded: the classifier's held-out rows carry no recording_id / "
            "t_start_ns for every route terrain (a report's confusion never does); use "
            "--stream drawn"
        )
        raise ConfigError(msg)
    if stream == "auto":
        return "recorded" if covered else "drawn"
    return stream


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
    _check_names(route, clf, sup)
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
    result = Replay(truth, raw, filtered, states)
    result.summary = {"stream": stream, **summarise(result, route, clf, sup)}
    return result


def summarise(r: Replay, route: Route, clf: Classifier, sup: Supervisor) -> dict[str, Any]:
    """Accuracy raw / filtered, delays per change, switches, time in a wrong gait."""
    right = [sup.target[sup.terrain_event[clf.classes[c]]] for c in r.truth]
    wrong = np.array([s != g for s, g in zip(r.states, right, strict=True)])
    changes = detection_delays(r.truth, r.filtered)
    delays = [c.delay for c in changes if c.delay is not None]
    return {
        "samples": len(r.truth),
        "rate_hz": route.rate_hz,
        "duration_s": len(r.truth) / route.rate_hz,
        "raw_accuracy": float(np.mean(r.raw == r.truth)),
        "filtered_accuracy": float(np.mean(r.filtered == r.truth)),
        "changes": [
            {
                "at_s": c.at / route.rate_hz,
                "terrain": clf.classes[c.true],
                "delay_frames": c.delay,
                "delay_s": None if c.delay is None else c.delay / route.rate_hz,
            }
            for c in changes
        ],
        "mean_delay_frames": float(np.mean(delays)) if delays else None,
        "missed_changes": sum(c.delay is None for c in changes),
        "raw_switches": switches(r.raw),
        "filtered_switches": switches(r.filtered),
        "gait_switches": switches(np.array(r.states, dtype=object)),
        "wrong_gait_s": float(wrong.sum() / route.rate_hz),
        "wrong_gait_fraction": float(wrong.mean()),
    }


def sweep(
    route: Route,
    clf: Classifier,
    sup: Supervisor,
    windows: list[int],
    *,
    kind: str,
    stickiness: float,
    seed: int,
    streams: tuple[str, ...] = ("drawn",),
    executor: Executor | None = None,
) -> list[dict[str, Any]]:
    """Filtered accuracy and mean delay per window size (seed 002 Table 4), for the first
    of ``streams`` at the top level of each row and for every one under ``streams``; the
    windows replayed by ``executor`` (default: this process), rows in ``windows`` order."""
    from terrainctl.execution import Inline, ordered

    calls = [(route, clf, sup, n, kind, stickiness, seed, streams) for n in windows]
    return list(ordered(executor or Inline(), _sweep_row, calls))


def _sweep_row(
    route: Route, clf: Classifier, sup: Supervisor, n: int, kind: str, stickiness: float,
    seed: int, streams: tuple[str, ...],
) -> dict[str, Any]:  # fmt: skip
    per_stream = {}
    for stream in streams:
        s = replay(
            route, clf, sup, kind=kind, window=n, stickiness=stickiness, seed=seed,
            stream=stream,
        ).summary  # fmt: skip
        per_stream[stream] = {
            "filtered_accuracy": s["filtered_accuracy"],
            "mean_delay_frames": s["mean_delay_frames"],
            "mean_delay_s": None
            if s["mean_delay_frames"] is None
            else s["mean_delay_frames"] / route.rate_hz,
            "wrong_gait_fraction": s["wrong_gait_fraction"],
        }
    return {"window": n, **per_stream[streams[0]], "streams": per_stream}


def gait_speeds(captures: Path, lift: float) -> dict[tuple[str, float], float]:
    """(terrain, v_down) → mean speed (cm/s) of the gait-grid trials at ``lift``."""
    from terrainctl.io.capture_reader import read_recordings

    cells: dict[tuple[str, float], list[float]] = {}
    for row in read_recordings(captures):
        p = json.loads(row["params"] or "{}")
        needed = ("v_lift", "v_down", "distance_cm", "duration_s")
        if row["error"] is not None or not all(k in p for k in needed):
            continue
        if np.isclose(float(p["v_lift"]), lift):
            key = (str(row["label"]), round(float(p["v_down"]), 6))
            cells.setdefault(key, []).append(float(p["distance_cm"]) / float(p["duration_s"]))
    if not cells:
        msg = (
            f"--trials {captures}: no trials at v_lift {lift:g} with distance_cm and "
            "duration_s params (a gait-grid dataset's captures)"
        )
        raise DatasetError(msg)
    return {k: float(np.mean(v)) for k, v in cells.items()}


def distance_table(
    r: Replay,
    route: Route,
    clf: Classifier,
    sup: Supervisor,
    speeds: dict[tuple[str, float], float],
) -> list[dict[str, Any]]:
    """Per route segment: distance walked with the supervisor, and with the best / worst
    fixed v_down of that terrain (seed 000 Tables 5–6), in cm and cm/s."""
    rows, start = [], 0
    for terrain, n in zip(route.terrains, route.samples, strict=True):
        options = {v: s for (t, v), s in speeds.items() if t == terrain}
        if not options:
            msg = f"--trials: no gait-grid trial of {terrain!r}; the distance table needs one"
            raise DatasetError(msg)
        walked = 0.0
        for state in r.states[start : start + n]:
            setting = sup.speed[state]
            if isinstance(setting, str):
                msg = (
                    "--trials: the distance table needs a v_down (speed) controller, not a gait one"
                )
                raise ConfigError(msg)
            v = round(setting, 6)
            if v not in options:
                msg = f"--trials: no trial of {terrain!r} at v_down {v:g} (the supervisor uses it)"
                raise DatasetError(msg)
            walked += options[v] / route.rate_hz
        seconds = n / route.rate_hz
        best_v = max(options, key=lambda v: options[v])
        worst_v = min(options, key=lambda v: options[v])
        rows.append(
            {
                "terrain": terrain,
                "duration_s": seconds,
                "controller_cm": walked,
                "best_cm": options[best_v] * seconds,
                "best_v_down": best_v,
                "worst_cm": options[worst_v] * seconds,
                "worst_v_down": worst_v,
                "controller_cm_s": walked / seconds,
                "best_cm_s": options[best_v],
                "worst_cm_s": options[worst_v],
            }
        )
        start += n
    return rows


def _stats(values: list[float]) -> dict[str, float]:
    """min, max, mean and σ (sample standard deviation, N − 1; 0 for one value)."""
    v = np.asarray(values, dtype=np.float64)
    std = float(v.std(ddof=1)) if len(v) > 1 else 0.0
    return {"min": float(v.min()), "max": float(v.max()), "mean": float(v.mean()), "std": std}


def difference_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Seed 000 Tables 5 (distance, cm) and 6 (speed, cm/s): min, max, μ and σ over the
    route's segments of best − worst and best − controller."""
    out: dict[str, Any] = {"segments": len(rows)}
    for what, unit in (("distance", "cm"), ("speed", "cm_s")):
        best = np.array([r[f"best_{unit}"] for r in rows])
        worst = np.array([r[f"worst_{unit}"] for r in rows])
        controller = np.array([r[f"controller_{unit}"] for r in rows])
        out[f"{what}_{unit}"] = {
            "best_minus_worst": _stats((best - worst).tolist()),
            "best_minus_controller": _stats((best - controller).tolist()),
        }
    return out


def _speed_or_none(setting: float | str) -> float | None:
    return None if isinstance(setting, str) else float(setting)


def write_timeline(r: Replay, route: Route, clf: Classifier, sup: Supervisor, path: Path) -> None:
    """t (ns from the start), segment, true / raw / filtered class, state, v_down (null
    for a gait controller) and the state's setting as text."""
    names = np.asarray(clf.classes, dtype=object)
    segment = np.repeat(np.arange(len(route.samples)), route.samples)
    t_ns = np.round(np.arange(len(r.truth)) * 1e9 / route.rate_hz).astype(np.int64)
    table = pa.table(
        {
            "t_ns": pa.array(t_ns, pa.int64()),
            "segment": pa.array(segment, pa.int32()),
            "true": pa.array(names[r.truth].tolist(), pa.string()),
            "raw": pa.array(names[r.raw].tolist(), pa.string()),
            "filtered": pa.array(names[r.filtered].tolist(), pa.string()),
            "state": pa.array(r.states, pa.string()),
            "v_down": pa.array([_speed_or_none(sup.speed[s]) for s in r.states], pa.float64()),
            "setting": pa.array([str(sup.speed[s]) for s in r.states], pa.string()),
        }
    )
    write_table_atomic(table, path)


def simulate(
    controller: Path,
    route_path: Path,
    *,
    model: Path | None = None,
    features: list[Path] | None = None,
    probs: Path | None = None,
    confusion: Path | None = None,
    kind: str = "vote",
    window: int = 13,
    rate_hz: float = 30.0,
    stickiness: float = 0.99,
    seed: int = 0,
    windows: list[int] | None = None,
    trials: Path | None = None,
    timeline: Path | None = None,
    stream: str = "auto",
    allow_in_sample: bool = False,
    executor: Executor | None = None,
) -> dict[str, Any]:
    """Replay the route; the result document (summary, sweep, distance table)."""
    sources = sum(x is not None for x in (model, probs, confusion))
    if sources != 1 or (model is not None and not features):
        msg = "give exactly one classifier: --model M --features F, --probs P or --confusion R"
        raise ConfigError(msg)
    sup, doc = read_controller(controller)
    route = load_route(route_path, rate_hz)
    if confusion is not None:
        clf = classifier_from_report(confusion)
    else:
        from terrainctl.io.probs import read_probs
        from terrainctl.stages.evaluate import predict_probs

        table = predict_probs(model, features or []) if model is not None else read_probs(probs)  # type: ignore[arg-type]
        clf = classifier_from_probs(table, allow_in_sample=allow_in_sample)
    stream = resolve_stream(stream, route, clf)
    r = replay(
        route, clf, sup, kind=kind, window=window, stickiness=stickiness, seed=seed, stream=stream
    )
    result: dict[str, Any] = {
        "route": str(route_path),
        "controller": str(controller),
        "classifier": clf.source,
        "stream": stream,
        "in_sample": clf.in_sample,
        "filter": kind,
        "window": window,
        "seed": seed,
        "summary": r.summary,
    }
    if windows:
        both = (stream, "drawn") if stream == "recorded" else (stream,)
        result["sweep"] = sweep(
            route, clf, sup, windows, kind=kind, stickiness=stickiness, seed=seed, streams=both,
            executor=executor,
        )  # fmt: skip
    if trials is not None:
        result["distance"] = distance_table(r, route, clf, sup, gait_speeds(trials, doc["lift"]))
        result["distance_summary"] = difference_summary(result["distance"])
    if timeline is not None:
        write_timeline(r, route, clf, sup, timeline)
        result["timeline"] = str(timeline)
    return result
