"""Calibration from the selection's out-of-fold decisions: the decisions are the folds'
own, the maps are sklearn's ensemble=False maps on them, the model file is unchanged in kind."""

from __future__ import annotations

import numpy as np
import pytest
import skops.io as sio
from sklearn.base import clone
from sklearn.calibration import CalibratedClassifierCV, _SigmoidCalibration
from sklearn.model_selection import cross_val_predict
from sklearn.svm import SVC

from terrainctl.core import kernel_cv
from terrainctl.core.calibration import sigmoid_on_decisions
from terrainctl.core.model_selection import _fold_fits, cv_splits, fit_model, select
from terrainctl.core.models import MODELS, build_pipeline
from terrainctl.errors import ConfigError
from terrainctl.io.model_store import TRUSTED_TYPES, _canonical

from .learn_tables import make_samples


@pytest.mark.parametrize("name", ["svm-rbf", "ridge"])
def test_selection_keeps_the_chosen_points_out_of_fold_decisions(name: str) -> None:
    # svm-rbf scores its grid from cached kernels, ridge fold by fold: both keep the
    # decisions of the point they choose, equal to cross_val_predict's on the same folds
    s = make_samples(group_offset=0.5)
    y = s.labels.astype(str)
    grid = {"svm-rbf": {"C": [0.5, 8.0], "gamma": [0.25, 2.0]}, "ridge": {"alpha": [0.1, 10.0]}}
    chosen = select(MODELS[name], s.X, y, s.groups, folds=4, seed=0, grid=grid[name], jobs=2)
    assert chosen.decisions is not None and chosen.decisions.shape == (len(y), 3)
    pipeline = build_pipeline(MODELS[name], scaler="minmax", seed=0)
    pipeline.set_params(**chosen.chosen.params)
    expected = cross_val_predict(pipeline, s.X, y, cv=chosen.splits, method="decision_function")
    np.testing.assert_allclose(chosen.decisions, expected, atol=1e-9)
    # models without calibration keep none
    assert select(MODELS["lda"], s.X, y, s.groups, folds=4, seed=0).decisions is None


def test_two_classes_keep_one_decision_column() -> None:
    s = make_samples(classes=("grass", "sand"), group_offset=0.5)
    y = s.labels.astype(str)
    chosen = select(MODELS["svm-rbf"], s.X, y, s.groups, folds=4, seed=0,
                    grid={"C": [8.0], "gamma": [0.5]})  # fmt: skip
    assert chosen.decisions is not None and chosen.decisions.shape == (len(y), 1)


def test_a_fold_without_a_class_gives_no_decisions() -> None:
    s = make_samples()
    y = s.labels.astype(str)
    # each fold holds one class out whole: its model's decision columns would not line up
    splits = [(np.flatnonzero(y != c), np.flatnonzero(y == c)) for c in sorted(set(y))]
    rbf = build_pipeline(MODELS["svm-rbf"], scaler="minmax", seed=0)
    scores, decided = _fold_fits(rbf, s.X, y, splits, jobs=1, decide=True)
    assert scores == [0.0, 0.0, 0.0] and decided is None
    point = {"clf__C": 1.0, "clf__gamma": 0.5}
    _, per_point = kernel_cv.fold_fits(rbf, [point], s.X, y, splits, 1, decide=True)
    assert per_point == [None]


def test_saved_maps_are_sklearns_ensemble_false_maps_on_the_selection_decisions() -> None:
    s = make_samples(group_offset=0.5)
    y = s.labels.astype(str)
    fit = fit_model(MODELS["svm-rbf"], s.X, y, s.groups, folds=4, seed=0,
                    grid={"C": [8.0], "gamma": [0.5]})  # fmt: skip
    assert fit.probability == {
        "method": "sigmoid", "folds": "grouped", "n_folds": 4, "decisions": "selection",
    }  # fmt: skip
    chosen = select(MODELS["svm-rbf"], s.X, y, s.groups, folds=4, seed=0,
                    grid={"C": [8.0], "gamma": [0.5]})  # fmt: skip
    assert chosen.decisions is not None
    # by hand: one Platt map per class on the out-of-fold decisions, applied to the final
    # fit's decisions, rows normalised
    scaled = build_pipeline(MODELS["svm-rbf"], scaler="minmax", seed=0).steps[0][1].fit(s.X)
    final = SVC(C=8.0, gamma=0.5, random_state=0).fit(scaled.transform(s.X), y)
    decisions = final.decision_function(scaled.transform(s.X))
    classes = sorted(set(y.tolist()))
    by_hand = np.column_stack([
        _SigmoidCalibration().fit(chosen.decisions[:, k], (y == c).astype(float))
        .predict(decisions[:, k])
        for k, c in enumerate(classes)
    ])  # fmt: skip
    by_hand /= by_hand.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(fit.pipeline.predict_proba(s.X), by_hand, atol=1e-12)
    assert list(fit.pipeline.predict(s.X)) == [classes[k] for k in by_hand.argmax(axis=1)]
    # the file holds what it held before: no new type to trust
    data = _canonical(sio.dumps(fit.pipeline))
    assert set(sio.get_untrusted_types(data=data)) <= TRUSTED_TYPES
    again = fit_model(MODELS["svm-rbf"], s.X, y, s.groups, folds=4, seed=0, jobs=2,
                      grid={"C": [8.0], "gamma": [0.5]})  # fmt: skip
    assert _canonical(sio.dumps(again.pipeline)) == data


@pytest.mark.parametrize("n_classes", [2, 3])
def test_sigmoid_on_decisions_equals_calibrated_classifier_cv(n_classes: int) -> None:
    # given the decisions CalibratedClassifierCV(ensemble=False) computes itself, the same
    # probabilities, bit for bit
    s = make_samples(group_offset=0.5, classes=("grass", "gravel", "sand")[:n_classes])
    y = s.labels.astype(str)
    splits = cv_splits("grouped", y, s.groups, folds=4, seed=0)
    svc = SVC(C=8.0, gamma=0.5)
    reference = CalibratedClassifierCV(svc, method="sigmoid", cv=splits, ensemble=False)
    reference.fit(s.X, y)
    oof = cross_val_predict(clone(svc), s.X, y, cv=splits, method="decision_function")
    ours = sigmoid_on_decisions(clone(svc).fit(s.X, y), oof.reshape(len(y), -1), y, splits)
    np.testing.assert_array_equal(ours.predict_proba(s.X), reference.predict_proba(s.X))
    assert ours.n_features_in_ == s.X.shape[1] and ours.get_params()["estimator__C"] == 8.0
    with pytest.raises(ConfigError, match="decisions have shape"):
        sigmoid_on_decisions(clone(svc).fit(s.X, y), oof.reshape(len(y), -1)[:-1], y, splits)


def test_stratified_selection_keeps_the_grouped_inner_calibration() -> None:
    # stratified folds leak groups: their decisions would make over-confident maps
    s = make_samples(group_offset=0.5)
    y = s.labels.astype(str)
    fit = fit_model(MODELS["svm-rbf"], s.X, y, s.groups, protocol="stratified", folds=3,
                    seed=0, grid={"C": [8.0], "gamma": [0.5]})  # fmt: skip
    assert fit.probability == {
        "method": "sigmoid", "folds": "grouped", "n_folds": 4, "decisions": "inner",
    }  # fmt: skip
    assert type(fit.pipeline.steps[-1][1]) is CalibratedClassifierCV
