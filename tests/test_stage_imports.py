"""The learning stages import no other stage: what train, evaluate and fuse share lives in
``stages/_inputs.py`` (issue 13); ``_inputs`` itself may use the features stage."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

STAGES = Path(__file__).resolve().parents[1] / "src" / "terrainctl" / "stages"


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


@pytest.mark.parametrize("stage", ["train", "evaluate", "fuse"])
def test_learning_stages_import_only_the_shared_inputs(stage: str) -> None:
    assert _stage_imports(STAGES / f"{stage}.py") <= {"terrainctl.stages._inputs"}


def test_the_check_finds_a_sideways_import(tmp_path: Path) -> None:
    bad = tmp_path / "x.py"
    bad.write_text(
        "from terrainctl.stages.evaluate import select_split\n"
        "def f():\n    from terrainctl.stages import train\n"
    )
    assert _stage_imports(bad) == {"terrainctl.stages.evaluate", "terrainctl.stages.train"}
