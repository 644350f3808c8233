"""synth-dataset builds walas12's recordings in worker processes: same files, same order."""

from __future__ import annotations

from pathlib import Path

import pytest

from terrainctl.execution import LocalPool
from terrainctl.stages.synth_dataset import synth_dataset
from terrainctl.synthetic import load_tasks, walas12


def _files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file()}  # fmt: skip


def test_walas12_in_two_processes_writes_the_same_bytes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # one run of one step and one session of one spot per terrain: 24 recordings; the plan
    # travels with each task, so the worker processes build this small plan too
    tiny = walas12.Walas12Plan(runs=1, steps=1, test_runs=0, sessions=1, spots=1, test_sessions=0)
    monkeypatch.setitem(walas12.PLANS, "small", tiny)
    tasks = load_tasks("walas12")
    assert tasks is not None and len(tasks(0, "small")) == 24
    one = synth_dataset(tmp_path / "one", preset="walas12", seed=3)
    two = synth_dataset(tmp_path / "two", preset="walas12", seed=3, executor=LocalPool(2))
    assert [f["file"] for f in one.files] == [f["file"] for f in two.files]
    assert len(one.files) == 24
    assert _files(tmp_path / "one") == _files(tmp_path / "two")
    assert load_tasks("bounce5") is None  # the other presets generate in this process
