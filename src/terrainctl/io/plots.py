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


def performance_png(
    terrains: list[str],
    speeds: list[float],
    performance: Any,
    optimum: dict[str, float],
    path: Path,
    title: str,
) -> None:
    """Eq. 9 curves per terrain over v_down, and the bar chart of each terrain's optimum
    (seed 000 Figs. 20–23)."""
    plt = _pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    cmap = plt.get_cmap("tab20")
    for i, terrain in enumerate(terrains):
        left.plot(
            speeds, performance[i], marker="o", ms=3, lw=1.2, color=cmap(i % 20), label=terrain
        )
    left.set_xlabel("v_down (fraction of max servo speed)")
    left.set_ylabel("performance (Eq. 9), lower is better")
    left.legend(fontsize=6, ncol=2)
    left.set_title(title, fontsize=10)
    x = np.arange(len(terrains))
    right.bar(x, [optimum[t] for t in terrains], color=[cmap(i % 20) for i in x])
    right.set_xticks(x, terrains, rotation=60, ha="right", fontsize=7)
    right.set_ylim(min(speeds) - 0.05, max(speeds) + 0.05)
    right.set_ylabel("optimal v_down")
    right.set_title("minimum of Eq. 9 per terrain", fontsize=10)
    fig.tight_layout()
    _save(fig, path)


def automaton_png(
    states: list[str],
    transitions: list[tuple[str, str, str]],
    initial: str,
    path: Path,
    title: str,
) -> None:
    """States on a circle, one arrow per (from, to) pair labelled with its events."""
    plt = _pyplot()
    n = len(states)
    angle = np.pi / 2 - 2 * np.pi * np.arange(n) / max(n, 1)
    pos = {s: (np.cos(a), np.sin(a)) for s, a in zip(states, angle, strict=True)}
    labels: dict[tuple[str, str], list[str]] = {}
    for x1, event, x2 in transitions:
        labels.setdefault((x1, x2), []).append(event)
    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    for (x1, x2), events in labels.items():
        (ax1, ay1), (ax2, ay2) = pos[x1], pos[x2]
        text = ", ".join(events)
        if x1 == x2:
            ax.annotate(
                text,
                (ax1 * 1.45, ay1 * 1.45),
                ha="center",
                va="center",
                fontsize=7,
                color="dimgray",
            )
            ax.add_patch(plt.Circle((ax1 * 1.18, ay1 * 1.18), 0.1, fill=False, color="gray"))
            continue
        ax.annotate(
            "",
            (ax2, ay2),
            (ax1, ay1),
            arrowprops={
                "arrowstyle": "-|>",
                "color": "steelblue",
                "shrinkA": 24,
                "shrinkB": 24,
                "connectionstyle": "arc3,rad=0.15",
            },
        )
        mx, my = (ax1 + ax2) / 2, (ay1 + ay2) / 2
        nx, ny = (ay2 - ay1) * 0.12, -(ax2 - ax1) * 0.12  # the side arc3 bends towards
        ax.text(mx + nx, my + ny, text, fontsize=7, ha="center", va="center", color="steelblue")
    for state, (x, y) in pos.items():
        ax.text(
            x,
            y,
            state,
            ha="center",
            va="center",
            fontsize=9,
            zorder=3,
            bbox={
                "boxstyle": "round,pad=0.5",
                "fc": "white",
                "ec": "black",
                "lw": 2.5 if state == initial else 1.2,
            },
        )
    ax.set_xlim(-1.8, 1.8)
    ax.set_ylim(-1.8, 1.8)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(f"{title} (bold: initial state; all states marked)", fontsize=9)
    _save(fig, path)


def sweep_png(rows: list[dict[str, Any]], path: Path, title: str) -> None:
    """Filtered accuracy and mean detection delay against the filter window (seed 002 Table 4)."""
    plt = _pyplot()
    windows = [r["window"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    other = ax.twinx()
    streams = list(rows[0].get("streams", {"": None}))
    for stream, style in zip(streams, ("-", "--"), strict=False):
        line = [r["streams"][stream] for r in rows] if stream else rows
        label = stream or None
        ax.plot(windows, [r["filtered_accuracy"] for r in line], style, marker="o",
                color="steelblue", label=label)  # fmt: skip
        delays = [np.nan if r["mean_delay_s"] is None else r["mean_delay_s"] for r in line]
        other.plot(windows, delays, style, marker="s", color="darkorange")
    if len(streams) > 1:
        ax.legend(title="stream", fontsize=8)
    ax.set_xlabel("window (decisions)")
    ax.set_ylabel("filtered accuracy", color="steelblue")
    other.set_ylabel("mean detection delay (s)", color="darkorange")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    _save(fig, path)
