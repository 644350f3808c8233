"""The command line: exit codes, --json, --keep-going, re-runs, help on every command."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from terrainctl.cli import app

from .conftest import DATASET, recordings

runner = CliRunner()


def _invoke(*args: str) -> tuple[int, str, str]:
    """Run the CLI like the console script does (TerrainctlError → its exit code)."""
    from terrainctl.errors import TerrainctlError

    result = runner.invoke(app, list(args))
    if isinstance(result.exception, TerrainctlError):
        return result.exception.exit_code, result.stdout, str(result.exception)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result.exit_code, result.stdout, result.stderr


def _commands() -> list[str]:
    group = typer.main.get_command(app)
    return sorted(group.commands)  # type: ignore[attr-defined]


def test_every_command_has_help() -> None:
    assert "ingest" in _commands()
    for name in ["", *_commands()]:
        result = runner.invoke(app, [*([name] if name else []), "--help"])
        assert result.exit_code == 0, name
        assert "Usage" in result.stdout
        if name:
            group = typer.main.get_command(app)
            assert group.commands[name].help, f"{name} has no help text"  # type: ignore[attr-defined]


def test_version() -> None:
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0 and result.stdout.startswith("terrainctl ")


def test_ingest_json_summary(tmp_path: Path) -> None:
    code, stdout, _ = _invoke(
        "ingest", str(DATASET / "sand"), "-o", str(tmp_path / "out"), "--json"
    )
    assert code == 0
    doc = json.loads(stdout)
    assert doc["counts"] == {"ingested": 3, "unchanged": 0, "failed": 0}
    assert doc["labels"] == {} and doc["unlabelled"] == 3  # files directly under the root
    by_source = {r["source"]: r for r in doc["recordings"]}
    assert by_source["raw_ros1.mcap"]["tables"] == {"ft": 20, "imu": 10, "joints": 6}
    assert by_source["raw_ros1.mcap"]["status"] == "ingested"
    topics = {t["topic"]: t["count"] for t in by_source["raw_json.mcap"]["topics"]}
    assert topics == {"/foot/ft": 20, "/imu": 10}


def test_rerun_skips_unchanged_and_force_redoes(tmp_path: Path) -> None:
    out = tmp_path / "out"
    ds = tmp_path / "ds"
    shutil.copytree(DATASET / "sand", ds / "sand")
    assert _invoke("ingest", str(ds), "-o", str(out), "--json")[0] == 0
    _, stdout, _ = _invoke("ingest", str(ds), "-o", str(out), "--json")
    doc = json.loads(stdout)
    # one word for one thing: the table's status column and footer say unchanged too
    assert doc["counts"] == {"ingested": 0, "unchanged": 3, "failed": 0}
    assert {r["status"] for r in doc["recordings"]} == {"unchanged"}
    _, stdout, _ = _invoke("ingest", str(ds), "-o", str(out))
    assert "0 ingested, 3 unchanged, 0 failed" in stdout and "skipped" not in stdout
    assert stdout.count("│ unchanged ") == 3
    _, stdout, _ = _invoke("ingest", str(ds), "-o", str(out), "--json", "--force")
    assert json.loads(stdout)["counts"] == {"ingested": 3, "unchanged": 0, "failed": 0}
    # a removed recording disappears from the index and its tables are pruned
    old = {r["source"]: r["recording_id"] for r in recordings(out)}
    (ds / "sand" / "raw_json.mcap").unlink()
    assert _invoke("ingest", str(ds), "-o", str(out))[0] == 0
    assert {r["source"] for r in recordings(out)} == {"sand/ft_table.parquet", "sand/raw_ros1.mcap"}
    assert not list(out.rglob(f"{old['sand/raw_json.mcap']}.parquet"))


def test_label_from_pattern_and_label_counts(tmp_path: Path) -> None:
    # DATASET/<robot>/<terrain>/<run>: the first level would label every run "vulpi"
    ds = tmp_path / "ds"
    shutil.copytree(DATASET / "sand", ds / "vulpi" / "sand")
    shutil.copytree(DATASET / "gravel" / "split_ros2", ds / "vulpi" / "gravel" / "split_ros2")
    code, stdout, _ = _invoke(
        "ingest", str(ds), "-o", str(tmp_path / "o"), "--label-from", "{_}/{label}/{_}", "--json"
    )
    assert code == 0
    doc = json.loads(stdout)
    assert doc["labels"] == {"gravel": 1, "sand": 3} and doc["unlabelled"] == 0
    assert {r["source"]: r["label"] for r in doc["recordings"]}[
        "vulpi/gravel/split_ros2"
    ] == "gravel"
    code, stdout, _ = _invoke("ingest", str(ds), "-o", str(tmp_path / "o"))
    assert "labels (recordings): vulpi 4" in stdout  # without the pattern: the first level
    # a path that does not match names the pattern and the path
    code, _, message = _invoke(
        "ingest", str(ds), "-o", str(tmp_path / "o2"), "--label-from", "{label}/{_}"
    )
    assert code == 2
    assert "--label-from '{label}/{_}': recording 'vulpi/gravel/split_ros2' does not" in message
    code, _, message = _invoke("ingest", str(ds), "-o", str(tmp_path / "o3"), "--label-from", "{x}")
    assert code == 2 and "needs {label} exactly once" in message


def test_piped_output_keeps_a_table_row_on_one_line(tmp_path: Path) -> None:
    code, stdout, _ = _invoke("ingest", str(DATASET / "grass"), "-o", str(tmp_path / "o"))
    assert code == 0
    # rich would wrap at 80 columns when stdout is not a terminal
    assert "camera_info:2 cloud:4 depth:7 ft:25 imu:10 joints:6 rgb:8" in stdout
    assert max(len(line) for line in stdout.splitlines()) > 80


def test_keep_going_exit_code_and_error_line(tmp_path: Path) -> None:
    ds = tmp_path / "ds"
    shutil.copytree(DATASET / "sand", ds / "sand")
    (ds / "sand" / "zzz.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 64)
    code, stdout, stderr = _invoke("ingest", str(ds), "-o", str(tmp_path / "o1"), "--keep-going")
    assert code == 1
    assert "2 ingested" not in stdout and "3 ingested, 0 unchanged, 1 failed" in stdout
    assert "zzz.mcap" in stderr
    code, _, message = _invoke("ingest", str(ds), "-o", str(tmp_path / "o2"))
    assert code == 3 and "zzz.mcap" in message and "\n" not in message


def test_usage_errors(tmp_path: Path) -> None:
    code, _, message = _invoke("ingest", str(DATASET), "-o", str(tmp_path), "--topic", "force=/x")
    assert code == 2 and "unknown modality 'force'" in message
    code, _, message = _invoke("ingest", str(tmp_path / "missing"), "-o", str(tmp_path / "o"))
    assert code == 2 and "no such file or directory" in message
    code, _, message = _invoke("ingest", str(DATASET), "-o", str(tmp_path), "--ros-distro", "x")
    assert code == 2 and "--ros-distro 'x' is not one of humble" in message


def test_topic_override_takes_only_that_topic(tmp_path: Path) -> None:
    code, stdout, _ = _invoke(
        "ingest", str(DATASET / "grass" / "full_ros2.mcap"), "-o", str(tmp_path / "o"),
        "--topic", "ft=/foot/wrench", "--json",
    )  # fmt: skip
    assert code == 0
    (row,) = json.loads(stdout)["recordings"]
    assert row["tables"]["ft"] == 5
    modality = {t["topic"]: t["modality"] for t in row["topics"]}
    assert modality["/foot/wrench"] == "ft" and modality["/foot/ft"] is None


def test_manifest_with_ranges_splits_groups_and_params(tmp_path: Path) -> None:
    ds = tmp_path / "ds"
    shutil.copytree(DATASET / "sand", ds / "raw")
    (ds / "manifest.csv").write_text(
        "file,label,start,end,split,group,v_lift,v_down\n"
        "raw/raw_ros1.mcap,grit,0.0,0.05,train,run1,0.8,0.6\n"
        "raw/raw_ros1.mcap,grit,0.05,,test,run1,0.8,0.6\n"
    )
    code, stdout, _ = _invoke("ingest", str(ds), "-o", str(tmp_path / "o"), "--json")
    assert code == 0
    first, second = json.loads(stdout)["recordings"]
    assert (first["label"], first["split"], first["group"]) == ("grit", "train", "run1")
    assert first["params"] == {"v_down": 0.6, "v_lift": 0.8}
    ft_first = first["tables"]["ft"]
    assert ft_first == 10  # 200 Hz for 0.05 s, start inclusive, end exclusive
    assert ft_first + second["tables"]["ft"] == 20
    assert first["recording_id"] != second["recording_id"]
    in_range = {t["topic"]: (t["count"], t["in_range"]) for t in first["topics"]}
    assert in_range["/foot/ft"] == (20, 10)


def _digest(folder: Path) -> dict[str, str]:
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*")) if p.is_file()
    }  # fmt: skip


@pytest.mark.parametrize("source", ["grass", "gravel", "sand"])
def test_same_inputs_same_bytes(tmp_path: Path, source: str) -> None:
    for name in ("a", "b"):
        assert _invoke("ingest", str(DATASET / source), "-o", str(tmp_path / name))[0] == 0
    assert _digest(tmp_path / "a") == _digest(tmp_path / "b")
