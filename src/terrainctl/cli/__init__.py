"""The ``terrainctl`` command line: parse options, call one library function, print.

:mod:`terrainctl.cli.app` holds the Typer app and what the commands share; each command
module (``data``: ingest, synth-dataset, features; ``learn``; ``fuse``; ``control``;
``simulate``) registers its commands on it when imported here.

Exit codes: 0 success; 1 some recordings failed (``ingest --keep-going``, or a raw
dataset given to features / train / synth-controller without ``--keep-going``); 2 bad
usage, configuration or dataset (also an unreachable ``--scheduler``); 3 an unreadable,
corrupt or under-delivering log, or a model file that is unreadable, untrusted or does
not match its features; 4 an output that cannot be written (permissions, a full disk,
another run holding the output's lock); 5 an ``evaluate`` quality gate failed; 70 an
internal error (an unexpected exception: a bug; with ``--keep-going`` the other
recordings are still ingested); 130 interrupted (Ctrl-C).

May import: stages/ (one call per command, inside the command), io/ for what it prints,
and the rest; nothing imports cli/.
"""

from __future__ import annotations

from terrainctl.cli.app import app, main

# isort: off
# the order of these imports is the order of `terrainctl --help`
from terrainctl.cli import data, learn, fuse, control, simulate  # noqa: F401
# isort: on

__all__ = ["app", "main"]
