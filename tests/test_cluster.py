"""Issue 14: ingest / features / train on a real dask.distributed LocalCluster (2 worker
processes) and on the local process pool give the bytes of a serial (--jobs 1) run;
a worker SIGKILLed mid-ingest changes nothing; an unreachable scheduler is one line."""

from __future__ import annotations

import os
import shutil
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from .conftest import DATASET
from .test_reliability import cli, one_error_line

pytestmark = pytest.mark.cluster


@pytest.fixture(scope="module")
def cluster() -> Iterator[Any]:
    """A LocalCluster of 2 worker processes (nannies restart a killed worker)."""
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
    ) as local:
        yield local


@pytest.fixture
def mp(monkeypatch: pytest.MonkeyPatch) -> pytest.MonkeyPatch:
    """``monkeypatch`` under a short name."""
    return monkeypatch


def tree(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (relative path → bytes), the lock file (a pid) left out."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != ".terrainctl.lock"}  # fmt: skip


def bad_dataset(tmp_path: Path) -> Path:
    """The fixture dataset plus one truncated log in the middle of the dataset order."""
    ds = tmp_path / "dataset"
    shutil.copytree(DATASET, ds)
    whole = (DATASET / "grass" / "full_ros2.mcap").read_bytes()
    (ds / "grass" / "cut.mcap").write_bytes(whole[: len(whole) // 2])
    return ds


def test_ingest_and_features_same_bytes_on_every_executor(
    tmp_path: Path, cluster: Any, capsys: pytest.CaptureFixture[str], mp: pytest.MonkeyPatch
) -> None:
    address = cluster.scheduler_address
    runs = {"serial": ["--jobs", "1"], "pool": ["--jobs", "2"], "dask": ["--scheduler", address]}
    trees, feats = {}, {}
    for name, option in runs.items():
        code, out, err = cli(["ingest", DATASET, "-o", tmp_path / name, *option], capsys, mp)
        assert code == 0, err
        assert "10 ingested, 0 unchanged, 0 failed\n" in out
        trees[name] = tree(tmp_path / name)
        fopt = ["--jobs", "2"] if name == "pool" else option
        args = ["features", tmp_path / name, "-o", tmp_path / f"f-{name}", *fopt, "--json",
                "--extractor", "depth-quadtree", "--extractor", "vision-hsv"]  # fmt: skip
        code, _, err = cli(args, capsys, mp)
        assert code == 0, err
        feats[name] = tree(tmp_path / f"f-{name}")
        if name == "dask":  # the dashboard line, once per command
            assert err.count("dashboard: http://") == 1
    assert len(trees["serial"]) > 20 and "recordings.parquet" in trees["serial"]
    assert trees["pool"] == trees["serial"] and trees["dask"] == trees["serial"]
    assert len(feats["serial"]) == 2
    assert feats["pool"] == feats["serial"] and feats["dask"] == feats["serial"]
    # a re-run on the cluster skips everything and rewrites the same recordings.parquet
    code, out, _ = cli(["ingest", DATASET, "-o", tmp_path / "dask", "--scheduler", address],
                       capsys, mp)  # fmt: skip
    assert code == 0 and "0 ingested, 10 unchanged, 0 failed\n" in out
    assert tree(tmp_path / "dask") == trees["serial"]


@pytest.mark.parametrize("keep_going", [True, False])
def test_failing_recording_reported_as_locally(
    tmp_path: Path,
    cluster: Any,
    keep_going: bool,
    capsys: pytest.CaptureFixture[str],
    mp: pytest.MonkeyPatch,
) -> None:
    bad_dataset(tmp_path)
    mp.chdir(tmp_path)  # relative paths; the workers run in another directory
    flag = ["--keep-going"] if keep_going else []
    results = {}
    for name, option in {"serial": ["--jobs", "1"],
                         "dask__": ["--scheduler", cluster.scheduler_address]}.items():  # fmt: skip
        out_dir = Path(name)  # names of one length: the same table widths
        code, out, err = cli(["ingest", "dataset", "-o", out_dir, *option, *flag], capsys, mp)
        lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
        results[name] = (code, out.replace(str(out_dir), "OUT"), lines, tree(out_dir))
        assert not list(out_dir.rglob(".*.tmp-*"))
    assert results["dask__"] == results["serial"]
    code, _, lines, files = results["serial"]
    assert len(lines) == 1 and lines[0].startswith("error: dataset/grass/cut.mcap: ")
    assert code == (1 if keep_going else 3)
    assert "recordings.parquet" in files


def test_worker_killed_mid_ingest_gives_identical_output(
    tmp_path: Path, cluster: Any, capsys: pytest.CaptureFixture[str], mp: pytest.MonkeyPatch
) -> None:
    from distributed import Client

    from terrainctl.execution import DaskExecutor
    from terrainctl.stages.ingest import ingest

    ds = tmp_path / "dataset"
    shutil.copytree(DATASET, ds)
    # a 1 GiB sparse log first in dataset order: hashing it keeps a worker busy ~1 s
    slow = ds / "aaa" / "sparse.mcap"
    slow.parent.mkdir()
    with slow.open("wb") as stream:
        stream.write(b"\x89MCAP0\r\n")
        stream.truncate(2**30)
    expected = ingest(ds, tmp_path / "serial", keep_going=True)
    with Client(cluster) as client:
        pids = client.run(os.getpid)
        killed: list[int] = []

        def kill_a_busy_worker() -> None:
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline and not killed:
                busy = [w for w, keys in client.processing().items() if keys and w in pids]
                if busy:
                    time.sleep(0.2)  # well inside the sparse file's hash
                    os.kill(pids[busy[0]], signal.SIGKILL)
                    killed.append(pids[busy[0]])
                time.sleep(0.01)

        killer = threading.Thread(target=kill_a_busy_worker)
        killer.start()
        got = ingest(ds, tmp_path / "dask", keep_going=True,
                     executor=DaskExecutor(client, "test"))  # fmt: skip
        killer.join()
        assert killed, "no worker was busy"
        assert killed[0] not in client.run(os.getpid).values()  # it really died
    assert got.counts() == expected.counts() == {"ingested": 10, "skipped": 0, "failed": 1}
    assert tree(tmp_path / "dask") == tree(tmp_path / "serial")
    assert not list((tmp_path / "dask").rglob(".*.tmp-*"))


def test_unreachable_scheduler_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], mp: pytest.MonkeyPatch
) -> None:
    import dask

    mp.setenv("TERRAINCTL_SCHEDULER", "tcp://127.0.0.1:9")  # discard port: no one there
    # DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT=1s for a user; dask read its env at import
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        code, _, err = cli(["ingest", DATASET, "-o", tmp_path / "o"], capsys, mp)
    line = one_error_line(err)
    assert code == 2
    assert line.startswith("error: --scheduler tcp://127.0.0.1:9: no Dask scheduler answers")
    assert line.endswith("start one with `dask scheduler` or fix the address "
                         "(--scheduler / $TERRAINCTL_SCHEDULER)")  # fmt: skip
    assert not (tmp_path / "o").exists()


def test_train_on_dask_gives_the_serial_model_bytes(
    tmp_path: Path, cluster: Any, capsys: pytest.CaptureFixture[str], mp: pytest.MonkeyPatch
) -> None:
    import json

    from distributed import Client, get_task_stream

    from .learn_tables import make_samples, write_feature_table

    features = write_feature_table(tmp_path / "f" / "synthetic.parquet", make_samples())
    cards = {}
    for name, option in {"serial": ["--jobs", "1"],
                         "dask": ["--scheduler", cluster.scheduler_address]}.items():  # fmt: skip
        model = tmp_path / name / "m.skops"
        args = ["train", features, "-o", model, "--grid", "C=1,8", "--grid", "gamma=0.5",
                "--folds", "3", *option]  # fmt: skip
        with Client(cluster) as client, get_task_stream(client) as stream:
            code, _, err = cli(args, capsys, mp)
        assert code == 0, err
        ran = {str(t["key"]) for t in stream.data}
        assert (len(ran) >= 6) == (name == "dask")  # 2 grid points x 3 folds as joblib batches
        card = json.loads(model.with_name("m.card.json").read_text())
        card.pop("fit_time_s")
        cards[name] = (model.read_bytes(), card)
    assert cards["dask"] == cards["serial"]
    assert len(cards["serial"][1]["grid"]["results"]) == 2


def test_local_pool_worker_killed_mid_ingest_is_retried(tmp_path: Path) -> None:
    import psutil

    from terrainctl.execution import LocalPool
    from terrainctl.stages.ingest import ingest

    ds = tmp_path / "dataset"
    shutil.copytree(DATASET, ds)
    slow = ds / "aaa" / "sparse.mcap"
    slow.parent.mkdir()
    with slow.open("wb") as stream:
        stream.write(b"\x89MCAP0\r\n")
        stream.truncate(2**30)
    expected = ingest(ds, tmp_path / "serial", keep_going=True)
    pool = LocalPool(2)
    pool.executor().submit(os.getpid).result()  # the workers are up
    me = psutil.Process()
    killed: list[int] = []

    def kill_a_worker() -> None:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not killed:
            workers = [p for p in me.children(recursive=True)
                       if any(a.startswith("LokyProcess") for a in p.cmdline())]  # fmt: skip
            busy = [p for p in workers if p.cpu_percent(0.05) > 10]
            if busy:
                busy[0].kill()
                killed.append(busy[0].pid)

    killer = threading.Thread(target=kill_a_worker)
    killer.start()
    got = ingest(ds, tmp_path / "pool", keep_going=True, executor=pool)
    killer.join()
    assert killed, "no worker was busy"
    assert got.counts() == expected.counts()
    assert tree(tmp_path / "pool") == tree(tmp_path / "serial")


def test_scheduler_local_n_starts_a_local_cluster(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], mp: pytest.MonkeyPatch
) -> None:
    code, out, err = cli(["ingest", DATASET, "-o", tmp_path / "a", "--scheduler", "local:1"],
                         capsys, mp)  # fmt: skip
    assert code == 0 and "10 ingested, 0 unchanged, 0 failed\n" in out, err
    line = "a LocalCluster of 1 worker processes, dashboard: http://"
    assert err.count(line) == 1
    code, _, _ = cli(["ingest", DATASET, "-o", tmp_path / "b", "--jobs", "1"], capsys, mp)
    assert code == 0 and tree(tmp_path / "a") == tree(tmp_path / "b")


@pytest.mark.parametrize(
    ("option", "expected"),
    [
        (["--scheduler", "local:0"], "--scheduler local:0: expected local:N with N >= 1 worker"),
        (["--scheduler", "10.0.0.1"], "--scheduler 10.0.0.1: expected tcp://HOST:PORT (a `dask"),
        (["--jobs", "0"], "--jobs 0: give a positive number of processes"),
    ],
)
def test_bad_scheduler_or_jobs_is_exit_2(
    tmp_path: Path,
    option: list[str],
    expected: str,
    capsys: pytest.CaptureFixture[str],
    mp: pytest.MonkeyPatch,
) -> None:
    code, _, err = cli(["ingest", DATASET, "-o", tmp_path / "o", *option], capsys, mp)
    assert code == 2 and one_error_line(err).startswith(f"error: {expected}")
    assert not (tmp_path / "o").exists()
