"""``fuse``: parse, call one library function, print."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.markup import escape
from rich.table import Table

from terrainctl.cli.app import app, json_out, out


@app.command()
def fuse(
    probs: Annotated[list[Path], typer.Argument(help="Probability tables, one per classifier.")],
    rule: Annotated[
        str,
        typer.Option(
            "--rule",
            help="min, max, median, product (log space), sum, mean, stacking (learned), or all.",
        ),
    ] = "product",
    align: Annotated[
        str,
        typer.Option(
            "--align", help="key (sample_id), nearest (time, same recording) or by-label."
        ),
    ] = "key",
    tolerance: Annotated[
        float,
        typer.Option(
            "--tolerance", help="Seconds allowed between paired samples (--align nearest)."
        ),
    ] = 0.0,
    split: Annotated[
        str, typer.Option("--split", help="Split to fuse: a name, all, or auto.")
    ] = "auto",
    subsets: Annotated[
        bool, typer.Option("--subsets", help="Score every modality subset.")
    ] = False,
    stage: Annotated[
        list[str] | None,
        typer.Option(
            "--stage", help="Acquisition stage: A,B then +C adds C (repeatable; seed 000 §4.3)."
        ),
    ] = None,
    calibrate: Annotated[
        str | None, typer.Option("--calibrate", help="sigmoid or isotonic, cross-fitted by group.")
    ] = None,
    seed: Annotated[
        int, typer.Option("--seed", help="Random seed for calibration / stacking folds.")
    ] = 0,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Fused probability table to write.")
    ] = None,
    plot: Annotated[
        Path | None, typer.Option("--plot", help="Bar chart of the rules (PNG).")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """Combine classifiers' probabilities by Kittler's rules (seed 000 Eqs. 5–8, Tables 2–4)."""
    from dataclasses import asdict

    from terrainctl.stages.fuse import fuse as run_fuse

    result = run_fuse(
        probs,
        rule=rule,
        align=align,
        tolerance_s=tolerance,
        split=split,
        subsets=subsets,
        stages=stage,
        calibrate=calibrate,
        seed=seed,
        output=output,
    )
    if plot is not None:
        from terrainctl.io.plots import bars_png

        bars_png(
            result.rules, plot, f"fusion of {' + '.join(result.names)} ({result.n_samples} samples)"
        )
    if as_json:
        json_out(asdict(result))
        return
    for flag in result.flags:
        out.print(f"[yellow]{escape(flag)}[/yellow]")
    unpaired = ", ".join(f"{n}: {k}" for n, k in result.unpaired.items() if k)
    out.print(
        f"{' + '.join(result.names)} · split {result.split} · {result.n_samples} paired samples"
        + (f" (unpaired: {unpaired})" if unpaired else ""),
        highlight=False,
    )
    if result.calibration:
        cal = Table(title=f"calibration ({calibrate}, cross-fitted by group)", title_justify="left")
        for column in ("modality", "ECE before", "ECE after"):
            cal.add_column(column, justify="left" if column == "modality" else "right")
        for name, e in result.calibration.items():
            cal.add_row(name, f"{e['before']:.4f}", f"{e['after']:.4f}")
        out.print(cal)
    out.print(_rules_table(result.rules, "rules"))
    if result.stacking and "skipped" in result.stacking:
        out.print(escape(f"stacking: not scored ({result.stacking['skipped']})"), highlight=False)
    elif result.stacking:
        st = result.stacking
        out.print(
            f"stacking: {st['combiner']}, scored out of fold ({st['protocol']}, "
            f"{st['n_folds']} folds)",
            highlight=False,
        )
    if result.subsets:
        out.print(_subsets_table(result.subsets))
    if result.stages:
        table = Table(title="acquisition stages", title_justify="left")
        for column in (
            "stage",
            "modalities",
            "best rule",
            "accuracy",
            "macro precision",
            "macro recall",
        ):
            table.add_column(
                column, justify="right" if column.startswith(("acc", "macro")) else "left"
            )
        for i, s in enumerate(result.stages, 1):
            table.add_row(
                str(i),
                " + ".join(s["modalities"]),
                s["best"],
                f"{s['accuracy']:.4f}",
                f"{s['macro_precision']:.4f}",
                f"{s['macro_recall']:.4f}",
            )
        out.print(table)
    if result.written:
        out.print(escape(f"wrote {result.written['path']} ({result.written['rule']} rule)"))


def _rules_table(rules: dict[str, dict[str, float]], title: str) -> Table:
    table = Table(title=title, title_justify="left")
    table.add_column("")
    best = max(rules, key=lambda r: rules[r]["accuracy"])
    for name in rules:
        table.add_column(
            f"[bold]{name}[/bold]" if name == best and len(rules) > 1 else name, justify="right"
        )
    for metric in ("accuracy", "macro_precision", "macro_recall"):
        table.add_row(metric.replace("_", " "), *(f"{rules[r][metric]:.4f}" for r in rules))
    return table


def _subsets_table(subsets: list[dict[str, Any]]) -> Table:
    table = Table(title="modality subsets: accuracy per rule", title_justify="left")
    rules = next((list(s["rules"]) for s in subsets if s["best"] != "single"), [])
    table.add_column("modalities", overflow="fold")
    for rule in rules:
        table.add_column(rule, justify="right")
    table.add_column("best", justify="right")
    for s in subsets:
        if s["best"] == "single":
            cells = [f"{s['rules']['single']['accuracy']:.3f}"] + [""] * (len(rules) - 1)
        else:
            cells = [f"{s['rules'][r]['accuracy']:.3f}" for r in rules]
        table.add_row("+".join(s["modalities"]), *cells, s["best"])
    return table
