"""train → MODEL.skops + card; load_model refuses what is not a trusted skops file;
evaluate checks the card, scores, gates, baselines and writes probabilities / plots."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from terrainctl.core.models import MODELS, build_pipeline
from terrainctl.errors import ModelError
from terrainctl.io.documents import validate
from terrainctl.io.feature_tables import names_sha256
from terrainctl.io.model_store import card_path, load_model, save_model
from terrainctl.io.probs import read_probs
from terrainctl.stages import train
from terrainctl.stages.evaluate import evaluate

from .learn_tables import CLASSES, FEATURES, PARAMS, Samples, invoke, make_samples
from .learn_tables import write_feature_table as write_table

GRID = {"C": [1.0, 8.0], "gamma": [0.5]}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@dataclass
class Trained:
    samples: Samples
    features: Path
    model: Path
    card: dict[str, Any]
    pipeline: Any


def _train(features: Path, output: Path, **kwargs: Any) -> tuple[train.TrainResult, Any]:
    """train.train, also returning the fitted pipeline it handed to save_model."""
    saved: list[Any] = []

    def spy(model: Any, card: dict[str, Any], path: Path) -> Path:
        saved.append(model)
        return save_model(model, card, path)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(train, "save_model", spy)
        options = train.TrainOptions(model="svm-rbf", grid=GRID, seed=0, folds=3, **kwargs)
        summary = train.train([features], output, options)
    (pipeline,) = saved
    return summary, pipeline


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Trained]:
    root = tmp_path_factory.mktemp("trained")
    samples = make_samples()
    features = write_table(root / "features" / "synthetic.parquet", samples)
    summary, pipeline = _train(features, root / "models" / "svm.skops")
    yield Trained(samples, features, summary.model, summary.card.to_json(), pipeline)


@pytest.fixture(scope="module")
def report(trained: Trained) -> dict[str, Any]:
    """The --json report of the model on its own table (test split)."""
    code, stdout, _ = invoke("evaluate", trained.model, trained.features, "--json")
    assert code == 0
    doc: dict[str, Any] = json.loads(stdout)
    return doc


# ---- train ---------------------------------------------------------------------------


def test_train_writes_model_and_card(trained: Trained) -> None:
    assert trained.model.is_file()
    card_file = trained.model.with_name("svm.card.json")
    assert card_path(trained.model) == card_file and card_file.is_file()
    card = json.loads(card_file.read_text())
    validate(card, "model_card", card_file)  # raises ConfigError if not
    assert card == trained.card
    assert card["model"] == "svm-rbf" and card["classes"] == list(CLASSES)
    assert card["features"]["names"] == list(FEATURES)
    assert card["features"]["sha256"] == names_sha256(list(FEATURES))
    (table,) = card["features"]["tables"]
    assert (table["extractor"], table["extractor_version"]) == ("synthetic", "1")
    assert table["params"] == PARAMS and table["n_features"] == 4
    training_ = card["training"]
    # fit on the train split only: groups 0..2 of each class, 6 samples each
    assert training_["fit_on"] == "train" and training_["n_samples"] == 54
    assert training_["per_class"] == dict.fromkeys(CLASSES, 18)
    assert training_["n_groups"] == 9
    assert training_["recording_ids"] == sorted(f"rec-{c}-{g}" for c in CLASSES for g in range(3))
    assert card["test"]["split"] == "test" and card["test"]["n_samples"] == 18
    assert card["cv"]["protocol"] == "grouped" and card["cv"]["n_folds"] == 3
    assert [r["params"] for r in card["grid"]["results"]] == [
        {"clf__C": 1.0, "clf__gamma": 0.5},
        {"clf__C": 8.0, "clf__gamma": 0.5},
    ]
    best = max(card["grid"]["results"], key=lambda r: r["mean"])
    assert card["params"] == best["params"] and card["cv"]["mean"] == best["mean"]
    assert card["probability"]["method"] == "sigmoid"
    assert card["leakage_audit"] is None


def test_same_inputs_and_seed_give_the_same_bytes(trained: Trained, tmp_path: Path) -> None:
    again, _ = _train(trained.features, tmp_path / "again.skops")
    assert again.model.read_bytes() == trained.model.read_bytes()
    first = json.loads(card_path(trained.model).read_text())
    second = json.loads(again.card_path.read_text())
    first.pop("fit_time_s")
    second.pop("fit_time_s")
    assert first == second


def test_load_model_round_trip(trained: Trained) -> None:
    model, card = load_model(trained.model)
    assert card == trained.card
    assert [str(c) for c in model.classes_] == list(CLASSES)
    x = trained.samples.X
    np.testing.assert_array_equal(model.predict(x), trained.pipeline.predict(x))
    np.testing.assert_array_equal(model.predict_proba(x), trained.pipeline.predict_proba(x))


def test_train_one_class_exits_2(tmp_path: Path) -> None:
    features = write_table(tmp_path / "one.parquet", make_samples(classes=("sand",)))
    code, _, message = invoke(
        "train", features, "-o", tmp_path / "m.skops", "--model", "lda", "--grid", "none"
    )
    assert code == 2 and "one class" in message and "sand" in message
    assert not (tmp_path / "m.skops").exists()


def test_train_leakage_audit_in_card(tmp_path: Path) -> None:
    features = write_table(tmp_path / "f.parquet", make_samples(group_offset=1.0, seed=0))
    code, stdout, _ = invoke(
        "train", features, "-o", tmp_path / "m.skops", "--model", "lda", "--folds", "3",
        "--leakage-audit", "--json",
    )  # fmt: skip
    assert code == 0
    audit = json.loads(stdout)["leakage_audit"]
    assert audit["optimism"] == audit["stratified"] - audit["grouped"] and audit["optimism"] > 0


# ---- malicious model files -----------------------------------------------------------


class _Payload:
    """Unpickling this runs a shell command that creates a marker file."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, tuple[str]]:
        return (os.system, (f"touch {self.marker}",))


def test_pickle_renamed_skops_is_refused_unrun(trained: Trained, tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    evil = tmp_path / "evil.skops"
    evil.write_bytes(pickle.dumps(_Payload(marker)))
    shutil.copy(card_path(trained.model), card_path(evil))
    with pytest.raises(ModelError, match="not a skops model file"):
        load_model(evil)
    assert not marker.exists()
    code, _, message = invoke("evaluate", evil, trained.features)
    assert code == 3 and "not a skops model file" in message
    assert not marker.exists()


LOADED: list[Any] = []


class Gadget:
    """A type no one trusted; ``__setstate__`` records every instance skops builds."""

    def __init__(self) -> None:
        self.x = 1

    def __setstate__(self, state: dict[str, Any]) -> None:
        LOADED.append(state)
        self.__dict__.update(state)


def test_skops_archive_with_untrusted_type_is_refused(trained: Trained, tmp_path: Path) -> None:
    import skops.io as sio

    data = sio.dumps(Gadget())
    name = f"{Gadget.__module__}.Gadget"
    assert sio.get_untrusted_types(data=data) == [name]
    evil = tmp_path / "gadget.skops"
    evil.write_bytes(data)
    shutil.copy(card_path(trained.model), card_path(evil))
    LOADED.clear()
    with pytest.raises(ModelError, match="does not trust") as info:
        load_model(evil)
    assert name in str(info.value) and "nothing was loaded" in str(info.value)
    assert LOADED == []
    code, _, message = invoke("evaluate", evil, trained.features)
    assert code == 3 and name in message
    assert LOADED == []
    # the sentinel works: trusting the type does build it
    sio.loads(data, trusted=[name])
    assert LOADED == [{"x": 1}]


# ---- evaluate: the card's checks -------------------------------------------------------


def test_evaluate_refuses_other_params(trained: Trained, tmp_path: Path) -> None:
    other = write_table(
        tmp_path / "synthetic.parquet", trained.samples, params={**PARAMS, "window_s": 2.0}
    )
    with pytest.raises(ModelError, match=r"params\.window_s 2\.0 ≠ 1\.0"):
        evaluate([trained.model, other])
    code, _, message = invoke("evaluate", trained.model, other)
    assert code == 3 and "params.window_s" in message


def test_evaluate_refuses_other_extractor_version(trained: Trained, tmp_path: Path) -> None:
    other = write_table(tmp_path / "synthetic.parquet", trained.samples, version="2")
    with pytest.raises(ModelError, match="extractor version 2 ≠ 1"):
        evaluate([trained.model, other])


def test_evaluate_refuses_other_feature_names(trained: Trained, tmp_path: Path) -> None:
    s = trained.samples
    renamed = Samples(s.X, ["f0", "f1", "f2", "g3"], s.keys)
    other = write_table(tmp_path / "synthetic.parquet", renamed)
    with pytest.raises(ModelError, match="feature names"):
        evaluate([trained.model, other])


def test_evaluate_refuses_another_extractor(trained: Trained, tmp_path: Path) -> None:
    other = write_table(tmp_path / "vision.parquet", trained.samples, extractor="vision")
    with pytest.raises(ModelError, match="trained on synthetic, given vision"):
        evaluate([trained.model, other])


# ---- evaluate: CLI, gates, baseline, outputs -------------------------------------------


def test_evaluate_json_report(trained: Trained, report: dict[str, Any]) -> None:
    validate(report, "report", Path("report.json"))
    assert report["split"] == "test" and report["n_samples"] == 18
    assert report["classes"] == list(CLASSES)
    assert report["model"] == str(trained.model) and report["source"] == "synthetic"
    # the same predictions as train's held-out test score
    assert report["accuracy"] == trained.card["test"]["accuracy"]
    assert report["macro_precision"] == trained.card["test"]["macro_precision"]
    assert report["macro_recall"] == trained.card["test"]["macro_recall"]
    assert sum(map(sum, report["confusion"])) == 18
    assert report["passed"] is True and report["failures"] == [] and report["gates"] == []
    assert report["baseline"] is None and report["absent"] == []


def test_evaluate_min_accuracy_zero_passes(trained: Trained, report: dict[str, Any]) -> None:
    code, stdout, _ = invoke(
        "evaluate", trained.model, trained.features, "--min-accuracy", "0.0", "--json"
    )
    assert code == 0
    doc = json.loads(stdout)
    assert doc["gates"] == [
        {"metric": "accuracy", "minimum": 0.0, "value": report["accuracy"], "passed": True}
    ]


@pytest.mark.parametrize(
    ("flag", "metric"),
    [
        ("--min-accuracy", "accuracy"),
        ("--min-precision", "macro_precision"),
        ("--min-recall", "macro_recall"),
    ],
)
def test_evaluate_gate_fails_with_exit_5(
    trained: Trained, report: dict[str, Any], flag: str, metric: str
) -> None:
    value = report[metric]
    minimum = round(value + 0.05, 4)
    code, _, message = invoke("evaluate", trained.model, trained.features, flag, str(minimum))
    assert code == 5
    name = metric.replace("_", " ")
    assert message == f"{name} {value:.4f} < {flag} {minimum:.4f} (short by {minimum - value:.4f})"
    # at exactly the value the gate passes
    code, _, _ = invoke("evaluate", trained.model, trained.features, flag, repr(value))
    assert code == 0


def test_entry_point_prints_one_error_line_and_exits_5(
    trained: Trained, report: dict[str, Any]
) -> None:
    minimum = f"{report['accuracy'] + 0.05:.4f}"
    proc = subprocess.run(
        [sys.executable, "-m", "terrainctl", "evaluate", str(trained.model), str(trained.features),
         "--min-accuracy", minimum],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 5, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("error: accuracy ") and f"< --min-accuracy {minimum}" in lines[0]


def test_evaluate_baseline_drop_fails(
    trained: Trained, report: dict[str, Any], tmp_path: Path
) -> None:
    assert report["accuracy"] <= 0.9  # the data are made so: the baseline stays a valid report
    baseline = tmp_path / "baseline.json"
    better = {**report, "accuracy": report["accuracy"] + 0.1}
    baseline.write_text(json.dumps(better))
    code, _, message = invoke("evaluate", trained.model, trained.features, "--baseline", baseline)
    assert code == 5
    assert message == (
        f"accuracy dropped 0.1000 from baseline {better['accuracy']:.4f} to "
        f"{report['accuracy']:.4f} (> --max-drop 0.0000)"
    )
    code, stdout, _ = invoke(
        "evaluate", trained.model, trained.features, "--baseline", baseline,
        "--max-drop", "0.15", "--json",
    )  # fmt: skip
    assert code == 0
    changes = json.loads(stdout)["baseline"]["changes"]
    assert changes["accuracy"]["change"] == pytest.approx(-0.1)
    assert changes["macro_recall"]["change"] == 0.0


def test_evaluate_bad_baseline_is_exit_2(trained: Trained, tmp_path: Path) -> None:
    baseline = tmp_path / "baseline.json"
    baseline.write_text("{not json")
    code, _, message = invoke("evaluate", trained.model, trained.features, "--baseline", baseline)
    assert code == 2 and "--baseline" in message


def test_output_probs_score_identically(
    trained: Trained, report: dict[str, Any], tmp_path: Path
) -> None:
    probs = tmp_path / "probs.parquet"
    plot = tmp_path / "x.png"
    code, _, message = invoke(
        "evaluate", trained.model, trained.features, "-o", probs, "--plot", plot
    )
    assert code == 0 and "deprecated" not in message
    table = read_probs(probs)
    assert table.classes == list(CLASSES) and len(table) == 18
    np.testing.assert_allclose(table.P.sum(axis=1), 1.0, atol=1e-9)
    assert table.provenance["model_name"] == "svm-rbf"
    code, stdout, _ = invoke("evaluate", probs, "--json")
    assert code == 0
    again = json.loads(stdout)
    assert again["accuracy"] == report["accuracy"]
    assert again["confusion"] == report["confusion"]
    assert again["ece"] == pytest.approx(report["ece"])
    assert again["model"] == str(trained.model)
    assert plot.read_bytes()[:8] == PNG_SIGNATURE
    # the old name still writes the same table, with a one-line notice on stderr
    old = tmp_path / "old.parquet"
    code, _, message = invoke("evaluate", trained.model, trained.features, "--probs-out", old)
    assert code == 0 and old.read_bytes() == probs.read_bytes()
    assert message.strip().splitlines() == [
        "warning: evaluate --probs-out is deprecated; use -o/--output"
    ]
    assert "--probs-out" not in invoke("evaluate", "--help")[1]


def test_json_outputs_are_the_results_documents(trained: Trained, tmp_path: Path) -> None:
    # train --json prints the card file's document; evaluate --json the report's to_json()
    model = tmp_path / "m.skops"
    code, stdout, _ = invoke(
        "train", trained.features, "-o", model, "--grid", "C=1,8", "--grid", "gamma=0.5",
        "--folds", "3", "--json",
    )  # fmt: skip
    assert code == 0
    printed = json.loads(stdout)
    assert printed == json.loads(card_path(model).read_text())
    assert set(printed) == set(trained.card) and printed["params"] == trained.card["params"]
    code, stdout, _ = invoke("evaluate", model, trained.features, "--json")
    assert code == 0
    assert json.loads(stdout) == evaluate([model, trained.features]).report.to_json()


def test_evaluate_unknown_label_exits_2(trained: Trained, tmp_path: Path) -> None:
    s = trained.samples
    keys = dict(s.keys)
    keys["label"] = np.where(
        (s.labels == "sand") & (s.keys["split"] == "test"), "ice", s.labels
    ).astype(object)
    other = write_table(tmp_path / "synthetic.parquet", Samples(s.X, s.names, keys))
    code, _, message = invoke("evaluate", trained.model, other)
    assert code == 2 and "label(s) ice not among the classifier's classes" in message


def test_class_missing_from_test_split_is_absent(trained: Trained, tmp_path: Path) -> None:
    s = trained.samples
    keep = ~((s.labels == "sand") & (s.keys["split"] == "test"))
    other = write_table(tmp_path / "synthetic.parquet", s.take(keep))
    code, stdout, _ = invoke("evaluate", trained.model, other, "--json")
    assert code == 0
    doc = json.loads(stdout)
    assert doc["absent"] == ["sand"] and doc["n_samples"] == 12
    assert doc["per_class"]["sand"]["support"] == 0
    assert doc["confusion"][2] == [0, 0, 0]


def test_evaluate_unknown_split_exits_2(trained: Trained) -> None:
    code, _, message = invoke("evaluate", trained.model, trained.features, "--split", "val")
    assert code == 2 and "splits present: test, train" in message


@pytest.mark.parametrize("name", sorted(MODELS))
def test_every_model_trains_saves_and_evaluates(name: str, tmp_path: Path) -> None:
    # the skops trust list must hold every type `train` can write: evaluate loads the file
    names = tuple(f"f{i}" for i in range(8)) if name == "hmm-meta" else FEATURES
    features = write_table(
        tmp_path / "synthetic.parquet", make_samples(n_groups=3, per_group=8, names=names)
    )
    model = tmp_path / f"{name}.skops"
    code, _, message = invoke(
        "train", features, "-o", model, "--model", name, "--grid", "none", "--folds", "2"
    )
    assert code == 0, message
    code, stdout, message = invoke("evaluate", model, features, "--json")
    assert code == 0, message
    doc = json.loads(stdout)
    assert doc["classes"] == list(CLASSES) and doc["n_samples"] == 24


def test_mlp_is_the_papers_network() -> None:
    # seed 001: log-sigmoid units, gradient descent with momentum and an adaptive rate
    for name, hidden in (("mlp-10", 10), ("mlp-15", 15)):
        clf = build_pipeline(MODELS[name], scaler="minmax", seed=0).named_steps["clf"]
        assert clf.hidden_layer_sizes == (hidden,)
        assert (clf.activation, clf.solver, clf.learning_rate) == ("logistic", "sgd", "adaptive")
        assert clf.momentum == 0.9 and clf.nesterovs_momentum is False
    modern = build_pipeline(MODELS["mlp-adam"], scaler="minmax", seed=0).named_steps["clf"]
    assert (modern.activation, modern.solver) == ("relu", "adam")
