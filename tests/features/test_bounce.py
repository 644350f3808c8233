"""Seed 001 gait bounce: tracking, Eqs. 1-6 and the per-cycle feature spaces, on known inputs."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from terrainctl.features.bounce import (
    cycle_features,
    feature_names,
    min_frames,
    roll_bounce,
    segment_bounds,
    track_markers,
)
from terrainctl.synthetic import bounce_camera as cam

RATE = 30.0
T0 = 1_700_000_000 * 10**9


def _stamps(n: int) -> np.ndarray:
    return T0 + np.round(np.arange(n) * 1e9 / RATE).astype(np.int64)


def _cycles(t_ns: np.ndarray, lengths: list[int]) -> np.ndarray:
    """Consecutive cycles [start, end) of the given frame counts, from frame 0."""
    edges = np.concatenate([[0], np.cumsum(lengths)])
    period = round(1e9 / RATE)
    ends = [t_ns[e - 1] + period // 2 for e in edges[1:]]
    return np.array([[t_ns[s], e] for s, e in zip(edges[:-1], ends, strict=True)], np.int64)


def _draw(
    centres: np.ndarray,
    *,
    shape: tuple[int, int] = (120, 160),
    side: float = 12,
    core: float = 5,
    seed: int = 0,
) -> np.ndarray:
    """Frames (N, H, W) uint8 of bright squares with dark cores centred at ``centres`` (N, M, 2).

    Drawn on an 8× finer grid, so centres on a 1/8 px grid are exact, then area-averaged,
    blurred (σ 0.6 px) and given 1.5 DN of noise.
    """
    s = 8
    rng = np.random.default_rng(seed)
    h, w = shape
    out = np.empty((len(centres), h, w), np.uint8)
    for i, frame in enumerate(centres):
        hi = np.full((h * s, w * s), 40.0, np.float32)
        for (x, y), size, level in (
            (c, sz, v) for c in frame for sz, v in ((side, 200.0), (core, 80.0))
        ):
            x0, x1 = round((x - size / 2 + 0.5) * s), round((x + size / 2 + 0.5) * s)
            y0, y1 = round((y - size / 2 + 0.5) * s), round((y + size / 2 + 0.5) * s)
            hi[max(y0, 0) : max(y1, 0), max(x0, 0) : max(x1, 0)] = level
        small = cv2.resize(hi, (w, h), interpolation=cv2.INTER_AREA)
        img = np.asarray(cv2.GaussianBlur(small, (0, 0), 0.6), dtype=np.float32)
        img += rng.normal(0.0, 1.5, img.shape).astype(np.float32)
        out[i] = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return out


# -------------------------------------------------------------------- tracking


def test_tracks_known_subpixel_motion() -> None:
    n = 40
    k = np.arange(n)
    dy = np.round(8.0 * np.sin(2 * np.pi * k / 20) * 8) / 8  # ±8 px, 1/8 px grid
    dx = np.round(0.3 * k * 8) / 8
    truth = np.stack([np.stack([50 + dx, 60 + dy], 1), np.stack([110 + dx, 58 + dy], 1)], 1)
    tracks = track_markers(_draw(truth))
    assert tracks.shape == (n, 2, 2)
    # frame 0 starts at the blob centroid; after that, motion is recovered to a fraction of a px
    err = (tracks - tracks[:1]) - (truth - truth[:1])
    assert np.abs(tracks[0] - truth[0]).max() < 0.2
    assert np.abs(err).max() < 0.15


def test_given_templates_are_found_in_the_first_frame() -> None:
    truth = np.array([[[40.0, 50.0], [120.0, 70.0]], [[43.0, 48.0], [123.0, 68.0]]])
    frames = _draw(truth)
    templates = [frames[0, y - 8 : y + 9, x - 8 : x + 9] for x, y in ((120, 70), (40, 50))]
    tracks = track_markers(frames, templates=templates)  # given right first: reordered
    np.testing.assert_allclose(tracks, truth, atol=0.15)


def test_close_features_do_not_swap() -> None:
    # 16 px apart, moving 6 px a frame, search window ±20 px: both markers in each window
    k = np.arange(30)
    dy = np.round(10 * np.sin(2 * np.pi * k / 10) * 8) / 8
    truth = np.stack([np.stack([72 + 0 * k, 60 + dy], 1), np.stack([88 + 0 * k, 60 + dy], 1)], 1)
    tracks = track_markers(_draw(truth, side=8, core=3), template_px=11)
    err = (tracks - tracks[:1]) - (truth - truth[:1])
    assert np.abs(err).max() < 0.3


def test_lost_feature_raises() -> None:
    truth = np.tile([[[50.0, 60.0], [110.0, 60.0]]], (20, 1, 1))
    frames = _draw(truth)
    frames[12:] = _draw(truth[12:, :1])[:]  # the right marker disappears at frame 12
    with pytest.raises(ValueError, match="right feature lost at frame 12"):
        track_markers(frames)


def test_feature_leaving_the_image_raises() -> None:
    k = np.arange(20)
    truth = np.stack([np.stack([100 + 3.0 * k, 60 + 0 * k], 1),
                      np.stack([130 + 3.0 * k, 60 + 0 * k], 1)], 1)  # fmt: skip
    # right template (17 px) must keep x + 8 <= 159.5: frame 1 is at x = 133, frame 8 at 154
    with pytest.raises(ValueError, match="right feature left the image at frame 8"):
        track_markers(_draw(truth))


def test_tracking_input_errors() -> None:
    with pytest.raises(ValueError, match="uint8"):
        track_markers(np.zeros((3, 20, 20), np.float32))
    with pytest.raises(ValueError, match="found 1 bright blob"):
        track_markers(_draw(np.array([[[50.0, 60.0]]])))
    frames = _draw(np.array([[[50.0, 60.0], [110.0, 60.0]]]))
    with pytest.raises(ValueError, match="search_px"):
        track_markers(frames, search_px=0)
    with pytest.raises(ValueError, match="not both"):
        track_markers(frames, templates=[frames[0, :5, :5]] * 2, template_px=9)


# -------------------------------------------------------------------- Eqs. 1-5


def test_roll_bounce_hand_values() -> None:
    # f = 100 px; features 50 px either side of the centre, 10 px below it
    cx, cy, f = 80.0, 60.0, 100.0
    level = np.array([[[cx - 50, cy + 10], [cx + 50, cy + 10]]])
    roll, bounce = roll_bounce(level, fx=f, fy=f, cx=cx, cy=cy, nominal_roll=0.0)
    assert roll[0] == 0.0
    assert bounce[0] == pytest.approx(np.arctan(0.1), abs=1e-15)  # below centre: nose up
    # the same pair rotated anticlockwise (y up) by 5° about the principal point
    a = np.radians(5.0)
    u, v = np.array([-0.5, 0.5]), np.array([-0.1, -0.1])
    ur, vr = u * np.cos(a) - v * np.sin(a), u * np.sin(a) + v * np.cos(a)
    turned = np.stack([cx + f * ur, cy - f * vr], 1)[None]
    roll, bounce = roll_bounce(turned, fx=f, fy=f, cx=cx, cy=cy, nominal_roll=0.0)
    assert roll[0] == pytest.approx(a, abs=1e-14)  # Eq. 1: left side up > 0
    assert bounce[0] == pytest.approx(np.arctan(0.1), abs=1e-14)  # Eq. 4 undoes the roll
    # Eq. 2: a constant roll is the nominal one, nothing is compensated
    roll, bounce = roll_bounce(np.repeat(turned, 3, 0), fx=f, fy=f, cx=cx, cy=cy)
    np.testing.assert_allclose(roll, 0.0, atol=1e-15)
    np.testing.assert_allclose(bounce, np.arctan(0.1 * np.cos(a)), atol=1e-14)
    # non-square pixels: fy = 2 fx stretches y, the angles stay the same
    stretched = turned.copy()
    stretched[..., 1] = cy + 2 * (turned[..., 1] - cy)
    r2, b2 = roll_bounce(stretched, fx=f, fy=2 * f, cx=cx, cy=cy, nominal_roll=0.0)
    assert (r2[0], b2[0]) == (pytest.approx(a, abs=1e-14), pytest.approx(np.arctan(0.1)))


def test_roll_bounce_input_errors() -> None:
    ok = np.array([[[10.0, 5.0], [30.0, 5.0]]])
    with pytest.raises(ValueError, match=r"\(N, 2, 2\)"):
        roll_bounce(ok[0], fx=1, fy=1, cx=0, cy=0)
    with pytest.raises(ValueError, match="left of feature 2"):
        roll_bounce(ok[:, ::-1], fx=1, fy=1, cx=0, cy=0)
    with pytest.raises(ValueError, match="fx, fy > 0"):
        roll_bounce(ok, fx=0.0, fy=1, cx=0, cy=0)
    with pytest.raises(ValueError, match="NaN"):
        roll_bounce(ok * np.nan, fx=1, fy=1, cx=0, cy=0)


def _poses(pitch: np.ndarray, roll: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera rotations and centres (N, 1, ...) turning about a fixed camera centre."""
    zero = np.zeros_like(pitch)
    rot, _ = cam.body_poses(pitch, roll, zero, zero, zero, 0.0)
    centre = np.broadcast_to(np.array(cam.CAMERA_OFFSET_M), (len(pitch), 3))
    return rot[:, None], centre[:, None]


def test_roll_compensation_on_exact_projections() -> None:
    # features off to one side, so that roll alone moves their centre up and down
    spec = cam.CameraSpec(160, 120)
    k = spec.intrinsics()
    scene = cam.Scene(3.0, ((0.9, 0.29), (0.5, 0.29)))
    t = np.arange(90) / RATE
    pitch = np.radians(3.0) * np.sin(2 * np.pi * t / 1.5)
    roll_true = np.radians(3.0) * np.sin(2 * np.pi * t / 2.1 + 0.4)
    rot, centre = _poses(pitch, roll_true)
    tracks = cam.project(spec, rot[:, 0], centre[:, 0], cam.marker_points(scene))
    roll, bounce = roll_bounce(tracks, fx=k[0, 0], fy=k[1, 1], cx=k[0, 2], cy=k[1, 2])
    np.testing.assert_allclose(roll, roll_true - roll_true.mean(), atol=np.radians(0.02))
    u, v = (
        (tracks[..., 0].mean(1) - k[0, 2]) / k[0, 0],
        (k[1, 2] - tracks[..., 1].mean(1)) / k[0, 0],
    )
    plain = -np.arctan(v)  # Eq. 5 without Eq. 4
    err, plain_err = bounce - pitch, plain - pitch
    assert np.std(plain_err) > 0.2 * np.std(pitch)  # roll leaks into the uncompensated bounce
    assert np.std(err) < 0.01 * np.std(pitch)
    assert np.abs(u).min() > 0.2


def test_rendered_video_recovers_known_pitch_and_roll() -> None:
    spec = cam.CameraSpec(160, 120)
    k = spec.intrinsics()
    t = np.arange(90) / RATE
    amp = np.radians(4.0)
    pitch = amp * np.sin(2 * np.pi * t)  # 4°, 1 Hz, three periods
    roll_true = np.full_like(t, np.radians(3.0))  # constant roll; the markers are level
    # features 94 px apart (bounce5's are 34-60 px: there 0.1 px of tracking error is 0.17° of
    # roll, and the template updates drift by a few tenths of a px over a run)
    scene = cam.Scene(2.0, ((0.55, 0.24), (-0.55, 0.24)))
    frames = cam.render(spec, scene, _poses(pitch, roll_true), np.random.default_rng(3))
    tracks = track_markers(frames)
    roll, bounce = roll_bounce(tracks, fx=k[0, 0], fy=k[1, 1], cx=k[0, 2], cy=k[1, 2],
                               nominal_roll=0.0)  # fmt: skip
    assert np.abs(np.degrees(roll - roll_true)).max() < 0.2
    assert np.corrcoef(bounce, pitch)[0, 1] > 0.99
    design = np.stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t), np.ones_like(t)], 1)
    fit = np.linalg.lstsq(design, bounce, rcond=None)[0]
    assert np.hypot(fit[0], fit[1]) == pytest.approx(amp, rel=0.05)
    # Eq. 2 (nominal = run mean): the constant roll is the nominal one
    roll2, bounce2 = roll_bounce(tracks, fx=k[0, 0], fy=k[1, 1], cx=k[0, 2], cy=k[1, 2])
    assert np.abs(np.degrees(roll2)).max() < 0.2
    assert np.corrcoef(bounce2, pitch)[0, 1] > 0.99


# -------------------------------------------------------------------- Eq. 6 and feature spaces


def test_segment_bounds_count_and_overlap() -> None:
    b = segment_bounds(90)  # 8 windows, 50 %: L = 2·90/9 = 20, hop 10
    np.testing.assert_array_equal(b, np.stack([np.arange(0, 80, 10), np.arange(20, 100, 10)], 1))
    b = segment_bounds(108)
    assert b.shape == (8, 2) and (b[:, 1] - b[:, 0] == 24).all()
    np.testing.assert_array_equal(b[:, 0], np.arange(8) * 12)
    np.testing.assert_array_equal(segment_bounds(80, overlap=0.0)[:, 0], np.arange(0, 80, 10))
    b = segment_bounds(100)  # L = 22, hops of 78/7 rounded, first at 0, last ending at n
    assert b[0, 0] == 0 and b[-1, 1] == 100 and (b[:, 1] - b[:, 0] == 22).all()
    assert (b[:-1, 1] - b[1:, 0] >= 10).all()  # consecutive windows share ~half
    with pytest.raises(ValueError, match="overlap"):
        segment_bounds(90, overlap=1.0)


def test_detrend_removes_a_linear_ramp_exactly() -> None:
    n = 270
    t = _stamps(n)
    cycles = _cycles(t, [90, 90, 90])
    k = np.arange(n)
    ramp = 0.02 - 3e-4 * k
    out = cycle_features(ramp, np.zeros(n), t, cycles)
    assert out["valid"].all()
    for key in ("raw", "fft_all", "fft_seg"):
        np.testing.assert_allclose(out[key], 0.0, atol=1e-14)
    wave = 0.01 * np.sin(2 * np.pi * 2 * k / 90) + 0.004 * np.cos(2 * np.pi * 5 * k / 90)
    with_ramp = cycle_features(wave + ramp, np.zeros(n), t, cycles)
    alone = cycle_features(wave, np.zeros(n), t, cycles)
    for key in ("raw", "fft_all", "fft_seg"):
        np.testing.assert_allclose(with_ramp[key], alone[key], atol=1e-14)


def test_fft_all_of_a_pure_sine_peaks_at_its_harmonic() -> None:
    n, amp = 90, 0.05
    t = _stamps(n)
    k = np.arange(n)
    for m in (1, 3, 4):
        sine = amp * np.sin(2 * np.pi * m * k / n)  # m periods in the cycle
        fft = cycle_features(sine, np.zeros(n), t, _cycles(t, [n]))["fft_all"][0]
        assert fft.shape == (15,) and int(np.argmax(fft)) == m - 1  # column fft0m
    # A cos(2π 3k/n): Eq. 6 removes the line b k, b = Σ(k − k̄) θ / Σ(k − k̄)² = −6A / (n² − 1),
    # whose DFT leaks |b| / (2 sin(π m / n)) into bin m; bin 3 keeps |A/2 + b/2 − i b/2 cot(3π/n)|
    cosine = amp * np.cos(2 * np.pi * 3 * k / n)
    fft = cycle_features(cosine, np.zeros(n), t, _cycles(t, [n]))["fft_all"][0]
    b = -6 * amp / (n * n - 1)
    bins = np.arange(1, 16)
    expect = np.abs(b) / (2 * np.sin(np.pi * bins / n))
    expect[2] = np.hypot((amp + b) / 2, b / 2 / np.tan(3 * np.pi / n))
    assert fft[2] == pytest.approx(amp / 2, rel=0.01)
    np.testing.assert_allclose(fft[:5], expect[:5], rtol=0.005)  # the rest: filter edges


def test_fft_seg_and_raw_values() -> None:
    n, amp = 90, 0.05
    t = _stamps(n)
    k = np.arange(n)
    theta = amp * np.cos(2 * np.pi * k / n)  # one period: well below the cut-off
    out = cycle_features(theta, np.zeros(n), t, _cycles(t, [n]))
    flat = theta - np.polyval(np.polyfit(k, theta, 1), k)  # Eq. 6
    expect = np.concatenate([np.abs(np.fft.rfft(flat[s:e]))[1:6] / (e - s)
                             for s, e in segment_bounds(n)])  # fmt: skip
    assert out["fft_seg"].shape == (1, 40)
    np.testing.assert_allclose(out["fft_seg"][0], expect, atol=2e-4 * amp)
    np.testing.assert_allclose(
        out["raw"][0], np.interp(np.linspace(0, n - 1, 20), k, flat), atol=5e-4 * amp
    )  # fmt: skip  (filter edges)


def test_roll_columns() -> None:
    n = 90
    t = _stamps(n)
    k = np.arange(n)
    roll = 0.01 + 0.02 * np.sin(2 * np.pi * 3 * k / n)
    out = cycle_features(np.zeros(n), roll, t, _cycles(t, [n]))
    mean, std, span = out["roll"][0]
    assert mean == pytest.approx(0.01, abs=1e-15)
    assert std == pytest.approx(0.02 / np.sqrt(2), rel=1e-12)  # whole periods
    assert span == pytest.approx(0.04 * np.sin(np.radians(84)), rel=1e-12)  # k = 7: 84°


def test_short_or_nonfinite_cycles_are_invalid_never_nan() -> None:
    n = 90 + 90 + 30 + 90
    t = _stamps(n)
    theta = 0.01 * np.sin(np.arange(n) / 5)
    theta[250] = np.nan  # inside the fourth cycle (frames 210..299)
    cycles = _cycles(t, [90, 90, 30, 90])
    cycles = np.vstack([cycles, [[t[-1] + 10**9, t[-1] + 2 * 10**9]]])  # no frames at all
    out = cycle_features(theta, np.zeros(n), t, cycles)
    np.testing.assert_array_equal(out["frames"], [90, 90, 30, 90, 0])
    np.testing.assert_array_equal(out["valid"], [True, True, False, False, False])
    np.testing.assert_array_equal(out["finite"], [True, True, True, False, True])
    for key in ("raw", "fft_all", "fft_seg", "roll"):
        assert np.isfinite(out[key]).all()
        assert (out[key][~out["valid"]] == 0).all()
    assert min_frames() == 45  # 8 windows of 2n/9 >= 10 frames (5 bins); 2·15 bins = 30


def test_cycle_feature_input_errors() -> None:
    t = _stamps(100)
    z = np.zeros(100)
    cyc = _cycles(t, [100])
    with pytest.raises(ValueError, match="strictly increasing"):
        cycle_features(z, z, t[::-1].copy(), cyc)
    with pytest.raises(ValueError, match="integer"):
        cycle_features(z, z, t.astype(float), cyc)
    with pytest.raises(ValueError, match="end > start"):
        cycle_features(z, z, t, cyc[:, ::-1].copy())
    with pytest.raises(ValueError, match="lowpass_hz"):
        cycle_features(z, z, t, cyc, lowpass_hz=20.0)
    with pytest.raises(ValueError, match="equal 1-D"):
        cycle_features(z, z[:50], t, cyc)


def test_feature_names() -> None:
    names = feature_names()
    assert [len(v) for v in names.values()] == [20, 15, 40, 3]
    assert names["raw"][0] == "raw_00" and names["raw"][-1] == "raw_19"
    assert names["fft_all"][0] == "fft01" and names["fft_all"][-1] == "fft15"
    assert names["fft_seg"][:2] == ["seg0_fft01", "seg0_fft02"]
    assert names["fft_seg"][-1] == "seg7_fft05"
    assert names["roll"] == ["roll_mean", "roll_std", "roll_range"]
    assert len(feature_names(segments=4, seg_bins=3)["fft_seg"]) == 12


def test_deterministic() -> None:
    k = np.arange(60)
    truth = np.stack([np.stack([50 + 0 * k, 60 + 5 * np.sin(k / 4)], 1),
                      np.stack([110 + 0 * k, 61 + 5 * np.sin(k / 4)], 1)], 1)  # fmt: skip
    frames = _draw(np.round(truth * 8) / 8)
    runs = []
    for _ in range(2):
        tracks = track_markers(frames)
        roll, bounce = roll_bounce(tracks, fx=170.0, fy=170.0, cx=79.5, cy=59.5)
        t = _stamps(60)
        runs.append((tracks, cycle_features(bounce, roll, t, _cycles(t, [60]))))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    for key in runs[0][1]:
        np.testing.assert_array_equal(runs[0][1][key], runs[1][1][key])
