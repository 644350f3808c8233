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

from terrainctl.core.locomotion import LocomotionChart, locomotion_summary, row_sum_step, run_chart
from terrainctl.core.simulation import detection_delays, switches
from terrainctl.errors import ConfigError, DatasetError

STAIR_MODES = ("stair_ascent", "stair_descent")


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
) -> dict[str, Any]:
    """Classify, filter and run the chart over every route recording of ``captures``;
    ``operator``: the scripted times (s) of the operator's event (None: simulated)."""
    from terrainctl.io.capture_reader import read_recording
    from terrainctl.stages.evaluate import predict_probs
    from terrainctl.stages.simulate import Classifier, apply_filter, classifier_from_probs

    probs = predict_probs(model, features)
    held_out = classifier_from_probs(probs)  # confusion of the non-route rows, for --filter hmm
    index = {c: i for i, c in enumerate(probs.classes)}
    missing = sorted(set(chart.modes) - set(index))
    if missing:
        msg = f"{model}: the chart needs class(es) {', '.join(missing)} the model does not know"
        raise ConfigError(msg)
    reports = []
    for row in _route_rows(captures):
        rid = row["recording_id"]
        mine = np.flatnonzero(probs.keys["recording_id"] == rid)
        if mine.size == 0:
            msg = f"{features[0]}: no samples of route recording {row['source']} ({rid})"
            raise DatasetError(msg)
        mine = mine[np.argsort(probs.keys["t_start_ns"][mine], kind="stable")]
        frame = np.array([int(str(s).rsplit("-", 1)[1][1:]) for s in probs.keys["sample_id"][mine]])
        truth_of = {}
        for name, first, end in parse_segments(
            json.loads(row["params"])["segments"], row["source"]
        ):
            truth_of.update(dict.fromkeys(range(first, end), name))
        keep = np.array([f in truth_of for f in frame])
        mine, frame = mine[keep], frame[keep]
        truth = np.array([index[truth_of[f]] for f in frame], dtype=np.intp)
        raw = np.argmax(probs.P[mine], axis=1).astype(np.intp)
        clf = Classifier(probs.classes, held_out.pools, held_out.confusion, probs.source)
        filtered = apply_filter(raw, clf, kind, window, stickiness)
        names = [probs.classes[c] for c in truth]
        resumes, source = resume_indices(frame, names, rate_hz, operator)
        states = run_chart(chart, [probs.classes[c] for c in filtered], resumes)
        depth = read_recording(captures, row, ("depth",)).frames.get("depth")
        steps = _steps(chart, states, frame, depth)
        resumed = sum(i in resumes and states[i - 1] == "stop" for i in range(1, len(states)))
        delays = [c.delay for c in detection_delays(truth, filtered) if c.delay is not None]
        reports.append(
            {
                "recording": row["source"],
                "frames": len(truth),
                "raw_accuracy": float(np.mean(raw == truth)),
                "filtered_accuracy": float(np.mean(filtered == truth)),
                "mean_delay_frames": float(np.mean(delays)) if delays else None,
                "filtered_switches": switches(filtered),
                **locomotion_summary(chart, names, states, rate_hz),
                "operator": source,
                "operator_resumes": int(resumed),
                **steps,
            }
        )
    return {"filter": kind, "window": window, "rate_hz": rate_hz, "routes": reports}


def _steps(
    chart: LocomotionChart, states: list[str], frame: np.ndarray[Any, Any], depth: Any
) -> dict[str, int]:
    """Frames executed in a stair mode, and those whose depth image shows a step edge."""
    in_stairs = [i for i, s in enumerate(states) if s in STAIR_MODES]
    if depth is None:
        return {"stair_mode_frames": len(in_stairs), "step_edges_seen": 0}
    seen = sum(
        row_sum_step(depth.data[int(frame[i])], chart)
        for i in in_stairs
        if int(frame[i]) < len(depth.data)
    )
    return {"stair_mode_frames": len(in_stairs), "step_edges_seen": int(seen)}
