"""Foot force/torque model of preset ``walas12`` (seed 000 §3.2: ATI Mini-45 on the foot tip).

One run = the instrumented leg of a hexapod walking straight over one terrain sample in a
wave gait at ~2 cm/s, recorded at 200 Hz with exactly :data:`SAMPLES_PER_STEP` = 400 samples
(2 s) per step. Each step is a swing (foot in the air: the sensor reads its bias, a slow
thermal drift and noise) followed by a stance, simulated at 1 kHz and block-averaged to
200 Hz (the transducer's anti-alias filter):

- normal: the foot (effective mass :data:`FOOT_MASS_KG`) arrives at the lowering speed and
  hits a Kelvin-Voigt ground (the terrain's ``stiffness`` / ``damping``, unilateral); the
  position-controlled leg keeps lowering through its own compliance until it carries its
  share of the body weight (the run's leg load ≈ :data:`LEG_LOAD_N`, modulated as the other
  legs swing); loose or compliant ground yields plastically (sinkage with hardening);
- bounce: the body rings on the stance legs (leg and ground springs in series) after each
  load hand-over, harder, longer and at a higher pitch on stiff ground;
- tangential: the leg drags the stuck foot (kinematic mismatch of the stance leg); elastic
  stick-slip against static / kinetic friction on fixed ground, plastic yielding with a
  granular fluctuation of the friction limit on loose ground;
- roughness: foothold height (touchdown earlier or later), facet tilt (force direction and
  contact point on the hemispherical tip) and Poisson events: asperity bumps on fixed
  ground, grains or stones giving way on loose ground;
- sensor: the ground's reaction on the foot and its torque r × F about the sensor origin,
  in the tilted, sweeping tibia frame ``foot_tip`` (z up the tibia, x forward, so stance
  Fz > 0 and the propulsive friction Fx > 0), plus per-run bias, drift and Mini-45-like
  noise.

Randomness comes only from ``numpy.random.default_rng([seed, terrain index, run, salt])``.
Pure numpy; no file I/O. The spreads (:data:`RUN_SPREAD`, :data:`STEP_SPREAD`, the table's
``spread``) are calibrated with ``benchmarks/calibrate_walas12_tactile.py`` so that the
paper's F/T features and an RBF SVM, cross-validated by run, land near its Table 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from terrainctl.core.terrains import TERRAINS
from terrainctl.synthetic.streams import Stream, stamps

RATE_HZ = 200.0  # F/T sampling rate (paper: 200 Hz)
SAMPLES_PER_STEP = 400  # paper: 400 samples per robot step
SUBSTEPS = 5  # internal 1 kHz simulation, block-averaged to 200 Hz
LEG = 0  # the instrumented leg
TOPIC_FT, FRAME_FT, TOPIC_EVENTS = "/foot/ft", "foot_tip", "/gait/events"
SALT = 0x7AC7  # tactile stream of the rng seed sequence (other modalities use other salts)

LEG_LOAD_N = 12.0  # N, mean stance load of the instrumented leg (≈ 1/3.5 of Messor's weight)
FOOT_MASS_KG = 0.2  # kg, effective mass of tibia + sensor + tip moving with the foot
LEG_STIFFNESS = 6000.0  # N/m, servo / gear compliance of the leg along its axis
LEG_SHEAR_STIFFNESS = 2000.0  # N/m, lateral compliance of the leg at the tip
BODY_MASS_KG = 4.5  # kg, Messor's body
STANCE_LEGS = 5  # legs on the ground in a wave gait
SERVO_ZETA = 0.06  # 1, damping ratio the leg servos add to the body's vertical mode
BOUNCE_N = 2.5  # N, this leg's share of the body ring after a sharp hand-over
V_DOWN = 0.08  # m/s, foot speed when lowering (~0.35 of 2.38 rad/s on a 0.1 m lever)
SWING_S = 0.55  # s, nominal swing (lift, protraction, lowering) before touchdown
UNLOAD_S = 0.18  # s, load hand-over at the end of the stance
DRAG_SPEED = 0.004  # m/s, tangential drag of the stuck foot (leg kinematic mismatch)
SWEEP_RAD = 0.2  # rad, tibia pitch change over a stance (the leg sweeps back)
TIBIA_PITCH = 0.12  # rad, mean tilt of the sensor axis from vertical at mid-stance
GRAIN_TAU_S = 0.03  # s, correlation time of the granular friction fluctuation
TIP_RADIUS = 0.011  # m, hemispherical foot tip
TIP_CENTRE = 0.03  # m, tip-sphere centre below the sensor origin
NOISE = (0.05, 0.05, 0.07, 0.0008, 0.0008, 0.0005)  # N, N, N, N·m ×3: Mini-45-like noise std
# run-to-run variation (log-std or std, units of the quantity; rad for angles)
RUN_SPREAD = {"load": 0.03, "v_down": 0.055, "tilt": 0.012, "drag_dir": 0.16, "load_mod": 0.025}
# step-to-step variation: touchdown s, drag direction rad, scuff m, bounce log-std
STEP_SPREAD = {"touchdown": 0.0055, "drag_dir": 0.16, "scuff": 0.00055, "bounce": 0.055}
BIAS = (0.4, 0.4, 0.8, 0.01, 0.01, 0.005)  # per-run offset std, same units
DRIFT = (0.003, 0.003, 0.005, 5e-5, 5e-5, 3e-5)  # thermal drift rate std per s, same units


@dataclass(frozen=True)
class TactileParams:
    """How one terrain answers a foot (the documented parameter table is :data:`TACTILE`)."""

    stiffness: float  # N/m, normal contact stiffness (foot pad and ground in series)
    damping: float  # N·s/m, normal contact damping (low = bouncy)
    friction: float  # 1, static friction coefficient μ_s
    stick_slip: float  # 1, strength of stick-slip = 1 - μ_k/μ_s (0: smooth yielding)
    relief: float  # m, std of foothold height (moves touchdown earlier / later)
    tilt: float  # rad, std of the contact facet's tilt under the tip
    impact_rate: float  # 1/s, Poisson rate of roughness events during stance
    impact_size: float  # m, mean support displacement per event (bump or give-way)
    yield_force: float  # N, normal force where plastic sinkage starts (inf: none)
    hardening: float  # N/m, growth of bearing capacity with sinkage
    creep: float  # N·s/m, resistance of plastic flow (sinkage speed = excess / creep)
    grain_noise: float  # 1, relative fluctuation of the friction limit (granular shear)
    loose: bool  # loose grains / stones (events give way) vs fixed surface (events bump)
    spread: float  # 1, run-to-run log-std of stiffness, damping and friction (patches)


INF = float("inf")  # no plastic sinkage
_RUBBER = TactileParams(9000.0, 12.0, 0.95, 0.35, 5e-4, 0.02, 0.2, 2e-5, INF, 0.0, 1.0, 0.0,
                        False, 0.04)  # fmt: skip

# The parameter table (units: see TactileParams). Green and black rubber tiles are one
# material (same bounce, only their colour differs); pebbles (loose, soft, rolling) and
# ceramic tiles (fixed, stiff, slippery) share a look but not their bounce.
# fmt: off
TACTILE: dict[str, TactileParams] = {
    #                                 stiffness damping  μ_s  stick  relief   tilt  rate   size   yield  harden  creep  grain  loose  spread  # noqa: E501
    "artificial_grass":   TactileParams( 3500.0,  35.0, 0.85, 0.05, 2.0e-3, 0.05,  1.0, 1.0e-4,   5.0, 3000.0, 400.0, 0.10, False, 0.08),  # noqa: E501
    "grit":               TactileParams(20000.0, 100.0, 0.75, 0.00, 1.5e-3, 0.08, 15.0, 8.0e-5,   6.0, 8000.0, 200.0, 0.35, True,  0.08),  # noqa: E501
    "pebbles":            TactileParams(10000.0,  40.0, 0.45, 0.00, 4.0e-3, 0.15,  1.5, 4.0e-4,   8.0, 5000.0, 300.0, 0.30, True,  0.08),  # noqa: E501
    "sand":               TactileParams( 2500.0, 120.0, 0.60, 0.00, 1.0e-3, 0.03,  3.0, 1.0e-4,   3.0, 2500.0, 300.0, 0.10, True,  0.08),  # noqa: E501
    "green_rubber_tiles": _RUBBER,
    "concrete_ground":    TactileParams(60000.0, 120.0, 0.70, 0.15, 1.0e-3, 0.04,  1.0, 2.0e-5,   INF,    0.0,   1.0, 0.00, False, 0.065),  # noqa: E501
    "black_rubber_tiles": _RUBBER,
    "wooden_boards":      TactileParams(12000.0,  30.0, 0.45, 0.20, 5.0e-4, 0.02,  0.2, 2.0e-5,   INF,    0.0,   1.0, 0.00, False, 0.065),  # noqa: E501
    "rocks":              TactileParams(45000.0,  80.0, 0.65, 0.20, 8.0e-3, 0.25,  0.8, 1.0e-4,   INF,    0.0,   1.0, 0.00, False, 0.08),  # noqa: E501
    "pvc_tiles":          TactileParams(15000.0, 180.0, 0.38, 0.35, 5.0e-4, 0.015, 0.1, 1.0e-5,   INF,    0.0,   1.0, 0.00, False, 0.04),  # noqa: E501
    "ceramic_tiles":      TactileParams(80000.0,  60.0, 0.28, 0.45, 4.0e-4, 0.01,  0.1, 1.0e-5,   INF,    0.0,   1.0, 0.00, False, 0.04),  # noqa: E501
    "carpet_tiles":       TactileParams( 7000.0,  90.0, 0.70, 0.10, 1.0e-3, 0.03,  0.5, 5.0e-5,   6.0, 6000.0, 500.0, 0.05, False, 0.065),  # noqa: E501
}
# fmt: on


@dataclass(frozen=True)
class FootSim:
    """One simulated run, before it becomes streams.

    ``force`` (S, 400, 3) N and ``torque`` (S, 400, 3) N·m in frame ``foot_tip`` as the
    sensor reads them (S = steps); ``bias`` (S, 400, 6) the bias + drift part of that
    reading (N, N·m); ``touchdown`` (S,) the first sample index in contact; ``unload`` the
    sample index where the load hand-over starts (same in every step); ``load`` the run's
    leg load (N).
    """

    force: NDArray[np.float64]
    torque: NDArray[np.float64]
    bias: NDArray[np.float64]
    touchdown: NDArray[np.int64]
    unload: int
    load: float


def _rot(ax: NDArray[np.float64], ay: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrices (..., 3, 3): about x by ``ax`` then about y by ``ay`` (rad)."""
    cx, sx, cy, sy = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay)
    one, zero = np.ones_like(ax), np.zeros_like(ax)
    rx = np.stack([one, zero, zero, zero, cx, -sx, zero, sx, cx], -1).reshape(*ax.shape, 3, 3)
    ry = np.stack([cy, zero, sy, zero, one, zero, -sy, zero, cy], -1).reshape(*ax.shape, 3, 3)
    return np.asarray(ry @ rx, dtype=np.float64)


def _events(
    rng: np.random.Generator, p: TactileParams, t_td: NDArray[np.float64], t_end: float
) -> NDArray[np.float64]:
    """Support-height increments (S, 400 × SUBSTEPS) m from roughness events, Poisson in
    time over each stance (touchdown ``t_td`` (S,) s to the hand-over's start ``t_end`` s)."""
    n_sub, dt = SAMPLES_PER_STEP * SUBSTEPS, 1.0 / (RATE_HZ * SUBSTEPS)
    out = np.zeros((len(t_td), n_sub))
    count = rng.poisson(p.impact_rate * np.maximum(t_end - t_td, 0.0))
    for k, n in enumerate(count):
        at = (rng.uniform(t_td[k], t_end, size=n) / dt).astype(np.int64)
        size = rng.exponential(p.impact_size, size=n)
        if p.loose:  # grains / stones give way: the support drops and stays down
            np.add.at(out[k], at, -size)
        else:  # the tip rides over an asperity: a 6 ms bump
            np.add.at(out[k], at, size)
            np.add.at(out[k], at + 6, -size)
    return out


def _bounce(
    rng: np.random.Generator,
    k_g: float,
    c_g: float,
    load: float,
    v_down: float,
    t: NDArray[np.float64],
    t_td: NDArray[np.float64],
    t_unload: float,
) -> NDArray[np.float64]:
    """Body bounce felt by this leg (S, n_sub) N: the body (:data:`BODY_MASS_KG`) on the
    stance legs (each leg and ground in series) rings after every load hand-over (this
    leg's touchdown and the other legs' at thirds of the stance). A hand-over is a load
    ramp of ``load / (k_series v_down)`` s, so it excites the mode by |sinc(ω T / 2)|: stiff
    ground rings harder and longer, sand and soft mats barely ring.
    """
    k_ser = 1.0 / (1.0 / LEG_STIFFNESS + 1.0 / k_g)
    c_ser = c_g * (LEG_STIFFNESS / (LEG_STIFFNESS + k_g)) ** 2
    stiff, mass = STANCE_LEGS * k_ser, BODY_MASS_KG
    w_n = np.sqrt(stiff / mass)
    zeta = min(STANCE_LEGS * c_ser / (2 * np.sqrt(stiff * mass)) + SERVO_ZETA, 0.9)
    w_d = w_n * np.sqrt(1 - zeta**2)
    gain = abs(float(np.sinc(w_n * load / (k_ser * v_down) / (2 * np.pi))))
    n = len(t_td)
    phase = (np.arange(3) + 0.5) / 3 + rng.normal(0.0, 0.03, (n, 3))
    t_ev = np.concatenate([t_td[:, None], t_td[:, None] + phase * (t_unload - t_td[:, None])], 1)
    amp = BOUNCE_N * gain * np.exp(rng.normal(0.0, STEP_SPREAD["bounce"], t_ev.shape))
    lag = np.maximum(t[None, None, :] - t_ev[:, :, None], 0.0)  # (S, 4, n_sub) s
    ring = np.exp(-zeta * w_n * lag) * np.sin(w_d * lag)
    return np.asarray((amp[:, :, None] * ring).sum(axis=1), dtype=np.float64)


def simulate_foot(terrain: str, *, run: int, n_steps: int, seed: int) -> FootSim:
    """Simulate ``n_steps`` steps of run ``run`` on ``terrain`` (see the module docstring)."""
    if terrain not in TACTILE:
        msg = f"unknown walas12 terrain {terrain!r} (one of {', '.join(TERRAINS)})"
        raise ValueError(msg)
    p = TACTILE[terrain]
    rng = np.random.default_rng([seed, TERRAINS.index(terrain), run, SALT])
    n_sub, dt = SAMPLES_PER_STEP * SUBSTEPS, 1.0 / (RATE_HZ * SUBSTEPS)
    t = np.arange(n_sub, dtype=np.float64) * dt  # s from the step's start

    # run level: the patch walked on, the robot's load and posture
    k_g, c_g, mu = (v * float(np.exp(rng.normal(0.0, p.spread)))
                    for v in (p.stiffness, p.damping, p.friction))  # fmt: skip
    load = LEG_LOAD_N * float(np.exp(rng.normal(0.0, RUN_SPREAD["load"])))
    v_down = V_DOWN * float(np.exp(rng.normal(0.0, RUN_SPREAD["v_down"])))
    pitch0 = float(rng.normal(TIBIA_PITCH, RUN_SPREAD["tilt"]))
    roll0 = float(rng.normal(0.0, RUN_SPREAD["tilt"]))
    drag_dir = float(rng.normal(np.pi, RUN_SPREAD["drag_dir"]))  # backwards, as the leg pushes
    mod_amp = float(rng.uniform(0.0, RUN_SPREAD["load_mod"]))
    mod_phase = float(rng.uniform(0.0, 2 * np.pi))
    pen_static = load / k_g  # m, penetration under the leg load
    k_t = 1.0 / (1.0 / LEG_SHEAR_STIFFNESS + 1.0 / (0.5 * k_g))  # leg and ground shear

    # step level: foothold height (touchdown earlier on higher ground) and facet, drag
    height = rng.normal(0.0, p.relief, n_steps)
    t_td = SWING_S + rng.normal(0.0, STEP_SPREAD["touchdown"], n_steps) - height / v_down
    t_td = np.clip(t_td, 0.25, 1.0)
    facet = _rot(rng.normal(0.0, p.tilt, n_steps), rng.normal(0.0, p.tilt, n_steps))
    psi = drag_dir + rng.normal(0.0, STEP_SPREAD["drag_dir"], n_steps)
    drag = DRAG_SPEED * np.stack([np.cos(psi), np.sin(psi)], -1)  # (S, 2) m/s
    scuff = rng.normal(0.0, STEP_SPREAD["scuff"], (n_steps, 2))  # m, protraction left over
    t_unload = SAMPLES_PER_STEP / RATE_HZ - UNLOAD_S - 0.02  # s, hand-over starts
    dz_events = _events(rng, p, t_td, t_unload)

    # the most this leg may push (S, n_sub) N: its load share, other legs' swings, body
    # bounce, then the hand-over to the next step
    tau = np.clip((t[None, :] - t_td[:, None]) / (t_unload - t_td[:, None]), 0.0, 1.0)
    hand = np.clip((t_unload + UNLOAD_S - t) / UNLOAD_S, 0.0, 1.0)
    w_cap = load * (1 + mod_amp * np.sin(4 * np.pi * tau + mod_phase))
    w_cap = w_cap + _bounce(rng, k_g, c_g, load, v_down, t, t_td, t_unload)
    w_cap = np.maximum(w_cap, 0.0) * hand[None, :]

    # state (S,): foot height, velocity (up +); support height, sinkage; slip point (S, 2)
    z_f, v_f = np.zeros(n_steps), np.full(n_steps, -v_down)
    z_g, sink = np.zeros(n_steps), np.zeros(n_steps)
    slip = np.zeros((n_steps, 2))
    f_n, f_t = np.zeros((n_steps, n_sub)), np.zeros((n_steps, n_sub, 2))
    fluct, alpha = np.zeros(n_steps), float(np.exp(-dt / GRAIN_TAU_S))
    for i in range(int(t_td.min() / dt), n_sub):  # nothing touches before the first touchdown
        on = t[i] >= t_td  # foot on the ground (before: it follows the lowering command)
        since = np.maximum(t[i] - t_td, 0.0)
        z_g = z_g + dz_events[:, i]
        pen = z_g - z_f  # damping grows with the contact patch (Hunt-Crossley-like)
        fg = k_g * pen - c_g * np.minimum(pen / pen_static, 1.0) * v_f
        fg = np.where(pen > 0, np.maximum(fg, 0.0), 0.0)
        f_leg = np.clip(LEG_STIFFNESS * (z_f + v_down * since), 0.0, w_cap[:, i])
        v_f = np.where(on, v_f + (fg - f_leg) / FOOT_MASS_KG * dt, -v_down)
        z_f = np.where(on, z_f + v_f * dt, v_down * (t_td - t[i]))
        if np.isfinite(p.yield_force):  # plastic sinkage above the bearing capacity
            flow = np.maximum(fg - (p.yield_force + p.hardening * sink), 0.0) / p.creep * dt
            sink, z_g = sink + flow, z_g - flow
        # tangential: elastic drag of the stuck foot against (fluctuating) friction
        fluct = alpha * fluct + np.sqrt(1 - alpha**2) * rng.normal(0.0, 1.0, n_steps)
        u = drag * since[:, None] + scuff
        ft = k_t * (u - slip)
        mag = np.hypot(ft[:, 0], ft[:, 1])
        limit = np.maximum(mu * fg * (1 + p.grain_noise * fluct), 0.0)
        ratio = (1 - p.stick_slip) * limit / np.maximum(mag, 1e-12)
        ft = ft * np.where(mag > limit, ratio, 1.0)[:, None]  # slip: drops to μ_k N
        slip = u - ft / k_t
        f_n[:, i], f_t[:, i] = fg, -ft  # the ground's reaction on the foot

    # contact frame → world (facet) → sensor (tilted, sweeping tibia); torque = r × F
    f_world = np.concatenate([f_t, f_n[..., None]], -1) @ np.swapaxes(facet, 1, 2)
    r_world = np.array([0.0, 0.0, -TIP_CENTRE]) - TIP_RADIUS * facet[:, :, 2]  # (S, 3) m
    sweep = pitch0 + SWEEP_RAD * (tau - 0.5)
    tibia = _rot(np.full_like(sweep, roll0), sweep)  # (S, n_sub, 3, 3) sensor → world
    f_s = np.einsum("skji,skj->ski", tibia, f_world)
    r_s = np.einsum("skji,sj->ski", tibia, r_world)
    wrench = np.concatenate([f_s, np.cross(r_s, f_s)], -1)
    wrench = wrench.reshape(n_steps, SAMPLES_PER_STEP, SUBSTEPS, 6).mean(axis=2)  # anti-alias

    # sensor: per-run bias, thermal drift (continuous over the run), noise
    t_run = np.arange(n_steps * SAMPLES_PER_STEP) / RATE_HZ
    bias = rng.normal(0.0, BIAS, 6) + t_run[:, None] * rng.normal(0.0, DRIFT, 6)
    bias = bias.reshape(n_steps, SAMPLES_PER_STEP, 6)
    reading = wrench + bias + rng.normal(0.0, NOISE, wrench.shape)
    touchdown = np.ceil(t_td * RATE_HZ).astype(np.int64)
    return FootSim(reading[..., :3], reading[..., 3:], bias, touchdown,
                   round(t_unload * RATE_HZ), load)  # fmt: skip


def tactile_run(terrain: str, *, run: int, n_steps: int, seed: int, t0_ns: int) -> list[Stream]:
    """The ``/foot/ft`` wrench stream (200 Hz, 400 samples a step) and its step events.

    ``/gait/events``: per step ``step_start`` at the stamp of its first sample and
    ``step_end`` at the stamp of its last, ``index`` = step number, ``leg`` = :data:`LEG`.
    """
    sim = simulate_foot(terrain, run=run, n_steps=n_steps, seed=seed)
    t_ns = stamps(t0_ns, n_steps * SAMPLES_PER_STEP, RATE_HZ)
    first = np.arange(n_steps) * SAMPLES_PER_STEP
    ev_t = np.stack([t_ns[first], t_ns[first + SAMPLES_PER_STEP - 1]], -1).ravel()
    fields = {
        "force": sim.force.reshape(-1, 3),
        "torque": sim.torque.reshape(-1, 3),
    }
    events = {
        "event": ["step_start", "step_end"] * n_steps,
        "index": np.repeat(np.arange(n_steps, dtype=np.int64), 2),
        "leg": np.full(2 * n_steps, LEG, dtype=np.int64),
    }
    return [
        Stream(TOPIC_FT, "wrench", t_ns, fields, FRAME_FT),
        Stream(TOPIC_EVENTS, "gait_event", ev_t.astype(np.int64), events),
    ]


__all__ = ["TACTILE", "FootSim", "TactileParams", "simulate_foot", "tactile_run"]
