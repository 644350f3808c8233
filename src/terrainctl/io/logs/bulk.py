"""Bulk decoding of fixed-layout messages with numpy, instead of one Python object each.

``WrenchStamped`` and ``Imu`` are a ``std_msgs/Header`` followed by a fixed number of
float64 values (6 and 37); ``Wrench`` is the float64 block alone. Their wire layout is
therefore known once the frame_id length is read, in both encodings:

- CDR (little-endian, ``00 01`` encapsulation): 4-byte encapsulation, ``int32 sec``,
  ``uint32 nanosec``, ``uint32 len`` (including the NUL), the chars, padding so the
  float64 block starts 8-aligned relative to the end of the encapsulation.
- ROS1: ``uint32 seq``, ``uint32 sec``, ``uint32 nsec``, ``uint32 len`` (no NUL), the
  chars, the float64 block, no alignment.

A batch whose messages do not all match their layout exactly (big-endian CDR, a custom
definition with other fields, trailing bytes) returns None, and the caller falls back to
the generic deserializer for that batch.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from terrainctl.io.logs.mcap_chunks import columns_of, record_rows

# msgtype → (has header, number of float64 values)
LAYOUTS: dict[str, tuple[bool, int]] = {
    "geometry_msgs/msg/WrenchStamped": (True, 6),
    "geometry_msgs/msg/Wrench": (False, 6),
    "sensor_msgs/msg/Imu": (True, 37),
}


class Batch(NamedTuple):
    """Decoded batch: stamps (int64 ns, or None without header), frame ids, values (N, k)."""

    stamp_ns: NDArray[np.int64] | None
    frame_id: list[str]
    values: NDArray[np.float64]


def _gather_u32(buf: NDArray[np.uint8], pos: NDArray[np.int64]) -> NDArray[np.int64]:
    idx = pos[:, None] + np.arange(4)
    words: NDArray[np.uint32] = buf[idx].copy().view("<u4")[:, 0]
    return words.astype(np.int64)


def decode_batch(datas: list[bytes | memoryview], msgtype: str, encoding: str) -> Batch | None:
    """Decode ``datas`` (all of ``msgtype`` in ``encoding``) or return None if any differs."""
    if not datas:
        return None
    lengths = np.fromiter((len(d) for d in datas), dtype=np.int64, count=len(datas))
    starts = np.zeros(len(datas), dtype=np.int64)
    np.cumsum(lengths[:-1], out=starts[1:])
    return decode_fixed(b"".join(datas), starts, lengths, msgtype, encoding)


def _frame_ids(buf: NDArray[np.uint8], at: NDArray[np.int64], size: NDArray[np.int64]) -> list[str]:
    """The header frame_id strings (usually all equal: then decoded once)."""
    if size.min() == size.max():
        width = int(size[0])
        if width == 0:
            return [""] * len(at)
        text = buf[at[:, None] + np.arange(width)]
        if np.all(text == text[0]):
            return [bytes(text[0]).decode("utf-8", errors="replace")] * len(at)
    return [
        bytes(buf[a : a + n]).decode("utf-8", errors="replace")
        for a, n in zip(at.tolist(), size.tolist(), strict=True)
    ]


def decode_fixed(
    data: bytes | memoryview,
    starts: NDArray[np.int64],
    lengths: NDArray[np.int64],
    msgtype: str,
    encoding: str,
) -> Batch | None:
    """Decode the messages ``data[starts[i] : starts[i] + lengths[i]]`` or return None.

    None means some message does not have the fixed layout of ``msgtype`` (see module doc).
    """
    has_header, nvals = LAYOUTS[msgtype]
    if not len(starts) or encoding not in {"cdr", "ros1"}:
        return None
    buf = np.frombuffer(data, dtype=np.uint8)
    if has_header and lengths.min() == lengths.max():
        same = _decode_same_length(buf, starts, int(lengths[0]), nvals, encoding)
        if same is not None:
            return same
    base = starts + (4 if encoding == "cdr" else 0)
    # bytes 0-1 of the CDR encapsulation header are 00 01 for little-endian CDR
    if encoding == "cdr" and (
        lengths.min() < 4 or np.any(buf[starts] != 0) or np.any(buf[starts + 1] != 1)
    ):
        return None
    stamp_ns: NDArray[np.int64] | None = None
    frame_ids: list[str] = []
    if has_header:
        off = 0 if encoding == "cdr" else 4  # skip ROS1 seq
        if np.any(lengths < (base - starts) + off + 12):
            return None
        sec = _gather_u32(buf, base + off)
        nsec = _gather_u32(buf, base + off + 4)
        if encoding == "cdr":
            sec = np.where(sec >= 2**31, sec - 2**32, sec)  # int32 in CDR
        strlen = _gather_u32(buf, base + off + 8)
        text_at = base + off + 12
        if encoding == "cdr":
            value_at = base + ((off + 12 + strlen + 7) // 8) * 8
            text_len = np.maximum(strlen - 1, 0)
        else:
            value_at = text_at + strlen
            text_len = strlen
        stamp_ns = sec * 1_000_000_000 + nsec
    else:
        value_at = base
    if np.any(value_at + 8 * nvals != starts + lengths):
        return None
    if has_header:
        frame_ids = _frame_ids(buf, text_at, text_len)
    idx = value_at[:, None] + np.arange(8 * nvals)
    values = buf[idx].copy().view("<f8").reshape(len(starts), nvals)
    return Batch(stamp_ns, frame_ids, values)


def _decode_same_length(
    buf: NDArray[np.uint8], starts: NDArray[np.int64], size: int, nvals: int, encoding: str
) -> Batch | None:
    """:func:`decode_fixed` of messages of one length ``size`` with one frame_id length:
    every field sits at the same offset of each message, read from an (n, size) row view
    (no gather when the messages are evenly spaced). None: not that case, or not the layout
    (the general path then decides)."""
    cdr = encoding == "cdr"
    base = 4 if cdr else 0
    off = base + (0 if cdr else 4)  # ROS1: seq first
    if size < off + 12 or int(starts.min()) < 0 or int(starts.max()) + size > len(buf):
        return None
    rows = record_rows(buf, starts, size)
    if cdr and (np.any(rows[:, 0] != 0) or np.any(rows[:, 1] != 1)):
        return None
    strlen = columns_of(rows, off + 8, 4, "<u4")
    width = int(strlen[0])
    if np.any(strlen != width):
        return None
    if cdr:
        value_at = base + ((off - base + 12 + width + 7) // 8) * 8
        text_len = max(width - 1, 0)
    else:
        value_at, text_len = off + 12 + width, width
    if value_at + 8 * nvals != size:
        return None
    sec = columns_of(rows, off, 4, "<u4")
    if cdr:
        sec = np.where(sec >= 2**31, sec - 2**32, sec)  # int32 in CDR
    stamp_ns = sec * 1_000_000_000 + columns_of(rows, off + 4, 4, "<u4")
    text = rows[:, off + 12 : off + 12 + text_len]
    if text_len and not np.all(text == text[0]):
        frame_ids = [bytes(t).decode("utf-8", errors="replace") for t in text]
    else:
        frame_ids = [bytes(text[0]).decode("utf-8", errors="replace")] * len(starts)
    block = np.ascontiguousarray(rows[:, value_at:size])
    return Batch(stamp_ns, frame_ids, block.view("<f8").reshape(len(starts), nvals))
