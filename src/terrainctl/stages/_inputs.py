"""What several stages read the same way, so that no stage imports another sideways.

A stage given a raw dataset ingests it into its cache first (:func:`captures_of`); given
captures or a raw dataset, train / evaluate compute its features into the cache.

May import: core/, io/, features/, ``stages.ingest`` and ``stages.features`` (the
pipelines a raw dataset goes through first); no other stage imports another.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from terrainctl.core.replay import Classifier, held_out_runs
from terrainctl.errors import ConfigError, DatasetError, IngestFailuresError, ModelError
from terrainctl.io.cache import cache_dir, captures_cache, features_cache
from terrainctl.io.feature_tables import (
    KEY_COLUMNS,
    FeatureTable,
    find_nan,
    join_tables,
    read_feature_table,
)
from terrainctl.io.model_store import load_model
from terrainctl.io.probs import ProbTable

if TYPE_CHECKING:
    from terrainctl.execution import Executor

# ---------------------------------------------------------------------------------------
# Captures of a source (features, train, synth-controller)
# ---------------------------------------------------------------------------------------


def captures_of(
    source: Path,
    cache: Path,
    *,
    keep_going: bool = False,
    executor: Executor | None = None,
    force: bool = False,
) -> Path:
    """``source`` if it holds captures, else the dataset ingested into ``cache``/captures.

    The cache is an ordinary captures folder: a re-run ingests only what changed (``force``:
    every recording again). A recording that fails to ingest raises IngestFailuresError
    (every failure, one line each) unless ``keep_going``; its row then stays in the cache's
    recordings.parquet, and the feature tables made from it list it as skipped.
    """
    if (source / "recordings.parquet").is_file():
        return source
    from terrainctl.stages.ingest import ingest

    captures = captures_cache(cache)
    summary = ingest(source, captures, keep_going=True, executor=executor, force=force)
    if summary.failed and not keep_going:
        lines = [str(row["error"]) for row in summary.failed]
        raise IngestFailuresError(lines, "fix them, or pass --keep-going to go on without them")
    return captures


# ---------------------------------------------------------------------------------------
# Feature tables, model cards and probability tables (train, evaluate, fuse, simulate)
# ---------------------------------------------------------------------------------------


def load_sources(
    sources: list[Path],
    *,
    extractors: list[str] | None,
    cache: Path,
    params: dict[str, dict[str, Any]] | None = None,
    keep_going: bool = False,
    force: bool = False,
) -> FeatureTable:
    """Feature tables from files, a features folder, captures or a raw dataset.

    For captures or a raw dataset the ``extractors`` run (with ``params``) into ``cache``,
    reusing tables whose inputs and parameters are unchanged; a raw dataset's recording
    that fails to ingest is an error unless ``keep_going``; ``force`` recomputes the cache.
    Zero samples is an error.
    """
    tables: list[FeatureTable] = []
    for source in sources:
        if source.is_file():
            tables.append(read_feature_table(source))
            continue
        if not source.is_dir():
            msg = f"{source}: no such feature table or dataset directory"
            raise DatasetError(msg)
        tables += _from_directory(source, extractors, cache, params, keep_going, force)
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
    force: bool = False,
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
    captures = captures_of(source, cache, keep_going=keep_going, force=force)
    return features_of(captures, cache, extractors, params, force=force)


def features_of(
    captures: Path,
    cache: Path,
    extractors: list[str] | None,
    params: dict[str, dict[str, Any]] | None = None,
    *,
    force: bool = False,
) -> list[FeatureTable]:
    """The ``extractors``' tables of ``captures``, computed into ``cache``/features (tables
    whose inputs and parameters are unchanged are reused unless ``force``)."""
    from terrainctl.stages.features import extract_features

    summaries = extract_features(
        captures, features_cache(cache), extractors=extractors, params=params, reuse=not force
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


def require_finite(table: FeatureTable) -> None:
    """Refuse a table with a NaN or infinite feature, naming the sample and column."""
    if (problem := find_nan(table)) is not None:
        msg = f"{problem}; drop those samples or fix the extractor's input"
        raise DatasetError(msg)


def check_card(card: dict[str, Any], table: FeatureTable, model: Path) -> None:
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
    model_path: Path,
    sources: list[Path],
    *,
    captures: Path | None = None,
    relabel: bool = True,
    force: bool = False,
) -> ProbTable:
    """Probabilities of a model on feature tables (or a features folder / dataset).

    A model trained ``--label-with KEY`` gets its labels rebuilt the same way (from the
    captures' params) unless ``relabel`` is off (``--collapse`` scores terrain only).
    ``force`` recomputes a dataset's cached captures and features.
    """
    model, card = load_model(model_path)
    tables = card["features"]["tables"]
    cache = cache_dir(model_path.parent)
    table = load_sources(
        sources,
        extractors=[t["extractor"] for t in tables],
        params={t["extractor"]: t["params"] for t in tables},
        cache=cache,
        force=force,
    )
    check_card(card, table, model_path)
    if card.get("label_with") and relabel:
        table = _relabel(table, card["label_with"], captures, sources[0], cache)
    require_finite(table)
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


_relabel = relabel  # predict_probs' ``relabel`` flag shadows the function inside it


def take_rows(probs: ProbTable, rows: np.ndarray[Any, Any]) -> ProbTable:
    """The probability table cut to ``rows`` (a boolean mask or indices)."""
    keys = {k: v[rows] for k, v in probs.keys.items()}
    return ProbTable(probs.P[rows], probs.classes, keys, probs.source, probs.provenance, probs.path)


def select_split(probs: ProbTable, split: str) -> tuple[ProbTable, str]:
    """The samples of ``split`` (a name, ``all``, or ``auto``: test when present) and the
    split chosen."""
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
    return take_rows(probs, splits == split), split


# ---------------------------------------------------------------------------------------
# A classifier stream from held-out probabilities (simulate, simulate --chart)
# ---------------------------------------------------------------------------------------


def _runs(probs: Any, truth: np.ndarray[Any, Any], predicted: np.ndarray[Any, Any]) -> Any:
    """Per true class, each recording's predictions in time order ({} without the keys)."""
    recording, start = probs.keys.get("recording_id"), probs.keys.get("t_start_ns")
    if recording is None or start is None:
        return {}
    return held_out_runs(truth, predicted, recording, start, probs.keys["sample_id"])


def classifier_from_probs(probs: Any, *, allow_in_sample: bool = False) -> Classifier:
    """Pools and runs from a probability table's labelled test rows; a table without a
    test split is refused (its predictions include training rows) unless allowed."""
    probs, split = select_split(probs, "auto")
    if split != "test" and not allow_in_sample:
        msg = (
            f"{probs.path or probs.source}: no test split, so the stream would replay "
            "in-sample predictions (training rows included) and look better than it is; "
            "give held-out predictions, or --in-sample to accept that"
        )
        raise DatasetError(msg)
    labels = probs.labels()
    if labels is None:
        msg = f"{probs.path}: the classifier stream is drawn per true terrain: rows need labels"
        raise DatasetError(msg)
    index = {c: i for i, c in enumerate(probs.classes)}
    unknown = sorted(set(labels.tolist()) - set(index))
    if unknown:
        msg = f"{probs.path}: label(s) {', '.join(unknown)} are not classes of the classifier"
        raise DatasetError(msg)
    truth = np.array([index[label] for label in labels], dtype=np.intp)
    predicted = np.argmax(probs.P, axis=1).astype(np.intp)
    return Classifier.from_predictions(
        probs.classes, truth, predicted, probs.source,
        runs=_runs(probs, truth, predicted), in_sample=split != "test",
    )  # fmt: skip
