"""Preset ``bounce5`` (seed 001): TerminatorBot's swimming gait over five terrains, one camera.

The body of the robot pitches ("gait bounce") and rolls once per swimming-gait cycle; a
forward mono camera watches two fixed markers on a wall ahead (rendered by
:mod:`terrainctl.synthetic.bounce_camera`), and the motor currents are logged. One recording
is one run of several consecutive gait cycles over one terrain with one gait.

A cycle (phase u = fraction of the cycle) has five parts, after seed 001 §III and Fig. 2/3:
reach (arms swing forward in the air, the body rests on the ground), lift (the arm tips are
planted and the body is lifted to the gait's pitch), stroke (the shoulders rotate back and
drag the body forward, the rear contact scraping over the ground), drop (the body falls back)
and retract (the arms leave the ground; the cylindrical body can roll freely).

Pitch = the commanded lift profile (reduced and delayed by arm-tip sinkage on compliant
ground, dipped by sudden arm slips) + the ground term (h(x_rear + L) − h(x_rear)) / L of a
random surface profile under the body, all passed through the body-on-ground dynamics of
the terrain (a second-order mode, natural frequency and damping). Roll = the height
difference of the left and right arm tracks over the arm span + a free roll (an
Ornstein-Uhlenbeck process) when no arm is in contact. The body advances during the stroke
by the gait's stride less the terrain's slip. Cycle to cycle the lift, sinkage, phase ends
and advance vary, and the whole cycle shifts against the controller's cycle events by a
touchdown delay (the arm tips meet uneven ground early or late). Angles in rad, lengths in m,
times in s unless a field name says otherwise.

Streams of one run: ``/camera/image`` mono8 at 30 Hz (frame ``camera``), one
``/camera/camera_info``, ``/gait/events`` (``cycle_start`` / ``cycle_end``, index = cycle
number, leg = -1) and ``/motors`` JointState at 100 Hz (position = motor angle rad, velocity
rad/s, effort = motor current A).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from terrainctl.synthetic import bounce_camera as cam
from terrainctl.synthetic.streams import Stream, SynthRecording, stamps

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class Terrain:
    """How one ground shapes the body's pitch, roll, advance and motor load.

    ``slip`` and ``stroke_current_a`` are given per gait (``gait_a``, ``gait_b``): the two
    gaits interact differently with the ground (seed 001 Table V and §VI).
    """

    natural_hz: float  # natural frequency of the body-on-ground mode, Hz
    damping: float  # damping ratio of that mode (underdamped: 0 < ζ < 1), 1
    compliance_mm: float  # arm-tip sinkage at the reference lift (6°), mm
    roughness_mm: float  # RMS height of the surface under the body, mm
    correlation_cm: float  # correlation length (smooth) or lump size (lumpy) of it, cm
    lumpy: bool  # surface of discrete lumps (rocks, chips) rather than a smooth field
    slip: tuple[float, float]  # fraction of the stride lost to slip, per gait, 1
    slip_rate: float  # sudden arm slips per cycle (Poisson mean), 1/cycle
    variability: float  # cycle-to-cycle coefficient of variation of the lift, 1
    free_roll_deg: float  # RMS roll of the free body when no arm is in contact, deg
    stroke_current_a: tuple[float, float]  # shoulder motor current under full load, per gait, A


@dataclass(frozen=True)
class Gait:
    """One parameter set of the swimming gait."""

    period_s: float  # nominal cycle period, s
    lift_deg: float  # commanded body pitch at the top of the lift, deg
    phases: tuple[float, float, float, float]  # ends of reach, lift, stroke, drop (cycle fraction)
    stroke_sag: float  # fraction of the lift lost over the stroke, 1
    stride_cm: float  # advance per cycle without slip, cm
    sweep_rad: float  # shoulder half-sweep, rad
    press_rad: float  # shoulder rotation that lifts the body, rad
    jitter: float  # RMS jitter of the phase boundaries, cycle fraction


# Woodchips and rocks are both rough and lumpy (the paper's two weakest classes, Table II);
# BB's are loose and highly compliant (sinkage, damped, slipping), foam is springy and
# smooth, carpet stiff and smooth. Slip and stroke current reproduce the energy and J/cm of
# seed 001 Table V for carpet, woodchips and foam (its "BB" row read as woodchips, the
# terrain its text discusses); for BB's and rocks they are chosen in between. The dynamics
# were tuned so that seed 001's pipeline lands near its Tables II and IV (see
# benchmarks/calibrate_bounce5.py).
TERRAINS: dict[str, Terrain] = {
    # name:      Terrain(f_n Hz, ζ, sink mm, rough mm, corr cm, lumpy,
    #                    slip a/b, slips/cycle, cv, free roll deg, stroke current a/b A)
    "carpet":    Terrain(7.0, 0.45, 1.5, 0.6, 3.0, False,
                         (0.56, 0.20), 0.10, 0.05, 0.3, (0.51, 0.72)),
    "bbs":       Terrain(1.9, 0.65, 9.0, 1.5, 1.0, True,
                         (0.45, 0.55), 0.80, 0.15, 1.0, (0.55, 0.90)),
    "woodchips": Terrain(3.5, 0.50, 5.0, 4.5, 4.0, True,
                         (0.25, 0.67), 0.60, 0.14, 1.5, (0.51, 0.80)),
    "foam":      Terrain(2.2, 0.45, 7.0, 1.0, 10.0, False,
                         (0.07, 0.10), 0.30, 0.10, 0.4, (0.53, 1.07)),
    "rocks":     Terrain(4.2, 0.40, 2.5, 6.5, 3.5, True,
                         (0.30, 0.25), 0.40, 0.14, 2.0, (0.54, 0.83)),
}  # fmt: skip

# S1 / S2 of seed 001 §VI: the second gait lifts the body higher and strokes faster.
GAITS: dict[str, Gait] = {
    "gait_a": Gait(3.6, 6.0, (0.22, 0.42, 0.70, 0.76), 0.35, 13.0, 0.80, 0.30, 0.012),
    "gait_b": Gait(3.0, 10.0, (0.20, 0.42, 0.72, 0.77), 0.30, 21.0, 1.05, 0.50, 0.03),
}

SIM_HZ = 300.0  # internal simulation rate; camera and motors sample it
CAMERA_HZ = 30.0
MOTOR_HZ = 100.0
VOLTAGE_V = 7.2  # constant supply voltage of Eq. 7
BODY_M = 0.22  # rear contact → front support (and camera) distance
SPAN_M = 0.26  # distance between the left and right arm tips
LIFT_REF_DEG = 6.0
TOUCHDOWN_JITTER = 0.02  # RMS shift of a whole cycle's phases against its events, fraction
LEAD_S, TAIL_S = 0.3, 0.3  # robot standing still before the first and after the last cycle
START_M = (3.1, 3.3)  # range of the initial rear-contact → wall distance
MOTORS = ("shoulder_left", "shoulder_right", "elbow_left", "elbow_right")
T0_NS = 1_700_000_000 * 10**9
# per terrain × gait: (cycles, cycles per run); paper: ~200 cycles per terrain (seed 001 §IV)
SCALE_CYCLES = {"paper": (200, 10), "small": (2, 2)}


@dataclass(frozen=True)
class Motion:
    """The simulated body motion of one run, sampled at ``SIM_HZ`` (M samples)."""

    t_s: F64  # (M,) time since the start of the recording, s
    pitch: F64  # (M,) body pitch, nose up > 0, rad
    roll: F64  # (M,) body roll, left side up > 0, rad
    yaw: F64  # (M,) heading error of the visual servo, rad
    x_m: F64  # (M,) forward travel of the rear contact since the start, m
    z_m: F64  # (M,) height of the rear contact (sinkage < 0), m
    contact: F64  # (M,) arm-contact weight, 0 (no arm down) .. 1 (lifting / stroking)
    lift: F64  # (M,) commanded lift fraction, 0 .. 1
    slip: F64  # (M,) slip depth, 0 .. 1
    cycle_s: F64  # (n + 1,) cycle boundaries, s

    @property
    def duration_s(self) -> float:
        """Length of the recording: the last cycle boundary + ``TAIL_S``, s."""
        return float(self.cycle_s[-1]) + TAIL_S


def _smooth(u: F64) -> F64:
    """Quintic smoothstep of ``u`` clipped to [0, 1]."""
    v = np.clip(u, 0.0, 1.0)
    out: F64 = v * v * v * (v * (6.0 * v - 15.0) + 10.0)
    return out


def _keyframes(u: F64, knots: list[tuple[float, float]]) -> F64:
    """Piecewise-smoothstep curve through ``(u, value)`` knots, evaluated at ``u``."""
    out = np.full(u.shape, knots[0][1])
    for (ua, qa), (ub, qb) in itertools.pairwise(knots):
        inside = (u >= ua) & (u < ub)
        out[inside] = qa + (qb - qa) * _smooth((u[inside] - ua) / max(ub - ua, 1e-9))
    out[u >= knots[-1][0]] = knots[-1][1]
    return out


def surface(rng: np.random.Generator, terrain: Terrain, length_m: float) -> F64:
    """One random height profile (mm → m) on a 2 mm grid of ``length_m``: (K,) m."""
    dx = 0.002
    n = int(np.ceil(length_m / dx)) + 1
    size = terrain.correlation_cm / 100.0
    if terrain.lumpy:  # lumps of random height and random length around ``size``
        edges = np.cumsum(rng.uniform(0.5, 1.5, size=int(length_m / size) + 4) * size)
        heights = rng.standard_normal(len(edges) + 1)
        h = heights[np.searchsorted(edges, np.arange(n) * dx)]
        h = _smoothed(h, max(size / 8.0 / dx, 0.5))
    else:
        sigma = size / 2.0 / dx
        h = _smoothed(rng.standard_normal(n), sigma) / np.sqrt(np.sum(_gauss(sigma) ** 2))
    out: F64 = h * terrain.roughness_mm / 1000.0
    return out


def _gauss(sigma: float) -> F64:
    """Normalised Gaussian kernel of ``sigma`` samples, ±4 sigma."""
    r = max(int(4.0 * sigma + 0.5), 1)
    w = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    out: F64 = w / w.sum()
    return out


def _smoothed(x: F64, sigma: float) -> F64:
    """``x`` convolved with :func:`_gauss` (ends reflected), same length."""
    w = _gauss(sigma)
    r = len(w) // 2
    out: F64 = np.convolve(np.pad(x, r, mode="symmetric"), w, mode="valid")
    return out


def _causal(x: F64, h: F64) -> F64:
    """Causal convolution y[i] = Σ_k h[k] · x[i − k] (x = 0 before its start), by FFT."""
    size = 1 << (len(x) + len(h) - 2).bit_length()
    out: F64 = np.fft.irfft(np.fft.rfft(x, size) * np.fft.rfft(h, size), size)[: len(x)]
    return out


def _ground(profile: F64, x: F64) -> F64:
    """Height of ``profile`` (2 mm grid) at positions ``x`` m (linear interpolation)."""
    grid = np.arange(len(profile)) * 0.002
    out: F64 = np.interp(x, grid, profile)
    return out


def _ou(rng: np.random.Generator, n: int, sigma: float, tau_s: float) -> F64:
    """Ornstein-Uhlenbeck samples at ``SIM_HZ``: stationary RMS ``sigma``, time constant."""
    a = np.exp(-1.0 / (SIM_HZ * tau_s))
    noise = rng.standard_normal(n) * sigma * np.sqrt(1.0 - a * a)
    start = sigma * rng.standard_normal()
    powers = a ** np.arange(int(21.0 * tau_s * SIM_HZ) + 1)  # down to 1e-9
    out: F64 = (
        _causal(noise, powers) + start * a * powers[np.minimum(np.arange(n), len(powers) - 1)]
    )
    return out


def _body_mode(signal: F64, terrain: Terrain) -> F64:
    """``signal`` through the body-on-ground mode of ``terrain``, starting at rest.

    The mode is H(s) = w² / (s² + 2 ζ w s + w²) (0 < ζ < 1, unit DC gain), discretised
    step-invariantly at ``SIM_HZ``: its step response s(t) = 1 − e^(−ζwt) (cos w_d t +
    ζ / √(1 − ζ²) sin w_d t) sampled and differenced into an impulse response.
    """
    w, zeta = 2.0 * np.pi * terrain.natural_hz, terrain.damping
    wd = w * np.sqrt(1.0 - zeta * zeta)
    t = np.arange(int(21.0 / (zeta * w) * SIM_HZ) + 1) / SIM_HZ  # envelope down to 1e-9
    step = 1.0 - np.exp(-zeta * w * t) * (
        np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t)
    )
    out: F64 = signal[0] + _causal(signal - signal[0], np.diff(step, prepend=0.0))
    return out


def simulate_motion(
    terrain: Terrain, gait: Gait, n_cycles: int, rng: np.random.Generator, gait_index: int
) -> Motion:
    """The body motion of one run of ``n_cycles`` gait cycles (see the module docstring)."""
    periods = gait.period_s * (1.0 + 0.015 * rng.standard_normal(n_cycles))
    bounds = LEAD_S + np.concatenate([[0.0], np.cumsum(periods)])
    m = int(np.ceil((bounds[-1] + TAIL_S) * SIM_HZ)) + 3
    t = np.arange(m) / SIM_HZ
    lift, lift_rad, contact, slip, x = (np.zeros(m) for _ in range(5))
    run_gain = 1.0 + 0.04 * rng.standard_normal()  # battery, patch compaction
    stride, x_done = gait.stride_cm / 100.0 * (1.0 - terrain.slip[gait_index]), 0.0
    for k in range(n_cycles):
        sel = (t >= bounds[k]) & (t < bounds[k + 1])
        u = (t[sel] - bounds[k]) / periods[k]
        shift = TOUCHDOWN_JITTER * rng.standard_normal()  # where the arm tips meet the ground
        ends = np.add(gait.phases, gait.jitter * rng.standard_normal(4) + shift)
        p1, p2, p3, p4 = np.sort(np.clip(ends, 0.05, 0.95))
        target = np.radians(gait.lift_deg) * run_gain
        spread = terrain.variability * np.sqrt(gait.lift_deg / LIFT_REF_DEG)  # higher lift, more
        target *= max(1.0 + spread * rng.standard_normal(), 0.3)
        sink = terrain.compliance_mm / 1000.0 * (target / np.radians(LIFT_REF_DEG))
        sink *= max(1.0 + 0.3 * rng.standard_normal(), 0.2)
        raised = BODY_M * np.sin(target)
        amp = float(np.arcsin(max(raised - sink, 0.1 * raised) / BODY_M))
        onset = p1 + 0.7 * sink / (raised + sink) * (p2 - p1)
        shape = _keyframes(u, [(onset, 0.0), (p2, 1.0), (p3, 1.0 - gait.stroke_sag), (p4, 0.0)])
        lift[sel], lift_rad[sel] = shape, shape * amp
        contact[sel] = _keyframes(u, [(p1, 0.0), (p1 + 0.3 * (p2 - p1), 1.0), (p3, 1.0), (p4, 0.0)])
        advance = stride * max(1.0 + 0.5 * terrain.variability * rng.standard_normal(), 0.1)
        x[sel] = x_done + advance * _keyframes(u, [(p2, 0.0), (p3, 0.9), (p4, 1.0)])
        x_done += advance
        for t_slip in rng.uniform(0.5 * (p1 + p2), p3, size=rng.poisson(terrain.slip_rate)):
            dt, depth = np.maximum((u - t_slip) * periods[k], 0.0), rng.uniform(0.2, 0.6)
            slip[sel] += depth * (np.exp(-dt / 0.25) - np.exp(-dt / 0.04))  # fall 40 ms, regrip
    x[t >= bounds[-1]] = x_done
    length = x_done + BODY_M + 0.2
    rear, left, right = (surface(rng, terrain, length) for _ in range(3))
    ground = (_ground(rear, x + BODY_M) - _ground(rear, x)) / BODY_M
    ground_roll = (_ground(left, x + BODY_M) - _ground(right, x + BODY_M)) / SPAN_M
    slip = np.clip(slip, 0.0, 0.95)
    pitch = _body_mode(lift_rad * (1.0 - slip) + ground, terrain)
    free = _ou(rng, m, np.radians(terrain.free_roll_deg), 0.6) * (1.0 - contact)
    roll = _body_mode(ground_roll + free, terrain) + 0.002 * rng.standard_normal()
    yaw = _ou(rng, m, np.radians(0.6), 1.5)
    z = -terrain.compliance_mm / 1000.0 * 0.4 * _body_mode(contact, terrain)
    return Motion(t, pitch, roll, yaw, x, z, contact, lift, slip, bounds)


def motor_states(
    motion: Motion, terrain: Terrain, gait: Gait, rng: np.random.Generator, gait_index: int
) -> tuple[F64, F64, F64]:
    """Motor angle (rad), velocity (rad/s) and current (A) at ``MOTOR_HZ``: each (N, 4)."""
    t, bounds = motion.t_s, motion.cycle_s
    q = np.zeros((len(t), 4))
    sweep, press = gait.sweep_rad, gait.press_rad
    p1, p2, p3, p4 = gait.phases
    shoulder = [(0.0, -sweep), (p1, sweep), (p2, sweep - press), (p3, -sweep), (1.0, -sweep)]
    elbow = [(0.0, 1.1), (0.6 * p1, 1.1), (p1, 0.35), (p3, 0.35), (p4, 0.9), (1.0, 1.1)]
    load = np.zeros(len(t))
    for k in range(len(bounds) - 1):
        sel = (t >= bounds[k]) & (t < bounds[k + 1])
        u = (t[sel] - bounds[k]) / (bounds[k + 1] - bounds[k])
        lag = 0.02 / (bounds[k + 1] - bounds[k])  # the right arm trails by 20 ms
        q[sel, 0], q[sel, 1] = _keyframes(u, shoulder), _keyframes(u - lag, shoulder)
        q[sel, 2], q[sel, 3] = _keyframes(u, elbow), _keyframes(u - lag, elbow)
        load[sel] = max(1.0 + 0.5 * terrain.variability * rng.standard_normal(), 0.2)
    q[(t < bounds[0]) | (t >= bounds[-1])] = [-sweep, -sweep, 1.1, 1.1]  # standing still
    q[:, [1, 3]] += 0.01 * rng.standard_normal(2)  # assembly offsets of the right arm
    qd = np.asarray(np.gradient(q, 1.0 / SIM_HZ, axis=0), dtype=np.float64)
    full = terrain.stroke_current_a[gait_index]
    stroke = motion.contact * full * (0.5 + 0.5 * motion.lift) * load * (1.0 - 0.7 * motion.slip)
    effort: F64 = np.empty_like(q)
    effort[:, :2] = 0.05 + 0.06 * np.abs(qd[:, :2]) + stroke[:, None]
    effort[:, 2:] = 0.03 + 0.04 * np.abs(qd[:, 2:]) + 0.1 * motion.contact[:, None]
    step = round(SIM_HZ / MOTOR_HZ)
    n = int(motion.duration_s * MOTOR_HZ) + 1
    effort = effort[: n * step : step] + 0.03 * rng.standard_normal((n, 4))
    effort = np.asarray(np.round(np.clip(effort, 0.0, None), 3), dtype=np.float64)  # 1 mA
    counts = 4096 / (2 * np.pi)  # 12-bit encoders
    position = np.round(q[: n * step : step] * counts) / counts
    return position, qd[: n * step : step] + 0.01 * rng.standard_normal((n, 4)), effort


def _cycle_events(bounds: F64, t0_ns: int) -> Stream:
    n = len(bounds) - 1
    t_ns = t0_ns + np.round(np.repeat(bounds, 2)[1:-1] * 1e9).astype(np.int64)
    events = [e for k in range(n) for e in ("cycle_start", "cycle_end")]
    index = np.repeat(np.arange(n), 2)
    order = np.lexsort((np.tile([1, 0], n), t_ns))  # cycle_end k before cycle_start k + 1
    return Stream("/gait/events", "gait_event", t_ns[order],
                  {"event": [events[i] for i in order], "index": index[order],
                   "leg": np.full(2 * n, -1)}, "base")  # fmt: skip


def _rngs(seed: int, terrain: str, gait: str, run: int) -> list[np.random.Generator]:
    """Independent motion, scene, image-noise and motor generators of one run."""
    key = [seed, list(TERRAINS).index(terrain), list(GAITS).index(gait), run]
    return [np.random.default_rng(s) for s in np.random.SeedSequence(key).spawn(4)]


def run_motion(seed: int, terrain: str, gait: str, run: int, n_cycles: int) -> Motion:
    """The true motion of a run alone (what :func:`run_recording` renders), no images."""
    gi = list(GAITS).index(gait)
    rng = _rngs(seed, terrain, gait, run)[0]
    return simulate_motion(TERRAINS[terrain], GAITS[gait], n_cycles, rng, gi)


def run_scene(seed: int, terrain: str, gait: str, run: int) -> cam.Scene:
    """The wall and markers a run's camera sees."""
    rng = _rngs(seed, terrain, gait, run)[1]
    return cam.scene_for_run(rng, float(rng.uniform(*START_M)))


def run_recording(
    seed: int, scale: str, terrain_name: str, gait_name: str, run: int, n_cycles: int | None = None
) -> tuple[SynthRecording, Motion]:
    """One run's recording and its true motion (the truth is for tests and calibration);
    ``n_cycles`` gait cycles (default: the scale's cycles per run)."""
    ti, gi = list(TERRAINS).index(terrain_name), list(GAITS).index(gait_name)
    terrain, gait = TERRAINS[terrain_name], GAITS[gait_name]
    n_cycles = SCALE_CYCLES[scale][1] if n_cycles is None else n_cycles
    motion_rng, _, camera_rng, motor_rng = _rngs(seed, terrain_name, gait_name, run)
    motion = simulate_motion(terrain, gait, n_cycles, motion_rng, gi)
    spec = cam.CAMERAS[scale]
    scene = run_scene(seed, terrain_name, gait_name, run)
    n_frames = int(motion.duration_s * CAMERA_HZ) + 1
    step = round(SIM_HZ / CAMERA_HZ)
    idx = np.arange(n_frames)[:, None] * step + np.arange(spec.exposure_samples)[None, :]
    frames = cam.render(spec, scene, cam.body_poses(
        motion.pitch[idx], motion.roll[idx], motion.yaw[idx], motion.x_m[idx], motion.z_m[idx],
        BODY_M), camera_rng)  # fmt: skip
    position, velocity, effort = motor_states(motion, terrain, gait, motor_rng, gi)
    record = (ti * len(GAITS) + gi) * 1000 + run
    t0 = T0_NS + record * 3600 * 10**9
    t_cam = stamps(t0, n_frames, CAMERA_HZ)
    streams = [
        Stream("/camera/image", "image", t_cam, {"encoding": "mono8", "data": frames}, "camera"),
        Stream("/camera/camera_info", "camera_info", t_cam[:1], cam.camera_info(spec), "camera"),
        _cycle_events(motion.cycle_s, t0),
        Stream("/motors", "joint_state", stamps(t0, len(position), MOTOR_HZ),
               {"name": list(MOTORS), "position": position, "velocity": velocity,
                "effort": effort}, "base"),
    ]  # fmt: skip
    params: dict[str, float | str] = {
        "gait": gait_name,
        "voltage_v": VOLTAGE_V,
        "distance_cm": round(float(motion.x_m[-1]) * 100.0, 3),
        "duration_s": round(motion.duration_s, 6),
        "cycles": float(n_cycles),
        "period_s": gait.period_s,
    }
    name = f"{terrain_name}_{gait_name}_run{run:02d}"
    return SynthRecording(name, terrain_name, streams, None, name, params), motion


def generate(
    seed: int, scale: str, *, cycles_per_run: int | None = None, runs: int | None = None
) -> Iterator[SynthRecording]:
    """Every run of the preset: terrains × gaits × runs (paper: 200 cycles per pair).

    ``cycles_per_run`` / ``runs`` (per terrain and gait) override the scale's, e.g. small
    images with 9-cycle runs for multi-cycle decisions held out by run.
    """
    for task in tasks(seed, scale, cycles_per_run=cycles_per_run, runs=runs):
        yield record(*task)


def tasks(
    seed: int, scale: str, *, cycles_per_run: int | None = None, runs: int | None = None
) -> list[tuple[int, str, str, str, int, int]]:
    """One task per run (terrains × gaits × runs): :func:`record` makes its recording."""
    cycles, per_run = SCALE_CYCLES[scale]
    per_run = per_run if cycles_per_run is None else cycles_per_run
    n_runs = cycles // SCALE_CYCLES[scale][1] if runs is None else runs
    return [(seed, scale, terrain, gait, run, per_run)
            for terrain in TERRAINS for gait in GAITS for run in range(n_runs)]  # fmt: skip


def record(
    seed: int, scale: str, terrain: str, gait: str, run: int, per_run: int
) -> SynthRecording:
    """One run's recording (independent of the others)."""
    return run_recording(seed, scale, terrain, gait, run, per_run)[0]
