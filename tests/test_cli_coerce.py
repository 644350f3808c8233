"""cli._coerce: every value it coerces without pydantic equals what typer's adapter returns."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import typer.main
from typer._click.exceptions import BadParameter
from typer._coercion import build_runtime_param

from terrainctl.cli import app
from terrainctl.cli._coerce import _UNHANDLED, plain_value

VALUES: list[Any] = [
    "abc", "", " 5", "5", "-5", "007", "1_000", "+3", "0.25", "-1.5", "1e3", "inf", "nan",
    "12345678901234567890", 5, -2, 0.5, True, ("a", "b"), ["x"], ("1", "2"), (), "ft=/foot/ft",
]  # fmt: skip


def _params() -> list[Any]:
    out: list[Any] = []

    def walk(cmd: Any) -> None:
        out.extend(getattr(cmd, "params", []))
        for sub in getattr(cmd, "commands", {}).values():
            walk(sub)

    walk(typer.main.get_command(app))
    return out


def _typer(param: Any, value: Any) -> Any:
    try:
        return build_runtime_param(param.type_descriptor).coerce(value, param=param, ctx=None)
    except BadParameter as err:
        return ("error", str(err))


def test_plain_values_match_typer_adapters(tmp_path: Path) -> None:
    existing = tmp_path / "here.txt"
    existing.write_text("x")
    checked = 0
    for param in _params():
        if param.type_descriptor.annotation is bool:
            continue
        for value in [*VALUES, str(existing), str(tmp_path), str(tmp_path / "missing")]:
            ours = plain_value(param.type_descriptor, value, param, None)
            if ours is _UNHANDLED:
                continue
            want = _typer(param, value)
            assert type(ours) is type(want) and ours == want, (param.name, value, ours, want)
            checked += 1
    assert checked > 200  # Path, str, int, float and list[str] parameters all took part


@pytest.mark.parametrize("value", ["1_000", " 5", "+3", "1e3"])
def test_unusual_numbers_go_to_typer(value: str) -> None:
    (jobs,) = [p for p in _params() if p.name == "jobs"][:1]
    assert plain_value(jobs.type_descriptor, value, jobs, None) is _UNHANDLED


def test_ingest_help_does_not_import_pydantic() -> None:
    code = (
        "import sys\nfrom terrainctl.cli import main\nsys.argv = ['terrainctl', 'ingest', "
        "'--help']\ntry:\n    main()\nexcept SystemExit:\n    pass\n"
        "print('pydantic' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)  # fmt: skip
    assert done.stdout.strip().splitlines()[-1] == "False"
    assert "--output" in done.stdout


def test_bad_integer_keeps_typers_message(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    result = CliRunner().invoke(app, ["ingest", str(tmp_path), "-o", str(tmp_path / "o"),
                                      "--jobs", "many"])  # fmt: skip
    assert result.exit_code == 2
    assert "Invalid value for '--jobs': Input should be a valid integer" in result.output
