"""``fuse``: parse, call one library function, print."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.markup import escape
from rich.table import Table

from terrainctl.cli._flags import options
from terrainctl.cli.app import app, json_out, out

if TYPE_CHECKING:
    from terrainctl.stages.fuse import FuseResult, RuleScores, StageScores, SubsetScores

# the core's words for a value at fault (an error's ``param``) → fuse's option for it
FUSE_OPTIONS = {"calibration method": "--calibrate"}


# the options of `fuse`
_FuseProbs = Annotated[list[Path], typer.Argument(help="Probability tables, one per classifier.")]
_FuseRule = Annotated[
    str,
    typer.Option(
        "--rule",
        help="min, max, median, product (log space), sum, mean, stacking (learned), or all.",
    ),
]
_FuseAlign = Annotated[
    str,
    typer.Option("--align", help="key (sample_id), nearest (time, same recording) or by-label."),
]
_FuseTolerance = Annotated[
    float,
    typer.Option("--tolerance", help="Seconds allowed between paired samples (--align nearest)."),
]
_FuseSplit = Annotated[str, typer.Option("--split", help="Split to fuse: a name, all, or auto.")]
_FuseSubsets = Annotated[bool, typer.Option("--subsets", help="Score every modality subset.")]
_FuseStage = Annotated[
    list[str] | None,
    typer.Option(
        "--stage", help="Acquisition stage: A,B then +C adds C (repeatable; seed 000 §4.3)."
    ),
]
_FuseCalibrate = Annotated[
    str | None, typer.Option("--calibrate", help="sigmoid or isotonic, cross-fitted by group.")
]
_FuseSeed = Annotated[
    int, typer.Option("--seed", help="Random seed for calibration / stacking folds.")
]
_FuseOutput = Annotated[
    Path | None,
    typer.Option(
        "-o", "--output", help="Fused probability table to write (an existing file is replaced)."
    ),
]
_FusePlot = Annotated[Path | None, typer.Option("--plot", help="Bar chart of the rules (PNG).")]
_FuseAsJson = Annotated[bool, typer.Option("--json", help="Print the result as JSON on stdout.")]


@app.command()
def fuse(
    probs: _FuseProbs,
    rule: _FuseRule = "product",
    align: _FuseAlign = "key",
    tolerance: _FuseTolerance = 0.0,
    split: _FuseSplit = "auto",
    subsets: _FuseSubsets = False,
    stage: _FuseStage = None,
    calibrate: _FuseCalibrate = None,
    seed: _FuseSeed = 0,
    output: _FuseOutput = None,
    plot: _FusePlot = None,
    as_json: _FuseAsJson = False,
) -> None:
    """Combine classifiers' probabilities by Kittler's rules (seed 000 Eqs. 5–8, Tables 2–4)."""
    from terrainctl.stages.fuse import fuse as run_fuse

    with options(FUSE_OPTIONS):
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
    doc = result.to_json()
    if plot is not None:
        from terrainctl.io.plots import bars_png

        title = f"fusion of {' + '.join(result.names)} ({result.n_samples} samples)"
        bars_png(doc["rules"], plot, title)
    if as_json:
        json_out(doc)
        return
    _print_result(result, calibrate)


def _print_result(result: FuseResult, calibrate: str | None) -> None:
    """Flags, the pairing line, calibration, the rules, stacking, subsets, stages, output."""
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
            cal.add_row(name, f"{e.before:.4f}", f"{e.after:.4f}")
        out.print(cal)
    out.print(_rules_table(result.rules, "rules"))
    st = result.stacking
    if st is not None and st.skipped is not None:
        out.print(escape(f"stacking: not scored ({st.skipped})"), highlight=False)
    elif st is not None:
        out.print(
            f"stacking: {st.combiner}, scored out of fold ({st.protocol}, {st.n_folds} folds)",
            highlight=False,
        )
    if result.subsets:
        out.print(_subsets_table(result.subsets))
    if result.stages:
        out.print(_stages_table(result.stages))
    if result.written:
        out.print(escape(f"wrote {result.written.path} ({result.written.rule} rule)"))


def _rules_table(rules: dict[str, RuleScores], title: str) -> Table:
    table = Table(title=title, title_justify="left")
    table.add_column("")
    best = max(rules, key=lambda r: rules[r].accuracy)
    for name in rules:
        table.add_column(
            f"[bold]{name}[/bold]" if name == best and len(rules) > 1 else name, justify="right"
        )
    for metric in ("accuracy", "macro_precision", "macro_recall"):
        table.add_row(
            metric.replace("_", " "), *(f"{getattr(rules[r], metric):.4f}" for r in rules)
        )
    return table


def _subsets_table(subsets: list[SubsetScores]) -> Table:
    table = Table(title="modality subsets: accuracy per rule", title_justify="left")
    rules = next((list(s.rules) for s in subsets if s.best != "single"), [])
    table.add_column("modalities", overflow="fold")
    for rule in rules:
        table.add_column(rule, justify="right")
    table.add_column("best", justify="right")
    for s in subsets:
        if s.best == "single":
            cells = [f"{s.rules['single'].accuracy:.3f}"] + [""] * (len(rules) - 1)
        else:
            cells = [f"{s.rules[r].accuracy:.3f}" for r in rules]
        table.add_row("+".join(s.modalities), *cells, s.best)
    return table


def _stages_table(stages: list[StageScores]) -> Table:
    table = Table(title="acquisition stages", title_justify="left")
    columns = ("stage", "modalities", "best rule", "accuracy", "macro precision", "macro recall")
    for column in columns:
        table.add_column(column, justify="right" if column.startswith(("acc", "macro")) else "left")
    for i, s in enumerate(stages, 1):
        table.add_row(
            str(i),
            " + ".join(s.modalities),
            s.best,
            f"{s.scores.accuracy:.4f}",
            f"{s.scores.macro_precision:.4f}",
            f"{s.scores.macro_recall:.4f}",
        )
    return table
