"""Simulated streams → real log files → ingest: every value survives, in every format."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from terrainctl.io.synth_writer import write_manifest, write_recording
from terrainctl.io.tables import confidence_array, row_array
from terrainctl.stages.ingest import ingest
from terrainctl.synthetic.streams import Stream, SynthRecording, stamps

T0 = 1_700_000_000 * 10**9


def _recording() -> SynthRecording:
    rng = np.random.default_rng(3)
    n = 12
    depth = rng.integers(0, 3000, size=(3, 4, 5)).astype(np.uint16)
    conf = rng.integers(0, 1000, size=(3, 4, 5)).astype(np.uint16)
    clouds = [rng.normal(size=(k + 2, 3)).astype(np.float32) for k in range(3)]
    clouds[1][0] = np.nan
    streams = [
        Stream(
            "/foot/ft",
            "wrench",
            stamps(T0, n, 200.0),
            {"force": rng.normal(size=(n, 3)), "torque": rng.normal(size=(n, 3))},
            "foot",
        ),
        Stream(
            "/imu",
            "imu",
            stamps(T0 + 1, 5, 100.0),
            {
                "orientation": np.tile([0.0, 0.0, 0.0, 1.0], (5, 1)),
                "angular_velocity": rng.normal(size=(5, 3)),
                "linear_acceleration": rng.normal(size=(5, 3)) + np.array([0, 0, 9.81]),
            },
            "base",
        ),
        Stream(
            "/joints",
            "joint_state",
            stamps(T0 + 2, 4, 50.0),
            {
                "name": ["a", "b"],
                "position": rng.normal(size=(4, 2)),
                "velocity": rng.normal(size=(4, 2)),
                "effort": rng.normal(size=(4, 2)),
            },
        ),
        Stream(
            "/ds325/depth", "image", stamps(T0 + 3, 3, 30.0), {"encoding": "16UC1", "data": depth}
        ),
        Stream(
            "/ds325/confidence",
            "image",
            stamps(T0 + 3, 3, 30.0),
            {"encoding": "16UC1", "data": conf},
        ),
        Stream(
            "/kinect/rgb",
            "image",
            stamps(T0 + 4, 2, 30.0),
            {"encoding": "rgb8", "data": rng.integers(0, 255, (2, 3, 4, 3)).astype(np.uint8)},
        ),
        Stream("/kinect/points", "cloud", stamps(T0 + 5, 3, 30.0), {"points": clouds}),
        Stream(
            "/kinect/camera_info",
            "camera_info",
            stamps(T0 + 6, 1, 1.0),
            {
                "height": 480,
                "width": 640,
                "k": np.arange(9.0),
                "d": np.zeros(5),
                "r": np.eye(3).ravel(),
                "p": np.arange(12.0),
            },
        ),
        Stream(
            "/gait/events",
            "gait_event",
            stamps(T0, 4, 0.5),
            {
                "event": ["step_start", "step_end", "step_start", "step_end"],
                "index": np.array([0, 0, 1, 1]),
                "leg": np.array([2, 2, 2, 2]),
            },
        ),
    ]
    params: dict[str, float | str] = {"v_lift": 0.8, "gait": "wave"}
    return SynthRecording("trial_0", "grass", streams, split="train", group="g0", params=params)


@pytest.mark.parametrize("fmt", ["mcap", "db3", "bag1"])
def test_every_stream_kind_round_trips_through_ingest(tmp_path: Path, fmt: str) -> None:
    rec = _recording()
    path = write_recording(rec, tmp_path / "ds", fmt)
    write_manifest(tmp_path / "ds", [(path, rec)])
    summary = ingest(tmp_path / "ds", tmp_path / "cap")
    (row,) = summary.recordings
    assert row["error"] is None, row["error"]
    assert (row["label"], row["split"], row["group"]) == ("grass", "train", "g0")
    assert dict(row["tables"]) == {
        "ft": 12, "imu": 5, "joints": 4, "depth": 3, "rgb": 2, "cloud": 3, "camera_info": 1,
        "gait": 4,
    }  # fmt: skip
    rid = row["recording_id"]

    def table(modality: str) -> list[dict[str, object]]:
        rows: list[dict[str, object]] = pq.read_table(
            tmp_path / "cap" / modality / f"{rid}.parquet"
        ).to_pylist()
        return rows

    s = {st.topic: st for st in rec.streams}
    ft = table("ft")
    assert [r["t_ns"] for r in ft] == s["/foot/ft"].t_ns.tolist()
    np.testing.assert_array_equal(
        [[r["fx"], r["fy"], r["fz"]] for r in ft], s["/foot/ft"].fields["force"]
    )
    imu = table("imu")
    np.testing.assert_array_equal([[r["ax"], r["ay"], r["az"]] for r in imu],
                                  s["/imu"].fields["linear_acceleration"])  # fmt: skip
    joints = table("joints")
    np.testing.assert_array_equal([r["effort"] for r in joints], s["/joints"].fields["effort"])
    depth = table("depth")
    for k, r in enumerate(depth):
        mm = s["/ds325/depth"].fields["data"][k]
        want = np.where(mm == 0, np.nan, mm.astype(np.float32) * np.float32(0.001))
        np.testing.assert_array_equal(row_array(r, "depth", "depth"), want)
        np.testing.assert_array_equal(confidence_array(r), s["/ds325/confidence"].fields["data"][k])
    for k, r in enumerate(table("rgb")):
        np.testing.assert_array_equal(
            row_array(r, "rgb", "rgb"), s["/kinect/rgb"].fields["data"][k]
        )
    for k, r in enumerate(table("cloud")):
        pts = s["/kinect/points"].fields["points"][k]
        np.testing.assert_array_equal(
            row_array(r, "points", "cloud"), pts[np.isfinite(pts).all(axis=1)]
        )
    (info,) = table("camera_info")
    assert info["k"] == list(np.arange(9.0)) and info["width"] == 640
    gait = table("gait")
    assert [(g["event"], g["index"], g["leg"]) for g in gait] == [
        ("step_start", 0, 2), ("step_end", 0, 2), ("step_start", 1, 2), ("step_end", 1, 2),
    ]  # fmt: skip


def test_writer_is_deterministic(tmp_path: Path) -> None:
    digests = []
    for name in ("a", "b"):
        path = write_recording(_recording(), tmp_path / name, "mcap")
        digests.append(hashlib.sha256(path.read_bytes()).hexdigest())
    assert digests[0] == digests[1]


def test_manifest_lists_params(tmp_path: Path) -> None:
    rec = _recording()
    path = write_recording(rec, tmp_path, "mcap")
    manifest = write_manifest(tmp_path, [(path, rec)]).read_text()
    assert 'file = "grass/trial_0.mcap"' in manifest
    assert 'params = { gait = "wave", v_lift = 0.8 }' in manifest
