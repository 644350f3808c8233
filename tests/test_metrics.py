"""Scores against scikit-learn and hand computations; quality gates; baseline comparison."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.metrics import accuracy_score, confusion_matrix, precision_recall_fscore_support

from terrainctl.core.metrics import check_gates, compare_baseline, score

Y_TRUE = np.array(list("aaaabbbccc"), dtype=object)
Y_PRED = np.array(list("aabcbbaccb"), dtype=object)
# confusion (rows true a, b, c; columns predicted a, b, c):
#   a: a a b c -> [2, 1, 1]
#   b: b b a   -> [1, 2, 0]
#   c: c c b   -> [0, 1, 2]
# precision a = 2 / (2+1+0) = 2/3, b = 2 / (1+2+1) = 1/2, c = 2 / (1+0+2) = 2/3
#   macro precision = (2/3 + 1/2 + 2/3) / 3 = (11/6) / 3 = 11/18
# recall a = 2/4, b = 2/3, c = 2/3 -> macro recall = (1/2 + 2/3 + 2/3) / 3 = 11/18
# F1 a = 2 (2/3)(1/2) / (2/3 + 1/2) = 4/7, b = 4/7, c = 2/3 -> macro F1 = (8/7 + 2/3) / 3 = 38/63
# accuracy = (2 + 2 + 2) / 10 = 0.6


def test_score_matches_hand_computation_and_sklearn() -> None:
    report = score(Y_TRUE, Y_PRED, ["a", "b", "c"])
    assert report["confusion"] == [[2, 1, 1], [1, 2, 0], [0, 1, 2]]
    assert report["accuracy"] == pytest.approx(0.6)
    assert report["macro_precision"] == pytest.approx(11 / 18)
    assert report["macro_recall"] == pytest.approx(11 / 18)
    assert report["macro_f1"] == pytest.approx(38 / 63)
    assert report["per_class"]["a"] == pytest.approx(
        {"precision": 2 / 3, "recall": 0.5, "f1": 4 / 7, "support": 4}
    )
    assert report["per_class"]["b"]["precision"] == pytest.approx(0.5)
    assert report["n_samples"] == 10 and report["absent"] == []
    # the same as scikit-learn's own functions
    labels = ["a", "b", "c"]
    assert report["confusion"] == confusion_matrix(Y_TRUE, Y_PRED, labels=labels).tolist()
    assert report["accuracy"] == accuracy_score(Y_TRUE, Y_PRED)
    p, r, f, support = precision_recall_fscore_support(Y_TRUE, Y_PRED, labels=labels)
    for i, c in enumerate(labels):
        assert report["per_class"][c]["precision"] == pytest.approx(p[i])
        assert report["per_class"][c]["recall"] == pytest.approx(r[i])
        assert report["per_class"][c]["f1"] == pytest.approx(f[i])
        assert report["per_class"][c]["support"] == support[i]
    assert report["macro_precision"] == pytest.approx(float(np.mean(p)))


def test_confusion_follows_the_class_order_given() -> None:
    report = score(Y_TRUE, Y_PRED, ["c", "b", "a"])
    assert report["classes"] == ["c", "b", "a"]
    assert report["confusion"] == [[2, 1, 0], [0, 2, 1], [1, 1, 2]]


def test_absent_class_is_listed_and_left_out_of_macro_averages() -> None:
    y_true = np.array(["a", "a", "b", "b", "c", "c"], dtype=object)
    y_pred = np.array(["a", "d", "b", "b", "c", "a"], dtype=object)
    report = score(y_true, y_pred, ["a", "b", "c", "d"])
    assert report["absent"] == ["d"]
    # precision a = 1/2 (a predicted twice, once right), b = 2/2, c = 1/1; d = 0/1 (left out)
    # macro precision = (1/2 + 1 + 1) / 3 = 5/6 (with d it would be 2.5 / 4 = 0.625)
    assert report["macro_precision"] == pytest.approx(5 / 6)
    # recall a = 1/2, b = 1, c = 1/2 -> 2/3
    assert report["macro_recall"] == pytest.approx(2 / 3)
    assert report["accuracy"] == pytest.approx(4 / 6)
    assert report["per_class"]["d"] == {"precision": 0.0, "recall": 0.0, "f1": 0.0, "support": 0}
    assert report["confusion"][3] == [0, 0, 0, 0]  # no true d
    assert [row[3] for row in report["confusion"]] == [1, 0, 0, 0]  # one a predicted as d


def test_never_predicted_class_has_precision_zero() -> None:
    y_true = np.array(["a", "b", "c", "c"], dtype=object)
    y_pred = np.array(["a", "b", "b", "b"], dtype=object)
    report = score(y_true, y_pred, ["a", "b", "c"])
    assert report["per_class"]["c"]["precision"] == 0.0
    assert report["per_class"]["c"]["recall"] == 0.0
    # precision a = 1, b = 1/3, c = 0 -> (1 + 1/3 + 0) / 3 = 4/9; recall (1 + 1 + 0) / 3 = 2/3
    assert report["macro_precision"] == pytest.approx(4 / 9)
    assert report["macro_recall"] == pytest.approx(2 / 3)
    assert report["absent"] == []


def test_check_gates_lines() -> None:
    report = {"accuracy": 0.8, "macro_precision": 0.95, "macro_recall": 0.5}
    failures = check_gates(report, {"accuracy": 0.9, "macro_precision": 0.9, "macro_recall": 0.6})
    assert failures == [
        "accuracy 0.8000 < --min-accuracy 0.9000 (short by 0.1000)",
        "macro recall 0.5000 < --min-recall 0.6000 (short by 0.1000)",
    ]
    assert check_gates(report, {"accuracy": 0.8, "macro_precision": None}) == []
    assert check_gates(report, {}) == []
    assert check_gates({"macro_precision": 0.25}, {"macro_precision": 0.5}) == [
        "macro precision 0.2500 < --min-precision 0.5000 (short by 0.2500)"
    ]


def test_compare_baseline_drop() -> None:
    report = {"accuracy": 0.80, "macro_precision": 0.7, "macro_recall": 0.7, "macro_f1": 0.7}
    baseline = {"accuracy": 0.85}  # the other metrics are not in it: not compared
    changes, failures = compare_baseline(report, baseline, max_drop=0.02)
    assert list(changes) == ["accuracy"]
    assert changes["accuracy"]["baseline"] == 0.85 and changes["accuracy"]["current"] == 0.80
    assert changes["accuracy"]["change"] == pytest.approx(-0.05)
    assert failures == [
        "accuracy dropped 0.0500 from baseline 0.8500 to 0.8000 (> --max-drop 0.0200)"
    ]
    assert compare_baseline(report, baseline, max_drop=0.06)[1] == []
    # a drop of exactly max_drop passes (0.85 - 0.80 is 0.04999... in floating point)
    assert compare_baseline(report, baseline, max_drop=0.05)[1] == []
    # an improvement never fails
    assert compare_baseline(report, {"accuracy": 0.5}, max_drop=0.0)[1] == []
