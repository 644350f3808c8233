"""Preset ``gait-grid`` (seed 000 §5, Walas 2015): the gait-speed grid over 12 terrains.

One recording per trial: the hexapod walks 3 wave-gait cycles (18 steps, one leg per step)
on one terrain with leg-lifting speed ``v_lift`` (phase 1) and leg-lowering speed
``v_down`` (phase 3), both fractions of the servo maximum :data:`OMEGA_MAX` = 2.38 rad/s;
protraction and body shift (phases 2 and 4) run at 0.8. Recorded: the Xsens AHRS as an
``imu`` stream (``/ahrs/imu``, 100 Hz, frame ``ahrs``) and ``gait_event`` markers
(``/gait/events``: ``cycle_start`` with index = cycle and leg = -1, ``step_start`` /
``step_end`` with index = step and leg = the swinging leg). The robot stands still for
:data:`STAND_S` before the first and after the last step.

AHRS model. Reading = Rᵀ(a_body + [0, 0, g]) + [b_x, b_y, 0] + noise with g = a_b[2] and
R the body attitude: standing level it reads the paper's static bias
a_b = [0.0616, 0.0303, 9.8217] m/s², whose third value *is* gravity as the sensor measures
it (§5.1: "the gravitational acceleration measured with our sensor").

Vertical vibration (the quantity behind Eq. 9). The std of a_z over the walking part
(first ``step_start`` to last ``step_end``) follows each terrain's :class:`Vibration`:
``sigma0 + rise·(v_down − 0.2) + bounce·max(0, v_down − knee)``, times a lift gain
(0.8 at v_lift 0.5, 1.0 at 0.8); slower lifting moves the knee up by 0.1. The knee is where
a compliant or thin top layer stops absorbing the foot impact and the body bounces. The
signal is the sum of a small heave per step, sensor noise, and at every touchdown the
terrain's damped ringing (``f_n``, ``zeta``), its amplitude solved so that the expected
std matches the response, with ±6 % step-to-step jitter.

Eq. 9, Performance(v) = (1 − v + Std_z_norm)/2 with Std_z min–max normalised over all
trials of a lift speed, is then minimised at the knee (a step 0.1 faster costs 0.05 in
(1 − v)/2 and gains ``bounce``-driven std), or at 0.8 where the response stays gentle
(``rise`` < the normalising range, so each step 0.1 adds less than 0.1 to Std_z_norm).
Groups this gives (§5.2 says only: two groups {0.8, 0.7} at v_lift 0.5, three {0.8, 0.7,
0.6} at 0.8; the supervisor's events ag, roc, pcv, grt, wd, nt (Eq. 12) name five terrains
besides "neutral", listed out of class order, read here as {ag, roc, pcv} then {grt, wd}):

- v_lift 0.8: 0.6 grit, wooden_boards; 0.7 artificial_grass, rocks, pvc_tiles; 0.8 the
  seven neutral ones (pebbles, sand, rubber tiles, concrete, ceramic, carpet);
- v_lift 0.5: 0.7 grit, wooden_boards; 0.8 all others (each knee one step later).

Slip (cm lost per step, rising with v_down, jumping past the knee) sets ``distance_cm``
and, with the step time, the speed of a trial (seed 000 Tables 5-6).
Randomness: ``default_rng([seed, terrain index, 10·v_lift, 10·v_down, trial])``.
Pure numpy; no file I/O.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from terrainctl.core.terrains import ABBREV, TERRAINS
from terrainctl.synthetic.streams import Stream, SynthRecording, stamps

RATE_HZ = 100.0  # AHRS output rate
OMEGA_MAX = 2.38  # rad/s, HSR-5990TG maximum speed (§5.1)
A_B = (0.0616, 0.0303, 9.8217)  # m/s², static AHRS reading on the lab floor (§5.1)
ACC_NOISE = 0.02  # m/s², accelerometer white noise (std per sample)
GYRO_NOISE = 0.003  # rad/s, gyro white noise (std per sample)
STAND_S = 0.5  # s standing still before the first and after the last step
STEP_ADVANCE_CM = 4.0  # body advance per step without slip
THETA_LIFT = 0.5  # rad, femur sweep of phases 1 and 3
THETA_SWING = 0.45  # rad, coxa sweep of phase 2
THETA_BODY = 0.6  # rad, coxa sweep of phase 4 (body shift, all legs)
SETTLE_S = 0.1  # s, servo settling after touchdown
PHASE_SPEED = 0.8  # fraction of OMEGA_MAX for phases 2 and 4 (§5.1)
JITTER = 0.06  # relative std of the impact amplitude from step to step
SLIP_JITTER = 0.10  # relative std of the slip from step to step
HEAVE_M = 0.002  # m, body sag while a leg is in the air
SWAY_M = 0.003  # m, lateral shift away from the swinging leg
ROLL_RAD, PITCH_RAD = 0.010, 0.007  # body tilt toward the swinging leg
# legs: 0-2 left front/middle/rear, 3-5 right; wave gait runs rear to front, left then right
WAVE_ORDER = (2, 1, 0, 5, 4, 3)
SIDE = (1.0, 1.0, 1.0, -1.0, -1.0, -1.0)  # +1 = left (y points left)
FORE = (1.0, 0.0, -1.0, 1.0, 0.0, -1.0)  # +1 = front
T0_NS = 1_400_000_000 * 10**9  # first trial's start; trial k starts k minutes later
NO_KNEE = 9.0  # knee beyond any speed: no bounce onset


@dataclass(frozen=True)
class Vibration:
    """How one terrain shakes the body and lets the feet slip (see the module docstring)."""

    sigma0: float  # m/s², std(a_z) while walking at v_down 0.2, v_lift 0.8
    rise: float  # m/s² per unit v_down, gentle growth (below the knee)
    knee: float  # v_down of bounce onset at v_lift 0.8 (NO_KNEE: none)
    bounce: float  # m/s² per unit v_down above the knee
    f_n: float  # Hz, natural frequency of the touchdown ringing
    zeta: float  # damping ratio of the touchdown ringing
    slip0: float  # cm lost per step at v_down 0.2
    slip_rise: float  # cm per step per unit v_down
    slip_bounce: float  # cm per step per unit v_down above the knee


V = Vibration
# fmt: off
VIBRATION: dict[str, Vibration] = {
    #                      sigma0 rise  knee    bounce f_n  zeta  slip0 s_rise s_bounce
    "artificial_grass":   V(0.38, 0.35, 0.7,     7.0,  9.0, 0.40, 0.25, 1.0, 5.0),
    "grit":               V(0.50, 0.45, 0.6,     7.0, 14.0, 0.30, 0.30, 1.1, 5.0),
    "pebbles":            V(0.60, 0.30, NO_KNEE, 0.0, 11.0, 0.45, 0.40, 2.0, 0.0),
    "sand":               V(0.42, 0.02, NO_KNEE, 0.0,  5.0, 0.70, 0.50, 2.0, 0.0),
    "green_rubber_tiles": V(0.32, 0.40, NO_KNEE, 0.0, 12.0, 0.35, 0.08, 0.8, 0.0),
    "concrete_ground":    V(0.24, 0.60, NO_KNEE, 0.0, 24.0, 0.12, 0.05, 0.8, 0.0),
    "black_rubber_tiles": V(0.33, 0.40, NO_KNEE, 0.0, 12.0, 0.35, 0.08, 0.8, 0.0),
    "wooden_boards":      V(0.45, 0.50, 0.6,     7.0, 16.0, 0.10, 0.12, 0.8, 5.0),
    "rocks":              V(0.85, 0.45, 0.7,     7.0, 18.0, 0.25, 0.35, 1.2, 7.0),
    "pvc_tiles":          V(0.36, 0.55, 0.7,     7.0, 20.0, 0.18, 0.15, 0.9, 4.0),
    "ceramic_tiles":      V(0.30, 0.55, NO_KNEE, 0.0, 28.0, 0.12, 0.20, 1.6, 0.0),
    "carpet_tiles":       V(0.28, 0.25, NO_KNEE, 0.0,  8.0, 0.50, 0.15, 0.8, 0.0),
}
# fmt: on

V_LIFTS = (0.5, 0.8)
V_DOWNS = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8)
SMALL_TERRAINS = ("sand", "concrete_ground", "rocks", "wooden_boards")


@dataclass(frozen=True)
class TrialSpec:
    """One planned trial (one recording)."""

    terrain: str
    v_lift: float  # fraction of OMEGA_MAX, phase 1
    v_down: float  # fraction of OMEGA_MAX, phase 3
    trial: int  # repetition within the (terrain, v_lift, v_down) cell
    steps: int  # steps walked (6 per gait cycle)

    @property
    def name(self) -> str:
        """File stem, e.g. ``sand_vl05_vd02_t0``."""
        vl, vd = round(10 * self.v_lift), round(10 * self.v_down)
        return f"{self.terrain}_vl{vl:02d}_vd{vd:02d}_t{self.trial}"

    @property
    def group(self) -> str:
        """The Eq. 9 curve the trial is a point of: terrain and lift speed."""
        return f"{self.terrain}-vl{self.v_lift}"


def plan(scale: str) -> list[TrialSpec]:
    """Every trial of ``scale`` in generation order (terrain, v_lift, v_down, trial).

    ``paper``: 12 terrains × 2 lift × 7 lowering speeds × 1 trial (§5.1 names no
    repetitions) of 18 steps = 168 trials; ``small``: 4 terrains × 2 × {0.2, 0.5, 0.8} × 1
    of 3 steps (half a gait cycle, to stay small) = 24 trials.
    """
    terrains: tuple[str, ...]
    downs: tuple[float, ...]
    if scale == "paper":
        terrains, downs, steps = TERRAINS, V_DOWNS, 18
    elif scale == "small":
        terrains, downs, steps = SMALL_TERRAINS, (0.2, 0.5, 0.8), 3
    else:
        msg = f"unknown scale {scale!r} (small or paper)"
        raise ValueError(msg)
    return [TrialSpec(t, vl, vd, 0, steps) for t in terrains for vl in V_LIFTS for vd in downs]


def _lift_gain(v_lift: float) -> float:
    """Scale of the whole vibration response with lifting speed (0.8 at 0.5, 1.0 at 0.8)."""
    return 0.8 + 0.2 * (v_lift - 0.5) / 0.3


def _knee(vib: Vibration, v_lift: float) -> float:
    """Bounce onset: 0.1 later at v_lift 0.5 than at 0.8 (slower lift, calmer leg)."""
    return vib.knee + 0.1 * (0.8 - v_lift) / 0.3


def response_std(terrain: str, v_lift: float, v_down: float) -> float:
    """Expected std of a_z over the walking part of a trial, m/s² (noise-free model)."""
    vib = VIBRATION[terrain]
    hinge = max(0.0, v_down - _knee(vib, v_lift))
    return _lift_gain(v_lift) * (vib.sigma0 + vib.rise * (v_down - 0.2) + vib.bounce * hinge)


def slip_cm(terrain: str, v_lift: float, v_down: float) -> float:
    """Expected distance lost per step, cm (faster lowering: more slip; bounce: much more)."""
    vib = VIBRATION[terrain]
    hinge = max(0.0, v_down - _knee(vib, v_lift))
    return vib.slip0 + vib.slip_rise * (v_down - 0.2) + vib.slip_bounce * hinge


def phase_durations(v_lift: float, v_down: float) -> tuple[float, float, float, float, float]:
    """Seconds of lift, protraction, lowering, settling and body shift of one step."""
    w = OMEGA_MAX
    return (THETA_LIFT / (v_lift * w), THETA_SWING / (PHASE_SPEED * w),
            THETA_LIFT / (v_down * w), SETTLE_S, THETA_BODY / (PHASE_SPEED * w))  # fmt: skip


def _bump_acc(tau: NDArray[np.float64], length: float, amp: float) -> NDArray[np.float64]:
    """Acceleration of x(τ) = amp·(1 − cos 2πτ)/2 over ``length`` s, τ ∈ [0, 1]; zero outside."""
    inside = (tau >= 0.0) & (tau <= 1.0)
    acc = amp * 2.0 * np.pi**2 / length**2 * np.cos(2.0 * np.pi * tau)
    return np.where(inside, acc, 0.0)


def _bump(tau: NDArray[np.float64], amp: float) -> NDArray[np.float64]:
    inside = (tau >= 0.0) & (tau <= 1.0)
    return np.where(inside, amp * 0.5 * (1.0 - np.cos(2.0 * np.pi * tau)), 0.0)


def _min_jerk_acc(tau: NDArray[np.float64], length: float, dist: float) -> NDArray[np.float64]:
    """Acceleration of a minimum-jerk move of ``dist`` m over ``length`` s; zero outside."""
    inside = (tau >= 0.0) & (tau <= 1.0)
    acc = dist / length**2 * (60.0 * tau - 180.0 * tau**2 + 120.0 * tau**3)
    return np.where(inside, acc, 0.0)


def _ringing(t: NDArray[np.float64], t_hit: float, vib: Vibration) -> NDArray[np.float64]:
    """Unit damped ringing exp(−ζωτ)·sin(ω_d τ) started at ``t_hit`` (zero before)."""
    tau = np.maximum(t - t_hit, 0.0)
    omega = 2.0 * np.pi * vib.f_n
    omega_d = omega * np.sqrt(1.0 - vib.zeta**2)
    return np.where(t >= t_hit, np.exp(-vib.zeta * omega * tau) * np.sin(omega_d * tau), 0.0)


def _quaternion(roll: NDArray[np.float64], pitch: NDArray[np.float64],
                yaw: NDArray[np.float64]) -> NDArray[np.float64]:  # fmt: skip
    """(N, 4) xyzw quaternions of Z-Y-X Euler angles (rad)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.stack([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy], axis=1)  # fmt: skip


@dataclass(frozen=True)
class Trial:
    """One simulated trial: AHRS samples, events and what was travelled."""

    t_s: NDArray[np.float64]  # (N,) s from the trial's start, at RATE_HZ
    accel: NDArray[np.float64]  # (N, 3) m/s², AHRS reading (specific force + bias)
    gyro: NDArray[np.float64]  # (N, 3) rad/s
    quat: NDArray[np.float64]  # (N, 4) xyzw
    events: list[tuple[float, str, int, int]]  # (time s, event, index, leg), in time order
    walk: tuple[int, int]  # sample range [first step_start, last step_end)
    distance_cm: float  # body advance over the trial
    duration_s: float  # walking time, first step_start to last step_end


def simulate(spec: TrialSpec, seed: int) -> Trial:
    """Simulate one trial; deterministic in (seed, spec)."""
    vib = VIBRATION[spec.terrain]
    key = [seed, TERRAINS.index(spec.terrain), round(10 * spec.v_lift),
           round(10 * spec.v_down), spec.trial]  # fmt: skip
    rng = np.random.default_rng(key)
    t1, t2, t3, t4s, t5 = phase_durations(spec.v_lift, spec.v_down)
    swing, step_s = t1 + t2 + t3, t1 + t2 + t3 + t4s + t5
    walk_s = spec.steps * step_s
    n = round((2 * STAND_S + walk_s) * RATE_HZ) + 1
    t = np.arange(n) / RATE_HZ
    bounds = STAND_S + step_s * np.arange(spec.steps + 1)  # step starts, then the last end
    starts = bounds[:-1]
    walk = (int(np.ceil(STAND_S * RATE_HZ - 1e-9)), int(np.ceil((STAND_S + walk_s) * RATE_HZ)))
    slip = slip_cm(spec.terrain, spec.v_lift, spec.v_down)
    slips = np.clip(slip * (1.0 + SLIP_JITTER * rng.standard_normal(spec.steps)), 0.0,
                    STEP_ADVANCE_CM)  # fmt: skip
    advance = (STEP_ADVANCE_CM - slips) / 100.0  # m per step
    heave, surge, sway = np.zeros(n), np.zeros(n), np.zeros(n)
    roll, pitch = np.zeros(n), np.zeros(n)
    legs = [WAVE_ORDER[k % 6] for k in range(spec.steps)]
    rings = []
    for k, (s, leg) in enumerate(zip(starts, legs, strict=True)):
        tau = (t - s) / swing
        heave -= _bump_acc(tau, swing, HEAVE_M)
        sway -= _bump_acc(tau, swing, SIDE[leg] * SWAY_M)
        roll -= _bump(tau, SIDE[leg] * ROLL_RAD)  # roll > 0: left side up
        pitch += _bump(tau, FORE[leg] * PITCH_RAD)  # pitch > 0: nose down
        surge += _min_jerk_acc((t - s - swing - t4s) / t5, t5, float(advance[k]))
        rings.append(_ringing(t, s + swing, vib))
    unit = np.sum(rings, axis=0)  # touchdown ringing, all amplitudes 1
    a, b = walk
    noise = rng.standard_normal((n, 3)) * ACC_NOISE
    target = response_std(spec.terrain, spec.v_lift, spec.v_down)
    floor2 = np.var(heave[a:b]) + ACC_NOISE**2
    amp = np.sqrt(max(target**2 - floor2, 0.0) / (np.var(unit[a:b]) * (1.0 + JITTER**2)))
    gains = amp * (1.0 + JITTER * rng.standard_normal(spec.steps))
    ring = np.sum([g * r for g, r in zip(gains, rings, strict=True)], axis=0)
    side = np.array([SIDE[leg] for leg in legs])
    # the ringing couples into x (foot strike, backwards) and y (toward the placed foot)
    ring_y = np.sum([g * c * r for g, c, r in zip(gains, 0.6 * side, rings, strict=True)], axis=0)
    roll = roll + 0.0015 * ring_y
    pitch = pitch + 0.001 * ring
    yaw = np.cumsum(rng.standard_normal(n)) * 2e-4 * np.sqrt(1.0 / RATE_HZ)
    body = np.stack([surge - 0.25 * ring, sway + ring_y, heave + ring], axis=1)
    g = A_B[2]
    # Rᵀ·[0, 0, g] for Z-Y-X angles: gravity seen in the tilted sensor frame
    grav = g * np.stack([-np.sin(pitch), np.sin(roll) * np.cos(pitch),
                         np.cos(roll) * np.cos(pitch)], axis=1)  # fmt: skip
    accel = body + grav + np.array([A_B[0], A_B[1], 0.0]) + noise
    rates = np.stack([np.gradient(x, 1.0 / RATE_HZ) for x in (roll, pitch, yaw)], axis=1)
    gyro = rates + rng.standard_normal((n, 3)) * GYRO_NOISE
    events: list[tuple[float, str, int, int]] = []
    for k, (s, leg) in enumerate(zip(starts, legs, strict=True)):
        if k % 6 == 0:
            events.append((float(s), "cycle_start", k // 6, -1))
        events.append((float(s), "step_start", k, leg))
        events.append((float(bounds[k + 1]), "step_end", k, leg))
    return Trial(t, accel, gyro, _quaternion(roll, pitch, yaw), events, walk,
                 float(advance.sum() * 100.0), float(walk_s))  # fmt: skip


def tasks(seed: int, scale: str) -> list[tuple[int, int, TrialSpec]]:
    """One task per trial of :func:`plan` (``scale``): :func:`record` makes its recording."""
    return [(seed, k, spec) for k, spec in enumerate(plan(scale))]


def record(seed: int, k: int, spec: TrialSpec) -> SynthRecording:
    """Trial ``k`` of the plan as a recording, label = terrain (independent of the others)."""
    trial = simulate(spec, seed)
    t0 = T0_NS + k * 60 * 10**9
    imu = Stream("/ahrs/imu", "imu", stamps(t0, len(trial.t_s), RATE_HZ),
                 {"orientation": trial.quat, "angular_velocity": trial.gyro,
                  "linear_acceleration": trial.accel}, "ahrs")  # fmt: skip
    ev_t = np.array([t0 + round(e[0] * 1e9) for e in trial.events], dtype=np.int64)
    gait = Stream("/gait/events", "gait_event", ev_t,
                  {"event": [e[1] for e in trial.events],
                   "index": np.array([e[2] for e in trial.events], dtype=np.int64),
                   "leg": np.array([e[3] for e in trial.events], dtype=np.int64)})  # fmt: skip
    params: dict[str, float | str] = {
        "v_lift": spec.v_lift, "v_down": spec.v_down, "trial": spec.trial,
        "steps": spec.steps, "terrain_abbrev": ABBREV[spec.terrain],
        "distance_cm": round(trial.distance_cm, 3), "duration_s": round(trial.duration_s, 3),
    }  # fmt: skip
    return SynthRecording(spec.name, spec.terrain, [imu, gait], None, spec.group, params)


def generate(seed: int, scale: str) -> Iterator[SynthRecording]:
    """Yield one recording per trial of :func:`plan` (``scale``), label = terrain."""
    for task in tasks(seed, scale):
        yield record(*task)
