"""Preset gait-grid (seed 000 §5): grid, AHRS stream, vibration physics, Eq. 9 groups, files."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from terrainctl.core.terrains import TERRAINS
from terrainctl.io.synth_writer import write_manifest, write_recording
from terrainctl.stages.ingest import ingest
from terrainctl.synthetic import gait_grid as gg

A_B = np.array([0.0616, 0.0303, 9.8217])  # seed 000 §5.1
V_DOWNS = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8)
# The groups chosen from §5.2 / Eq. 12 (see the gait_grid docstring): optimal v_down.
SLOW_08 = {"grit": 0.6, "wooden_boards": 0.6, "artificial_grass": 0.7, "rocks": 0.7,
           "pvc_tiles": 0.7}  # fmt: skip
SLOW_05 = {"grit": 0.7, "wooden_boards": 0.7}
OPTIMUM = {
    0.5: {t: SLOW_05.get(t, 0.8) for t in TERRAINS},
    0.8: {t: SLOW_08.get(t, 0.8) for t in TERRAINS},
}

Cell = tuple[str, float, float]


@pytest.fixture(scope="module")
def paper_std_z() -> dict[Cell, float]:
    """std(a_z) over the walking part of every paper-scale trial (seed 0), m/s²."""
    out = {}
    for spec in gg.plan("paper"):
        trial = gg.simulate(spec, 0)
        a, b = trial.walk
        out[spec.terrain, spec.v_lift, spec.v_down] = float(trial.accel[a:b, 2].std())
    return out


def eq9_optimum(std_z: dict[Cell, float], v_lift: float) -> dict[str, float]:
    """Seed 000 Eq. 9: argmin over v_down of (1 − v + Std_z_norm)/2, per terrain.

    Std_z is min–max normalised over all trials of the lift speed.
    """
    values = [s for (_, vl, _), s in std_z.items() if vl == v_lift]
    lo, hi = min(values), max(values)
    best = {}
    for terrain in sorted({t for t, vl, _ in std_z if vl == v_lift}):
        downs = sorted(vd for t, vl, vd in std_z if t == terrain and vl == v_lift)
        perf = [(1 - vd + (std_z[terrain, v_lift, vd] - lo) / (hi - lo)) / 2 for vd in downs]
        best[terrain] = downs[int(np.argmin(perf))]
    return best


def test_paper_plan_is_the_full_grid() -> None:
    specs = gg.plan("paper")
    assert len(specs) == 12 * 2 * 7 == 168
    cells = {(s.terrain, s.v_lift, s.v_down, s.trial) for s in specs}
    assert len(cells) == 168
    assert {s.terrain for s in specs} == set(TERRAINS)
    assert sorted({s.v_lift for s in specs}) == [0.5, 0.8]
    assert sorted({s.v_down for s in specs}) == list(V_DOWNS)
    assert {s.steps for s in specs} == {18}
    assert len({s.name for s in specs}) == 168
    assert specs[0].name == "artificial_grass_vl05_vd02_t0"
    assert specs[0].group == "artificial_grass-vl0.5"


def test_small_plan_is_a_reduced_grid() -> None:
    specs = gg.plan("small")
    assert len(specs) == 4 * 2 * 3 == 24
    assert {"sand", "concrete_ground"} <= {s.terrain for s in specs}
    assert sorted({s.v_down for s in specs}) == [0.2, 0.5, 0.8]
    with pytest.raises(ValueError, match="scale"):
        gg.plan("huge")


def test_vibration_table_covers_the_twelve_terrains_in_order() -> None:
    assert tuple(gg.VIBRATION) == TERRAINS


def test_step_timing_follows_the_servo_speeds() -> None:
    # t = 0.5/(0.8·2.38) + 0.45/(0.8·2.38) + 0.5/(v_down·2.38) + 0.1 + 0.6/(0.8·2.38)
    fast = gg.simulate(gg.TrialSpec("sand", 0.8, 0.8, 0, 18), 0)
    slow = gg.simulate(gg.TrialSpec("sand", 0.8, 0.2, 0, 18), 0)
    assert fast.duration_s == pytest.approx(18 * 1.176681, abs=1e-4)
    assert slow.duration_s == pytest.approx(18 * 1.964496, abs=1e-4)
    events = [(e, i, leg) for _, e, i, leg in fast.events]
    cycles = [e for e in events if e[0] == "cycle_start"]
    assert cycles == [("cycle_start", k, -1) for k in range(3)]
    starts = [(i, leg) for e, i, leg in events if e == "step_start"]
    assert starts == [(k, (2, 1, 0, 5, 4, 3)[k % 6]) for k in range(18)]
    times = [t for t, *_ in fast.events]
    assert times == sorted(times)
    assert times[0] == pytest.approx(gg.STAND_S) and times[-1] == pytest.approx(
        gg.STAND_S + fast.duration_s
    )


def test_static_reading_is_the_bias_and_attitude_is_plausible() -> None:
    for terrain in ("sand", "rocks", "concrete_ground"):
        trial = gg.simulate(gg.TrialSpec(terrain, 0.8, 0.8, 0, 18), 3)
        a, _ = trial.walk
        assert a == 50  # 0.5 s standing at 100 Hz
        still = trial.accel[:a]
        # noise 0.02 m/s² per sample → the mean of 50 is within 0.003 (1σ)
        np.testing.assert_allclose(still.mean(axis=0), A_B, atol=0.012)
        assert 0.01 < still[:, 2].std() < 0.03
    np.testing.assert_allclose(np.linalg.norm(trial.quat, axis=1), 1.0, atol=1e-12)
    tilt = 2 * np.arcsin(np.linalg.norm(trial.quat[:, :2], axis=1))
    assert 0.003 < tilt.max() < np.radians(5)
    assert 0.02 < np.abs(trial.gyro).max() < 2.0


def test_paper_std_ranges(paper_std_z: dict[Cell, float]) -> None:
    # §5.1: std x ≤ 0.95, y ≤ 1.5, z exceeding 1.8 m/s² (here: the whole paper grid, seed 0)
    trial = gg.simulate(gg.TrialSpec("grit", 0.8, 0.8, 0, 18), 0)
    a, b = trial.walk
    std = trial.accel[a:b].std(axis=0)
    assert std[0] < 0.95 and std[1] < 1.5
    assert max(paper_std_z.values()) > 1.8


@pytest.mark.parametrize("v_lift", [0.5, 0.8])
def test_sand_flat_concrete_rising(paper_std_z: dict[Cell, float], v_lift: float) -> None:
    sand = np.array([paper_std_z["sand", v_lift, vd] for vd in V_DOWNS])
    concrete = np.array([paper_std_z["concrete_ground", v_lift, vd] for vd in V_DOWNS])
    assert np.ptp(sand) / sand.min() < 0.15
    assert np.all(np.diff(concrete) > 0)
    assert concrete[-1] / concrete[0] > 2.0


def test_measured_std_follows_the_table(paper_std_z: dict[Cell, float]) -> None:
    ratio = np.array([s / gg.response_std(*cell) for cell, s in paper_std_z.items()])
    assert np.all(np.abs(ratio - 1) < 0.08)


@pytest.mark.parametrize("v_lift", [0.5, 0.8])
def test_eq9_optimum_reproduces_the_paper_groups(
    paper_std_z: dict[Cell, float], v_lift: float
) -> None:
    measured = eq9_optimum(paper_std_z, v_lift)
    assert measured == OPTIMUM[v_lift]
    assert sorted(set(measured.values())) == ([0.7, 0.8] if v_lift == 0.5 else [0.6, 0.7, 0.8])
    # the noise-free table gives the same optimum
    table = {cell: gg.response_std(*cell) for cell in paper_std_z}
    assert eq9_optimum(table, v_lift) == OPTIMUM[v_lift]


def test_distance_and_time_travelled() -> None:
    def run(terrain: str, v_down: float) -> gg.Trial:
        return gg.simulate(gg.TrialSpec(terrain, 0.8, v_down, 0, 18), 0)

    # no slip would give 18 × 4 cm
    for terrain in ("sand", "concrete_ground", "grit"):
        d = [run(terrain, vd).distance_cm for vd in (0.5, 0.8)]
        assert 0 < d[1] < d[0] < 72.0
    assert run("sand", 0.8).distance_cm < run("concrete_ground", 0.8).distance_cm - 10
    # concrete: fastest fixed gait is the fastest lowering; grit: past its knee (0.6) the
    # bounce costs more distance than the shorter step saves time
    speed = {(t, vd): run(t, vd).distance_cm / run(t, vd).duration_s
             for t in ("concrete_ground", "grit") for vd in (0.6, 0.8)}  # fmt: skip
    assert speed["concrete_ground", 0.8] > speed["concrete_ground", 0.6]
    assert speed["grit", 0.8] < speed["grit", 0.6]


def _stream_arrays(seed: int) -> list[NDArray[np.float64]]:
    recs = list(gg.generate(seed, "small"))
    return [s.fields["linear_acceleration"] for r in recs for s in r.streams if s.kind == "imu"]


def test_deterministic_and_seeded() -> None:
    a, b, c = _stream_arrays(5), _stream_arrays(5), _stream_arrays(6)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], c[0])


def test_small_scale_writes_ingests_and_is_small(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    recs = list(gg.generate(0, "small"))
    written = [(write_recording(r, out, "mcap"), r) for r in recs]
    write_manifest(out, written)
    assert sum(p.stat().st_size for p, _ in written) < 10 * 2**20
    again = write_recording(recs[0], tmp_path / "again", "mcap")
    digests = {hashlib.sha256(p.read_bytes()).hexdigest() for p in (again, written[0][0])}
    assert len(digests) == 1
    summary = ingest(out, tmp_path / "cap")
    assert len(summary.recordings) == 24
    by_source = {row["source"]: row for row in summary.recordings}
    for path, rec in written:
        row = by_source[path.relative_to(out).as_posix()]
        assert row["error"] is None
        imu, _ = rec.streams
        assert imu.topic == "/ahrs/imu" and imu.frame_id == "ahrs"
        assert np.all(np.diff(imu.t_ns) == 10_000_000)  # 100 Hz
        steps = int(rec.params["steps"])
        assert dict(row["tables"]) == {"imu": len(imu), "gait": 2 * steps + (steps + 5) // 6}
        assert row["label"] == rec.label and row["group"] == f"{rec.label}-vl{rec.params['v_lift']}"
        assert {"v_lift", "v_down", "distance_cm", "duration_s"} <= set(rec.params)
