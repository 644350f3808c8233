"""Preset bounce5 (seed 001): streams, timing, determinism and the physics' known directions."""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from terrainctl.io.synth_writer import write_manifest, write_recording
from terrainctl.stages.ingest import ingest
from terrainctl.synthetic import bounce5
from terrainctl.synthetic import bounce_camera as cam
from terrainctl.synthetic.streams import Stream, SynthRecording

TERRAINS = ["carpet", "bbs", "woodchips", "foam", "rocks"]
SMALL = list(bounce5.generate(0, "small"))


def _streams(rec: SynthRecording) -> dict[str, Stream]:
    return {s.topic: s for s in rec.streams}


def _cycle_starts(rec: SynthRecording) -> np.ndarray:
    ev = _streams(rec)["/gait/events"]
    keep = [i for i, e in enumerate(ev.fields["event"]) if e == "cycle_start"]
    return ev.t_ns[keep]


def _marker_centres(frame: np.ndarray) -> np.ndarray:
    """Intensity-weighted centres (x, y) of the two brightest blobs, left first: (2, 2) px."""
    img = frame.astype(float)
    count, _, stats, _ = cv2.connectedComponentsWithStats((img > 90).astype(np.uint8))
    out = []
    for k in sorted(range(1, count), key=lambda k: -stats[k, cv2.CC_STAT_AREA])[:2]:
        x, y, w, h = stats[k, :4]
        x0, y0 = max(x - 2, 0), max(y - 2, 0)
        win = np.clip(img[y0 : y + h + 2, x0 : x + w + 2] - np.median(img), 0, None)
        yy, xx = np.mgrid[0 : win.shape[0], 0 : win.shape[1]]
        out.append((x0 + (win * xx).sum() / win.sum(), y0 + (win * yy).sum() / win.sum()))
    return np.array(sorted(out))


def test_terrain_and_gait_tables() -> None:
    assert list(bounce5.TERRAINS) == TERRAINS
    assert list(bounce5.GAITS) == ["gait_a", "gait_b"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        bounce5.TERRAINS["rocks"].roughness_mm = 0.0  # type: ignore[misc]
    a, b = bounce5.GAITS["gait_a"], bounce5.GAITS["gait_b"]
    assert (a.period_s, a.lift_deg, b.period_s, b.lift_deg) == (3.6, 6.0, 3.0, 10.0)
    # seed 001 §IV: about 200 gait cycles per terrain; runs of 10 cycles
    assert bounce5.SCALE_CYCLES == {"paper": (200, 10), "small": (2, 2)}


def test_small_scale_recordings_streams_and_shapes() -> None:
    assert [(r.label, r.params["gait"]) for r in SMALL] == [
        (t, g) for t in TERRAINS for g in ("gait_a", "gait_b")
    ]
    assert len({r.group for r in SMALL}) == 10
    for rec in SMALL:
        s = _streams(rec)
        assert list(s) == ["/camera/image", "/camera/camera_info", "/gait/events", "/motors"]
        img = s["/camera/image"]
        assert (img.kind, img.frame_id, img.fields["encoding"]) == ("image", "camera", "mono8")
        data = img.fields["data"]
        assert data.dtype == np.uint8 and data.shape == (len(img), 36, 48)
        assert set(np.unique(np.diff(img.t_ns))) <= {33_333_333, 33_333_334}  # 30 Hz
        motors = s["/motors"]
        assert motors.fields["name"] == list(bounce5.MOTORS)
        assert bounce5.MOTORS == ("shoulder_left", "shoulder_right", "elbow_left", "elbow_right")
        for key in ("position", "velocity", "effort"):
            assert motors.fields[key].shape == (len(motors), 4)
        assert set(np.diff(motors.t_ns)) == {10_000_000}  # 100 Hz
        assert np.all(motors.fields["effort"] >= 0.0)
        ev = s["/gait/events"]
        assert ev.fields["event"] == ["cycle_start", "cycle_end"] * 2
        assert ev.fields["index"].tolist() == [0, 0, 1, 1] and set(ev.fields["leg"]) == {-1}
        duration = rec.params["duration_s"]
        assert isinstance(duration, float)
        assert len(img) == int(duration * 30.0) + 1 and len(motors) == int(duration * 100.0) + 1
        assert rec.params["voltage_v"] == 7.2 and rec.params["cycles"] == 2.0
        info = s["/camera/camera_info"].fields
        assert (info["width"], info["height"]) == (48, 36)
        assert info["k"][0] == pytest.approx(24 / np.tan(np.radians(25.0)))


@pytest.fixture(scope="module")
def paper_run() -> tuple[SynthRecording, bounce5.Motion]:
    """One paper-scale run (10 cycles of gait_a over foam, 160×120 images)."""
    return bounce5.run_recording(0, "paper", "foam", "gait_a", 0)


def test_paper_scale_run_has_ten_cycles_at_160x120(
    paper_run: tuple[SynthRecording, bounce5.Motion],
) -> None:
    rec, motion = paper_run
    s = _streams(rec)
    assert s["/camera/image"].fields["data"].shape[1:] == (120, 160)
    assert len(_cycle_starts(rec)) == 10 and len(motion.cycle_s) == 11
    assert rec.params["distance_cm"] == pytest.approx(100 * motion.x_m[-1], abs=1e-3)


@pytest.mark.parametrize("gait", ["gait_a", "gait_b"])
def test_cycle_starts_are_periodic_at_the_gait_period(gait: str) -> None:
    period = bounce5.GAITS[gait].period_s
    for rec in SMALL:
        if rec.params["gait"] == gait:
            starts = _cycle_starts(rec)
            assert np.diff(starts) / 1e9 == pytest.approx([period], rel=0.06)
            assert (starts[0] - _streams(rec)["/camera/image"].t_ns[0]) / 1e9 == pytest.approx(0.3)
    intervals = np.diff(bounce5.run_motion(0, "rocks", gait, 0, 40).cycle_s)
    assert np.mean(intervals) == pytest.approx(period, rel=0.01)
    assert 0.005 < np.std(intervals) / period < 0.03


def test_same_seed_same_bytes_other_seed_other_images(tmp_path: Path) -> None:
    again = bounce5.run_recording(0, "small", "woodchips", "gait_a", 0)[0]
    first = next(r for r in SMALL if r.name == again.name)
    digests = [hashlib.sha256(write_recording(r, tmp_path / k).read_bytes()).hexdigest()
               for k, r in (("a", first), ("b", again))]  # fmt: skip
    assert digests[0] == digests[1]
    other = bounce5.run_recording(1, "small", "woodchips", "gait_a", 0)[0]
    assert not np.array_equal(_streams(other)["/camera/image"].fields["data"][:5],
                              _streams(first)["/camera/image"].fields["data"][:5])  # fmt: skip


@pytest.mark.parametrize("terrain", ["carpet", "rocks"])
def test_marker_image_position_follows_the_simulated_pitch(terrain: str) -> None:
    rec, motion = bounce5.run_recording(0, "small", terrain, "gait_a", 0)
    frames = _streams(rec)["/camera/image"].fields["data"]
    centres = np.array([_marker_centres(f) for f in frames])  # (N, 2 markers, x y)
    step = int(bounce5.SIM_HZ / bounce5.CAMERA_HZ)
    pitch = motion.pitch[np.arange(len(frames)) * step]
    assert np.ptp(pitch) > np.radians(3.0)
    for marker in range(2):  # nose up → the wall moves down in the image (y down)
        assert np.corrcoef(centres[:, marker, 1], pitch)[0, 1] > 0.98
    # and where the geometry says it is (the renderer's projection), within a fraction of a px
    spec = cam.CAMERAS["small"]
    idx = np.arange(len(frames)) * step + 1  # middle of the exposure
    rot, centre = cam.body_poses(motion.pitch[idx], motion.roll[idx], motion.yaw[idx],
                                 motion.x_m[idx], motion.z_m[idx], bounce5.BODY_M)  # fmt: skip
    points = cam.marker_points(bounce5.run_scene(0, terrain, "gait_a", 0))
    truth = cam.project(spec, rot, centre, points)  # (N, 2, 2)
    assert np.sqrt(np.mean((truth - centres) ** 2)) < 0.3


def test_features_grow_and_separate_as_the_robot_approaches(
    paper_run: tuple[SynthRecording, bounce5.Motion],
) -> None:
    rec, motion = paper_run
    frames = _streams(rec)["/camera/image"].fields["data"]
    first, last = _marker_centres(frames[0]), _marker_centres(frames[-1])
    travelled = motion.x_m[-1]
    assert travelled == pytest.approx(10 * 0.13 * (1 - 0.07), rel=0.15)  # stride less slip
    start = bounce5.run_scene(0, "foam", "gait_a", 0).wall_x_m - bounce5.BODY_M  # camera → wall
    assert 2.8 < start < 3.2
    gap0, gap1 = first[1, 0] - first[0, 0], last[1, 0] - last[0, 0]
    assert gap1 / gap0 == pytest.approx(start / (start - travelled), rel=0.03)
    assert gap0 == pytest.approx(cam.CAMERAS["paper"].focal_px * 0.6 / start, rel=0.1)


def _cycle_spread(terrain: str, gait: str) -> float:
    """RMS over the cycle phase of the cycle-to-cycle std of the de-trended pitch, deg."""
    waves = []
    for run in range(3):
        motion = bounce5.run_motion(0, terrain, gait, run, 10)
        for a, b in zip(motion.cycle_s[:-1], motion.cycle_s[1:], strict=True):
            seg = motion.pitch[(motion.t_s >= a) & (motion.t_s < b)]
            k = np.arange(len(seg))
            seg = seg - np.polyval(np.polyfit(k, seg, 1), k)
            waves.append(np.interp(np.linspace(0, len(seg) - 1, 60), k, seg))
    return float(np.degrees(np.sqrt(np.var(waves, axis=0).mean())))


def test_rougher_terrain_gives_more_variable_bounce() -> None:
    spread = {t: _cycle_spread(t, "gait_a") for t in ("carpet", "foam", "woodchips", "rocks")}
    assert spread["rocks"] > 2.5 * spread["carpet"]
    assert spread["woodchips"] > 2.0 * spread["foam"]
    assert _cycle_spread("rocks", "gait_b") > 1.3 * _cycle_spread("carpet", "gait_b")


def test_motor_current_depends_on_gait_and_energy_matches_table_v() -> None:
    mean = {(r.label, r.params["gait"]): _streams(r)["/motors"].fields["effort"].sum(1).mean()
            for r in SMALL}  # fmt: skip
    for terrain in TERRAINS:
        assert mean[terrain, "gait_b"] > 1.25 * mean[terrain, "gait_a"]
    # Eq. 7 over three cycles of 3-cycle runs, against seed 001 Table V (carpet, S1 / S2)
    for gait, joules in (("gait_a", 63.6), ("gait_b", 71.9)):
        energies = []
        for run in range(3):
            rec = bounce5.run_recording(0, "small", "carpet", gait, run)[0]
            motors, starts = _streams(rec)["/motors"], _cycle_starts(rec)
            period = bounce5.GAITS[gait].period_s
            inside = (motors.t_ns >= starts[0]) & (motors.t_ns < starts[0] + 2 * period * 1e9)
            current = motors.fields["effort"][inside].sum()
            energies.append(1.5 * 7.2 * current / bounce5.MOTOR_HZ)
        assert np.mean(energies) == pytest.approx(joules, rel=0.08)


def test_small_preset_ingests_with_expected_counts(tmp_path: Path) -> None:
    recs = [r for r in SMALL if r.label == "rocks"]
    written = [(write_recording(r, tmp_path / "ds"), r) for r in recs]
    write_manifest(tmp_path / "ds", written)
    summary = ingest(tmp_path / "ds", tmp_path / "cap")
    rows = {row["group"]: row for row in summary.recordings}
    assert sorted(rows) == ["rocks_gait_a_run00", "rocks_gait_b_run00"]
    for rec in recs:
        row = rows[rec.group]
        assert row["error"] is None, row["error"]
        assert row["label"] == "rocks"
        s = _streams(rec)
        assert dict(row["tables"]) == {
            "rgb": len(s["/camera/image"]), "camera_info": 1, "gait": 4,
            "joints": len(s["/motors"]),
        }  # fmt: skip


def test_cycles_per_run_and_runs_override_the_scale(tmp_path: Path) -> None:
    from terrainctl.errors import ConfigError
    from terrainctl.stages.synth_dataset import synth_dataset

    runs = bounce5.generate(0, "small", cycles_per_run=3, runs=2)
    first = next(runs)
    events = _streams(first)["/gait/events"]
    assert first.params["cycles"] == 3.0 and len(events) == 2 * 3  # start + end per cycle
    assert sum(1 for _ in runs) + 1 == 5 * 2 * 2  # terrains × gaits × runs
    with pytest.raises(ConfigError, match="only preset bounce5"):
        synth_dataset(tmp_path, preset="hybrid5", cycles_per_run=4)
    with pytest.raises(ConfigError, match="--runs 0: must be at least 1"):
        synth_dataset(tmp_path, preset="bounce5", runs=0)
