"""signal-window features by hand: a sine, a constant channel, identical channels, derived ones."""

from __future__ import annotations

import numpy as np
import pytest

from terrainctl.features import signal

FS = 100.0
N = 200  # 2 s at 100 Hz


def _sine(amplitude: float = 2.0, freq: float = 20.0, offset: float = 3.0) -> np.ndarray:
    t = np.arange(N) / FS
    return offset + amplitude * np.sin(2 * np.pi * freq * t)


def test_level_spread_shape_of_a_sine() -> None:
    x = _sine()[None, None]  # (1, 1, N): offset 3, amplitude 2, 20 Hz, 40 whole cycles
    got = dict(zip(signal.STATS, signal.level_spread_shape(x)[0, 0].tolist(), strict=True))
    assert got["mean"] == pytest.approx(3.0)
    assert got["std"] == pytest.approx(2.0 / np.sqrt(2.0))  # A / √2
    assert got["rms"] == pytest.approx(np.sqrt(9.0 + 2.0))  # √(offset² + A²/2)
    peak = 2.0 * np.sin(2 * np.pi / 5)  # 5 samples per cycle: the samples nearest the crest
    assert got["min"] == pytest.approx(3.0 - peak) and got["max"] == pytest.approx(3.0 + peak)
    assert got["q50"] == pytest.approx(3.0, abs=1e-9)
    assert got["skew"] == pytest.approx(0.0, abs=1e-9)
    assert got["kurt"] == pytest.approx(-1.5)  # a sine: m4 / m2² = 3/2


def test_band_power_centroid_and_rolloff_of_a_sine() -> None:
    x = _sine()[None, None]
    psd = signal.band_log_psd(x, bands=8)[0, 0]  # 8 bands of 6.25 Hz up to 50 Hz
    assert int(np.argmax(psd)) == 3  # 20 Hz lies in 18.75–25 Hz
    power = 10.0**psd - signal.LOG_FLOOR
    assert power.sum() == pytest.approx(2.0, rel=0.02)  # the variance A²/2
    # Hann: the 20 Hz bin holds 4/6 of the power, bins 19 and 21 Hz 1/6 each; bin 19 Hz
    # (18.5–19.5 Hz) is one quarter below the 18.75 Hz band edge
    np.testing.assert_allclose(power[2:4], [2.0 * 0.25 / 6, 2.0 * (4 + 1 + 0.75) / 6], rtol=1e-6)
    centroid, entropy, rolloff = signal.spectral_shape(x, rate_hz=FS)[0, 0]
    assert centroid == pytest.approx(20.0, abs=0.2)
    assert 19.0 <= rolloff <= 21.0
    assert 0.0 < entropy < 0.3


def test_band_matrix_shares_each_bin_once() -> None:
    freqs = np.linspace(0.0, 0.5, 11)  # df = 0.05; end bins are half inside [0, 0.5]
    m = signal.band_matrix(freqs, 3)
    assert m.shape == (11, 3)
    np.testing.assert_allclose(m.sum(axis=1), [0.025] + [0.05] * 9 + [0.025])
    np.testing.assert_allclose(m.sum(axis=0), [0.5 / 3] * 3)


def test_constant_channel_is_valid_with_zero_spread() -> None:
    x = np.stack([np.full(N, 0.1), _sine()])[None]  # channel 0 held constant (0.1 is inexact)
    stats = signal.level_spread_shape(x)[0, 0]
    got = dict(zip(signal.STATS, stats.tolist(), strict=True))
    assert got["mean"] == pytest.approx(0.1) and got["rms"] == pytest.approx(0.1)
    assert (got["std"], got["skew"], got["kurt"]) == (0.0, 0.0, 0.0)
    assert signal.spectral_shape(x, rate_hz=FS)[0, 0].tolist() == [0.0, 0.0, 0.0]
    assert signal.band_log_psd(x)[0, 0] == pytest.approx(np.log10(signal.LOG_FLOOR), abs=1e-6)
    assert signal.channel_correlation(x)[0].tolist() == [0.0]
    assert np.isfinite(signal.signal_features(x, rate_hz=FS)).all()


def test_correlation_of_identical_and_opposite_channels() -> None:
    s = _sine()
    x = np.stack([s, s, 6.0 - s])[None]  # 6 − s is −s shifted
    np.testing.assert_allclose(signal.channel_correlation(x)[0], [1.0, -1.0, -1.0])
    assert signal.correlation_names(["a", "b", "c"]) == ["corr_a_b", "corr_a_c", "corr_b_c"]


def test_derived_channels_and_effort_per_speed() -> None:
    imu = np.array([[3.0, 4.0, 0.0, 1.0, 2.0, 2.0]])
    values, names = signal.derived_channels(imu, ["ax", "ay", "az", "gx", "gy", "gz"], "imu")
    assert names == ["acc_norm", "gyro_norm"] and values.tolist() == [[5.0, 3.0]]
    channels = ["left_wheel_velocity", "right_wheel_velocity", "left_wheel_effort",
                "right_wheel_effort"]  # fmt: skip
    joints = np.array([[0.5, 0.25, 2.0, 1.0]])
    values, names = signal.derived_channels(joints, channels, "joints")
    assert names == ["velocity_lr_diff", "effort_lr_diff"] and values.tolist() == [[0.25, 1.0]]
    windows = np.repeat(joints.T[None], 10, axis=2)  # (1, 4, 10) held values
    ratio, names = signal.effort_per_speed(windows, channels, speed_floor=1e-3)
    assert names == ["left_wheel_effort_per_speed", "right_wheel_effort_per_speed"]
    np.testing.assert_allclose(ratio, [[4.0, 4.0]])  # 2 / 0.5, 1 / 0.25
    stopped = np.zeros((1, 4, 10))
    stopped[0, 2] = 3.0
    ratio, _ = signal.effort_per_speed(stopped, channels, speed_floor=0.5)
    np.testing.assert_allclose(ratio, [[6.0, 0.0]])  # 3 / floor


def test_slow_and_fast_signals_on_1_7_s_windows() -> None:
    rng = np.random.default_rng(0)
    for rate, n in ((15.0, 25), (100.0, 170)):  # wheel joints, IMU
        x = rng.normal(size=(4, 3, n))
        out = signal.signal_features(x, rate_hz=rate, bands=8)
        assert out.shape == (4, 3 * (12 + 8 + 3) + 3)
        assert np.isfinite(out).all()
        assert (out[:, 20::23] <= rate / 2).all()  # centroid within 0..Nyquist
    with pytest.raises(ValueError, match="too short"):
        signal.signal_features(np.zeros((1, 1, 5)), rate_hz=15.0)
