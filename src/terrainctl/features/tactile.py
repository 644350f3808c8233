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


BLOCK_BYTES = 1 << 18  # float64 bytes of windows processed at once: block + scratch stay in cache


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
    step = _step(x)
    for k in range(0, len(x), step):
        rows = slice(k, k + step)
        yield rows, np.asarray(x[rows], dtype=np.float64)


def _step(x: NDArray[np.floating]) -> int:
    """Windows per block."""
    return max(1, BLOCK_BYTES // (8 * int(x.shape[1]) * int(x.shape[2])))


def tactile_stats(windows: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Per channel variance, skewness, kurtosis, 5th central moment.

    Returns (features (W, 4·C) ordered channel by channel as :data:`STATS`, valid (W,));
    ``valid`` is all True (a constant channel has skewness and kurtosis 0), kept for callers.
    """
    x = check_windows(windows, 2)
    out = _features(x, stats=True, bins=0)[0]
    return out, np.ones(len(x), dtype=bool)


def tactile_stats_fft(
    windows: NDArray[np.float64], *, bins: int = 24
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(:func:`tactile_stats` features, :func:`tactile_fft`) in one pass over the windows:
    each block is read from memory once, for the same values as the two calls."""
    x = check_windows(windows, 2 * bins + 1)
    return _features(x, stats=True, bins=bins)


def _features(
    x: NDArray[np.floating], *, stats: bool, bins: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Stats (W, 4·C) if ``stats`` (else (W, 0)) and FFT bins 1..``bins`` (W, bins·C) of
    checked windows (W, C, N), block by block."""
    w, c, n = x.shape
    rows_per_block = min(_step(x), w)
    moments = np.empty((4, w, c) if stats else (4, 0, c))  # m2, m3, m4, m5
    mean = np.empty((w if stats else 0, c))
    fft = np.empty((w, c, bins))
    # scratch for all blocks of the call: fresh arrays per block cost page faults each time
    d, t, u = (np.empty((rows_per_block if stats else 0, c, n)) for _ in range(3))
    spectrum = np.empty((rows_per_block if bins else 0, c, n // 2 + 1), dtype=np.complex128)
    for rows, block in _blocks(x):
        b = len(block)
        if stats:
            _central_moments(block, mean[rows], moments[:, rows], d[:b], t[:b], u[:b])
        if bins:
            np.fft.rfft(block, axis=2, out=spectrum[:b])
            np.abs(spectrum[:b, :, 1 : bins + 1], out=fft[rows])
    fft_out = fft.reshape(w, bins * c)
    if not stats:
        return np.empty((w, 0)), fft_out
    m2, m3, m4, m5 = moments
    flat = _flat(x, mean, m2)
    safe = np.where(flat, 1.0, m2)
    skew = np.where(flat, 0.0, m3 / safe**1.5)
    kurt = np.where(flat, 0.0, m4 / (safe * safe) - 3.0)
    m2, m5 = np.where(flat, 0.0, m2), np.where(flat, 0.0, m5)
    return np.stack([m2, skew, kurt, m5], axis=2).reshape(w, 4 * c), fft_out


def _central_moments(
    x: NDArray[np.float64], mean: NDArray[np.float64], moments: NDArray[np.float64],
    d: NDArray[np.float64], t: NDArray[np.float64], u: NDArray[np.float64],
) -> None:  # fmt: skip
    """Mean (B, C) and central moments 2..5 (4, B, C) of one block (B, C, N), into the
    given arrays, with ``d``, ``t``, ``u`` (B, C, N) as scratch."""
    np.mean(x, axis=2, out=mean)
    np.subtract(x, mean[:, :, None], out=d)
    np.multiply(d, d, out=t)  # d²
    np.mean(t, axis=2, out=moments[0])
    np.multiply(t, d, out=u)  # d³
    np.mean(u, axis=2, out=moments[1])
    np.multiply(t, t, out=t)  # d⁴
    np.mean(t, axis=2, out=moments[2])
    np.multiply(t, d, out=t)  # d⁵
    np.mean(t, axis=2, out=moments[3])


def _flat(
    x: NDArray[np.floating], mean: NDArray[np.float64], m2: NDArray[np.float64]
) -> NDArray[np.bool_]:
    """Channels (W, C) constant up to rounding: ``sqrt(m2) <= 1e-12 · max|x|``.

    ``max|x| <= |mean| + sqrt(N · m2)``, so only channels failing ``sqrt(m2) > 2e-12 ·
    (|mean| + sqrt(N · m2))`` (near-constant or non-finite ones) need ``max|x|`` itself.
    """
    sd = np.sqrt(m2)
    maybe = ~(sd > 2e-12 * (np.abs(mean) + np.sqrt(x.shape[2]) * sd))
    flat = np.zeros(m2.shape, dtype=np.bool_)
    if maybe.any():
        rows, chans = np.nonzero(maybe)
        peak = np.abs(np.asarray(x[rows, chans], dtype=np.float64)).max(axis=1)
        flat[rows, chans] = sd[rows, chans] <= 1e-12 * peak
    return flat


def tactile_fft(windows: NDArray[np.float64], *, bins: int = 24) -> NDArray[np.float64]:
    """Per channel ``|FFT|`` bins 1..``bins`` → (W, bins·C), channel by channel."""
    x = check_windows(windows, 2 * bins + 1)
    return _features(x, stats=False, bins=bins)[1]


def stats_names(channels: list[str]) -> list[str]:
    """Column names of :func:`tactile_stats`: ``fx_var, fx_skew, ...``."""
    return [f"{c}_{s}" for c in channels for s in STATS]


def fft_names(channels: list[str], bins: int = 24) -> list[str]:
    """Column names of :func:`tactile_fft`: ``fx_fft01 ... tz_fft24``."""
    return [f"{c}_fft{k:02d}" for c in channels for k in range(1, bins + 1)]
