"""Classification scores, quality gates and baseline comparison (scikit-learn's metrics).

Macro averages are over the classes present in the true labels, as the seeds compute
them (mean of the per-class precisions / recalls); a class that never appears in the
truth is listed in ``absent`` and left out of every macro average. A class that is never
predicted has precision 0 (scikit-learn's ``zero_division=0``), which lowers the macro
precision — the conservative choice.

Note on the seeds' wording: with one test sample count per class, seed 000's
"precision" of a classifier equals its accuracy (Table 1's 0.7639 = 110/144 steps).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

GATED = ("accuracy", "macro_precision", "macro_recall", "macro_f1")


def score(y_true: NDArray[Any], y_pred: NDArray[Any], classes: list[str]) -> dict[str, Any]:
    """Confusion matrix (rows true, columns predicted, in ``classes`` order) and scores."""
    from sklearn.metrics import accuracy_score, confusion_matrix, precision_recall_fscore_support

    y_true = np.asarray(y_true, dtype=object)
    y_pred = np.asarray(y_pred, dtype=object)
    present = [c for c in classes if (y_true == c).any()]
    absent = [c for c in classes if c not in present]
    precision, recall, f1, support = precision_recall_fscore_support(
        y_true, y_pred, labels=classes, zero_division=0.0
    )
    macro = precision_recall_fscore_support(
        y_true, y_pred, labels=present, average="macro", zero_division=0.0
    )
    per_class = {
        c: {
            "precision": float(precision[i]),
            "recall": float(recall[i]),
            "f1": float(f1[i]),
            "support": int(support[i]),
        }
        for i, c in enumerate(classes)
    }
    return {
        "n_samples": len(y_true),
        "classes": list(classes),
        "confusion": confusion_matrix(y_true, y_pred, labels=classes).tolist(),
        "accuracy": float(accuracy_score(y_true, y_pred)),
        "macro_precision": float(macro[0]),
        "macro_recall": float(macro[1]),
        "macro_f1": float(macro[2]),
        "per_class": per_class,
        "absent": absent,
    }


def check_gates(report: dict[str, Any], minimums: dict[str, float | None]) -> list[str]:
    """One line per failed ``--min-*`` threshold, saying by how much."""
    failures = []
    for metric, minimum in minimums.items():
        if minimum is None:
            continue
        value = float(report[metric])
        if value < minimum:
            flag = "--min-" + metric.removeprefix("macro_")
            failures.append(
                f"{metric.replace('_', ' ')} {value:.4f} < {flag} {minimum:.4f} "
                f"(short by {minimum - value:.4f})"
            )
    return failures


def compare_baseline(
    report: dict[str, Any], baseline: dict[str, Any], max_drop: float
) -> tuple[dict[str, dict[str, float]], list[str]]:
    """Per gated metric: baseline, current, change; and one line per drop above ``max_drop``."""
    changes: dict[str, dict[str, float]] = {}
    failures = []
    for metric in GATED:
        if metric not in baseline:
            continue
        before, now = float(baseline[metric]), float(report[metric])
        changes[metric] = {"baseline": before, "current": now, "change": now - before}
        if before - now > max_drop + 1e-12:
            failures.append(
                f"{metric.replace('_', ' ')} dropped {before - now:.4f} from baseline "
                f"{before:.4f} to {now:.4f} (> --max-drop {max_drop:.4f})"
            )
    return changes, failures
