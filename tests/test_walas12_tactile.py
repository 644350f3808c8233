"""The foot F/T model of preset walas12: stream layout, determinism, physics, difficulty."""

from __future__ import annotations

import importlib.util
import sys
from dataclasses import astuple
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from terrainctl.core.terrains import ABBREV, TERRAINS
from terrainctl.synthetic.walas12_tactile import (
    LEG,
    NOISE,
    SAMPLES_PER_STEP,
    TACTILE,
    FootSim,
    simulate_foot,
    tactile_run,
)

T0 = 1_700_000_000 * 10**9
ROOT = Path(__file__).resolve().parents[1]


def _sims(terrain: str, runs: int = 3, steps: int = 4, seed: int = 5) -> list[FootSim]:
    return [simulate_foot(terrain, run=r, n_steps=steps, seed=seed) for r in range(runs)]


def test_terrains_follow_fig2_numbering() -> None:
    assert len(TERRAINS) == 12 == len(set(TERRAINS))
    assert TERRAINS[0] == "artificial_grass" and TERRAINS[4] == "green_rubber_tiles"
    assert TERRAINS[5] == "concrete_ground" and TERRAINS[11] == "carpet_tiles"
    assert [ABBREV[t] for t in TERRAINS] == [
        "ag", "grt", "peb", "snd", "gr", "cg", "br", "wd", "roc", "pcv", "cer", "lin",
    ]  # fmt: skip
    assert set(TACTILE) == set(TERRAINS)


def test_wrench_stream_is_400_samples_per_step_at_200_hz() -> None:
    ft, _ = tactile_run("rocks", run=1, n_steps=3, seed=2, t0_ns=T0)
    assert (ft.topic, ft.kind, ft.frame_id) == ("/foot/ft", "wrench", "foot_tip")
    assert len(ft) == 3 * SAMPLES_PER_STEP == 1200
    assert ft.fields["force"].shape == ft.fields["torque"].shape == (1200, 3)
    assert ft.t_ns.dtype == np.int64 and ft.t_ns[0] == T0
    assert set(np.diff(ft.t_ns).tolist()) == {5_000_000}  # 200 Hz exactly
    assert np.isfinite(ft.fields["force"]).all() and np.isfinite(ft.fields["torque"]).all()


def test_step_events_bracket_each_steps_400_samples() -> None:
    ft, events = tactile_run("sand", run=0, n_steps=3, seed=2, t0_ns=T0)
    assert (events.topic, events.kind) == ("/gait/events", "gait_event")
    assert events.fields["event"] == ["step_start", "step_end"] * 3
    assert events.fields["index"].tolist() == [0, 0, 1, 1, 2, 2]
    assert events.fields["leg"].tolist() == [LEG] * 6
    for k in range(3):
        start, end = events.t_ns[2 * k], events.t_ns[2 * k + 1]
        assert start == ft.t_ns[400 * k] and end == ft.t_ns[400 * k + 399]
        assert np.count_nonzero((ft.t_ns >= start) & (ft.t_ns <= end)) == 400
    assert np.all(np.diff(events.t_ns) > 0)


def test_same_arguments_give_identical_arrays_and_others_differ() -> None:
    def wrench(terrain: str, run: int, seed: int) -> np.ndarray:
        ft, _ = tactile_run(terrain, run=run, n_steps=2, seed=seed, t0_ns=T0)
        return np.concatenate([ft.fields["force"], ft.fields["torque"]], axis=1)

    a = wrench("grit", 3, 7)
    np.testing.assert_array_equal(a, wrench("grit", 3, 7))
    assert not np.array_equal(a, wrench("grit", 4, 7))  # another run
    assert not np.array_equal(a, wrench("grit", 3, 8))  # another seed
    # same parameters, another terrain index → another draw
    green, black = wrench("green_rubber_tiles", 0, 7), wrench("black_rubber_tiles", 0, 7)
    assert not np.array_equal(green, black)


def test_stiffer_ground_gives_sharper_fz_impacts() -> None:
    def sharpness(terrain: str) -> float:
        rates = []
        for sim in _sims(terrain):
            fz = sim.force[..., 2]
            for k, td in enumerate(sim.touchdown):
                rates.append(np.abs(np.diff(fz[k, td : sim.unload])).max() * 200.0)  # N/s
        return float(np.mean(rates))

    concrete = sharpness("concrete_ground")
    assert concrete > 1.8 * sharpness("sand")
    assert concrete > 1.8 * sharpness("carpet_tiles")


def test_swing_reads_bias_and_noise_only() -> None:
    for terrain in ("concrete_ground", "sand"):
        for sim in _sims(terrain, runs=2):
            reading = np.concatenate([sim.force, sim.torque], axis=-1)
            for k, td in enumerate(sim.touchdown):
                swing = reading[k, : td - 2] - sim.bias[k, : td - 2]
                assert np.all(np.abs(swing.mean(axis=0)) < 4 * np.array(NOISE) / np.sqrt(td - 2))
                np.testing.assert_allclose(swing.std(axis=0), NOISE, rtol=0.25)
            assert np.abs(sim.bias[0, 0]).max() > 0.0  # the bias is there, and it is not zero


def test_mean_stance_fz_is_the_leg_load() -> None:
    for terrain in ("concrete_ground", "ceramic_tiles", "sand", "carpet_tiles", "pvc_tiles"):
        for sim in _sims(terrain):
            fz = sim.force[..., 2] - sim.bias[..., 2]
            mid = [fz[k, td + 20 : sim.unload].mean() for k, td in enumerate(sim.touchdown)]
            assert 0.9 * sim.load < np.mean(mid) < 1.1 * sim.load, terrain
            assert 10.0 < sim.load < 14.0


def test_touchdown_falls_in_the_step_and_varies_with_relief() -> None:
    rocks = np.concatenate([s.touchdown for s in _sims("rocks", steps=6)])
    tiles = np.concatenate([s.touchdown for s in _sims("ceramic_tiles", steps=6)])
    assert rocks.min() > 40 and rocks.max() < 220 and tiles.min() > 90 and tiles.max() < 130
    assert rocks.std() > 3 * tiles.std()  # higher and lower footholds on rocks


def test_complementarity_rubber_tiles_share_bounce_pebbles_and_ceramic_do_not() -> None:
    assert TACTILE["green_rubber_tiles"] == TACTILE["black_rubber_tiles"]
    peb, cer = TACTILE["pebbles"], TACTILE["ceramic_tiles"]
    assert peb.loose and not cer.loose
    assert cer.stiffness > 4 * peb.stiffness and peb.damping != cer.damping
    assert astuple(peb) != astuple(cer)


def test_unknown_terrain_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown walas12 terrain 'lava'"):
        simulate_foot("lava", run=0, n_steps=1, seed=0)


def _calibration() -> ModuleType:
    path = ROOT / "benchmarks" / "calibrate_walas12_tactile.py"
    spec = importlib.util.spec_from_file_location("calibrate_walas12_tactile", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_features_cut_steps_at_the_events() -> None:
    cal = _calibration()
    steps = cal.run_steps("wooden_boards", 0, 2, 3)
    ft, _ = tactile_run("wooden_boards", run=0, n_steps=2, seed=3, t0_ns=cal.T0_NS)
    assert steps.shape == (2, 400, 6)
    np.testing.assert_array_equal(steps[1, :, :3], ft.fields["force"][400:800])
    assert cal.stat_features(steps).shape == (2, 24) and cal.fft_features(steps).shape == (2, 144)
    # population moments: a two-level signal has var 1, skew 0, Fisher kurtosis -2
    square = np.tile(np.r_[np.ones(200), -np.ones(200)][None, :, None], (1, 1, 6))
    np.testing.assert_allclose(cal.stat_features(square)[0, :4], [1.0, 0.0, -2.0, 0.0], atol=1e-12)


def test_difficulty_is_paper_like_on_a_reduced_set() -> None:
    """3 runs x 5 steps per terrain, leave-one-run-out: far from 1.0, far from chance."""
    cal = _calibration()
    data = cal.dataset(3, 5, 0)
    r = cal.evaluate(data["X"]["stat+fft"], data["y"], data["groups"], grouped=True)
    assert 0.65 < r["accuracy"] < 0.97
