"""``simulate``: parse, call one library function, print."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.markup import escape
from rich.table import Table

from terrainctl.cli.app import SCHEDULER_HELP, app, err, executor_for, json_out, out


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
        Path | None,
        typer.Option("--route", help="ROUTE.toml: terrain segments (chart: operator events)."),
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
    stream: Annotated[
        str,
        typer.Option(
            "--stream",
            help="recorded: consecutive held-out predictions of test runs in time order; "
            "drawn: each decision drawn independently; auto: recorded when the rows allow.",
        ),
    ] = "auto",
    in_sample: Annotated[
        bool,
        typer.Option(
            "--in-sample", help="Accept a table without a test split (flagged in the result)."
        ),
    ] = False,
    seed: Annotated[int, typer.Option("--seed", help="Random seed of the stream.")] = 0,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Timeline Parquet to write.")
    ] = None,
    plot: Annotated[Path | None, typer.Option("--plot", help="PNG of the --sweep-window.")] = None,
    jobs: Annotated[
        int, typer.Option("--jobs", help="--sweep-window sizes replayed in parallel.")
    ] = 1,
    scheduler: Annotated[str | None, typer.Option("--scheduler", help=SCHEDULER_HELP)] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """Replay a route: classifier stream → temporal filter → supervisor → gait speed.

    With a locomotion chart (synth-controller --chart hybrid5) the route is the recorded
    one in --captures, classified frame by frame by --model on --features; stop is left
    by the operator's event, scripted by a --route file's \\[\\[operator]] at_s entries (else
    the operator returns control once the robot is off Nontraversable ground).
    """
    from terrainctl.errors import ConfigError
    from terrainctl.io.controller_store import read_locomotion
    from terrainctl.stages.simulate import simulate as run

    chart = read_locomotion(controller)
    if chart is not None:
        if model is None or not features or captures is None:
            msg = (
                "a locomotion chart replays a recorded route: give --model, --features, --captures"
            )
            raise ConfigError(msg)
        _locomotion_replay(
            chart, model, features, captures, filter_kind, window, rate, stickiness, as_json, route
        )
        return
    if route is None:
        msg = "--route ROUTE.toml is needed with a gait-speed controller"
        raise ConfigError(msg)
    windows = parse_windows(sweep_window, filter_kind)
    if plot is not None and windows is None:
        msg = "--plot draws the --sweep-window; give one (e.g. --sweep-window 1..25)"
        raise ConfigError(msg)
    with executor_for(jobs if windows else 1, scheduler if windows else None) as executor:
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
            stream=stream,
            allow_in_sample=in_sample,
            executor=executor,
        )
    if result["in_sample"]:
        err.print(
            "warning: IN-SAMPLE replay — the table has no test split, its predictions include "
            "training rows: every number below is optimistic",
            highlight=False,
        )
    if plot is not None and result.get("sweep"):
        from terrainctl.io.plots import sweep_png

        sweep_png(result["sweep"], plot, f"{filter_kind} filter over {route.name}")
    if as_json:
        json_out(result)
        return
    s = result["summary"]
    out.print(
        f"{route} · {s['samples']} decisions at {s['rate_hz']:g} Hz ({s['duration_s']:.1f} s) "
        f"· {result['classifier']} · {result['stream']} stream · {filter_kind} filter, "
        f"window {window}" + (" · IN-SAMPLE" if result["in_sample"] else ""),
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
        out.print(_sweep_table(result["sweep"]))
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
        out.print(_differences_table(result["distance_summary"]))
    if output is not None:
        out.print(escape(f"wrote {output}"))


def _sweep_table(rows: list[dict[str, Any]]) -> Table:
    """Accuracy and delay (frames, s) per window, for each stream of the sweep."""
    table = Table(title="window sweep (seed 002 Table 4)", title_justify="left")
    streams = list(rows[0]["streams"])
    table.add_column("window", justify="right")
    for stream in streams:
        for column in ("accuracy", "delay (frames)", "delay (s)"):
            table.add_column(f"{stream} {column}", justify="right")
    for row in rows:
        cells = [str(row["window"])]
        for stream in streams:
            s = row["streams"][stream]
            d = s["mean_delay_frames"]
            cells += [
                f"{s['filtered_accuracy']:.4f}",
                "-" if d is None else f"{d:.1f}",
                "-" if d is None else f"{s['mean_delay_s']:.2f}",
            ]
        table.add_row(*cells)
    return table


def _differences_table(summary: dict[str, Any]) -> Table:
    """Seed 000 Tables 5-6: min, max, μ, σ of best − worst and best − controller."""
    table = Table(
        title=f"seed 000 Tables 5-6 analogue: differences over {summary['segments']} segments",
        title_justify="left",
    )
    for column in ("", "min", "max", "μ", "σ"):
        table.add_column(column, justify="left" if not column else "right")
    for what, unit, label in (("distance", "cm", "cm"), ("speed", "cm_s", "cm/s")):
        for key, name in (
            ("best_minus_worst", "best − worst"),
            ("best_minus_controller", "best − controller"),
        ):
            s = summary[f"{what}_{unit}"][key]
            table.add_row(
                f"{what} {name} ({label})",
                *(f"{s[k]:.2f}" for k in ("min", "max", "mean", "std")),
            )
    return table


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
    route: Path | None,
) -> None:
    from terrainctl.stages.simulate_chart import operator_script, replay_route_recording

    result = replay_route_recording(
        chart,
        model,
        features,
        captures,
        kind=kind,
        window=window,
        rate_hz=rate,
        stickiness=stickiness,
        operator=None if route is None else operator_script(route),
    )
    if as_json:
        json_out(result)
        return
    table = Table(
        title=f"locomotion over the recorded route ({kind} filter, window {window}; operator: "
        + ", ".join(sorted({r["operator"] for r in result["routes"]}))
        + ")",
        title_justify="left",
    )
    columns = (
        "recording",
        "frames",
        "raw acc",
        "filtered acc",
        "false locomotion",
        "hand-overs",
        "manual s",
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
            f"{r['manual_s']:.1f}",
            str(r["transitions"]),
            f"{r['step_edges_seen']} / {r['stair_mode_frames']}",
        )
    out.print(table)
