"""Scoring a chosen grid point again: out-of-fold probabilities (``train --oof-probs``) and
repeated random train/test splits (seed 001's protocol, ``train --repeat``).

Both refit :func:`~terrainctl.core.model_selection.final_pipeline` (calibrated where the
model needs it) on each training part, so their probabilities are the saved model's kind.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrainctl.core.model_selection import (
    Splits,
    final_pipeline,
    fit_threads,
    quiet_fit,
)
from terrainctl.core.models import ModelSpec, build_pipeline
from terrainctl.errors import ConfigError


def out_of_fold(
    spec: ModelSpec,
    params: dict[str, Any],
    features: NDArray[np.float64],
    y: NDArray[Any],
    groups: NDArray[Any],
    splits: Splits,
    *,
    scaler: str,
    seed: int,
    jobs: int = 1,
) -> tuple[NDArray[np.float64], list[str]]:
    """(n, k) probabilities of each row from the final pipeline fit without its fold.

    Each row is predicted by a model fit (and, for SVMs / ridge, calibrated) on the other
    folds only, so with grouped ``splits`` no row's model saw its group. Classes absent
    from a training part get probability 0 there. Returns the probabilities and classes.
    """
    classes = sorted(set(y.tolist()))
    proba = np.zeros((len(y), len(classes)))
    covered = np.zeros(len(y), dtype=bool)
    for train, test in splits:
        model, _ = final_pipeline(
            spec, params, y[train], groups[train], scaler=scaler, seed=seed, jobs=jobs
        )
        with quiet_fit(), fit_threads():
            model.fit(features[train], y[train])
        columns = np.array([classes.index(str(c)) for c in model.classes_], dtype=np.intp)
        proba[np.ix_(test, columns)] = model.predict_proba(features[test])
        covered[test] = True
    if not covered.all():
        msg = "out-of-fold probabilities: the folds do not cover every row"
        raise ConfigError(msg)
    return proba, classes


def repeated_splits(
    spec: ModelSpec,
    params: dict[str, Any],
    features: NDArray[np.float64],
    y: NDArray[Any],
    groups: NDArray[Any],
    *,
    scaler: str,
    protocol: str,
    repeats: int,
    test_size: float,
    seed: int,
    on_split: Callable[[int, int], None] | None = None,
    cycles: int = 1,
    recordings: NDArray[Any] | None = None,
    times_ns: NDArray[np.int64] | None = None,
    collapse: bool = False,
) -> dict[str, Any]:
    """Mean classification rate over ``repeats`` random train/test splits (seed 001's
    protocol: 50 splits), in total and per class, with ``params`` fixed.

    ``grouped`` holds whole groups out (GroupShuffleSplit); ``stratified`` splits samples
    at random within classes (StratifiedShuffleSplit), as the seed did. ``cycles`` > 1 also
    scores one decision per ``cycles`` consecutive test samples of a recording (the product
    of their probabilities: seed 001's multi-cycle decision). ``collapse`` scores
    ``label/param`` classes by their label alone (seed 001 Table IV's 10-way classifiers,
    rated per terrain).
    """
    from sklearn.base import clone
    from sklearn.metrics import recall_score
    from sklearn.model_selection import GroupShuffleSplit, StratifiedShuffleSplit

    from terrainctl.core.fusion import combine, consecutive_windows

    if repeats < 1:
        raise ConfigError(f"repeats {repeats}: need 1 or more", param="repeats")
    if not 0 < test_size < 1:
        msg = f"test size {test_size}: the test share must lie strictly between 0 and 1"
        raise ConfigError(msg, param="test size")
    base = clone(build_pipeline(spec, scaler=scaler, seed=seed)).set_params(**params)

    def head(labels: NDArray[Any]) -> NDArray[Any]:
        if not collapse:
            return labels
        return np.array([str(v).split("/", 1)[0] for v in labels], dtype=object)

    classes = sorted(set(head(y).tolist()))
    if protocol == "grouped":
        splits = GroupShuffleSplit(n_splits=repeats, test_size=test_size, random_state=seed)
        pairs = splits.split(features, y, groups)
    else:
        splits = StratifiedShuffleSplit(n_splits=repeats, test_size=test_size, random_state=seed)
        pairs = splits.split(features, y)
    totals, per_class, multi = [], [], []
    for i, (train, test) in enumerate(pairs):
        try:
            with quiet_fit():
                model = clone(base).fit(features[train], y[train])
        except (ValueError, np.linalg.LinAlgError) as err:
            msg = (
                f"repeated splits: split {i + 1} cannot be fit ({str(err).splitlines()[0]}); "
                "a class has too few training samples there"
            )
            raise ConfigError(msg, param="repeated splits") from None
        predicted = head(model.predict(features[test]))
        truth = head(y[test])
        if cycles > 1 and recordings is not None and times_ns is not None:
            windows, _ = consecutive_windows(recordings[test], times_ns[test], cycles)
            if len(windows):
                proba = model.predict_proba(features[test])
                fused = combine(np.transpose(proba[windows], (1, 0, 2)), "product")
                decided = np.asarray(model.classes_)[np.argmax(fused, axis=1)]
                multi.append(float(np.mean(head(decided) == truth[windows[:, 0]])))
        totals.append(float(np.mean(predicted == truth)))
        present = [c for c in classes if (truth == c).any()]
        recalls = recall_score(truth, predicted, labels=present, average=None, zero_division=0.0)
        row = dict.fromkeys(classes, np.nan) | dict(zip(present, recalls, strict=True))
        per_class.append([row[c] for c in classes])
        if on_split is not None:
            on_split(i + 1, repeats)
    rates = np.nanmean(np.array(per_class, dtype=float), axis=0)
    return {
        "collapsed": collapse,
        "repeats": repeats,
        "protocol": protocol,
        "test_size": test_size,
        "total": float(np.mean(totals)),
        "total_std": float(np.std(totals)),
        "cycles": cycles,
        "total_cycles": float(np.mean(multi)) if multi else None,
        "per_class": {
            c: None if np.isnan(r) else float(r) for c, r in zip(classes, rates, strict=True)
        },
    }
