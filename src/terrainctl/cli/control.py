"""``synth-controller`` and ``energy``: parse, call one library function, print."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.markup import escape
from rich.table import Table

from terrainctl.cli._flags import options
from terrainctl.cli.app import ForceCache, KeepGoingRaw, app, deprecated, json_out, out

if TYPE_CHECKING:
    from terrainctl.core.energy import EnergyTable
    from terrainctl.core.supervisor import SpeedTable
    from terrainctl.stages.synth_controller import ChartSummary, ControllerSummary

# the library's words for a value → this command's option
SUPERVISOR_OPTIONS = {
    "lift": "--lift",
    "axis": "--axis",
    "events": "--events",
    "initial state": "--initial",
    "energy table": "--energy",
}

SourceArg = Annotated[
    Path | None,
    typer.Argument(help="accel-trial feature table, or gait-grid captures / dataset."),
]
LiftOpt = Annotated[float, typer.Option("--lift", help="v_lift the supervisor is for.")]
AxisOpt = Annotated[str, typer.Option("--axis", help="Acceleration axis of Eq. 9.")]
EventsOpt = Annotated[
    str, typer.Option("--events", help="per-class, or grouped (the seed's ag, roc, ..., nt).")
]
InitialOpt = Annotated[
    str | None, typer.Option("--initial", help="Initial state (default: the largest group's).")
]
CapturesOpt = Annotated[
    Path | None,
    typer.Option("--captures", help="Captures holding the trials' v_lift/v_down params."),
]
StepEventOpt = Annotated[
    bool, typer.Option("--step-event", help="Model the robot's steps as an uncontrollable event.")
]
ChartOpt = Annotated[
    str | None,
    typer.Option("--chart", help="hybrid5: the hybrid robot's locomotion-mode chart instead."),
]
EnergyOpt = Annotated[
    Path | None,
    typer.Option("--energy", help="energy.parquet: states are gaits, least J/cm per terrain."),
]


@app.command("synth-controller")
def synth_controller(
    output: Annotated[Path, typer.Option("-o", "--output", help="Controller directory to write.")],
    source: SourceArg = None,
    lift: LiftOpt = 0.8,
    axis: AxisOpt = "z",
    events: EventsOpt = "per-class",
    initial: InitialOpt = None,
    captures: CapturesOpt = None,
    step_event: StepEventOpt = False,
    chart: ChartOpt = None,
    energy: EnergyOpt = None,
    keep_going: KeepGoingRaw = False,
    force: ForceCache = False,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print controller.json (--chart: locomotion.json).")
    ] = False,
) -> None:
    """Eq. 9 speed per terrain, the DES supervisor (Eqs. 10-12) checked and synthesised with faudes.

    Writes controller.json, the faudes .gen files (supervisor, plant, spec, supcon), a DOT
    file and PNGs of the performance curves and of the automaton. With --chart hybrid5:
    the locomotion-mode state chart of seed 002 (locomotion.json, chart.gen, chart.png).
    """
    from terrainctl.errors import ConfigError
    from terrainctl.stages import synth_controller as stage

    if chart is not None:
        if chart != "hybrid5":
            msg = f"--chart {chart!r}: unknown (hybrid5 is the one chart: seed 002 Fig. 6)"
            raise ConfigError(msg)
        _print_chart(stage.synth_locomotion(output), as_json)
        return
    with options(SUPERVISOR_OPTIONS):
        if energy is not None:
            summary = stage.synth_energy_controller(energy, output, events=events, initial=initial)
            _print_supervisor(summary, "least J/cm", events, as_json)
            return
        if source is None:
            msg = "give the acceleration-grid trials (accel-trial table or captures), or --chart"
            raise ConfigError(msg)
        summary = stage.synth_controller(
            source, output, lift=lift, axis=axis, events=events, initial=initial,
            captures=captures, step_event=step_event, keep_going=keep_going, force=force,
        )  # fmt: skip
    _print_supervisor(summary, f"v_lift {lift:g}", events, as_json)


def _yes(value: bool) -> str:
    return "yes" if value else "NO"


def _speed_table(lift: float, t: SpeedTable) -> Table:
    """Eq. 9's performance per terrain and v_down, the optimum in bold."""
    table = Table(title=f"Eq. 9 at v_lift {lift:g}: performance per v_down", title_justify="left")
    table.add_column("terrain")
    for v in t.speeds:
        table.add_column(f"{v:g}", justify="right")
    table.add_column("optimum", justify="right")
    best = t.optimum()
    for i, terrain in enumerate(t.terrains):
        cells = [
            f"[bold]{p:.3f}[/bold]" if v == best[terrain] else f"{p:.3f}"
            for v, p in zip(t.speeds, t.performance[i], strict=True)
        ]
        table.add_row(terrain, *cells, f"{best[terrain]:g}")
    return table


def _supervisor_table(summary: ControllerSummary, what: str, events: str) -> Table:
    """One row per state: its setting, the events into it and their terrains."""
    sup = summary.supervisor
    table = Table(title=f"supervisor ({what}, {events} events)", title_justify="left")
    for column in ("state", "setting", "events into it", "terrains"):
        table.add_column(column)
    for state in sup.states:
        into = [e for e in sup.events if sup.target[e] == state]
        terrains = sorted(t for t, e in sup.terrain_event.items() if e in into)
        mark = " (initial)" if state == sup.initial else ""
        table.add_row(state + mark, f"{sup.speed[state]}", ", ".join(into), ", ".join(terrains))
    return table


def _print_checks(summary: ControllerSummary) -> None:
    """faudes' verdicts on the supervisor and on SupCon(plant, spec)."""
    checks = summary.synthesis.checks
    s = checks["supervisor"]
    out.print("faudes: S " + ", ".join(f"{k} {_yes(v)}" for k, v in s.items()), highlight=False)
    out.print(
        f"faudes: spec controllable {_yes(checks['spec_controllable'])}, "
        f"SupCon(plant, spec) {checks['supremal_states']} states / "
        f"{checks['supremal_transitions']} transitions, nonblocking "
        f"{_yes(checks['supremal_nonblocking'])}, equals the hand-built "
        f"closed loop {_yes(checks['spec_equals_supremal'])}",
        highlight=False,
    )


def _print_supervisor(summary: ControllerSummary, what: str, events: str, as_json: bool) -> None:
    if as_json:
        json_out(summary.to_json())
        return
    for lift_speed, t in summary.tables.items():
        out.print(_speed_table(lift_speed, t))
    out.print(_supervisor_table(summary, what, events))
    _print_checks(summary)
    if summary.synthesis.explanation:
        out.print(f"[yellow]{escape(summary.synthesis.explanation)}[/yellow]")
    for note in summary.notes:
        out.print(f"[yellow]{escape(note)}[/yellow]")
    out.print(escape(f"wrote {', '.join(summary.files)} in {summary.directory}"), highlight=False)


def _print_chart(summary: ChartSummary, as_json: bool) -> None:
    if as_json:
        json_out(summary.to_json())
        return
    table = Table(title="locomotion modes (seed 002 Fig. 6)", title_justify="left")
    table.add_column("terrain class")
    table.add_column("mode")
    for terrain, mode in summary.modes.items():
        table.add_row(terrain, mode)
    out.print(table)
    out.print(
        "faudes: chart " + ", ".join(f"{k} {_yes(v)}" for k, v in summary.checks.items()),
        highlight=False,
    )
    out.print(escape(f"wrote {', '.join(summary.files)} in {summary.directory}"), highlight=False)


@app.command()
def energy(
    captures: Annotated[Path, typer.Argument(help="Captures of runs with motor current.")],
    output: Annotated[
        Path | None,
        typer.Option("-o", "--output", help="energy.parquet to write (default: print only)."),
    ] = None,
    voltage: Annotated[
        float | None, typer.Option("--voltage", help="Supply voltage (default: params voltage_v).")
    ] = None,
    gait_cycles: Annotated[
        float, typer.Option("--gait-cycles", help="Gait cycles the energy is for.")
    ] = 3.0,
    cycles: Annotated[
        float | None, typer.Option("--cycles", hidden=True, help="Deprecated: --gait-cycles.")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the table as JSON.")] = False,
) -> None:
    """Energy (Eq. 7) and J/cm (Eq. 8) per gait and terrain from motor current (seed 001 Table V).

    Current: the joint states' effort (A) summed over motors; distance, gait, cycles and
    voltage from the manifest params. The table feeds `synth-controller --energy`.
    """
    from terrainctl.stages.energy import energy_table

    flag = "--gait-cycles"
    if cycles is not None:
        deprecated("energy --cycles", "--gait-cycles")
        gait_cycles, flag = cycles, "--cycles"
    with options({"gait cycles": flag}):
        table = energy_table(captures, voltage=voltage, cycles=gait_cycles, output=output)
    if as_json:
        json_out(table.to_json())
        return
    out.print(_energy_view(table))
    for source, why in table.skipped.items():
        out.print(f"[yellow]{escape(f'skipped {source}: {why}')}[/yellow]")
    if output is not None:
        out.print(escape(f"wrote {output}"))


def _energy_view(table: EnergyTable) -> Table:
    """Terrains × gaits: J over the table's cycles, J/cm, and the cheapest gait."""
    gaits = sorted({r.gait for r in table.rows})
    terrains = sorted({r.terrain for r in table.rows})
    cell = {(r.terrain, r.gait): r for r in table.rows}
    view = Table(
        title=f"energy over {table.cycles:g} cycles (J) and J/cm, per gait", title_justify="left"
    )
    view.add_column("terrain")
    for g in gaits:
        view.add_column(f"{g} J", justify="right")
    for g in gaits:
        view.add_column(f"{g} J/cm", justify="right")
    view.add_column("cheapest", justify="right")
    cheapest = table.cheapest()
    for t in terrains:
        joules = [f"{cell[(t, g)].joules:.1f}" if (t, g) in cell else "-" for g in gaits]
        per_cm = [f"{cell[(t, g)].joules_per_cm:.2f}" if (t, g) in cell else "-" for g in gaits]
        view.add_row(t, *joules, *per_cm, cheapest[t])
    return view
