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
from terrainctl.io.cache import cache_dir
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
    """The controller directory written: Eq. 9's tables per v_lift (none for the energy
    supervisor), the supervisor and its synthesis, the files, notes, and ``controller.json``."""

    directory: Path
    tables: dict[float, SpeedTable]
    supervisor: Supervisor
    synthesis: Synthesis
    files: list[str]
    notes: list[str]
    document: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        """``synth-controller --json``: the ``controller.json`` document."""
        return self.document


def load_trials(
    source: Path,
    *,
    axis: str,
    captures: Path | None,
    cache: Path,
    keep_going: bool = False,
    force: bool = False,
) -> Trials:
    """Trials from an accel-trial table (+ captures) or from captures / a raw dataset."""
    from terrainctl.io.capture_reader import find_captures, recording_params

    if source.is_file():
        table = read_feature_table(source)
        captures = find_captures(source, captures, "the trials' v_lift / v_down")
    else:
        from terrainctl.stages._inputs import captures_of, features_of

        captures = captures_of(source, cache, keep_going=keep_going, force=force)
        table = features_of(captures, cache, ["accel-trial"], force=force)[0]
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
        msg = f"{where}: no column {column} (axis {axis}); axes: x, y, z"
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


def _speed_table_at(tables: dict[float, SpeedTable], lift: float) -> SpeedTable:
    chosen = next((t for v, t in tables.items() if np.isclose(v, lift)), None)
    if chosen is None:
        have = ", ".join(f"{v:g}" for v in tables)
        msg = f"lift {lift:g}: no trials at that lift speed (present: {have})"
        raise ConfigError(msg, param="lift")
    return chosen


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
    force: bool = False,
) -> ControllerSummary:
    """Build, check and write the controller directory (``force``: recompute the trials of a
    captures folder or raw dataset instead of reusing the cache under ``out``)."""
    from terrainctl.core.terrains import ABBREV

    if axis not in ("x", "y", "z"):
        msg = f"axis {axis!r}: use x, y or z"
        raise ConfigError(msg, param="axis")
    trials = load_trials(
        source, axis=axis, captures=captures, cache=cache_dir(out), keep_going=keep_going,
        force=force,
    )  # fmt: skip
    tables = speed_tables(trials.terrain, trials.v_lift, trials.v_down, trials.std)
    chosen = _speed_table_at(tables, lift)
    sup = build_supervisor(chosen.optimum(), events=events, abbrev=ABBREV, initial=initial)
    synthesis = synthesise(sup, step_event=step_event)
    files, notes = _write(out, tables, chosen, sup, synthesis, plots)
    notes += [
        f"skipped {s['source']}, which failed to ingest: {s['error']}" for s in trials.skipped
    ]
    summary = ControllerSummary(out, tables, sup, synthesis, _listed(files), notes, {})
    return _write_document(
        summary, lift=float(chosen.lift), axis=axis, events=events, performance="vibration",
        normalisation=NORMALISATION, optimum=chosen.optimum(), step_event=step_event,
    )  # fmt: skip


def _listed(files: list[str]) -> list[str]:
    """The directory's files, controller.json included, sorted."""
    return sorted([*files, "controller.json"])


def _write_document(
    summary: ControllerSummary,
    *,
    lift: float | None,
    axis: str | None,
    events: str,
    performance: str,
    normalisation: str,
    optimum: dict[str, Any],
    step_event: bool,
) -> ControllerSummary:
    """``controller.json`` (schema ``controller``), the one place it is built: what was
    built from what, the speed tables, the supervisor, faudes' checks and every file of the
    directory; written, and kept as the summary's document."""
    summary.document = {
        "terrainctl_version": __version__,
        "lift": lift,
        "axis": axis,
        "events": events,
        "performance": performance,
        "normalisation": normalisation,
        "speed_tables": {
            f"{v:g}": {
                "speeds": t.speeds,
                "performance": {n: t.performance[i].tolist() for i, n in enumerate(t.terrains)},
                "optimum": t.optimum(),
            }
            for v, t in summary.tables.items()
        },
        "optimum": optimum,
        "supervisor": _supervisor_doc(summary.supervisor),
        "checks": summary.synthesis.checks | {"step_event_modelled": step_event},
        "explanation": summary.synthesis.explanation,
        "files": summary.files,
    }
    write_controller_json(summary.document, summary.directory / "controller.json")
    return summary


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
    from terrainctl.io.energy_table import read_energy_choice

    choice = read_energy_choice(energy)
    sup = build_supervisor(choice, events=events, initial=initial)
    synthesis = synthesise(sup)
    files, notes = _write(out, {}, None, sup, synthesis, plots=True)
    summary = ControllerSummary(out, {}, sup, synthesis, _listed(files), notes, {})
    return _write_document(
        summary, lift=None, axis=None, events=events, performance="energy",
        normalisation="none: the gait of least J/cm per terrain", optimum=choice,
        step_event=False,
    )  # fmt: skip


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


@dataclass
class ChartSummary:
    """The locomotion chart written: class → mode, faudes' checks of the chart, the files,
    and ``locomotion.json``."""

    directory: Path
    modes: dict[str, str]
    checks: dict[str, bool]
    files: list[str]
    document: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        """``synth-controller --chart --json``: the ``locomotion.json`` document."""
        return self.document


def synth_locomotion(out: Path, *, plots: bool = True) -> ChartSummary:
    """The hybrid robot's state chart (seed 002 Fig. 6) as ``locomotion.json`` + faudes files.

    The chart starts on wheels (``wheeled``).
    """
    from terrainctl.core.locomotion import LocomotionChart, chart_events, chart_transitions
    from terrainctl.core.supervisor_des import chart_generator, properties
    from terrainctl.io.controller_store import write_locomotion_json

    chart = LocomotionChart()
    transitions = chart_transitions(chart)
    gen = chart_generator(chart.states(), chart_events(chart), transitions, "wheeled")
    files = ["chart.gen"]
    write_generator(gen, out / "chart.gen")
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
    checks = properties(gen)
    listed = sorted([*files, "locomotion.json"])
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
        "checks": checks,
        "files": listed,
    }
    write_locomotion_json(doc, out / "locomotion.json")
    return ChartSummary(out, chart.modes, checks, listed, doc)
