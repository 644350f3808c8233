"""``train``, ``evaluate`` and ``fuse``: parse, call one library function, print."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from terrainctl.cli.app import (
    KeepGoingRaw,
    app,
    err,
    executor_for,
    json_out,
    out,
    report_skipped,
)
from terrainctl.errors import ConfigError, QualityGateError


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


@app.command()
def train(
    sources: Annotated[
        list[Path],
        typer.Argument(
            help="Feature table(s) (joined on sample_id), a features folder, "
            "captures or a raw dataset."
        ),
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="Model file to write (.skops).")],
    model: Annotated[
        str,
        typer.Option(
            "--model", help="Model name (see README), or auto: the best of a grouped-CV portfolio."
        ),
    ] = "svm-rbf",
    extractor: Annotated[
        list[str] | None,
        typer.Option(
            "--extractor", help="Table of a features folder / extractor to run on a dataset."
        ),
    ] = None,
    grid: Annotated[
        list[str] | None,
        typer.Option(
            "--grid", help="NAME=V1,V2 overriding the default grid (repeatable); none: no search."
        ),
    ] = None,
    cv: Annotated[
        str,
        typer.Option(
            "--cv", help="grouped (by run/recording), stratified (window level) or split."
        ),
    ] = "grouped",
    folds: Annotated[int, typer.Option("--folds", help="Cross-validation folds.")] = 5,
    scaler: Annotated[
        str, typer.Option("--scaler", help="minmax ([0, 1]) or standard.")
    ] = "minmax",
    seed: Annotated[
        int, typer.Option("--seed", help="Random seed (same seed → same model bytes).")
    ] = 0,
    leakage_audit: Annotated[
        bool,
        typer.Option("--leakage-audit", help="Also score stratified folds; report the difference."),
    ] = False,
    jobs: Annotated[
        int | None,
        typer.Option(
            "--jobs",
            help="Fits run in parallel (default: all cores; threads under 2,000 rows).",
            show_default=False,
        ),
    ] = None,
    search: Annotated[
        str,
        typer.Option(
            "--search", help="fast (coarse-to-fine over the grid) or full (every grid point)."
        ),
    ] = "fast",
    oof_probs: Annotated[
        Path | None,
        typer.Option(
            "--oof-probs", help="Write the chosen model's out-of-fold probabilities (for fuse)."
        ),
    ] = None,
    drop_small_classes: Annotated[
        bool,
        typer.Option(
            "--drop-small-classes",
            help="Leave out classes with one group (run), which grouped CV cannot score.",
        ),
    ] = False,
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler",
            help="Fit the folds on Dask (joblib's dask backend): tcp://HOST:PORT or local:N "
            "\\[env: TERRAINCTL_SCHEDULER].",
        ),
    ] = None,
    repeat: Annotated[
        int, typer.Option("--repeat", help="Also score N random train/test splits (seed 001: 50).")
    ] = 0,
    test_size: Annotated[float, typer.Option("--test-size", help="Test share of --repeat.")] = 0.5,
    cycles: Annotated[
        int, typer.Option("--cycles", help="--repeat also scores k consecutive samples at once.")
    ] = 1,
    label_with: Annotated[
        str | None,
        typer.Option("--label-with", help="Manifest param joined to the label, e.g. gait."),
    ] = None,
    captures: Annotated[
        Path | None, typer.Option("--captures", help="Captures holding the --label-with params.")
    ] = None,
    keep_going: KeepGoingRaw = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the model card as JSON.")] = False,
) -> None:
    """Fit a classifier with cross-validated hyper-parameters; write MODEL.skops + MODEL.card.json.

    The final model is fit on the train split (when the table has one), cross-validated
    with folds grouped by run so that windows of one run never sit on both sides.
    """
    import os

    from terrainctl.execution import joblib_on
    from terrainctl.stages.train import train as run_train

    if folds < 2:
        msg = f"--folds {folds}: cross-validation needs at least 2 folds"
        raise ConfigError(msg)
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
    )
    if jobs is not None and jobs < 1:
        msg = f"--jobs {jobs}: give 1 or more (default: all {os.cpu_count()} cores)"
        raise ConfigError(msg)
    with (
        executor_for(1, scheduler) as executor,
        joblib_on(executor, jobs) as n_jobs,
        Progress(*columns, console=err, transient=True, disable=not err.is_terminal) as bars,
    ):
        task = bars.add_task(f"{model} grid", total=None)
        summary = run_train(
            sources,
            output,
            model=model,
            extractors=extractor,
            scaler=scaler,
            cv=cv,
            folds=folds,
            seed=seed,
            grid=parse_grid(grid),
            leakage_audit=leakage_audit,
            jobs=n_jobs,
            search=search,
            oof_probs=oof_probs,
            drop_small=drop_small_classes,
            on_model=lambda name: bars.update(task, description=f"auto: {name}", completed=0),
            on_candidate=lambda i, n: bars.update(task, completed=i, total=n),
            repeat=repeat,
            test_size=test_size,
            label_with=label_with,
            captures=captures,
            cycles=cycles,
            keep_going=keep_going,
            on_split=lambda i, n: bars.update(task, description="repeats", completed=i, total=n),
        )
    card = summary.card
    skipped = {s["source"]: s for t in card["features"]["tables"]
               for s in t.get("skipped_recordings", [])}  # fmt: skip
    report_skipped(list(skipped.values()))
    if as_json:
        json_out(card)
        return
    table = Table(
        title=escape(f"train {card['model']} → {summary.model}"),
        title_justify="left",
        show_header=False,
    )
    table.add_column("what")
    table.add_column("value", overflow="fold")
    training = card["training"]
    if training.get("dropped_classes"):
        dropped = training["dropped_classes"]
        table.add_row(
            "dropped classes",
            f"{len(dropped)} with one group: "
            + ", ".join(f"{c} ({n} rows)" for c, n in dropped.items()),
        )
    table.add_row(
        "samples",
        f"{training['n_samples']} ({training['fit_on']}), "
        f"{len(card['classes'])} classes, {training['n_groups']} groups",
    )
    table.add_row(
        "features",
        f"{len(card['features']['names'])} from "
        + " + ".join(t["extractor"] for t in card["features"]["tables"]),
    )
    if card.get("auto"):
        for row in card["auto"]["candidates"]:
            mark = " ← chosen" if row["model"] == card["auto"]["chosen"] else ""
            table.add_row(
                f"auto: {row['model']}",
                row["error"]
                if "error" in row
                else f"CV {row['mean']:.4f} ± {row['std']:.4f}, {row['n_candidates']} "
                f"candidates, {row['time_s']:.1f} s{mark}",
            )
    grid_info = card["grid"]
    searched = (
        f" ({grid_info['search']} search of {grid_info['n_points']})"
        if grid_info.get("n_points", 0) > 1
        else ""
    )
    if grid_info.get("fallback"):
        table.add_row(
            "fallback grid",
            f"{json.dumps(grid_info['fallback']['space'])}: the default grid fits nowhere "
            f"({grid_info['fallback']['reason']})",
        )
    table.add_row(
        "grid",
        f"{len(grid_info['results'])} candidates{searched}; chosen "
        + (json.dumps(card["params"]) if card["params"] else "defaults"),
    )
    cvs = card["cv"]
    table.add_row(
        f"CV {cvs['protocol']} ({cvs['n_folds']} folds)",
        f"accuracy {cvs['mean']:.4f} ± {cvs['std']:.4f}",
    )
    if card["leakage_audit"]:
        a = card["leakage_audit"]
        table.add_row(
            "leakage audit",
            f"stratified {a['stratified']:.4f} − grouped "
            f"{a['grouped']:.4f} = {a['optimism']:+.4f} optimism",
        )
    if card["test"]:
        t = card["test"]
        table.add_row(
            f"test split ({t['n_samples']})",
            f"accuracy {t['accuracy']:.4f}, macro "
            f"precision {t['macro_precision']:.4f}, recall {t['macro_recall']:.4f}",
        )
    if card["repeats"]:
        r = card["repeats"]
        rates = ", ".join(
            f"{c} {'-' if v is None else f'{v:.3f}'}" for c, v in r["per_class"].items()
        )
        multi = (
            f"; {r['cycles']} cycles at once {r['total_cycles']:.4f}"
            if r.get("total_cycles") is not None
            else ""
        )
        table.add_row(
            f"{r['repeats']} {r['protocol']} splits",
            f"mean rate {r['total']:.4f} ± {r['total_std']:.4f}{multi}; {rates}",
        )
    if card.get("out_of_fold"):
        o = card["out_of_fold"]
        table.add_row(
            "out-of-fold probs",
            f"{o['path']} ({o['n_samples']} rows, {o['protocol']} {o['n_folds']} folds, "
            f"accuracy {o['accuracy']:.4f})",
        )
    table.add_row("fit time", f"{card['fit_time_s']:.2f} s")
    table.add_row("card", escape(str(summary.card_path)))
    out.print(table)


def confusion_table(report: dict[str, Any]) -> Table:
    """The confusion matrix, true classes down (numbered), predicted classes across."""
    classes = report["classes"]
    title = "confusion (rows true, columns predicted)"
    if report.get("in_sample"):
        title += " · IN-SAMPLE (trained on these recordings)"
    table = Table(title=title, title_justify="left")
    table.add_column("true class")
    for k in range(len(classes)):
        table.add_column(str(k + 1), justify="right")
    table.add_column("recall", justify="right")
    for i, row in enumerate(report["confusion"]):
        recall = report["per_class"][classes[i]]["recall"]
        cells = [
            f"[bold]{v}[/bold]" if j == i else (str(v) if v else "·") for j, v in enumerate(row)
        ]
        table.add_row(escape(f"{i + 1} {classes[i]}"), *cells, f"{recall:.2f}")
    precision = [
        f".{round(100 * report['per_class'][c]['precision']):02d}"
        if report["per_class"][c]["precision"] < 1
        else "1"
        for c in classes
    ]
    table.add_row("precision", *precision, "", style="dim")
    return table


@app.command()
def evaluate(
    sources: Annotated[
        list[Path],
        typer.Argument(help="MODEL.skops FEATURES... (or a folder / dataset), or PROBS.parquet."),
    ],
    split: Annotated[
        str,
        typer.Option(
            "--split", help="Split to score: a split name, all, or auto (test if present)."
        ),
    ] = "auto",
    min_accuracy: Annotated[
        float | None, typer.Option("--min-accuracy", help="Fail below this accuracy.")
    ] = None,
    min_precision: Annotated[
        float | None, typer.Option("--min-precision", help="Fail below this macro precision.")
    ] = None,
    min_recall: Annotated[
        float | None, typer.Option("--min-recall", help="Fail below this macro recall.")
    ] = None,
    baseline: Annotated[
        Path | None,
        typer.Option("--baseline", help="Earlier `evaluate --json` report to compare with."),
    ] = None,
    max_drop: Annotated[
        float,
        typer.Option("--max-drop", help="Largest allowed drop of any macro score vs --baseline."),
    ] = 0.0,
    probs_out: Annotated[
        Path | None, typer.Option("--probs-out", help="Write the probability table (for fuse).")
    ] = None,
    plot: Annotated[
        Path | None, typer.Option("--plot", help="Confusion-matrix heatmap PNG.")
    ] = None,
    cycles: Annotated[
        int, typer.Option("--cycles", help="One decision per k consecutive samples (product).")
    ] = 1,
    collapse: Annotated[
        bool, typer.Option("--collapse", help="Score label/param classes by label alone.")
    ] = False,
    captures: Annotated[
        Path | None, typer.Option("--captures", help="Captures for a --label-with model.")
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the report as JSON (schema report).")
    ] = False,
) -> None:
    """Confusion matrix, precision / recall / F1 and quality gates; exit 5 when a gate fails.

    The gate line says which threshold failed and by how much: this is what CI calls.
    """
    from terrainctl.stages.evaluate import evaluate as run_evaluate

    result = run_evaluate(
        sources,
        split=split,
        baseline=baseline,
        max_drop=max_drop,
        probs_out=probs_out,
        plot=plot,
        cycles=cycles,
        collapse=collapse,
        captures=captures,
        minimums={
            "accuracy": min_accuracy,
            "macro_precision": min_precision,
            "macro_recall": min_recall,
        },
    )
    report = result.report
    if as_json:
        json_out(report)
    else:
        out.print(confusion_table(report))
        out.print(
            f"{report['source']} · split {report['split']} · {report['n_samples']} samples: "
            f"accuracy {report['accuracy']:.4f}, macro precision {report['macro_precision']:.4f}, "
            f"recall {report['macro_recall']:.4f}, F1 {report['macro_f1']:.4f}, "
            f"ECE {report['ece']:.4f}",
            highlight=False,
        )
        if report.get("dropped_classes"):
            left = ", ".join(f"{c} ({n})" for c, n in report["dropped_classes"].items())
            out.print(escape(f"left out (the model was trained without them): {left}"),
                      highlight=False)  # fmt: skip
        if report.get("in_sample"):
            out.print(
                f"[yellow]in-sample: {report['n_in_sample']} of {report['n_samples']} samples "
                "come from recordings the model was trained on (its card's "
                "training.recording_ids); not a held-out score[/yellow]"
            )
        if report["absent"]:
            out.print(
                f"no test samples of: {', '.join(report['absent'])} (left out of macro averages)"
            )
        if report["pairing"] == "by-label":
            out.print("[yellow]paired by label: for reproducing tables only[/yellow]")
    if result.failures:
        raise QualityGateError("; ".join(result.failures))
