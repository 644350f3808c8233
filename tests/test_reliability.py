"""Reliability (issue 12): one clean line, never a traceback, no hang, no silent loss.

Each test is one class of defect: damaged message fields, --keep-going past unexpected
exceptions, rich markup in paths, non-regular files, zeroed MCAP data, recordings lost by
features / train, storage lists of bag directories, SQLite URIs, concurrent runs, full
disks, kill -9 and resume, zero-row feature tables, corrupt bz2 chunks.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from terrainctl.cli import main

from .conftest import DATASET, ROOT

PY = sys.executable


def cli(args: list[Any], capsys: pytest.CaptureFixture[str], mp: pytest.MonkeyPatch) -> Any:
    """Run the console-script entry point in-process: (exit code, stdout, stderr)."""
    mp.setattr(sys, "argv", ["terrainctl", *map(str, args)])
    mp.setenv("COLUMNS", "300")
    with pytest.raises(SystemExit) as info:
        main()
    captured = capsys.readouterr()
    code = info.value.code if isinstance(info.value.code, int) else 0
    return code, captured.out, captured.err


def one_error_line(err: str) -> str:
    """The stderr of a failed run: exactly one ``error:`` line, no traceback."""
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


def subprocess_env() -> dict[str, str]:
    return os.environ | {"PYTHONPATH": str(ROOT / "src"), "COLUMNS": "300"}


def json_mcap(path: Path, messages: list[tuple[str, str, dict[str, Any]]]) -> Path:
    """A raw MCAP of JSON messages (the fixtures' writer: mcap's own)."""
    from mcap.writer import Writer

    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as stream:
        writer = Writer(stream)
        writer.start()
        channels: dict[str, int] = {}
        for i, (topic, msgtype, body) in enumerate(messages):
            if topic not in channels:
                sid = writer.register_schema(name=msgtype, encoding="jsonschema", data=b"{}")
                channels[topic] = writer.register_channel(topic, "json", sid)
            t = 1_700_000_000_000_000_000 + i * 10_000_000
            writer.add_message(channels[topic], t, json.dumps(body).encode(), t)
        writer.finish()
    return path


def wrench_json(i: int, **change: Any) -> dict[str, Any]:
    body: dict[str, Any] = {
        "header": {"stamp": {"sec": 1_700_000_000, "nanosec": i}, "frame_id": "foot"},
        "wrench": {"force": {"x": 1.0, "y": 2.0, "z": float(i)},
                   "torque": {"x": 0.0, "y": 0.0, "z": 0.0}},
    }  # fmt: skip
    for key, value in change.items():
        target = body
        *parents, last = key.split(".")
        for part in parents:
            target = target[part]
        if value is None:
            del target[last]
        else:
            target[last] = value
    return body


WRENCH = "geometry_msgs/msg/WrenchStamped"


# 1. converters: every damaged field is the recording's one line ---------------------------


@pytest.mark.parametrize(
    ("change", "field", "expected"),
    [
        ({"wrench": None}, "'wrench' is missing", f"expected a {WRENCH}"),
        ({"header.stamp.sec": 1e30}, "'header.stamp.sec' is 1000000000000000019884624838656",
         "expected an integer in"),
        ({"wrench.force.x": "abc"}, "'force.x' is 'abc' (str)", "expected a number"),
        ({"header.frame_id": 7}, "'header.frame_id' is 7 (int)", "expected a string"),
    ],
)  # fmt: skip
def test_damaged_json_field_is_one_line(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    change: dict[str, Any],
    field: str,
    expected: str,
) -> None:
    messages = [("/foot/ft", WRENCH, wrench_json(i)) for i in range(4)]
    messages.append(("/foot/ft", WRENCH, wrench_json(4, **change)))
    bag = json_mcap(tmp_path / "bad.mcap", messages)
    code, _, err = cli(["ingest", bag, "-o", tmp_path / "out"], capsys, monkeypatch)
    line = one_error_line(err)
    assert code == 3
    assert f"{bag}: topic /foot/ft ({WRENCH}), message at log time 1700000000040000000 ns" in line
    assert f"field {field}" in line and expected in line
    assert not list((tmp_path / "out").rglob("ft/*.parquet"))


def test_renamed_field_in_stored_definition(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    data = bytearray((DATASET / "grass" / "full_ros2.mcap").read_bytes())
    data[data.find(b"distortion_model")] ^= 0x01  # 'eistortion_model' in the stored .msg
    bag = tmp_path / "full_ros2.mcap"
    bag.write_bytes(bytes(data))
    code, _, err = cli(["ingest", bag, "-o", tmp_path / "out"], capsys, monkeypatch)
    line = one_error_line(err)
    assert code == 3
    assert "topic /camera/camera_info (sensor_msgs/msg/CameraInfo)" in line
    assert "message at log time 1700000000010000037 ns" in line
    assert "field 'distortion_model' is missing" in line


# 2. --keep-going goes past any exception of one recording -----------------------------


def _five(tmp_path: Path) -> Path:
    root = tmp_path / "ds" / "sand"
    for name in ("a", "b", "d", "e"):
        messages = [("/foot/ft", WRENCH, wrench_json(i + 10 * ord(name))) for i in range(3)]
        json_mcap(root / f"{name}.mcap", messages)
    json_mcap(root / "c.mcap", [("/foot/ft", WRENCH, wrench_json(0, wrench=None))])
    return tmp_path / "ds"


def test_keep_going_ingests_every_other_recording(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    ds = _five(tmp_path)
    out = tmp_path / "out"
    code, _, err = cli(["ingest", ds, "-o", out, "--keep-going"], capsys, monkeypatch)
    assert code == 1 and "Traceback" not in err
    rows = pq.read_table(out / "recordings.parquet").to_pylist()
    assert [r["source"] for r in rows] == [f"sand/{n}.mcap" for n in "abcde"]
    assert [r["error"] is None for r in rows] == [True, True, False, True, True]
    assert len(list((out / "ft").glob("*.parquet"))) == 4


def test_unexpected_exception_is_internal_error_70(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from terrainctl.io.logs import messages

    real = messages.wrench_row

    def buggy(msg: Any) -> Any:
        if msg.header.stamp.nanosec == 10 * ord("d"):
            raise RuntimeError("a bug")
        return real(msg)

    monkeypatch.setattr(messages, "wrench_row", buggy)
    ds = _five(tmp_path)
    (ds / "sand" / "c.mcap").unlink()
    out = tmp_path / "out"
    args = ["ingest", ds, "-o", out, "--keep-going", "--jobs", "1"]  # the patch is in-process
    code, _, err = cli(args, capsys, monkeypatch)
    assert code == 70 and "Traceback" not in err
    rows = {r["source"]: r for r in pq.read_table(out / "recordings.parquet").to_pylist()}
    assert "internal error (RuntimeError: a bug)" in rows["sand/d.mcap"]["error"]
    assert [s for s, r in rows.items() if r["error"] is None] == [
        "sand/a.mcap", "sand/b.mcap", "sand/e.mcap"
    ]  # fmt: skip
    # without --keep-going: the same one line, exit 70, never a traceback
    code, _, err = cli(["ingest", ds, "-o", tmp_path / "o2", "--jobs", "1"], capsys, monkeypatch)
    assert code == 70 and "RuntimeError: a bug" in one_error_line(err)


# 3. rich markup: paths and hints are printed literally -------------------------------------


def test_brackets_in_paths_and_hints_are_literal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    code, _, err = cli(["ingest", "x[/y].bag", "-o", tmp_path / "o"], capsys, monkeypatch)
    assert code == 2 and "x[/y].bag: no such file" in one_error_line(err)
    ds = tmp_path / "grass[wet]"
    (ds / "g[1]").mkdir(parents=True)
    shutil.copy(DATASET / "sand" / "raw_ros1.mcap", ds / "g[1]" / "run[v2].mcap")
    (ds / "terrainctl.toml").write_text('[topics]\nft = "/nope"\n')
    code, out, err = cli(["ingest", ds, "-o", tmp_path / "o", "--keep-going"], capsys, monkeypatch)
    assert code == 1
    assert "g[1]/run[v2].mcap" in out
    line = one_error_line(err)
    assert f"{ds}/g[1]/run[v2].mcap: topic /nope" in line
    assert "fix [topics] in terrainctl.toml" in line


# 4, 8. non-regular files are refused without being opened ---------------------------------


def test_dev_zero_and_fifo_are_refused_unopened(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    code, _, err = cli(["ingest", "/dev/zero", "-o", tmp_path / "o"], capsys, monkeypatch)
    assert code == 3 and "/dev/zero: is a character device" in one_error_line(err)
    ds = tmp_path / "ds"
    (ds / "label").mkdir(parents=True)
    shutil.copy(DATASET / "sand" / "raw_json.mcap", ds / "label" / "good.mcap")
    os.mkfifo(ds / "label" / "pipe.mcap")  # open() of it would block forever
    code, _, err = cli(["ingest", ds, "-o", tmp_path / "o", "--keep-going"], capsys, monkeypatch)
    assert code == 1
    assert "label/pipe.mcap: is a FIFO (named pipe), not a log file" in one_error_line(err)


# 9. zeroed MCAP data fails on the first reserved opcode ------------------------------------


def test_sparse_mcap_fails_on_the_first_zero_opcode(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    magic = b"\x89MCAP0\r\n"
    sparse = tmp_path / "sparse.mcap"
    with sparse.open("wb") as stream:
        stream.write(magic)
        stream.truncate(256 * 2**20)  # 256 MiB of zeros: 30 million 9-byte opcode-0 records
        stream.seek(0, os.SEEK_END)
        stream.write(magic)
    monkeypatch.setattr("terrainctl.stages.ingest.content_sha256", lambda path: "0" * 64)
    code, _, err = cli(["ingest", sparse, "-o", tmp_path / "o"], capsys, monkeypatch)
    assert code == 3
    assert "record at byte 8 has opcode 0x00, which MCAP reserves" in one_error_line(err)


# 5, 15. readers check every table a row points to; truncated tables are one line -----------


def test_features_on_damaged_captures(
    tmp_path: Path,
    fixture_captures: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    captures = tmp_path / "captures"
    shutil.copytree(fixture_captures, captures)
    ft = sorted((captures / "ft").glob("*.parquet"))[0]
    ft.unlink()
    code, _, err = cli(["features", captures, "-o", tmp_path / "f"], capsys, monkeypatch)
    assert code == 2 and f"{ft}: listed in recordings.parquet" in one_error_line(err)
    ft.write_bytes(b"PAR1 cut")
    code, _, err = cli(["features", captures, "-o", tmp_path / "f"], capsys, monkeypatch)
    assert code == 2 and f"{ft}: cannot be read" in one_error_line(err)
    index = captures / "recordings.parquet"
    index.write_bytes(index.read_bytes()[:-100])
    code, _, err = cli(["features", captures, "-o", tmp_path / "f"], capsys, monkeypatch)
    assert code == 2 and f"{index}: cannot be read" in one_error_line(err)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_read_only_output_is_exit_4(
    tmp_path: Path,
    fixture_captures: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    locked = tmp_path / "ro"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        args = ["features", fixture_captures, "-o", locked / "f"]
        code, _, err = cli(args, capsys, monkeypatch)
        assert code == 4 and "cannot be written (Permission denied)" in one_error_line(err)
        code, _, err = cli(["ingest", DATASET, "-o", locked], capsys, monkeypatch)
        assert code == 4 and str(locked) in one_error_line(err)
    finally:
        locked.chmod(0o755)


# 10. features / train / synth-controller report the failures of their ingest ---------------


def test_raw_dataset_failures_are_reported(
    dataset_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    bad = dataset_copy / "sand" / "raw_ros1.mcap"
    bad.write_bytes(bad.read_bytes()[:-400])
    out = tmp_path / "f"
    code, _, err = cli(["features", dataset_copy, "-o", out], capsys, monkeypatch)
    assert code == 1 and "Traceback" not in err
    lines = err.splitlines()
    assert lines[0].startswith(f"error: {bad}: ") and "truncated" in lines[0]
    assert lines[1] == (
        "error: 1 recording(s) failed to ingest; fix them, or pass --keep-going to go on "
        "without them"
    )
    # vision-hsv: the fixtures' 0.1 s F/T streams hold no whole window (0 samples: an error)
    keep = ["features", dataset_copy, "-o", out, "--keep-going", "--extractor", "vision-hsv"]
    code, _, err = cli(keep, capsys, monkeypatch)
    assert code == 0 and err.startswith("skipped sand/raw_ros1.mcap, which failed to ingest: ")
    meta = pq.read_schema(out / "vision-hsv.parquet").metadata
    (skipped,) = json.loads(meta[b"terrainctl.skipped_recordings"])
    assert skipped["source"] == "sand/raw_ros1.mcap" and str(bad) in skipped["error"]
    code, _, err = cli(["train", dataset_copy, "-o", tmp_path / "m.skops"], capsys, monkeypatch)
    assert code == 1 and "pass --keep-going" in err


# 11, 12. storage lists of bag directories ------------------------------------------------


@pytest.mark.parametrize(
    ("listed", "expected"),
    [
        (["split_ros2_0.mcap", "split_ros2_1.mcap", "split_ros2_0.mcap"],
         "lists 'split_ros2_0.mcap' twice"),
        (["split_ros2_0.mcap", "./split_ros2_1.mcap", "split_ros2_1.mcap"],
         "lists 'split_ros2_1.mcap' twice (also as './split_ros2_1.mcap')"),
        (["split_ros2_0.mcap", "../outside.mcap"],
         "entry '../outside.mcap' points outside the bag directory"),
        (["split_ros2_0.mcap", "ABS"], "points outside the bag directory"),
        ([], "lists no storage file (relative_file_paths); the file may be truncated"),
        (["split_ros2_0.mcap"],
         "storage file 'split_ros2_1.mcap' is in the bag but not in relative_file_paths"),
    ],
)  # fmt: skip
def test_relative_file_paths_are_checked(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    listed: list[str],
    expected: str,
) -> None:
    import yaml

    bag = tmp_path / "split_ros2"
    shutil.copytree(DATASET / "gravel" / "split_ros2", bag)
    shutil.copy(bag / "split_ros2_1.mcap", tmp_path / "outside.mcap")
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())
    doc["rosbag2_bagfile_information"]["relative_file_paths"] = [
        str(tmp_path / "outside.mcap") if r == "ABS" else r for r in listed
    ]
    (bag / "metadata.yaml").write_text(yaml.safe_dump(doc))
    code, _, err = cli(["ingest", bag, "-o", tmp_path / "o"], capsys, monkeypatch)
    assert code == 3 and expected in one_error_line(err)


# 13. SQLite file names with URI characters; inputs opened read-only ------------------------


@pytest.mark.parametrize("name", ["run%41.db3", "a#b.db3", "what?.db3"])
def test_sqlite_names_are_quoted_and_opened_read_only(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
    name: str,
) -> None:  # fmt: skip
    folder = tmp_path / "in"
    folder.mkdir()
    shutil.copy(DATASET / "grass" / "bare.db3", folder / name)
    folder.chmod(0o555)
    try:
        code, out, err = cli(["ingest", folder / name, "-o", tmp_path / "o"], capsys, monkeypatch)
    finally:
        folder.chmod(0o755)
    assert code == 0, err
    assert "1 ingested, 0 unchanged, 0 failed" in out
    assert sorted(p.name for p in folder.iterdir()) == [name]  # no 'a' / 'what' created


# 17. bz2 chunk corruption names the chunk ------------------------------------------------


def test_corrupt_bz2_chunk_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    data = bytearray((DATASET / "gravel" / "full_ros1_bz2.bag").read_bytes())
    start = data.find(b"BZh9")  # the first bz2 stream
    for k in range(start + 40, start + 80):
        data[k] ^= 0xFF
    bag = tmp_path / "bz2.bag"
    bag.write_bytes(bytes(data))
    code, _, err = cli(["ingest", bag, "-o", tmp_path / "o"], capsys, monkeypatch)
    line = one_error_line(err)
    assert code == 3 and f"{bag}: bz2 chunk at offset " in line and "does not decompress" in line


# 6. zero-row feature tables --------------------------------------------------------------


def test_zero_row_feature_table_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from .learn_tables import make_samples, write_feature_table

    full = write_feature_table(tmp_path / "full" / "synthetic.parquet", make_samples())
    empty = tmp_path / "empty" / "synthetic.parquet"
    empty.parent.mkdir()
    pq.write_table(pq.read_table(full).slice(0, 0), empty)
    code, _, err = cli(["train", empty, "-o", tmp_path / "m.skops"], capsys, monkeypatch)
    assert code == 2
    assert f"{empty}: the feature table has 0 rows" in one_error_line(err)
    model = tmp_path / "full.skops"
    args = ["train", full, "-o", model, "--folds", "2", "--grid", "none"]
    code, _, err = cli(args, capsys, monkeypatch)
    assert code == 0, err
    code, _, err = cli(["evaluate", model, empty], capsys, monkeypatch)
    assert code == 2 and "the feature table has 0 rows" in one_error_line(err)


# 14. one run per output folder ----------------------------------------------------------


def test_second_run_fails_at_once_naming_the_holder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "out"
    holder = subprocess.Popen(
        [PY, "-c", textwrap.dedent(f"""
            import sys, time
            from pathlib import Path
            from terrainctl.io.output_lock import output_lock
            with output_lock(Path({str(out)!r})):
                print("locked", flush=True)
                sys.stdin.read()
        """)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=subprocess_env(),
    )  # fmt: skip
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "locked\n"
        code, _, err = cli(["ingest", DATASET, "-o", out], capsys, monkeypatch)
    finally:
        holder.communicate("")
    assert code == 4
    assert f"another terrainctl run (pid {holder.pid}) is writing this output" in one_error_line(
        err
    )
    assert not (out / "recordings.parquet").exists()
    code, _, _ = cli(["ingest", DATASET, "-o", out], capsys, monkeypatch)  # released
    assert code == 0


# 7, 15. a full disk during --force leaves the previous output exactly as it was ------------


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {
        p.relative_to(folder).as_posix(): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != ".terrainctl.lock"
    }


def test_full_disk_keeps_the_previous_output(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run = [PY, "-m", "terrainctl", "ingest", str(DATASET), "-o", str(out)]
    assert (
        subprocess.run(run, env=subprocess_env(), capture_output=True, check=False).returncode == 0
    )
    before = _snapshot(out)
    limit = "import resource; resource.setrlimit(resource.RLIMIT_FSIZE, (9_000, 9_000))"
    script = f"{limit}; import sys; sys.argv = {[*run[2:], '--force']!r}; "
    script += "from terrainctl.cli import main; main()"
    done = subprocess.run(
        [PY, "-c", script], env=subprocess_env(), capture_output=True, text=True, check=False
    )
    assert done.returncode == 4, done.stderr
    line = one_error_line(done.stderr)
    assert "cannot be written (File too large)" in line
    assert _snapshot(out) == before  # no table lost, no temp file left, same bytes


# 16. kill -9 mid-ingest: the next run cleans up and redoes only what was unfinished ---------


KILLER = """
import os, signal, sys
from pathlib import Path
import terrainctl.stages.ingest
from terrainctl.stages.ingest import ingest

terrainctl.stages.ingest.COMMIT_EVERY_S = 0.0  # commit after every recording: a known kill point

class KillAt:
    index = -1
    def recording_started(self, index, total, source):
        self.index = index
    def messages_read(self, n, total):
        if self.index == 3:  # tables of recording 3 are open as temporary files
            os.kill(os.getpid(), signal.SIGKILL)
    def recording_done(self, status):
        pass

ingest(Path(sys.argv[1]), Path(sys.argv[2]), progress=KillAt())
"""


def test_kill_9_then_rerun_resumes(tmp_path: Path) -> None:
    out = tmp_path / "out"
    killed = subprocess.Popen([PY, "-c", KILLER, str(DATASET), str(out)], env=subprocess_env())
    assert killed.wait() == -signal.SIGKILL
    temps = [p for p in out.rglob(".*.tmp-*")]
    assert temps and all(p.name.endswith(f".tmp-{killed.pid}") for p in temps)
    rerun = subprocess.run(
        [PY, "-m", "terrainctl", "ingest", str(DATASET), "-o", str(out), "--json"],
        env=subprocess_env(), capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert rerun.returncode == 0, rerun.stderr
    assert rerun.stderr == f"removed {len(temps)} temporary file(s) a killed run left\n"
    counts = json.loads(rerun.stdout)["counts"]
    assert counts == {"ingested": 7, "unchanged": 3, "failed": 0}
    assert not list(out.rglob(".*.tmp-*"))
    clean = tmp_path / "clean"
    subprocess.run(
        [PY, "-m", "terrainctl", "ingest", str(DATASET), "-o", str(clean)],
        env=subprocess_env(), check=True, capture_output=True,
    )  # fmt: skip
    assert _snapshot(out) == _snapshot(clean)


def test_output_under_a_file_is_exit_4(
    tmp_path: Path,
    fixture_captures: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, _, err = cli(["features", fixture_captures, "-o", blocker / "f"], capsys, monkeypatch)
    assert code == 4 and f"{blocker}/f" in one_error_line(err)
    code, _, err = cli(["ingest", DATASET, "-o", blocker / "c"], capsys, monkeypatch)
    assert code == 4 and f"{blocker}/c" in one_error_line(err)


def test_atomic_writers_remove_temp_files_of_dead_pids(tmp_path: Path) -> None:
    import pyarrow as pa

    from terrainctl.io.tables import write_table_atomic

    dead = subprocess.Popen(["true"])
    dead.wait()
    final = tmp_path / "t.parquet"
    stale = tmp_path / f".t.parquet.tmp-{dead.pid}"
    live = tmp_path / ".t.parquet.tmp-1"  # pid 1 is alive: its file is left alone
    stale.write_bytes(b"half")
    live.write_bytes(b"half")
    write_table_atomic(pa.table({"x": [1]}), final)
    assert sorted(p.name for p in tmp_path.iterdir()) == [".t.parquet.tmp-1", "t.parquet"]


def test_skipped_recordings_reach_the_model_card(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from .learn_tables import make_samples, write_feature_table

    path = write_feature_table(tmp_path / "f" / "synthetic.parquet", make_samples())
    table = pq.read_table(path)
    skipped = [{"source": "sand/cut.mcap", "error": "sand/cut.mcap: truncated"}]
    meta = table.schema.metadata | {b"terrainctl.skipped_recordings": json.dumps(skipped)}
    pq.write_table(table.replace_schema_metadata(meta), path)
    model = tmp_path / "m.skops"
    args = ["train", path, "-o", model, "--folds", "2", "--grid", "none"]
    code, _, err = cli(args, capsys, monkeypatch)
    assert code == 0
    assert err == "skipped sand/cut.mcap, which failed to ingest: sand/cut.mcap: truncated\n"
    card = json.loads(model.with_suffix(".card.json").read_text())
    assert card["features"]["tables"][0]["skipped_recordings"] == skipped
    code, _, _ = cli(["evaluate", model, path], capsys, monkeypatch)  # the card still validates
    assert code == 0


def test_one_file_in_several_ranges_stays_several_rows(tmp_path: Path) -> None:
    from terrainctl.stages.ingest import ingest

    ds, out = tmp_path / "ds", tmp_path / "out"
    (ds / "sand").mkdir(parents=True)
    shutil.copy(DATASET / "sand" / "raw_ros1.mcap", ds / "sand" / "r.mcap")
    entry = '[[recordings]]\nfile = "sand/r.mcap"\nlabel = "sand"\n'
    (ds / "manifest.toml").write_text(f"{entry}end = 0.05\n\n{entry}start = 0.05\n")
    assert ingest(ds, out).counts() == {"ingested": 2, "skipped": 0, "failed": 0}
    first = (out / "recordings.parquet").read_bytes()
    assert len(pq.read_table(out / "recordings.parquet")) == 2
    assert ingest(ds, out).counts() == {"ingested": 0, "skipped": 2, "failed": 0}
    assert (out / "recordings.parquet").read_bytes() == first


def test_ctrl_c_during_ingest_commits_progress(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from terrainctl.io.logs import capture

    real, calls = capture.capture_log, []

    def interrupted(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        if len(calls) == 4:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr("terrainctl.stages.ingest.capture_log", interrupted)
    out = tmp_path / "out"
    code, _, err = cli(["ingest", DATASET, "-o", out, "--jobs", "1"], capsys, monkeypatch)
    assert code == 130 and "Traceback" not in err  # click's own Ctrl-C handling: "Aborted"
    rows = pq.read_table(out / "recordings.parquet").to_pylist()
    assert len(rows) == 3 and all(r["error"] is None for r in rows)
    assert not list(out.rglob(".*.tmp-*"))


HEADER = {"stamp": {"sec": 1, "nanosec": 2}, "frame_id": "f"}
VEC = {"x": 0.0, "y": 0.0, "z": 9.8}
IMU = {"header": HEADER, "orientation": VEC | {"w": 1.0}, "orientation_covariance": [0.0] * 9,
       "angular_velocity": VEC, "angular_velocity_covariance": [0.0] * 9,
       "linear_acceleration": VEC, "linear_acceleration_covariance": [0.0] * 9}  # fmt: skip
JOINTS = {"header": HEADER, "name": ["a"], "position": [1.0], "velocity": [], "effort": []}


@pytest.mark.parametrize(
    ("msgtype", "body", "expected"),
    [
        ("sensor_msgs/msg/Imu", IMU | {"linear_acceleration": None},
         "field 'linear_acceleration' is missing"),
        ("sensor_msgs/msg/Imu", IMU | {"orientation_covariance": "abc"},
         "field 'orientation_covariance' is 'abc' (str); expected a list of numbers"),
        ("sensor_msgs/msg/JointState", JOINTS | {"position": ["x"]},
         "field 'position' is ['x'] (list); expected a list of numbers"),
        ("sensor_msgs/msg/JointState", JOINTS | {"name": [1]},
         "field 'name' is [1] (list); expected a list of strings"),
        ("sensor_msgs/msg/PointCloud2",
         {"header": HEADER, "height": 1, "width": 1, "point_step": "12", "row_step": 12,
          "is_bigendian": False, "data": [0] * 12, "is_dense": True,
          "fields": [{"name": n, "offset": o, "datatype": 7, "count": 1}
                     for n, o in (("x", 0), ("y", 4), ("z", 8))]},
         "field 'point_step' is '12' (str); expected an integer"),
    ],
)  # fmt: skip
def test_other_damaged_messages_are_one_line(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    msgtype: str,
    body: dict[str, Any],
    expected: str,
) -> None:
    body = {k: v for k, v in body.items() if v is not None}
    bag = json_mcap(tmp_path / "bad.mcap", [("/t", msgtype, body)])
    code, _, err = cli(["ingest", bag, "-o", tmp_path / "out"], capsys, monkeypatch)
    line = one_error_line(err)
    assert code == 3 and f"{bag}: topic /t ({msgtype}), message at log time" in line
    assert expected in line


def test_synth_controller_reports_ingest_failures(
    dataset_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    bad = dataset_copy / "sand" / "raw_ros1.mcap"
    bad.write_bytes(bad.read_bytes()[:-400])
    args = ["synth-controller", dataset_copy, "-o", tmp_path / "ctl"]
    code, _, err = cli(args, capsys, monkeypatch)
    assert code == 1 and err.splitlines()[0].startswith(f"error: {bad}: ")
    assert "pass --keep-going to go on without them" in err
