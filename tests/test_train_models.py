"""Issue 11's models and training options: cached-kernel and coarse-to-fine selection,
hgb / extra-trees / ridge through skops, --model auto, --oof-probs, stacking,
--drop-small-classes and evaluate's in-sample flag."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sklearn.base import BaseEstimator, ClassifierMixin

from terrainctl.core.model_selection import _coarse, _neighbours, cv_splits, select
from terrainctl.core.models import MODELS, ModelSpec, build_pipeline
from terrainctl.core.resampling import out_of_fold
from terrainctl.errors import ConfigError
from terrainctl.io.documents import validate
from terrainctl.io.model_store import load_model
from terrainctl.io.probs import ProbTable, read_probs, write_probs
from terrainctl.stages import train

from .learn_tables import invoke, make_samples
from .learn_tables import write_feature_table as write_table


def test_cached_kernel_scores_equal_plain_svc_folds() -> None:
    from sklearn.base import clone
    from sklearn.model_selection import cross_val_score

    from terrainctl.core import kernel_cv

    s = make_samples(group_offset=0.5)
    y = s.labels.astype(str)
    splits = cv_splits("grouped", y, s.groups, folds=4, seed=0)
    base = build_pipeline(MODELS["svm-rbf"], scaler="minmax", seed=0)
    points = [{"clf__C": c, "clf__gamma": g} for c in (0.5, 8.0, 128.0) for g in (0.125, 2.0)]
    assert kernel_cv.applies(base, points, len(y))
    cached = kernel_cv.fold_scores(base, points, s.X, y, splits, jobs=2)
    for params, scores in zip(points, cached, strict=True):
        plain = cross_val_score(clone(base).set_params(**params), s.X, y, cv=splits)
        np.testing.assert_allclose(scores, plain, atol=1e-12)
    # anything but scale → rbf SVC over C and gamma takes the ordinary path
    assert not kernel_cv.applies(base, [{"clf__C": 1.0, "clf__kernel": "poly"}], len(y))
    approx = build_pipeline(MODELS["svm-rbf-approx"], scaler="minmax", seed=0)
    assert not kernel_cv.applies(approx, [{"clf__C": 1.0}], len(y))


def test_coarse_to_fine_plan_on_libsvm_grid() -> None:
    # svm-rbf's grid: 11 C x 10 gamma; coarse = every other C, every other gamma staggered
    coarse = _coarse([11, 10])
    assert len(coarse) == 30 and coarse[:6] == [(0, 0), (0, 2), (0, 4), (0, 6), (0, 8), (2, 1)]
    assert coarse[-1] == (10, 9)
    # every diagonal but the corners' two-point ones (i + j = 1, 18)
    assert {i + j for i, j in coarse} == set(range(20)) - {1, 18}
    assert sorted(_neighbours((4, 4), [11, 10])) == [
        (3, 3), (3, 4), (3, 5), (4, 3), (4, 5), (5, 3), (5, 4), (5, 5),
    ]  # fmt: skip
    assert sorted(_neighbours((10, 0), [11, 10])) == [(9, 0), (9, 1), (10, 1)]


def test_fast_search_scores_fewer_points_and_keeps_the_full_grids_choice() -> None:
    s = make_samples(group_offset=0.5, n_groups=5)
    y = s.labels.astype(str)
    spec = MODELS["svm-rbf"]
    fast = select(spec, s.X, y, s.groups, folds=5, seed=0, search="fast", jobs=2)
    full = select(spec, s.X, y, s.groups, folds=5, seed=0, search="full", jobs=2)
    assert full.search == {"search": "full", "n_points": 110} and len(full.candidates) == 110
    assert fast.search == {"search": "fast", "n_points": 110}
    # 30 coarse points + the neighbours (8 at most) of the best two, then of the best (3x)
    assert 30 < len(fast.candidates) <= 30 + 16 + 3 * 8
    by_params = {json.dumps(c.params, sort_keys=True): c.scores for c in full.candidates}
    for c in fast.candidates:  # same folds: the same scores as the full grid's
        assert by_params[json.dumps(c.params, sort_keys=True)] == c.scores
    assert fast.chosen.mean == full.chosen.mean
    with pytest.raises(ConfigError, match="^grid search 'halving': unknown"):
        select(spec, s.X, y, s.groups, search="halving")


def _fit_table(tmp_path: Path, **kwargs: Any) -> Path:
    return write_table(tmp_path / "features" / "synthetic.parquet", make_samples(**kwargs))


# the tree ensembles' default sizes cost seconds per fit on a shared 2-core VM: smaller here
SMALL = {"hgb": ["--grid", "max_iter=20"], "extra-trees": ["--grid", "n_estimators=40"]}


@pytest.mark.parametrize("name", ["hgb", "extra-trees", "ridge", "qda"])
def test_new_model_trains_saves_and_evaluates(name: str, tmp_path: Path) -> None:
    features = _fit_table(tmp_path, per_group=8)
    model = tmp_path / "m.skops"
    options = ["--model", name, "--folds", "3", *SMALL.get(name, [])]
    code, _, message = invoke("train", features, "-o", model, *options, "--jobs", "2")
    assert code == 0, message
    pipeline, card = load_model(model)  # through the trust list
    assert card["model"] == name
    again = tmp_path / "again.skops"  # same inputs and seed: same bytes
    assert invoke("train", features, "-o", again, *options, "--jobs", "1")[0] == 0
    assert again.read_bytes() == model.read_bytes()
    assert card["probability"]["method"] == ("sigmoid" if name == "ridge" else "native")
    code, stdout, _ = invoke("evaluate", model, features, "--json")
    assert code == 0
    report = json.loads(stdout)
    s = make_samples(per_group=8)
    test = s.keys["split"] == "test"
    expected = float(np.mean(pipeline.predict(s.X[test]) == s.labels[test]))
    assert report["split"] == "test" and report["accuracy"] == pytest.approx(expected)
    assert report["in_sample"] is False and report["n_in_sample"] == 0


def test_drop_small_classes_drops_exactly_the_single_run_class(tmp_path: Path) -> None:
    s = make_samples()
    sand = s.labels == "sand"
    s.keys["group"][sand] = "one-run"
    s.keys["recording_id"][sand] = "rec-sand"
    s.keys["split"][sand] = "train"
    features = write_table(tmp_path / "features" / "synthetic.parquet", s)
    model = tmp_path / "m.skops"
    code, _, message = invoke("train", features, "-o", model, "--model", "lda")
    assert code == 2 and message == (
        "grouped cross-validation needs two or more groups (runs/recordings) of every class; "
        "'sand' has 1; record more runs, leave such classes out with --drop-small-classes, "
        "or use --cv split / --cv stratified"
    )
    code, stdout, message = invoke(
        "train", features, "-o", model, "--model", "lda", "--drop-small-classes"
    )
    assert code == 0, message
    assert "dropped classes" in stdout and "1 with one group: sand (24 rows)" in stdout
    card = json.loads(model.with_name("m.card.json").read_text())
    assert card["training"]["dropped_classes"] == {"sand": 24}
    assert card["classes"] == ["grass", "gravel"]
    assert card["training"]["n_samples"] == 2 * 3 * 6  # train split of the two others
    # evaluate leaves the dropped class out and says so; 36 of the 48 rows left are in-sample
    code, stdout, _ = invoke("evaluate", model, features, "--split", "all", "--json")
    report = json.loads(stdout)
    assert code == 0 and report["dropped_classes"] == {"sand": 24}
    assert report["split"] == "all" and report["n_samples"] == 2 * 4 * 6
    assert report["in_sample"] is True and report["n_in_sample"] == 2 * 3 * 6


class _Recorder(ClassifierMixin, BaseEstimator):  # type: ignore[misc]
    """Predicts the majority class; remembers column 0 (the group number) of every fit."""

    seen: list[set[float]] = []  # noqa: RUF012

    def fit(self, x: np.ndarray, y: np.ndarray) -> _Recorder:
        self.classes_ = np.unique(y)
        self.fitted_ = set(np.round(x[:, 0], 9).tolist())
        return self

    def predict_proba(self, x: np.ndarray) -> np.ndarray:
        # a row's model must never have been fit on its group
        assert not set(np.round(x[:, 0], 9).tolist()) & self.fitted_
        _Recorder.seen.append(self.fitted_)
        return np.full((len(x), len(self.classes_)), 1.0 / len(self.classes_))


def test_out_of_fold_rows_never_come_from_a_group_their_model_saw() -> None:
    s = make_samples(n_groups=5)
    y = s.labels.astype(str)
    number = {g: float(i) for i, g in enumerate(sorted(set(s.groups.tolist())))}
    x = np.column_stack([[number[g] for g in s.groups], s.X])  # column 0: the group
    spec = ModelSpec("recorder", "test", lambda seed: _Recorder())
    splits = cv_splits("grouped", y, s.groups, folds=5, seed=0)
    _Recorder.seen = []
    proba, classes = out_of_fold(spec, {}, x, y, s.groups, splits, scaler="standard", seed=0)
    assert proba.shape == (len(y), 3) and classes == ["grass", "gravel", "sand"]
    np.testing.assert_allclose(proba, 1.0 / 3)
    assert len(_Recorder.seen) == 5  # one model per fold, each checked in predict_proba


def test_oof_probs_feed_fuse_and_evaluate(tmp_path: Path) -> None:
    s = make_samples(n_groups=5)
    s.keys["split"][:] = "train"  # one split: OOF rows = every row
    a = write_table(tmp_path / "a" / "synthetic.parquet", s)
    b = write_table(tmp_path / "b" / "other.parquet", s, extractor="other")
    for name, features in (("a", a), ("b", b)):
        code, stdout, message = invoke(
            "train", features, "-o", tmp_path / f"{name}.skops", "--model", "lda",
            "--oof-probs", tmp_path / f"{name}.oof.parquet",
        )  # fmt: skip
        assert code == 0, message
        assert "out-of-fold probs" in stdout
    oof = read_probs(tmp_path / "a.oof.parquet")
    assert len(oof) == len(s.labels)
    assert sorted(oof.keys["sample_id"].tolist()) == sorted(s.keys["sample_id"].tolist())
    card = json.loads((tmp_path / "a.card.json").read_text())
    predicted = np.asarray(oof.classes, dtype=object)[oof.P.argmax(axis=1)]
    assert card["out_of_fold"]["accuracy"] == pytest.approx(np.mean(predicted == oof.labels()))
    assert card["out_of_fold"]["n_folds"] == card["cv"]["n_folds"]
    code, stdout, _ = invoke("evaluate", tmp_path / "a.oof.parquet", "--json")
    report = json.loads(stdout)
    assert report["in_sample"] is False and report["accuracy"] == card["out_of_fold"]["accuracy"]
    code, stdout, message = invoke(
        "fuse", tmp_path / "a.oof.parquet", tmp_path / "b.oof.parquet", "--rule", "all", "--json"
    )
    assert code == 0, message
    doc = json.loads(stdout)
    assert doc["n_samples"] == len(s.labels) and "stacking" in doc["rules"]
    # on its training rows the model says so
    code, stdout, _ = invoke("evaluate", tmp_path / "a.skops", a)
    assert "IN-SAMPLE" in stdout and f"in-sample: {len(s.labels)} of {len(s.labels)}" in stdout
    code, stdout, _ = invoke("evaluate", tmp_path / "a.skops", a, "--json")
    assert json.loads(stdout)["in_sample"] is True


def _probs(path: Path, proba: np.ndarray, labels: list[str], runs: list[str]) -> Path:
    n = len(labels)
    keys = {
        "sample_id": np.array([f"s{i:03d}" for i in range(n)], dtype=object),
        "recording_id": np.array(runs, dtype=object),
        "label": np.array(labels, dtype=object),
        "group": np.array(runs, dtype=object),
    }
    write_probs(ProbTable(proba, ["a", "b", "c"], keys, path.stem, {}, str(path)), path)
    return path


def test_stacking_learns_to_trust_the_perfect_input(tmp_path: Path) -> None:
    # 3 classes x 4 runs x 5 samples; "good" puts 0.5 on the true class (0.25 elsewhere),
    # "noise" is random and confidently wrong half the time: the fixed rules err,
    # stacking (grouped CV) learns to read "good" alone and scores 1.0
    rng = np.random.default_rng(0)
    labels = [c for c in "abc" for _ in range(20)]
    runs = [f"{c}{i // 5}" for c in "abc" for i in range(20)]
    truth = np.array(["abc".index(c) for c in labels])
    good = np.full((60, 3), 0.25)
    good[np.arange(60), truth] = 0.5
    noise = rng.dirichlet([0.3, 0.3, 0.3], size=60)
    paths = [_probs(tmp_path / "good.parquet", good, labels, runs),
             _probs(tmp_path / "noise.parquet", noise, labels, runs)]  # fmt: skip
    code, stdout, message = invoke("fuse", *paths, "--rule", "all", "--json")
    assert code == 0, message
    doc = json.loads(stdout)
    assert doc["rules"]["stacking"]["accuracy"] == 1.0
    assert doc["stacking"]["protocol"] == "grouped" and doc["stacking"]["n_folds"] == 5
    assert doc["rules"]["product"]["accuracy"] < 1.0
    code, stdout, _ = invoke("fuse", *paths, "--rule", "stacking", "-o", tmp_path / "f.parquet")
    assert code == 0 and "stacking" in stdout
    fused = read_probs(tmp_path / "f.parquet")
    assert (np.asarray(fused.classes)[fused.P.argmax(axis=1)] == np.array(labels)).all()


def test_auto_keeps_the_model_best_on_a_constructed_table(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # XOR of two features: no linear model beats chance, an RBF SVM separates it
    rng = np.random.default_rng(0)
    s = make_samples(classes=("a", "b"), n_groups=6, per_group=10, names=("f0", "f1"))
    signs = rng.choice([-1.0, 1.0], size=(len(s.labels), 2))
    s.X = signs * rng.uniform(0.3, 1.0, size=signs.shape)
    s.keys["label"] = np.where(signs[:, 0] * signs[:, 1] > 0, "a", "b").astype(object)
    s.keys["group"] = np.array([f"run{i % 12}" for i in range(len(s.labels))], dtype=object)
    s.keys["recording_id"] = s.keys["group"].copy()
    s.keys["split"][:] = "train"
    features = write_table(tmp_path / "features" / "synthetic.parquet", s)
    monkeypatch.setattr(train, "AUTO_PORTFOLIO", ("lda", "svm-rbf"))
    model = tmp_path / "m.skops"
    code, stdout, message = invoke("train", features, "-o", model, "--model", "auto")
    assert code == 0, message
    card = json.loads(model.with_name("m.card.json").read_text())
    validate(card, "model_card", model)
    scores = {row["model"]: row["mean"] for row in card["auto"]["candidates"]}
    assert card["auto"]["chosen"] == card["model"] == "svm-rbf"
    assert scores["svm-rbf"] > 0.9 and scores["lda"] < 0.7
    assert card["cv"]["mean"] == scores["svm-rbf"]
    assert "auto: lda" in stdout and "← chosen" in stdout
    code, _, message = invoke("train", features, "-o", model, "--model", "auto", "--grid", "C=1")
    assert code == 2 and "--model auto" in message


def test_core_errors_name_the_option_that_carried_the_value(tmp_path: Path) -> None:
    # the core says what is wrong with a value; train's line names the flag and the fix
    features = write_table(tmp_path / "synthetic.parquet", make_samples())
    model = tmp_path / "m.skops"
    expected = {
        ("--cv", "loo"): "--cv 'loo': unknown (use grouped, stratified or split)",
        ("--scaler", "robust"): "--scaler 'robust': unknown (use minmax or standard)",
        ("--search", "halving"): "--search 'halving': unknown (use fast or full)",
        ("--model", "nope"): "--model 'nope': unknown (available: "
        + ", ".join(MODELS) + "); or auto (the best of a grouped-CV portfolio)",
        ("--test-size", "1.5"): "--test-size 1.5: the test share must lie strictly between 0 "
        "and 1",
    }  # fmt: skip
    for (flag, value), line in expected.items():
        extra = ("--repeat", "2") if flag == "--test-size" else ()
        code, _, message = invoke("train", features, "-o", model, flag, value, *extra)
        assert (code, message) == (2, line), flag
    code, _, message = invoke("train", features, "-o", model, "--grid", "bogus=1")
    assert code == 2 and message.startswith("--grid bogus: not a parameter of this model (one of:")
    assert not model.exists()
