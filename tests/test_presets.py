"""Every registered preset: same seed → same bytes; every file ingests with its counts."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from terrainctl.stages.ingest import ingest
from terrainctl.stages.synth_dataset import synth_dataset
from terrainctl.synthetic import PRESETS


def _digests(folder: Path) -> dict[str, str]:
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_preset_is_deterministic_and_ingests_exactly(tmp_path: Path, preset: str) -> None:
    first = synth_dataset(tmp_path / "a", preset=preset, seed=3)
    synth_dataset(tmp_path / "b", preset=preset, seed=3)
    assert _digests(tmp_path / "a") == _digests(tmp_path / "b")
    size = sum(p.stat().st_size for p in (tmp_path / "a").rglob("*") if p.is_file())
    assert size < 20 * 2**20, f"small scale of {preset} is {size / 2**20:.1f} MiB"
    summary = ingest(tmp_path / "a", tmp_path / "cap")
    assert not summary.failed
    by_file = {f["file"]: f for f in first.files}
    for row in summary.recordings:
        written = by_file[row["source"]]
        assert {t["topic"]: t["count"] for t in row["topics"]} == written["topics"]
        assert row["label"] == written["label"] and row["split"] == written["split"]


def test_walas12_paper_scale_counts_are_the_papers() -> None:
    from terrainctl.synthetic.walas12 import PLANS

    plan = PLANS["paper"]
    assert plan.runs * plan.steps == 42  # steps per terrain (seed 000 §3)
    assert (plan.runs - plan.test_runs) * plan.steps == 30 and plan.test_runs * plan.steps == 12
    assert plan.sessions * plan.spots == 84  # patches per terrain
    assert (plan.sessions - plan.test_sessions) * plan.spots == 60  # 60 train / 24 test
