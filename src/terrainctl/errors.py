"""The error hierarchy: one root the CLI catches, one subclass per area.

Every message names the file, topic or value at fault and, where there is one, the fix.
"""

from __future__ import annotations


class TerrainctlError(Exception):
    """Root of every error terrainctl raises on purpose; its message is one line (a
    library's multi-line text inside it is joined)."""

    exit_code = 1

    def __init__(self, *args: object, param: str | None = None) -> None:
        if args and isinstance(args[0], str) and "\n" in args[0]:
            lines = (part.strip() for part in args[0].splitlines())
            args = (" ".join(part for part in lines if part), *args[1:])
        super().__init__(*args)
        # the input at fault as the library names it; the message starts with these words
        self.param = param

    def spelt(self, option: str) -> TerrainctlError:
        """The same error with its leading ``param`` words spelt as the front end's
        ``option`` (``window 4: ...`` → ``--window 4: ...``); unchanged without a param."""
        import copy

        text = str(self)
        if self.param is None or not text.startswith(self.param):
            return self
        renamed = copy.copy(self)
        renamed.args = (option + text[len(self.param) :], *self.args[1:])
        renamed.param = None
        return renamed


class ConfigError(TerrainctlError):
    """A manifest, ``terrainctl.toml`` or command-line option is invalid."""

    exit_code = 2


class DatasetError(TerrainctlError):
    """A dataset directory cannot be read as a set of recordings."""

    exit_code = 2


class ReaderError(TerrainctlError):
    """A log file is truncated, corrupt, empty, of an unknown format or under-delivers."""

    exit_code = 3


class MessageError(ReaderError):
    """One message is malformed (e.g. an Image whose data length is not height x step)."""


class FeatureError(TerrainctlError):
    """An extractor failed on a recording (the message names both)."""

    exit_code = 3


class ModelError(TerrainctlError):
    """A model file is unreadable, untrusted, or does not match the features given to it."""

    exit_code = 3


class QualityGateError(TerrainctlError):
    """An ``evaluate`` threshold or baseline comparison failed (what a user's CI checks)."""

    exit_code = 5


class OutputError(TerrainctlError):
    """An output directory or file cannot be written (also: a full disk, a held lock)."""

    exit_code = 4


class IngestFailuresError(TerrainctlError):
    """Recordings of a raw dataset failed to ingest under a command that needs them all.

    ``lines`` are the failures, one line each, as ``ingest`` prints them.
    """

    exit_code = 1

    def __init__(self, lines: list[str], hint: str) -> None:
        super().__init__(f"{len(lines)} recording(s) failed to ingest; {hint}")
        self.lines = lines


class InternalError(TerrainctlError):
    """An unexpected exception: a bug or an input no check foresaw (EX_SOFTWARE)."""

    exit_code = 70


__all__ = [
    "ConfigError",
    "DatasetError",
    "FeatureError",
    "IngestFailuresError",
    "InternalError",
    "MessageError",
    "ModelError",
    "OutputError",
    "QualityGateError",
    "ReaderError",
    "TerrainctlError",
]
