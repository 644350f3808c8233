"""terrainctl fuse on hand-made probability tables: rules, pairing, subsets, stages,
calibration, the written table and the errors."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from terrainctl.core.calibration import expected_calibration_error
from terrainctl.errors import DatasetError
from terrainctl.io.probs import ProbTable, read_probs, write_probs
from terrainctl.stages.evaluate import evaluate
from terrainctl.stages.fuse import BY_LABEL_FLAG, fuse

from .learn_tables import invoke

XYZ = ["x", "y", "z"]
SECOND = 1_000_000_000


def _write(
    path: Path,
    source: str,
    probs: list[list[float]],
    labels: list[str],
    *,
    classes: list[str] = XYZ,
    ids: list[str] | None = None,
    **keys: list[Any],
) -> Path:
    """A probability table with sample_id, label and any other key columns given."""
    n = len(labels)
    columns: dict[str, np.ndarray] = {
        "sample_id": np.array(ids or [f"s{i + 1}" for i in range(n)], dtype=object),
        "label": np.array(labels, dtype=object),
    }
    for key, values in keys.items():
        dtype = np.int64 if key.endswith("_ns") else object
        columns[key] = np.array(values, dtype=dtype)
    write_probs(ProbTable(np.array(probs, dtype=np.float64), classes, columns, source), path)
    return path


# six samples, two classifiers, three classes (x, y, z); hand-fused:
#        label  A                  B                  min          max          product
#   s1   x      .5  .4  .1         .5  .1  .4         x  ok        x  ok        x  ok
#   s2   x      .6  .4  0          .2  0   .8         x  ok        z  (.8)      x  (only x unvetoed)
#   s3   y      .65 .3  .05        0   .3  .7         y  ok        z  (.7)      y  (.09 vs z .035)
#   s4   z      .1  .1  .8         .45 .4  .15        z  (.15)     z  ok        z  ok
#   s5   y      .35 .6  .05        .35 .1  .55        x  (.35)     y  (.6)      x  (.1225)
#   s6   x      .3  .1  .6         .3  .45 .25        x  (.3)      z  (.6)      z  (.15 vs .09)
# accuracy: min 5/6, max 3/6, product 4/6; alone: A 4/6 (s3, s6 wrong), B 1/6 (only s1)
LABELS = ["x", "x", "y", "z", "y", "x"]
A = [
    [0.5, 0.4, 0.1],
    [0.6, 0.4, 0],
    [0.65, 0.3, 0.05],
    [0.1, 0.1, 0.8],
    [0.35, 0.6, 0.05],
    [0.3, 0.1, 0.6],
]
B = [
    [0.5, 0.1, 0.4],
    [0.2, 0, 0.8],
    [0, 0.3, 0.7],
    [0.45, 0.4, 0.15],
    [0.35, 0.1, 0.55],
    [0.3, 0.45, 0.25],
]
# C alone: right but for s6 (y) -> 5/6
C = [
    [0.7, 0.2, 0.1],
    [0.8, 0.1, 0.1],
    [0.1, 0.8, 0.1],
    [0.1, 0.2, 0.7],
    [0.2, 0.6, 0.2],
    [0.3, 0.4, 0.3],
]


@pytest.fixture
def abc(tmp_path: Path) -> list[Path]:
    return [
        _write(tmp_path / f"{name}.parquet", name, probs, LABELS)
        for name, probs in (("a", A), ("b", B), ("c", C))
    ]


def test_rule_all_scores_match_hand_computation(abc: list[Path]) -> None:
    result = fuse(abc[:2], rule="all")
    assert result.names == ["a", "b"] and result.classes == XYZ
    assert result.n_samples == 6 and result.unpaired == {"a": 0, "b": 0}
    assert list(result.rules) == ["min", "max", "median", "product", "sum", "mean"]
    assert result.rules["min"].accuracy == pytest.approx(5 / 6)
    assert result.rules["max"].accuracy == pytest.approx(3 / 6)
    assert result.rules["product"].accuracy == pytest.approx(4 / 6)
    assert result.pairing == "key" and result.flags == []


def test_rule_all_through_the_cli(abc: list[Path]) -> None:
    code, stdout, _ = invoke("fuse", *abc[:2], "--rule", "all", "--json")
    assert code == 0
    rules = json.loads(stdout)["rules"]
    assert rules["min"]["accuracy"] == pytest.approx(5 / 6)
    assert rules["max"]["accuracy"] == pytest.approx(0.5)
    assert rules["product"]["accuracy"] == pytest.approx(4 / 6)


def test_written_table_sums_to_one_and_evaluates(abc: list[Path], tmp_path: Path) -> None:
    out = tmp_path / "fused.parquet"
    code, stdout, _ = invoke("fuse", *abc[:2], "--rule", "all", "-o", out, "--json")
    assert code == 0
    # the best rule is written: min (5/6)
    assert json.loads(stdout)["written"] == {"rule": "min", "path": str(out)}
    table = read_probs(out)
    np.testing.assert_allclose(table.P.sum(axis=1), 1.0, atol=1e-12)
    # s1 by min: [.5, .1, .1] / .7
    np.testing.assert_allclose(table.P[0], [5 / 7, 1 / 7, 1 / 7])
    assert table.source == "a+b" and table.provenance["rule"] == "min"
    assert table.provenance["pairing"] == "key"
    assert list(table.keys["sample_id"]) == ["s1", "s2", "s3", "s4", "s5", "s6"]
    report = evaluate([out]).report
    assert report.scores.accuracy == pytest.approx(5 / 6)
    assert report.pairing == "key" and report.source == "a+b"
    code, stdout, _ = invoke("evaluate", out, "--json")
    assert code == 0 and json.loads(stdout)["accuracy"] == pytest.approx(5 / 6)


def test_subsets_of_three_tables(abc: list[Path]) -> None:
    result = fuse(abc, rule="all", subsets=True)
    assert [tuple(s.modalities) for s in result.subsets] == [
        ("a",), ("b",), ("c",), ("a", "b"), ("a", "c"), ("b", "c"), ("a", "b", "c"),
    ]  # fmt: skip
    singles = {s.modalities[0]: s for s in result.subsets[:3]}
    assert all(s.best == "single" and list(s.rules) == ["single"] for s in singles.values())
    assert singles["a"].rules["single"].accuracy == pytest.approx(4 / 6)
    assert singles["b"].rules["single"].accuracy == pytest.approx(1 / 6)
    assert singles["c"].rules["single"].accuracy == pytest.approx(5 / 6)
    ab = result.subsets[3]
    assert ab.rules["min"].accuracy == pytest.approx(5 / 6)
    assert ab.rules["max"].accuracy == pytest.approx(3 / 6)
    assert ab.rules["product"].accuracy == pytest.approx(4 / 6)
    assert ab.best == "min"
    assert result.subsets[6].rules == result.rules  # all three = the main scores
    code, stdout, _ = invoke("fuse", *abc, "--rule", "all", "--subsets", "--json")
    assert code == 0
    doc = json.loads(stdout)
    assert doc == result.to_json()  # --json is the result's document
    assert doc["subsets"][3] == {
        "modalities": ["a", "b"],
        "rules": {r: {k: getattr(v, k) for k in ("accuracy", "macro_precision", "macro_recall")}
                  for r, v in ab.rules.items()},
        "best": "min",
    }  # fmt: skip


def test_stages_accumulate(abc: list[Path]) -> None:
    code, stdout, _ = invoke("fuse", *abc, "--stage", "a,b", "--stage", "+c", "--json")
    assert code == 0
    first, second = json.loads(stdout)["stages"]
    assert first["modalities"] == ["a", "b"]
    assert first["best"] == "min" and first["accuracy"] == pytest.approx(5 / 6)
    assert second["modalities"] == ["a", "b", "c"]
    code, _, message = invoke("fuse", *abc, "--stage", "a,d")
    assert code == 2 and "'d' is not a fused table (a, b, c)" in message


def test_align_nearest_pairs_within_a_recording(tmp_path: Path) -> None:
    s = SECOND
    a = _write(
        tmp_path / "a.parquet", "a", [[.8, .2], [.3, .7], [.6, .4], [.5, .5]], ["x", "y", "x", "y"],
        classes=["x", "y"], ids=["a1", "a2", "a3", "a4"],
        recording_id=["r1", "r1", "r2", "r2"], t_start_ns=[0, s, 0, 2 * s],
    )  # fmt: skip
    b = _write(
        tmp_path / "b.parquet", "b",
        [[.6, .4], [.2, .8], [.9, .1], [.1, .9], [.99, .01], [.4, .6]],
        ["x", "y", "x", "y", "x", "y"], classes=["x", "y"],
        ids=["b1", "b2", "b3", "b4", "b5", "b6"],
        recording_id=["r1", "r1", "r2", "r2", "r3", "r1"],
        t_start_ns=[s // 50, 97 * s // 100, s // 2, 204 * s // 100, 0, 106 * s // 100],
    )  # fmt: skip
    # a1 (r1, 0 s) - b1 (0.02 s); a2 (r1, 1 s) - b2 (0.97 s; b6 at 1.06 s is farther);
    # a3 (r2, 0 s): b3 is 0.5 s away, b5 at 0 s is another recording -> unpaired;
    # a4 (r2, 2 s) - b4 (2.04 s)
    out = tmp_path / "fused.parquet"
    result = fuse([a, b], align="nearest", tolerance_s=0.05, output=out)
    assert result.n_samples == 3 and result.unpaired == {"a": 1, "b": 3}
    table = read_probs(out)
    assert list(table.keys["sample_id"]) == ["a1", "a2", "a4"]
    # product: a1.b1 [.48, .08] -> [6/7, 1/7]; a2.b2 [.06, .56] -> [3/31, 28/31];
    # a4.b4 [.05, .45] -> [.1, .9]
    np.testing.assert_allclose(table.P, [[6 / 7, 1 / 7], [3 / 31, 28 / 31], [0.1, 0.9]])
    assert result.rules["product"].accuracy == 1.0
    assert table.provenance["pairing"] == "nearest"
    code, _, message = invoke("fuse", a, b, "--align", "nearest", "--tolerance", "0.01")
    assert code == 2 and "--tolerance 0.01 s" in message
    code, _, message = invoke("fuse", a, b)  # --align key: no sample_id in common
    assert code == 2 and "no sample_id in common" in message


def test_align_by_label_is_flagged(tmp_path: Path) -> None:
    a = _write(
        tmp_path / "a.parquet", "a", [[.9, .1], [.6, .4], [.2, .8]], ["x", "x", "y"],
        classes=["x", "y"], ids=["a1", "a2", "a3"],
    )  # fmt: skip
    b = _write(
        tmp_path / "b.parquet", "b", [[.3, .7], [.7, .3], [.4, .6], [.1, .9]],
        ["y", "x", "x", "y"], classes=["x", "y"], ids=["b1", "b2", "b3", "b4"],
    )  # fmt: skip
    out = tmp_path / "fused.parquet"
    code, stdout, _ = invoke(
        "fuse", a, b, "--align", "by-label", "--rule", "product", "-o", out, "--json"
    )
    assert code == 0
    doc = json.loads(stdout)
    assert doc["flags"] == [BY_LABEL_FLAG] and doc["pairing"] == "by-label"
    # x: a1-b2, a2-b3; y: a3-b1 (b4 left over)
    assert doc["n_samples"] == 3 and doc["unpaired"] == {"a": 0, "b": 1}
    table = read_probs(out)
    assert table.provenance["pairing"] == "by-label"
    assert table.provenance["flags"] == [BY_LABEL_FLAG]
    assert list(table.keys["sample_id"]) == ["a1", "a2", "a3"]
    # a1.b2 [.63, .03] -> [21/22, 1/22]; a2.b3 [.24, .24] -> [.5, .5]; a3.b1 [.06, .56]
    np.testing.assert_allclose(table.P, [[21 / 22, 1 / 22], [0.5, 0.5], [3 / 31, 28 / 31]])
    report = evaluate([out]).report
    assert report.pairing == "by-label" and report.scores.accuracy == 1.0  # a tie goes to x


def test_different_class_sets_exit_2(abc: list[Path], tmp_path: Path) -> None:
    other = _write(tmp_path / "w.parquet", "w", A, LABELS, classes=["x", "y", "w"])
    code, _, message = invoke("fuse", abc[0], other)
    assert code == 2
    assert "classes differ" in message and "has w" in message and "lacks z" in message
    with pytest.raises(DatasetError, match="has w; lacks z"):
        fuse([abc[0], other])


def test_nan_probability_exit_2(abc: list[Path], tmp_path: Path) -> None:
    bad = [row[:] for row in A]
    bad[2][1] = float("nan")
    nan = _write(tmp_path / "nan.parquet", "nan", bad, LABELS)
    code, _, message = invoke("fuse", abc[0], nan)
    assert code == 2 and "1 NaN/infinite probabilities (first in p_y)" in message


def test_calibrate_reports_ece_per_modality(tmp_path: Path) -> None:
    n = 60
    y = np.arange(n) % 3
    groups = [f"g{i // 15}" for i in range(n)]  # 4 groups of 15, 5 of each class

    def overconfident(right: np.ndarray) -> list[list[float]]:
        pred = np.where(right, y, (y + 1) % 3)
        p = np.full((n, 3), 0.025)
        p[np.arange(n), pred] = 0.95
        return p.tolist()

    right_a = np.arange(n) % 5 < 3  # 36 of 60 right, all at confidence 0.95
    right_b = np.arange(n) % 4 != 0  # 45 of 60 right
    labels = [XYZ[c] for c in y]
    paths = [
        _write(tmp_path / f"{name}.parquet", name, overconfident(right), labels, group=groups)
        for name, right in (("a", right_a), ("b", right_b))
    ]
    code, stdout, _ = invoke("fuse", *paths, "--calibrate", "sigmoid", "--json")
    assert code == 0
    calibration = json.loads(stdout)["calibration"]
    assert list(calibration) == ["a", "b"]
    # one confidence bin: ECE = |accuracy - 0.95| = |0.6 - 0.95| and |0.75 - 0.95|
    assert calibration["a"]["before"] == pytest.approx(0.35)
    assert calibration["b"]["before"] == pytest.approx(0.20)
    for name in ("a", "b"):
        assert calibration[name]["after"] < calibration[name]["before"] / 2
    table = read_probs(paths[0])
    index = np.array([XYZ.index(v) for v in table.keys["label"]])
    assert expected_calibration_error(table.P, index) == pytest.approx(0.35)
    code, _, message = invoke("fuse", *paths, "--calibrate", "beta")
    assert code == 2 and message == "--calibrate 'beta': unknown (use sigmoid or isotonic)"


def test_one_table_and_unknown_rule_exit_2(abc: list[Path]) -> None:
    code, _, message = invoke("fuse", abc[0])
    assert code == 2 and "two or more" in message
    code, _, message = invoke("fuse", *abc[:2], "--rule", "vote")
    assert code == 2 and "--rule 'vote'" in message
