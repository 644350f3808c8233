"""Probability calibration: top-label ECE, cross-fitted recalibration of one classifier,
and the Platt maps of a fitted SVM / ridge from given out-of-fold decisions.

Both use scikit-learn's ``CalibratedClassifierCV`` (Platt sigmoid or isotonic, one-vs-rest)
around a frozen pass-through estimator, so the maps are sklearn's, not ours.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.calibration import CalibratedClassifierCV
from sklearn.frozen import FrozenEstimator
from sklearn.model_selection import GroupKFold
from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]  # sklearn dep

from terrainctl.errors import ConfigError

METHODS = ("sigmoid", "isotonic")

_ONE_TOLERANCE = 1e-9


class _PassThrough(ClassifierMixin, BaseEstimator):  # type: ignore[misc]
    """A "classifier" whose predict_proba returns its input: X holds the probabilities."""

    def __init__(self, classes: NDArray[np.intp]) -> None:
        self.classes = classes

    def fit(self, x: NDArray[np.float64], y: Any = None) -> _PassThrough:
        self.classes_ = np.asarray(self.classes)
        self.n_features_in_ = np.asarray(x).shape[1]
        return self

    def predict_proba(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(x, dtype=np.float64)

    def predict(self, x: NDArray[np.float64]) -> NDArray[np.intp]:
        labels: NDArray[np.intp] = self.classes_[np.argmax(np.asarray(x), axis=1)]
        return labels


class _DecisionsPassThrough(ClassifierMixin, BaseEstimator):  # type: ignore[misc]
    """A "classifier" whose decision_function returns its input: X holds the decisions
    ((n, k), or (n, 1) for two classes, which it returns as (n,) as a binary one does)."""

    def __init__(self, classes: NDArray[Any]) -> None:
        self.classes = classes

    def fit(self, x: NDArray[np.float64], y: Any = None) -> _DecisionsPassThrough:
        self.classes_ = np.asarray(self.classes)
        self.n_features_in_ = np.asarray(x).shape[1]
        return self

    def decision_function(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        values = np.asarray(x, dtype=np.float64)
        return values[:, 0] if len(self.classes_) == 2 else values

    def predict(self, x: NDArray[np.float64]) -> NDArray[Any]:
        values = np.asarray(x, dtype=np.float64)
        if len(self.classes_) == 2:
            labels: NDArray[Any] = self.classes_[(values[:, 0] > 0).astype(np.intp)]
            return labels
        labels = self.classes_[np.argmax(values, axis=1)]
        return labels


def sigmoid_on_decisions(
    estimator: Any,
    decisions: NDArray[np.float64],
    y: NDArray[Any],
    splits: list[tuple[NDArray[np.intp], NDArray[np.intp]]],
) -> CalibratedClassifierCV:
    """``CalibratedClassifierCV(estimator, method="sigmoid", cv=splits, ensemble=False)`` as
    if fit, without its fits: the maps are fit on the given out-of-fold ``decisions``.

    ``estimator`` is fitted on all rows (its ``decision_function`` is what the maps read);
    ``decisions`` (n, k) (or (n, 1) for two classes, classes sorted) are its out-of-fold
    values on ``splits``; y (n,) the labels. sklearn fits the one-vs-rest Platt maps on them
    (through a frozen pass-through) and its ``predict_proba`` applies and normalises them on
    the estimator's decisions, exactly as a fitted ``ensemble=False`` calibrator does.
    """
    classes = np.unique(y)
    values = np.asarray(decisions, dtype=np.float64)
    width = 1 if len(classes) == 2 else len(classes)
    if values.shape != (len(y), width) or list(estimator.classes_) != list(classes):
        raise ConfigError(
            f"decisions have shape {values.shape} for {len(y)} rows of {len(classes)} classes "
            f"(estimator classes {list(estimator.classes_)}); pass its out-of-fold decisions"
        )
    rows = np.arange(len(y))
    # FrozenEstimator ignores fit, and one all-rows split hands the calibrator every row
    base = FrozenEstimator(_DecisionsPassThrough(classes).fit(values))
    calibrated = CalibratedClassifierCV(base, method="sigmoid", cv=[(rows, rows)])
    # one BLAS thread: each map is an L-BFGS fit of 2 parameters, whose tiny vector ops
    # ran 2-3x slower waiting for a second (busy) thread
    with threadpool_limits(limits=1, user_api="blas"):
        calibrated.fit(values, y)
    # the fitted map pair reads the real estimator's decisions from now on
    calibrated.calibrated_classifiers_[0].estimator = estimator
    calibrated.set_params(estimator=clone(estimator), cv=list(splits), ensemble=False)
    calibrated.n_features_in_ = estimator.n_features_in_
    return calibrated


def _validate(
    probs: NDArray[np.float64], y: NDArray[np.intp]
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    p = np.asarray(probs, dtype=np.float64)
    labels = np.asarray(y)
    if p.ndim != 2 or p.shape[0] < 1 or p.shape[1] < 1:
        raise ConfigError(f"probs has shape {p.shape}; expected (samples, classes), non-empty")
    if not np.isfinite(p).all() or (p < 0).any() or (p > 1 + _ONE_TOLERANCE).any():
        raise ConfigError("probs has values outside [0, 1] or NaN; pass probabilities")
    if labels.shape != (p.shape[0],):
        raise ConfigError(
            f"y has shape {labels.shape} for {p.shape[0]} samples; pass one label per row"
        )
    if not np.issubdtype(labels.dtype, np.integer):
        raise ConfigError(f"y has dtype {labels.dtype}; pass class indices (integers)")
    bad = labels[(labels < 0) | (labels >= p.shape[1])]
    if bad.size:
        raise ConfigError(
            f"y has class index {bad[0]}; use 0..{p.shape[1] - 1}, the columns of probs"
        )
    return np.minimum(p, 1.0), labels.astype(np.intp)


def expected_calibration_error(
    probs: NDArray[np.float64], y: NDArray[np.intp], bins: int = 15
) -> float:
    """Top-label expected calibration error (Guo et al. 2017), a fraction in [0, 1].

    ``probs`` is (n, k), ``y`` is (n,) true class indices. Confidences (the row maxima) fall in
    ``bins`` equal-width bins (i/B, (i+1)/B]; the ECE is the sum over bins of
    |bin|/n * |accuracy(bin) - mean confidence(bin)|. Predictions are the argmax (ties to
    the lowest index).
    """
    if bins < 1:
        raise ConfigError(f"bins is {bins}; use at least 1 bin")
    p, labels = _validate(probs, y)
    confidence = p.max(axis=1)
    correct = (np.argmax(p, axis=1) == labels).astype(np.float64)
    edges = np.linspace(0.0, 1.0, bins + 1)
    # bin i holds edges[i] < c <= edges[i+1]; a confidence of 0 joins the first bin
    which = np.searchsorted(edges[1:-1], confidence, side="left")
    acc_sum = np.bincount(which, weights=correct, minlength=bins)
    conf_sum = np.bincount(which, weights=confidence, minlength=bins)
    return float(np.abs(acc_sum - conf_sum).sum() / p.shape[0])


def _fit_fold(
    probs: NDArray[np.float64],
    y: NDArray[np.intp],
    train: NDArray[np.intp],
    test: NDArray[np.intp],
    method: str,
) -> NDArray[np.float64]:
    """Calibrated (len(test), k) rows from a map fit on ``train``; see calibrate_cross_fitted."""
    fallback = probs[test]
    present = np.unique(y[train])
    if present.size < 2:
        return fallback
    x_train = probs[train][:, present]
    base = _PassThrough(present).fit(x_train)
    # FrozenEstimator ignores fit, so a single all-rows split gives sklearn's calibrator every
    # training row without StratifiedKFold's per-class minimum count.
    rows = np.arange(train.size)
    calibrator = CalibratedClassifierCV(FrozenEstimator(base), method=method, cv=[(rows, rows)])
    calibrator.fit(x_train, y[train])
    calibrated = np.asarray(calibrator.predict_proba(fallback[:, present]), dtype=np.float64)
    # absent classes keep their raw mass; the calibrated present classes share the rest
    kept = np.delete(fallback, present, axis=1).sum(axis=1, keepdims=True)
    out = fallback.copy()
    out[:, present] = calibrated * (1.0 - kept)
    return out


def calibrate_cross_fitted(
    probs: NDArray[np.float64],
    y: NDArray[np.intp],
    groups: NDArray[Any],
    method: str = "sigmoid",
    n_splits: int = 5,
    seed: int = 0,
) -> NDArray[np.float64]:
    """Recalibrate one classifier's (n, k) probabilities, cross-fitted by group.

    ``y`` is (n,) true class indices, ``groups`` (n,) group ids (e.g. recordings). Samples are
    split by group with a shuffled ``GroupKFold`` (``n_splits`` capped at the number of
    distinct groups, shuffle seeded by ``seed``); each fold is recalibrated by a one-vs-rest
    map (scikit-learn's ``CalibratedClassifierCV``, ``method`` "sigmoid" = Platt or
    "isotonic") fit on the other folds only, so no sample is calibrated by a map that saw it.

    Classes absent from a fold's training rows have no map: their columns keep the
    uncalibrated (row-normalised) probability, and the calibrated classes share the rest of
    the row. A fold whose training rows hold fewer than two classes is left uncalibrated.
    Returns (n, k); every row sums to 1. Deterministic for a given seed.
    """
    if method not in METHODS:
        msg = f"calibration method {method!r}: unknown (use {' or '.join(METHODS)})"
        raise ConfigError(msg, param="calibration method")
    p, labels = _validate(probs, y)
    group_ids = np.asarray(groups)
    if group_ids.shape != labels.shape:
        raise ConfigError(
            f"groups has shape {group_ids.shape} for {labels.size} samples; pass one per row"
        )
    if n_splits < 2:
        raise ConfigError(f"n_splits is {n_splits}; cross-fitting needs at least 2")
    n_groups = np.unique(group_ids).size
    if n_groups < 2:
        raise ConfigError(
            f"calibration needs at least two groups, got {n_groups}; "
            "pass more recordings or group ids"
        )
    total = p.sum(axis=1, keepdims=True)
    uniform = np.full_like(p, 1.0 / p.shape[1])
    p = np.divide(p, total, out=uniform, where=total > 0)

    out = np.empty_like(p)
    splitter = GroupKFold(n_splits=min(n_splits, n_groups), shuffle=True, random_state=seed)
    for train, test in splitter.split(p, labels, groups=group_ids):
        out[test] = _fit_fold(p, labels, train, test, method)
    total = out.sum(axis=1, keepdims=True)
    result: NDArray[np.float64] = np.divide(
        out, total, out=np.full_like(out, 1.0 / out.shape[1]), where=total > 0
    )
    return result


__all__ = [
    "METHODS",
    "calibrate_cross_fitted",
    "expected_calibration_error",
    "sigmoid_on_decisions",
]
