"""``train`` and ``evaluate``: parse, call one library function, print."""

from __future__ import annotations

import copy
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from terrainctl.cli import _flags
from terrainctl.cli.app import (
    ForceCache,
    KeepGoingRaw,
    app,
    deprecated,
    err,
    executor_for,
    json_out,
    out,
    report_skipped,
)
from terrainctl.errors import ConfigError, QualityGateError, TerrainctlError

if TYPE_CHECKING:
    from terrainctl.stages.evaluate import Report
    from terrainctl.stages.train import ModelCard, TrainOptions, TrainResult

# the same help for the options train, evaluate and fuse share
JSON_HELP = "Print the {} as JSON on stdout."
JOBS_HELP = "Fits run in parallel (default: all cores; threads under 2,000 rows)."
OUTPUT_HELP = "{} to write (an existing file is replaced)."
# the core's words for a value at fault (an error's ``param``) → train's option for it
TRAIN_OPTIONS = {
    "cross-validation protocol": "--cv",
    "model name": "--model",
    "model": "--model",
    "scaler": "--scaler",
    "grid search": "--search",
    "grid parameter": "--grid",
    "leakage audit": "--leakage-audit",
    "repeats": "--repeat",
    "test size": "--test-size",
    "repeated splits": "--repeat",
}
# ... and the fix train adds to the core's line
TRAIN_FIXES = {
    "grouped cross-validation": "record more runs, leave such classes out with "
    "--drop-small-classes, or use --cv split / --cv stratified",
    "model name": "or auto (the best of a grouped-CV portfolio)",
    "model": "try another --model or --grid",
    "repeated splits": "lower --test-size, record more runs, or use --cv stratified",
}


@contextmanager
def fixes(hints: dict[str, str]) -> Iterator[None]:
    """Within the block, an error whose ``param`` is in ``hints`` gets that fix appended
    (``...; record more runs``), its ``param`` kept for ``_flags.options`` to spell."""
    try:
        yield
    except TerrainctlError as error:
        if error.param not in hints:
            raise
        hinted = copy.copy(error)
        hinted.args = (f"{error}; {hints[error.param]}", *error.args[1:])
        raise hinted from None


def _value(text: str) -> Any:
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return {"true": True, "false": False, "none": None}.get(text.lower(), text)


def parse_grid(values: list[str] | None) -> dict[str, list[Any]] | None:
    """``["C=1,10", "gamma=0.1"]`` → ``{"C": [1, 10], "gamma": [0.1]}``; ``["none"]`` → ``{}``."""
    if not values:
        return None
    if values == ["none"]:
        return {}
    grid: dict[str, list[Any]] = {}
    for item in values:
        key, sep, rest = item.partition("=")
        if not sep or not key.strip() or not rest.strip():
            msg = f"--grid {item!r}: expected NAME=V1,V2,... (or --grid none for no search)"
            raise ConfigError(msg)
        grid[key.strip()] = [_value(v.strip()) for v in rest.split(",") if v.strip()]
    return grid


# the options of `train`
_TrainSources = Annotated[
    list[Path],
    typer.Argument(
        help="Feature table(s) (joined on sample_id), a features folder, captures or a raw dataset."
    ),
]
_TrainOutput = Annotated[
    Path, typer.Option("-o", "--output", help=OUTPUT_HELP.format("Model file (.skops)"))
]
_TrainModel = Annotated[
    str,
    typer.Option(
        "--model", help="Model name (see README), or auto: the best of a grouped-CV portfolio."
    ),
]
_TrainExtractor = Annotated[
    list[str] | None,
    typer.Option("--extractor", help="Table of a features folder / extractor to run on a dataset."),
]
_TrainGrid = Annotated[
    list[str] | None,
    typer.Option(
        "--grid", help="NAME=V1,V2 overriding the default grid (repeatable); none: no search."
    ),
]
_TrainCv = Annotated[
    str,
    typer.Option("--cv", help="grouped (by run/recording), stratified (window level) or split."),
]
_TrainFolds = Annotated[int, typer.Option("--folds", help="Cross-validation folds.")]
_TrainScaler = Annotated[str, typer.Option("--scaler", help="minmax ([0, 1]) or standard.")]
_TrainSeed = Annotated[
    int, typer.Option("--seed", help="Random seed (same seed → same model bytes).")
]
_TrainLeakageAudit = Annotated[
    bool,
    typer.Option("--leakage-audit", help="Also score stratified folds; report the difference."),
]
_TrainJobs = Annotated[
    int | None,
    typer.Option(
        "--jobs",
        help=JOBS_HELP,
        show_default=False,
    ),
]
_TrainSearch = Annotated[
    str,
    typer.Option(
        "--search", help="fast (coarse-to-fine over the grid) or full (every grid point)."
    ),
]
_TrainOofProbs = Annotated[
    Path | None,
    typer.Option(
        "--oof-probs", help="Write the chosen model's out-of-fold probabilities (for fuse)."
    ),
]
_TrainDropSmallClasses = Annotated[
    bool,
    typer.Option(
        "--drop-small-classes",
        help="Leave out classes with one group (run), which grouped CV cannot score.",
    ),
]
_TrainScheduler = Annotated[
    str | None,
    typer.Option(
        "--scheduler",
        help="Fit the folds on Dask (joblib's dask backend): tcp://HOST:PORT or local:N "
        "\\[env: TERRAINCTL_SCHEDULER].",
    ),
]
_TrainRepeat = Annotated[
    int, typer.Option("--repeat", help="Also score N random train/test splits (seed 001: 50).")
]
_TrainTestSize = Annotated[float, typer.Option("--test-size", help="Test share of --repeat.")]
_TrainRepeatCycles = Annotated[
    int,
    typer.Option(
        "--repeat-cycles",
        help="--repeat also scores one decision per k consecutive test samples (product).",
    ),
]
_TrainCycles = Annotated[
    int | None,
    typer.Option("--cycles", hidden=True, help="Old name of --repeat-cycles."),
]
_TrainLabelWith = Annotated[
    str | None,
    typer.Option("--label-with", help="Manifest param joined to the label, e.g. gait."),
]
_TrainCaptures = Annotated[
    Path | None, typer.Option("--captures", help="Captures holding the --label-with params.")
]
_TrainAsJson = Annotated[bool, typer.Option("--json", help=JSON_HELP.format("model card"))]


@app.command()
def train(
    sources: _TrainSources,
    output: _TrainOutput,
    model: _TrainModel = "svm-rbf",
    extractor: _TrainExtractor = None,
    grid: _TrainGrid = None,
    cv: _TrainCv = "grouped",
    folds: _TrainFolds = 5,
    scaler: _TrainScaler = "minmax",
    seed: _TrainSeed = 0,
    leakage_audit: _TrainLeakageAudit = False,
    jobs: _TrainJobs = None,
    search: _TrainSearch = "fast",
    oof_probs: _TrainOofProbs = None,
    drop_small_classes: _TrainDropSmallClasses = False,
    scheduler: _TrainScheduler = None,
    repeat: _TrainRepeat = 0,
    test_size: _TrainTestSize = 0.5,
    repeat_cycles: _TrainRepeatCycles = 1,
    cycles: _TrainCycles = None,
    label_with: _TrainLabelWith = None,
    captures: _TrainCaptures = None,
    keep_going: KeepGoingRaw = False,
    force: ForceCache = False,
    as_json: _TrainAsJson = False,
) -> None:
    """Fit a classifier with cross-validated hyper-parameters; write MODEL.skops + MODEL.card.json.

    The final model is fit on the train split (when the table has one), cross-validated
    with folds grouped by run so that windows of one run never sit on both sides.
    """
    from terrainctl.stages.train import TrainOptions

    if folds < 2:
        msg = f"--folds {folds}: cross-validation needs at least 2 folds"
        raise ConfigError(msg)
    _check_jobs(jobs)
    if cycles is not None:
        deprecated("train --cycles", "--repeat-cycles")
        repeat_cycles = cycles
    _check_cycles("--cycles" if cycles is not None else "--repeat-cycles", repeat_cycles)
    options = TrainOptions(
        model=model, extractors=extractor, scaler=scaler, cv=cv, folds=folds, seed=seed,
        grid=parse_grid(grid), search=search, leakage_audit=leakage_audit, jobs=jobs,
        repeat=repeat, test_size=test_size, repeat_cycles=repeat_cycles,
        label_with=label_with, captures=captures, keep_going=keep_going, oof_probs=oof_probs,
        drop_small=drop_small_classes, force=force,
    )  # fmt: skip
    result = _run_train(sources, output, options, scheduler)
    report_skipped(result.card.skipped_recordings)
    if as_json:
        json_out(result.card.to_json())
        return
    out.print(_card_table(result))


def _check_cycles(flag: str, k: int) -> None:
    if k < 1:
        msg = f"{flag} {k}: give 1 or more (1: one decision per sample)"
        raise ConfigError(msg)


def _check_jobs(jobs: int | None) -> None:
    if jobs is not None and jobs < 1:
        msg = f"--jobs {jobs}: give 1 or more (default: all {os.cpu_count()} cores)"
        raise ConfigError(msg)


def _run_train(
    sources: list[Path], output: Path, options: TrainOptions, scheduler: str | None
) -> TrainResult:
    """``stages.train.train`` on the ``--jobs`` / ``--scheduler`` executor, with progress
    bars on stderr (a terminal only)."""
    from terrainctl.execution import joblib_on
    from terrainctl.stages.train import TrainProgress
    from terrainctl.stages.train import train as run_train

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn())  # fmt: skip
    with (
        executor_for(1, scheduler) as executor,
        joblib_on(executor, options.jobs) as n_jobs,
        Progress(*columns, console=err, transient=True, disable=not err.is_terminal) as bars,
        _flags.options(TRAIN_OPTIONS),
        fixes(TRAIN_FIXES),
    ):
        task = bars.add_task(f"{options.model} grid", total=None)
        progress = TrainProgress(
            on_model=lambda name: bars.update(task, description=f"auto: {name}", completed=0),
            on_candidate=lambda i, n: bars.update(task, completed=i, total=n),
            on_split=lambda i, n: bars.update(task, description="repeats", completed=i, total=n),
        )
        return run_train(sources, output, replace(options, jobs=n_jobs), progress)


def _card_table(result: TrainResult) -> Table:
    """The model card as the table ``train`` prints: one row per part of the card."""
    card = result.card
    table = Table(
        title=escape(f"train {card.model} → {result.model}"),
        title_justify="left",
        show_header=False,
    )
    table.add_column("what")
    table.add_column("value", overflow="fold")
    for what, value in (
        *_training_rows(card), *_search_rows(card), *_score_rows(card),
        ("fit time", f"{card.fit_time_s:.2f} s"), ("card", escape(str(result.card_path))),
    ):  # fmt: skip
        table.add_row(what, value)
    return table


def _training_rows(card: ModelCard) -> list[tuple[str, str]]:
    """What the model was fit on: dropped classes, samples, features."""
    rows = []
    training = card.training
    if training.dropped_classes:
        dropped = training.dropped_classes
        rows.append((
            "dropped classes",
            f"{len(dropped)} with one group: "
            + ", ".join(f"{c} ({n} rows)" for c, n in dropped.items()),
        ))  # fmt: skip
    rows.append((
        "samples",
        f"{training.n_samples} ({training.fit_on}), "
        f"{len(card.classes)} classes, {training.n_groups} groups",
    ))  # fmt: skip
    rows.append((
        "features",
        f"{len(card.features.names)} from "
        + " + ".join(t.extractor for t in card.features.tables),
    ))  # fmt: skip
    return rows


def _search_rows(card: ModelCard) -> list[tuple[str, str]]:
    """How the model and its hyper-parameters were chosen: auto, the grid, the CV score."""
    rows = []
    if card.auto is not None:
        for row in card.auto.candidates:
            mark = " ← chosen" if row.model == card.auto.chosen else ""
            rows.append((
                f"auto: {row.model}",
                row.error
                if row.error is not None
                else f"CV {row.mean:.4f} ± {row.std:.4f}, {row.n_candidates} "
                f"candidates, {row.time_s:.1f} s{mark}",
            ))  # fmt: skip
    grid = card.grid
    searched = f" ({grid.search} search of {grid.n_points})" if grid.n_points > 1 else ""
    if grid.fallback:
        rows.append((
            "fallback grid",
            f"{json.dumps(grid.fallback['space'])}: the default grid fits nowhere "
            f"({grid.fallback['reason']})",
        ))  # fmt: skip
    rows.append((
        "grid",
        f"{len(grid.results)} candidates{searched}; chosen "
        + (json.dumps(card.params) if card.params else "defaults"),
    ))  # fmt: skip
    cv = card.cv
    rows.append((f"CV {cv['protocol']} ({cv['n_folds']} folds)",
                 f"accuracy {cv['mean']:.4f} ± {cv['std']:.4f}"))  # fmt: skip
    return rows


def _score_rows(card: ModelCard) -> list[tuple[str, str]]:
    """The other scores: leakage audit, test split, random splits, out-of-fold table."""
    rows = []
    if card.leakage_audit:
        a = card.leakage_audit
        rows.append((
            "leakage audit",
            f"stratified {a['stratified']:.4f} − grouped "
            f"{a['grouped']:.4f} = {a['optimism']:+.4f} optimism",
        ))  # fmt: skip
    if card.test is not None:
        t = card.test
        rows.append((
            f"test split ({t.n_samples})",
            f"accuracy {t.accuracy:.4f}, macro "
            f"precision {t.macro_precision:.4f}, recall {t.macro_recall:.4f}",
        ))  # fmt: skip
    if card.repeats:
        r = card.repeats
        rates = ", ".join(
            f"{c} {'-' if v is None else f'{v:.3f}'}" for c, v in r["per_class"].items()
        )
        multi = (
            f"; {r['cycles']} cycles at once {r['total_cycles']:.4f}"
            if r.get("total_cycles") is not None
            else ""
        )
        rows.append((
            f"{r['repeats']} {r['protocol']} splits",
            f"mean rate {r['total']:.4f} ± {r['total_std']:.4f}{multi}; {rates}",
        ))  # fmt: skip
    if card.out_of_fold is not None:
        o = card.out_of_fold
        rows.append((
            "out-of-fold probs",
            f"{o.path} ({o.n_samples} rows, {o.protocol} {o.n_folds} folds, "
            f"accuracy {o.accuracy:.4f})",
        ))  # fmt: skip
    return rows


def confusion_table(report: Report) -> Table:
    """The confusion matrix, true classes down (numbered), predicted classes across."""
    scores = report.scores
    classes = scores.classes
    title = "confusion (rows true, columns predicted)"
    if report.in_sample:
        title += " · IN-SAMPLE (trained on these recordings)"
    table = Table(title=title, title_justify="left")
    table.add_column("true class")
    for k in range(len(classes)):
        table.add_column(str(k + 1), justify="right")
    table.add_column("recall", justify="right")
    for i, row in enumerate(scores.confusion):
        recall = scores.per_class[classes[i]]["recall"]
        cells = [
            f"[bold]{v}[/bold]" if j == i else (str(v) if v else "·") for j, v in enumerate(row)
        ]
        table.add_row(escape(f"{i + 1} {classes[i]}"), *cells, f"{recall:.2f}")
    precision = [
        f".{round(100 * scores.per_class[c]['precision']):02d}"
        if scores.per_class[c]["precision"] < 1
        else "1"
        for c in classes
    ]
    table.add_row("precision", *precision, "", style="dim")
    return table


# the options of `evaluate`
_EvaluateSources = Annotated[
    list[Path],
    typer.Argument(help="MODEL.skops FEATURES... (or a folder / dataset), or PROBS.parquet."),
]
_EvaluateSplit = Annotated[
    str,
    typer.Option("--split", help="Split to score: a split name, all, or auto (test if present)."),
]
_EvaluateMinAccuracy = Annotated[
    float | None, typer.Option("--min-accuracy", help="Fail below this accuracy.")
]
_EvaluateMinPrecision = Annotated[
    float | None, typer.Option("--min-precision", help="Fail below this macro precision.")
]
_EvaluateMinRecall = Annotated[
    float | None, typer.Option("--min-recall", help="Fail below this macro recall.")
]
_EvaluateBaseline = Annotated[
    Path | None,
    typer.Option("--baseline", help="Earlier `evaluate --json` report to compare with."),
]
_EvaluateMaxDrop = Annotated[
    float,
    typer.Option("--max-drop", help="Largest allowed drop of any macro score vs --baseline."),
]
_EvaluateOutput = Annotated[
    Path | None,
    typer.Option("-o", "--output", help=OUTPUT_HELP.format("Probability table scored (for fuse)")),
]
_EvaluateProbsOut = Annotated[
    Path | None, typer.Option("--probs-out", hidden=True, help="Old name of --output.")
]
_EvaluatePlot = Annotated[Path | None, typer.Option("--plot", help="Confusion-matrix heatmap PNG.")]
_EvaluateDecisionCycles = Annotated[
    int,
    typer.Option(
        "--decision-cycles",
        help="One decision per k consecutive samples of a recording (product).",
    ),
]
_EvaluateCycles = Annotated[
    int | None,
    typer.Option("--cycles", hidden=True, help="Old name of --decision-cycles."),
]
_EvaluateCollapse = Annotated[
    bool, typer.Option("--collapse", help="Score label/param classes by label alone.")
]
_EvaluateCaptures = Annotated[
    Path | None, typer.Option("--captures", help="Captures for a --label-with model.")
]
_EvaluateAsJson = Annotated[
    bool, typer.Option("--json", help=JSON_HELP.format("report (schema report)"))
]


@app.command()
def evaluate(
    sources: _EvaluateSources,
    split: _EvaluateSplit = "auto",
    min_accuracy: _EvaluateMinAccuracy = None,
    min_precision: _EvaluateMinPrecision = None,
    min_recall: _EvaluateMinRecall = None,
    baseline: _EvaluateBaseline = None,
    max_drop: _EvaluateMaxDrop = 0.0,
    output: _EvaluateOutput = None,
    probs_out: _EvaluateProbsOut = None,
    plot: _EvaluatePlot = None,
    decision_cycles: _EvaluateDecisionCycles = 1,
    cycles: _EvaluateCycles = None,
    collapse: _EvaluateCollapse = False,
    captures: _EvaluateCaptures = None,
    force: ForceCache = False,
    as_json: _EvaluateAsJson = False,
) -> None:
    """Confusion matrix, precision / recall / F1 and quality gates; exit 5 when a gate fails.

    The gate line says which threshold failed and by how much: this is what CI calls.
    """
    from terrainctl.stages.evaluate import evaluate as run_evaluate

    flag = "--decision-cycles"
    if cycles is not None:
        deprecated("evaluate --cycles", flag)
        decision_cycles, flag = cycles, "--cycles"
    if probs_out is not None:
        deprecated("evaluate --probs-out", "-o/--output")
        output = probs_out
    _check_cycles(flag, decision_cycles)
    with _flags.options({"window size": flag}):
        result = run_evaluate(
            sources,
            split=split,
            baseline=baseline,
            max_drop=max_drop,
            output=output,
            plot=plot,
            cycles=decision_cycles,
            collapse=collapse,
            captures=captures,
            force=force,
            minimums={
                "accuracy": min_accuracy,
                "macro_precision": min_precision,
                "macro_recall": min_recall,
            },
        )
    if as_json:
        json_out(result.report.to_json())
    else:
        _print_report(result.report)
    if result.failures:
        raise QualityGateError("; ".join(result.failures))


def _print_report(report: Report) -> None:
    """The confusion table, the scores' line, and a line for each caveat."""
    s = report.scores
    out.print(confusion_table(report))
    out.print(
        f"{report.source} · split {report.split} · {s.n_samples} samples: "
        f"accuracy {s.accuracy:.4f}, macro precision {s.macro_precision:.4f}, "
        f"recall {s.macro_recall:.4f}, F1 {s.macro_f1:.4f}, ECE {report.ece:.4f}",
        highlight=False,
    )
    if report.dropped_classes:
        left = ", ".join(f"{c} ({n})" for c, n in report.dropped_classes.items())
        out.print(escape(f"left out (the model was trained without them): {left}"),
                  highlight=False)  # fmt: skip
    if report.in_sample:
        out.print(
            f"[yellow]in-sample: {report.n_in_sample} of {s.n_samples} samples "
            "come from recordings the model was trained on (its card's "
            "training.recording_ids); not a held-out score[/yellow]"
        )
    if s.absent:
        out.print(escape(f"no test samples of: {', '.join(s.absent)} (left out of macro averages)"),
                  highlight=False)  # fmt: skip
    if report.pairing == "by-label":
        out.print("[yellow]paired by label: for reproducing tables only[/yellow]")
