"""``synth-controller`` and ``simulate``: parse, call one library function, print."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.markup import escape
from rich.table import Table

from terrainctl.cli.app import KeepGoingRaw, app, json_out, out


@app.command("synth-controller")
def synth_controller(
    output: Annotated[Path, typer.Option("-o", "--output", help="Controller directory.")],
    source: Annotated[
        Path | None,
        typer.Argument(help="accel-trial feature table, or gait-grid captures / dataset."),
    ] = None,
    lift: Annotated[float, typer.Option("--lift", help="v_lift the supervisor is for.")] = 0.8,
    axis: Annotated[str, typer.Option("--axis", help="Acceleration axis of Eq. 9.")] = "z",
    events: Annotated[
        str, typer.Option("--events", help="per-class, or grouped (the seed's ag, roc, ..., nt).")
    ] = "per-class",
    initial: Annotated[
        str | None, typer.Option("--initial", help="Initial state (default: the largest group's).")
    ] = None,
    captures: Annotated[
        Path | None,
        typer.Option("--captures", help="Captures holding the trials' v_lift/v_down params."),
    ] = None,
    step_event: Annotated[
        bool,
        typer.Option("--step-event", help="Model the robot's steps as an uncontrollable event."),
    ] = False,
    chart: Annotated[
        str | None,
        typer.Option("--chart", help="hybrid5: the hybrid robot's locomotion-mode chart instead."),
    ] = None,
    energy: Annotated[
        Path | None,
        typer.Option("--energy", help="energy.parquet: states are gaits, least J/cm per terrain."),
    ] = None,
    keep_going: KeepGoingRaw = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print controller.json.")] = False,
) -> None:
    """Eq. 9 speed per terrain, the DES supervisor (Eqs. 10-12) checked and synthesised with faudes.

    Writes controller.json, the faudes .gen files (supervisor, plant, spec, supcon), a DOT
    file and PNGs of the performance curves and of the automaton. With --chart hybrid5:
    the locomotion-mode state chart of seed 002 (locomotion.json, chart.gen, chart.png).
    """
    from terrainctl.errors import ConfigError
    from terrainctl.stages.synth_controller import synth_controller as run

    if chart is not None:
        _locomotion_chart(chart, output, as_json)
        return
    if energy is not None:
        from terrainctl.stages.synth_controller import synth_energy_controller

        summary = synth_energy_controller(energy, output, events=events, initial=initial)
        _print_supervisor(summary, "least J/cm", events, output, as_json)
        return
    if source is None:
        msg = "give the acceleration-grid trials (accel-trial table or captures), or --chart"
        raise ConfigError(msg)

    summary = run(
        source,
        output,
        lift=lift,
        axis=axis,
        events=events,
        initial=initial,
        captures=captures,
        step_event=step_event,
        keep_going=keep_going,
    )
    _print_supervisor(summary, f"v_lift {lift:g}", events, output, as_json)


def _print_supervisor(summary: Any, what: str, events: str, output: Path, as_json: bool) -> None:
    if as_json:
        json_out(json.loads((output / "controller.json").read_text()))
        return
    sup, checks = summary.supervisor, summary.synthesis.checks
    for lift_speed, t in summary.tables.items():
        table = Table(
            title=f"Eq. 9 at v_lift {lift_speed:g}: performance per v_down", title_justify="left"
        )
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
        out.print(table)
    table = Table(title=f"supervisor ({what}, {events} events)", title_justify="left")
    for column in ("state", "setting", "events into it", "terrains"):
        table.add_column(column)
    for state in sup.states:
        into = [e for e in sup.events if sup.target[e] == state]
        terrains = sorted(t for t, e in sup.terrain_event.items() if e in into)
        mark = " (initial)" if state == sup.initial else ""
        table.add_row(state + mark, f"{sup.speed[state]}", ", ".join(into), ", ".join(terrains))
    out.print(table)
    s = checks["supervisor"]
    out.print(
        "faudes: S " + ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in s.items()),
        highlight=False,
    )
    out.print(
        f"faudes: spec controllable {'yes' if checks['spec_controllable'] else 'NO'}, "
        f"SupCon(plant, spec) {checks['supremal_states']} states / "
        f"{checks['supremal_transitions']} transitions, nonblocking "
        f"{'yes' if checks['supremal_nonblocking'] else 'NO'}, equals the hand-built "
        f"closed loop {'yes' if checks['spec_equals_supremal'] else 'NO'}",
        highlight=False,
    )
    if summary.synthesis.explanation:
        out.print(f"[yellow]{escape(summary.synthesis.explanation)}[/yellow]")
    for note in summary.notes:
        out.print(f"[yellow]{escape(note)}[/yellow]")
    out.print(escape(f"wrote {', '.join(summary.files)} in {output}"), highlight=False)


def _locomotion_chart(name: str, output: Path, as_json: bool) -> None:
    from terrainctl.errors import ConfigError
    from terrainctl.stages.synth_controller import synth_locomotion

    if name != "hybrid5":
        msg = f"--chart {name!r}: unknown (hybrid5 is the one chart: seed 002 Fig. 6)"
        raise ConfigError(msg)
    doc, notes = synth_locomotion(output)
    if as_json:
        json_out(doc)
        return
    table = Table(title="locomotion modes (seed 002 Fig. 6)", title_justify="left")
    table.add_column("terrain class")
    table.add_column("mode")
    for terrain, mode in doc["modes"].items():
        table.add_row(terrain, mode)
    out.print(table)
    out.print(
        "faudes: chart "
        + ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in doc["checks"].items()),
        highlight=False,
    )
    for note in notes:
        out.print(f"[yellow]{escape(note)}[/yellow]")
    out.print(escape(f"wrote {', '.join(doc['files'])} in {output}"), highlight=False)


@app.command()
def energy(
    captures: Annotated[Path, typer.Argument(help="Captures of runs with motor current.")],
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="energy.parquet to write.")
    ] = None,
    voltage: Annotated[
        float | None, typer.Option("--voltage", help="Supply voltage (default: params voltage_v).")
    ] = None,
    cycles: Annotated[float, typer.Option("--cycles", help="Gait cycles the energy is for.")] = 3.0,
    as_json: Annotated[bool, typer.Option("--json", help="Print the table as JSON.")] = False,
) -> None:
    """Energy (Eq. 7) and J/cm (Eq. 8) per gait and terrain from motor current (seed 001 Table V).

    Current: the joint states' effort (A) summed over motors; distance, gait, cycles and
    voltage from the manifest params. The table feeds `synth-controller --energy`.
    """
    from terrainctl.stages.energy import energy_table, write_energy

    table = energy_table(captures, voltage=voltage, cycles=cycles)
    if output is not None:
        write_energy(table, output)
    if as_json:
        json_out(
            {
                "cycles": table.cycles,
                "rows": table.rows,
                "cheapest": table.cheapest(),
                "skipped": table.skipped,
            }
        )
        return
    gaits = sorted({r["gait"] for r in table.rows})
    terrains = sorted({r["terrain"] for r in table.rows})
    cell = {(r["terrain"], r["gait"]): r for r in table.rows}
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
        joules = [f"{cell[(t, g)]['joules']:.1f}" if (t, g) in cell else "-" for g in gaits]
        per_cm = [f"{cell[(t, g)]['joules_per_cm']:.2f}" if (t, g) in cell else "-" for g in gaits]
        view.add_row(t, *joules, *per_cm, cheapest[t])
    out.print(view)
    for source, why in table.skipped.items():
        out.print(f"[yellow]{escape(f'skipped {source}: {why}')}[/yellow]")
    if output is not None:
        out.print(escape(f"wrote {output}"))
