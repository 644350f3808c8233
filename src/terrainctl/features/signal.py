"""Signal-window features for any continuous multichannel table (imu, joints, ft, numeric columns).

Windows come as one array ``(W, C, N)``: W windows of C channels and N samples, uniformly
spaced at ``rate_hz`` (a scalar or one rate per window, Hz). Every function is vectorised
over windows and channels. A constant channel is a valid window: its spread, shape,
spectrum and correlations are 0 (and its log band powers the floor, :data:`LOG_FLOOR`).

- :func:`level_spread_shape`: mean, std, min, max, RMS, quantiles, skewness, kurtosis.
- :func:`band_log_psd`: Welch PSD (scipy.signal.welch, Hann, 50 % overlap) integrated over
  ``bands`` equal bands of 0..Nyquist, log10; resolution follows the window (``nperseg``
  is a fraction of N), so 15 Hz joints and 100 Hz IMU both work on 1.7 s windows.
- :func:`spectral_shape`: spectral centroid (Hz), normalised spectral entropy (0..1),
  85 % roll-off frequency (Hz).
- :func:`channel_correlation`: Pearson correlation of every channel pair.
- :func:`derived_channels`: |a| and |ω| for imu; left − right velocity and effort for joints.
- :func:`effort_per_speed`: mean |effort| over mean |velocity| per joint and window.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrainctl.features.tactile import check_windows

STATS = ("mean", "std", "min", "max", "rms", "q05", "q25", "q50", "q75", "q95", "skew", "kurt")
QUANTILES = (0.05, 0.25, 0.50, 0.75, 0.95)
SPECTRAL = ("centroid", "entropy", "rolloff")
LOG_FLOOR = 1e-12  # added to band powers before log10 (units² of the channel)
ROLLOFF = 0.85

Array = NDArray[np.float64]


def _check(windows: Any, min_samples: int = 2) -> Array:
    """``windows`` as float64 (W, C, N), checked as the tactile extractors check theirs."""
    return np.asarray(check_windows(windows, min_samples), dtype=np.float64)


def _flat(x: Array, std: Array) -> NDArray[np.bool_]:
    """Channels constant up to rounding: std at most 1e-12 of the channel's largest |value|."""
    scale = np.abs(x).max(axis=2)
    return np.asarray(std <= 1e-12 * scale, dtype=bool)


def level_spread_shape(windows: Any) -> Array:
    """Per channel :data:`STATS` → (W, C, 12).

    std is the population std (divide by N); RMS = sqrt(mean(x²)); quantiles are numpy's
    linear ones; skewness m3/m2^1.5 and Fisher kurtosis m4/m2² − 3 (both 0 on a constant
    channel).
    """
    x = _check(windows)
    mean = x.mean(axis=2)
    d = x - mean[..., None]
    m2 = (d * d).mean(axis=2)
    std = np.sqrt(m2)
    flat = _flat(x, std)
    safe = np.where(flat, 1.0, m2)
    skew = np.where(flat, 0.0, (d**3).mean(axis=2) / safe**1.5)
    kurt = np.where(flat, 0.0, (d**4).mean(axis=2) / safe**2 - 3.0)
    std = np.where(flat, 0.0, std)
    rms = np.sqrt((x * x).mean(axis=2))
    quant = np.moveaxis(np.quantile(x, QUANTILES, axis=2), 0, 2)
    parts = [mean, std, x.min(axis=2), x.max(axis=2), rms]
    return np.concatenate([np.stack(parts, 2), quant, np.stack([skew, kurt], 2)], axis=2)


def welch_psd(windows: Any, *, fraction: float = 0.5) -> tuple[Array, Array]:
    """One-sided Welch PSD per channel: (frequencies (F,) in cycles/sample, psd (W, C, F)).

    ``nperseg = max(8, round(fraction·N))`` (at most N), Hann window, 50 % overlap, each
    segment's mean removed; density scaling, so ``sum(psd)·df`` is the variance (0 for a
    constant channel).
    """
    from scipy.signal import welch

    x = _check(windows, 8)
    n = x.shape[2]
    nperseg = min(n, max(8, round(fraction * n)))
    freqs, psd = welch(x, fs=1.0, window="hann", nperseg=nperseg, noverlap=nperseg // 2,
                       detrend="constant", scaling="density", axis=-1)  # fmt: skip
    psd = np.asarray(psd, dtype=np.float64)
    psd[_flat(x, x.std(axis=2))] = 0.0  # rounding noise of a constant channel is no power
    return np.asarray(freqs, dtype=np.float64), psd


def band_matrix(freqs: Array, bands: int) -> Array:
    """(F, bands) share of each Welch bin in each of ``bands`` equal bands of 0..0.5.

    Bin k covers ``[f_k − df/2, f_k + df/2]`` clipped to [0, 0.5]; a band gets the part of
    each bin it overlaps, so bands narrower than a bin still get their share.
    """
    df = freqs[1] - freqs[0]
    lo = np.clip(freqs - df / 2, 0.0, 0.5)[:, None]
    hi = np.clip(freqs + df / 2, 0.0, 0.5)[:, None]
    edges = np.linspace(0.0, 0.5, bands + 1)
    overlap = np.minimum(hi, edges[None, 1:]) - np.maximum(lo, edges[None, :-1])
    return np.asarray(np.clip(overlap, 0.0, None), dtype=np.float64)


def band_log_psd(windows: Any, *, bands: int = 8, fraction: float = 0.5) -> Array:
    """log10 of the Welch power in ``bands`` equal bands of 0..Nyquist → (W, C, bands).

    Band b spans ``[b, b + 1]·Nyquist / bands``; its power (units² of the channel) is the
    PSD integrated over it, plus :data:`LOG_FLOOR`.
    """
    freqs, psd = welch_psd(windows, fraction=fraction)
    power = psd @ band_matrix(freqs, bands)
    return np.log10(power + LOG_FLOOR)


def spectral_shape(windows: Any, *, rate_hz: Any, fraction: float = 0.5) -> Array:
    """Spectral centroid (Hz), normalised entropy, 85 % roll-off (Hz) → (W, C, 3).

    Over the Welch bins above DC: centroid ``Σ f·P / Σ P``; entropy ``−Σ p log p / log F``
    with ``p = P / Σ P``; roll-off the lowest bin frequency with 85 % of the power at or
    below it. All three are 0 on a channel without power.
    """
    freqs, psd = welch_psd(windows, fraction=fraction)
    freqs, psd = freqs[1:], psd[..., 1:]
    rate = np.broadcast_to(np.asarray(rate_hz, dtype=np.float64), (psd.shape[0],))
    total = psd.sum(axis=2)
    none = total <= 0
    p = psd / np.where(none, 1.0, total)[..., None]
    centroid = (p * freqs).sum(axis=2) * rate[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        plogp = np.where(p > 0, p * np.log(p), 0.0)
    entropy = -plogp.sum(axis=2) / np.log(max(len(freqs), 2))
    reach = np.argmax(np.cumsum(p, axis=2) >= ROLLOFF - 1e-12, axis=2)
    rolloff = freqs[reach] * rate[:, None]
    out = np.stack([centroid, entropy, rolloff], axis=2)
    out[none] = 0.0
    return out


def channel_correlation(windows: Any) -> Array:
    """Pearson correlation of every channel pair (i < j) → (W, C·(C−1)/2); 0 with a flat one."""
    x = _check(windows)
    d = x - x.mean(axis=2, keepdims=True)
    std = np.sqrt((d * d).mean(axis=2))
    flat = _flat(x, std)
    z = np.where(flat[..., None], 0.0, d / np.where(flat, 1.0, std)[..., None])
    corr = np.einsum("wcn,wdn->wcd", z, z) / x.shape[2]
    i, j = np.triu_indices(x.shape[1], k=1)
    return np.asarray(np.clip(corr[:, i, j], -1.0, 1.0), dtype=np.float64)


def _pair(names: list[str]) -> tuple[str, str] | None:
    """(left, right) joint names: the ones naming left/right, else the first two."""
    left = [n for n in names if "left" in n.lower()]
    right = [n for n in names if "right" in n.lower()]
    if len(left) == 1 and len(right) == 1:
        return left[0], right[0]
    return (names[0], names[1]) if len(names) == 2 else None


def joint_names(channels: list[str], field: str) -> list[str]:
    """Joint names with a ``<name>_<field>`` channel, in channel order."""
    suffix = f"_{field}"
    return [c[: -len(suffix)] for c in channels if c.endswith(suffix)]


def derived_channels(values: Array, channels: list[str], modality: str) -> tuple[Array, list[str]]:
    """Per-sample derived channels (N, D) and their names.

    imu: ``acc_norm`` = |(ax, ay, az)|, ``gyro_norm`` = |(gx, gy, gz)|. joints with two
    wheels/legs (named left/right, or exactly two): ``velocity_lr_diff`` and
    ``effort_lr_diff`` = left − right, when those fields exist.
    """
    v = np.asarray(values, dtype=np.float64)
    cols: list[Array] = []
    names: list[str] = []
    if modality == "imu":
        for name, axes in (("acc_norm", ("ax", "ay", "az")), ("gyro_norm", ("gx", "gy", "gz"))):
            if all(a in channels for a in axes):
                idx = [channels.index(a) for a in axes]
                cols.append(np.sqrt((v[:, idx] ** 2).sum(axis=1)))
                names.append(name)
    elif modality == "joints":
        for field in ("velocity", "effort"):
            pair = _pair(joint_names(channels, field))
            if pair is not None:
                left, right = (channels.index(f"{p}_{field}") for p in pair)
                cols.append(v[:, left] - v[:, right])
                names.append(f"{field}_lr_diff")
    if not cols:
        return np.zeros((len(v), 0)), []
    return np.column_stack(cols), names


def effort_per_speed(
    windows: Any, channels: list[str], *, speed_floor: float
) -> tuple[Array, list[str]]:
    """Per joint with velocity and effort: mean |effort| / max(mean |velocity|, floor).

    Returns (W, J) and names ``<joint>_effort_per_speed`` (current per unit speed for a
    wheel whose effort is its motor current).
    """
    x = np.asarray(windows, dtype=np.float64)
    joints = [j for j in joint_names(channels, "velocity") if f"{j}_effort" in channels]
    if not joints:
        return np.zeros((len(x), 0)), []
    vel = np.abs(x[:, [channels.index(f"{j}_velocity") for j in joints]]).mean(axis=2)
    eff = np.abs(x[:, [channels.index(f"{j}_effort") for j in joints]]).mean(axis=2)
    return eff / np.maximum(vel, speed_floor), [f"{j}_effort_per_speed" for j in joints]


def names(channels: list[str], *, bands: int) -> list[str]:
    """Column names per channel: STATS, ``psdBB`` bands, SPECTRAL (channel by channel)."""
    per = [*STATS, *(f"psd{b:02d}" for b in range(1, bands + 1)), *SPECTRAL]
    return [f"{c}_{s}" for c in channels for s in per]


def correlation_names(channels: list[str]) -> list[str]:
    """``corr_<a>_<b>`` for every channel pair (i < j), as :func:`channel_correlation`."""
    i, j = np.triu_indices(len(channels), k=1)
    pairs = zip(i.tolist(), j.tolist(), strict=True)
    return [f"corr_{channels[a]}_{channels[b]}" for a, b in pairs]


def signal_features(
    windows: Any,
    *,
    rate_hz: Any,
    bands: int = 8,
    fraction: float = 0.5,
    correlate: int | None = None,
) -> Array:
    """Every per-channel feature, then the correlations of the first ``correlate`` channels
    (all by default) → (W, C·(15 + bands) + K·(K−1)/2).

    Order matches :func:`names` followed by :func:`correlation_names`.
    """
    x = _check(windows, 8)
    spectrum = band_log_psd(x, bands=bands, fraction=fraction)
    shape = spectral_shape(x, rate_hz=rate_hz, fraction=fraction)
    per = np.concatenate([level_spread_shape(x), spectrum, shape], axis=2)
    corr = channel_correlation(x[:, : x.shape[1] if correlate is None else correlate])
    return np.concatenate([per.reshape(len(x), -1), corr], axis=1)
