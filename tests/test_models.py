"""Model specs, grids and folds: grouped folds never leak a group, grids resolve, fits select."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from terrainctl.core.model_selection import cv_splits, fit_model
from terrainctl.core.models import MODELS, build_pipeline, resolve_grid
from terrainctl.errors import ConfigError

from .learn_tables import CLASSES, FEATURES, make_samples


def test_grouped_folds_never_share_a_group_and_cover_every_sample_once() -> None:
    s = make_samples()  # 3 classes x 4 groups x 6 samples
    y, groups = s.labels.astype(str), s.groups
    splits = cv_splits("grouped", y, groups, folds=4, seed=0)
    assert len(splits) == 4  # min(folds 4, 12 groups, 24 per class)
    for train, test in splits:
        assert set(groups[train].tolist()).isdisjoint(groups[test].tolist())
        assert len(train) + len(test) == len(y)
    tested = np.sort(np.concatenate([test for _, test in splits]))
    np.testing.assert_array_equal(tested, np.arange(len(y)))


def test_grouped_folds_shrink_to_the_number_of_groups() -> None:
    s = make_samples(n_groups=2)  # 6 groups in all, 12 samples per class
    splits = cv_splits("grouped", s.labels.astype(str), s.groups, folds=10, seed=0)
    assert len(splits) == 6


def test_stratified_folds_keep_class_proportions() -> None:
    s = make_samples()  # 24 samples per class
    y = s.labels.astype(str)
    splits = cv_splits("stratified", y, s.groups, folds=4, seed=3)
    assert len(splits) == 4
    for _, test in splits:
        # 24 / 4 = 6 of each class in every test fold
        assert {c: int((y[test] == c).sum()) for c in CLASSES} == dict.fromkeys(CLASSES, 6)
    tested = np.sort(np.concatenate([test for _, test in splits]))
    np.testing.assert_array_equal(tested, np.arange(len(y)))


def test_grouped_folds_refuse_a_class_with_one_group() -> None:
    s = make_samples()
    groups = s.groups.copy()
    groups[s.labels == "sand"] = "one-run"  # every sand sample in one group
    with pytest.raises(ConfigError, match=r"'sand' has 1$") as info:
        cv_splits("grouped", s.labels.astype(str), groups, folds=3, seed=0)
    # the core's words name no option: the CLI adds the fix (test_train_models)
    assert "--" not in str(info.value) and info.value.param == "grouped cross-validation"


def test_unknown_protocol_is_a_config_error() -> None:
    s = make_samples()
    with pytest.raises(ConfigError, match="^cross-validation protocol 'loo': unknown") as info:
        cv_splits("loo", s.labels.astype(str), s.groups, folds=3, seed=0)
    assert str(info.value) == (
        "cross-validation protocol 'loo': unknown (use grouped or stratified)"
    )
    assert str(info.value.spelt("--cv")) == "--cv 'loo': unknown (use grouped or stratified)"


def test_resolve_grid_short_and_full_names() -> None:
    pipeline = build_pipeline(MODELS["svm-rbf"], scaler="minmax", seed=0)
    grid = resolve_grid(pipeline, {"C": [1.0, 2.0], "clf__gamma": [0.5], "feature_range": [(0, 1)]})
    assert grid == {"clf__C": [1.0, 2.0], "clf__gamma": [0.5], "scale__feature_range": [(0, 1)]}


def test_resolve_grid_rejects_unknown_and_ambiguous_names() -> None:
    pipeline = build_pipeline(MODELS["svm-rbf"], scaler="minmax", seed=0)
    with pytest.raises(ConfigError, match=r"^grid parameter bogus: not a parameter") as info:
        resolve_grid(pipeline, {"bogus": [1]})
    assert "C, " in str(info.value) and "gamma" in str(info.value)
    # Nystroem (map) and LinearSVC (clf) both have random_state: ambiguous, refused
    approx = build_pipeline(MODELS["svm-rbf-approx"], scaler="minmax", seed=0)
    with pytest.raises(ConfigError, match="^grid parameter random_state:"):
        resolve_grid(approx, {"random_state": [0]})


def test_lda_separates_a_separable_problem() -> None:
    rng = np.random.default_rng(1)
    # two classes 10 apart on both features, noise 0.1: a straight line separates them
    x = np.vstack([rng.normal(0.0, 0.1, (16, 2)), rng.normal(10.0, 0.1, (16, 2))])
    y = np.array(["a"] * 16 + ["b"] * 16)
    groups = np.array([f"{c}{i // 4}" for c, i in zip(y, list(range(16)) * 2, strict=True)])
    fit = fit_model(MODELS["lda"], x, y, groups, folds=4, seed=0)
    assert fit.cv["protocol"] == "grouped" and fit.cv["n_folds"] == 4
    assert fit.cv["mean"] == 1.0 and fit.cv["per_fold"] == [1.0] * 4
    assert fit.classes == ["a", "b"] and fit.best_params == {}
    assert fit.probability == {"method": "native"}
    assert list(fit.pipeline.predict([[0.0, 0.0], [10.0, 10.0]])) == ["a", "b"]


def test_svm_grid_chooses_the_best_candidate() -> None:
    s = make_samples(group_offset=1.0, seed=0)
    y = s.labels.astype(str)
    grid = {"C": [0.03125, 8.0], "gamma": [0.5, 4.0]}
    seen: list[tuple[int, int]] = []
    fit = fit_model(
        MODELS["svm-rbf"], s.X, y, s.groups, folds=3, seed=0, grid=grid,
        on_candidate=lambda i, n: seen.append((i, n)),
    )  # fmt: skip
    assert seen[-1] == (4, 4)  # progress: points scored of the grid's 4
    points = [(c.params["clf__C"], c.params["clf__gamma"]) for c in fit.candidates]
    assert sorted(points) == [(0.03125, 0.5), (0.03125, 4.0), (8.0, 0.5), (8.0, 4.0)]
    means = [c.mean for c in fit.candidates]
    best = means.index(max(means))  # the first of the best
    assert fit.best_params == fit.candidates[best].params
    assert fit.cv["mean"] == max(means) and fit.cv["per_fold"] == fit.candidates[best].scores
    # a tiny C under-fits: its candidates are not the best
    assert fit.best_params["clf__C"] == 8.0
    assert fit.probability == {
        "method": "sigmoid", "folds": "grouped", "n_folds": 3, "decisions": "selection",
    }  # fmt: skip
    assert fit.pipeline.get_params()["clf__estimator__C"] == 8.0


def test_leakage_audit_reports_the_optimism_of_stratified_folds() -> None:
    s = make_samples(group_offset=1.0, seed=0)  # groups far apart: stratified CV leaks
    y = s.labels.astype(str)
    fit = fit_model(
        MODELS["svm-rbf"], s.X, y, s.groups, folds=3, seed=0,
        grid={"C": [8.0], "gamma": [0.5]}, audit=True,
    )  # fmt: skip
    audit = fit.audit
    assert audit is not None
    assert audit["grouped"] == fit.cv["mean"]
    assert audit["optimism"] == audit["stratified"] - audit["grouped"]
    assert audit["optimism"] > 0.2
    # no audit unless asked
    plain = fit_model(MODELS["lda"], s.X, y, s.groups, folds=3, seed=0)
    assert plain.audit is None


def test_one_class_is_refused() -> None:
    s = make_samples(classes=("sand",))
    with pytest.raises(ConfigError, match=r"only one class \(sand\)"):
        fit_model(MODELS["lda"], s.X, s.labels.astype(str), s.groups)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_every_model_fits_and_gives_probabilities(name: str) -> None:
    # hmm-meta cuts the columns into its eight segments: give it eight (one each)
    names = tuple(f"f{i}" for i in range(8)) if name == "hmm-meta" else FEATURES
    s = make_samples(n_groups=3, per_group=5, names=names)
    y = s.labels.astype(str)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Nystroem: n_components > n_samples
        fit = fit_model(MODELS[name], s.X, y, s.groups, folds=3, seed=0, grid={})
        proba = fit.pipeline.predict_proba(s.X)
    assert len(fit.candidates) == 1 and fit.candidates[0].params == {}
    assert [str(c) for c in fit.pipeline.classes_] == list(CLASSES)
    assert proba.shape == (len(y), 3)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, atol=1e-9)
    assert ((proba >= 0) & (proba <= 1)).all()
    expected = "sigmoid" if MODELS[name].calibrate else "native"
    assert fit.probability["method"] == expected


def test_unknown_scaler_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="^scaler 'robust': unknown"):
        build_pipeline(MODELS["lda"], scaler="robust", seed=0)


def test_a_model_that_cannot_fit_anywhere_names_the_reason() -> None:
    # 3 classes x 4 samples in 18 dimensions: every class covariance is singular for QDA
    rng = np.random.default_rng(0)
    x = rng.normal(size=(12, 18))
    y = np.repeat(np.array(["a", "b", "c"]), 4)
    groups = np.array([f"{c}{i % 2}" for c, i in zip(y, range(12), strict=True)])
    # the svd solver cannot regularise a class with fewer samples than features
    grid = {"solver": ["svd"], "shrinkage": [None]}
    with pytest.raises(ConfigError, match=r"^model qda: cannot be fit .*not full rank"):
        fit_model(MODELS["qda"], x, y, groups, protocol="stratified", folds=2, grid=grid)


def test_qda_default_fits_a_168_feature_table() -> None:
    # 3 classes x 8 runs x 5 windows (40 per class < 168 features), 20 constant columns,
    # classes 4 apart on the first 10 features: seed 001's reg_param grid (svd) fits nowhere,
    # the fallback (eigen solver, shrinkage grid) fits and separates
    rng = np.random.default_rng(0)
    y = np.repeat(np.array(["a", "b", "c"]), 40)
    x = rng.normal(size=(120, 168))
    x[:, :10] += 4.0 * np.repeat(np.arange(3), 40)[:, None]
    x[:, 148:] = 1.0
    groups = np.array([f"{c}{i // 5}" for c, i in zip(y, list(range(40)) * 3, strict=True)])
    fit = fit_model(MODELS["qda"], x, y, groups, folds=4, seed=0)
    assert len(fit.candidates) == 4  # every shrinkage of the fallback grid fits
    assert fit.cv["mean"] == 1.0
    assert fit.search["fallback"]["space"]["clf__shrinkage"] == [0.01, 0.1, 0.3, 0.7]
    assert "not full rank" in fit.search["fallback"]["reason"]
    assert fit.pipeline.get_params()["clf__solver"] == "eigen"
