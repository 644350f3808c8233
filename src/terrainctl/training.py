"""``terrainctl train``: feature tables → a skops model file and its JSON model card.

Sources are feature tables (several are joined on ``sample_id``: early fusion), or a
captures folder / raw dataset, for which ingest and features run first into a cache.
The final model is fit on the ``train`` split when the table has one, else on every
sample; its cross-validation runs over the same samples (grouped by default).
"""

from __future__ import annotations

import platform
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from terrainctl import __version__
from terrainctl.errors import ConfigError, DatasetError
from terrainctl.io.feature_tables import (
    FeatureTable,
    find_nan,
    join_tables,
    names_sha256,
    read_feature_table,
)
from terrainctl.io.model_store import save_model
from terrainctl.metrics import score
from terrainctl.models import model_spec
from terrainctl.selection import fit_model, groups_per_class, repeated_splits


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
    from terrainctl.featurize import ensure_captures, extract_features

    captures = ensure_captures(source, cache, keep_going=keep_going)
    summaries = extract_features(captures, cache, extractors=extractors, params=params, reuse=True)
    return [read_feature_table(s.path) for s in summaries]


def relabel(
    table: FeatureTable, key: str, captures: Path | None, source: Path, cache: Path
) -> FeatureTable:
    """Labels ``<label>/<params[key]>`` from each recording's manifest params."""
    from terrainctl.io.capture_reader import find_captures, recording_params

    if captures is None and (cache / ".captures" / "recordings.parquet").is_file():
        captures = cache / ".captures"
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
    jobs: int = 1,
    on_candidate: Callable[[int, int], None] | None = None,
    repeat: int = 0,
    test_size: float = 0.5,
    label_with: str | None = None,
    captures: Path | None = None,
    on_split: Callable[[int, int], None] | None = None,
    cycles: int = 1,
    keep_going: bool = False,
) -> TrainSummary:
    """Fit ``model`` on the sources and write ``output`` (.skops) with its card.

    ``repeat`` > 0 also scores ``repeat`` random train/test splits with the chosen
    hyper-parameters (seed 001's protocol). ``label_with`` makes each label
    ``<label>/<params[label_with]>`` (e.g. terrain × gait, seed 001 Table IV).
    """
    spec = model_spec(model)
    cache = output.parent / ".terrainctl-cache"
    table = load_sources(sources, extractors=extractors, cache=cache, keep_going=keep_going)
    if label_with is not None:
        table = relabel(table, label_with, captures, sources[0], cache)
    if (problem := find_nan(table)) is not None:
        msg = f"{problem}; drop those samples or fix the extractor's input"
        raise DatasetError(msg)
    if any(label is None for label in table.keys["label"]):
        msg = f"{table.name}: samples without a label; give every recording a label in the manifest"
        raise DatasetError(msg)
    rows, fit_on = _fit_rows(table, cv)
    fit = table.take(rows)
    y = fit.labels().astype(str)
    groups = np.array(
        [
            g if g is not None else r
            for g, r in zip(fit.keys["group"], fit.keys["recording_id"], strict=True)
        ],
        dtype=object,
    )
    n_groups = len(set(groups.tolist()))
    # --cv split selects hyper-parameters inside the train split: grouped where it can be
    enough = min(groups_per_class(y, groups).values()) >= 2
    protocol = cv if cv != "split" else ("grouped" if enough else "stratified")
    result = fit_model(
        spec,
        fit.X,
        y,
        groups,
        scaler=scaler,
        protocol=protocol,
        folds=folds,
        seed=seed,
        grid=grid,
        audit=leakage_audit,
        jobs=jobs,
        on_candidate=on_candidate,
    )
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
            "results": [
                {"params": _jsonable(c.params), "mean": c.mean, "std": c.std, "per_fold": c.scores}
                for c in result.candidates
            ],
        },
        "cv": result.cv,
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
        },
        "library_versions": _versions(),
        "fit_time_s": round(result.fit_time_s, 3),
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
