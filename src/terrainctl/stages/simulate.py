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
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from terrainctl.core.distance import (
    DifferenceSummary,
    SegmentDistance,
    difference_summary,
    distance_table,
)
from terrainctl.core.replay import (
    Classifier,
    Replay,
    ReplaySummary,
    Route,
    SweepRow,
    replay,
    resolve_stream,
    sweep_row,
)
from terrainctl.core.simulation import confusion_pools
from terrainctl.core.supervisor import Supervisor
from terrainctl.errors import ConfigError, DatasetError, TerrainctlError
from terrainctl.io.controller_store import read_controller
from terrainctl.io.documents import read_document
from terrainctl.io.tables import write_table_atomic
from terrainctl.stages._inputs import classifier_from_probs

if TYPE_CHECKING:
    from terrainctl.execution import Executor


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


def classifier_from_report(path: Path) -> Classifier:
    """Pools from an ``evaluate --json`` report's confusion matrix."""
    label = f"report {path}"
    try:
        doc = read_document(path, "report", "JSON report", label=label)
    except TerrainctlError as error:
        error.param = "report" if str(error).startswith(label) else None
        raise
    confusion = np.asarray(doc["confusion"], dtype=np.int64)
    k = len(doc["classes"])
    if confusion.shape != (k, k):
        msg = f"{label}: confusion is {confusion.shape}, not {k} x {k} for its classes"
        raise DatasetError(msg, param="report")
    return Classifier(list(doc["classes"]), confusion_pools(confusion), confusion, doc["source"])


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
            f"trials {captures}: no trials at v_lift {lift:g} with distance_cm and "
            "duration_s params (a gait-grid dataset's captures)"
        )
        raise DatasetError(msg, param="trials")
    return {k: float(np.mean(v)) for k, v in cells.items()}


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
) -> list[SweepRow]:
    """Filtered accuracy and mean delay per window size (seed 002 Table 4) on each of
    ``streams``; the windows replayed by ``executor`` (default: this process), rows in
    ``windows`` order."""
    from terrainctl.execution import Inline, ordered

    calls = [(route, clf, sup, n, kind, stickiness, seed, streams) for n in windows]
    return list(ordered(executor or Inline(), sweep_row, calls))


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


@dataclass
class SimulationResult:
    """What ``simulate`` did: its inputs, the replay's summary, and (when asked for) the
    window sweep, the distance table with its seed 000 Tables 5-6 summary, the timeline."""

    route: str
    controller: str
    classifier: str
    stream: str
    in_sample: bool
    filter: str
    window: int
    seed: int
    summary: ReplaySummary
    sweep: list[SweepRow] | None = None
    distance: list[SegmentDistance] | None = None
    distance_summary: DifferenceSummary | None = None
    timeline: str | None = None

    def to_json(self) -> dict[str, Any]:
        """The ``simulate --json`` document (keys of what was not asked for left out)."""
        doc: dict[str, Any] = {
            "route": self.route, "controller": self.controller, "classifier": self.classifier,
            "stream": self.stream, "in_sample": self.in_sample, "filter": self.filter,
            "window": self.window, "seed": self.seed, "summary": self.summary.to_json(),
        }  # fmt: skip
        if self.sweep is not None:
            doc["sweep"] = [row.to_json() for row in self.sweep]
        if self.distance is not None and self.distance_summary is not None:
            doc["distance"] = [asdict(row) for row in self.distance]
            doc["distance_summary"] = self.distance_summary.to_json()
        if self.timeline is not None:
            doc["timeline"] = self.timeline
        return doc


def _check_one_classifier(
    model: Path | None, features: list[Path] | None, probs: Path | None, confusion: Path | None
) -> None:
    sources = sum(x is not None for x in (model, probs, confusion))
    if sources != 1 or (model is not None and not features):
        msg = (
            "give exactly one classifier: a model with its feature tables, a probability "
            "table or a report's confusion"
        )
        raise ConfigError(msg)


def load_classifier(
    model: Path | None,
    features: list[Path] | None,
    probs: Path | None,
    confusion: Path | None,
    *,
    allow_in_sample: bool,
) -> Classifier:
    """The one classifier given: a model on its feature tables, a probability table, or a
    report's confusion matrix."""
    _check_one_classifier(model, features, probs, confusion)
    if confusion is not None:
        return classifier_from_report(confusion)
    from terrainctl.io.probs import read_probs
    from terrainctl.stages._inputs import predict_probs

    table = predict_probs(model, features or []) if model is not None else read_probs(probs)  # type: ignore[arg-type]
    return classifier_from_probs(table, allow_in_sample=allow_in_sample)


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
    plot: Path | None = None,
    stream: str = "auto",
    allow_in_sample: bool = False,
    executor: Executor | None = None,
) -> SimulationResult:
    """Replay the route; with ``windows`` the sweep (and its ``plot``), with ``trials`` the
    distance table, with ``timeline`` the per-decision Parquet."""
    _check_one_classifier(model, features, probs, confusion)
    sup, doc = read_controller(controller)
    route = load_route(route_path, rate_hz)
    clf = load_classifier(model, features, probs, confusion, allow_in_sample=allow_in_sample)
    stream = resolve_stream(stream, route, clf)
    r = replay(
        route, clf, sup, kind=kind, window=window, stickiness=stickiness, seed=seed, stream=stream
    )
    result = SimulationResult(
        str(route_path), str(controller), clf.source, stream, clf.in_sample, kind, window, seed,
        r.summary,
    )  # fmt: skip
    if windows:
        both = (stream, "drawn") if stream == "recorded" else (stream,)
        result.sweep = sweep(
            route, clf, sup, windows, kind=kind, stickiness=stickiness, seed=seed, streams=both,
            executor=executor,
        )  # fmt: skip
    if trials is not None:
        result.distance = distance_table(r.states, route, sup, gait_speeds(trials, doc["lift"]))
        result.distance_summary = difference_summary(result.distance)
    if timeline is not None:
        write_timeline(r, route, clf, sup, timeline)
        result.timeline = str(timeline)
    if plot is not None and result.sweep:
        from terrainctl.io.plots import sweep_png

        rows = [row.to_json() for row in result.sweep]
        sweep_png(rows, plot, f"{kind} filter over {route_path.name}")
    return result
