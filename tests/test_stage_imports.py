"""No stage imports another sideways: what several stages share lives in
``stages/_inputs.py`` (issue 13), which alone may run the ingest and features pipelines (a
raw dataset given to features / train / evaluate / synth-controller goes through them)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

STAGES = Path(__file__).resolve().parents[1] / "src" / "terrainctl" / "stages"
SHARED = "terrainctl.stages._inputs"
# what _inputs itself may use: the pipelines a raw dataset goes through first
INPUTS_MAY_USE = {"terrainctl.stages.ingest", "terrainctl.stages.features"}


def _stage_imports(path: Path) -> set[str]:
    """The ``terrainctl.stages`` modules ``path`` imports (module level or in a function)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module == "terrainctl.stages":
                found |= {f"terrainctl.stages.{a.name}" for a in node.names}
            elif node.module.startswith("terrainctl.stages."):
                found.add(node.module)
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("terrainctl.stages.")}
    return found


STAGE_FILES = sorted(p for p in STAGES.glob("*.py") if p.stem not in {"__init__", "_inputs"})


def test_every_command_has_its_stage() -> None:
    assert [p.stem for p in STAGE_FILES] == [
        "energy", "evaluate", "features", "fuse", "ingest", "simulate", "simulate_chart",
        "synth_controller", "synth_dataset", "train",
    ]  # fmt: skip


@pytest.mark.parametrize("stage", STAGE_FILES, ids=lambda p: p.stem)
def test_stages_import_only_the_shared_inputs(stage: Path) -> None:
    assert _stage_imports(stage) <= {SHARED}


def test_the_shared_inputs_use_only_the_raw_dataset_pipelines() -> None:
    assert _stage_imports(STAGES / "_inputs.py") == INPUTS_MAY_USE


def test_the_check_finds_a_sideways_import(tmp_path: Path) -> None:
    bad = tmp_path / "x.py"
    bad.write_text(
        "from terrainctl.stages.evaluate import select_split\n"
        "def f():\n    from terrainctl.stages import train\n"
    )
    assert _stage_imports(bad) == {"terrainctl.stages.evaluate", "terrainctl.stages.train"}
