"""One writer per output folder: an exclusive ``flock`` on ``<folder>/.terrainctl.lock``.

The lock file holds the pid of the run that has it, so a second run fails at once with a
line naming that pid. The kernel drops the lock when its holder exits, even by kill -9;
temporary files such a run leaves behind (``.<name>.tmp-<pid>``) are removed by the next.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from terrainctl.errors import OutputError

LOCK_FILE = ".terrainctl.lock"
_TEMP = re.compile(r"^\..+\.tmp-(\d+)$")


@contextmanager
def output_lock(folder: Path) -> Iterator[None]:
    """Hold the exclusive lock of ``folder`` (created if missing) for the ``with`` body."""
    path = folder / LOCK_FILE
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as err:
        msg = f"{folder}: cannot create the output directory or its lock ({err.strerror})"
        raise OutputError(msg) from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            msg = (
                f"{folder}: another terrainctl run (pid {holder}) is writing this output "
                "folder; wait for it to finish or choose another output"
            )
            raise OutputError(msg) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's live process
    return True


def remove_stale_siblings(final: Path) -> None:
    """Delete ``.<final name>.tmp-<pid>`` files of dead pids beside ``final``."""
    try:
        stale = list(final.parent.glob(f".{_glob_escape(final.name)}.tmp-*"))
    except OSError:
        return
    for path in stale:
        match = _TEMP.match(path.name)
        if match is not None and not _alive(int(match.group(1))):
            with contextlib.suppress(OSError):
                path.unlink()


def _glob_escape(name: str) -> str:
    return "".join(f"[{c}]" if c in "*?[" else c for c in name)


def remove_stale_temp(folder: Path) -> list[Path]:
    """Delete ``.<name>.tmp-<pid>`` files of dead pids in ``folder`` and its subfolders
    (one level deep, as ingest writes them); return what was removed."""
    removed: list[Path] = []
    candidates = [*folder.glob(".*.tmp-*"), *folder.glob("*/.*.tmp-*")]
    for path in sorted(candidates):
        match = _TEMP.match(path.name)
        if match is None or _alive(int(match.group(1))) or not path.is_file():
            continue
        try:
            path.unlink()
        except OSError:
            continue
        removed.append(path)
    return removed
