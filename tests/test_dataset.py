"""Dataset layouts: label directories, manifests, terrainctl.toml, Parquet column mapping."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from terrainctl.errors import ReaderError
from terrainctl.io.dataset import discover
from terrainctl.stages.ingest import ingest

from .conftest import DATASET, recordings


def test_label_directories_and_bag_directories() -> None:
    specs = {s.source: s.label for s in discover(DATASET)}
    assert specs["grass/full_ros2_sqlite"] == "grass"  # a bag directory is one recording
    assert "grass/full_ros2_sqlite/full_ros2_sqlite.db3" not in specs
    assert specs["gravel/split_ros2"] == "gravel"
    assert len(specs) == 10


def test_format_is_detected_by_content_not_extension(tmp_path: Path) -> None:
    ds = tmp_path / "ds" / "grit"
    ds.mkdir(parents=True)
    (ds / "renamed.dat").write_bytes((DATASET / "gravel" / "full_ros1.bag").read_bytes())
    summary = ingest(tmp_path / "ds", tmp_path / "out")
    (row,) = summary.recordings
    assert row["format"] == "ros1-bag" and row["n_messages"] == 69 and row["label"] == "grit"


def test_manifest_toml(tmp_path: Path) -> None:
    (tmp_path / "manifest.toml").write_text(
        f"""
[[recordings]]
file = "{DATASET / "sand" / "raw_json.mcap"}"
label = "sand"
split = "test"
group = "session-2"
params = {{ v_lift = 0.8, v_down = 0.4, gait = "wave" }}
"""
    )
    ingest(tmp_path, tmp_path / "out")
    (row,) = recordings(tmp_path / "out")
    assert (row["label"], row["split"], row["group"]) == ("sand", "test", "session-2")
    assert row["params"] == '{"gait": "wave", "v_down": 0.4, "v_lift": 0.8}'
    ft = pq.read_table(tmp_path / "out" / "ft" / f"{row['recording_id']}.parquet")
    assert set(ft["split"].to_pylist()) == {"test"} and set(ft["group"].to_pylist()) == {
        "session-2"
    }


def _force_table(path: Path) -> None:
    n = 4
    pq.write_table(
        pa.table({
            "stamp": pa.array([10, 20, 30, 40], pa.int64()),
            **{f"force_{a}": pa.array([float(i) for i in range(n)]) for a in "xyz"},
            **{f"torque_{a}": pa.array([0.5] * n) for a in "xyz"},
        }),
        path,
    )  # fmt: skip


def test_parquet_mapped_by_the_dataset_config(tmp_path: Path) -> None:
    ds = tmp_path / "ds"
    (ds / "rocks").mkdir(parents=True)
    _force_table(ds / "rocks" / "ft.parquet")
    with pytest.raises(ReaderError, match="cannot tell which modality"):
        ingest(ds, tmp_path / "o1")
    mapping = "\n".join(
        f'{c}{a} = "{n}_{a}"' for c, n in (("f", "force"), ("t", "torque")) for a in "xyz"
    )
    (ds / "terrainctl.toml").write_text(
        f'[parquet]\nmodality = "ft"\n[parquet.columns]\nt_ns = "stamp"\n{mapping}\n'
    )
    ingest(ds, tmp_path / "o2")
    (row,) = recordings(tmp_path / "o2")
    table = pq.read_table(tmp_path / "o2" / "ft" / f"{row['recording_id']}.parquet")
    assert table["t_ns"].to_pylist() == [10, 20, 30, 40]
    assert table["fy"].to_pylist() == [0.0, 1.0, 2.0, 3.0]
    assert table["tz"].to_pylist() == [0.5] * 4
    assert table["label"].to_pylist() == ["rocks"] * 4


def test_console_script_prints_one_line_and_exits_non_zero(tmp_path: Path) -> None:
    bad = tmp_path / "ds" / "x" / "cut.bag"
    bad.parent.mkdir(parents=True)
    bad.write_bytes((DATASET / "gravel" / "full_ros1.bag").read_bytes()[:5000])
    command = [sys.executable, "-m", "terrainctl", "ingest", str(tmp_path / "ds")]
    proc = subprocess.run(
        [*command, "-o", str(tmp_path / "o")], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 3
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "cut.bag" in lines[0]
    assert "Traceback" not in proc.stderr


def test_sqlite_bag_without_stored_definitions_uses_the_distro_typestore(tmp_path: Path) -> None:
    import sqlite3

    old = tmp_path / "old.db3"
    old.write_bytes((DATASET / "grass" / "bare.db3").read_bytes())
    with sqlite3.connect(old) as conn:
        conn.execute("DROP TABLE message_definitions")
    summary = ingest(old, tmp_path / "out", ros_distro="jazzy")
    (row,) = summary.recordings
    assert row["error"] is None
    assert dict(row["tables"]) == {
        "camera_info": 2, "cloud": 4, "depth": 7, "ft": 25, "imu": 10, "joints": 6, "rgb": 8,
    }  # fmt: skip


def test_hash_ahead_gives_the_same_sha256_and_notices_a_change(tmp_path: Path) -> None:
    import hashlib
    import os

    from terrainctl.io.dataset import _AHEAD, content_sha256, hash_ahead

    log = tmp_path / "a.mcap"
    log.write_bytes(b"x" * 5_000_000)
    want = hashlib.sha256(b"x" * 5_000_000).hexdigest()
    hash_ahead(log)
    assert log.absolute() in _AHEAD
    assert content_sha256(log) == want
    assert log.absolute() not in _AHEAD  # collected once
    hash_ahead(log)
    _AHEAD[log.absolute()][1].join()
    log.write_bytes(b"y" * 5_000_000)
    os.utime(log, ns=(1, 1))  # another stamp even on a coarse clock
    assert content_sha256(log) == hashlib.sha256(b"y" * 5_000_000).hexdigest()
    hash_ahead(tmp_path)  # a folder of logs: left to the recordings' own hashing
    assert tmp_path.absolute() not in _AHEAD
