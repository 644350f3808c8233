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

from dataclasses import asdict, dataclass, field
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
from terrainctl.stages._inputs import select_split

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
class RuleScores:
    """Scores of one fused decision against the labels."""

    accuracy: float
    macro_precision: float
    macro_recall: float


@dataclass
class SubsetScores:
    """One modality subset: every rule's scores (``single`` for one modality), the best."""

    modalities: list[str]
    rules: dict[str, RuleScores]
    best: str


@dataclass
class StageScores:
    """One acquisition stage (``--stage``): its modalities and its best rule's scores."""

    modalities: list[str]
    best: str
    scores: RuleScores

    def to_json(self) -> dict[str, Any]:
        return {"modalities": self.modalities, "best": self.best} | asdict(self.scores)


@dataclass
class CalibrationChange:
    """One modality's expected calibration error before and after recalibration."""

    before: float
    after: float


@dataclass
class Stacking:
    """How the learned combiner was scored, or why it was not (``skipped``)."""

    combiner: str = ""
    protocol: str = ""
    n_folds: int = 0
    skipped: str | None = None

    def to_json(self) -> dict[str, Any]:
        if self.skipped is not None:
            return {"skipped": self.skipped}
        return {"combiner": self.combiner, "protocol": self.protocol, "n_folds": self.n_folds}


@dataclass
class Written:
    """The fused probability table written (``-o``) and the rule that made it."""

    rule: str
    path: str


@dataclass
class FuseResult:
    """Scores per rule (all modalities), per subset, per stage, and what was written;
    :meth:`to_json` is ``fuse --json``."""

    names: list[str]
    classes: list[str]
    pairing: str
    split: str
    n_samples: int
    unpaired: dict[str, int]
    rules: dict[str, RuleScores]
    subsets: list[SubsetScores] = field(default_factory=list)
    stages: list[StageScores] = field(default_factory=list)
    calibration: dict[str, CalibrationChange] | None = None
    stacking: Stacking | None = None
    written: Written | None = None
    flags: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        doc = asdict(self)
        doc["stages"] = [s.to_json() for s in self.stages]
        doc["stacking"] = None if self.stacking is None else self.stacking.to_json()
        return doc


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


def _scores(paired: Paired, members: list[int], rule: str) -> RuleScores:
    fused = paired.P[members[0]] if len(members) == 1 else combine(paired.P[members], rule)
    return _scored(paired, fused)


def _scored(paired: Paired, fused: NDArray[np.float64]) -> RuleScores:
    predicted = np.asarray(paired.classes, dtype=object)[decide(fused)]
    s = score(paired.labels, predicted, paired.classes)
    return RuleScores(s["accuracy"], s["macro_precision"], s["macro_recall"])


def _best(rules: dict[str, RuleScores]) -> str:
    """The rule with the highest accuracy; ties go to the earlier rule of ALL_RULES."""
    return max(rules, key=lambda r: (rules[r].accuracy, -ALL_RULES.index(r)))


def stack(paired: Paired, *, folds: int = 5, seed: int = 0) -> tuple[NDArray[np.float64], Stacking]:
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
    return fused, Stacking("logistic regression over log-probabilities", protocol, len(splits))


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


def _read_tables(paths: list[Path], split: str) -> tuple[list[ProbTable], str]:
    """The probability tables cut to one split for all (``auto``: test when each has it)."""
    raw = [read_probs(path) for path in paths]
    if split == "auto":
        has_test = all(
            t.keys.get("split") is not None and (t.keys["split"] == "test").any() for t in raw
        )
        split = "test" if has_test else "all"
    return [select_split(t, split)[0] for t in raw], split


def _score_rules(
    paired: Paired, rule: str, seed: int
) -> tuple[dict[str, RuleScores], NDArray[np.float64] | None, Stacking | None]:
    """Every asked rule scored on all modalities; stacking's out-of-fold probabilities."""
    everyone = list(range(len(paired.names)))
    fixed = RULES if rule == "all" else tuple(r for r in (rule,) if r in RULES)
    rules = {r: _scores(paired, everyone, r) for r in fixed}
    if rule not in ("all", "stacking"):
        return rules, None, None
    try:
        stacked, stacking = stack(paired, seed=seed)
    except ConfigError as err:
        if rule == "stacking":
            msg = f"--rule stacking cannot be cross-validated here: {err}"
            raise ConfigError(msg) from None
        return rules, None, Stacking(skipped=str(err))  # too few samples: the fixed rules only
    rules["stacking"] = _scored(paired, stacked)
    return rules, stacked, stacking


def _by_rule(paired: Paired, members: list[int]) -> tuple[dict[str, RuleScores], str]:
    """Every fixed rule over ``members`` (``single`` for one) and the best of them."""
    if len(members) == 1:
        return {"single": _scores(paired, members, "single")}, "single"
    by_rule = {r: _scores(paired, members, r) for r in RULES}
    return by_rule, _best(by_rule)


def _subsets(paired: Paired) -> list[SubsetScores]:
    out = []
    for members in modality_subsets(paired.names):
        by_rule, best = _by_rule(paired, [paired.names.index(m) for m in members])
        out.append(SubsetScores(list(members), by_rule, best))
    return out


def _stages(paired: Paired, stages: list[str]) -> list[StageScores]:
    out = []
    for stage in _parse_stages(stages, paired.names):
        by_rule, best = _by_rule(paired, stage)
        out.append(StageScores([paired.names[m] for m in stage], best, by_rule[best]))
    return out


def _write(
    output: Path,
    paired: Paired,
    result: FuseResult,
    rule: str,
    stacked: NDArray[np.float64] | None,
    paths: list[Path],
    calibrate: str | None,
) -> Written:
    """The fused probability table of ``rule`` (``all``: the best) → ``output``."""
    written = rule if rule != "all" else _best(result.rules)
    fused = stacked if written == "stacking" and stacked is not None else combine(paired.P, written)
    provenance = {
        "rule": written,
        "pairing": result.pairing,
        "inputs": [str(p) for p in paths],
        "calibrate": calibrate,
        "flags": result.flags,
    }
    source = "+".join(paired.names)
    write_probs(ProbTable(fused, paired.classes, paired.keys, source, provenance, str(output)),
                output)  # fmt: skip
    return Written(written, str(output))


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
    tables, chosen = _read_tables(paths, split)
    paired = pair(tables, align, tolerance_s)
    calibration = _calibrate(paired, calibrate, seed) if calibrate is not None else None
    rules, stacked, stacking = _score_rules(paired, rule, seed)
    result = FuseResult(
        paired.names, paired.classes, align, chosen, int(paired.P.shape[1]), paired.unpaired,
        rules, calibration=calibration, stacking=stacking,
    )  # fmt: skip
    if align == "by-label":
        result.flags.append(BY_LABEL_FLAG)
    if subsets:
        result.subsets = _subsets(paired)
    result.stages = _stages(paired, stages or [])
    if output is not None:
        result.written = _write(output, paired, result, rule, stacked, paths, calibrate)
    return result


def _calibrate(paired: Paired, method: str, seed: int) -> dict[str, CalibrationChange]:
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
        report[name] = CalibrationChange(before, expected_calibration_error(paired.P[r], y))
    return report
