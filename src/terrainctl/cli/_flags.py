"""Errors about a library parameter, re-spelt as the command's own option."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from terrainctl.errors import TerrainctlError


@contextmanager
def options(names: dict[str, str]) -> Iterator[None]:
    """Within the block, an error whose ``param`` (the library's words for the value at
    fault, e.g. ``vote window``) is in ``names`` is raised with it spelt as the option the
    user typed (``--window``); other errors pass unchanged."""
    try:
        yield
    except TerrainctlError as error:
        if error.param in names:
            raise error.spelt(names[error.param]) from None
        raise
