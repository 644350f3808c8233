"""Top-label ECE and cross-fitted recalibration."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from terrainctl.core.calibration import calibrate_cross_fitted, expected_calibration_error
from terrainctl.errors import ConfigError


def _overconfident(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """600 samples, 3 classes, 6 groups: right 60 % of the time, but reports 0.95."""
    rng = np.random.default_rng(seed)
    n, k = 600, 3
    y = rng.integers(0, k, n)
    right = rng.random(n) < 0.6
    pred = np.where(right, y, (y + rng.integers(1, k, n)) % k)
    probs = np.full((n, k), 0.025)
    probs[np.arange(n), pred] = 0.95
    groups = np.repeat(np.arange(6), n // 6)
    return probs, y, groups


def test_ece_hand_computed() -> None:
    probs = np.array([[0.9, 0.1], [0.2, 0.8], [0.6, 0.4], [0.5, 0.5]])
    y = np.array([0, 0, 0, 1])
    # bin (0.5, 1]: conf .9 .8 .6 (right, wrong, right) → 3/4 * |2/3 - 0.7667| = 0.075
    # bin (0, 0.5]: conf .5, predicts 0 (tie), wrong   → 1/4 * |0 - 0.5|     = 0.125
    assert expected_calibration_error(probs, y, bins=2) == pytest.approx(0.2, abs=1e-12)


def test_ece_perfectly_calibrated_is_near_zero() -> None:
    rng = np.random.default_rng(0)
    confidence = rng.uniform(0.5, 1.0, 20_000)
    y = np.where(rng.random(20_000) < confidence, 0, 1)
    probs = np.stack([confidence, 1 - confidence], axis=1)
    assert expected_calibration_error(probs, y) < 0.01


def test_ece_rejects_bad_labels() -> None:
    with pytest.raises(ConfigError, match="class index 2"):
        expected_calibration_error(np.array([[0.5, 0.5]]), np.array([2]))


@pytest.mark.parametrize(("method", "factor"), [("sigmoid", 10.0), ("isotonic", 8.0)])
def test_calibration_fixes_overconfidence(method: str, factor: float) -> None:
    probs, y, groups = _overconfident()
    before = expected_calibration_error(probs, y)
    assert before == pytest.approx(0.35, abs=0.02)  # 0.95 reported, ~0.6 right
    calibrated = calibrate_cross_fitted(probs, y, groups, method=method)
    assert calibrated.shape == probs.shape
    assert_allclose(calibrated.sum(axis=1), 1.0, rtol=1e-12)
    assert expected_calibration_error(calibrated, y) < before / factor
    # top-label confidence lands near the true accuracy 0.6
    assert calibrated.max(axis=1).mean() == pytest.approx(0.6, abs=0.03)


def test_calibration_is_deterministic_for_a_seed() -> None:
    probs, y, groups = _overconfident()
    first = calibrate_cross_fitted(probs, y, groups, seed=3)
    assert_array_equal(first, calibrate_cross_fitted(probs, y, groups, seed=3))


def test_class_absent_from_training_fold_keeps_raw_column() -> None:
    probs, y, groups = _overconfident()
    y = y.copy()
    y[(y == 2) & (groups != 0)] = 1  # class 2 only occurs in group 0
    calibrated = calibrate_cross_fitted(probs, y, groups, n_splits=6)
    # group 0 is calibrated without class 2: that column keeps its raw probability
    in_zero = groups == 0
    assert_allclose(calibrated[in_zero, 2], probs[in_zero, 2], rtol=1e-12)
    assert_allclose(calibrated.sum(axis=1), 1.0, rtol=1e-12)


def test_single_class_training_folds_are_left_uncalibrated() -> None:
    # group 0 holds only class 0, group 1 only class 1: each map would see one class
    probs = np.array([[0.7, 0.3], [0.6, 0.4], [0.2, 0.8], [0.1, 0.9]])
    y = np.array([0, 0, 1, 1])
    groups = np.array(["a", "a", "b", "b"])
    assert_allclose(calibrate_cross_fitted(probs, y, groups), probs, rtol=1e-12)


def test_one_group_is_an_error() -> None:
    probs, y, _ = _overconfident()
    with pytest.raises(ConfigError, match="at least two groups"):
        calibrate_cross_fitted(probs, y, np.zeros(len(y), dtype=int))


def test_unknown_method_is_an_error() -> None:
    probs, y, groups = _overconfident()
    with pytest.raises(ConfigError, match="^calibration method 'beta': unknown"):
        calibrate_cross_fitted(probs, y, groups, method="beta")
