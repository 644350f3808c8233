"""``ingest``, ``synth-dataset`` and ``features``: the commands that write data folders.

They share one convention: ``-o/--output`` is what they write; ``--force`` redoes what is
up to date (a re-run otherwise keeps it); ``--keep-going`` goes on without the recordings
that fail; ``--jobs N`` processes recordings in N processes (``--scheduler``: on Dask);
``--json`` prints the summary as JSON on stdout instead of a table.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from terrainctl.cli.app import (
    SCHEDULER_HELP,
    AsJson,
    KeepGoingRaw,
    app,
    deprecated,
    err,
    error_line,
    executor_for,
    json_out,
    out,
    report_skipped,
)
from terrainctl.errors import InternalError
from terrainctl.synthetic import PRESET_HELP

if TYPE_CHECKING:
    from terrainctl.stages.features import ExtractorSummary
    from terrainctl.stages.ingest import IngestSummary
    from terrainctl.stages.synth_dataset import SynthSummary

# the CLI's word for a recording whose content is unchanged since the last ingest
_STATUS = {"skipped": "unchanged"}
_BARS = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())

Scheduler = Annotated[str | None, typer.Option("--scheduler", help=SCHEDULER_HELP)]


def _bars(*columns: Any) -> Progress:
    """Progress bars on stderr, drawn only on a terminal and cleared when done."""
    return Progress(*(columns or _BARS), console=err, transient=True, disable=not err.is_terminal)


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


# ----------------------------------------------------------------------------- ingest


def _ingest_table(summary: IngestSummary) -> Table:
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


def _counts(summary: IngestSummary) -> dict[str, int]:
    """Recordings per status, in the CLI's words (ingested, unchanged, failed)."""
    return {_STATUS.get(k, k): n for k, n in summary.counts().items()}


def _label_counts(summary: IngestSummary) -> tuple[dict[str, int], int]:
    """Recordings per label found (failed ones included), and how many have no label."""
    found: dict[str, int] = {}
    for row in summary.recordings:
        if row["label"]:
            found[row["label"]] = found.get(row["label"], 0) + 1
    return dict(sorted(found.items())), sum(1 for r in summary.recordings if not r["label"])


def _ingest_json(summary: IngestSummary) -> dict[str, Any]:
    recordings = []
    for row in summary.recordings:
        status = summary.status[row["recording_id"]]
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


def _print_ingest(summary: IngestSummary) -> None:
    out.print(_ingest_table(summary))
    n = _counts(summary)
    out.print(f"{n['ingested']} ingested, {n['unchanged']} unchanged, {n['failed']} failed")
    found, unlabelled = _label_counts(summary)
    labels = ", ".join(f"{k} {v}" for k, v in found.items()) or "none"
    missing = f"; {unlabelled} without a label" if unlabelled else ""
    out.print(f"labels (recordings): {escape(labels)}{missing}", highlight=False)


def _ingest_exit(summary: IngestSummary) -> None:
    """The failures on stderr, one line each; exit 70 for a bug, 1 for failed recordings."""
    if summary.stale_removed:
        err.print(f"removed {summary.stale_removed} temporary file(s) a killed run left")
    for row in summary.failed:
        error_line(row["error"])
    if summary.internal:
        raise typer.Exit(InternalError.exit_code)
    if summary.failed:
        raise typer.Exit(1)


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
        bool,
        typer.Option(
            "--force", help="Redo what is up to date: recordings whose source hash is unchanged."
        ),
    ] = False,
    ros_distro: Annotated[
        str | None,
        typer.Option(
            "--ros-distro",
            help="ROS 2 typestore for files that store no message definitions \\[default: humble].",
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
        typer.Option("--jobs", help="Recordings ingested in parallel \\[default: all cores]."),
    ] = None,
    scheduler: Scheduler = None,
    as_json: AsJson = False,
) -> None:
    """Read ROS1 bags, ROS2 bags (sqlite3 / MCAP), raw MCAP and Parquet into canonical tables.

    Writes one Parquet table per modality and recording under OUTPUT/<modality>/ and
    OUTPUT/recordings.parquet with per-topic message counts checked against each file's index.
    """
    from terrainctl.io.dataset import hash_ahead, parse_topic_overrides

    hash_ahead(dataset)  # one log: its sha256 overlaps the imports below (numpy, pyarrow)
    from terrainctl.io.logs.routing import TOPIC_MODALITIES
    from terrainctl.stages.ingest import ingest as run_ingest

    overrides = parse_topic_overrides(topic or [], TOPIC_MODALITIES)
    with executor_for(jobs, scheduler) as executor, _bars() as bars:
        summary = run_ingest(
            dataset, output, topic_overrides=overrides, keep_going=keep_going, force=force,
            ros_distro=ros_distro, progress=_RichProgress(bars), label_from=label_from,
            executor=executor,
        )  # fmt: skip
    if as_json:
        json_out(_ingest_json(summary))
    else:
        _print_ingest(summary)
    _ingest_exit(summary)


# ---------------------------------------------------------------------- synth-dataset

_PRESET_LIST = "\n".join(f"  [bold]{name}[/bold]: {escape(text)}"
                         for name, text in sorted(PRESET_HELP.items()))  # fmt: skip
_SYNTH_HELP = (
    "Record a preset of the simulated robot world as ordinary ROS log files plus a "
    f"manifest.\n\nThe files go through `terrainctl ingest` like real data. Presets:\n\n"
    f"{_PRESET_LIST}"
)


def _print_synth(summary: SynthSummary) -> None:
    title = f"synth-dataset {summary.preset} → {summary.out}"
    table = Table(title=escape(title), title_justify="left")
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
    kept = " (up to date, kept: --force records them again)" if summary.unchanged else ""
    out.print(escape(f"{len(summary.files)} recordings{kept}, manifest: {summary.manifest}"))


def _synth_output(output: Path | None, extra: list[str]) -> Path:
    """``-o OUT_DIR``, or OUT_DIR as an argument (the form before -o; deprecated)."""
    if len(extra) > 1 or (extra and output is not None):
        raise typer.BadParameter(f"unexpected extra argument {extra[-1]!r}; give only -o OUT_DIR")
    if extra:
        deprecated("OUT_DIR as an argument", f"-o {extra[0]}")
        return Path(extra[0])
    if output is None:
        raise typer.BadParameter("missing: the folder to write", param_hint="'-o' / '--output'")
    return output


@app.command("synth-dataset", help=_SYNTH_HELP, context_settings={"allow_extra_args": True})
def synth_dataset(
    ctx: typer.Context,
    preset: Annotated[
        str, typer.Option("--preset", help="Which simulated world to record (listed above).")
    ],
    output: Annotated[
        Path | None,
        typer.Option(
            "-o",
            "--output",
            help="Folder to write the log files and manifest.toml into (required).",
        ),
    ] = None,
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
    force: Annotated[
        bool,
        typer.Option(
            "--force",
            help="Redo what is up to date: a folder this preset, seed, scale and format "
            "(and options) already wrote with this terrainctl version.",
        ),
    ] = False,
    jobs: Annotated[
        int, typer.Option("--jobs", help="Recordings made in parallel (same bytes).")
    ] = 1,
    scheduler: Scheduler = None,
    as_json: AsJson = False,
) -> None:
    from terrainctl.stages.synth_dataset import synth_dataset as run_synth

    target = _synth_output(output, ctx.args)
    progress = (TextColumn("{task.description}"), MofNCompleteColumn(), TimeElapsedColumn())
    with executor_for(jobs, scheduler) as executor, _bars(*progress) as bars:
        task = bars.add_task(f"recording {preset}", total=None)
        summary = run_synth(
            target, preset=preset, seed=seed, scale=scale, fmt=fmt,
            on_recording=lambda rec, path: bars.advance(task),
            cycles_per_run=cycles_per_run, runs=runs, force=force, executor=executor,
        )  # fmt: skip
    if as_json:
        json_out({"out": str(target), "preset": preset, "seed": seed, "scale": scale,
                  "format": fmt, "files": summary.files,
                  "status": "unchanged" if summary.unchanged else "written"})  # fmt: skip
    else:
        _print_synth(summary)


# --------------------------------------------------------------------------- features


def _features_json(summaries: list[ExtractorSummary]) -> list[dict[str, Any]]:
    return [{"extractor": s.name, "path": str(s.path), "recordings": s.recordings,
             "samples": s.samples, "features": s.features, "dropped": dict(s.dropped),
             "skipped": s.skipped, "status": "unchanged" if s.unchanged else "written"}
            for s in summaries]  # fmt: skip


def _print_features(summaries: list[ExtractorSummary], output: Path) -> None:
    table = Table(title=escape(f"features → {output}"), title_justify="left")
    for column in ("extractor", "recordings", "samples", "features", "dropped", "status"):
        table.add_column(column, justify="right" if column in {"recordings", "samples",
                                                               "features"} else "left")  # fmt: skip
    for s in summaries:
        dropped = ", ".join(f"{k}: {v}" for k, v in sorted(s.dropped.items())) or "-"
        status = "unchanged" if s.unchanged else "written"
        table.add_row(s.name, str(s.recordings), str(s.samples), str(s.features), dropped,
                      status, style="dim" if s.unchanged else "")  # fmt: skip
    out.print(table)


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
    force: Annotated[
        bool,
        typer.Option(
            "--force",
            help="Redo what is up to date: tables made by the same extractor version and "
            "parameters from the same captures.",
        ),
    ] = False,
    jobs: Annotated[int, typer.Option("--jobs", help="Recordings processed in parallel.")] = 1,
    scheduler: Scheduler = None,
    keep_going: KeepGoingRaw = False,
    as_json: AsJson = False,
) -> None:
    """Compute features: one Parquet table per extractor (and modality), one row per sample.

    Without --extractor, each capture modality gets its default extractor (ft:
    tactile-stats+fft, imu / joints: signal-window, depth: depth-quadtree, ...). See README
    for every extractor. A raw dataset is ingested into OUTPUT/.terrainctl-cache/captures.
    """
    from terrainctl.io.cache import cache_dir
    from terrainctl.stages._inputs import captures_of
    from terrainctl.stages.features import extract_features, load_params

    if (window is not None and window <= 0) or (hop is not None and hop <= 0):
        raise typer.BadParameter("--window and --hop must be positive seconds")
    modalities = [m.strip() for m in ",".join(modality or []).split(",") if m.strip()] or None
    params = load_params(config)
    with executor_for(jobs, scheduler) as executor, _bars() as bars:
        task = bars.add_task("features", total=None)
        captures = captures_of(source, cache_dir(output), keep_going=keep_going,
                               executor=executor)  # fmt: skip

        def show(name: str, n: int) -> None:
            bars.update(task, description=f"{name} over {n} recordings", total=n, completed=0)

        summaries = extract_features(
            captures, output, extractors=extractor, params=params, modalities=modalities,
            window_s=window, hop_s=hop, on_extractor=show, executor=executor,
            on_recording=lambda: bars.advance(task), reuse=not force,
        )  # fmt: skip
    if summaries:
        report_skipped(summaries[0].skipped)
    if as_json:
        json_out(_features_json(summaries))
    else:
        _print_features(summaries, output)
