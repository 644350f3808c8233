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
    as_json: Annotated[bool, typer.Option("--json", help="Print controller.json.")] = False,
) -> None:
    """Eq. 9 speed per terrain, the DES supervisor (Eqs. 10-12) checked and synthesised with faudes.

    Writes controller.json, the faudes .gen files (supervisor, plant, spec, supcon), a DOT
    file and PNGs of the performance curves and of the automaton. With --chart hybrid5:
    the locomotion-mode state chart of seed 002 (locomotion.json, chart.gen, chart.png).
    """
    from terrainctl.controlling import synth_controller as run
    from terrainctl.errors import ConfigError

    if chart is not None:
        _locomotion_chart(chart, output, as_json)
        return
    if energy is not None:
        from terrainctl.controlling import synth_energy_controller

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
    )
    _print_supervisor(summary, f"v_lift {lift:g}", events, output, as_json)


def _print_supervisor(summary: Any, what: str, events: str, output: Path, as_json: bool) -> None:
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
        out.print(f"[yellow]{summary.synthesis.explanation}[/yellow]")
    for note in summary.notes:
        out.print(f"[yellow]{note}[/yellow]")
    out.print(f"wrote {', '.join(summary.files)} in {output}", highlight=False)


def _locomotion_chart(name: str, output: Path, as_json: bool) -> None:
    from terrainctl.controlling import synth_locomotion
    from terrainctl.errors import ConfigError

    if name != "hybrid5":
        msg = f"--chart {name!r}: unknown (hybrid5 is the one chart: seed 002 Fig. 6)"
        raise ConfigError(msg)
    doc, notes = synth_locomotion(output)
    if as_json:
        _json_out(doc)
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
        out.print(f"[yellow]{note}[/yellow]")
    out.print(f"wrote {', '.join(doc['files'])} in {output}", highlight=False)


def parse_windows(text: str | None, kind: str) -> list[int] | None:
    """``"1..25"`` → [1, 3, ..., 25] for the vote filter (odd sizes only), all sizes otherwise."""
    from terrainctl.errors import ConfigError

    if not text:
        return None
    low, sep, high = text.partition("..")
    try:
        a, b = int(low), int(high if sep else low)
    except ValueError:
        msg = f"--sweep-window {text!r}: expected A..B, e.g. 1..25"
        raise ConfigError(msg) from None
    if a < 1 or b < a:
        msg = f"--sweep-window {text!r}: need 1 <= A <= B"
        raise ConfigError(msg)
    windows = [n for n in range(a, b + 1) if kind != "vote" or n % 2 == 1]
    if not windows:
        msg = f"--sweep-window {text!r}: no odd window in that range for the vote filter"
        raise ConfigError(msg)
    return windows


@app.command()
def simulate(
    controller: Annotated[
        Path, typer.Option("--controller", help="Directory written by synth-controller.")
    ],
    route: Annotated[
        Path | None, typer.Option("--route", help="ROUTE.toml: terrain segments.")
    ] = None,
    model: Annotated[
        Path | None, typer.Option("--model", help="Model file (with --features).")
    ] = None,
    features: Annotated[
        list[Path] | None, typer.Option("--features", help="Feature table(s) for --model.")
    ] = None,
    probs: Annotated[
        Path | None, typer.Option("--probs", help="Probability table of held-out samples.")
    ] = None,
    confusion: Annotated[
        Path | None, typer.Option("--confusion", help="`evaluate --json` report (its confusion).")
    ] = None,
    filter_kind: Annotated[
        str, typer.Option("--filter", help="vote (seed 002), consecutive, hmm or none.")
    ] = "vote",
    window: Annotated[int, typer.Option("--window", help="Vote window (odd) / run length.")] = 13,
    rate: Annotated[float, typer.Option("--rate", help="Decisions per second.")] = 30.0,
    stickiness: Annotated[
        float, typer.Option("--stickiness", help="HMM probability of staying on a terrain.")
    ] = 0.99,
    sweep_window: Annotated[
        str | None, typer.Option("--sweep-window", help="A..B: accuracy and delay per window.")
    ] = None,
    trials: Annotated[
        Path | None, typer.Option("--trials", help="Gait-grid captures: distance vs fixed gaits.")
    ] = None,
    captures: Annotated[
        Path | None,
        typer.Option("--captures", help="Captures with the route recording (locomotion chart)."),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Random seed of the drawn stream.")] = 0,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Timeline Parquet to write.")
    ] = None,
    plot: Annotated[Path | None, typer.Option("--plot", help="PNG of the --sweep-window.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """Replay a route: classifier stream → temporal filter → supervisor → gait speed.

    With a locomotion chart (synth-controller --chart hybrid5) the route is the recorded
    one in --captures, classified frame by frame by --model on --features.
    """
    from terrainctl.errors import ConfigError
    from terrainctl.io.controller_store import read_locomotion
    from terrainctl.simulating import simulate as run

    chart = read_locomotion(controller)
    if chart is not None:
        if model is None or not features or captures is None:
            msg = (
                "a locomotion chart replays a recorded route: give --model, --features, --captures"
            )
            raise ConfigError(msg)
        _locomotion_replay(
            chart, model, features, captures, filter_kind, window, rate, stickiness, as_json
        )
        return
    if route is None:
        msg = "--route ROUTE.toml is needed with a gait-speed controller"
        raise ConfigError(msg)
    windows = parse_windows(sweep_window, filter_kind)
    if plot is not None and windows is None:
        msg = "--plot draws the --sweep-window; give one (e.g. --sweep-window 1..25)"
        raise ConfigError(msg)
    result = run(
        controller,
        route,
        model=model,
        features=features,
        probs=probs,
        confusion=confusion,
        kind=filter_kind,
        window=window,
        rate_hz=rate,
        stickiness=stickiness,
        seed=seed,
        windows=windows,
        trials=trials,
        timeline=output,
    )
    if plot is not None and result.get("sweep"):
        from terrainctl.io.plots import sweep_png

        sweep_png(result["sweep"], plot, f"{filter_kind} filter over {route.name}")
    if as_json:
        _json_out(result)
        return
    s = result["summary"]
    out.print(
        f"{route} · {s['samples']} decisions at {s['rate_hz']:g} Hz ({s['duration_s']:.1f} s) "
        f"· {result['classifier']} · {filter_kind} filter, window {window}",
        highlight=False,
    )
    table = Table(title="replay", title_justify="left", show_header=False)
    table.add_column("what")
    table.add_column("value", justify="right")
    table.add_row("raw accuracy", f"{s['raw_accuracy']:.4f}")
    table.add_row("filtered accuracy", f"{s['filtered_accuracy']:.4f}")
    delay = s["mean_delay_frames"]
    table.add_row(
        "mean detection delay",
        "-" if delay is None else f"{delay:.1f} frames ({delay / s['rate_hz']:.2f} s)",
    )
    table.add_row("changes missed", str(s["missed_changes"]))
    table.add_row(
        "switches raw / filtered / gait",
        f"{s['raw_switches']} / {s['filtered_switches']} / {s['gait_switches']}",
    )
    table.add_row(
        "time in a wrong gait",
        f"{s['wrong_gait_s']:.1f} s ({100 * s['wrong_gait_fraction']:.1f} %)",
    )
    out.print(table)
    if result.get("sweep"):
        sweep_table = Table(title="window sweep (seed 002 Table 4)", title_justify="left")
        for column in ("window", "filtered accuracy", "mean delay (frames)", "mean delay (s)"):
            sweep_table.add_column(column, justify="right")
        for row in result["sweep"]:
            d = row["mean_delay_frames"]
            sweep_table.add_row(
                str(row["window"]),
                f"{row['filtered_accuracy']:.4f}",
                "-" if d is None else f"{d:.1f}",
                "-" if d is None else f"{row['mean_delay_s']:.2f}",
            )
        out.print(sweep_table)
    if result.get("distance"):
        dist = Table(
            title="distance walked per segment (seed 000 Tables 5-6 analogue)", title_justify="left"
        )
        for column in ("terrain", "s", "controller cm", "best cm (v_down)", "worst cm (v_down)"):
            dist.add_column(column, justify="left" if column == "terrain" else "right")
        for row in result["distance"]:
            dist.add_row(
                row["terrain"],
                f"{row['duration_s']:.1f}",
                f"{row['controller_cm']:.1f}",
                f"{row['best_cm']:.1f} ({row['best_v_down']:g})",
                f"{row['worst_cm']:.1f} ({row['worst_v_down']:g})",
            )
        out.print(dist)
    if output is not None:
        out.print(f"wrote {output}")


def _locomotion_replay(
    chart: Any,
    model: Path,
    features: list[Path],
    captures: Path,
    kind: str,
    window: int,
    rate: float,
    stickiness: float,
    as_json: bool,
) -> None:
    from terrainctl.locomotion_replay import replay_route_recording

    result = replay_route_recording(
        chart,
        model,
        features,
        captures,
        kind=kind,
        window=window,
        rate_hz=rate,
        stickiness=stickiness,
    )
    if as_json:
        _json_out(result)
        return
    table = Table(
        title=f"locomotion over the recorded route ({kind} filter, window {window})",
        title_justify="left",
    )
    columns = (
        "recording",
        "frames",
        "raw acc",
        "filtered acc",
        "false locomotion",
        "hand-overs",
        "transitions",
        "step edges / stair frames",
    )
    for column in columns:
        table.add_column(column, justify="left" if column == "recording" else "right")
    for r in result["routes"]:
        table.add_row(
            r["recording"],
            str(r["frames"]),
            f"{r['raw_accuracy']:.3f}",
            f"{r['filtered_accuracy']:.3f}",
            f"{r['false_locomotion_frames']} frames / {r['false_locomotion_episodes']}",
            f"{r['manual_handovers']} ({r['handovers_on_nontraversable']} justified)",
            str(r["transitions"]),
            f"{r['step_edges_seen']} / {r['stair_mode_frames']}",
        )
    out.print(table)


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
    from terrainctl.energizing import energy_table, write_energy

    table = energy_table(captures, voltage=voltage, cycles=cycles)
    if output is not None:
        write_energy(table, output)
    if as_json:
        _json_out(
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
        out.print(f"[yellow]skipped {source}: {why}[/yellow]")
    if output is not None:
        out.print(f"wrote {output}")
