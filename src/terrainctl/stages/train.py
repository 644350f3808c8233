"""``terrainctl train``: feature tables → a skops model file and its JSON model card.

Sources are feature tables (several are joined on ``sample_id``: early fusion), or a
captures folder / raw dataset, for which ingest and features run first into a cache.
The final model is fit on the ``train`` split when the table has one, else on every
sample; its cross-validation runs over the same samples (grouped by default).
"""

from __future__ import annotations

import dataclasses
import platform
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from terrainctl import __version__
from terrainctl.core.metrics import score
from terrainctl.core.model_selection import (
    FitResult,
    Selection,
    fit_model,
    groups_per_class,
    select,
)
from terrainctl.core.models import AUTO_PORTFOLIO, ModelSpec, model_spec
from terrainctl.core.resampling import out_of_fold, repeated_splits
from terrainctl.errors import ConfigError, DatasetError
from terrainctl.execution import fold_parallelism
from terrainctl.io.cache import cache_dir
from terrainctl.io.feature_tables import KEY_COLUMNS, FeatureTable, TableInfo, names_sha256
from terrainctl.io.model_store import save_model
from terrainctl.io.probs import ProbTable, write_probs
from terrainctl.stages._inputs import load_sources, relabel, require_finite

PROTOCOLS = ("grouped", "stratified", "split")


@dataclass(frozen=True)
class TrainOptions:
    """What ``terrainctl train`` is asked to do (its options; the same defaults).

    ``search`` fast (coarse-to-fine) or full grid; ``oof_probs`` writes the chosen model's
    out-of-fold probabilities (a probability table); ``drop_small`` leaves out classes
    with fewer than two groups (grouped CV cannot score them) and records them in the card.
    ``repeat`` > 0 also scores ``repeat`` random train/test splits of ``test_size`` with the
    chosen hyper-parameters (seed 001's protocol), and with ``repeat_cycles`` > 1 one
    decision per that many consecutive test samples. ``label_with`` makes each label
    ``<label>/<params[label_with]>`` (e.g. terrain × gait, seed 001 Table IV), the params
    read from ``captures``.
    """

    model: str = "svm-rbf"
    extractors: list[str] | None = None
    scaler: str = "minmax"
    cv: str = "grouped"
    folds: int = 5
    seed: int = 0
    grid: dict[str, list[Any]] | None = None
    search: str = "fast"
    leakage_audit: bool = False
    jobs: int | None = 1
    repeat: int = 0
    test_size: float = 0.5
    repeat_cycles: int = 1
    label_with: str | None = None
    captures: Path | None = None
    keep_going: bool = False
    force: bool = False
    oof_probs: Path | None = None
    drop_small: bool = False


@dataclass(frozen=True)
class TrainProgress:
    """Callbacks for a progress display: the model ``auto`` tries, grid points scored
    (done, total), random splits scored (done, total)."""

    on_model: Callable[[str], None] | None = None
    on_candidate: Callable[[int, int], None] | None = None
    on_split: Callable[[int, int], None] | None = None


def _to_json(value: Any) -> Any:
    """Dataclasses (their ``to_json`` where they have one), dicts and lists → JSON values."""
    if hasattr(value, "to_json"):
        return value.to_json()
    if isinstance(value, TableInfo):
        return value.as_dict()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _to_json(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {k: _to_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_to_json(v) for v in value]
    return value


@dataclass
class CardFeatures:
    """The features the model was trained on: names in column order, their sha256, and
    each table's provenance."""

    names: list[str]
    sha256: str
    tables: list[TableInfo]


@dataclass
class GridReport:
    """The hyper-parameter search: the space, how it was searched, every point scored."""

    space: dict[str, Any]
    search: str
    n_points: int
    fallback: dict[str, Any] | None
    results: list[dict[str, Any]]


@dataclass
class AutoCandidate:
    """One model of ``--model auto``'s portfolio: its CV score, or why it cannot be fit."""

    model: str
    error: str | None = None
    mean: float = 0.0
    std: float = 0.0
    per_fold: list[float] = field(default_factory=list)
    params: dict[str, Any] = field(default_factory=dict)
    n_candidates: int = 0
    time_s: float = 0.0

    def to_json(self) -> dict[str, Any]:
        if self.error is not None:
            return {"model": self.model, "error": self.error}
        names = [f.name for f in dataclasses.fields(self) if f.name != "error"]
        return {name: getattr(self, name) for name in names}


@dataclass
class AutoReport:
    """``--model auto``: the portfolio, the model chosen, every model's row."""

    portfolio: list[str]
    chosen: str
    candidates: list[AutoCandidate]


@dataclass
class OutOfFold:
    """The out-of-fold probability table written (``--oof-probs``) and its accuracy."""

    path: str
    n_samples: int
    protocol: str
    n_folds: int
    accuracy: float


@dataclass
class HeldOut:
    """The final model's scores on the held-out test split."""

    split: str
    n_samples: int
    accuracy: float
    macro_precision: float
    macro_recall: float


@dataclass
class TrainingRows:
    """The samples the final model was fit on."""

    fit_on: str
    n_samples: int
    per_class: dict[str, int]
    n_groups: int
    recording_ids: list[str]
    dropped_classes: dict[str, int]


@dataclass
class ModelCard:
    """The model card (schema ``model_card``): what ``MODEL.card.json`` and ``--json`` hold.

    ``cv``, ``leakage_audit``, ``repeats`` and ``probability`` are the core's reports as
    they come (see :mod:`terrainctl.core.model_selection`).
    """

    terrainctl_version: str
    model: str
    summary: str
    classes: list[str]
    scaler: str
    seed: int
    features: CardFeatures
    params: dict[str, Any]
    grid: GridReport
    cv: dict[str, Any]
    auto: AutoReport | None
    out_of_fold: OutOfFold | None
    leakage_audit: dict[str, Any] | None
    repeats: dict[str, Any] | None
    label_with: str | None
    test: HeldOut | None
    probability: dict[str, Any]
    training: TrainingRows
    library_versions: dict[str, str]
    fit_time_s: float

    def to_json(self) -> dict[str, Any]:
        """The card as a JSON document (the keys and values the card file holds)."""
        return {f.name: _to_json(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @property
    def skipped_recordings(self) -> list[dict[str, str]]:
        """The recordings that failed to ingest, once each (for a raw dataset source)."""
        skipped = {s["source"]: s for t in self.features.tables for s in t.skipped}
        return list(skipped.values())


@dataclass
class TrainResult:
    """What was written (the model file, its card file) and the card."""

    model: Path
    card_path: Path
    card: ModelCard


def _versions() -> dict[str, str]:
    versions = {"python": platform.python_version(), "terrainctl": __version__}
    for package in ("scikit-learn", "numpy", "scipy", "skops"):
        versions[package] = metadata.version(package)
    return versions


def _fit_rows(table: FeatureTable, cv: str) -> tuple[np.ndarray[Any, Any], str]:
    split = table.keys["split"]
    has_train = bool((split == "train").any())
    if cv == "split" and (not has_train or not (split == "test").any()):
        msg = (
            "--cv split needs samples of both the train and the test split "
            "(the manifest's split column); use --cv grouped"
        )
        raise ConfigError(msg)
    if has_train:
        return split == "train", "train"
    return np.ones(len(table), dtype=bool), "all"


def drop_small_classes(table: FeatureTable, rows: np.ndarray[Any, Any]) -> dict[str, int]:
    """``{class: rows of the table}`` of the classes with fewer than two groups among ``rows``
    (the fit rows): grouped cross-validation cannot score them."""
    y = table.labels().astype(str)
    per_class = groups_per_class(y[rows], _groups(table.take(rows)))
    return {c: int((y == c).sum()) for c, n in sorted(per_class.items()) if n < 2}


def _groups(table: FeatureTable) -> np.ndarray[Any, Any]:
    return np.array(
        [
            g if g is not None else r
            for g, r in zip(table.keys["group"], table.keys["recording_id"], strict=True)
        ],
        dtype=object,
    )


@dataclass
class _Rows:
    """The table (less dropped classes) and the rows the model is fit on."""

    table: FeatureTable
    fit: FeatureTable
    y: np.ndarray[Any, Any]
    groups: np.ndarray[Any, Any]
    fit_on: str
    dropped: dict[str, int]
    protocol: str


def _labelled_table(sources: list[Path], cache: Path, options: TrainOptions) -> FeatureTable:
    """The sources' joined feature table, relabelled ``--label-with``, every value finite
    and every sample labelled."""
    table = load_sources(
        sources,
        extractors=options.extractors,
        cache=cache,
        keep_going=options.keep_going,
        force=options.force,
    )
    if options.label_with is not None:
        table = relabel(table, options.label_with, options.captures, sources[0], cache)
    require_finite(table)
    if any(label is None for label in table.keys["label"]):
        msg = f"{table.name}: samples without a label; give every recording a label in the manifest"
        raise DatasetError(msg)
    return table


def _training_rows(table: FeatureTable, options: TrainOptions) -> _Rows:
    """The fit rows (the train split when there is one), less ``--drop-small-classes``'
    classes, and the CV protocol: ``--cv split`` selects hyper-parameters inside the train
    split, grouped where every class has two groups there."""
    rows, fit_on = _fit_rows(table, options.cv)
    dropped: dict[str, int] = {}
    if options.drop_small and options.cv == "grouped":
        dropped = drop_small_classes(table, rows)
        if dropped:
            table = table.take(~np.isin(table.keys["label"].astype(str), list(dropped)))
            rows, fit_on = _fit_rows(table, options.cv)
    fit = table.take(rows)
    y = fit.labels().astype(str)
    groups = _groups(fit)
    if len(set(y.tolist())) < 2:
        only = ", ".join(sorted(set(y.tolist()))) or "none"
        left = f" after --drop-small-classes dropped {', '.join(dropped)}" if dropped else ""
        msg = f"only one class ({only}) in the training samples{left}; "
        msg += "a classifier needs two or more"
        raise ConfigError(msg)
    protocol = options.cv
    if protocol == "split":
        enough = min(groups_per_class(y, groups).values()) >= 2
        protocol = "grouped" if enough else "stratified"
    return _Rows(table, fit, y, groups, fit_on, dropped, protocol)


def _auto(
    features: np.ndarray[Any, Any],
    y: np.ndarray[Any, Any],
    groups: np.ndarray[Any, Any],
    *,
    on_model: Callable[[str], None] | None,
    **options: Any,
) -> tuple[Selection, AutoReport]:
    """Cross-validate every model of AUTO_PORTFOLIO on the same folds; the best and a report.

    Each model searches its default grid; the highest mean fold accuracy wins (ties: the
    earlier model of the portfolio). A model that cannot be fit is reported, not chosen.
    """
    best: Selection | None = None
    rows: list[AutoCandidate] = []
    for name in AUTO_PORTFOLIO:
        if on_model is not None:
            on_model(name)
        start = time.perf_counter()
        try:
            chosen = select(model_spec(name), features, y, groups, **options)
        except ConfigError as err:
            rows.append(AutoCandidate(name, error=str(err)))
            continue
        rows.append(
            AutoCandidate(
                name,
                mean=chosen.cv["mean"],
                std=chosen.cv["std"],
                per_fold=chosen.cv["per_fold"],
                params=_jsonable(chosen.chosen.params),
                n_candidates=len(chosen.candidates),
                time_s=round(time.perf_counter() - start, 3),
            )
        )
        if best is None or chosen.cv["mean"] > best.cv["mean"]:
            best = chosen
    if best is None:
        msg = f"--model auto: no model of the portfolio can be fit ({rows[-1].error})"
        raise ConfigError(msg)
    return best, AutoReport(list(AUTO_PORTFOLIO), best.spec.name, rows)


def _write_oof(
    path: Path,
    spec: ModelSpec,
    chosen: Selection,
    rows: _Rows,
    *,
    output: Path,
    scaler: str,
    seed: int,
    jobs: int,
) -> OutOfFold:
    """Out-of-fold probabilities of the chosen model on the selection's folds → ``path``."""
    fit, y = rows.fit, rows.y
    proba, classes = out_of_fold(
        spec, chosen.chosen.params, fit.X, y, rows.groups, chosen.splits,
        scaler=scaler, seed=seed, jobs=jobs,
    )  # fmt: skip
    keys = {k: fit.keys[k] for k in KEY_COLUMNS}
    provenance = {
        "model": str(output),
        "model_name": spec.name,
        "out_of_fold": True,
        "protocol": chosen.cv["protocol"],
        "n_folds": chosen.cv["n_folds"],
    }
    write_probs(ProbTable(proba, classes, keys, fit.name, provenance, str(path)), path)
    predicted = np.asarray(classes, dtype=object)[np.argmax(proba, axis=1)]
    return OutOfFold(
        str(path), len(y), chosen.cv["protocol"], chosen.cv["n_folds"],
        float(np.mean(predicted == y)),
    )  # fmt: skip


@dataclass
class _Fitted:
    spec: ModelSpec
    result: FitResult
    auto: AutoReport | None
    oof: OutOfFold | None


def _select_and_fit(
    spec: ModelSpec | None,
    rows: _Rows,
    output: Path,
    options: TrainOptions,
    progress: TrainProgress,
) -> _Fitted:
    """Cross-validate the grid (or every model of ``auto``), fit the chosen one on every
    fit row, and write its out-of-fold probabilities when asked."""
    o = options
    x, y, groups = rows.fit.X, rows.y, rows.groups
    with fold_parallelism(o.jobs, len(y)) as n_jobs:
        common: dict[str, Any] = {
            "scaler": o.scaler, "protocol": rows.protocol, "folds": o.folds, "seed": o.seed,
            "search": o.search, "jobs": n_jobs,
        }  # fmt: skip
        auto = None
        if spec is None:
            chosen, auto = _auto(x, y, groups, on_model=progress.on_model, **common)
            spec = chosen.spec
        else:
            chosen = select(spec, x, y, groups, grid=o.grid, on_candidate=progress.on_candidate,
                            **common)  # fmt: skip
        result = fit_model(
            spec, x, y, groups, scaler=o.scaler, protocol=rows.protocol, folds=o.folds,
            seed=o.seed, audit=o.leakage_audit, jobs=n_jobs, selection=chosen,
        )  # fmt: skip
        oof = None
        if o.oof_probs is not None:
            oof = _write_oof(o.oof_probs, spec, chosen, rows, output=output, scaler=o.scaler,
                             seed=o.seed, jobs=n_jobs)  # fmt: skip
    return _Fitted(spec, result, auto, oof)


def _repeats(
    fitted: _Fitted, rows: _Rows, options: TrainOptions, progress: TrainProgress
) -> dict[str, Any]:
    """``--repeat``: the chosen hyper-parameters scored on random train/test splits."""
    fit = rows.fit
    return repeated_splits(
        fitted.spec, fitted.result.best_params, fit.X, rows.y, rows.groups,
        scaler=options.scaler, protocol=rows.protocol, repeats=options.repeat,
        test_size=options.test_size, seed=options.seed, on_split=progress.on_split,
        cycles=options.repeat_cycles, recordings=fit.keys["recording_id"],
        times_ns=fit.keys["t_start_ns"], collapse=options.label_with is not None,
    )  # fmt: skip


def _held_out(rows: _Rows, result: FitResult) -> HeldOut | None:
    """The final model on the test split, when it was fit on the train split."""
    held_out = rows.table.keys["split"] == "test"
    if rows.fit_on != "train" or not held_out.any():
        return None
    heldout = rows.table.take(held_out)
    predicted = result.pipeline.predict(heldout.X)
    s = score(heldout.labels().astype(str), predicted, result.classes)
    return HeldOut(
        "test", int(held_out.sum()), s["accuracy"], s["macro_precision"], s["macro_recall"]
    )


def _card(
    fitted: _Fitted,
    rows: _Rows,
    options: TrainOptions,
    repeats: dict[str, Any] | None,
    start: float,
) -> ModelCard:
    spec, result, table = fitted.spec, fitted.result, rows.table
    grid = GridReport(
        space=_jsonable(options.grid if options.grid is not None else spec.grid),
        search=result.search["search"],
        n_points=result.search["n_points"],
        fallback=_jsonable(result.search.get("fallback")),
        results=[
            {"params": _jsonable(c.params), "mean": c.mean, "std": c.std, "per_fold": c.scores}
            for c in result.candidates
        ],
    )
    training = TrainingRows(
        fit_on=rows.fit_on,
        n_samples=len(rows.fit),
        per_class=dict(sorted(Counter(rows.y.tolist()).items())),
        n_groups=len(set(rows.groups.tolist())),
        recording_ids=sorted(set(rows.fit.keys["recording_id"].tolist())),
        dropped_classes=rows.dropped,
    )
    return ModelCard(
        terrainctl_version=__version__,
        model=spec.name,
        summary=spec.summary,
        classes=result.classes,
        scaler=options.scaler,
        seed=options.seed,
        features=CardFeatures(table.names, names_sha256(table.names), list(table.sources)),
        params=_jsonable(result.best_params),
        grid=grid,
        cv=result.cv,
        auto=fitted.auto,
        out_of_fold=fitted.oof,
        leakage_audit=result.audit,
        repeats=repeats,
        label_with=options.label_with,
        test=_held_out(rows, result),
        probability=result.probability,
        training=training,
        library_versions=_versions(),
        fit_time_s=round(time.perf_counter() - start, 3),
    )


def train(
    sources: list[Path],
    output: Path,
    options: TrainOptions | None = None,
    progress: TrainProgress | None = None,
) -> TrainResult:
    """Fit ``options.model`` (or ``auto``: the best of AUTO_PORTFOLIO) on the sources'
    feature table; write ``output`` and its card beside it."""
    options = options or TrainOptions()
    progress = progress or TrainProgress()
    if options.cv not in PROTOCOLS:
        msg = (
            f"cross-validation protocol {options.cv!r}: unknown "
            f"(use {', '.join(PROTOCOLS[:-1])} or {PROTOCOLS[-1]})"
        )
        raise ConfigError(msg, param="cross-validation protocol")
    spec = None if options.model == "auto" else model_spec(options.model)
    if spec is None and options.grid is not None:
        msg = "--model auto searches each model's default grid; drop --grid"
        raise ConfigError(msg)
    table = _labelled_table(sources, cache_dir(output.parent), options)
    start = time.perf_counter()
    rows = _training_rows(table, options)
    fitted = _select_and_fit(spec, rows, output, options, progress)
    repeats = _repeats(fitted, rows, options, progress) if options.repeat else None
    card = _card(fitted, rows, options, repeats, start)
    card_file = save_model(fitted.result.pipeline, card.to_json(), output)
    return TrainResult(output, card_file, card)


def _jsonable(value: Any) -> Any:
    """numpy scalars and tuples in grids → plain JSON values."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value
