"""MiniRocket features (Dempster et al., KDD 2021) from sktime, over multichannel windows.

Windows come as ``(W, C, N)`` arrays, all of one length N (>= 9). The transform is fitted
once (its dilations and bias quantiles) on the windows of ``fit_windows`` and applied to
every window; ``seed`` fixes its random choices, so the same inputs and seed give the same
values. sktime's ``MiniRocketMultivariate`` is used as a library (imported lazily: numba
compiles it on first use, then caches it on disk).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

MIN_LENGTH = 9  # MiniRocket's shortest series
KERNELS = 84  # num_kernels is rounded down to a multiple of the 84 base kernels


def n_features(num_kernels: int) -> int:
    """Columns MiniRocket outputs for ``num_kernels`` (a multiple of 84, at least 84)."""
    return max(KERNELS, num_kernels // KERNELS * KERNELS)


def names(num_kernels: int, prefix: str) -> list[str]:
    """``<prefix>_mr0000 ...``, one per MiniRocket feature (proportion of positive values)."""
    return [f"{prefix}_mr{k:04d}" for k in range(n_features(num_kernels))]


def minirocket(
    fit_windows: Any, windows: Any, *, num_kernels: int = 10_000, seed: int = 0
) -> NDArray[np.float64]:
    """MiniRocket fitted on ``fit_windows`` (F, C, N), applied to ``windows`` (W, C, N).

    Returns (W, :func:`n_features`) float64: per kernel and dilation, the proportion of
    positive values (PPV) of the convolution output.
    """
    fit_x = np.ascontiguousarray(fit_windows, dtype=np.float64)
    x = np.ascontiguousarray(windows, dtype=np.float64)
    if fit_x.ndim != 3 or x.ndim != 3 or fit_x.shape[1:] != x.shape[1:]:
        msg = f"windows must be (W, C, N) of one shape, got {fit_x.shape} and {x.shape}"
        raise ValueError(msg)
    if x.shape[2] < MIN_LENGTH:
        msg = f"MiniRocket needs windows of >= {MIN_LENGTH} samples, got {x.shape[2]}"
        raise ValueError(msg)
    from sktime.transformations.panel.rocket import MiniRocketMultivariate

    transform = MiniRocketMultivariate(num_kernels=max(KERNELS, num_kernels), random_state=seed)
    transform.fit(fit_x)
    out = np.asarray(transform.transform(x), dtype=np.float64)
    return out[:, : n_features(num_kernels)]
