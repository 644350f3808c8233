"""Preset ``hybrid5`` (seed 002): DS325 depth + confidence scans of five terrains."""

from __future__ import annotations

import hashlib
import itertools
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.signal import find_peaks

from terrainctl.io.synth_writer import write_manifest, write_recording
from terrainctl.io.tables import confidence_array, row_array
from terrainctl.stages.ingest import ingest
from terrainctl.synthetic import ds325
from terrainctl.synthetic.hybrid5 import (
    CLASSES,
    ROUTE,
    TERRAINS,
    generate,
    parse_segments,
    plan,
    scan,
)
from terrainctl.synthetic.streams import SynthRecording

NS_30HZ = {33_333_333, 33_333_334}


@pytest.fixture(scope="module")
def small() -> list[SynthRecording]:
    return list(generate(0, "small"))


def test_small_preset_layout(small: list[SynthRecording]) -> None:
    assert set(TERRAINS) == set(CLASSES) == {
        "level_ground", "nontraversable", "stair_down", "stair_up", "uneven",
    }  # fmt: skip
    splits = [r.split for r in small]
    assert (splits.count("train"), splits.count("test"), splits.count("vote")) == (10, 5, 5)
    assert splits[-1] == "route" and small[-1].label == "route" and len(small) == 21
    for rec in small:
        assert [s.topic for s in rec.streams] == ["/ds325/depth", "/ds325/confidence"]
        frames = 90 if rec.label == "route" else 20
        for s in rec.streams:
            assert (s.kind, s.frame_id, s.fields["encoding"]) == ("image", "ds325", "16UC1")
            assert s.fields["data"].dtype == np.uint16
            assert s.fields["data"].shape == (frames, 48, 64)  # 320×240 binned 5×5
    assert sum(s.fields["data"].nbytes for r in small for s in r.streams) < 7_000_000


def test_stamps_are_30hz_and_shared_by_depth_and_confidence(small: list[SynthRecording]) -> None:
    starts = []
    for rec in small:
        depth, conf = rec.streams
        assert set(np.diff(depth.t_ns).tolist()) <= NS_30HZ
        np.testing.assert_array_equal(depth.t_ns, conf.t_ns)
        starts.append(int(depth.t_ns[0]))
    assert starts == sorted(starts) and len(set(starts)) == len(starts)


def test_paper_scale_counts_are_the_papers() -> None:
    scans, route = plan("paper")
    for split in ("train", "test", "vote"):  # seed 002 §5.1: 10 scans × 180 images per class
        for cls in range(5):
            mine = [s for s in scans if s.split == split and s.cls == cls]
            assert len(mine) == 10 and {s.frames for s in mine} == {180}
        assert sum(s.frames for s in scans if s.split == split) == 9000
    assert [s.label for s in route] == list(ROUTE) and {s.binning for s in scans} == {1}
    depth, conf, _ = scan(0, 3, 0, 0, frames=1)
    assert depth.shape == conf.shape == (1, 240, 320)


def test_same_seed_same_frames_and_bytes(tmp_path: Path) -> None:
    a = scan(7, 3, 2, 0, frames=6, binning=5)
    b = scan(7, 3, 2, 0, frames=6, binning=5)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], scan(8, 3, 2, 0, frames=6, binning=5)[0])
    sub = scan(7, 3, 2, 0, frames=6, binning=5, stride=3)  # frames render independently
    np.testing.assert_array_equal(sub[0], a[0][::3])
    digests = []
    for name in ("x", "y"):
        rec = next(generate(5, "small"))
        digests.append(hashlib.sha256(write_recording(rec, tmp_path / name).read_bytes()).digest())
    assert digests[0] == digests[1]


def _frontal(r: float, albedo: float = 0.8, cos: float = 1.0, **kw: float) -> tuple[
    np.ndarray, np.ndarray]:  # fmt: skip
    """A 100×100 patch on the optical axis at range ``r`` (m), seen by the sensor model."""
    shape = (100, 100)
    rays = np.zeros((*shape, 3))
    rays[..., 2] = 1.0
    return ds325.measure(np.random.default_rng(1), np.full(shape, r), np.full(shape, cos),
                         np.full(shape, albedo), rays, ds325.SensorParams(**kw))  # fmt: skip


def test_confidence_is_the_amplitude_inside_the_working_range() -> None:
    # gain 100 counts·m² × albedo 0.8 / r²: 889 at 0.3 m, 320 at 0.5 m (speckle median 1)
    for r, want in ((0.3, 888.9), (0.5, 320.0)):
        depth, conf = _frontal(r)
        assert np.median(conf) == pytest.approx(want, rel=0.03)
        assert (depth > 0).all() and np.median(depth) == pytest.approx(r * 1000, abs=2)
    bright = np.median(_frontal(0.5)[1])
    assert np.median(_frontal(0.5, albedo=0.1)[1]) < bright / 6  # dark surface
    assert np.median(_frontal(0.5, cos=0.2)[1]) < bright / 4  # oblique surface


def test_confidence_is_low_and_depth_invalid_outside_015_to_1_m() -> None:
    floor = ds325.SensorParams().conf_floor
    for r in (0.1, 0.14, 1.3, 1.6):  # saturated below 0.15 m, rolled off beyond 1 m
        depth, conf = _frontal(r)
        assert np.median(conf) < floor
        assert (depth == 0).mean() > 0.9
    depth, conf = _frontal(0.9)
    assert np.median(conf) > 4 * floor and (depth > 0).mean() > 0.99


def test_level_ground_frame_confidence_falls_with_range() -> None:
    depth, conf, _ = scan(0, 0, 0, 0, frames=1)  # level ground, 320×240
    floor = ds325.SensorParams().conf_floor
    near, far = slice(200, 240), slice(0, 30)  # bottom rows ~0.3 m away, top rows > 1 m
    assert np.median(conf[0, near]) > 10 * floor and (depth[0, near] > 0).mean() > 0.99
    assert np.median(conf[0, far]) < floor and (depth[0, far] > 0).mean() < 0.1
    assert (conf[0][depth[0] == 0] < floor).mean() > 0.97  # invalid pixels have low confidence


def _world(kind: str) -> ds325.World:
    """Floor z = 0; stairs of 0.16 m rise, 0.30 m run, 2 m wide, albedo 0.45."""
    rows: list[tuple[float, ...]] = [(-3, -5, -1, 15 if kind != "down" else 0.35, 5, 0)]
    for k in range(4):
        if kind == "up":  # risers at x = 0.30, 0.60, ... m
            rows.append((0.3 + 0.3 * k, -1, -1, 15, 1, 0.16 * (k + 1)))
        if kind == "down":  # nosings at x = 0.35, 0.65, ... m
            rows.append((0.35 + 0.3 * k, -1, -3, 0.65 + 0.3 * k, 1, -0.16 * (k + 1)))
    if kind == "down":
        rows.append((0.35, -5, -3, 15, 5, -0.64))
    b = np.array(rows, dtype=float)
    return ds325.World(b[:, :3], b[:, 3:], np.full(len(b), 0.45), np.zeros(len(b), bool))


def _column_profile(depth: np.ndarray) -> np.ndarray:
    """Median valid depth (mm) of the central 121 columns per row, bottom row first."""
    band = depth[::-1, 100:221].astype(float)
    return np.array([np.median(r[r > 0]) if (r > 0).mean() > 0.5 else np.nan for r in band])


def test_stairs_are_visible_as_depth_steps() -> None:
    # Camera 0.25 m over the floor, no tilt beyond the mount's 60°. Going up the image:
    # level floor: depth rises smoothly; stair up: each riser in view (two: the second
    # reaches above the camera) makes the depth fall again; stair down: the first nosing
    # (z 0.43 m) hides the tread behind it (z 0.70 m): one jump; the next nosing's tread lies
    # beyond 1 m, out of the working range.
    pose = ds325.Poses(np.array([[0.0, 0.0, 0.25]]), np.zeros(1), np.zeros(1), np.zeros(1))
    counts = {}
    for kind in ("level", "up", "down"):
        depth, _ = ds325.render(_world(kind), pose, np.arange(1), [0, 0, 0, 0])
        prof = _column_profile(depth[0])
        ok = np.flatnonzero(np.isfinite(prof))
        filled = np.interp(np.arange(ok[0], ok[-1] + 1), ok, prof[ok])
        risers = len(find_peaks(filled, prominence=15)[0])
        jumps = int(np.sum(np.diff(prof[ok]) > 150))
        counts[kind] = (risers, jumps)
    assert counts == {"level": (0, 0), "up": (2, 0), "down": (0, 1)}


def _fall_mm(depth: np.ndarray) -> float:
    """How far (mm) the well-lit column profile falls below its running maximum going up."""
    band = depth[::-1, 100:221].astype(float)
    prof = np.array([np.median(r[r > 0]) for r in band if (r > 0).mean() > 0.95])
    return float(np.max(np.maximum.accumulate(prof) - prof))


def test_preset_stair_up_frames_show_risers() -> None:
    # A riser seen by the 60° camera makes the depth fall by rise·cos 60° = 80 mm over its
    # height; a floor's profile only rises (noise of the 121-column median: a few mm).
    up = [_fall_mm(f) for sc in range(3) for f in scan(0, 3, sc, 0, 180, stride=90)[0]]
    level = [_fall_mm(f) for sc in range(3) for f in scan(0, 0, sc, 0, 180, stride=90)[0]]
    assert np.mean(up) > 25 and min(up) > 10
    assert np.mean(level) < 15


def test_splits_use_disjoint_scenes(small: list[SynthRecording]) -> None:
    splits = ("train", "test", "vote")
    for groups in (
        {s: {r.group for r in small if r.split == s} for s in splits},
        {s: {sp.group for sp in plan("paper")[0] if sp.split == s} for s in splits},
    ):
        assert not groups["train"] & groups["test"]
        assert not groups["train"] & groups["vote"] and not groups["test"] & groups["vote"]
    paper = plan("paper")[0]
    assert len({sp.group for sp in paper}) == len(paper) == 150  # one scene per scan
    assert len({r.group for r in small if r.split == "train" and r.label == "uneven"}) == 2


def test_route_segments_cover_the_route(small: list[SynthRecording]) -> None:
    route = small[-1]
    segments = parse_segments(str(route.params["segments"]))
    assert [s[0] for s in segments] == list(ROUTE)
    assert segments[0][1] == 0 and segments[-1][2] == len(route.streams[0]) == 90
    assert all(a[2] == b[1] for a, b in itertools.pairwise(segments))
    assert parse_segments("stair_down:0-180,level_ground:180-360") == [
        ("stair_down", 0, 180), ("level_ground", 180, 360),
    ]  # fmt: skip


def test_small_recordings_ingest_with_confidence(
    small: list[SynthRecording], tmp_path: Path
) -> None:
    recs = [small[0], small[-1]]
    written = [(write_recording(r, tmp_path / "ds"), r) for r in recs]
    write_manifest(tmp_path / "ds", written)
    summary = ingest(tmp_path / "ds", tmp_path / "cap")
    rows = {row["label"]: row for row in summary.recordings}
    assert dict(rows["level_ground"]["tables"]) == {"depth": 20}
    assert dict(rows["route"]["tables"]) == {"depth": 90}
    assert rows["level_ground"]["group"] == "level_ground-scene00"
    rid = rows["level_ground"]["recording_id"]
    first = pq.read_table(tmp_path / "cap" / "depth" / f"{rid}.parquet").to_pylist()[0]
    mm = small[0].streams[0].fields["data"][0]
    want = np.where(mm == 0, np.nan, mm.astype(np.float32) * np.float32(0.001))
    np.testing.assert_array_equal(row_array(first, "depth", "depth"), want)
    np.testing.assert_array_equal(confidence_array(first), small[0].streams[1].fields["data"][0])
