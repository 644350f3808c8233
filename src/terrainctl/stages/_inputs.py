"""What several stages read the same way, so that no stage imports another.

A stage given a raw dataset ingests it into its cache first (:func:`captures_of`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from terrainctl.errors import IngestFailuresError
from terrainctl.io.cache import captures_cache

if TYPE_CHECKING:
    from terrainctl.execution import Executor


def captures_of(
    source: Path, cache: Path, *, keep_going: bool = False, executor: Executor | None = None
) -> Path:
    """``source`` if it holds captures, else the dataset ingested into ``cache``/captures.

    The cache is an ordinary captures folder: a re-run ingests only what changed. A
    recording that fails to ingest raises IngestFailuresError (every failure, one line each)
    unless ``keep_going``; its row then stays in the cache's recordings.parquet, and the
    feature tables made from it list it as skipped.
    """
    if (source / "recordings.parquet").is_file():
        return source
    from terrainctl.stages.ingest import ingest

    captures = captures_cache(cache)
    summary = ingest(source, captures, keep_going=True, executor=executor)
    if summary.failed and not keep_going:
        lines = [str(row["error"]) for row in summary.failed]
        raise IngestFailuresError(lines, "fix them, or pass --keep-going to go on without them")
    return captures
