"""The explicit registry of extractors: name → version, inputs, default parameters, runner."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

from terrainctl.features import extractors as ex
from terrainctl.features.blocks import FeatureBlock
from terrainctl.features.inputs import RecordingData

Runner = Callable[[RecordingData, dict[str, Any]], FeatureBlock]
# after every recording ran: (blocks, fit on this recording?, params) → blocks
Finisher = Callable[[list[FeatureBlock], list[bool], dict[str, Any]], list[FeatureBlock]]

_MULTICHANNEL = {
    "modality": "ft",  # ft, imu or joints
    "segmentation": "auto",  # auto, step, contact, fixed, window
    "samples": 0,  # samples per window after resampling (0 = native: the median count)
    "min_fraction": 0.8,  # windows with fewer than this × samples are dropped
    "window_s": 1.7,
    "hop_s": 0.5,
    "contact_on_n": 5.0,
    "contact_off_n": 2.0,
    "fft_bins": 24,
}


_SIGNAL = {
    **_MULTICHANNEL,
    "modality": "imu",  # ft, imu or joints
    "segmentation": "window",
    "hop_s": 1.7,  # non-overlapping windows
    "bands": 12,  # equal Welch bands over 0..Nyquist
    "welch_fraction": 0.5,  # Welch segment length as a fraction of the window
    "speed_floor": 1e-3,  # |velocity| below which effort per speed divides by this
}
del _SIGNAL["fft_bins"]
_ROCKET = {
    key: _SIGNAL[key]
    for key in (
        "modality",
        "segmentation",
        "samples",
        "min_fraction",
        "window_s",
        "hop_s",
        "contact_on_n",
        "contact_off_n",
    )
}
_ROCKET.update({"num_kernels": 10_000, "seed": 0})  # fmt: skip

# extractors whose `modality` parameter picks one continuous signal
MULTICHANNEL = ("tactile-stats", "tactile-fft", "tactile-stats+fft", "signal-window", "minirocket")


@dataclass(frozen=True)
class Extractor:
    """One extractor: what it reads, its parameters and the function that runs it."""

    name: str
    version: str
    reads: tuple[str, ...]
    defaults: dict[str, Any]
    run: Runner
    summary: str
    finish: Finisher | None = None  # a dataset-level step over every recording's block


# tactile-* version 2: a constant channel is kept (skewness, kurtosis 0), samples = 0 native
EXTRACTORS: dict[str, Extractor] = {
    e.name: e
    for e in (
        Extractor("tactile-stats", "2", ("ft", "imu", "joints", "gait"), _MULTICHANNEL,
                  partial(ex.run_tactile, which="stats"),
                  "seed 000 Eq. 2: variance, skewness, kurtosis, 5th moment per channel"),
        Extractor("tactile-fft", "2", ("ft", "imu", "joints", "gait"), _MULTICHANNEL,
                  partial(ex.run_tactile, which="fft"),
                  "|FFT| bins 1..24 per channel (DC dropped)"),
        Extractor("tactile-stats+fft", "2", ("ft", "imu", "joints", "gait"), _MULTICHANNEL,
                  partial(ex.run_tactile, which="stats+fft"), "tactile-stats and tactile-fft"),
        Extractor("signal-window", "1", ("ft", "imu", "joints", "gait"), _SIGNAL,
                  ex.run_signal_window,
                  "any signal: level, spread, shape, Welch band log-PSD, spectral shape, "
                  "correlations, derived channels"),
        Extractor("minirocket", "1", ("ft", "imu", "joints", "gait"), _ROCKET,
                  ex.run_rocket_windows,
                  "MiniRocket (sktime) over native-rate windows, fitted on the train split",
                  finish=ex.finish_minirocket),
        Extractor("depth-quadtree", "1", ("depth",), {"level": 3, "filter": True},
                  ex.run_depth_quadtree,
                  "seed 002: Eq. 4 confidence filter, quadtree min/max/mean/std"),
        Extractor("cloud-patch", "1", ("cloud",),
                  {"patch_size": 0.10, "normal_radius": 0.05, "fine_radius": 0.01, "icp": True,
                   "min_points": 50},
                  ex.run_cloud_patch,
                  "seed 000 Eq. 1: std of the levelled 10x10 cm patch and of its normals"),
        Extractor("vision-hsv", "1", ("rgb",), {"crop": 1.0, "bins": 10}, ex.run_vision_hsv,
                  "seed 000 Eq. 3: HSV means, variances and histograms (circular hue)"),
        Extractor("bounce", "1", ("rgb", "gait"),
                  {"space": "fft_all", "roll": False, "search_px": 20, "raw_points": 20,
                   "fft_bins": 15, "segments": 8, "seg_bins": 5, "lowpass_hz": 5.0},
                  ex.run_bounce,
                  "seed 001: gait bounce per cycle from two tracked features"),
        Extractor("accel-trial", "1", ("imu", "gait"),
                  {"bias": list(ex.AB_PAPER), "static_s": 0.5, "part": "walking"},
                  ex.run_accel_trial,
                  "seed 000 §5: bias-compensated acceleration mean and std per trial"),
    )
}  # fmt: skip


def resolve(name: str, params: dict[str, Any] | None = None) -> tuple[Extractor, dict[str, Any]]:
    """The extractor ``name`` and its parameters (defaults updated by ``params``)."""
    if name not in EXTRACTORS:
        msg = f"unknown extractor {name!r} (available: {', '.join(EXTRACTORS)})"
        raise KeyError(msg)
    extractor = EXTRACTORS[name]
    merged = dict(extractor.defaults)
    unknown = set(params or {}) - set(merged)
    if unknown:
        msg = f"extractor {name}: unknown parameter(s) {', '.join(sorted(unknown))}"
        raise KeyError(msg)
    merged.update(params or {})
    return extractor, merged
