"""``terrainctl synth-controller``: acceleration-grid trials → a verified gait supervisor.

Trials come from an ``accel-trial`` feature table (its captures supply each trial's
``v_lift`` / ``v_down`` from the manifest's params), or from a captures folder / raw
gait-grid dataset (the extractor runs first, cached). Eq. 9 picks each terrain's speed,
:func:`terrainctl.core.supervisor.build_supervisor` the automaton,
:mod:`terrainctl.core.supervisor_des` checks and synthesises it with libFAUDES.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from terrainctl import __version__
from terrainctl.core.supervisor import SpeedTable, Supervisor, build_supervisor, speed_tables
from terrainctl.core.supervisor_des import Synthesis, synthesise
from terrainctl.errors import ConfigError, DatasetError
from terrainctl.io.cache import cache_dir, features_cache
from terrainctl.io.controller_store import DOT_LIMIT, write_controller_json, write_generator
from terrainctl.io.feature_tables import FeatureTable, read_feature_table

NORMALISATION = "min-max of std(a_axis) over every trial of the same v_lift, then mean per cell"


@dataclass
class Trials:
    """One row per trial: terrain, v_lift, v_down, std of the chosen axis (m/s²)."""

    terrain: np.ndarray[Any, Any]
    v_lift: np.ndarray[Any, Any]
    v_down: np.ndarray[Any, Any]
    std: np.ndarray[Any, Any]
    skipped: list[dict[str, str]] = field(default_factory=list)  # failed at ingest


@dataclass
class ControllerSummary:
    directory: Path
    tables: dict[float, SpeedTable]
    supervisor: Supervisor
    synthesis: Synthesis
    files: list[str]
    notes: list[str]


def load_trials(
    source: Path, *, axis: str, captures: Path | None, cache: Path, keep_going: bool = False
) -> Trials:
    """Trials from an accel-trial table (+ captures) or from captures / a raw dataset."""
    from terrainctl.io.capture_reader import find_captures, recording_params

    if source.is_file():
        table = read_feature_table(source)
        captures = find_captures(source, captures, "the trials' v_lift / v_down")
    else:
        from terrainctl.stages._inputs import captures_of
        from terrainctl.stages.features import extract_features

        captures = captures_of(source, cache, keep_going=keep_going)
        summary = extract_features(
            captures, features_cache(cache), extractors=["accel-trial"], reuse=True
        )
        table = read_feature_table(summary[0].path)
    if table.sources[0].extractor != "accel-trial":
        msg = f"{source}: a {table.sources[0].extractor} table; synth-controller reads accel-trial"
        raise DatasetError(msg)
    trials = _trials(table, recording_params(captures), axis, source)
    trials.skipped = table.sources[0].skipped
    return trials


def _trials(
    table: FeatureTable, params: dict[str, dict[str, Any]], axis: str, where: Path
) -> Trials:
    column = f"a{axis}_std"
    if column not in table.names:
        msg = f"{where}: no column {column} (--axis {axis}); axes: x, y, z"
        raise ConfigError(msg)
    lifts, downs = [], []
    for rid in table.keys["recording_id"]:
        p = params.get(rid, {})
        if "v_lift" not in p or "v_down" not in p:
            msg = (
                f"{where}: recording {rid} has no v_lift / v_down in its manifest params; "
                "add them to the manifest (params = { v_lift = 0.8, v_down = 0.6 })"
            )
            raise DatasetError(msg)
        lifts.append(float(p["v_lift"]))
        downs.append(float(p["v_down"]))
    std = table.X[:, table.names.index(column)]
    return Trials(table.labels(), np.array(lifts), np.array(downs), std)


def synth_controller(
    source: Path,
    out: Path,
    *,
    lift: float = 0.8,
    axis: str = "z",
    events: str = "per-class",
    initial: str | None = None,
    captures: Path | None = None,
    step_event: bool = False,
    plots: bool = True,
    keep_going: bool = False,
) -> ControllerSummary:
    """Build, check and write the controller directory."""
    from terrainctl.core.terrains import ABBREV

    if axis not in ("x", "y", "z"):
        msg = f"--axis {axis!r}: use x, y or z"
        raise ConfigError(msg)
    trials = load_trials(
        source, axis=axis, captures=captures, cache=cache_dir(out), keep_going=keep_going
    )
    tables = speed_tables(trials.terrain, trials.v_lift, trials.v_down, trials.std)
    chosen = next((t for v, t in tables.items() if np.isclose(v, lift)), None)
    if chosen is None:
        have = ", ".join(f"{v:g}" for v in tables)
        msg = f"--lift {lift:g}: no trials at that lift speed (present: {have})"
        raise ConfigError(msg)
    optimum = chosen.optimum()
    sup = build_supervisor(optimum, events=events, abbrev=ABBREV, initial=initial)
    synthesis = synthesise(sup, step_event=step_event)
    files, notes = _write(out, tables, chosen, sup, synthesis, plots)
    notes += [
        f"skipped {s['source']}, which failed to ingest: {s['error']}" for s in trials.skipped
    ]
    listed = sorted([*files, "controller.json"])
    doc = {
        "terrainctl_version": __version__,
        "lift": float(chosen.lift),
        "axis": axis,
        "events": events,
        "performance": "vibration",
        "normalisation": NORMALISATION,
        "speed_tables": {
            f"{v:g}": {
                "speeds": t.speeds,
                "performance": {n: t.performance[i].tolist() for i, n in enumerate(t.terrains)},
                "optimum": t.optimum(),
            }
            for v, t in tables.items()
        },
        "optimum": optimum,
        "supervisor": _supervisor_doc(sup),
        "checks": synthesis.checks | {"step_event_modelled": step_event},
        "explanation": synthesis.explanation,
        "files": listed,
    }
    write_controller_json(doc, out / "controller.json")
    return ControllerSummary(out, tables, sup, synthesis, listed, notes)


def _write(
    out: Path,
    tables: dict[float, SpeedTable],
    chosen: SpeedTable | None,
    sup: Supervisor,
    synthesis: Synthesis,
    plots: bool,
) -> tuple[list[str], list[str]]:
    files, notes = [], []
    for name, gen in (
        ("supervisor.gen", synthesis.supervisor),
        ("plant.gen", synthesis.plant),
        ("spec.gen", synthesis.spec),
        ("supcon.gen", synthesis.supremal),
    ):
        write_generator(gen, out / name)
        files.append(name)
    transitions = sup.transitions()
    if len(transitions) <= DOT_LIMIT:
        write_generator(synthesis.supervisor, out / "supervisor.dot", dot=True)
        files.append("supervisor.dot")
    else:
        notes.append(
            f"supervisor.dot not written: {len(transitions)} transitions > {DOT_LIMIT} "
            "(unreadable as a drawing); use supervisor.gen or controller.json"
        )
    if plots:
        from terrainctl.io.plots import automaton_png, performance_png

        for v, t in tables.items():
            name = f"performance-lift{v:g}.png"
            performance_png(
                t.terrains,
                t.speeds,
                t.performance,
                t.optimum(),
                out / name,
                f"Eq. 9 at v_lift {v:g}",
            )
            files.append(name)
        if len(transitions) <= DOT_LIMIT:
            automaton_png(
                sup.states,
                transitions,
                sup.initial,
                out / "supervisor.png",
                f"supervisor at v_lift {chosen.lift:g}" if chosen else "supervisor (least J/cm)",
            )
            files.append("supervisor.png")
    return files, notes


def synth_energy_controller(
    energy: Path, out: Path, *, events: str = "per-class", initial: str | None = None
) -> ControllerSummary:
    """The supervisor that walks each terrain in its cheapest gait (least J/cm, seed 001
    Table V): states are gaits, events terrains; checked and synthesised like the speed one."""
    from terrainctl.stages.energy import read_energy_choice

    choice = read_energy_choice(energy)
    sup = build_supervisor(choice, events=events, initial=initial)
    synthesis = synthesise(sup)
    files, notes = _write(out, {}, None, sup, synthesis, plots=True)
    listed = sorted([*files, "controller.json"])
    doc = {
        "terrainctl_version": __version__,
        "lift": None,
        "axis": None,
        "events": events,
        "performance": "energy",
        "normalisation": "none: the gait of least J/cm per terrain",
        "speed_tables": {},
        "optimum": choice,
        "supervisor": _supervisor_doc(sup),
        "checks": synthesis.checks | {"step_event_modelled": False},
        "explanation": synthesis.explanation,
        "files": listed,
    }
    write_controller_json(doc, out / "controller.json")
    return ControllerSummary(out, {}, sup, synthesis, listed, notes)


def _supervisor_doc(sup: Supervisor) -> dict[str, Any]:
    return {
        "states": sup.speed,
        "events": {
            e: {
                "state": sup.target[e],
                "terrains": sorted(t for t, ev in sup.terrain_event.items() if ev == e),
            }
            for e in sup.events
        },
        "terrain_event": sup.terrain_event,
        "transitions": [list(t) for t in sup.transitions()],
        "initial": sup.initial,
        "marked": sup.marked,
    }


def synth_locomotion(out: Path, *, plots: bool = True) -> tuple[dict[str, Any], list[str]]:
    """The hybrid robot's state chart (seed 002 Fig. 6) as ``locomotion.json`` + faudes files.

    Returns the document and notes. The chart starts on wheels (``wheeled``).
    """
    from terrainctl.core.locomotion import LocomotionChart, chart_events, chart_transitions
    from terrainctl.core.supervisor_des import chart_generator, properties
    from terrainctl.io.controller_store import write_locomotion_json

    chart = LocomotionChart()
    transitions = chart_transitions(chart)
    gen = chart_generator(chart.states(), chart_events(chart), transitions, "wheeled")
    files = ["chart.gen"]
    write_generator(gen, out / "chart.gen")
    notes: list[str] = []
    if len(transitions) <= DOT_LIMIT:
        write_generator(gen, out / "chart.dot", dot=True)
        files.append("chart.dot")
        if plots:
            from terrainctl.io.plots import automaton_png

            automaton_png(
                chart.states(),
                transitions,
                "wheeled",
                out / "chart.png",
                "locomotion-mode chart (events: terrain classes, operator_resume)",
            )
            files.append("chart.png")
    doc = {
        "terrainctl_version": __version__,
        "modes": chart.modes,
        "states": chart.states(),
        "transitions": [list(t) for t in transitions],
        "step_detection": {
            "rows": list(chart.rows),
            "columns": list(chart.columns),
            "threshold": chart.threshold,
        },
        "checks": properties(gen),
        "files": sorted([*files, "locomotion.json"]),
    }
    write_locomotion_json(doc, out / "locomotion.json")
    return doc, notes
