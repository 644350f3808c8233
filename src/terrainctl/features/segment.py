"""Segmentation: which stretch of a recording is one sample.

Every segment is a half-open time interval ``[start_ns, end_ns)``; arrays of segments have
shape (S, 2), int64. Signals are cut by time, not by index, so windows of every continuous
modality of a recording share the same boundaries whatever each modality's rate.

- :func:`steps_from_events`: one segment per recorded step (``step_start`` … ``step_end``).
- :func:`contact_steps`: steps from foot contact detected on Fz with hysteresis.
- :func:`time_windows`: fixed-duration windows with a hop over the recording's span.
- :func:`cycles_from_events`: one segment per gait cycle (``cycle_start`` to the next).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from terrainctl.features.inputs import Events

Segments = NDArray[np.int64]


def _empty() -> Segments:
    return np.zeros((0, 2), dtype=np.int64)


def steps_from_events(events: Events, *, leg: int | None = None) -> Segments:
    """Pair each ``step_start`` with the next ``step_end`` of the same index (and leg).

    The end stamp is the step's last sample, so the interval ends 1 ns after it.
    """
    starts: dict[tuple[int, int], int] = {}
    out = []
    for t, kind, idx, lg in zip(events.t_ns.tolist(), events.event, events.index.tolist(),
                                events.leg.tolist(), strict=True):  # fmt: skip
        if leg is not None and lg != leg:
            continue
        if kind == "step_start":
            starts[(idx, lg)] = t
        elif kind == "step_end" and (idx, lg) in starts:
            out.append((starts.pop((idx, lg)), t + 1))
    return np.asarray(sorted(out), dtype=np.int64).reshape(-1, 2) if out else _empty()


def cycles_from_events(events: Events, *, span_end_ns: int) -> Segments:
    """Gait cycles: from each ``cycle_start`` to its ``cycle_end`` or the next start."""
    starts = [t for t, k in zip(events.t_ns.tolist(), events.event, strict=True)
              if k == "cycle_start"]  # fmt: skip
    ends = sorted(t for t, k in zip(events.t_ns.tolist(), events.event, strict=True)
                  if k == "cycle_end")  # fmt: skip
    out = []
    for i, start in enumerate(starts):
        nxt = starts[i + 1] if i + 1 < len(starts) else None
        explicit = [e for e in ends if e > start and (nxt is None or e <= nxt)]
        if explicit:
            out.append((start, explicit[0] + 1))
        elif nxt is not None:
            out.append((start, nxt))
        elif span_end_ns > start:
            out.append((start, span_end_ns + 1))
    return np.asarray(out, dtype=np.int64).reshape(-1, 2) if out else _empty()


def contact_steps(
    t_ns: NDArray[np.int64],
    fz: NDArray[np.float64],
    *,
    on_n: float,
    off_n: float,
    min_samples: int = 20,
) -> Segments:
    """Steps from contact onsets on |Fz| with hysteresis (on when > ``on_n``, off when < ``off_n``).

    A step runs from one contact onset to the next (the last onset to the end of the
    signal is dropped: it may be cut). Contacts shorter than ``min_samples`` are ignored.
    """
    if on_n <= off_n:
        msg = f"contact threshold on_n={on_n} must exceed off_n={off_n} (hysteresis)"
        raise ValueError(msg)
    load = np.abs(np.asarray(fz, dtype=np.float64))
    onsets = []
    state, since = False, 0
    for i, value in enumerate(load.tolist()):
        if not state and value > on_n:
            state, since = True, i
        elif state and value < off_n:
            if i - since >= min_samples:
                onsets.append(since)
            state = False
    if state and len(load) - since >= min_samples:
        onsets.append(since)
    if len(onsets) < 2:
        return _empty()
    idx = np.asarray(onsets)
    return np.stack([t_ns[idx[:-1]], t_ns[idx[1:]]], axis=1).astype(np.int64)


def time_windows(start_ns: int, end_ns: int, *, duration_s: float, hop_s: float) -> Segments:
    """Windows ``[start + k·hop, start + k·hop + duration)`` that fit inside the span."""
    if duration_s <= 0 or hop_s <= 0:
        msg = f"window duration {duration_s} s and hop {hop_s} s must be positive"
        raise ValueError(msg)
    dur, hop = round(duration_s * 1e9), round(hop_s * 1e9)
    if end_ns - start_ns + 1 < dur:
        return _empty()
    k = np.arange((end_ns + 1 - start_ns - dur) // hop + 1, dtype=np.int64)
    starts = start_ns + k * hop
    return np.stack([starts, starts + dur], axis=1)


def slice_signal(t_ns: NDArray[np.int64], segments: Segments) -> NDArray[np.intp]:
    """Index ranges (S, 2) of the samples of a sorted signal inside each segment."""
    lo = np.searchsorted(t_ns, segments[:, 0], side="left")
    hi = np.searchsorted(t_ns, segments[:, 1], side="left")
    return np.stack([lo, hi], axis=1)


def resample_window(values: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """(M, C) samples → (n, C) by linear interpolation over the window (identity if M == n)."""
    m = len(values)
    if m == n:
        return values
    x_old = np.linspace(0.0, 1.0, m)
    x_new = np.linspace(0.0, 1.0, n)
    return np.stack([np.interp(x_new, x_old, values[:, c]) for c in range(values.shape[1])], 1)
