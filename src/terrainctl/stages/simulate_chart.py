"""``simulate`` with a locomotion chart: the hybrid robot's route recording replayed.

The route is a real recording (``split = route``) whose manifest params list its segments
as ``class:first-last`` frame ranges (the hybrid5 preset writes them). Its depth frames are
classified by the model, filtered, and drive the chart; in the stair modes each frame's
depth image is checked for a step edge (row-sum differences).

The operator's event (leaving manual / ``stop``) comes from a route file's ``[[operator]]``
entries (``at_s`` after the recording's frame 0); without a script the simulated operator
returns control in the first frame the robot is off Nontraversable ground (it drove the
robot away, §4.1).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from terrainctl.core.chart_replay import ChartReplay, Decisions, replay_decisions
from terrainctl.core.locomotion import LocomotionChart
from terrainctl.core.replay import Classifier
from terrainctl.errors import ConfigError, DatasetError


def parse_segments(text: str, where: str) -> list[tuple[str, int, int]]:
    """``"stair_down:0-10,level_ground:10-20"`` → [(class, first, end), ...] (end exclusive)."""
    segments = []
    for part in text.split(","):
        name, _, span = part.partition(":")
        first, _, end = span.partition("-")
        try:
            segments.append((name.strip(), int(first), int(end)))
        except ValueError:
            msg = f"{where}: segments entry {part!r} is not class:first-end"
            raise DatasetError(msg) from None
    return segments


def _route_rows(captures: Path) -> list[dict[str, Any]]:
    from terrainctl.io.capture_reader import read_recordings

    rows = [
        r
        for r in read_recordings(captures)
        if r["error"] is None and "segments" in json.loads(r["params"] or "{}")
    ]
    if not rows:
        msg = (
            f"{captures}: no route recording (one whose manifest params list 'segments'); "
            "record one, e.g. `terrainctl synth-dataset --preset hybrid5`"
        )
        raise DatasetError(msg)
    return rows


def operator_script(path: Path) -> list[float]:
    """The ``at_s`` of a route file's ``[[operator]]`` events, sorted (schema ``route``)."""
    from terrainctl.io.documents import read_document

    doc = read_document(path, "route", "route TOML file", toml=True)
    if "segment" in doc:
        msg = (
            f"{path}: a locomotion chart replays the recorded route (its segments come from "
            "the recording); give only [[operator]] events"
        )
        raise ConfigError(msg)
    return sorted(float(e["at_s"]) for e in doc.get("operator", []))


def _decisions(probs: Any, row: dict[str, Any], index: dict[str, int], where: Path) -> Decisions:
    """The labelled frames of one route recording in time order (its segments give the
    truth; frames outside every segment are left out)."""
    rid = row["recording_id"]
    mine = np.flatnonzero(probs.keys["recording_id"] == rid)
    if mine.size == 0:
        msg = f"{where}: no samples of route recording {row['source']} ({rid})"
        raise DatasetError(msg)
    mine = mine[np.argsort(probs.keys["t_start_ns"][mine], kind="stable")]
    frame = np.array([int(str(s).rsplit("-", 1)[1][1:]) for s in probs.keys["sample_id"][mine]])
    truth_of = {}
    for name, first, end in parse_segments(json.loads(row["params"])["segments"], row["source"]):
        truth_of.update(dict.fromkeys(range(first, end), name))
    keep = np.array([f in truth_of for f in frame])
    mine, frame = mine[keep], frame[keep]
    truth = np.array([index[truth_of[f]] for f in frame], dtype=np.intp)
    raw = np.argmax(probs.P[mine], axis=1).astype(np.intp)
    return Decisions(frame, truth, raw)


def replay_route_recording(
    chart: LocomotionChart,
    model: Path,
    features: list[Path],
    captures: Path,
    *,
    kind: str = "vote",
    window: int = 13,
    rate_hz: float = 30.0,
    stickiness: float = 0.99,
    operator: list[float] | None = None,
) -> ChartReplay:
    """Classify, filter and run the chart over every route recording of ``captures``;
    ``operator``: the scripted times (s) of the operator's event (None: simulated)."""
    from terrainctl.io.capture_reader import read_recording
    from terrainctl.stages._inputs import classifier_from_probs, predict_probs

    probs = predict_probs(model, features)
    held_out = classifier_from_probs(probs)  # confusion of the non-route rows, for the HMM
    index = {c: i for i, c in enumerate(probs.classes)}
    missing = sorted(set(chart.modes) - set(index))
    if missing:
        msg = f"{model}: the chart needs class(es) {', '.join(missing)} the model does not know"
        raise ConfigError(msg)
    clf = Classifier(probs.classes, held_out.pools, held_out.confusion, probs.source)
    reports = []
    for row in _route_rows(captures):
        decisions = _decisions(probs, row, index, features[0])
        frames = read_recording(captures, row, ("depth",)).frames.get("depth")
        depth = None if frames is None else frames.data
        report = replay_decisions(
            chart, decisions, clf, depth, row["source"], kind=kind, window=window,
            rate_hz=rate_hz, stickiness=stickiness, operator=operator,
        )  # fmt: skip
        reports.append(report)
    return ChartReplay(kind, window, rate_hz, reports)
