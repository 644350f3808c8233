"""The words the learning commands share: option help, the core's errors, old option names.

The core describes a bad value in its own terms (:class:`~terrainctl.errors.InvalidValueError`
with a ``name``); each command says which of its options carried that value and how to fix
it, so the line the user reads names the flag.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import TypeVar

from rich.console import Console
from rich.markup import escape

from terrainctl.errors import InvalidValueError

T = TypeVar("T")

# the same help for the options train, evaluate and fuse share
JSON_HELP = "Print the {} as JSON on stdout."
JOBS_HELP = "Fits run in parallel (default: all cores; threads under 2,000 rows)."
OUTPUT_HELP = "{} to write (an existing file is replaced)."

# an error ``name`` → (the option that carries it, or "" when the reason already says what;
# the fix to add, or "")
Flags = Mapping[str, tuple[str, str]]


@contextmanager
def named_options(flags: Flags) -> Iterator[None]:
    """Re-raise a core :class:`InvalidValueError` that ``flags`` knows with its option and
    fix (``--cv 'loo': unknown (use ...)``); any other error passes unchanged."""
    try:
        yield
    except InvalidValueError as error:
        if error.name not in flags:
            raise
        flag, fix = flags[error.name]
        raise error.for_option(flag, fix) from None


def deprecated_alias(value: T, old: T | None, old_flag: str, new_flag: str, err: Console) -> T:
    """``old`` (the value of a hidden deprecated ``old_flag``) when given, after a one-line
    notice on stderr; else ``value`` (that of ``new_flag``)."""
    if old is None:
        return value
    notice = f"warning: {old_flag} is deprecated and will be removed; use {new_flag}"
    err.print(f"[yellow]{escape(notice)}[/yellow]", highlight=False, soft_wrap=True)
    return old
