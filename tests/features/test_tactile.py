"""Eq. 2 tactile features against scipy.stats and hand-computed FFT bins."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from terrainctl.features.tactile import (
    fft_names,
    stats_names,
    tactile_fft,
    tactile_stats,
    tactile_stats_fft,
)


def test_moments_match_scipy_population_definitions() -> None:
    rng = np.random.default_rng(0)
    windows = rng.gamma(2.0, size=(5, 6, 400))
    feats, valid = tactile_stats(windows)
    assert feats.shape == (5, 24) and valid.all()
    got = feats.reshape(5, 6, 4)
    np.testing.assert_allclose(got[..., 0], np.var(windows, axis=2), rtol=1e-12)
    np.testing.assert_allclose(got[..., 1], stats.skew(windows, axis=2, bias=True), rtol=1e-10)
    np.testing.assert_allclose(
        got[..., 2], stats.kurtosis(windows, axis=2, fisher=True, bias=True), rtol=1e-10
    )
    np.testing.assert_allclose(got[..., 3], stats.moment(windows, 5, axis=2), rtol=1e-10)


def test_hand_computed_moments() -> None:
    # x = [0, 0, 0, 4]: mean 1, deviations [-1, -1, -1, 3]
    x = np.array([[[0.0, 0.0, 0.0, 4.0]]])
    ((var, skew, kurt, m5),) = tactile_stats(x)[0]
    assert var == 3.0  # (1 + 1 + 1 + 9) / 4
    assert skew == pytest.approx(6.0 / 3.0**1.5)  # m3 = (-3 + 27) / 4 = 6
    assert kurt == pytest.approx(21.0 / 9.0 - 3.0)  # m4 = (3 + 81) / 4 = 21
    assert m5 == 60.0  # (-3 + 243) / 4


def test_constant_channel_is_valid_with_zero_moments() -> None:
    x = np.zeros((2, 2, 50))
    x[0, :, ::2] = 1.0
    x[1, 0] = 0.1  # channel 0 constant in window 1 (0.1 is not exact in binary)
    x[1, 1] = np.linspace(0, 1, 50)
    feats, valid = tactile_stats(x)
    assert valid.tolist() == [True, True]
    assert feats[1, :4].tolist() == [0.0, 0.0, 0.0, 0.0]  # var, skew, kurt, m5 of the flat one
    assert feats[1, 4] == pytest.approx(np.var(np.linspace(0, 1, 50)))
    assert np.isfinite(feats).all()


def test_fft_bins_of_a_sine() -> None:
    n = 400
    t = np.arange(n)
    # 3 cycles per window → all energy in bin 3, |X_3| = A·N/2; DC (offset 5) dropped
    x = 5.0 + 2.0 * np.sin(2 * np.pi * 3 * t / n)
    feats = tactile_fft(np.tile(x, (1, 6, 1)))
    assert feats.shape == (1, 144)
    first = feats[0, :24]
    assert first[2] == pytest.approx(2.0 * n / 2)
    assert np.delete(first, 2).max() < 1e-9


def test_names_and_too_short_windows() -> None:
    assert stats_names(["fx"]) == ["fx_var", "fx_skew", "fx_kurt", "fx_m5"]
    assert fft_names(["fx"], 3) == ["fx_fft01", "fx_fft02", "fx_fft03"]
    with pytest.raises(ValueError, match="too short"):
        tactile_fft(np.zeros((1, 6, 40)))


def _whole_batch_reference(x: np.ndarray, bins: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """The one-pass implementation (all windows at once), kept to hold the bits; a constant
    channel has variance, skewness, kurtosis and 5th moment 0."""
    d = x - x.mean(axis=2, keepdims=True)
    d2 = d * d
    m2 = d2.mean(axis=2)
    flat = np.sqrt(m2) <= 1e-12 * np.abs(x).max(axis=2)
    safe = np.where(flat, 1.0, m2)
    s = np.stack(
        [np.where(flat, 0.0, m2), np.where(flat, 0.0, (d2 * d).mean(axis=2) / safe**1.5),
         np.where(flat, 0.0, (d2 * d2).mean(axis=2) / (safe * safe) - 3.0),
         np.where(flat, 0.0, (d2 * d2 * d).mean(axis=2))], axis=2,
    ).reshape(len(x), -1)  # fmt: skip
    f = np.abs(np.fft.rfft(x, axis=2))[:, :, 1 : bins + 1].reshape(len(x), -1)
    return s, f


@pytest.mark.parametrize("n_windows", [1, 12, 13, 14, 200])
def test_cache_sized_blocks_give_the_whole_batch_bits(n_windows: int) -> None:
    # 6x400 float64 windows come in blocks of 13: batches below, at and across block edges
    rng = np.random.default_rng(n_windows)
    x = rng.gamma(2.0, size=(n_windows, 6, 400)) * 7.0 - 3.0
    x[0, 2] = 1.5  # a constant channel: a valid window, its channel's four values 0
    if n_windows > 12:
        # nearly constant channels on both sides of the 1e-12 flatness threshold
        ramp = np.linspace(-1.0, 1.0, 400)
        x[11, 0] = 1e6 * (1.0 + 1e-13 * ramp)  # relative std ~6e-14: flat
        x[11, 1] = 1e6 * (1.0 + 1e-11 * ramp)  # ~6e-12: not flat
        x[12, 3] = -2.0
        x[12, 3, 7] = -2.0 + 1e-12
    stats_ref, fft_ref = _whole_batch_reference(x)
    feats, valid = tactile_stats(x)
    assert np.array_equal(feats, stats_ref) and valid.all()
    assert np.array_equal(feats[0, 8:12], np.zeros(4)) and np.all(feats[0, :8] != 0)
    if n_windows > 12:
        assert np.array_equal(feats[11, :4], np.zeros(4)) and feats[11, 4] > 0
    assert np.array_equal(tactile_fft(x), fft_ref)
    both = tactile_stats_fft(x)  # one pass, the same bits
    assert np.array_equal(both[0], stats_ref) and np.array_equal(both[1], fft_ref)
    x32 = x.astype(np.float32)  # converted block by block, same as converting first
    assert np.array_equal(tactile_stats(x32)[0], _whole_batch_reference(x32.astype(np.float64))[0])
