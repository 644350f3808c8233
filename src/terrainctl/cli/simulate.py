"""``simulate``: parse, call one library function, print."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.markup import escape
from rich.table import Table

from terrainctl.cli._flags import options
from terrainctl.cli.app import SCHEDULER_HELP, app, err, executor_for, json_out, out

if TYPE_CHECKING:
    from terrainctl.core.chart_replay import ChartReplay
    from terrainctl.core.distance import DifferenceSummary, SegmentDistance
    from terrainctl.core.locomotion import LocomotionChart
    from terrainctl.core.replay import SweepRow
    from terrainctl.stages.simulate import SimulationResult

# the library's words for a value → this command's option
REPLAY_OPTIONS = {
    "vote window": "--window",
    "run length": "--window",
    "stickiness": "--stickiness",
    "filter": "--filter",
    "stream": "--stream",
    "trials": "--trials",
    "report": "--confusion",
}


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


ControllerOpt = Annotated[
    Path, typer.Option("--controller", help="Directory written by synth-controller.")
]
RouteOpt = Annotated[
    Path | None,
    typer.Option("--route", help="ROUTE.toml: terrain segments (chart: operator events)."),
]
ModelOpt = Annotated[Path | None, typer.Option("--model", help="Model file (with --features).")]
FeaturesOpt = Annotated[
    list[Path] | None, typer.Option("--features", help="Feature table(s) for --model.")
]
ProbsOpt = Annotated[
    Path | None, typer.Option("--probs", help="Probability table of held-out samples.")
]
ConfusionOpt = Annotated[
    Path | None, typer.Option("--confusion", help="`evaluate --json` report (its confusion).")
]
FilterOpt = Annotated[
    str, typer.Option("--filter", help="vote (seed 002), consecutive, hmm or none.")
]
WindowOpt = Annotated[int, typer.Option("--window", help="Vote window (odd) / run length.")]
RateOpt = Annotated[float, typer.Option("--rate", help="Decisions per second.")]
StickinessOpt = Annotated[
    float, typer.Option("--stickiness", help="HMM probability of staying on a terrain.")
]
SweepOpt = Annotated[
    str | None, typer.Option("--sweep-window", help="A..B: accuracy and delay per window.")
]
TrialsOpt = Annotated[
    Path | None, typer.Option("--trials", help="Gait-grid captures: distance vs fixed gaits.")
]
CapturesOpt = Annotated[
    Path | None,
    typer.Option("--captures", help="Captures with the route recording (locomotion chart)."),
]
StreamOpt = Annotated[
    str,
    typer.Option(
        "--stream",
        help="recorded: consecutive held-out predictions of test runs in time order; "
        "drawn: each decision drawn independently; auto: recorded when the rows allow.",
    ),
]
InSampleOpt = Annotated[
    bool,
    typer.Option(
        "--in-sample", help="Accept a table without a test split (flagged in the result)."
    ),
]
SeedOpt = Annotated[int, typer.Option("--seed", help="Random seed of the stream.")]
OutputOpt = Annotated[
    Path | None,
    typer.Option("-o", "--output", help="Timeline Parquet to write (default: none)."),
]
PlotOpt = Annotated[Path | None, typer.Option("--plot", help="PNG of the --sweep-window.")]
JobsOpt = Annotated[int, typer.Option("--jobs", help="--sweep-window sizes replayed in parallel.")]
SchedulerOpt = Annotated[str | None, typer.Option("--scheduler", help=SCHEDULER_HELP)]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print the result as JSON.")]


@app.command()
def simulate(
    controller: ControllerOpt,
    route: RouteOpt = None,
    model: ModelOpt = None,
    features: FeaturesOpt = None,
    probs: ProbsOpt = None,
    confusion: ConfusionOpt = None,
    filter_kind: FilterOpt = "vote",
    window: WindowOpt = 13,
    rate: RateOpt = 30.0,
    stickiness: StickinessOpt = 0.99,
    sweep_window: SweepOpt = None,
    trials: TrialsOpt = None,
    captures: CapturesOpt = None,
    stream: StreamOpt = "auto",
    in_sample: InSampleOpt = False,
    seed: SeedOpt = 0,
    output: OutputOpt = None,
    plot: PlotOpt = None,
    jobs: JobsOpt = 1,
    scheduler: SchedulerOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Replay a route: classifier stream → temporal filter → supervisor → gait speed.

    With a locomotion chart (synth-controller --chart hybrid5) the route is the recorded
    one in --captures, classified frame by frame by --model on --features; stop is left
    by the operator's event, scripted by a --route file's \\[\\[operator]] at_s entries (else
    the operator returns control once the robot is off Nontraversable ground).
    """
    from terrainctl.errors import ConfigError
    from terrainctl.io.controller_store import read_locomotion

    chart = read_locomotion(controller)
    if chart is not None:
        if model is None or not features or captures is None:
            msg = (
                "a locomotion chart replays a recorded route: give --model, --features, --captures"
            )
            raise ConfigError(msg)
        with options(REPLAY_OPTIONS):
            replayed = _chart_replay(
                chart, model, features, captures, filter_kind, window, rate, stickiness, route
            )
        _print_chart_replay(replayed, as_json)
        return
    if route is None:
        msg = "--route ROUTE.toml is needed with a gait-speed controller"
        raise ConfigError(msg)
    windows = parse_windows(sweep_window, filter_kind)
    _check_gait_inputs(windows, plot, model, features, probs, confusion)
    from terrainctl.stages.simulate import simulate as run

    with (
        options(REPLAY_OPTIONS),
        executor_for(jobs if windows else 1, scheduler if windows else None) as executor,
    ):
        result = run(
            controller, route, model=model, features=features, probs=probs,
            confusion=confusion, kind=filter_kind, window=window, rate_hz=rate,
            stickiness=stickiness, seed=seed, windows=windows, trials=trials, timeline=output,
            plot=plot, stream=stream, allow_in_sample=in_sample, executor=executor,
        )  # fmt: skip
    _print_replay(result, route, as_json)


def _check_gait_inputs(
    windows: list[int] | None,
    plot: Path | None,
    model: Path | None,
    features: list[Path] | None,
    probs: Path | None,
    confusion: Path | None,
) -> None:
    """--plot only with a sweep; exactly one classifier."""
    from terrainctl.errors import ConfigError

    if plot is not None and windows is None:
        msg = "--plot draws the --sweep-window; give one (e.g. --sweep-window 1..25)"
        raise ConfigError(msg)
    if sum(x is not None for x in (model, probs, confusion)) != 1 or (model and not features):
        msg = "give exactly one classifier: --model M --features F, --probs P or --confusion R"
        raise ConfigError(msg)


def _print_replay(result: SimulationResult, route: Path, as_json: bool) -> None:
    """The in-sample warning, then the JSON document or the tables."""
    if result.in_sample:
        err.print(
            "warning: IN-SAMPLE replay — the table has no test split, its predictions include "
            "training rows: every number below is optimistic",
            highlight=False,
        )
    if as_json:
        json_out(result.to_json())
        return
    s = result.summary
    out.print(
        f"{route} · {s.samples} decisions at {s.rate_hz:g} Hz ({s.duration_s:.1f} s) "
        f"· {result.classifier} · {result.stream} stream · {result.filter} filter, "
        f"window {result.window}" + (" · IN-SAMPLE" if result.in_sample else ""),
        highlight=False,
    )
    out.print(_replay_table(result))
    if result.sweep:
        out.print(_sweep_table(result.sweep))
    if result.distance and result.distance_summary:
        out.print(_distance_table(result.distance))
        out.print(_differences_table(result.distance_summary))
    if result.timeline is not None:
        out.print(escape(f"wrote {result.timeline}"))


def _replay_table(result: SimulationResult) -> Table:
    """Accuracy raw / filtered, detection delay, missed changes, switches, wrong gait."""
    s = result.summary
    table = Table(title="replay", title_justify="left", show_header=False)
    table.add_column("what")
    table.add_column("value", justify="right")
    table.add_row("raw accuracy", f"{s.raw_accuracy:.4f}")
    table.add_row("filtered accuracy", f"{s.filtered_accuracy:.4f}")
    delay = s.mean_delay_frames
    table.add_row(
        "mean detection delay",
        "-" if delay is None else f"{delay:.1f} frames ({delay / s.rate_hz:.2f} s)",
    )
    table.add_row("changes missed", str(s.missed_changes))
    table.add_row(
        "switches raw / filtered / gait",
        f"{s.raw_switches} / {s.filtered_switches} / {s.gait_switches}",
    )
    table.add_row(
        "time in a wrong gait", f"{s.wrong_gait_s:.1f} s ({100 * s.wrong_gait_fraction:.1f} %)"
    )
    return table


def _sweep_table(rows: list[SweepRow]) -> Table:
    """Accuracy and delay (frames, s) per window, for each stream of the sweep."""
    table = Table(title="window sweep (seed 002 Table 4)", title_justify="left")
    streams = list(rows[0].streams)
    table.add_column("window", justify="right")
    for stream in streams:
        for column in ("accuracy", "delay (frames)", "delay (s)"):
            table.add_column(f"{stream} {column}", justify="right")
    for row in rows:
        cells = [str(row.window)]
        for stream in streams:
            s = row.streams[stream]
            d = s.mean_delay_frames
            cells += [
                f"{s.filtered_accuracy:.4f}",
                "-" if d is None else f"{d:.1f}",
                "-" if d is None or s.mean_delay_s is None else f"{s.mean_delay_s:.2f}",
            ]
        table.add_row(*cells)
    return table


def _distance_table(rows: list[SegmentDistance]) -> Table:
    """Per segment: cm walked with the supervisor and with the best / worst fixed gait."""
    table = Table(
        title="distance walked per segment (seed 000 Tables 5-6 analogue)", title_justify="left"
    )
    for column in ("terrain", "s", "controller cm", "best cm (v_down)", "worst cm (v_down)"):
        table.add_column(column, justify="left" if column == "terrain" else "right")
    for row in rows:
        table.add_row(
            row.terrain,
            f"{row.duration_s:.1f}",
            f"{row.controller_cm:.1f}",
            f"{row.best_cm:.1f} ({row.best_v_down:g})",
            f"{row.worst_cm:.1f} ({row.worst_v_down:g})",
        )
    return table


def _differences_table(summary: DifferenceSummary) -> Table:
    """Seed 000 Tables 5-6: min, max, μ, σ of best − worst and best − controller."""
    table = Table(
        title=f"seed 000 Tables 5-6 analogue: differences over {summary.segments} segments",
        title_justify="left",
    )
    for column in ("", "min", "max", "μ", "σ"):
        table.add_column(column, justify="left" if not column else "right")
    for what, label, differences in (
        ("distance", "cm", summary.distance_cm),
        ("speed", "cm/s", summary.speed_cm_s),
    ):
        for name, s in (
            ("best − worst", differences.best_minus_worst),
            ("best − controller", differences.best_minus_controller),
        ):
            table.add_row(
                f"{what} {name} ({label})", *(f"{v:.2f}" for v in (s.min, s.max, s.mean, s.std))
            )
    return table


def _chart_replay(
    chart: LocomotionChart,
    model: Path,
    features: list[Path],
    captures: Path,
    kind: str,
    window: int,
    rate: float,
    stickiness: float,
    route: Path | None,
) -> ChartReplay:
    from terrainctl.stages.simulate_chart import operator_script, replay_route_recording

    return replay_route_recording(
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


def _print_chart_replay(result: ChartReplay, as_json: bool) -> None:
    if as_json:
        json_out(result.to_json())
        return
    operators = ", ".join(sorted({r.operator for r in result.routes}))
    table = Table(
        title=f"locomotion over the recorded route ({result.filter} filter, window "
        f"{result.window}; operator: {operators})",
        title_justify="left",
    )
    columns = (
        "recording", "frames", "raw acc", "filtered acc", "false locomotion", "hand-overs",
        "manual s", "transitions", "step edges / stair frames",
    )  # fmt: skip
    for column in columns:
        table.add_column(column, justify="left" if column == "recording" else "right")
    for r in result.routes:
        loco = r.locomotion
        table.add_row(
            r.recording,
            str(r.frames),
            f"{r.raw_accuracy:.3f}",
            f"{r.filtered_accuracy:.3f}",
            f"{loco.false_locomotion_frames} frames / {loco.false_locomotion_episodes}",
            f"{loco.manual_handovers} ({loco.handovers_on_nontraversable} justified)",
            f"{loco.manual_s:.1f}",
            str(loco.transitions),
            f"{r.step_edges_seen} / {r.stair_mode_frames}",
        )
    out.print(table)
