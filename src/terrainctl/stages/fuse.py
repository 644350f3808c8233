"""``terrainctl fuse``: probability tables of several classifiers → one decision.

Samples are paired by shared ``sample_id`` (``key``), by nearest time within the same
recording (``nearest``), or — only to reproduce tables of papers whose modalities were
recorded separately — by position within each true class (``by-label``), which the
report flags. Each rule of :mod:`terrainctl.core.fusion` is scored on the paired samples, and
beside them a learned combiner, ``stacking``: logistic regression over the classifiers'
log-probabilities, scored out of fold (folds grouped by run where every class has two);
``subsets`` scores every modality subset (seed 000 Tables 3–4, a modality-dropout
report), ``stages`` the data-acquisition scenario of seed 000 §4.3.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrainctl.core.fusion import (
    RULES,
    align_by_key,
    align_by_label,
    align_nearest,
    combine,
    decide,
    modality_subsets,
)
from terrainctl.core.metrics import score
from terrainctl.errors import ConfigError, DatasetError
from terrainctl.io.probs import ProbTable, read_probs, write_probs
from terrainctl.stages.evaluate import select_split

ALIGNS = ("key", "nearest", "by-label")
LEARNED = ("stacking",)
ALL_RULES = RULES + LEARNED
_FLOOR = 1e-6  # log-probability floor of the stacking features
BY_LABEL_FLAG = (
    "by-label pairing: samples of different modalities were paired within each true "
    "class, not observed together — valid only for reproducing the papers' tables"
)


@dataclass
class Paired:
    """R probability tables cut to the same m samples: ``P`` (R, m, k)."""

    names: list[str]
    classes: list[str]
    P: NDArray[np.float64]
    labels: NDArray[Any]
    groups: list[NDArray[Any]]
    keys: dict[str, NDArray[Any]]
    unpaired: dict[str, int]


@dataclass
class FuseResult:
    """Scores per rule (all modalities), per subset, per stage, and what was written."""

    names: list[str]
    classes: list[str]
    pairing: str
    split: str
    n_samples: int
    unpaired: dict[str, int]
    rules: dict[str, dict[str, float]]
    subsets: list[dict[str, Any]] = field(default_factory=list)
    stages: list[dict[str, Any]] = field(default_factory=list)
    calibration: dict[str, dict[str, float]] | None = None
    stacking: dict[str, Any] | None = None
    written: dict[str, str] | None = None
    flags: list[str] = field(default_factory=list)


def _names(tables: list[ProbTable]) -> list[str]:
    names = [t.source for t in tables]
    if len(set(names)) < len(names):
        names = [f"{t.source}:{Path(t.path).stem}" for t in tables]
    if len(set(names)) < len(names):
        paths = [str(Path(t.path).resolve()) for t in tables]
        if len(set(paths)) < len(paths):
            msg = "the same probability table is given twice"
            raise ConfigError(msg)
        names = [f"{t.source}#{i + 1}" for i, t in enumerate(tables)]
    return names


def _same_classes(tables: list[ProbTable]) -> list[str]:
    classes = sorted(tables[0].classes)
    for t in tables[1:]:
        if set(t.classes) != set(classes):
            extra = sorted(set(t.classes) - set(classes))
            lacks = sorted(set(classes) - set(t.classes))
            detail = "; ".join(
                p
                for p in (
                    f"has {', '.join(extra)}" if extra else "",
                    f"lacks {', '.join(lacks)}" if lacks else "",
                )
                if p
            )
            msg = (
                f"{t.path}: classes differ from {tables[0].path} ({detail}); "
                "fuse classifiers trained on the same classes"
            )
            raise DatasetError(msg)
    return classes


def _column_order(table: ProbTable, classes: list[str]) -> NDArray[np.float64]:
    order = [table.classes.index(c) for c in classes]
    return table.P[:, order]


def pair(tables: list[ProbTable], align: str, tolerance_s: float = 0.0) -> Paired:
    """Align the tables' samples and stack their probabilities."""
    if len(tables) < 2:
        msg = "fusion needs two or more probability tables"
        raise ConfigError(msg)
    names = _names(tables)
    classes = _same_classes(tables)
    for t in tables:
        if t.labels() is None:
            msg = f"{t.path}: samples without a label; fusion is scored against labels"
            raise DatasetError(msg)
    if align == "key":
        idx = align_by_key([t.keys["sample_id"].astype(str) for t in tables])
        hint = "no sample_id in common; try --align nearest (same recording, nearest time)"
    elif align == "nearest":
        for t in tables:
            if "recording_id" not in t.keys or "t_start_ns" not in t.keys:
                msg = f"{t.path}: --align nearest needs recording_id and t_start_ns columns"
                raise DatasetError(msg)
        idx = align_nearest(
            [t.keys["recording_id"].astype(str) for t in tables],
            [t.keys["t_start_ns"] for t in tables],
            round(tolerance_s * 1e9),
        )
        hint = (
            f"no samples of the same recording within --tolerance {tolerance_s} s; "
            "modalities recorded separately can only be paired --align by-label"
        )
    elif align == "by-label":
        idx = align_by_label([t.labels().astype(str) for t in tables])  # type: ignore[union-attr]
        hint = "no class is present in every table"
    else:
        msg = f"--align {align!r}: unknown (use {', '.join(ALIGNS)})"
        raise ConfigError(msg)
    if len(idx[0]) == 0:
        raise DatasetError(hint)
    labels = tables[0].keys["label"][idx[0]]
    if align != "by-label":
        for t, rows in zip(tables[1:], idx[1:], strict=True):
            differ = int((t.keys["label"][rows] != labels).sum())
            if differ:
                msg = f"{t.path}: {differ} paired sample(s) labelled unlike in {tables[0].path}"
                raise DatasetError(msg)
    stacked = np.stack(
        [_column_order(t, classes)[rows] for t, rows in zip(tables, idx, strict=True)]
    )
    groups = [_groups(t)[rows] for t, rows in zip(tables, idx, strict=True)]
    keys = {k: v[idx[0]] for k, v in tables[0].keys.items()}
    unpaired = {n: len(t) - len(rows) for n, t, rows in zip(names, tables, idx, strict=True)}
    return Paired(names, classes, stacked, labels, groups, keys, unpaired)


def _groups(table: ProbTable) -> NDArray[Any]:
    for key in ("group", "recording_id", "sample_id"):
        if key in table.keys and all(v is not None for v in table.keys[key]):
            return table.keys[key]
    return np.arange(len(table))


def _scores(paired: Paired, members: list[int], rule: str) -> dict[str, float]:
    fused = paired.P[members[0]] if len(members) == 1 else combine(paired.P[members], rule)
    return _scored(paired, fused)


def _scored(paired: Paired, fused: NDArray[np.float64]) -> dict[str, float]:
    predicted = np.asarray(paired.classes, dtype=object)[decide(fused)]
    s = score(paired.labels, predicted, paired.classes)
    return {
        "accuracy": s["accuracy"],
        "macro_precision": s["macro_precision"],
        "macro_recall": s["macro_recall"],
    }


def _best(rules: dict[str, dict[str, float]]) -> str:
    """The rule with the highest accuracy; ties go to the earlier rule of ALL_RULES."""
    return max(rules, key=lambda r: (rules[r]["accuracy"], -ALL_RULES.index(r)))


def stack(
    paired: Paired, *, folds: int = 5, seed: int = 0
) -> tuple[NDArray[np.float64], dict[str, Any]]:
    """Out-of-fold stacked probabilities (m, k): logistic regression over the R tables'
    log-probabilities (m, R·k), each sample predicted by a combiner fit on other folds.

    Folds are grouped (the first table's group, else recording) when every class has two
    or more groups, else stratified; the returned info says which.
    """
    from sklearn.linear_model import LogisticRegression

    from terrainctl.core.model_selection import cv_splits, groups_per_class

    y = np.asarray(paired.labels, dtype=str)
    groups = np.asarray(paired.groups[0], dtype=object)
    protocol = "grouped" if min(groups_per_class(y, groups).values()) >= 2 else "stratified"
    splits = cv_splits(protocol, y, groups, folds=folds, seed=seed)
    x = np.log(np.maximum(np.concatenate(list(paired.P), axis=1), _FLOOR))
    fused = np.zeros((len(y), len(paired.classes)))
    for train, test in splits:
        model = LogisticRegression(max_iter=5000, random_state=seed).fit(x[train], y[train])
        columns = np.array([paired.classes.index(str(c)) for c in model.classes_], dtype=np.intp)
        fused[np.ix_(test, columns)] = model.predict_proba(x[test])
    info = {"combiner": "logistic regression over log-probabilities", "protocol": protocol,
            "n_folds": len(splits)}  # fmt: skip
    return fused, info


def _parse_stages(stages: list[str], names: list[str]) -> list[list[int]]:
    """``["a,b", "+c"]`` → cumulative member lists ``[[a, b], [a, b, c]]``."""
    out: list[list[int]] = []
    for stage in stages:
        add = stage.startswith("+")
        members = list(out[-1]) if add and out else []
        for name in stage.removeprefix("+").split(","):
            if name.strip() not in names:
                known = ", ".join(names)
                msg = f"--stage {stage!r}: {name.strip()!r} is not a fused table ({known})"
                raise ConfigError(msg)
            members.append(names.index(name.strip()))
        out.append(list(dict.fromkeys(members)))
    return out


def fuse(
    paths: list[Path],
    *,
    rule: str = "product",
    align: str = "key",
    tolerance_s: float = 0.0,
    split: str = "auto",
    subsets: bool = False,
    stages: list[str] | None = None,
    calibrate: str | None = None,
    seed: int = 0,
    output: Path | None = None,
) -> FuseResult:
    """Pair the tables, score the rules, optionally write the fused probability table."""
    if rule != "all" and rule not in ALL_RULES:
        msg = f"--rule {rule!r}: unknown (use {', '.join(ALL_RULES)} or all)"
        raise ConfigError(msg)
    raw = [read_probs(path) for path in paths]
    if split == "auto":
        # one choice for every table: test when each has test samples
        has_test = all(
            t.keys.get("split") is not None and (t.keys["split"] == "test").any() for t in raw
        )
        split = "test" if has_test else "all"
    tables = [select_split(t, split)[0] for t in raw]
    chosen = split
    paired = pair(tables, align, tolerance_s)
    calibration = None
    if calibrate is not None:
        calibration = _calibrate(paired, calibrate, seed)
    everyone = list(range(len(paired.names)))
    fixed = RULES if rule == "all" else tuple(r for r in (rule,) if r in RULES)
    rules = {r: _scores(paired, everyone, r) for r in fixed}
    stacked, stacking = None, None
    if rule in ("all", "stacking"):
        try:
            stacked, stacking = stack(paired, seed=seed)
        except ConfigError as err:
            if rule == "stacking":
                msg = f"--rule stacking cannot be cross-validated here: {err}"
                raise ConfigError(msg) from None
            stacking = {"skipped": str(err)}  # too few samples: the fixed rules only
        else:
            rules["stacking"] = _scored(paired, stacked)
    result = FuseResult(
        paired.names,
        paired.classes,
        align,
        chosen,
        int(paired.P.shape[1]),
        paired.unpaired,
        rules,
        calibration=calibration,
        stacking=stacking,
    )
    if align == "by-label":
        result.flags.append(BY_LABEL_FLAG)
    if subsets:
        for members in modality_subsets(paired.names):
            idx = [paired.names.index(m) for m in members]
            by_rule = {r: _scores(paired, idx, r) for r in (RULES if len(idx) > 1 else ("single",))}
            result.subsets.append(
                {
                    "modalities": list(members),
                    "rules": by_rule,
                    "best": _best(by_rule) if len(idx) > 1 else "single",
                }
            )
    for stage in _parse_stages(stages or [], paired.names):
        by_rule = {r: _scores(paired, stage, r) for r in (RULES if len(stage) > 1 else ("single",))}
        best = _best(by_rule) if len(stage) > 1 else "single"
        result.stages.append(
            {"modalities": [paired.names[m] for m in stage], "best": best, **by_rule[best]}
        )
    if output is not None:
        written = rule if rule != "all" else _best(rules)
        fused = (
            stacked if written == "stacking" and stacked is not None else combine(paired.P, written)
        )
        provenance = {
            "rule": written,
            "pairing": align,
            "inputs": [str(p) for p in paths],
            "calibrate": calibrate,
            "flags": result.flags,
        }
        write_probs(
            ProbTable(
                fused, paired.classes, paired.keys, "+".join(paired.names), provenance, str(output)
            ),
            output,
        )
        result.written = {"rule": written, "path": str(output)}
    return result


def _calibrate(paired: Paired, method: str, seed: int) -> dict[str, dict[str, float]]:
    """Recalibrate each modality cross-fitted by group; ECE before and after."""
    from terrainctl.core.calibration import calibrate_cross_fitted, expected_calibration_error

    index = {c: i for i, c in enumerate(paired.classes)}
    y = np.array([index[label] for label in paired.labels], dtype=np.intp)
    report = {}
    for r, name in enumerate(paired.names):
        before = expected_calibration_error(paired.P[r], y)
        paired.P[r] = calibrate_cross_fitted(
            paired.P[r], y, paired.groups[r], method=method, seed=seed
        )
        report[name] = {"before": before, "after": expected_calibration_error(paired.P[r], y)}
    return report
