"""``terrainctl train``: feature tables → a skops model file and its JSON model card.

Sources are feature tables (several are joined on ``sample_id``: early fusion), or a
captures folder / raw dataset, for which ingest and features run first into a cache.
The final model is fit on the ``train`` split when the table has one, else on every
sample; its cross-validation runs over the same samples (grouped by default).
"""

from __future__ import annotations

import platform
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from terrainctl import __version__
from terrainctl.core.metrics import score
from terrainctl.core.model_selection import (
    Selection,
    fit_model,
    groups_per_class,
    out_of_fold,
    repeated_splits,
    select,
)
from terrainctl.core.models import AUTO_PORTFOLIO, ModelSpec, model_spec
from terrainctl.errors import ConfigError, DatasetError
from terrainctl.execution import fold_parallelism
from terrainctl.io.cache import cache_dir, captures_cache, features_cache
from terrainctl.io.feature_tables import (
    KEY_COLUMNS,
    FeatureTable,
    find_nan,
    join_tables,
    names_sha256,
    read_feature_table,
)
from terrainctl.io.model_store import save_model
from terrainctl.io.probs import ProbTable, write_probs


@dataclass
class TrainSummary:
    """What was written and the card that describes it."""

    model: Path
    card_path: Path
    card: dict[str, Any]


def load_sources(
    sources: list[Path],
    *,
    extractors: list[str] | None,
    cache: Path,
    params: dict[str, dict[str, Any]] | None = None,
    keep_going: bool = False,
) -> FeatureTable:
    """Feature tables from files, a features folder, captures or a raw dataset.

    For captures or a raw dataset the ``extractors`` run (with ``params``) into ``cache``,
    reusing tables whose inputs and parameters are unchanged; a raw dataset's recording
    that fails to ingest is an error unless ``keep_going``. Zero samples is an error.
    """
    tables: list[FeatureTable] = []
    for source in sources:
        if source.is_file():
            tables.append(read_feature_table(source))
            continue
        if not source.is_dir():
            msg = f"{source}: no such feature table or dataset directory"
            raise DatasetError(msg)
        tables += _from_directory(source, extractors, cache, params, keep_going)
    table = join_tables(tables)
    if len(table) == 0:
        why = "every recording gave no sample (see the dropped counts of `terrainctl features`)"
        if len(tables) > 1 and all(len(t) for t in tables):
            why = "its tables share no sample_id"
        where = ", ".join(s.path for s in table.sources) or "the feature table"
        msg = f"{where}: the feature table has 0 rows: {why}; nothing to learn or score"
        raise DatasetError(msg)
    return table


def _from_directory(
    source: Path,
    extractors: list[str] | None,
    cache: Path,
    params: dict[str, dict[str, Any]] | None,
    keep_going: bool = False,
) -> list[FeatureTable]:
    existing = sorted(source.glob("*.parquet"))
    is_features = existing and not (source / "recordings.parquet").is_file()
    if is_features:
        if not extractors:
            names = ", ".join(p.stem for p in existing)
            msg = f"{source}: a features folder; choose a table with --extractor ({names})"
            raise ConfigError(msg)
        missing = [e for e in extractors if not (source / f"{e}.parquet").is_file()]
        if missing:
            msg = f"{source}: no {missing[0]}.parquet; compute it with `terrainctl features`"
            raise DatasetError(msg)
        return [read_feature_table(source / f"{e}.parquet") for e in extractors]
    from terrainctl.stages._inputs import captures_of
    from terrainctl.stages.features import extract_features

    captures = captures_of(source, cache, keep_going=keep_going)
    summaries = extract_features(
        captures, features_cache(cache), extractors=extractors, params=params, reuse=True
    )
    return [read_feature_table(s.path) for s in summaries]


def relabel(
    table: FeatureTable, key: str, captures: Path | None, source: Path, cache: Path
) -> FeatureTable:
    """Labels ``<label>/<params[key]>`` from each recording's manifest params."""
    from terrainctl.io.capture_reader import find_captures, recording_params

    if captures is None and (captures_cache(cache) / "recordings.parquet").is_file():
        captures = captures_cache(cache)
    where = find_captures(source, captures, f"the {key!r} of each recording")
    params = recording_params(where)
    labels = []
    for rid, label in zip(table.keys["recording_id"], table.keys["label"], strict=True):
        value = params.get(rid, {}).get(key)
        if value is None:
            msg = f"recording {rid}: no {key!r} in its manifest params (--label-with {key})"
            raise DatasetError(msg)
        labels.append(f"{label}/{value}")
    keys = table.keys | {"label": np.array(labels, dtype=object)}
    return FeatureTable(table.X, table.names, keys, table.sources)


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


def _auto(
    features: np.ndarray[Any, Any],
    y: np.ndarray[Any, Any],
    groups: np.ndarray[Any, Any],
    *,
    on_model: Callable[[str], None] | None,
    **options: Any,
) -> tuple[Selection, dict[str, Any]]:
    """Cross-validate every model of AUTO_PORTFOLIO on the same folds; the best and a report.

    Each model searches its default grid; the highest mean fold accuracy wins (ties: the
    earlier model of the portfolio). A model that cannot be fit is reported, not chosen.
    """
    best: Selection | None = None
    rows: list[dict[str, Any]] = []
    for name in AUTO_PORTFOLIO:
        if on_model is not None:
            on_model(name)
        start = time.perf_counter()
        try:
            chosen = select(model_spec(name), features, y, groups, **options)
        except ConfigError as err:
            rows.append({"model": name, "error": str(err)})
            continue
        rows.append(
            {
                "model": name,
                "mean": chosen.cv["mean"],
                "std": chosen.cv["std"],
                "per_fold": chosen.cv["per_fold"],
                "params": _jsonable(chosen.chosen.params),
                "n_candidates": len(chosen.candidates),
                "time_s": round(time.perf_counter() - start, 3),
            }
        )
        if best is None or chosen.cv["mean"] > best.cv["mean"]:
            best = chosen
    if best is None:
        msg = f"--model auto: no model of the portfolio can be fit ({rows[-1]['error']})"
        raise ConfigError(msg)
    return best, {"portfolio": list(AUTO_PORTFOLIO), "chosen": best.spec.name, "candidates": rows}


def _write_oof(
    path: Path,
    spec: ModelSpec,
    chosen: Selection,
    fit: FeatureTable,
    y: np.ndarray[Any, Any],
    groups: np.ndarray[Any, Any],
    *,
    output: Path,
    scaler: str,
    seed: int,
    jobs: int,
) -> dict[str, Any]:
    """Out-of-fold probabilities of the chosen model on the selection's folds → ``path``."""
    proba, classes = out_of_fold(
        spec, chosen.chosen.params, fit.X, y, groups, chosen.splits,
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
    return {
        "path": str(path),
        "n_samples": len(y),
        "protocol": chosen.cv["protocol"],
        "n_folds": chosen.cv["n_folds"],
        "accuracy": float(np.mean(predicted == y)),
    }


def train(
    sources: list[Path],
    output: Path,
    *,
    model: str = "svm-rbf",
    extractors: list[str] | None = None,
    scaler: str = "minmax",
    cv: str = "grouped",
    folds: int = 5,
    seed: int = 0,
    grid: dict[str, list[Any]] | None = None,
    leakage_audit: bool = False,
    jobs: int | None = 1,
    on_candidate: Callable[[int, int], None] | None = None,
    repeat: int = 0,
    test_size: float = 0.5,
    label_with: str | None = None,
    captures: Path | None = None,
    on_split: Callable[[int, int], None] | None = None,
    cycles: int = 1,
    keep_going: bool = False,
    search: str = "fast",
    oof_probs: Path | None = None,
    drop_small: bool = False,
    on_model: Callable[[str], None] | None = None,
) -> TrainSummary:
    """Fit ``model`` (or ``auto``: the best of AUTO_PORTFOLIO) and write ``output`` + card.

    ``search`` fast (coarse-to-fine) or full grid; ``oof_probs`` writes the chosen model's
    out-of-fold probabilities (a probability table); ``drop_small`` leaves out classes
    with fewer than two groups (grouped CV cannot score them) and records them in the card.

    ``repeat`` > 0 also scores ``repeat`` random train/test splits with the chosen
    hyper-parameters (seed 001's protocol). ``label_with`` makes each label
    ``<label>/<params[label_with]>`` (e.g. terrain × gait, seed 001 Table IV).
    """
    spec = None if model == "auto" else model_spec(model)
    cache = cache_dir(output.parent)
    table = load_sources(sources, extractors=extractors, cache=cache, keep_going=keep_going)
    if label_with is not None:
        table = relabel(table, label_with, captures, sources[0], cache)
    if (problem := find_nan(table)) is not None:
        msg = f"{problem}; drop those samples or fix the extractor's input"
        raise DatasetError(msg)
    if any(label is None for label in table.keys["label"]):
        msg = f"{table.name}: samples without a label; give every recording a label in the manifest"
        raise DatasetError(msg)
    start = time.perf_counter()
    rows, fit_on = _fit_rows(table, cv)
    dropped: dict[str, int] = {}
    if drop_small and cv == "grouped":
        dropped = drop_small_classes(table, rows)
        if dropped:
            table = table.take(~np.isin(table.keys["label"].astype(str), list(dropped)))
            rows, fit_on = _fit_rows(table, cv)
    fit = table.take(rows)
    y = fit.labels().astype(str)
    groups = _groups(fit)
    n_groups = len(set(groups.tolist()))
    if len(set(y.tolist())) < 2:
        only = ", ".join(sorted(set(y.tolist()))) or "none"
        left = f" after --drop-small-classes dropped {', '.join(dropped)}" if dropped else ""
        msg = f"only one class ({only}) in the training samples{left}; "
        msg += "a classifier needs two or more"
        raise ConfigError(msg)
    # --cv split selects hyper-parameters inside the train split: grouped where it can be
    enough = min(groups_per_class(y, groups).values()) >= 2
    protocol = cv if cv != "split" else ("grouped" if enough else "stratified")
    with fold_parallelism(jobs, len(y)) as n_jobs:
        options: dict[str, Any] = {
            "scaler": scaler, "protocol": protocol, "folds": folds, "seed": seed,
            "search": search, "jobs": n_jobs,
        }  # fmt: skip
        auto = None
        if spec is None:
            if grid is not None:
                msg = "--model auto searches each model's default grid; drop --grid"
                raise ConfigError(msg)
            chosen, auto = _auto(fit.X, y, groups, on_model=on_model, **options)
            spec = chosen.spec
        else:
            chosen = select(spec, fit.X, y, groups, grid=grid, on_candidate=on_candidate, **options)
        result = fit_model(
            spec, fit.X, y, groups, scaler=scaler, protocol=protocol, folds=folds, seed=seed,
            audit=leakage_audit, jobs=n_jobs, selection=chosen,
        )  # fmt: skip
        oof = None
        if oof_probs is not None:
            oof = _write_oof(
                oof_probs, spec, chosen, fit, y, groups,
                output=output, scaler=scaler, seed=seed, jobs=n_jobs,
            )  # fmt: skip
    repeats = None
    if repeat:
        repeats = repeated_splits(
            spec,
            result.best_params,
            fit.X,
            y,
            groups,
            scaler=scaler,
            protocol=protocol,
            repeats=repeat,
            test_size=test_size,
            seed=seed,
            on_split=on_split,
            cycles=cycles,
            recordings=fit.keys["recording_id"],
            times_ns=fit.keys["t_start_ns"],
            collapse=label_with is not None,
        )
    test = None
    held_out = table.keys["split"] == "test"
    if fit_on == "train" and held_out.any():
        heldout = table.take(held_out)
        predicted = result.pipeline.predict(heldout.X)
        scores = score(heldout.labels().astype(str), predicted, result.classes)
        test = {
            "split": "test",
            "n_samples": int(held_out.sum()),
            "accuracy": scores["accuracy"],
            "macro_precision": scores["macro_precision"],
            "macro_recall": scores["macro_recall"],
        }
    card = {
        "terrainctl_version": __version__,
        "model": spec.name,
        "summary": spec.summary,
        "classes": result.classes,
        "scaler": scaler,
        "seed": seed,
        "features": {
            "names": table.names,
            "sha256": names_sha256(table.names),
            "tables": [s.as_dict() for s in table.sources],
        },
        "params": _jsonable(result.best_params),
        "grid": {
            "space": _jsonable(grid if grid is not None else spec.grid),
            "search": result.search["search"],
            "n_points": result.search["n_points"],
            "fallback": _jsonable(result.search.get("fallback")),
            "results": [
                {"params": _jsonable(c.params), "mean": c.mean, "std": c.std, "per_fold": c.scores}
                for c in result.candidates
            ],
        },
        "cv": result.cv,
        "auto": auto,
        "out_of_fold": oof,
        "leakage_audit": result.audit,
        "repeats": repeats,
        "label_with": label_with,
        "test": test,
        "probability": result.probability,
        "training": {
            "fit_on": fit_on,
            "n_samples": len(fit),
            "per_class": dict(sorted(Counter(y.tolist()).items())),
            "n_groups": n_groups,
            "recording_ids": sorted(set(fit.keys["recording_id"].tolist())),
            "dropped_classes": dropped,
        },
        "library_versions": _versions(),
        "fit_time_s": round(time.perf_counter() - start, 3),
    }
    card_file = save_model(result.pipeline, card, output)
    return TrainSummary(output, card_file, card)


def _jsonable(value: Any) -> Any:
    """numpy scalars and tuples in grids → plain JSON values."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value
