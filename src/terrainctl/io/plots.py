"""PNG figures (matplotlib, Agg): confusion heatmaps and score-by-variant bar charts.

Figures are written atomically and without a timestamp, so the same report gives the
same bytes with the same matplotlib.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from terrainctl.io.tables import write_bytes_atomic


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> None:
    plt = _pyplot()
    buffer = io.BytesIO()
    try:
        fig.savefig(buffer, format="png", dpi=120, metadata={"Software": None})
    finally:
        plt.close(fig)
    write_bytes_atomic(buffer.getvalue(), path)


def confusion_png(confusion: list[list[int]], classes: list[str], path: Path, title: str) -> None:
    """Heatmap of a confusion matrix (rows true, columns predicted), counts in the cells."""
    plt = _pyplot()
    matrix = np.asarray(confusion, dtype=float)
    rows = matrix.sum(axis=1, keepdims=True)
    share = np.divide(matrix, rows, out=np.zeros_like(matrix), where=rows > 0)
    k = len(classes)
    size = max(4.0, 0.55 * k + 2.5)
    fig, ax = plt.subplots(figsize=(size, size * 0.9))
    ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
    ax.set_xticks(range(k), classes, rotation=60, ha="right", fontsize=8)
    ax.set_yticks(range(k), classes, fontsize=8)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title, fontsize=10)
    for i in range(k):
        for j in range(k):
            if matrix[i, j]:
                colour = "white" if share[i, j] > 0.6 else "black"
                ax.text(
                    j, i, f"{int(matrix[i, j])}", ha="center", va="center", fontsize=7, color=colour
                )
    fig.tight_layout()
    _save(fig, path)


def bars_png(
    groups: dict[str, dict[str, float]], path: Path, title: str, ylabel: str = "score"
) -> None:
    """Grouped bar chart: ``groups[variant][metric] = value`` (e.g. rule → precision, recall)."""
    plt = _pyplot()
    variants = list(groups)
    metrics = list(dict.fromkeys(m for v in groups.values() for m in v))
    width = 0.8 / max(1, len(metrics))
    fig, ax = plt.subplots(figsize=(max(5.0, 0.9 * len(variants) + 2), 3.6))
    x = np.arange(len(variants))
    for m, metric in enumerate(metrics):
        values = [groups[v].get(metric, np.nan) for v in variants]
        bars = ax.bar(x + (m - (len(metrics) - 1) / 2) * width, values, width, label=metric)
        ax.bar_label(bars, fmt="%.2f", fontsize=7)
    ax.set_xticks(x, variants, rotation=20, ha="right", fontsize=8)
    ax.set_ylim(0, 1.08)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    _save(fig, path)
