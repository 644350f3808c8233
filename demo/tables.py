"""Gather the JSON that `terrainctl evaluate --json` / `train` wrote into the seeds' layouts.

    python demo/tables.py table1 REPORTS_DIR          # seed 000 Table 1 (a report per modality)
    python demo/tables.py table2 TABLE2_DIR [--plot]  # seed 002 Table 2 (L<level>-<filter>/ cards)
    python demo/tables.py bounce BOUNCE_DIR           # seed 001 Tables I-III (--repeat cards)
    python demo/tables.py bounce-iv FFT_SEG_DIR       # seed 001 Table IV

No number is computed here: each cell is read from a report or a model card.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rich.console import Console
from rich.table import Table

# seed 000 Table 1 (precision, recall) and seed 002 Table 2 (accuracy), for comparison
PAPER_T1 = {
    "tactile-stats": (0.7639, 0.7970),
    "tactile-fft": (0.8611, 0.9053),
    "tactile-stats+fft": (0.8611, 0.9070),
    "cloud-patch": (0.4792, 0.4590),
    "vision-hsv": (0.6597, 0.6011),
}
PAPER_T2 = {
    ("false", "lda"): [70.16, 92.99, 94.57, 92.72],
    ("false", "svm-linear"): [77.65, 90.86, 95.27, 96.32],
    ("true", "lda"): [83.46, 94.78, 96.71, 95.12],
    ("true", "svm-linear"): [92.78, 97.02, 98.13, 98.46],
}


def table1(reports: Path) -> None:
    """The paper's 'precision' is the accuracy of a test set with equal class counts (= macro
    recall there); its 'recall' differs from it in every row, which macro recall on such a
    set cannot and macro precision can: pair them so."""
    table = Table(
        title="seed 000 Table 1 analogue: SVM-RBF per modality, test split", title_justify="left"
    )
    columns = ("features", "samples", "accuracy", "paper P", "macro P", "paper R")
    for column in columns:
        table.add_column(column, justify="left" if column == "features" else "right")
    for name, (paper_p, paper_r) in PAPER_T1.items():
        path = reports / f"{name}.json"
        if not path.is_file():
            continue
        r = json.loads(path.read_text())
        table.add_row(
            name,
            str(r["n_samples"]),
            f"{r['accuracy']:.4f}",
            f"{paper_p:.4f}",
            f"{r['macro_precision']:.4f}",
            f"{paper_r:.4f}",
        )
    Console().print(table)
    Console().print(
        "(paper P, its 'precision', is the accuracy of a test set with equal class counts, "
        "which equals macro recall; paper R, its 'recall', compares with macro precision)"
    )


def table2(root: Path, plot: Path | None) -> None:
    table = Table(
        title="seed 002 Table 2 analogue: accuracy (%) on the test split", title_justify="left"
    )
    table.add_column("depth")
    table.add_column("model")
    for level in (2, 3, 4, 5):
        table.add_column(f"level {level}", justify="right")
    table.add_column("paper (levels 2-5)", justify="right")
    bars: dict[str, dict[str, float]] = {}
    for filtered in ("false", "true"):
        for model in ("lda", "svm-linear"):
            cells = []
            for level in (2, 3, 4, 5):
                card = root / f"L{level}-{filtered}" / f"{model}.card.json"
                test = json.loads(card.read_text())["test"] if card.is_file() else None
                cells.append(f"{100 * test['accuracy']:.2f}" if test else "-")
                if test:
                    key = f"L{level} {'filt' if filtered == 'true' else 'raw'}"
                    bars.setdefault(key, {})[model] = test["accuracy"]
            paper = " ".join(f"{v:.1f}" for v in PAPER_T2[(filtered, model)])
            table.add_row("filtered" if filtered == "true" else "unfiltered", model, *cells, paper)
    Console().print(table)
    if plot is not None:
        from terrainctl.io.plots import bars_png

        bars_png(bars, plot, "seed 002 Table 2 analogue: test accuracy", ylabel="accuracy")


# seed 001 totals (%) of Tables I (ANN), II (discriminant analysis) and IV; Table III's
# numbers did not survive the transcript
PAPER_BOUNCE = {
    ("raw", "mlp-10"): 64,
    ("raw", "mlp-15"): 62,
    ("fft_all", "mlp-10"): 63,
    ("fft_all", "mlp-15"): 62,
    ("fft_seg", "mlp-10"): 60,
    ("fft_seg", "mlp-15"): 60,
    ("raw", "lda"): 66,
    ("raw", "qda"): 79,
    ("raw", "logistic"): 67,
    ("fft_all", "lda"): 73,
    ("fft_all", "qda"): 83,
    ("fft_all", "logistic"): 76,
    ("fft_seg", "lda"): 69,
    ("fft_seg", "qda"): 81,
    ("fft_seg", "logistic"): 75,
}
PAPER_IV = {("qda", 5): 78, ("hmm-meta", 5): 82, ("qda", 10): 82, ("hmm-meta", 10): 84}
BOUNCE_TABLES = {
    "I (ANN)": ("mlp-10", "mlp-15"),
    "II (discriminant analysis)": ("lda", "qda", "logistic"),
    "III (SVM)": ("svm-poly", "svm-rbf", "svm-sigmoid"),
}


def bounce(root: Path) -> None:
    for title, models in BOUNCE_TABLES.items():
        table = Table(
            title=f"seed 001 Table {title} analogue: mean classification rate (%)",
            title_justify="left",
        )
        rows = []
        for space in ("raw", "fft_all", "fft_seg"):
            for model in models:
                card = root / space / f"{model}.card.json"
                if card.is_file():
                    rows.append((space, model, json.loads(card.read_text())["repeats"]))
        if not rows:
            continue
        terrains = list(rows[0][2]["per_class"])
        for column in ("space", "model", "total", *terrains, "paper total"):
            table.add_column(column, justify="left" if column in ("space", "model") else "right")
        for space, model, r in rows:
            paper = PAPER_BOUNCE.get((space, model))
            table.add_row(
                space,
                model,
                f"{100 * r['total']:.0f}",
                *(f"{100 * r['per_class'][t]:.0f}" for t in terrains),
                "-" if paper is None else str(paper),
            )
        n = rows[0][2]
        Console().print(table)
        Console().print(f"({n['repeats']} {n['protocol']} splits, test share {n['test_size']:g})")


def bounce_iv(root: Path) -> None:
    table = Table(
        title="seed 001 Table IV analogue: rate per terrain (%), 1 and 3 cycles",
        title_justify="left",
    )
    for column in ("classes", "model", "1 cycle", "3 cycles", "paper (1 cycle)"):
        table.add_column(column, justify="left" if column in ("classes", "model") else "right")
    for k in (5, 10):
        for model in ("qda", "hmm-meta"):
            card = root / f"{model}-{k}.card.json"
            if not card.is_file():
                continue
            r = json.loads(card.read_text())["repeats"]
            multi = r["total_cycles"]
            table.add_row(
                f"{k}",
                model,
                f"{100 * r['total']:.0f}",
                "-" if multi is None else f"{100 * multi:.0f}",
                str(PAPER_IV[(model, k)]),
            )
    Console().print(table)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("which", choices=["table1", "table2", "bounce", "bounce-iv"])
    parser.add_argument("folder", type=Path)
    parser.add_argument("--plot", type=Path)
    args = parser.parse_args()
    if args.which == "table1":
        table1(args.folder)
    elif args.which == "table2":
        table2(args.folder, args.plot)
    elif args.which == "bounce":
        bounce(args.folder)
    else:
        bounce_iv(args.folder)


if __name__ == "__main__":
    main()
