"""The ``terrainctl`` command line: parse options, call one library function, print.

Exit codes: 0 success; 1 some recordings failed (``ingest --keep-going``, or a raw
dataset given to features / train / synth-controller without ``--keep-going``); 2 bad
usage, configuration or dataset (also an unreachable ``--scheduler``); 3 an unreadable,
corrupt or under-delivering log, or a model file that is unreadable, untrusted or does
not match its features; 4 an output that cannot be written (permissions, a full disk,
another run holding the output's lock); 5 an ``evaluate`` quality gate failed; 70 an
internal error (an unexpected exception: a bug; with ``--keep-going`` the other
recordings are still ingested); 130 interrupted (Ctrl-C).

Every path and message is printed literally (rich markup escaped), one line per error.

May import: stages/ (one call per command), io/ for what it prints, and the rest; nothing
imports cli/.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from terrainctl import __version__
from terrainctl.errors import IngestFailuresError, InternalError, TerrainctlError

if TYPE_CHECKING:
    from terrainctl.execution import Executor

app = typer.Typer(
    name="terrainctl",
    help="Terrain classifiers and a terrain-aware gait supervisor from robot sensor logs.",
    no_args_is_help=True,
    rich_markup_mode="rich",
    add_completion=False,
    pretty_exceptions_enable=False,
)
# piped or redirected (not a terminal, no COLUMNS): a wide fixed layout instead of rich's
# 80 columns, so scripts and CI logs get one table row per line
PIPED_WIDTH = 200
out = Console()
if not out.is_terminal and "COLUMNS" not in os.environ:
    out = Console(width=PIPED_WIDTH)
err = Console(stderr=True)
# the CLI's word for a recording whose content is unchanged since the last ingest
_STATUS = {"skipped": "unchanged"}


def _version(value: bool) -> None:
    if value:
        out.print(f"terrainctl {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print version.")
    ] = False,
) -> None:
    """Terrain classifiers and a terrain-aware gait supervisor from robot sensor logs."""


class _RichProgress:
    """IngestProgress drawn with rich on stderr: one bar per file, one overall."""

    def __init__(self, progress: Progress) -> None:
        self.progress = progress
        self.overall = progress.add_task("recordings", total=None)
        self.file: Any = None

    def recording_started(self, index: int, total: int, source: str) -> None:
        self.progress.update(self.overall, total=total, completed=index)
        self.file = self.progress.add_task(f"  {escape(source)}", total=None)

    def messages_read(self, n: int, total: int | None) -> None:
        self.progress.update(self.file, advance=n, total=total)

    def recording_done(self, status: str) -> None:
        self.progress.remove_task(self.file)
        self.progress.advance(self.overall)


SCHEDULER_HELP = (
    "Run on Dask: tcp://HOST:PORT of a `dask scheduler`, or local:N for a LocalCluster of N "
    "processes [env: TERRAINCTL_SCHEDULER]."
)
# --keep-going of the commands that ingest a raw dataset themselves (features, train, ...)
KeepGoingRaw = Annotated[
    bool,
    typer.Option(
        "--keep-going",
        help="Given a raw dataset: go on without the recordings that fail to ingest.",
    ),
]


@contextmanager
def executor_for(jobs: int | None, scheduler: str | None) -> Iterator[Executor]:
    """The executor of ``--jobs`` / ``--scheduler``; a cluster's dashboard link printed once."""
    from terrainctl.execution import open_executor, scheduler_from

    with open_executor(jobs, scheduler_from(scheduler)) as executor:
        if executor.dashboard:
            err.print(escape(f"{executor.description}, dashboard: {executor.dashboard}"),
                      highlight=False, soft_wrap=True)  # fmt: skip
        yield executor


def _summary_table(summary: Any) -> Table:
    table = Table(title=escape(f"ingest → {summary.captures}"), title_justify="left")
    table.add_column("recording", overflow="fold")
    table.add_column("label")
    table.add_column("format")
    table.add_column("status")
    table.add_column("msgs", justify="right")
    table.add_column("rows per table", overflow="fold")
    table.add_column("span", justify="right")
    for row in summary.recordings:
        status = summary.status.get(row["recording_id"], "failed")
        status = _STATUS.get(status, status)
        tables = " ".join(f"{m}:{n}" for m, n in (row["tables"] or []))
        span = f"{row['duration_s']:.1f}s" if row["duration_s"] is not None else ""
        table.add_row(
            escape(row["source"]),
            escape(row["label"] or ""),
            row["format"],
            status,
            str(row["n_messages"]),
            tables or "-",
            span,
            style={"failed": "red", "unchanged": "dim"}.get(status, ""),
        )
    return table


def _counts(summary: Any) -> dict[str, int]:
    """Recordings per status, in the CLI's words (ingested, unchanged, failed)."""
    return {_STATUS.get(k, k): n for k, n in summary.counts().items()}


def _label_counts(summary: Any) -> tuple[dict[str, int], int]:
    """Recordings per label found (failed ones included), and how many have no label."""
    found: dict[str, int] = {}
    for row in summary.recordings:
        if row["label"]:
            found[row["label"]] = found.get(row["label"], 0) + 1
    return dict(sorted(found.items())), sum(1 for r in summary.recordings if not r["label"])


def _json_summary(summary: Any) -> dict[str, Any]:
    recordings = []
    for row in summary.recordings:
        status = summary.status.get(row["recording_id"])
        recordings.append(
            row
            | {
                "status": _STATUS.get(status, status),
                "tables": dict(row["tables"] or []),
                "params": json.loads(row["params"] or "{}"),
            }
        )
    return {
        "captures": str(summary.captures),
        "counts": _counts(summary),
        "labels": _label_counts(summary)[0],
        "unlabelled": _label_counts(summary)[1],
        "recordings": recordings,
    }


@app.command()
def ingest(
    dataset: Annotated[
        Path,
        typer.Argument(
            help="Dataset directory (DATASET/<label>/<logs> or a manifest), or one log."
        ),
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="Captures directory to write.")],
    topic: Annotated[
        list[str] | None,
        typer.Option("--topic", help="MODALITY=TOPIC, e.g. ft=/foot/ft (repeatable)."),
    ] = None,
    keep_going: Annotated[
        bool, typer.Option("--keep-going", help="Ingest the other recordings when one fails.")
    ] = False,
    force: Annotated[
        bool, typer.Option("--force", help="Redo recordings whose source hash is unchanged.")
    ] = False,
    ros_distro: Annotated[
        str | None,
        typer.Option(
            "--ros-distro",
            help="ROS 2 typestore for files that store no message definitions [default: humble].",
        ),
    ] = None,
    label_from: Annotated[
        str | None,
        typer.Option(
            "--label-from",
            help="Label from the path under DATASET: {label} one level, {_} any level, "
            "* within a level, ** any levels; e.g. '{_}/{label}/{_}' (default: the first level).",
        ),
    ] = None,
    jobs: Annotated[
        int | None,
        typer.Option("--jobs", help="Recordings ingested in parallel [default: all cores]."),
    ] = None,
    scheduler: Annotated[str | None, typer.Option("--scheduler", help=SCHEDULER_HELP)] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the summary as JSON on stdout.")
    ] = False,
) -> None:
    """Read ROS1 bags, ROS2 bags (sqlite3 / MCAP), raw MCAP and Parquet into canonical tables.

    Writes one Parquet table per modality and recording under OUTPUT/<modality>/ and
    OUTPUT/recordings.parquet with per-topic message counts checked against each file's index.
    """
    from terrainctl.io.dataset import parse_topic_overrides
    from terrainctl.io.logs.routing import TOPIC_MODALITIES
    from terrainctl.stages.ingest import ingest as run_ingest

    overrides = parse_topic_overrides(topic or [], TOPIC_MODALITIES)
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn())  # fmt: skip
    with (
        executor_for(jobs, scheduler) as executor,
        Progress(*columns, console=err, transient=True, disable=not err.is_terminal) as bars,
    ):
        summary = run_ingest(
            dataset, output, topic_overrides=overrides, keep_going=keep_going, force=force,
            ros_distro=ros_distro, progress=_RichProgress(bars), label_from=label_from,
            executor=executor,
        )  # fmt: skip
    if as_json:
        sys.stdout.write(json.dumps(_json_summary(summary), indent=2, sort_keys=True) + "\n")
    else:
        out.print(_summary_table(summary))
        n = _counts(summary)
        out.print(f"{n['ingested']} ingested, {n['unchanged']} unchanged, {n['failed']} failed")
        found, unlabelled = _label_counts(summary)
        labels = ", ".join(f"{k} {v}" for k, v in found.items()) or "none"
        missing = f"; {unlabelled} without a label" if unlabelled else ""
        out.print(f"labels (recordings): {escape(labels)}{missing}", highlight=False)
    if summary.stale_removed:
        err.print(f"removed {summary.stale_removed} temporary file(s) a killed run left")
    for row in summary.failed:
        error_line(row["error"])
    if summary.internal:
        raise typer.Exit(InternalError.exit_code)
    if summary.failed:
        raise typer.Exit(1)


def error_line(text: str) -> None:
    """``error: TEXT`` on stderr, TEXT printed literally (paths may hold ``[...]``)."""
    err.print(f"[red]error:[/red] {escape(text)}", highlight=False, soft_wrap=True)


def report_skipped(skipped: list[dict[str, str]]) -> None:
    """The recordings a --keep-going run went on without, one line each on stderr."""
    for s in skipped:
        line = f"skipped {s['source']}, which failed to ingest: {s['error']}"
        err.print(f"[yellow]{escape(line)}[/yellow]", highlight=False, soft_wrap=True)


def synth_dataset(
    out_dir: Annotated[
        Path, typer.Argument(help="Folder to write the log files and manifest.toml into.")
    ],
    preset: Annotated[str, typer.Option("--preset", help="Which simulated world to record.")],
    seed: Annotated[int, typer.Option("--seed", help="Random seed (same seed → same bytes).")] = 0,
    scale: Annotated[
        str,
        typer.Option("--scale", help="small (seconds, a few MB) or paper (the papers' counts)."),
    ] = "small",
    fmt: Annotated[
        str, typer.Option("--format", help="mcap (ROS2), db3 (rosbag2 sqlite3) or bag1.")
    ] = "mcap",
    cycles_per_run: Annotated[
        int | None,
        typer.Option(
            "--cycles-per-run", help="bounce5: gait cycles per run (default: the scale's)."
        ),
    ] = None,
    runs: Annotated[
        int | None,
        typer.Option("--runs", help="bounce5: runs per terrain and gait (default: the scale's)."),
    ] = None,
    jobs: Annotated[
        int | None,
        typer.Option(
            "--jobs", help="walas12: recordings built in parallel, same bytes [default: all cores]."
        ),
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the summary as JSON on stdout.")
    ] = False,
) -> None:
    """Record a preset of the simulated robot world as ordinary ROS log files plus a manifest.

    The files go through `terrainctl ingest` like real data.
    """
    from terrainctl.stages.synth_dataset import synth_dataset as run_synth

    columns = (TextColumn("{task.description}"), MofNCompleteColumn(), TimeElapsedColumn())
    with (
        executor_for(jobs, None) as executor,
        Progress(*columns, console=err, transient=True, disable=not err.is_terminal) as bars,
    ):
        task = bars.add_task(f"recording {preset}", total=None)
        summary = run_synth(
            out_dir, preset=preset, seed=seed, scale=scale, fmt=fmt,
            on_recording=lambda rec, path: bars.advance(task),
            cycles_per_run=cycles_per_run, runs=runs, executor=executor,
        )  # fmt: skip
    if as_json:
        doc = {"out": str(out_dir), "preset": preset, "seed": seed, "scale": scale,
               "format": fmt, "files": summary.files}  # fmt: skip
        sys.stdout.write(json.dumps(doc, indent=2, sort_keys=True) + "\n")
        return
    table = Table(title=escape(f"synth-dataset {preset} → {out_dir}"), title_justify="left")
    for column in ("label", "split", "recordings", "messages"):
        table.add_column(
            column, justify="right" if column in {"recordings", "messages"} else "left"
        )
    groups: dict[tuple[str, str], list[int]] = {}
    for entry in summary.files:
        key = (str(entry["label"]), str(entry["split"] or ""))
        groups.setdefault(key, []).append(int(str(entry["messages"])))
    for (label, split), counts in sorted(groups.items()):
        table.add_row(label, split, str(len(counts)), str(sum(counts)))
    out.print(table)
    out.print(escape(f"{len(summary.files)} recordings, manifest: {summary.manifest}"))


app.command("synth-dataset")(synth_dataset)


@app.command()
def features(
    source: Annotated[
        Path,
        typer.Argument(help="Captures folder from `ingest`, or a raw dataset (ingested first)."),
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="Folder for the feature tables.")],
    extractor: Annotated[
        list[str] | None,
        typer.Option("--extractor", help="Extractor to run (repeatable; default: by modality)."),
    ] = None,
    modality: Annotated[
        list[str] | None,
        typer.Option(
            "--modality",
            help="Signal to read: ft, imu or joints (repeatable or comma list); tables "
            "<extractor>@<modality>.parquet.",
        ),
    ] = None,
    window: Annotated[
        float | None,
        typer.Option("--window", help="Cut signals into windows of SECONDS (native rate).", min=0),
    ] = None,
    hop: Annotated[
        float | None,
        typer.Option("--hop", help="Seconds between window starts (default: --window).", min=0),
    ] = None,
    config: Annotated[
        Path | None, typer.Option("--config", help="features.toml with per-extractor parameters.")
    ] = None,
    jobs: Annotated[int, typer.Option("--jobs", help="Recordings processed in parallel.")] = 1,
    scheduler: Annotated[str | None, typer.Option("--scheduler", help=SCHEDULER_HELP)] = None,
    keep_going: KeepGoingRaw = False,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the summary as JSON on stdout.")
    ] = False,
) -> None:
    """Compute features: one Parquet table per extractor (and modality), one row per sample.

    Without --extractor, each capture modality gets its default extractor (ft:
    tactile-stats+fft, imu / joints: signal-window, depth: depth-quadtree, ...). See README
    for every extractor.
    """
    from terrainctl.stages.features import ensure_captures, extract_features, load_params

    if (window is not None and window <= 0) or (hop is not None and hop <= 0):
        raise typer.BadParameter("--window and --hop must be positive seconds")
    modalities = [m.strip() for m in ",".join(modality or []).split(",") if m.strip()] or None
    params = load_params(config)
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn())  # fmt: skip
    with (
        executor_for(jobs, scheduler) as executor,
        Progress(*columns, console=err, transient=True, disable=not err.is_terminal) as bars,
    ):
        task = bars.add_task("features", total=None)
        captures = ensure_captures(source, output, keep_going=keep_going, executor=executor)

        def show(name: str, n: int) -> None:
            bars.update(task, description=f"{name} over {n} recordings", total=n, completed=0)

        summaries = extract_features(
            captures, output, extractors=extractor, params=params, modalities=modalities,
            window_s=window, hop_s=hop, on_extractor=show, executor=executor,
            on_recording=lambda: bars.advance(task),
        )  # fmt: skip
    if summaries:
        report_skipped(summaries[0].skipped)
    if as_json:
        doc = [{"extractor": s.name, "path": str(s.path), "recordings": s.recordings,
                "samples": s.samples, "features": s.features, "dropped": dict(s.dropped),
                "skipped": s.skipped}
               for s in summaries]  # fmt: skip
        sys.stdout.write(json.dumps(doc, indent=2, sort_keys=True) + "\n")
        return
    table = Table(title=escape(f"features → {output}"), title_justify="left")
    for column in ("extractor", "recordings", "samples", "features", "dropped"):
        table.add_column(column, justify="left" if column in {"extractor", "dropped"} else "right")
    for s in summaries:
        dropped = ", ".join(f"{k}: {v}" for k, v in sorted(s.dropped.items())) or "-"
        table.add_row(s.name, str(s.recordings), str(s.samples), str(s.features), dropped)
    out.print(table)


def json_out(doc: Any) -> None:
    """A --json document on stdout (sorted keys, so diffs of two runs are meaningful)."""
    sys.stdout.write(json.dumps(doc, indent=2, sort_keys=True) + "\n")


# the commands of the other cli modules register themselves on `app`; import order is
# the order of `terrainctl --help`
from terrainctl.cli import learn as _learn  # noqa: E402, I001
from terrainctl.cli import fuse as _fuse  # noqa: E402
from terrainctl.cli import control as _control  # noqa: E402
from terrainctl.cli import simulate as _simulate  # noqa: E402

__all__ = [
    "_control", "_fuse", "_learn", "_simulate", "app", "error_line", "json_out", "main",
    "report_skipped",
]  # fmt: skip


def main() -> None:
    """Console-script entry point: TerrainctlError → one line on stderr and its exit code.

    Any other exception is an internal error: one line naming its type, exit code 70
    (``TERRAINCTL_TRACEBACK=1`` shows the traceback instead).
    """
    import os

    try:
        app()
    except IngestFailuresError as error:
        for line in error.lines:
            error_line(line)
        error_line(str(error))
        sys.exit(error.exit_code)
    except TerrainctlError as error:
        error_line(str(error))
        sys.exit(error.exit_code)
    except Exception as error:  # a bug: still one line and a distinct exit code
        if os.environ.get("TERRAINCTL_TRACEBACK"):
            raise
        text = str(error).strip().splitlines()[0] if str(error).strip() else ""
        error_line(
            f"internal error ({type(error).__name__}: {text}); please report it "
            "(TERRAINCTL_TRACEBACK=1 shows the traceback)"
        )
        sys.exit(InternalError.exit_code)
