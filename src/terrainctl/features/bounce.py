"""Gait bounce and gait roll of seed 001 (TerminatorBot), and its per-cycle feature spaces.

Tracking the two image features is :func:`terrainctl.features.bounce_track.track_markers`
(re-exported here). From the tracks ``(N, 2, 2)`` pixel ``(x, y)`` of the (left, right)
feature, :func:`roll_bounce` applies seed 001 Eqs. 1-5 and :func:`cycle_features` cuts the
bounce into gait cycles, de-trends (Eq. 6), low-passes and maps each cycle into the Raw,
FFT-all and FFT-seg feature spaces, with the gait roll kept in columns of its own.

Coordinates. The paper writes its equations in an image frame with y *up* (its Eq. 5,
``θ = −arctan(y / f)``, is positive when the nose rises and the features sink in the image);
tracks come in OpenCV pixels (x right, y down). :func:`roll_bounce` therefore first takes
normalised coordinates about the principal point, ``u = (x − cx) / fx``,
``v = (cy − y) / fy`` (y up; dividing by the focal lengths makes the equations hold for
non-square pixels, and for fx = fy it is exactly the paper's ``Δy / f``), then:

- Eq. 1: ``φ_i = arctan((v₂ − v₁) / (u₂ − u₁))``, the angle of the feature line (feature 1
  left, 2 right), positive when the line rises to the right — the image turning
  anticlockwise, which is the robot rolling with its left side up;
- Eq. 2: ``φ̂_i = φ_i − (1/N) Σ_j φ_j`` (the run mean stands for the nominal roll, i.e. the
  misalignment of the features), or ``φ_i − nominal_roll`` when it is known;
- Eq. 3: ``(ū_i, v̄_i) = ((u₁ + u₂) / 2, (v₁ + v₂) / 2)``, the line centre relative to the
  image centre (the principal point);
- Eq. 4: ``v_i' = ū_i sin(−φ̂_i) + v̄_i cos(−φ̂_i)``, the y of that point rotated about the
  image centre by −φ̂_i (the robot "virtually rolled back upright");
- Eq. 5: ``θ_i = −arctan(v_i')``, the roll-compensated gait bounce (nose up > 0).

OCR readings: Eq. 1's fraction is lost ("arctan(M)" over "22—zl"); "the angle of the line
segment formed by two tracked features" gives (y₂ − y₁) / (x₂ − x₁). Eq. 4 reads
"isin(—¢;) + yicos(— ;)"; the text ("rotating the point about the center of the image
plane by −φ̂_i, which is roll at time i") gives the hatted, indexed form above. Eq. 6 is
lost too ("b −0. — 0."); its text ("θ̃ is the linear least squares approximation of θ",
fitted "to a complete cycle") gives θ̄_i = θ_i − θ̃_i.

Per cycle ``[start_ns, end_ns)`` of n frames (uniformly sampled at ``rate_hz``, sample index
k = 0..n−1):

- Eq. 6: ``θ̄_k = θ_k − (a + b k)``, (a, b) the least-squares line over the cycle (it
  removes the perspective drift as the robot approaches the features); then a
  ``lowpass_order``-th order Butterworth low-pass at ``lowpass_hz``, run forward and
  backward (zero phase, ``scipy.signal.sosfiltfilt``, odd extension of min(n − 1, 30)
  samples);
- ``raw``: the filtered cycle linearly resampled to ``raw_points`` equally spaced points
  from its first to its last frame (the paper "subsampled raw gait bounce data"), rad;
- ``fft_all``: ``|X_m| / n`` for m = 1..``fft_bins``, X = DFT of the whole filtered cycle —
  "the magnitude components of the first fifteen frequencies", read as the first fifteen
  *non-zero* frequencies (harmonics of the cycle): after Eq. 6 bin 0 is zero up to the
  filter's ripple and would only add a degenerate column. A sine of amplitude A completing
  m periods in the cycle gives A / 2 at bin m, rad;
- ``fft_seg``: the cycle cut into ``segments`` equal windows overlapping by ``overlap``
  (:func:`segment_bounds`; the paper names eight overlapping segments "based on motion
  primitives" without giving their limits, so equal windows with 50 % overlap stand in),
  and of each window ``|X_m| / L`` for m = 1..``seg_bins`` (L its length), window by
  window. The DC bin is dropped as in FFT-all (the levels of the cycle are in Raw); the
  paper does not give the number of coefficients: 5 (with 8 windows of 2n/9 frames, bins
  1..5 span 1.25-7.5 Hz for bounce5's 3-3.6 s cycles, around the 5 Hz cut-off). On
  bounce5's true pitch (gait_a, QDA, runs held out) bins 1..5 scored 86 % against 84 % for
  bins 0..4 and 82 % for FFT-all;
- ``roll``: mean, standard deviation (population) and range (max − min) of φ̂ over the cycle,
  rad (gait roll, kept out of the bounce spaces as the paper does).

A cycle with fewer than ``min_fraction`` × the median frame count, or fewer than
:func:`min_frames`, or a non-finite θ or φ̂ inside, is marked invalid: its rows are zeros
and ``valid`` is False — never NaN.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrainctl.features.bounce_track import detect_blobs, track_markers

__all__ = [
    "ROLL_STATS",
    "cycle_features",
    "detect_blobs",
    "feature_names",
    "fft_all_names",
    "fft_seg_names",
    "min_frames",
    "raw_names",
    "roll_bounce",
    "roll_names",
    "segment_bounds",
    "track_markers",
]

F64 = NDArray[np.float64]
ROLL_STATS = ("mean", "std", "range")
PADLEN = 30  # odd-extension length of the zero-phase filter, samples (at most n − 1)


def roll_bounce(
    tracks: NDArray[np.floating[Any]],
    *,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    nominal_roll: float | None = None,
) -> tuple[F64, F64]:
    """Gait roll φ̂ (Eqs. 1-2) and roll-compensated gait bounce θ (Eqs. 3-5) per frame.

    Parameters
    ----------
    tracks : (N, 2, 2) float
        Pixel ``(x, y)`` (x right, y down) of the (left, right) feature per frame, px.
    fx, fy : float
        Focal lengths, px (CameraInfo ``K[0]``, ``K[4]``).
    cx, cy : float
        Principal point, px (CameraInfo ``K[2]``, ``K[5]``): the paper's image centre.
    nominal_roll : float, optional
        Angle of the feature line with the robot upright, rad (Eq. 1 convention). None:
        the mean of φ over the run (Eq. 2). 0 returns the absolute line angle φ.

    Returns
    -------
    roll : (N,) float64
        φ̂ = φ − nominal, rad; positive = image turned anticlockwise = left side up.
    bounce : (N,) float64
        θ, rad; positive = nose up (the features sink in the image).

    Formulas (module docstring): ``φ = arctan(Δv / Δu)``, ``φ̂ = φ − mean φ``,
    ``v' = ū sin(−φ̂) + v̄ cos(−φ̂)``, ``θ = −arctan(v')`` with ``u = (x − cx) / fx``,
    ``v = (cy − y) / fy``. Seed 001 §III-A, Eqs. 1-5.

    Raises
    ------
    ValueError
        Wrong shape, non-finite tracks or intrinsics, fx or fy <= 0, or the right feature
        not to the right of the left one in some frame.
    """
    t = np.asarray(tracks, dtype=np.float64)
    if t.ndim != 3 or t.shape[1:] != (2, 2) or len(t) == 0:
        msg = f"tracks must have shape (N, 2, 2) with N >= 1, got {t.shape}"
        raise ValueError(msg)
    if not np.isfinite(t).all():
        msg = "tracks contain NaN or inf"
        raise ValueError(msg)
    if not all(np.isfinite([fx, fy, cx, cy])) or fx <= 0 or fy <= 0:
        msg = f"need finite intrinsics with fx, fy > 0; got fx={fx} fy={fy} cx={cx} cy={cy}"
        raise ValueError(msg)
    u = (t[:, :, 0] - cx) / fx
    v = (cy - t[:, :, 1]) / fy
    du = u[:, 1] - u[:, 0]
    if np.any(du <= 0):
        i = int(np.flatnonzero(du <= 0)[0])
        msg = f"feature 1 must be left of feature 2 (x ordered), not so at frame {i}"
        raise ValueError(msg)
    phi = np.arctan((v[:, 1] - v[:, 0]) / du)  # Eq. 1
    nominal = float(phi.mean()) if nominal_roll is None else float(nominal_roll)
    roll = phi - nominal  # Eq. 2
    ubar, vbar = u.mean(axis=1), v.mean(axis=1)  # Eq. 3
    v_up = ubar * np.sin(-roll) + vbar * np.cos(-roll)  # Eq. 4
    bounce: F64 = -np.arctan(v_up)  # Eq. 5 (f divided out above)
    return roll, bounce


def segment_bounds(n: int, *, segments: int = 8, overlap: float = 0.5) -> NDArray[np.int64]:
    """Equal overlapping windows over n samples: (segments, 2) int64 ``[start, stop)``.

    Window length ``L = ⌊n / (1 + (S − 1)(1 − overlap))⌋`` (S = ``segments``), starts
    ``round(s (n − L) / (S − 1))`` for s = 0..S−1: the first starts at 0, the last ends at n,
    consecutive windows share about ``overlap`` × L samples (n = 90, S = 8, 0.5 → L = 20,
    hop 10).
    """
    if segments < 1 or not 0.0 <= overlap < 1.0:
        msg = f"need segments >= 1 and 0 <= overlap < 1, got {segments}, {overlap}"
        raise ValueError(msg)
    length = int(n / (1.0 + (segments - 1) * (1.0 - overlap)))
    if length < 1:
        msg = f"{n} samples cannot hold {segments} windows with overlap {overlap}"
        raise ValueError(msg)
    steps = np.arange(segments) * (n - length) / max(segments - 1, 1)
    starts = np.rint(steps).astype(np.int64)
    return np.stack([starts, starts + length], axis=1)


def min_frames(
    *, fft_bins: int = 15, segments: int = 8, overlap: float = 0.5, seg_bins: int = 5
) -> int:
    """Fewest frames a cycle needs: n >= 2·fft_bins and windows of >= 2·seg_bins frames."""
    need_seg = 2 * seg_bins
    n = max(2 * fft_bins, 4)
    while int(n / (1.0 + (segments - 1) * (1.0 - overlap))) < need_seg:
        n += 1
    return n


def _check_cycles(
    bounce: NDArray[np.floating[Any]],
    roll: NDArray[np.floating[Any]],
    t_ns: NDArray[np.integer[Any]],
    cycles: NDArray[np.integer[Any]],
) -> tuple[F64, F64, NDArray[np.int64], NDArray[np.int64]]:
    b = np.asarray(bounce, dtype=np.float64)
    r = np.asarray(roll, dtype=np.float64)
    t = np.asarray(t_ns)
    c = np.asarray(cycles)
    if b.ndim != 1 or r.shape != b.shape or t.shape != b.shape:
        msg = f"bounce, roll and t_ns must be equal 1-D shapes, got {b.shape} {r.shape} {t.shape}"
        raise ValueError(msg)
    if not np.issubdtype(t.dtype, np.integer) or not np.issubdtype(c.dtype, np.integer):
        msg = f"t_ns and cycles must be integer nanoseconds, got {t.dtype} and {c.dtype}"
        raise ValueError(msg)
    if np.any(np.diff(t) <= 0):
        msg = "t_ns must be strictly increasing"
        raise ValueError(msg)
    c = c.reshape(-1, 2) if c.size == 0 else c
    if c.ndim != 2 or c.shape[1] != 2 or np.any(c[:, 1] <= c[:, 0]):
        msg = f"cycles must be (C, 2) [start_ns, end_ns) with end > start, got shape {c.shape}"
        raise ValueError(msg)
    return b, r, t.astype(np.int64), c.astype(np.int64)


def cycle_features(
    bounce: NDArray[np.floating[Any]],
    roll: NDArray[np.floating[Any]],
    t_ns: NDArray[np.integer[Any]],
    cycles: NDArray[np.integer[Any]],
    *,
    raw_points: int = 20,
    fft_bins: int = 15,
    segments: int = 8,
    overlap: float = 0.5,
    seg_bins: int = 5,
    lowpass_hz: float = 5.0,
    lowpass_order: int = 4,
    rate_hz: float = 30.0,
    min_fraction: float = 0.5,
) -> dict[str, NDArray[Any]]:
    """Per gait cycle: Raw, FFT-all, FFT-seg bounce features and gait-roll statistics.

    Parameters
    ----------
    bounce, roll : (N,) float
        θ and φ̂ per frame (:func:`roll_bounce`), rad.
    t_ns : (N,) int64
        Frame stamps, ns, strictly increasing (frames assumed uniform at ``rate_hz``).
    cycles : (C, 2) int64
        Gait cycles ``[start_ns, end_ns)``; a frame belongs to a cycle when
        ``start_ns <= t < end_ns``.
    raw_points, fft_bins, segments, overlap, seg_bins
        Sizes of the feature spaces (module docstring).
    lowpass_hz, lowpass_order, rate_hz
        Butterworth cut-off (Hz, below ``rate_hz / 2``), its order, the frame rate (Hz).
    min_fraction
        A cycle with fewer frames than ``min_fraction`` × the median over cycles is invalid.

    Returns
    -------
    dict
        ``raw`` (C, raw_points), ``fft_all`` (C, fft_bins), ``fft_seg``
        (C, segments·seg_bins), ``roll`` (C, 3) float64 rad — column names from
        :func:`feature_names` — and ``valid`` (C,) bool, ``frames`` (C,) int64 frames per
        cycle, ``finite`` (C,) bool (False: a NaN/inf θ or φ̂ inside the cycle). Rows of
        invalid cycles are 0.

    Formulas: module docstring (seed 001 Eq. 6 and §IV-A).

    Raises
    ------
    ValueError
        Mismatched or non-integer inputs, unsorted stamps, empty cycles, or parameters out
        of range.
    """
    from scipy.signal import butter, sosfiltfilt

    b, r, t, c = _check_cycles(bounce, roll, t_ns, cycles)
    if raw_points < 2 or fft_bins < 1 or seg_bins < 1 or lowpass_order < 1:
        msg = (
            f"need raw_points >= 2, fft_bins >= 1, seg_bins >= 1, lowpass_order >= 1; got "
            f"{raw_points}, {fft_bins}, {seg_bins}, {lowpass_order}"
        )
        raise ValueError(msg)
    if not 0.0 < lowpass_hz < rate_hz / 2.0 or not 0.0 <= min_fraction <= 1.0:
        msg = (
            f"need 0 < lowpass_hz < rate_hz / 2 and 0 <= min_fraction <= 1; got "
            f"lowpass_hz={lowpass_hz} rate_hz={rate_hz} min_fraction={min_fraction}"
        )
        raise ValueError(msg)
    segment_bounds(1000, segments=segments, overlap=overlap)  # checks segments and overlap
    sos = butter(lowpass_order, lowpass_hz, fs=rate_hz, output="sos")
    lo = np.searchsorted(t, c[:, 0], side="left")
    hi = np.searchsorted(t, c[:, 1], side="left")
    frames = (hi - lo).astype(np.int64)
    bad = np.concatenate([[0], np.cumsum(~(np.isfinite(b) & np.isfinite(r)))])
    finite = bad[hi] == bad[lo]
    need = min_frames(fft_bins=fft_bins, segments=segments, overlap=overlap, seg_bins=seg_bins)
    median = float(np.median(frames)) if len(frames) else 0.0
    valid = finite & (frames >= need) & (frames >= min_fraction * median)
    out = {
        "raw": np.zeros((len(c), raw_points)),
        "fft_all": np.zeros((len(c), fft_bins)),
        "fft_seg": np.zeros((len(c), segments * seg_bins)),
        "roll": np.zeros((len(c), len(ROLL_STATS))),
    }
    for row in np.flatnonzero(valid):
        theta = b[lo[row] : hi[row]]
        n = len(theta)
        k = np.arange(n, dtype=np.float64)
        kc = k - k.mean()
        slope = float(np.dot(kc, theta - theta.mean()) / np.dot(kc, kc))
        flat = theta - theta.mean() - slope * kc  # Eq. 6
        flat = sosfiltfilt(sos, flat, padtype="odd", padlen=min(n - 1, PADLEN))
        out["raw"][row] = np.interp(np.linspace(0.0, n - 1.0, raw_points), k, flat)
        out["fft_all"][row] = np.abs(np.fft.rfft(flat))[1 : fft_bins + 1] / n
        parts = [
            np.abs(np.fft.rfft(flat[s:e]))[1 : seg_bins + 1] / (e - s)
            for s, e in segment_bounds(n, segments=segments, overlap=overlap)
        ]
        out["fft_seg"][row] = np.concatenate(parts)
        phi = r[lo[row] : hi[row]]
        out["roll"][row] = phi.mean(), phi.std(), np.ptp(phi)
    return {**out, "valid": valid, "frames": frames, "finite": finite}


def raw_names(raw_points: int = 20) -> list[str]:
    """Columns of ``raw``: ``raw_00 .. raw_19``."""
    return [f"raw_{k:02d}" for k in range(raw_points)]


def fft_all_names(fft_bins: int = 15) -> list[str]:
    """Columns of ``fft_all``: ``fft01 .. fft15`` (bin m = m-th harmonic of the cycle)."""
    return [f"fft{m:02d}" for m in range(1, fft_bins + 1)]


def fft_seg_names(segments: int = 8, seg_bins: int = 5) -> list[str]:
    """Columns of ``fft_seg``: ``seg0_fft01 .. seg7_fft05``, window by window."""
    return [f"seg{s}_fft{m:02d}" for s in range(segments) for m in range(1, seg_bins + 1)]


def roll_names() -> list[str]:
    """Columns of ``roll``: ``roll_mean, roll_std, roll_range``."""
    return [f"roll_{s}" for s in ROLL_STATS]


def feature_names(
    *, raw_points: int = 20, fft_bins: int = 15, segments: int = 8, seg_bins: int = 5
) -> dict[str, list[str]]:
    """Column names of each feature space of :func:`cycle_features`, keyed like its output."""
    return {
        "raw": raw_names(raw_points),
        "fft_all": fft_all_names(fft_bins),
        "fft_seg": fft_seg_names(segments, seg_bins),
        "roll": roll_names(),
    }
