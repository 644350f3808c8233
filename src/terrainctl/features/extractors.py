"""Adapters from a recording's captures to the pure feature functions, one per extractor.

Each ``run_*`` takes a :class:`RecordingData` and the extractor's parameters and returns a
:class:`FeatureBlock`; samples that cannot be computed (too short, NaN, no confidence
map, too sparse) are dropped and counted by reason, never returned as NaN.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrainctl.features import depth as depth_features
from terrainctl.features import segment as seg
from terrainctl.features import tactile
from terrainctl.features.blocks import FeatureBlock, keep
from terrainctl.features.inputs import RecordingData, Signal

# default channels per continuous modality (the capture tables' column names)
CHANNELS = {
    "ft": ["fx", "fy", "fz", "tx", "ty", "tz"],
    "imu": ["ax", "ay", "az", "gx", "gy", "gz"],
}


FIXED_SAMPLES = 400  # samples per window of `segmentation = "fixed"` when `samples` = 0


def _segments(data: RecordingData, sig: Signal, params: dict[str, Any]) -> tuple[str, Any]:
    """(sample kind, segments (S, 2) ns) for a multichannel signal."""
    mode = params["segmentation"]
    if mode == "auto":
        has_steps = data.events is not None and "step_start" in data.events.event
        if params["modality"] != "ft":
            mode = "window"
        elif has_steps:
            mode = "step"
        else:
            mode = "contact" if len(seg.contact_steps(
                sig.t_ns, sig.values[:, 2], on_n=params["contact_on_n"],
                off_n=params["contact_off_n"])) else "fixed"  # fmt: skip
    if mode == "step":
        if data.events is None:
            return "step", np.zeros((0, 2), np.int64)
        return "step", seg.steps_from_events(data.events)
    if mode == "contact":
        fz = sig.values[:, sig.channels.index("fz")] if "fz" in sig.channels else sig.values[:, 2]
        return "step", seg.contact_steps(
            sig.t_ns, fz, on_n=params["contact_on_n"], off_n=params["contact_off_n"]
        )
    if mode == "fixed":
        n = params["samples"] or FIXED_SAMPLES
        k = len(sig.t_ns) // n
        if k == 0:
            return "step", np.zeros((0, 2), np.int64)
        starts = sig.t_ns[np.arange(k) * n]
        ends = np.append(sig.t_ns[np.arange(1, k) * n], sig.t_ns[k * n - 1] + 1)
        return "step", np.stack([starts, ends], 1).astype(np.int64)
    # the last sample covers one sample period: 30 s of 100 Hz data hold 15 windows of 2 s
    period = int(np.median(np.diff(sig.t_ns))) if len(sig.t_ns) > 1 else 0
    end = max(data.t_end_ns, int(sig.t_ns[-1]) + period - 1) if len(sig.t_ns) else data.t_end_ns
    return "window", seg.time_windows(
        data.t_start_ns, end, duration_s=params["window_s"], hop_s=params["hop_s"]
    )


def _windows(
    data: RecordingData, params: dict[str, Any], sig: Signal | None = None
) -> tuple[str, NDArray[np.int64], NDArray[np.float64], NDArray[np.bool_], Counter[str], list[str]]:
    """Cut the signal into equal-length windows (S, C, N) with a validity mask.

    ``samples`` = 0 keeps the native rate: every window is resampled to the median sample
    count of the recording's windows (a ±1-sample jitter), never up- or downsampled.
    """
    sig = sig if sig is not None else data.signals[params["modality"]]
    kind, segments = _segments(data, sig, params)
    ranges = seg.slice_signal(sig.t_ns, segments)
    counts = ranges[:, 1] - ranges[:, 0]
    n = params["samples"] or (int(np.median(counts)) if len(counts) else 0)
    n = max(n, 2)  # a window of fewer than 2 samples has no spread: too few, dropped below
    dropped: Counter[str] = Counter()
    out = np.zeros((len(segments), len(sig.channels), max(n, 1)))
    valid = np.zeros(len(segments), dtype=bool)
    for i, (lo, hi) in enumerate(ranges.tolist()):
        chunk = sig.values[lo:hi]
        if hi - lo < max(params["min_fraction"] * n, 2):
            dropped["too_few_samples"] += 1
        elif not np.isfinite(chunk).all():
            dropped["non_finite_samples"] += 1
        else:
            out[i] = seg.resample_window(chunk, n).T
            valid[i] = True
    return kind, segments, out, valid, dropped, sig.channels


def run_tactile(data: RecordingData, params: dict[str, Any], *, which: str) -> FeatureBlock:
    """``tactile-stats`` / ``tactile-fft`` / ``tactile-stats+fft`` on any multichannel signal."""
    sig = data.signals.get(params["modality"])
    channels = sig.channels if sig is not None else CHANNELS.get(params["modality"], [])
    names = (tactile.stats_names(channels) if "stats" in which else []) + (
        tactile.fft_names(channels, params["fft_bins"]) if "fft" in which else []
    )
    if sig is None or not len(sig.t_ns):
        return FeatureBlock.empty("step", names)
    kind, segments, windows, valid, dropped, _ = _windows(data, params)
    parts: list[NDArray[np.float64]] = []
    bins = params["fft_bins"]
    fft_fits = windows.shape[2] >= 2 * bins + 1
    if "stats" in which and "fft" in which and fft_fits:
        parts += tactile.tactile_stats_fft(windows, bins=bins)  # one pass over the windows
    else:
        if "stats" in which:
            parts.append(tactile.tactile_stats(windows)[0])
        if "fft" in which:
            if not fft_fits:
                dropped["window_too_short_for_fft"] += int(valid.sum())
                valid[:] = False
                parts.append(np.zeros((len(windows), len(channels) * bins)))
            else:
                parts.append(tactile.tactile_fft(windows, bins=bins))
    if not len(segments):
        dropped["no_whole_window"] += 1
    return keep(kind, names, segments, np.concatenate(parts, axis=1), valid, dropped)


FRAME_CHUNK = 32


def run_depth_quadtree(data: RecordingData, params: dict[str, Any]) -> FeatureBlock:
    """``depth-quadtree``: Eq. 4 filter (when confidence maps exist) then quadtree stats."""
    level = params["level"]
    names = depth_features.quadtree_names(level)
    frames = data.frames.get("depth")
    if frames is None or not len(frames.t_ns):
        return FeatureBlock.empty("frame", names)
    dropped: Counter[str] = Counter()
    n = len(frames.t_ns)
    valid = np.ones(n, dtype=bool)
    values = np.zeros((n, len(names)))
    confidence = frames.confidence or [None] * n
    if params["filter"]:
        valid = np.array([c is not None for c in confidence])
        if missing := int((~valid).sum()):
            dropped["no_confidence_map"] += missing
    for shape in sorted({f.shape for f in frames.data}):  # topics of other sizes: each alone
        same = [i for i, f in enumerate(frames.data) if f.shape == shape and valid[i]]
        for start in range(0, len(same), FRAME_CHUNK):  # bounded memory, cache-sized stacks
            idx = same[start : start + FRAME_CHUNK]
            stack = np.stack([frames.data[i] for i in idx]).astype(np.float32, copy=False)
            if params["filter"]:
                conf = np.stack([np.asarray(confidence[i]) for i in idx])
                values[idx], empty = depth_features.filtered_quadtree(stack, conf, level=level)
                if total := int(empty.sum()):
                    dropped["pixels_without_confidence"] += total
            else:
                stack = np.nan_to_num(stack, nan=0.0)
                values[idx] = depth_features.quadtree_features(stack, level=level)
    segments = np.stack([frames.t_ns, frames.t_ns + 1], axis=1)
    return keep("frame", names, segments, values, valid, dropped)


def run_vision_hsv(data: RecordingData, params: dict[str, Any]) -> FeatureBlock:
    """``vision-hsv``: seed 000 Eq. 3 on every RGB frame (see :mod:`features.vision`)."""
    from terrainctl.features.vision import hsv_features, hsv_names

    names = list(hsv_names(params["bins"]))
    frames = data.frames.get("rgb")
    if frames is None or not len(frames.t_ns):
        return FeatureBlock.empty("frame", names)
    values = np.zeros((len(frames.t_ns), len(names)))
    for shape in sorted({f.shape for f in frames.data}):
        idx = [i for i, f in enumerate(frames.data) if f.shape == shape]
        stack = np.stack([frames.data[i] for i in idx])
        values[idx] = hsv_features(stack, crop=params["crop"], bins=params["bins"])
    segments = np.stack([frames.t_ns, frames.t_ns + 1], axis=1)
    valid = np.ones(len(values), dtype=bool)
    return keep("frame", names, segments, values, valid, Counter())


def run_cloud_patch(data: RecordingData, params: dict[str, Any]) -> FeatureBlock:
    """``cloud-patch``: seed 000 Eq. 1 on the central 10×10 cm patch of every cloud."""
    from terrainctl.features.cloud import CLOUD_NAMES, cloud_patches

    names = list(CLOUD_NAMES)
    clouds = data.clouds
    if clouds is None or not len(clouds.t_ns):
        return FeatureBlock.empty("patch", names)
    values, valid = cloud_patches(clouds.points, **params)
    dropped: Counter[str] = Counter()
    if sparse := int((~valid).sum()):
        dropped["patch_too_sparse"] += sparse
    segments = np.stack([clouds.t_ns, clouds.t_ns + 1], axis=1)
    return keep("patch", names, segments, values, valid, dropped)


BOUNCE_SPACES = ("fft_all", "fft_seg", "raw")


def run_bounce(data: RecordingData, params: dict[str, Any]) -> FeatureBlock:
    """``bounce`` (seed 001): track two features, roll and bounce (Eqs. 1-6), per gait cycle.

    ``params["space"]`` picks the feature space (fft_all, fft_seg or raw); the gait-roll
    columns are appended when ``params["roll"]``.
    """
    from terrainctl.features import bounce as bnc
    from terrainctl.features.bounce_track import track_markers

    sizes = {k: params[k] for k in ("raw_points", "fft_bins", "segments", "seg_bins")}
    spaces = bnc.feature_names(**sizes)
    names = spaces[params["space"]] + (spaces["roll"] if params["roll"] else [])
    frames = data.frames.get("rgb")
    if frames is None or data.events is None or not len(frames.t_ns):
        return FeatureBlock.empty("cycle", names)
    if data.intrinsics is None:
        msg = "bounce needs the camera intrinsics (a CameraInfo topic) to turn pixels into angles"
        raise ValueError(msg)
    cycles = seg.cycles_from_events(data.events, span_end_ns=int(frames.t_ns[-1]))
    if not len(cycles):
        return FeatureBlock.empty("cycle", names)
    video = np.stack([f[..., 0] if f.ndim == 3 else f for f in frames.data])
    tracks = track_markers(video, search_px=params["search_px"])
    k = data.intrinsics
    roll, bounce = bnc.roll_bounce(tracks, fx=k.fx, fy=k.fy, cx=k.cx, cy=k.cy)
    steps = np.diff(frames.t_ns)
    rate = 1e9 / float(np.median(steps)) if len(steps) else 30.0
    out = bnc.cycle_features(bounce, roll, frames.t_ns, cycles, rate_hz=rate,
                             lowpass_hz=params["lowpass_hz"], **sizes)  # fmt: skip
    values = out[params["space"]]
    if params["roll"]:
        values = np.concatenate([values, out["roll"]], axis=1)
    valid = np.asarray(out["valid"], dtype=bool)
    dropped: Counter[str] = Counter()
    if bad := int((~valid).sum()):
        dropped["cycle_too_short_or_not_finite"] += bad
    return keep("cycle", names, cycles, values, valid, dropped)


AB_PAPER = (0.0616, 0.0303, 9.8217)  # seed 000: the AHRS bias a_b, m/s²
ACCEL_NAMES = ["ax_mean", "ax_std", "ay_mean", "ay_std", "az_mean", "az_std"]


def run_accel_trial(data: RecordingData, params: dict[str, Any]) -> FeatureBlock:
    """``accel-trial``: mean and std of the bias-compensated a_x, a_y, a_z of one trial.

    The bias is ``params["bias"]`` (the paper's a_b by default) or, with ``bias = "static"``,
    the mean of the first ``static_s`` seconds (the robot standing). With ``part =
    "walking"`` only samples between the first ``step_start`` and the last ``step_end``
    count.
    """
    imu = data.signals.get("imu")
    if imu is None or not len(imu.t_ns):
        return FeatureBlock.empty("trial", ACCEL_NAMES)
    acc = imu.values[:, [imu.channels.index(c) for c in ("ax", "ay", "az")]]
    t = imu.t_ns
    if params["bias"] == "static":
        still = t < t[0] + round(params["static_s"] * 1e9)
        bias = acc[still].mean(axis=0)
    else:
        bias = np.asarray(params["bias"], dtype=np.float64)
    lo, hi = int(t[0]), int(t[-1]) + 1
    if params["part"] == "walking" and data.events is not None:
        steps = seg.steps_from_events(data.events)
        if len(steps):
            lo, hi = int(steps[:, 0].min()), int(steps[:, 1].max())
    inside = (t >= lo) & (t < hi)
    part = acc[inside] - bias
    dropped: Counter[str] = Counter()
    valid = np.array([len(part) >= 2 and bool(np.isfinite(part).all())])
    values = np.zeros((1, 6))
    if valid[0]:
        values[0] = np.column_stack([part.mean(axis=0), part.std(axis=0)]).ravel()
    else:
        dropped["trial_without_finite_samples"] += 1
    return keep("trial", ACCEL_NAMES, np.array([[lo, hi]], np.int64), values, valid, dropped)


def _with_derived(sig: Signal, modality: str) -> tuple[Signal, list[str]]:
    """``sig`` with the derived channels of :func:`signal.derived_channels` appended, and
    their names."""
    from terrainctl.features import signal

    extra, names = signal.derived_channels(sig.values, sig.channels, modality)
    if not names:
        return sig, []
    values = np.concatenate([sig.values, extra], axis=1)
    return Signal(sig.t_ns, values, sig.channels + names), names


def _signal_names(raw: list[str], derived: list[str], params: dict[str, Any]) -> list[str]:
    """Columns of ``signal-window``: per channel (raw + derived), correlations, ratios."""
    from terrainctl.features import signal

    ratios = [f"{j}_effort_per_speed" for j in signal.joint_names(raw, "velocity")
              if f"{j}_effort" in raw]  # fmt: skip
    return (signal.names(raw + derived, bands=params["bands"])
            + signal.correlation_names(raw) + ratios)  # fmt: skip


def run_signal_window(data: RecordingData, params: dict[str, Any]) -> FeatureBlock:
    """``signal-window``: :func:`signal.signal_features` on native-rate windows of one modality.

    The modality's channels plus its derived channels each get level, spread, shape, band
    log-PSD and spectral shape; the correlations are over the recorded channels only; joints
    with velocity and effort add effort per unit speed.
    """
    from terrainctl.features import signal

    modality = params["modality"]
    raw = data.signals.get(modality)
    if raw is None or not len(raw.t_ns):
        channels = CHANNELS.get(modality, [])
        derived = signal.derived_channels(np.zeros((0, len(channels))), channels, modality)[1]
        return FeatureBlock.empty("window", _signal_names(channels, derived, params))
    sig, derived = _with_derived(raw, modality)
    names = _signal_names(raw.channels, derived, params)
    kind, segments, windows, valid, dropped, _ = _windows(data, params, sig)
    if not len(segments):
        dropped["no_whole_window"] += 1
        return keep(kind, names, segments, np.zeros((0, len(names))), valid, dropped)
    if windows.shape[2] < MIN_SIGNAL_SAMPLES:
        dropped["too_few_samples"] += int(valid.sum())
        return keep(kind, names, segments, np.zeros((len(segments), len(names))),
                    np.zeros(len(segments), bool), dropped)  # fmt: skip
    rate = windows.shape[2] / ((segments[:, 1] - segments[:, 0]) / 1e9)
    n_raw = len(raw.channels)
    feats = signal.signal_features(windows, rate_hz=rate, bands=params["bands"],
                                   fraction=params["welch_fraction"], correlate=n_raw)  # fmt: skip
    ratios, _ = signal.effort_per_speed(windows[:, :n_raw], raw.channels,
                                        speed_floor=params["speed_floor"])  # fmt: skip
    values = np.concatenate([feats, ratios], axis=1)
    return keep(kind, names, segments, values, valid, dropped)


MIN_SIGNAL_SAMPLES = 8  # the shortest window the Welch spectrum accepts


def run_rocket_windows(data: RecordingData, params: dict[str, Any]) -> FeatureBlock:
    """``minirocket``, per recording: the native-rate windows of one modality, raw.

    Values are the windows flattened (S, C·N) with ``window_shape`` (C, N);
    :func:`finish_minirocket` turns the windows of every recording into features.
    """
    from terrainctl.features import rocket

    names = rocket.names(params["num_kernels"], params["modality"])
    sig = data.signals.get(params["modality"])
    if sig is None or not len(sig.t_ns):
        return FeatureBlock.empty("window", names)
    kind, segments, windows, valid, dropped, channels = _windows(data, params)
    if not len(segments):
        dropped["no_whole_window"] += 1
    elif windows.shape[2] < rocket.MIN_LENGTH:
        dropped["too_few_samples"] += int(valid.sum())
        valid[:] = False
    block = keep(kind, names, segments, windows.reshape(len(windows), -1), valid, dropped)
    block.window_shape = (len(channels), windows.shape[2])
    return block


def finish_minirocket(
    blocks: list[FeatureBlock], fit: list[bool], params: dict[str, Any]
) -> list[FeatureBlock]:
    """MiniRocket over the raw windows of every recording's block (see :mod:`rocket`).

    Windows are resampled to the most common length; the transform is fitted on the blocks
    marked in ``fit`` (no labels are used), with ``params["seed"]``.
    """
    from terrainctl.features import rocket

    shapes = [b.window_shape for b in blocks if b.window_shape is not None and len(b.ordinals)]
    if not shapes:
        return blocks
    lengths = [n for _, n in shapes]
    target = max(sorted(set(lengths)), key=lambda n: (lengths.count(n), n))
    cubes = []
    for b in blocks:
        if b.window_shape is None or not len(b.ordinals):
            cubes.append(np.zeros((0, shapes[0][0], target)))
            continue
        c, n = b.window_shape
        cube = b.values.reshape(len(b.values), c, n)
        if n != target:  # one resampling for all windows and channels
            cube = np.stack([seg.resample_window(w.T, target).T for w in cube])
        cubes.append(cube)
    chosen = [cube for cube, f in zip(cubes, fit, strict=True) if f and len(cube)]
    every = np.concatenate(cubes)
    values = rocket.minirocket(np.concatenate(chosen or cubes), every,
                               num_kernels=params["num_kernels"], seed=params["seed"])  # fmt: skip
    bounds = np.cumsum([0, *(len(cube) for cube in cubes)])
    for b, lo, hi in zip(blocks, bounds[:-1], bounds[1:], strict=True):
        b.values = values[lo:hi]
        b.names = rocket.names(params["num_kernels"], params["modality"])
        b.window_shape = None
    return blocks
