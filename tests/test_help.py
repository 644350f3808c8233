"""Every command's --help renders its help texts whole: bracketed defaults, choices and
notes survive rich markup, and synth-dataset lists its presets."""

from __future__ import annotations

import re
from typing import Any

import pytest
import typer
from typer.testing import CliRunner

from terrainctl.cli import app
from terrainctl.synthetic import PRESET_HELP, PRESETS

runner = CliRunner()
GROUP: Any = typer.main.get_command(app)
# what rich reads as a markup tag (rich.markup.RE_TAGS): `[` + a lower-case letter, #, / or @
TAG = re.compile(r"(?<!\\)\[([a-z#/@][^\[]*?)\]")
ESCAPED = re.compile(r"\\\[[^\]]*\]")  # \[...] (rich prints [...])
STYLES = {"bold", "/bold"}  # the markup the help texts use on purpose


def _help(name: str) -> str:
    """``terrainctl NAME --help`` on one wide line per entry, box characters dropped."""
    result = runner.invoke(app, [name, "--help"], env={"COLUMNS": "1000", "TERMINAL_WIDTH": "1000"})
    assert result.exit_code == 0, result.output
    return re.sub(r"[\s│╭╮╰╯─]+", " ", result.stdout)


def _plain(escaped: str) -> str:
    return escaped.replace("\\[", "[")


def _texts(name: str) -> list[tuple[str, str]]:
    command = GROUP.commands[name]
    return [("help", command.help or "")] + [
        (p.name, p.help or "") for p in command.params if getattr(p, "help", None)
    ]


@pytest.mark.parametrize("name", sorted(GROUP.commands))
def test_no_help_text_holds_a_bracket_rich_would_eat(name: str) -> None:
    eaten = [(where, m.group()) for where, text in _texts(name) for m in TAG.finditer(text)
             if m.group(1) not in STYLES]  # fmt: skip
    assert eaten == [], f"{name}: write these as \\[...]"


@pytest.mark.parametrize("name", sorted(GROUP.commands))
def test_bracketed_notes_and_defaults_appear_in_help(name: str) -> None:
    shown = _help(name)
    expected = [_plain(m.group()) for _, text in _texts(name) for m in ESCAPED.finditer(text)]
    for param in GROUP.commands[name].params:
        if getattr(param, "hidden", False) or param.param_type_name != "option":
            continue
        if param.required:
            expected.append("[required]")
        elif param.default not in (None, False, [], ()) and param.show_default is not False:
            expected.append(f"[default: {param.default}]")
    missing = [e for e in expected if re.sub(r"\s+", " ", e) not in shown]
    assert missing == [], f"{name} --help lacks {missing}"


def test_escaped_notes_are_checked() -> None:
    """The checks above see the notes they must: ingest's two, the scheduler's env."""
    assert [_plain(m.group()) for _, t in _texts("ingest") for m in ESCAPED.finditer(t)] == [
        "[default: humble]", "[default: all cores]", "[env: TERRAINCTL_SCHEDULER]"
    ]  # fmt: skip
    shown = _help("ingest")
    assert "typestore for files that store no message definitions [default: humble]." in shown
    assert "Recordings ingested in parallel [default: all cores]." in shown


def test_synth_dataset_help_lists_every_preset_with_its_line() -> None:
    assert sorted(PRESET_HELP) == sorted(PRESETS)
    shown = _help("synth-dataset")
    for name, line in PRESET_HELP.items():
        assert f"{name}: {line}" in shown
    assert "-o --output" in shown or "--output -o" in shown
    assert "synth-dataset [OPTIONS]" in shown  # the deprecated OUT_DIR argument is not shown


def test_the_cli_starts_without_numpy_pyarrow_or_a_stage() -> None:
    """Command modules import their stage inside the command: --help stays fast."""
    import subprocess
    import sys

    code = "import sys, terrainctl.cli; print(' '.join(sorted(sys.modules)))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = done.stdout.split()
    assert "terrainctl.cli.data" in loaded and "terrainctl.cli.simulate" in loaded
    later = ("numpy", "pyarrow", "terrainctl.stages", "terrainctl.io", "terrainctl.core")
    heavy = [m for m in loaded if m.startswith(later)]
    assert heavy == []
