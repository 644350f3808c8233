"""The Typer app every command registers on, its consoles and the helpers they share.

``main`` maps errors to exit codes (see :mod:`terrainctl.cli`). Every path and message is
printed literally (rich markup escaped), one line per error. Help texts are rich markup:
a literal ``[...]`` in one must be written ``\\[...]``.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console
from rich.markup import escape

from terrainctl import __version__
from terrainctl.cli._coerce import install as _install_plain_coercion
from terrainctl.errors import IngestFailuresError, InternalError, TerrainctlError

if TYPE_CHECKING:
    from terrainctl.execution import Executor

_install_plain_coercion()  # plain option values without pydantic (start-up time)
app = typer.Typer(
    name="terrainctl",
    help="Terrain classifiers and a terrain-aware gait supervisor from robot sensor logs.",
    no_args_is_help=True,
    rich_markup_mode="rich",
    add_completion=False,
    pretty_exceptions_enable=False,
)
# piped or redirected (not a terminal, no COLUMNS): a wide fixed layout instead of rich's
# 80 columns, so scripts and CI logs get one table row per line
PIPED_WIDTH = 200
out = Console()
if not out.is_terminal and "COLUMNS" not in os.environ:
    out = Console(width=PIPED_WIDTH)
err = Console(stderr=True)


def _version(value: bool) -> None:
    if value:
        out.print(f"terrainctl {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print version.")
    ] = False,
) -> None:
    """Terrain classifiers and a terrain-aware gait supervisor from robot sensor logs."""


SCHEDULER_HELP = (
    "Run on Dask: tcp://HOST:PORT of a `dask scheduler`, or local:N for a LocalCluster of N "
    "processes \\[env: TERRAINCTL_SCHEDULER]."
)
# --keep-going of the commands that ingest a raw dataset themselves (features, train, ...)
KeepGoingRaw = Annotated[
    bool,
    typer.Option(
        "--keep-going",
        help="Given a raw dataset: go on without the recordings that fail to ingest.",
    ),
]
# --force of the commands that ingest / featurize a raw dataset into their cache themselves
ForceCache = Annotated[
    bool,
    typer.Option(
        "--force",
        help="Given captures or a raw dataset: ingest and compute the features again instead "
        "of reusing the up-to-date cache.",
    ),
]
# --json of every command that prints a summary
AsJson = Annotated[bool, typer.Option("--json", help="Print the summary as JSON on stdout.")]


@contextmanager
def executor_for(jobs: int | None, scheduler: str | None) -> Iterator[Executor]:
    """The executor of ``--jobs`` / ``--scheduler``; a cluster's dashboard link printed once."""
    from terrainctl.execution import open_executor, scheduler_from

    with open_executor(jobs, scheduler_from(scheduler)) as executor:
        if executor.dashboard:
            err.print(escape(f"{executor.description}, dashboard: {executor.dashboard}"),
                      highlight=False, soft_wrap=True)  # fmt: skip
        yield executor


def json_out(doc: Any) -> None:
    """A --json document on stdout (sorted keys, so diffs of two runs are meaningful)."""
    sys.stdout.write(json.dumps(doc, indent=2, sort_keys=True) + "\n")


def error_line(text: str) -> None:
    """``error: TEXT`` on stderr, TEXT printed literally (paths may hold ``[...]``)."""
    err.print(f"[red]error:[/red] {escape(text)}", highlight=False, soft_wrap=True)


def deprecated(old: str, new: str) -> None:
    """The one-line notice on stderr for an old spelling that still works (hidden)."""
    err.print(escape(f"warning: {old} is deprecated; use {new}"), highlight=False, soft_wrap=True)


def report_skipped(skipped: list[dict[str, str]]) -> None:
    """The recordings a --keep-going run went on without, one line each on stderr."""
    for s in skipped:
        line = f"skipped {s['source']}, which failed to ingest: {s['error']}"
        err.print(f"[yellow]{escape(line)}[/yellow]", highlight=False, soft_wrap=True)


def main() -> None:
    """Console-script entry point: TerrainctlError → one line on stderr and its exit code.

    Any other exception is an internal error: one line naming its type, exit code 70
    (``TERRAINCTL_TRACEBACK=1`` shows the traceback instead).
    """
    try:
        app()
    except IngestFailuresError as error:
        for line in error.lines:
            error_line(line)
        error_line(str(error))
        sys.exit(error.exit_code)
    except TerrainctlError as error:
        error_line(str(error))
        sys.exit(error.exit_code)
    except Exception as error:  # a bug: still one line and a distinct exit code
        if os.environ.get("TERRAINCTL_TRACEBACK"):
            raise
        text = str(error).strip().splitlines()[0] if str(error).strip() else ""
        error_line(
            f"internal error ({type(error).__name__}: {text}); please report it "
            "(TERRAINCTL_TRACEBACK=1 shows the traceback)"
        )
        sys.exit(InternalError.exit_code)
