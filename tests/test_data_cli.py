"""The data commands' shared convention: -o/--output, --force (redo what is up to date),
--json; the one cache folder (.terrainctl-cache/captures) and old cache folders left over."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from terrainctl.cli import app
from terrainctl.io.cache import CACHE_DIR

runner = CliRunner()


def _run(*args: object) -> tuple[int, str, str]:
    """The CLI as the console script runs it (a TerrainctlError → its exit code)."""
    from terrainctl.errors import TerrainctlError

    result = runner.invoke(app, [str(a) for a in args])
    if isinstance(result.exception, TerrainctlError):
        return result.exception.exit_code, result.stdout, str(result.exception)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result.exit_code, result.stdout, result.stderr


def _digests(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` outside the cache → sha256."""
    files = [p for p in sorted(folder.rglob("*")) if p.is_file() and CACHE_DIR not in p.parts]
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in files}  # fmt: skip


def _mtimes(folder: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in sorted(folder.rglob("*.mcap"))}


@pytest.fixture(scope="module")
def gait_grid(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """gait-grid at small scale, recorded once with -o (read-only for the tests)."""
    logs = tmp_path_factory.mktemp("gg") / "logs"
    code, stdout, _ = _run("synth-dataset", "-o", logs, "--preset", "gait-grid", "--json")
    assert code == 0 and json.loads(stdout)["status"] == "written"
    return logs


def test_synth_dataset_rerun_keeps_an_up_to_date_folder_and_force_redoes(tmp_path: Path) -> None:
    out = tmp_path / "h5"
    code, stdout, _ = _run("synth-dataset", "-o", out, "--preset", "hybrid5", "--json")
    first = json.loads(stdout)
    assert code == 0 and first["status"] == "written" and len(first["files"]) == 21
    digests, mtimes = _digests(out), _mtimes(out)
    code, stdout, _ = _run("synth-dataset", "--output", out, "--preset", "hybrid5", "--json")
    again = json.loads(stdout)
    assert code == 0 and again["status"] == "unchanged"
    assert again["files"] == first["files"] and _mtimes(out) == mtimes
    code, stdout, _ = _run("synth-dataset", "-o", out, "--preset", "hybrid5")
    assert "21 recordings (up to date, kept: --force records them again)" in stdout
    code, stdout, _ = _run("synth-dataset", "-o", out, "--preset", "hybrid5", "--force", "--json")
    assert code == 0 and json.loads(stdout)["status"] == "written"
    assert _digests(out) == digests and _mtimes(out) != mtimes  # recorded again, same bytes


def test_synth_dataset_records_again_when_a_file_or_the_request_changed(tmp_path: Path) -> None:
    out = tmp_path / "h5"
    _run("synth-dataset", "-o", out, "--preset", "hybrid5")
    digests = _digests(out)
    victim = next(iter(sorted(out.rglob("*.mcap"))))
    victim.write_bytes(victim.read_bytes()[:100])  # truncated: its size differs from the stamp's
    code, stdout, _ = _run("synth-dataset", "-o", out, "--preset", "hybrid5", "--json")
    assert code == 0 and json.loads(stdout)["status"] == "written" and _digests(out) == digests
    code, stdout, _ = _run("synth-dataset", "-o", out, "--preset", "hybrid5", "--seed", "1",
                           "--json")  # fmt: skip
    assert code == 0 and json.loads(stdout)["status"] == "written" and _digests(out) != digests
    with (out / "manifest.toml").open("a") as manifest:
        manifest.write("# edited\n")
    code, stdout, _ = _run("synth-dataset", "-o", out, "--preset", "hybrid5", "--seed", "1",
                           "--json")  # fmt: skip
    assert code == 0 and json.loads(stdout)["status"] == "written"
    assert "# edited" not in (out / "manifest.toml").read_text()
    (out / CACHE_DIR / "synth-dataset.json").write_text("{not json")  # a broken stamp: record
    code, stdout, _ = _run("synth-dataset", "-o", out, "--preset", "hybrid5", "--seed", "1",
                           "--json")  # fmt: skip
    assert code == 0 and json.loads(stdout)["status"] == "written"


def test_synth_dataset_out_dir_argument_still_works_with_a_warning(tmp_path: Path) -> None:
    code, _, stderr = _run("synth-dataset", tmp_path / "old", "--preset", "hybrid5")
    assert code == 0
    assert f"OUT_DIR as an argument is deprecated; use -o {tmp_path / 'old'}" in stderr
    _run("synth-dataset", "-o", tmp_path / "new", "--preset", "hybrid5")
    assert _digests(tmp_path / "old") == _digests(tmp_path / "new")


def test_synth_dataset_without_output_is_a_usage_error(tmp_path: Path) -> None:
    code, _, stderr = _run("synth-dataset", "--preset", "hybrid5")
    assert code == 2 and "'-o' / '--output'" in stderr
    code, _, stderr = _run("synth-dataset", "-o", tmp_path / "a", tmp_path / "b", "--preset",
                           "hybrid5")  # fmt: skip
    assert code == 2 and "unexpected extra argument" in stderr
    assert not (tmp_path / "a").exists()


def test_features_of_a_raw_dataset_cache_its_captures_and_keep_up_to_date_tables(
    gait_grid: Path, tmp_path: Path
) -> None:
    out = tmp_path / "features"
    args = ("features", gait_grid, "-o", out, "--extractor", "accel-trial", "--json")
    code, stdout, _ = _run(*args)
    (first,) = json.loads(stdout)
    assert code == 0 and first["status"] == "written" and first["samples"] == 24
    assert (out / CACHE_DIR / "captures" / "recordings.parquet").is_file()
    assert not (out / ".captures").exists()
    table = out / "accel-trial.parquet"
    digest, mtime = hashlib.sha256(table.read_bytes()).hexdigest(), table.stat().st_mtime_ns
    code, stdout, _ = _run(*args)
    (again,) = json.loads(stdout)
    assert code == 0 and again["status"] == "unchanged" and table.stat().st_mtime_ns == mtime
    assert {k: again[k] for k in ("recordings", "samples", "features", "path")} == {
        k: first[k] for k in ("recordings", "samples", "features", "path")
    }
    code, stdout, _ = _run(*args, "--force")
    assert code == 0 and json.loads(stdout)[0]["status"] == "written"
    assert table.stat().st_mtime_ns != mtime
    assert hashlib.sha256(table.read_bytes()).hexdigest() == digest


def test_old_cache_folders_are_ignored(gait_grid: Path, tmp_path: Path) -> None:
    """.captures (features), .terrainctl-cache/.captures + tables (train) and .cache
    (synth-controller) of older runs: left alone, never read."""
    out = tmp_path / "features"
    for old in (out / ".captures", out / CACHE_DIR / ".captures", out / ".cache"):
        old.mkdir(parents=True)
        (old / "recordings.parquet").write_bytes(b"not parquet")
    (out / CACHE_DIR / "accel-trial.parquet").write_bytes(b"not parquet")
    code, stdout, _ = _run("features", gait_grid, "-o", out, "--extractor", "accel-trial", "--json")
    assert code == 0 and json.loads(stdout)[0]["samples"] == 24
    assert (out / ".captures" / "recordings.parquet").read_bytes() == b"not parquet"
    ctl = tmp_path / "controller"
    (ctl / ".cache" / ".captures").mkdir(parents=True)
    (ctl / ".cache" / ".captures" / "recordings.parquet").write_bytes(b"not parquet")
    code, _, stderr = _run("synth-controller", gait_grid, "-o", ctl)
    assert code == 0, stderr
    assert (ctl / CACHE_DIR / "captures" / "recordings.parquet").is_file()
    assert (ctl / CACHE_DIR / "features" / "accel-trial.parquet").is_file()


def test_synth_dataset_jobs_make_the_same_bytes(tmp_path: Path) -> None:
    code, stdout, _ = _run("synth-dataset", "-o", tmp_path / "one", "--preset", "hybrid5",
                           "--json")  # fmt: skip
    assert code == 0
    code, stdout2, _ = _run("synth-dataset", "-o", tmp_path / "two", "--preset", "hybrid5",
                            "--jobs", "2", "--json")  # fmt: skip
    assert code == 0 and json.loads(stdout2)["files"] == json.loads(stdout)["files"]
    assert _digests(tmp_path / "one") == _digests(tmp_path / "two")
    code, _, _ = _run("synth-dataset", "-o", tmp_path / "bad", "--preset", "hybrid5", "--jobs", "0")
    assert code == 2 and not (tmp_path / "bad").exists()


def test_force_recomputes_the_cache_of_train_evaluate_and_synth_controller(
    gait_grid: Path, tmp_path: Path
) -> None:
    """Given a raw dataset, the second run reuses the cached captures and features; --force
    ingests and computes them again, and the outputs keep their bytes."""
    ctl = tmp_path / "controller"
    cached = ctl / CACHE_DIR / "features" / "accel-trial.parquet"
    assert _run("synth-controller", gait_grid, "-o", ctl)[0] == 0
    first, document = cached.stat().st_mtime_ns, (ctl / "controller.json").read_bytes()
    assert _run("synth-controller", gait_grid, "-o", ctl)[0] == 0
    assert cached.stat().st_mtime_ns == first
    assert _run("synth-controller", gait_grid, "-o", ctl, "--force")[0] == 0
    assert cached.stat().st_mtime_ns != first
    assert (ctl / "controller.json").read_bytes() == document

    model = tmp_path / "m" / "lda.skops"
    train = ("train", gait_grid, "-o", model, "--extractor", "accel-trial", "--model", "lda",
             "--cv", "stratified", "--folds", "2")  # fmt: skip
    cached = model.parent / CACHE_DIR / "features" / "accel-trial.parquet"
    assert _run(*train)[0] == 0
    first, model_bytes = cached.stat().st_mtime_ns, model.read_bytes()
    assert _run(*train, "--force")[0] == 0
    assert cached.stat().st_mtime_ns != first and model.read_bytes() == model_bytes
    second = cached.stat().st_mtime_ns
    assert _run("evaluate", model, gait_grid, "--json")[0] == 0
    assert cached.stat().st_mtime_ns == second
    code, stdout, _ = _run("evaluate", model, gait_grid, "--json", "--force")
    assert code == 0 and cached.stat().st_mtime_ns != second
    assert json.loads(stdout)["n_samples"] == 24
