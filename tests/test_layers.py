"""The package layers hold: every ``terrainctl`` import (module level or inside a function)
of every module points down the layer order, never up or sideways into a forbidden package.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "terrainctl"

# package → the terrainctl packages its modules must not import
FORBIDDEN: dict[str, tuple[str, ...]] = {
    "core": ("io", "stages", "cli", "features", "synthetic", "execution"),
    "features": ("io", "stages", "cli", "synthetic", "execution"),
    "synthetic": ("io", "stages", "cli", "features", "execution"),
    "io": ("stages", "cli", "execution"),
    "stages": ("cli",),
    "errors": ("core", "io", "stages", "cli", "features", "synthetic", "execution"),
    "execution": ("core", "io", "stages", "cli", "features", "synthetic"),
}


def _package(module: str) -> str:
    """``terrainctl.core.models`` → ``core``; ``terrainctl.errors`` → ``errors``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every absolute terrainctl import in ``path``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.startswith("terrainctl")]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "terrainctl":
                found += [(node.lineno, f"terrainctl.{a.name}") for a in node.names]
            elif node.module.startswith("terrainctl."):
                found.append((node.lineno, node.module))
    return found


def _modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_follow_the_layers(path: Path) -> None:
    rel = path.relative_to(PACKAGE)
    layer = rel.parts[0] if len(rel.parts) > 1 else rel.stem
    forbidden = FORBIDDEN.get(layer, ())
    bad = [f"{rel}:{line} imports {mod}" for line, mod in _imports(path)
           if _package(mod) in forbidden]  # fmt: skip
    assert not bad, "; ".join(bad)


def test_every_package_says_what_it_may_import() -> None:
    for init in sorted(PACKAGE.glob("*/__init__.py")) + sorted(PACKAGE.glob("*/*/__init__.py")):
        doc = ast.get_docstring(ast.parse(init.read_text())) or ""
        assert "May import" in doc, init


def test_the_checker_sees_a_violation(tmp_path: Path) -> None:
    bad = tmp_path / "m.py"
    bad.write_text("def f():\n    from terrainctl.stages import train\n    import terrainctl.cli\n")
    assert [m for _, m in _imports(bad)] == ["terrainctl.stages", "terrainctl.cli"]


def test_the_real_pipeline_reaches_the_simulated_world_only_to_write_it() -> None:
    # stages/, core/ and io/ take nothing from synthetic/ (the terrain names the controller
    # uses live in core/terrains) except the two modules that write a simulated dataset
    allowed = {"io/synth_writer.py", "stages/synth_dataset.py"}
    bad = []
    for path in _modules():
        rel = path.relative_to(PACKAGE)
        if rel.parts[0] in ("stages", "core", "io") and rel.as_posix() not in allowed:
            bad += [f"{rel}:{line} imports {mod}" for line, mod in _imports(path)
                    if _package(mod) == "synthetic"]  # fmt: skip
    assert not bad, "; ".join(bad)
