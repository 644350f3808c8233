"""``terrainctl evaluate``: a model on feature tables, or a probability table, scored.

The report (schema ``report``) holds the confusion matrix, per-class and macro
precision / recall / F1, accuracy and the expected calibration error; quality gates
(``--min-*``) and a baseline comparison turn it into a pass / fail for CI.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from terrainctl import __version__
from terrainctl.core.calibration import expected_calibration_error
from terrainctl.core.metrics import GATED, check_gates, compare_baseline, score
from terrainctl.errors import ConfigError, DatasetError
from terrainctl.io.documents import read_document, validate
from terrainctl.io.model_store import card_path, read_card
from terrainctl.io.probs import ProbTable, read_probs, write_probs
from terrainctl.stages._inputs import predict_probs, select_split, take_rows


@dataclass
class Scores:
    """The core's scores (:func:`terrainctl.core.metrics.score`): the confusion matrix
    (rows true, columns predicted, in ``classes`` order), accuracy, macro and per-class
    precision / recall / F1 (``per_class[c]``: precision, recall, f1, support)."""

    n_samples: int
    classes: list[str]
    confusion: list[list[int]]
    accuracy: float
    macro_precision: float
    macro_recall: float
    macro_f1: float
    per_class: dict[str, dict[str, float]]
    absent: list[str]


@dataclass
class Gate:
    """One ``--min-*`` threshold and the value it was checked against."""

    metric: str
    minimum: float
    value: float
    passed: bool


@dataclass
class BaselineComparison:
    """``--baseline``: per gated metric the baseline, current value and change."""

    path: str
    max_drop: float
    changes: dict[str, dict[str, float]]


@dataclass
class Report:
    """The evaluation report (schema ``report``); :meth:`to_json` is ``evaluate --json``."""

    terrainctl_version: str
    source: str
    model: str | None
    split: str
    scores: Scores
    ece: float
    pairing: str | None
    cycles: int
    cycles_dropped: int
    dropped_classes: dict[str, int]
    in_sample: bool | None
    n_in_sample: int | None
    gates: list[Gate] = field(default_factory=list)
    baseline: BaselineComparison | None = None
    failures: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return not self.failures

    def to_json(self) -> dict[str, Any]:
        """The report document: the scores' keys at the top level, beside the rest."""
        doc = asdict(self)
        scores: dict[str, Any] = doc.pop("scores")
        return scores | doc | {"passed": self.passed}


@dataclass
class Evaluation:
    """The report and the probabilities scored."""

    report: Report
    probs: ProbTable

    @property
    def failures(self) -> list[str]:
        """The line of every failed gate or baseline comparison (none: passed)."""
        return self.report.failures


def _probabilities(
    sources: list[Path], captures: Path | None, collapse: bool, force: bool = False
) -> tuple[ProbTable, Path | None]:
    """The probability table to score and the model that made it (None for ``PROBS``)."""
    if not sources:
        msg = "give MODEL.skops FEATURES..., or one PROBS.parquet"
        raise ConfigError(msg)
    if sources[0].suffix == ".skops":
        model_path = sources[0]
        if len(sources) < 2:
            msg = f"{model_path}: give the feature table(s) to evaluate it on after the model"
            raise ConfigError(msg)
        probs = predict_probs(
            model_path, sources[1:], captures=captures, relabel=not collapse, force=force
        )
        return probs, model_path
    if len(sources) == 1:
        return read_probs(sources[0]), None
    msg = "several probability tables: combine them with `terrainctl fuse` first"
    raise ConfigError(msg)


def _checked_labels(probs: ProbTable) -> np.ndarray[Any, Any]:
    """The true labels, each one of the classifier's classes."""
    labels = probs.labels()
    if labels is None:
        msg = f"{probs.path}: samples without a label cannot be scored (label them in the manifest)"
        raise DatasetError(msg)
    unknown = sorted(set(labels.tolist()) - set(probs.classes))
    if unknown:
        msg = (
            f"{probs.path}: label(s) {', '.join(unknown)} not among the classifier's classes "
            f"({', '.join(probs.classes)})"
        )
        raise DatasetError(msg)
    return labels


def _report(
    probs: ProbTable, model_path: Path | None, split: str, cycles: int, cycles_left: int,
    left_out: dict[str, int],
) -> Report:  # fmt: skip
    """The scores of the probabilities' argmax against the labels, and where they came from."""
    n_in_sample = _in_sample(probs, model_path)
    labels = _checked_labels(probs)
    predicted = np.asarray(probs.classes, dtype=object)[np.argmax(probs.P, axis=1)]
    index = {c: i for i, c in enumerate(probs.classes)}
    y = np.array([index[label] for label in labels], dtype=np.intp)
    return Report(
        terrainctl_version=__version__,
        source=probs.source,
        model=str(model_path) if model_path else probs.provenance.get("model"),
        split=split,
        scores=Scores(**score(labels, predicted, probs.classes)),
        ece=expected_calibration_error(probs.P, y),
        pairing=probs.provenance.get("pairing"),
        cycles=cycles,
        cycles_dropped=cycles_left,
        dropped_classes=left_out,
        in_sample=None if n_in_sample is None else n_in_sample > 0,
        n_in_sample=n_in_sample,
    )


def _gate(
    report: Report, minimums: dict[str, float | None], baseline: Path | None, max_drop: float
) -> None:
    """Check the ``--min-*`` thresholds and the baseline; their failures into ``report``."""
    scores = asdict(report.scores)
    for metric in GATED:
        minimum = minimums.get(metric)
        if minimum is not None:
            value = float(scores[metric])
            report.gates.append(Gate(metric, minimum, value, value >= minimum))
    report.failures = check_gates(scores, minimums)
    if baseline is not None:
        before = _read_report(baseline)
        changes, dropped = compare_baseline(scores, before, max_drop)
        report.baseline = BaselineComparison(str(baseline), max_drop, changes)
        report.failures += dropped


def evaluate(
    sources: list[Path],
    *,
    split: str = "auto",
    minimums: dict[str, float | None] | None = None,
    baseline: Path | None = None,
    max_drop: float = 0.0,
    output: Path | None = None,
    plot: Path | None = None,
    cycles: int = 1,
    collapse: bool = False,
    captures: Path | None = None,
    force: bool = False,
) -> Evaluation:
    """Score a model (``MODEL.skops FEATURES...``) or a probability table (``PROBS``).

    ``output`` receives the probability table scored (after ``split``, ``collapse`` and
    ``cycles``: one row per decision); ``cycles`` > 1 makes one decision per that many
    consecutive samples of a recording (:func:`multi_cycle`). ``force`` recomputes a
    dataset's cached captures and features.
    """
    if max_drop < 0:
        msg = f"--max-drop {max_drop}: must be >= 0 (the largest drop allowed)"
        raise ConfigError(msg)
    probs, model_path = _probabilities(sources, captures, collapse, force)
    probs, chosen = select_split(probs, split)
    probs, left_out = _leave_out_dropped(probs, model_path)
    if collapse:
        probs = collapse_classes(probs)
    cycles_left = 0
    if cycles != 1:
        probs, cycles_left = multi_cycle(probs, cycles)
    report = _report(probs, model_path, chosen, cycles, cycles_left, left_out)
    _gate(report, minimums or {}, baseline, max_drop)
    validate(report.to_json(), "report", Path("evaluate --json"))
    if output is not None:
        write_probs(probs, output)
    if plot is not None:
        from terrainctl.io.plots import confusion_png

        title = f"{probs.source} · {chosen} · accuracy {report.scores.accuracy:.3f}"
        confusion_png(report.scores.confusion, probs.classes, plot, title)
    return Evaluation(report, probs)


def _leave_out_dropped(probs: ProbTable, model: Path | None) -> tuple[ProbTable, dict[str, int]]:
    """Rows of the classes the model was trained without (``train --drop-small-classes``,
    the card's ``training.dropped_classes``) left out, and how many per class."""
    labels = probs.keys.get("label")
    if model is None or labels is None:
        return probs, {}
    dropped = read_card(card_path(model))["training"].get("dropped_classes") or {}
    out = {c: int((labels == c).sum()) for c in sorted(dropped) if (labels == c).any()}
    if not out:
        return probs, {}
    return take_rows(probs, ~np.isin(labels.astype(str), list(out))), out


def _in_sample(probs: ProbTable, model: Path | None) -> int | None:
    """How many scored samples come from recordings the model was trained on (the card's
    ``training.recording_ids``); 0 for out-of-fold probabilities; None when unknown."""
    if model is None:
        return 0 if probs.provenance.get("out_of_fold") else None
    recordings = probs.keys.get("recording_id")
    if recordings is None:
        return None
    trained = read_card(card_path(model))["training"]["recording_ids"]
    return int(np.isin(recordings.astype(str), np.asarray(trained, dtype=str)).sum())


def multi_cycle(probs: ProbTable, k: int) -> tuple[ProbTable, int]:
    """One decision per k consecutive samples of a recording: their product (log space).

    For the HMM meta-classifier (probabilities ∝ likelihoods) this is the sum of the k
    cycles' log-likelihoods, seed 001's multi-cycle decision. Returns the table of windows
    and how many trailing samples no full window held.
    """
    from terrainctl.core.fusion import combine, consecutive_windows

    if "recording_id" not in probs.keys or "t_start_ns" not in probs.keys:
        msg = (
            f"{probs.path}: --decision-cycles needs recording_id and t_start_ns to find "
            "consecutive samples"
        )
        raise DatasetError(msg)
    windows, left = consecutive_windows(probs.keys["recording_id"], probs.keys["t_start_ns"], k)
    if len(windows) == 0:
        msg = f"window size {k}: no recording has {k} consecutive samples in this split"
        raise ConfigError(msg, param="window size")
    labels = probs.keys.get("label")
    if labels is not None and any(len(set(labels[w].tolist())) > 1 for w in windows):
        msg = f"--decision-cycles {k}: a window spans two labels within one recording"
        raise DatasetError(msg)
    fused = combine(np.transpose(probs.P[windows], (1, 0, 2)), "product")
    keys = {name: values[windows[:, 0]] for name, values in probs.keys.items()}
    if "t_end_ns" in probs.keys:
        keys["t_end_ns"] = probs.keys["t_end_ns"][windows[:, -1]]
    provenance = probs.provenance | {"cycles": k}
    return ProbTable(fused, probs.classes, keys, probs.source, provenance, probs.path), left


def collapse_classes(probs: ProbTable) -> ProbTable:
    """``terrain/gait`` classes (a ``--label-with`` model) summed back to ``terrain``."""
    heads = [c.split("/", 1)[0] for c in probs.classes]
    merged = sorted(set(heads))
    P = np.zeros((len(probs), len(merged)))  # noqa: N806
    for k, head in enumerate(heads):
        P[:, merged.index(head)] += probs.P[:, k]
    keys = dict(probs.keys)
    if "label" in keys:
        keys["label"] = np.array(
            [None if v is None else str(v).split("/", 1)[0] for v in keys["label"]], dtype=object
        )
    return ProbTable(
        P, merged, keys, probs.source, probs.provenance | {"collapsed": True}, probs.path
    )


def _read_report(path: Path) -> dict[str, Any]:
    return read_document(
        path, "report", "JSON report (write one with --json)", label=f"--baseline {path}"
    )


__all__ = [
    "BaselineComparison",
    "Evaluation",
    "Gate",
    "Report",
    "Scores",
    "collapse_classes",
    "evaluate",
    "multi_cycle",
]
