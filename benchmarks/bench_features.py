#!/usr/bin/env python3
"""Feature extractor speed, side by side with baselines in one run (medians, ratios).

- depth-quadtree on 320x240 frames, Eq. 4 filter included, levels 3 and 5: terrainctl
  against a straightforward per-region numpy loop (the same filter, then one slice per
  region), and the paper's published 2.0 / 8.3 ms per frame.
- tactile-stats+fft on 6x400 windows: terrainctl against tsfresh (MinimalFCParameters plus
  fft_coefficient abs for 24 coefficients) on the same windows, when tsfresh is installed
  (`pip install tsfresh`; it is not a dependency of terrainctl).
- signal-window on 6x170 windows (1.7 s at 100 Hz): vectorised over windows against the
  same functions called once per window.
- cloud-patch (patches/s) and bounce (frames/s) when those extractors are present.

Usage: python benchmarks/bench_features.py [--repeat 5] [--quick]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrainctl.features.depth import (
    confidence_filter,
    confidence_filter_frames,
    filtered_quadtree,
)
from terrainctl.features.signal import signal_features

PAPER_MS = {3: 2.0, 5: 8.3}


def frames(n: int, seed: int = 0) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """``n`` depth frames (m) with a stair-like profile and noise, plus confidence maps."""
    rng = np.random.default_rng(seed)
    rows = np.linspace(0.3, 1.2, 240, dtype=np.float32)[:, None]
    depth = np.repeat((rows + np.zeros((1, 320), np.float32))[None], n, axis=0)
    depth += rng.normal(scale=0.005, size=depth.shape).astype(np.float32)
    conf = rng.uniform(50, 1000, size=depth.shape).astype(np.float32)
    return depth, conf


def quadtree_terrainctl(depth: NDArray[np.float32], conf: NDArray[np.float32], level: int) -> Any:
    """As the depth-quadtree extractor runs: stacks of 32 frames, filter then quadtree."""
    parts = []
    for k in range(0, len(depth), 32):
        parts.append(filtered_quadtree(depth[k : k + 32], conf[k : k + 32], level=level)[0])
    return np.concatenate(parts)


def quadtree_loop(depth: NDArray[np.float32], conf: NDArray[np.float32], level: int) -> Any:
    """The straightforward way: the same filter, then min/max/mean/std of every region slice."""
    out = []
    for d, c in zip(depth, conf, strict=True):
        f = confidence_filter(d, c)[0]
        h, w = f.shape
        row = []
        for lv in range(1, level + 1):
            g = 2 ** (lv - 1)
            for r in range(g):
                for k in range(g):
                    reg = f[r * h // g : (r + 1) * h // g, k * w // g : (k + 1) * w // g]
                    row += [reg.min(), reg.max(), reg.mean(), reg.std()]
        out.append(row)
    return np.asarray(out)


def windows(n: int, seed: int = 1) -> NDArray[np.float64]:
    """``n`` F/T-like windows (n, 6, 400)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, 400)
    base = np.sin(t)[None, None] * rng.uniform(1, 20, size=(n, 6, 1))
    return base + rng.normal(size=(n, 6, 400))


def tactile_terrainctl(x: NDArray[np.float64]) -> Any:
    from terrainctl.features.tactile import tactile_stats_fft

    return np.concatenate(tactile_stats_fft(x), axis=1)


def tactile_tsfresh(x: NDArray[np.float64]) -> Any:
    import pandas as pd
    from tsfresh import extract_features
    from tsfresh.feature_extraction import MinimalFCParameters

    settings = MinimalFCParameters()
    settings["fft_coefficient"] = [{"coeff": k, "attr": "abs"} for k in range(1, 25)]
    n, c, m = x.shape
    frame = pd.DataFrame({"id": np.repeat(np.arange(n), m), "time": np.tile(np.arange(m), n)})
    for k in range(c):
        frame[f"ch{k}"] = x[:, k, :].ravel()
    return extract_features(frame, column_id="id", column_sort="time",
                            default_fc_parameters=settings, disable_progressbar=True,
                            n_jobs=0)  # fmt: skip


def median_time(func: Callable[[], Any], repeat: int) -> tuple[float, list[float]]:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return statistics.median(times), times


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    repeat = 2 if args.quick else args.repeat
    print(f"python {platform.python_version()} on {platform.machine()}, {platform.platform()}")
    n_frames = 50 if args.quick else 300
    depth, conf = frames(n_frames)
    print(f"\ndepth-quadtree, {n_frames} frames 320x240, Eq. 4 filter included (ms/frame, medians)")
    for level in (3, 5):
        same = np.allclose(
            quadtree_terrainctl(depth[:3], conf[:3], level),
            quadtree_loop(depth[:3], conf[:3], level),
            rtol=1e-5,
            atol=1e-6,
        )
        assert same, "terrainctl and the per-region loop disagree"
        ours: list[float] = []
        loop: list[float] = []
        for _ in range(repeat):  # alternate the contenders
            ours.append(median_time(partial(quadtree_terrainctl, depth, conf, level), 1)[0])
            loop.append(median_time(partial(quadtree_loop, depth[:50], conf[:50], level), 1)[0])
        ms = statistics.median(ours) / n_frames * 1e3
        ms_loop = statistics.median(loop) / 50 * 1e3
        target = {3: 0.1, 5: 0.3}[level]
        print(f"  level {level}: terrainctl {ms:.3f} ms, per-region loop {ms_loop:.3f} ms "
              f"({ms_loop / ms:.1f}x), paper {PAPER_MS[level]} ms; target <= {target} ms: "
              f"{'met' if ms <= target else 'NOT met'}")  # fmt: skip
        filt = median_time(
            lambda: [confidence_filter_frames(depth[k : k + 32], conf[k : k + 32])
                     for k in range(0, len(depth), 32)], repeat)[0]  # fmt: skip
        filt = filt / n_frames * 1e3
        print(f"           of which the Eq. 4 filter alone: {filt:.3f} ms")
    n_win = 2000 if args.quick else 20000
    x = windows(n_win)
    print(f"\ntactile-stats+fft, {n_win} windows 6x400 (windows/s, medians)")
    t_ours = median_time(lambda: tactile_terrainctl(x), repeat)[0]
    print(f"  terrainctl: {n_win / t_ours:,.0f} windows/s (target >= 20,000)")
    try:
        import tsfresh  # noqa: F401
    except ImportError:
        print("  tsfresh: not installed (pip install tsfresh), no ratio")
    else:
        small = x[: min(n_win, 500)]
        t_ts = median_time(lambda: tactile_tsfresh(small), max(1, repeat // 2))[0]
        rate_ts = len(small) / t_ts
        print(f"  tsfresh (Minimal + 24 |FFT| coefficients, n_jobs=0): {rate_ts:,.0f} windows/s; "
              f"ratio {n_win / t_ours / rate_ts:,.0f}x (target >= 25x)")  # fmt: skip
    n_sig = 500 if args.quick else 5000
    imu = windows(n_sig)[:, :, :170]  # 1.7 s of 100 Hz IMU
    print(f"\nsignal-window, {n_sig} windows 6x170 at 100 Hz (windows/s, medians)")
    t_sig = median_time(lambda: signal_features(imu, rate_hz=100.0, bands=12), repeat)[0]
    t_loop = median_time(lambda: signal_loop(imu[:500], 100.0, 12), max(1, repeat // 2))[0]
    rate_loop = 500 / t_loop
    print(f"  terrainctl (vectorised): {n_sig / t_sig:,.0f} windows/s; one window at a time "
          f"(same functions in a loop): {rate_loop:,.0f} windows/s; "
          f"ratio {n_sig / t_sig / rate_loop:,.1f}x")  # fmt: skip
    return 0


def signal_loop(x: NDArray[np.float64], rate: float, bands: int) -> Any:
    """The per-window loop a user would write: the same features, one window per call."""
    return [signal_features(w[None], rate_hz=rate, bands=bands) for w in x]


if __name__ == "__main__":
    raise SystemExit(main())
