"""Kittler's fusion rules, decisions and the alignment helpers, on hand-computed arrays."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from terrainctl.core.fusion import (
    RULES,
    align_by_key,
    align_by_label,
    align_nearest,
    combine,
    decide,
    modality_subsets,
)
from terrainctl.errors import ConfigError

# R=3 classifiers, n=2 samples, k=3 classes
PROBS = np.array(
    [
        [[0.6, 0.3, 0.1], [0.2, 0.5, 0.3]],
        [[0.5, 0.4, 0.1], [0.1, 0.3, 0.6]],
        [[0.2, 0.2, 0.6], [0.3, 0.3, 0.4]],
    ]
)
# per class over the 3 classifiers:
#   sample 0: c0 (.6 .5 .2)  c1 (.3 .4 .2)  c2 (.1 .1 .6)
#   sample 1: c0 (.2 .1 .3)  c1 (.5 .3 .3)  c2 (.3 .6 .4)
EXPECTED = {
    # min: s0 (.2 .2 .1)/.5, s1 (.1 .3 .3)/.7; ties → lowest index (0, then 1)
    "min": ([[0.4, 0.4, 0.2], [1 / 7, 3 / 7, 3 / 7]], [0, 1]),
    # max: s0 (.6 .4 .6)/1.6 (tie 0/2 → 0), s1 (.3 .5 .6)/1.4
    "max": ([[0.375, 0.25, 0.375], [3 / 14, 5 / 14, 6 / 14]], [0, 2]),
    # median: s0 (.5 .3 .1)/.9, s1 (.2 .3 .4)/.9
    "median": ([[5 / 9, 3 / 9, 1 / 9], [2 / 9, 3 / 9, 4 / 9]], [0, 2]),
    # sum: s0 (1.3 .9 .8)/3, s1 (.6 1.1 1.3)/3
    "sum": ([[13 / 30, 9 / 30, 8 / 30], [6 / 30, 11 / 30, 13 / 30]], [0, 2]),
    "mean": ([[13 / 30, 9 / 30, 8 / 30], [6 / 30, 11 / 30, 13 / 30]], [0, 2]),
    # product: s0 (.06 .024 .006)/.09, s1 (.006 .045 .072)/.123
    "product": ([[2 / 3, 4 / 15, 1 / 15], [6 / 123, 45 / 123, 72 / 123]], [0, 2]),
}


@pytest.mark.parametrize("rule", RULES)
def test_each_rule_on_hand_computed_array(rule: str) -> None:
    fused = combine(PROBS, rule)
    expected, decisions = EXPECTED[rule]
    assert_allclose(fused, expected, rtol=1e-12)
    assert_allclose(fused.sum(axis=1), [1.0, 1.0], rtol=1e-12)
    assert_array_equal(decide(fused), decisions)


def test_zero_row_becomes_uniform() -> None:
    # min of (1 0 0) and (0 1 0) is all zeros → uniform
    probs = np.array([[[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]]])
    assert_allclose(combine(probs, "min"), [[1 / 3, 1 / 3, 1 / 3]])


def test_product_equals_normalised_plain_product_without_underflow() -> None:
    rng = np.random.default_rng(7)
    probs = rng.dirichlet(np.ones(5), size=(4, 10))  # (R=4, n=10, k=5)
    plain = probs.prod(axis=0)
    assert_allclose(combine(probs, "product"), plain / plain.sum(axis=1, keepdims=True), rtol=1e-10)


def test_product_does_not_underflow() -> None:
    # 5 classifiers, 4 classes; class 1 gets 3e-200, the others 1e-200 from every classifier
    probs = np.full((5, 1, 4), 1e-200)
    probs[:, 0, 1] = 3e-200
    assert not probs.prod(axis=0).any()  # plain product: all zeros
    fused = combine(probs, "product")
    # ratio 3**5 = 243 → (1 243 1 1)/246
    assert_allclose(fused, [[1 / 246, 243 / 246, 1 / 246, 1 / 246]], rtol=1e-10)
    assert_array_equal(decide(fused), [1])


def test_product_of_cubed_tiny_values() -> None:
    # (1e-200)**3 vs (2e-200)**3 → ratio 8 → (1 8)/9
    probs = np.array([[[1e-200, 2e-200]]] * 3)
    assert_allclose(combine(probs, "product"), [[1 / 9, 8 / 9]], rtol=1e-10)


def test_product_class_vetoed_by_one_zero_loses() -> None:
    # class 0 is 0.98 twice but vetoed once; class 2 never vetoed
    probs = np.array([[[0.0, 0.001, 0.999]], [[0.98, 0.01, 0.01]], [[0.98, 0.01, 0.01]]])
    fused = combine(probs, "product")
    # contenders c1, c2: 1e-7 vs 9.99e-5
    total = 1e-7 + 0.999e-4
    assert_allclose(fused, [[0.0, 1e-7 / total, 0.999e-4 / total]], rtol=1e-9)
    assert_array_equal(decide(fused), [2])


def test_product_all_vetoed_least_vetoed_compete() -> None:
    # every class vetoed once → compete on the rest: c0 .7*.6, c1 .5*.4, c2 .5*.3
    once = np.array([[[0.0, 0.5, 0.5]], [[0.7, 0.0, 0.3]], [[0.6, 0.4, 0.0]]])
    assert_allclose(combine(once, "product"), [[0.42 / 0.77, 0.2 / 0.77, 0.15 / 0.77]])
    # zeros per class (2 1 1): c0 is out despite its .7; c1 .5*.4 = .2, c2 .5*.3 = .15
    twice = np.array([[[0.0, 0.5, 0.5]], [[0.7, 0.0, 0.3]], [[0.0, 0.4, 0.0]]])
    fused = combine(twice, "product")
    assert_allclose(fused, [[0.0, 0.2 / 0.35, 0.15 / 0.35]])
    assert_array_equal(decide(fused), [1])


def test_decide_tie_goes_to_lowest_index() -> None:
    assert_array_equal(decide(np.array([[0.4, 0.4, 0.2], [0.1, 0.45, 0.45]])), [0, 1])


@pytest.mark.parametrize(
    ("probs", "rule", "match"),
    [
        (np.array([[[np.nan, 0.5]]]), "sum", "NaN"),
        (np.array([[[-0.1, 1.0]]]), "sum", "negative"),
        (np.array([[[0.5, 1.5]]]), "max", "above 1"),
        (np.array([[0.5, 0.5]]), "sum", "shape"),
        (np.array([[[0.5, 0.5]]]), "vote", "unknown fusion rule 'vote'"),
    ],
)
def test_combine_rejects_bad_input(probs: np.ndarray, rule: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        combine(probs, rule)


def test_combine_accepts_round_off_above_one() -> None:
    assert_allclose(combine(np.array([[[1.0 + 1e-12, 0.0]]]), "sum"), [[1.0, 0.0]])


def test_align_by_key_permuted_with_missing_key() -> None:
    keys = [
        np.array(["a", "b", "c", "d"]),
        ["d", "c", "a", "x"],  # no "b"
        np.array(["c", "a", "d", "b"]),
    ]
    idx = align_by_key(keys)
    # common keys in table-0 order: a, c, d
    assert_array_equal(idx[0], [0, 2, 3])
    assert_array_equal(idx[1], [2, 1, 0])
    assert_array_equal(idx[2], [1, 0, 2])
    assert all(i.dtype == np.intp for i in idx)


def test_align_by_key_empty_table_matches_nothing() -> None:
    idx = align_by_key([["a", "b"], np.array([], dtype=str)])
    assert [i.size for i in idx] == [0, 0]


def test_align_by_key_duplicate_key() -> None:
    with pytest.raises(ConfigError, match=r"key 'a' occurs more than once in table 1"):
        align_by_key([["a", "b"], ["a", "b", "a"]])


def test_align_nearest_timeline() -> None:
    recordings = [
        np.array(["r1", "r1", "r1", "r2"]),
        np.array(["r1", "r1", "r2", "r1"]),
        np.array(["r1", "r1", "r1", "r2"]),
    ]
    times = [
        np.array([100, 200, 300, 100], dtype=np.int64),
        np.array([190, 250, 500, 90], dtype=np.int64),
        np.array([110, 90, 195, 100], dtype=np.int64),
    ]
    # ref 0 (r1, 100): table 1 → 90 (row 3, dt 10); table 2 → 90/110 tie → earlier, row 1
    # ref 1 (r1, 200): table 1 → 190 (row 0);       table 2 → 195 (row 2)
    # ref 2 (r1, 300): table 1 nearest is 250, dt 50 > 20 → dropped
    # ref 3 (r2, 100): table 1 only has r2 at 500 → dropped
    idx = align_nearest(recordings, times, tolerance_ns=20)
    assert_array_equal(idx[0], [0, 1])
    assert_array_equal(idx[1], [3, 0])
    assert_array_equal(idx[2], [1, 2])
    # |dt| == tolerance still pairs; one less drops every reference sample
    assert_array_equal(align_nearest(recordings, times, tolerance_ns=10)[1], [3, 0])
    assert [i.size for i in align_nearest(recordings, times, tolerance_ns=9)] == [0, 0, 0]


def test_align_nearest_rejects_negative_tolerance() -> None:
    with pytest.raises(ConfigError, match="tolerance_ns is -1"):
        align_nearest([["r"], ["r"]], [np.array([0]), np.array([0])], tolerance_ns=-1)


def test_align_by_label_counts_per_class() -> None:
    labels = [
        np.array(["grass", "sand", "grass", "asphalt", "grass"]),
        np.array(["sand", "grass", "sand", "grass", "tile"]),
    ]
    # asphalt and tile are missing from one table; grass: min(3, 2) = 2, sand: min(1, 2) = 1
    idx = align_by_label(labels)
    assert_array_equal(idx[0], [0, 2, 1])
    assert_array_equal(idx[1], [1, 3, 0])
    idx = align_by_label(labels, per_class=1)
    assert_array_equal(idx[0], [0, 1])
    assert_array_equal(idx[1], [1, 0])


def test_modality_subsets_order() -> None:
    subsets = modality_subsets(["ft", "depth", "rgb"])
    assert subsets == [
        ("ft",),
        ("depth",),
        ("rgb",),
        ("ft", "depth"),
        ("ft", "rgb"),
        ("depth", "rgb"),
        ("ft", "depth", "rgb"),
    ]
    assert modality_subsets(["ft", "depth", "rgb"], min_size=2) == subsets[3:]
    assert len(subsets[3:]) == 4
