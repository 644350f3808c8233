"""Bounded mutation test: seeded byte flips and truncations of copies of the fixture logs.

Every case must end in success or in one clean TerrainctlError line (what the entry point
prints) naming the damaged file; an unexpected exception (InternalError) fails the test.
"""

from __future__ import annotations

import contextlib
import os
import random
import shutil
from collections import Counter
from pathlib import Path

import pytest

from terrainctl.errors import InternalError, TerrainctlError
from terrainctl.stages.ingest import ingest

from .conftest import DATASET

SEED = 12
CASES_PER_FILE = 22  # x 13 files = 286 cases, ~12 s on the 2-core VM


def _targets() -> list[Path]:
    """Every file of the fixture dataset (storage files and metadata.yaml of bag folders)."""
    return sorted(p for p in DATASET.rglob("*") if p.is_file())


def _mutate(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    kind = rng.choice(["flip", "flip", "flips", "truncate", "zeros"])
    buf = bytearray(data)
    if kind == "flip":
        i = rng.randrange(len(buf))
        buf[i] ^= 1 << rng.randrange(8)
    elif kind == "flips":
        for _ in range(rng.randint(2, 16)):
            buf[rng.randrange(len(buf))] = rng.randrange(256)
    elif kind == "truncate":
        buf = buf[: rng.randrange(len(buf))]
    else:
        i = rng.randrange(len(buf))
        n = rng.randint(1, 512)
        buf[i : i + n] = bytes(len(buf[i : i + n]))
    return kind, bytes(buf)


def _outcome(copy: Path, out: Path, bad: list[str], what: str) -> str:
    """Ingest one mutated copy: "ingested" or the error class; unclean cases go to ``bad``."""
    try:
        summary = ingest(copy, out)
    except InternalError as err:
        bad.append(f"{what}: {err}")
        return "InternalError"
    except TerrainctlError as err:
        text = str(err)
        if "\n" in text or str(copy) not in text:
            bad.append(f"{what}: not one line naming the file: {text!r}")
        return type(err).__name__
    assert not summary.failed
    return "ingested"


def test_mutated_fixtures_fail_cleanly(tmp_path: Path) -> None:
    rng = random.Random(SEED)
    outcomes: Counter[str] = Counter()
    by_kind: Counter[tuple[str, str]] = Counter()
    bad: list[str] = []
    for target in _targets():
        rel = target.relative_to(DATASET)
        top = DATASET / rel.parts[0] / rel.parts[1]  # the recording: a file or a bag folder
        data = target.read_bytes()
        for case in range(CASES_PER_FILE):
            kind, mutated = _mutate(data, rng)
            work = tmp_path / f"{rel.parts[1]}-{case}"
            copy = work / rel.parts[0] / rel.parts[1]
            if top.is_dir():
                shutil.copytree(top, copy)
            else:
                copy.parent.mkdir(parents=True)
            (work / rel).write_bytes(mutated)
            outcome = _outcome(copy, work / "out", bad, f"{rel} {kind}")
            outcomes[outcome] += 1
            by_kind[kind, outcome] += 1
            shutil.rmtree(work)
    total = sum(outcomes.values())
    print(f"mutation cases: {total}, outcomes: {dict(sorted(outcomes.items()))}")
    print("by mutation:", {f"{k}/{o}": n for (k, o), n in sorted(by_kind.items())})
    assert not bad, "\n".join(bad)
    assert total == len(_targets()) * CASES_PER_FILE


REALBAGS = Path(
    os.environ.get("TERRAINCTL_REALBAGS")
    or Path(__file__).resolve().parents[1].parent / "shared" / "realbags"
)
REALBAG_CASES = 150


@pytest.mark.realbags
@pytest.mark.skipif(not REALBAGS.is_dir(), reason=f"{REALBAGS} is absent")
def test_mutated_realbags_fail_cleanly(tmp_path: Path) -> None:
    from terrainctl.io.dataset import discover

    recordings: list[Path] = []
    for folder in sorted(p for p in REALBAGS.iterdir() if p.is_dir()):
        with contextlib.suppress(TerrainctlError):
            recordings += [s.path for s in discover(folder)]
    small = [r for r in recordings if r.is_dir() or r.stat().st_size < 300_000]
    rng = random.Random(SEED)
    outcomes: Counter[str] = Counter()
    bad: list[str] = []
    for case in range(REALBAG_CASES):
        source = rng.choice(small)
        work = tmp_path / f"c{case}"
        copy = work / source.name
        if source.is_dir():
            shutil.copytree(source, copy)
            target = rng.choice(sorted(p for p in copy.rglob("*") if p.is_file()))
        else:
            work.mkdir()
            shutil.copy(source, copy)
            target = copy
        kind, mutated = _mutate(target.read_bytes() or b"\0", rng)
        target.write_bytes(mutated)
        rel = source.relative_to(REALBAGS)
        outcomes[_outcome(copy, work / "out", bad, f"{rel} {kind}")] += 1
        shutil.rmtree(work)
    print(f"realbags mutation cases: {REALBAG_CASES}, outcomes: {dict(sorted(outcomes.items()))}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("cut", [0, 8, 100])
def test_truncated_heads_are_one_line(tmp_path: Path, cut: int) -> None:
    for target in (DATASET / "sand" / "raw_ros1.mcap", DATASET / "gravel" / "full_ros1.bag"):
        copy = tmp_path / target.name
        copy.write_bytes(target.read_bytes()[:cut])
        with pytest.raises(TerrainctlError) as info:
            ingest(copy, tmp_path / "out")
        assert not isinstance(info.value, InternalError)
        assert str(copy) in str(info.value) and "\n" not in str(info.value)
