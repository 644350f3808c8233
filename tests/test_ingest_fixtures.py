"""Every number written is the number ingested: the fixture dataset, field by field.

The ground truth is ``fixtures/make_fixtures.py``'s ``expected_messages()``, the values the
generator serialised with the real writers (rosbags, mcap, pyarrow).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from terrainctl.io.tables import confidence_array, row_array, stored_array

from .conftest import recordings

ALL = (
    "/foot/ft", "/foot/wrench", "/imu", "/joint_states", "/depth/image", "/depth/confidence",
    "/depth32/image", "/cloud", "/camera/rgb", "/camera/compressed", "/camera/camera_info",
    "/chatter",
)  # fmt: skip
FILE_TOPICS: dict[str, tuple[str, ...]] = {
    "grass/bare.db3": ALL,
    "grass/full_ros2.mcap": ALL,
    "grass/full_ros2_sqlite": ALL,
    "gravel/full_ros1.bag": ALL,
    "gravel/full_ros1_bz2.bag": ALL,
    "gravel/full_ros1_lz4.bag": ALL,
    "gravel/split_ros2": ("/foot/ft", "/imu"),
    "sand/raw_ros1.mcap": ("/foot/ft", "/imu", "/joint_states"),
    "sand/raw_json.mcap": ("/foot/ft", "/imu"),
    "sand/ft_table.parquet": ("/foot/ft",),
}
FORMATS = {
    "grass/bare.db3": "ros2-sqlite3",
    "grass/full_ros2.mcap": "mcap",
    "grass/full_ros2_sqlite": "ros2-bag-dir",
    "gravel/full_ros1.bag": "ros1-bag",
    "gravel/split_ros2": "ros2-bag-dir",
    "sand/ft_table.parquet": "parquet",
}
MODALITY = {
    "/foot/ft": "ft", "/foot/wrench": "ft", "/imu": "imu", "/joint_states": "joints",
    "/depth/image": "depth", "/depth/confidence": "confidence", "/depth32/image": "depth",
    "/cloud": "cloud", "/camera/rgb": "rgb", "/camera/compressed": "rgb",
    "/camera/camera_info": "camera_info", "/chatter": None,
}  # fmt: skip
SCALARS = {
    "ft": ("fx", "fy", "fz", "tx", "ty", "tz"),
    "imu": ("qx", "qy", "qz", "qw", "gx", "gy", "gz", "ax", "ay", "az",
            "orientation_cov", "angular_velocity_cov", "linear_acceleration_cov"),
    "joints": ("name", "position", "velocity", "effort"),
    "camera_info": ("height", "width", "distortion_model", "d", "k", "r", "p"),
}  # fmt: skip


def _row_of(captures: Path, source: str) -> dict[str, Any]:
    (row,) = [r for r in recordings(captures) if r["source"] == source]
    return row


def _rows(captures: Path, modality: str, rid: str, topic: str) -> list[dict[str, Any]]:
    path = captures / modality / f"{rid}.parquet"
    rows = pq.read_table(path).to_pylist()
    return [r for r in rows if r["topic"] == topic]


def _topic_in_table(source: str, topic: str) -> str:
    return f"parquet:{Path(source).name}" if source.endswith(".parquet") else topic


@pytest.mark.parametrize("source", sorted(FILE_TOPICS))
def test_recording_counts_match_the_generator(
    fixture_captures: Path, expected: dict[str, list[dict[str, Any]]], source: str
) -> None:
    row = _row_of(fixture_captures, source)
    assert row["error"] is None
    assert row["label"] == source.split("/", maxsplit=1)[0]
    if source in FORMATS:
        assert row["format"] == FORMATS[source]
    counts = {t["topic"]: t for t in row["topics"]}
    wanted = {_topic_in_table(source, t): len(expected[t]) for t in FILE_TOPICS[source]}
    assert {t: c["count"] for t, c in counts.items()} == wanted
    assert all(c["index_count"] == c["count"] for c in counts.values())
    for topic in FILE_TOPICS[source]:
        modality = "ft" if source.endswith(".parquet") else MODALITY[topic]
        assert counts[_topic_in_table(source, topic)]["modality"] == modality
    assert row["n_messages"] == sum(wanted.values())


@pytest.mark.parametrize("source", sorted(FILE_TOPICS))
def test_scalar_tables_match_field_by_field(
    fixture_captures: Path, expected: dict[str, list[dict[str, Any]]], source: str
) -> None:
    rid = _row_of(fixture_captures, source)["recording_id"]
    for topic in FILE_TOPICS[source]:
        modality = MODALITY[topic]
        if modality not in SCALARS:
            continue
        got = _rows(fixture_captures, modality, rid, _topic_in_table(source, topic))
        want = expected[topic]
        assert len(got) == len(want), topic
        for g, w in zip(got, want, strict=True):
            assert g["t_ns"] == w["t_ns"], topic
            if not source.endswith(".parquet"):
                assert g["log_time_ns"] == w["log_time_ns"], topic
                assert g["frame_id"] == w["frame_id"], topic
            for key in SCALARS[modality]:
                assert g[key] == w[key], (topic, key)
            assert g["recording_id"] == rid
            assert g["label"] == source.split("/", maxsplit=1)[0]


FULL = sorted(s for s, topics in FILE_TOPICS.items() if topics == ALL)


@pytest.mark.parametrize("source", FULL)
def test_depth_frames_and_confidence_maps(
    fixture_captures: Path, expected: dict[str, list[dict[str, Any]]], source: str
) -> None:
    rid = _row_of(fixture_captures, source)["recording_id"]
    got = _rows(fixture_captures, "depth", rid, "/depth/image")
    assert len(got) == len(expected["/depth/image"])
    for g, w, c in zip(got, expected["/depth/image"], expected["/depth/confidence"], strict=True):
        depth = row_array(g, "depth", "depth")
        assert depth.dtype == np.float32
        # stored as the sensor's uint16 mm (half the bytes of float32 m), scale in the row
        stored = stored_array(g, "depth", "depth")
        assert g["depth_dtype"] == "<u2" and g["depth_scale"] == 0.001
        assert len(g["depth"]) == 2 * depth.size
        want_m = np.where(stored == 0, np.nan, stored.astype(np.float32) * np.float32(0.001))
        np.testing.assert_array_equal(depth, want_m)  # the float32 metres ingest stored before
        np.testing.assert_allclose(depth, np.array(w["depth_m"], dtype=np.float64), rtol=1e-6)
        assert g["source_encoding"] == "16UC1"
        conf = confidence_array(g)
        assert conf is not None and conf.dtype == np.uint16
        np.testing.assert_array_equal(conf, np.array(c["confidence"]))
    got32 = _rows(fixture_captures, "depth", rid, "/depth32/image")
    for g, w in zip(got32, expected["/depth32/image"], strict=True):
        np.testing.assert_array_equal(
            row_array(g, "depth", "depth"), np.array(w["depth_m"], dtype=np.float32)
        )
        assert g["depth_dtype"] == "<f4" and g["depth_scale"] == 1.0
        assert confidence_array(g) is None
    assert len(got32) == len(expected["/depth32/image"])


@pytest.mark.parametrize("source", FULL)
def test_point_clouds_of_every_layout(
    fixture_captures: Path, expected: dict[str, list[dict[str, Any]]], source: str
) -> None:
    rid = _row_of(fixture_captures, source)["recording_id"]
    got = _rows(fixture_captures, "cloud", rid, "/cloud")
    assert len(got) == len(expected["/cloud"])
    for g, w in zip(got, expected["/cloud"], strict=True):
        points = row_array(g, "points", "cloud")
        np.testing.assert_array_equal(
            points, np.array(w["points"], dtype=np.float32).reshape(-1, 3)
        )
        assert (g["n_dropped"], g["source_height"], g["source_width"]) == (
            w["n_dropped"], w["source_height"], w["source_width"],
        )  # fmt: skip


@pytest.mark.parametrize("source", FULL)
def test_rgb_images_of_every_encoding(
    fixture_captures: Path, expected: dict[str, list[dict[str, Any]]], source: str
) -> None:
    rid = _row_of(fixture_captures, source)["recording_id"]
    for topic, key in (("/camera/rgb", "encoding"), ("/camera/compressed", "format")):
        got = _rows(fixture_captures, "rgb", rid, topic)
        assert len(got) == len(expected[topic])
        for g, w in zip(got, expected[topic], strict=True):
            np.testing.assert_array_equal(
                row_array(g, "rgb", "rgb"), np.array(w["rgb"], dtype=np.uint8)
            )
            assert g["source_encoding"] == w[key]
            assert g["t_ns"] == w["t_ns"]


def test_tables_carry_their_layout_in_metadata(fixture_captures: Path) -> None:
    rid = _row_of(fixture_captures, "grass/full_ros2.mcap")["recording_id"]
    meta = pq.read_schema(fixture_captures / "depth" / f"{rid}.parquet").metadata
    assert meta[b"terrainctl.modality"] == b"depth"
    assert b'"depth": ["depth_dtype", ["height", "width"]]' in meta[b"terrainctl.arrays"]
