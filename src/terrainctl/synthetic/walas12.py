"""Preset ``walas12`` (seed 000, Walas 2015): 12 terrains seen by a foot F/T sensor and a Kinect.

As in the paper, the tactile and the Kinect data are separate recordings: the robot walks
a run per tactile recording (:mod:`walas12_tactile`); the Kinect is moved around the
terrain sample, one session per vision recording, in daylight or fluorescent light
(:mod:`walas12_vision`).

Counts (per terrain) at ``paper`` scale reproduce the paper: 42 steps = 7 runs × 6 steps,
of which 5 runs (30 steps) are ``train`` and 2 runs (the 12 steps the fusion experiments
use) ``test``; 84 Kinect patches = 7 sessions × 12 spots, 5 sessions (60 patches) ``train``
and 2 (24 patches) ``test``, lights alternating by session. ``small`` keeps the structure
with 3 runs × 3 steps and 2 sessions × 2 spots (one per light). Each run and session is
its own ``group``, so grouped cross-validation never splits one.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import partial

from terrainctl.core.terrains import TERRAINS
from terrainctl.synthetic.streams import SynthRecording
from terrainctl.synthetic.walas12_tactile import tactile_run
from terrainctl.synthetic.walas12_vision import vision_session

T0_NS = 1_700_000_000 * 10**9
LIGHTS = ("daylight", "fluorescent")


@dataclass(frozen=True)
class Walas12Plan:
    """How many runs/steps and sessions/spots per terrain, and how many are test."""

    runs: int
    steps: int
    test_runs: int
    sessions: int
    spots: int
    test_sessions: int


PLANS = {
    "paper": Walas12Plan(runs=7, steps=6, test_runs=2, sessions=7, spots=12, test_sessions=2),
    "small": Walas12Plan(runs=3, steps=3, test_runs=1, sessions=2, spots=2, test_sessions=1),
}


def _t0(terrain_index: int, kind: int, k: int) -> int:
    """Distinct, deterministic start times: terrains 1e5 s apart, recordings 1e3 s."""
    return T0_NS + (terrain_index * 100_000 + kind * 50_000 + k * 1_000) * 10**9


def _tactile(terrain: str, ti: int, run: int, plan: Walas12Plan, seed: int) -> SynthRecording:
    split = "test" if run >= plan.runs - plan.test_runs else "train"
    return SynthRecording(
        name=f"ft_run{run:02d}",
        label=terrain,
        streams=tactile_run(terrain, run=run, n_steps=plan.steps, seed=seed, t0_ns=_t0(ti, 0, run)),
        split=split,
        group=f"{terrain}/ft_run{run:02d}",
        params={"sensor": "ft", "run": run, "steps": plan.steps},
    )


def _vision(terrain: str, ti: int, session: int, plan: Walas12Plan, seed: int) -> SynthRecording:
    light = LIGHTS[session % 2]
    split = "test" if session >= plan.sessions - plan.test_sessions else "train"
    return SynthRecording(
        name=f"kinect_s{session:02d}",
        label=terrain,
        streams=vision_session(
            terrain,
            session=session,
            n_spots=plan.spots,
            light=light,
            seed=seed,
            t0_ns=_t0(ti, 1, session),
        ),
        split=split,
        group=f"{terrain}/kinect_s{session:02d}",
        params={"sensor": "kinect", "session": session, "light": light},
    )


def tasks(seed: int, scale: str) -> list[Callable[[], SynthRecording]]:
    """One picklable call per recording, in :func:`generate`'s order (each recording depends
    on the seed and its own indices only, so they can be built in any process)."""
    plan = PLANS[scale]
    out: list[Callable[[], SynthRecording]] = []
    for ti, terrain in enumerate(TERRAINS):
        out += [partial(_tactile, terrain, ti, run, plan, seed) for run in range(plan.runs)]
        out += [partial(_vision, terrain, ti, s, plan, seed) for s in range(plan.sessions)]
    return out


def generate(seed: int, scale: str) -> Iterator[SynthRecording]:
    """Every tactile run and Kinect session of the 12 terrains, terrain by terrain."""
    for task in tasks(seed, scale):
        yield task()
