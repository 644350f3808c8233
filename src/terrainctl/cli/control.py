"""``synth-controller`` and ``simulate``: parse, call one library function, print."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from terrainctl.cli import app, out


def _json_out(doc: Any) -> None:
    sys.stdout.write(json.dumps(doc, indent=2, sort_keys=True) + "\n")


@app.command("synth-controller")
def synth_controller(
    source: Annotated[
        Path,
        typer.Argument(help="accel-trial feature table, or gait-grid captures / dataset."),
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="Controller directory.")],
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
    as_json: Annotated[bool, typer.Option("--json", help="Print controller.json.")] = False,
) -> None:
    """Eq. 9 speed per terrain, the DES supervisor (Eqs. 10-12) checked and synthesised with faudes.

    Writes controller.json, the faudes .gen files (supervisor, plant, spec, supcon), a DOT
    file and PNGs of the performance curves and of the automaton.
    """
    from terrainctl.controlling import synth_controller as run

    summary = run(
        source,
        output,
        lift=lift,
        axis=axis,
        events=events,
        initial=initial,
        captures=captures,
        step_event=step_event,
    )
    if as_json:
        _json_out(json.loads((output / "controller.json").read_text()))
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
    table = Table(title=f"supervisor (v_lift {lift:g}, {events} events)", title_justify="left")
    for column in ("state", "v_down", "events into it", "terrains"):
        table.add_column(column)
    for state in sup.states:
        into = [e for e in sup.events if sup.target[e] == state]
        terrains = sorted(t for t, e in sup.terrain_event.items() if e in into)
        mark = " (initial)" if state == sup.initial else ""
        table.add_row(state + mark, f"{sup.speed[state]:g}", ", ".join(into), ", ".join(terrains))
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
        out.print(f"[yellow]{summary.synthesis.explanation}[/yellow]")
    for note in summary.notes:
        out.print(f"[yellow]{note}[/yellow]")
    out.print(f"wrote {', '.join(summary.files)} in {output}", highlight=False)
