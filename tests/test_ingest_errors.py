"""Bad input: one clear line naming the file/topic, a non-zero exit, nothing half-written."""

from __future__ import annotations

import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from terrainctl.errors import ConfigError, DatasetError, MessageError, ReaderError
from terrainctl.stages.ingest import ingest

from .bags import image, wrench, write_bag
from .conftest import DATASET, recordings


def _tables(captures: Path) -> list[Path]:
    return sorted(p for p in captures.rglob("*.parquet") if p.name != "recordings.parquet")


def _no_temp_files(captures: Path) -> bool:
    return not [p for p in captures.rglob(".*tmp*")]


def test_malformed_image_is_rejected_and_nothing_is_written(tmp_path: Path) -> None:
    bag = write_bag(
        tmp_path / "ds" / "grass" / "bad.mcap",
        [("/foot/ft", "geometry_msgs/msg/WrenchStamped", wrench(i)) for i in range(5)]
        + [("/cam", "sensor_msgs/msg/Image", image(9, encoding="rgb8", data=bytes(7)))],
    )
    with pytest.raises(MessageError) as info:
        ingest(tmp_path / "ds", tmp_path / "out")
    text = str(info.value)
    assert str(bag) in text and "topic /cam" in text
    assert "7 bytes but height x step = 2 x 9 = 18" in text
    assert _tables(tmp_path / "out") == []
    assert _no_temp_files(tmp_path / "out")
    (row,) = recordings(tmp_path / "out")
    assert row["error"] == text and row["tables"] == []


def test_image_step_smaller_than_row_is_rejected(tmp_path: Path) -> None:
    write_bag(
        tmp_path / "x.mcap", [("/d", "sensor_msgs/msg/Image", image(0, step=4, data=bytes(8)))]
    )
    with pytest.raises(MessageError, match="step 4 is smaller than width x pixel size = 6"):
        ingest(tmp_path / "x.mcap", tmp_path / "out")


def test_cloud_field_outside_point_step_is_rejected(tmp_path: Path) -> None:
    from .bags import STORE, header

    t = STORE.types
    field = t["sensor_msgs/msg/PointField"]
    fields = [
        field(name=n, offset=o, datatype=7, count=1) for n, o in (("x", 0), ("y", 4), ("z", 12))
    ]
    cloud = t["sensor_msgs/msg/PointCloud2"](
        header=header(0), height=1, width=2, fields=fields, is_bigendian=False, point_step=12,
        row_step=24, data=__import__("numpy").zeros(24, dtype="uint8"), is_dense=True,
    )  # fmt: skip
    write_bag(tmp_path / "c.mcap", [("/cloud", "sensor_msgs/msg/PointCloud2", cloud)])
    with pytest.raises(
        MessageError, match="field 'z' \\(offset 12, 4 bytes\\) lies outside point_step 12"
    ):
        ingest(tmp_path / "c.mcap", tmp_path / "out")


@pytest.mark.parametrize("cut", [0.5, 0.9])
def test_truncated_mcap_names_the_file(tmp_path: Path, cut: float) -> None:
    good = write_bag(
        tmp_path / "good.mcap",
        [("/ft", "geometry_msgs/msg/WrenchStamped", wrench(i)) for i in range(300)],
    )
    data = good.read_bytes()
    bad = tmp_path / "ds" / "sand" / "cut.mcap"
    bad.parent.mkdir(parents=True)
    bad.write_bytes(data[: int(len(data) * cut)])
    with pytest.raises(ReaderError) as info:
        ingest(tmp_path / "ds", tmp_path / "out")
    assert str(bad) in str(info.value) and "\n" not in str(info.value)
    assert _tables(tmp_path / "out") == []


def test_truncated_ros1_bag_names_the_file(tmp_path: Path) -> None:
    src = DATASET / "gravel" / "full_ros1_bz2.bag"
    bad = tmp_path / "cut.bag"
    bad.write_bytes(src.read_bytes()[:-3000])
    with pytest.raises(ReaderError, match="cut.bag"):
        ingest(bad, tmp_path / "out")


@pytest.mark.parametrize(("content", "match"), [
    (b"", "file is empty"),
    (b"hello, not a bag at all", "unknown magic bytes"),
    (b"SQLite format 3\x00" + b"\x00" * 200, "cannot be read"),
])  # fmt: skip
def test_empty_and_garbage_files(tmp_path: Path, content: bytes, match: str) -> None:
    path = tmp_path / "ds" / "grass" / "x.bag"
    path.parent.mkdir(parents=True)
    path.write_bytes(content)
    with pytest.raises(ReaderError, match=match):
        ingest(tmp_path / "ds", tmp_path / "out")


def test_keep_going_ingests_the_others_and_lists_the_failure(tmp_path: Path) -> None:
    ds = tmp_path / "ds"
    shutil.copytree(DATASET / "gravel", ds / "gravel")
    (ds / "gravel" / "broken.bag").write_bytes(b"#ROSBAG V2.0\n" + b"\x01" * 100)
    summary = ingest(ds, tmp_path / "out", keep_going=True)
    assert summary.counts() == {"ingested": 4, "skipped": 0, "failed": 1}
    (failed,) = summary.failed
    assert failed["source"] == "gravel/broken.bag" and "broken.bag" in failed["error"]
    rows = {r["source"]: r for r in recordings(tmp_path / "out")}
    assert rows["gravel/broken.bag"]["error"] == failed["error"]
    assert rows["gravel/full_ros1.bag"]["error"] is None
    assert len(_tables(tmp_path / "out")) == 3 * 7 + 2


def test_without_keep_going_the_run_stops_at_the_first_failure(tmp_path: Path) -> None:
    ds = tmp_path / "ds"
    shutil.copytree(DATASET / "gravel", ds / "gravel")
    (ds / "gravel" / "a_broken.bag").write_bytes(b"#ROSBAG V2.0\n")
    with pytest.raises(ReaderError, match="a_broken.bag"):
        ingest(ds, tmp_path / "out")
    (row,) = recordings(tmp_path / "out")
    assert row["source"] == "gravel/a_broken.bag" and row["error"]


def test_configured_topic_absent(tmp_path: Path) -> None:
    ds = tmp_path / "ds"
    shutil.copytree(DATASET / "sand", ds / "sand")
    (ds / "sand" / "ft_table.parquet").unlink()
    (ds / "terrainctl.toml").write_text('[topics]\nft = "/foot/force"\n')
    with pytest.raises(
        ReaderError, match="topic /foot/force \\(configured for ft\\) is not in the file"
    ):
        ingest(ds, tmp_path / "out")


def test_invalid_config_and_manifest_name_the_file(tmp_path: Path) -> None:
    ds = tmp_path / "ds"
    shutil.copytree(DATASET / "sand", ds / "sand")
    (ds / "terrainctl.toml").write_text('[topics]\nforce = "/foot/ft"\n')
    with pytest.raises(ConfigError, match="terrainctl.toml: topics: Additional properties"):
        ingest(ds, tmp_path / "out")
    (ds / "terrainctl.toml").unlink()
    (ds / "manifest.toml").write_text('[[recordings]]\nfile = "sand/raw_json.mcap"\nstart = -1\n')
    with pytest.raises(ConfigError, match="manifest.toml: recordings/0/start: -1 is less than"):
        ingest(ds, tmp_path / "out")
    (ds / "manifest.toml").write_text('[[recordings]]\nfile = "sand/nope.mcap"\n')
    with pytest.raises(DatasetError, match="'sand/nope.mcap' does not exist"):
        ingest(ds, tmp_path / "out")


def test_missing_dataset(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="no such file or directory"):
        ingest(tmp_path / "nothing", tmp_path / "out")


def test_duplicate_content_is_reported(tmp_path: Path) -> None:
    ds = tmp_path / "ds"
    (ds / "a").mkdir(parents=True)
    shutil.copy(DATASET / "sand" / "raw_json.mcap", ds / "a" / "one.mcap")
    shutil.copy(DATASET / "sand" / "raw_json.mcap", ds / "a" / "two.mcap")
    summary = ingest(ds, tmp_path / "out", keep_going=True)
    (failed,) = summary.failed
    assert "same content and range as a/one.mcap" in failed["error"]


def test_nan_values_are_kept_not_dropped(tmp_path: Path) -> None:
    msgs = [wrench(i) for i in range(3)]
    msgs[1].wrench.force.x = float("nan")
    path = write_bag(
        tmp_path / "n.mcap", [("/ft", "geometry_msgs/msg/WrenchStamped", m) for m in msgs]
    )
    ingest(path, tmp_path / "out")
    (table,) = _tables(tmp_path / "out")
    fx = pq.read_table(table)["fx"].to_pylist()
    assert fx[0] == 0.0 and fx[2] == 2.0 and fx[1] != fx[1]
