"""Detect a log container's format from its content (magic bytes / structure), not its name."""

from __future__ import annotations

import stat
from enum import StrEnum
from pathlib import Path

from terrainctl.errors import ReaderError

ROS1_MAGIC = b"#ROSBAG V2.0\n"
MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"
PARQUET_MAGIC = b"PAR1"


class Format(StrEnum):
    """Container formats ``ingest`` reads."""

    ROS1 = "ros1-bag"
    ROS2_DIR = "ros2-bag-dir"
    SQLITE3 = "ros2-sqlite3"
    MCAP = "mcap"
    PARQUET = "parquet"


def sniff_format(path: Path) -> Format | None:
    """Return the format of ``path`` from its content, or None if it is not a log.

    A directory is a ROS2 bag when it holds ``metadata.yaml``; files are recognised by
    their leading magic bytes only, so a renamed file is still read correctly.
    """
    if path.is_dir():
        return Format.ROS2_DIR if (path / "metadata.yaml").is_file() else None
    _require_regular(path)
    try:
        with path.open("rb") as stream:
            head = stream.read(16)
    except OSError as err:
        msg = f"{path}: cannot be read ({err.strerror}); check its permissions"
        raise ReaderError(msg) from None
    if head.startswith(ROS1_MAGIC):
        return Format.ROS1
    if head.startswith(MCAP_MAGIC):
        return Format.MCAP
    if head.startswith(SQLITE_MAGIC):
        return Format.SQLITE3
    if head.startswith(PARQUET_MAGIC):
        return Format.PARQUET
    return None


_KINDS = {stat.S_IFIFO: "a FIFO (named pipe)", stat.S_IFCHR: "a character device",
          stat.S_IFBLK: "a block device", stat.S_IFSOCK: "a socket"}  # fmt: skip


def _require_regular(path: Path) -> None:
    """Refuse, without opening it, anything that is not a regular file (a FIFO would block)."""
    try:
        mode = path.stat().st_mode
    except OSError as err:
        msg = f"{path}: cannot be read ({err.strerror})"
        raise ReaderError(msg) from None
    if not stat.S_ISREG(mode):
        kind = _KINDS.get(stat.S_IFMT(mode), "not a regular file")
        msg = f"{path}: is {kind}, not a log file; copy the log to a regular file"
        raise ReaderError(msg)


LOG_SUFFIXES = frozenset({".bag", ".db3", ".mcap", ".parquet"})


def detect_format(path: Path) -> Format:
    """Like :func:`sniff_format`, but a file that is not a known log is an error."""
    fmt = sniff_format(path)
    if fmt is not None:
        return fmt
    if path.is_dir():
        msg = f"{path}: a directory without metadata.yaml is not a ROS2 bag"
        raise ReaderError(msg)
    size = path.stat().st_size
    if size == 0:
        msg = f"{path}: file is empty (0 bytes); re-record or remove it"
        raise ReaderError(msg)
    msg = (
        f"{path}: not a ROS1 bag, ROS2 sqlite3/MCAP storage or Parquet file "
        "(unknown magic bytes); the file may be truncated at its start or of another format"
    )
    raise ReaderError(msg)
