"""Tactile (and any multichannel signal) window features of seed 000, Eq. 2.

Windows come as one array ``(W, C, N)``: W windows of C channels and N samples. Moments
are *population* moments (divide by N, like ``scipy.stats.moment`` and ``skew`` /
``kurtosis`` with ``bias=True``); kurtosis is Fisher's (normal → 0); the fifth central
moment is the raw moment, not standardised. FFT features are ``|rfft(x)|`` bins 1..24
(the DC bin dropped) of each channel, unnormalised.

A constant channel (a wheel held at one speed) is a valid window: its variance and 5th
moment are 0 and, where Eq. 2 divides by a zero variance, its skewness and kurtosis are
set to 0 (never NaN). Every other value is Eq. 2 exactly.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from numpy.typing import NDArray

STATS = ("var", "skew", "kurt", "m5")


BLOCK_BYTES = 1 << 20  # float64 bytes of windows processed at once: the block stays in cache


def check_windows(windows: NDArray[np.floating], min_samples: int) -> NDArray[np.floating]:
    """``windows`` as an array of shape (W, C, N) with N >= ``min_samples`` (else ValueError)."""
    x = np.asarray(windows)
    if x.ndim != 3:
        msg = f"windows must have shape (W, C, N), got {x.shape}"
        raise ValueError(msg)
    if x.shape[2] < min_samples:
        msg = f"windows of {x.shape[2]} samples are too short (need >= {min_samples})"
        raise ValueError(msg)
    return x


def _blocks(x: NDArray[np.floating]) -> Iterator[tuple[slice, NDArray[np.float64]]]:
    """(rows, float64 block) of about :data:`BLOCK_BYTES`, whatever the caller's batch size.

    Every feature is computed per window along its own samples, so blocks give the same
    bits as one call over all windows; one block's temporaries stay in cache (one call of
    10k windows otherwise streams ~200 MB through memory per temporary).
    """
    step = max(1, BLOCK_BYTES // (8 * x.shape[1] * x.shape[2]))
    for k in range(0, len(x), step):
        rows = slice(k, k + step)
        yield rows, np.asarray(x[rows], dtype=np.float64)


def tactile_stats(windows: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Per channel variance, skewness, kurtosis, 5th central moment.

    Returns (features (W, 4·C) ordered channel by channel as :data:`STATS`, valid (W,));
    ``valid`` is all True (a constant channel has skewness and kurtosis 0), kept for callers.
    """
    x = check_windows(windows, 2)
    out = np.empty((len(x), 4 * x.shape[1]), dtype=np.float64)
    valid = np.empty(len(x), dtype=np.bool_)
    for rows, block in _blocks(x):
        out[rows], valid[rows] = _stats_block(block)
    return out, valid


def _stats_block(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """:func:`tactile_stats` of one block (B, C, N), reusing two temporaries in place."""
    d = x - x.mean(axis=2, keepdims=True)
    t = d * d
    m2 = t.mean(axis=2)
    m3 = (t * d).mean(axis=2)
    np.multiply(t, t, out=t)  # d⁴
    m4 = t.mean(axis=2)
    np.multiply(t, d, out=t)  # d⁵
    m5 = t.mean(axis=2)
    flat = np.sqrt(m2) <= 1e-12 * np.abs(x).max(axis=2)  # constant up to rounding
    safe = np.where(flat, 1.0, m2)
    skew = np.where(flat, 0.0, m3 / safe**1.5)
    kurt = np.where(flat, 0.0, m4 / (safe * safe) - 3.0)
    m2, m5 = np.where(flat, 0.0, m2), np.where(flat, 0.0, m5)
    out = np.stack([m2, skew, kurt, m5], axis=2).reshape(len(x), 4 * x.shape[1])
    return out, np.ones(len(x), dtype=bool)


def tactile_fft(windows: NDArray[np.float64], *, bins: int = 24) -> NDArray[np.float64]:
    """Per channel ``|FFT|`` bins 1..``bins`` → (W, bins·C), channel by channel."""
    x = check_windows(windows, 2 * bins + 1)
    out = np.empty((len(x), bins * x.shape[1]), dtype=np.float64)
    for rows, block in _blocks(x):
        spectrum = np.fft.rfft(block, axis=2)[:, :, 1 : bins + 1]
        out[rows] = np.abs(spectrum).reshape(len(block), bins * x.shape[1])
    return out


def stats_names(channels: list[str]) -> list[str]:
    """Column names of :func:`tactile_stats`: ``fx_var, fx_skew, ...``."""
    return [f"{c}_{s}" for c in channels for s in STATS]


def fft_names(channels: list[str], bins: int = 24) -> list[str]:
    """Column names of :func:`tactile_fft`: ``fx_fft01 ... tz_fft24``."""
    return [f"{c}_fft{k:02d}" for c in channels for k in range(1, bins + 1)]
