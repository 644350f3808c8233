"""``terrainctl evaluate``: a model on feature tables, or a probability table, scored.

The report (schema ``report``) holds the confusion matrix, per-class and macro
precision / recall / F1, accuracy and the expected calibration error; quality gates
(``--min-*``) and a baseline comparison turn it into a pass / fail for CI.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from terrainctl import __version__
from terrainctl.core.calibration import expected_calibration_error
from terrainctl.core.metrics import GATED, check_gates, compare_baseline, score
from terrainctl.errors import ConfigError, DatasetError, ModelError
from terrainctl.io.cache import cache_dir
from terrainctl.io.documents import read_document, validate
from terrainctl.io.feature_tables import KEY_COLUMNS, FeatureTable, find_nan
from terrainctl.io.model_store import card_path, load_model, read_card
from terrainctl.io.probs import ProbTable, read_probs, write_probs


@dataclass
class Evaluation:
    """The report, the probabilities scored, and the lines of every failed gate."""

    report: dict[str, Any]
    probs: ProbTable
    failures: list[str]


def _check_card(card: dict[str, Any], table: FeatureTable, model: Path) -> None:
    """Refuse features that differ from the model card's, naming what differs."""
    expected = card["features"]["tables"]
    if [t["extractor"] for t in expected] != [s.extractor for s in table.sources]:
        want = " + ".join(t["extractor"] for t in expected)
        msg = f"{model}: trained on {want}, given {table.name}; pass the same feature tables"
        raise ModelError(msg)
    for want, got in zip(expected, table.sources, strict=True):
        diffs = []
        if want["extractor_version"] != got.extractor_version:
            diffs.append(f"extractor version {got.extractor_version} ≠ {want['extractor_version']}")
        for key in sorted(set(want["params"]) | set(got.params)):
            if want["params"].get(key) != got.params.get(key):
                diffs.append(f"params.{key} {got.params.get(key)!r} ≠ {want['params'].get(key)!r}")
        if want["feature_names_sha256"] != got.feature_names_sha256:
            diffs.append(
                f"feature names (sha256 {got.feature_names_sha256[:12]}… ≠ "
                f"{want['feature_names_sha256'][:12]}…)"
            )
        if diffs:
            msg = (
                f"{got.path} differs from the model card of {model}: {'; '.join(diffs)}; "
                "recompute the features with the card's parameters"
            )
            raise ModelError(msg)
    if table.names != card["features"]["names"]:
        msg = f"{model}: feature names differ from the card's; recompute the features"
        raise ModelError(msg)


def predict_probs(
    model_path: Path, sources: list[Path], *, captures: Path | None = None, relabel: bool = True
) -> ProbTable:
    """Probabilities of a model on feature tables (or a features folder / dataset).

    A model trained ``--label-with KEY`` gets its labels rebuilt the same way (from the
    captures' params) unless ``relabel`` is off (``--collapse`` scores terrain only).
    """
    from terrainctl.stages.train import load_sources
    from terrainctl.stages.train import relabel as with_params

    model, card = load_model(model_path)
    extractors = [t["extractor"] for t in card["features"]["tables"]]
    params = {t["extractor"]: t["params"] for t in card["features"]["tables"]}
    table = load_sources(
        sources, extractors=extractors, params=params, cache=cache_dir(model_path.parent)
    )
    _check_card(card, table, model_path)
    if card.get("label_with") and relabel:
        cache = cache_dir(model_path.parent)
        table = with_params(table, card["label_with"], captures, sources[0], cache)
    if (problem := find_nan(table)) is not None:
        msg = f"{problem}; drop those samples or fix the extractor's input"
        raise DatasetError(msg)
    proba = np.asarray(model.predict_proba(table.X), dtype=np.float64)
    classes = [str(c) for c in model.classes_]
    if classes != card["classes"]:
        msg = (
            f"{model_path}: the model's classes differ from its card's; they do not belong together"
        )
        raise ModelError(msg)
    keys = {k: table.keys[k] for k in KEY_COLUMNS}
    provenance = {"model": str(model_path), "model_name": card["model"]}
    return ProbTable(proba, classes, keys, table.name, provenance, str(model_path))


def select_split(probs: ProbTable, split: str) -> tuple[ProbTable, str]:
    splits = probs.keys.get("split")
    if split == "auto":
        split = "test" if splits is not None and (splits == "test").any() else "all"
    if split == "all":
        return probs, split
    if splits is None or not (splits == split).any():
        present = sorted({str(s) for s in splits}) if splits is not None else []
        shown = ", ".join(present) or "none"
        msg = f"--split {split}: no such samples (splits present: {shown}; or --split all)"
        raise ConfigError(msg)
    rows = splits == split
    keys = {k: v[rows] for k, v in probs.keys.items()}
    return ProbTable(
        probs.P[rows], probs.classes, keys, probs.source, probs.provenance, probs.path
    ), split


def evaluate(
    sources: list[Path],
    *,
    split: str = "auto",
    minimums: dict[str, float | None] | None = None,
    baseline: Path | None = None,
    max_drop: float = 0.0,
    probs_out: Path | None = None,
    plot: Path | None = None,
    cycles: int = 1,
    collapse: bool = False,
    captures: Path | None = None,
) -> Evaluation:
    """Score a model (``MODEL.skops FEATURES...``) or a probability table (``PROBS``)."""
    if not sources:
        msg = "give MODEL.skops FEATURES..., or one PROBS.parquet"
        raise ConfigError(msg)
    if max_drop < 0:
        msg = f"--max-drop {max_drop}: must be >= 0 (the largest drop allowed)"
        raise ConfigError(msg)
    model_path: Path | None = None
    if sources[0].suffix == ".skops":
        model_path = sources[0]
        if len(sources) < 2:
            msg = f"{model_path}: give the feature table(s) to evaluate it on after the model"
            raise ConfigError(msg)
        probs = predict_probs(model_path, sources[1:], captures=captures, relabel=not collapse)
    elif len(sources) == 1:
        probs = read_probs(sources[0])
    else:
        msg = "several probability tables: combine them with `terrainctl fuse` first"
        raise ConfigError(msg)
    probs, chosen = select_split(probs, split)
    probs, left_out = _leave_out_dropped(probs, model_path)
    if collapse:
        probs = collapse_classes(probs)
    cycles_left = 0
    if cycles > 1:
        probs, cycles_left = multi_cycle(probs, cycles)
    n_in_sample = _in_sample(probs, model_path)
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
    predicted = np.asarray(probs.classes, dtype=object)[np.argmax(probs.P, axis=1)]
    scores = score(labels, predicted, probs.classes)
    index = {c: i for i, c in enumerate(probs.classes)}
    y = np.array([index[label] for label in labels], dtype=np.intp)
    report: dict[str, Any] = {
        "terrainctl_version": __version__,
        "source": probs.source,
        "model": str(model_path) if model_path else probs.provenance.get("model"),
        "split": chosen,
        **scores,
        "ece": expected_calibration_error(probs.P, y),
        "pairing": probs.provenance.get("pairing"),
        "cycles": cycles,
        "cycles_dropped": cycles_left,
        "dropped_classes": left_out,
        "in_sample": None if n_in_sample is None else n_in_sample > 0,
        "n_in_sample": n_in_sample,
    }
    failures = _gate(report, minimums or {})
    report["baseline"] = None
    if baseline is not None:
        before = _read_report(baseline)
        changes, dropped = compare_baseline(report, before, max_drop)
        report["baseline"] = {"path": str(baseline), "max_drop": max_drop, "changes": changes}
        failures += dropped
    report["passed"] = not failures
    report["failures"] = failures
    validate(report, "report", Path("evaluate --json"))
    if probs_out is not None:
        write_probs(probs, probs_out)
    if plot is not None:
        from terrainctl.io.plots import confusion_png

        title = f"{probs.source} · {chosen} · accuracy {report['accuracy']:.3f}"
        confusion_png(report["confusion"], probs.classes, plot, title)
    return Evaluation(report, probs, failures)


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
    rows = ~np.isin(labels.astype(str), list(out))
    keys = {k: v[rows] for k, v in probs.keys.items()}
    return ProbTable(
        probs.P[rows], probs.classes, keys, probs.source, probs.provenance, probs.path
    ), out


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
            f"{probs.path}: --cycles needs recording_id and t_start_ns to find consecutive samples"
        )
        raise DatasetError(msg)
    windows, left = consecutive_windows(probs.keys["recording_id"], probs.keys["t_start_ns"], k)
    if len(windows) == 0:
        msg = f"--cycles {k}: no recording has {k} consecutive samples in this split"
        raise ConfigError(msg)
    labels = probs.keys.get("label")
    if labels is not None and any(len(set(labels[w].tolist())) > 1 for w in windows):
        msg = f"--cycles {k}: a window spans two labels within one recording"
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


def _gate(report: dict[str, Any], minimums: dict[str, float | None]) -> list[str]:
    gates = []
    for metric in GATED:
        minimum = minimums.get(metric)
        if minimum is not None:
            value = float(report[metric])
            gates.append(
                {"metric": metric, "minimum": minimum, "value": value, "passed": value >= minimum}
            )
    report["gates"] = gates
    return check_gates(report, minimums)


def _read_report(path: Path) -> dict[str, Any]:
    return read_document(
        path, "report", "JSON report (write one with --json)", label=f"--baseline {path}"
    )
