"""MCAP chunks parsed in bulk: one decompressed buffer and the offsets of its messages.

mcap's stream reader builds one Python object per record, which dominates the cost of
reading small fixed-layout messages. Here a chunk is decompressed once (zstd / lz4, CRC
checked as mcap does) and only the record headers are walked; Message fields are then
gathered with numpy from the offsets. Schema and Channel records inside a chunk are rare
and are parsed with mcap's own record classes.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from io import BytesIO
from typing import Any

import numpy as np
from numpy.typing import NDArray

OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_STATISTICS = 0x03, 0x04, 0x05, 0x0B
MESSAGE_HEADER = 22  # channel_id u16, sequence u32, log_time u64, publish_time u64


Buffer = bytes | memoryview


@dataclass(frozen=True, slots=True)
class MessageBatch:
    """The messages of one chunk, in file order; ``data`` of message i is
    ``buffer[starts[i] : starts[i] + lengths[i]]``."""

    buffer: Buffer
    channel_ids: NDArray[np.int64]
    log_times: NDArray[np.int64]
    publish_times: NDArray[np.int64]
    sequences: NDArray[np.int64]
    starts: NDArray[np.int64]
    lengths: NDArray[np.int64]

    def __len__(self) -> int:
        return len(self.starts)

    def data(self, i: int) -> Buffer:
        """Serialized bytes of message ``i`` (a view when ``buffer`` is a memoryview)."""
        start = int(self.starts[i])
        return self.buffer[start : start + int(self.lengths[i])]


@dataclass(frozen=True, slots=True)
class ChunkRecord:
    """An MCAP Chunk record's fields; ``data`` is a view of the record's bytes (no copy)."""

    message_start_time: int
    message_end_time: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    data: memoryview
    data_crc: int | None = None  # zlib.crc32 of ``data``, when read_records computed it


def chunk_record(content: bytes) -> ChunkRecord:
    """Parse a Chunk record's content as ``mcap.records.Chunk.read`` does, without copying
    the compressed records (same exceptions on a short record: struct.error, EndOfFile)."""
    return _chunk_fields(content)[0]


def _chunk_fields(content: bytes) -> tuple[ChunkRecord, int]:
    """:func:`chunk_record` and the offset of its records in ``content``."""
    from mcap.exceptions import EndOfFile

    view = memoryview(content)
    pos = 0

    def take(n: int) -> memoryview:
        nonlocal pos
        piece = view[pos : pos + n]
        pos += len(piece)
        if n and not len(piece):
            raise EndOfFile()
        return piece

    start, end, size = (struct.unpack("<Q", take(8))[0] for _ in range(3))
    crc = struct.unpack("<I", take(4))[0]
    compression = str(take(struct.unpack("<I", take(4))[0]), "utf-8")
    length = struct.unpack("<Q", take(8))[0]
    at = pos
    data = take(length)
    return ChunkRecord(start, end, size, crc, compression, data), at


def decompress(chunk: Any) -> Buffer:
    """The uncompressed records of a Chunk record (:class:`ChunkRecord` or mcap's), CRC-checked;
    an uncompressed chunk's records are returned as they are (a view, no copy)."""
    if chunk.compression == "zstd":
        import zstandard

        data: Buffer = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size
        )
    elif chunk.compression == "lz4":
        import lz4.frame

        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        msg = f"unsupported chunk compression {chunk.compression!r}"
        raise ValueError(msg)
    if len(data) != chunk.uncompressed_size:
        msg = f"chunk decompresses to {len(data)} bytes, header says {chunk.uncompressed_size}"
        raise ValueError(msg)
    known = getattr(chunk, "data_crc", None) if chunk.compression == "" else None
    if chunk.uncompressed_crc and (known if known is not None else zlib.crc32(data)) != (
        chunk.uncompressed_crc
    ):
        msg = "chunk CRC mismatch"
        raise ValueError(msg)
    return data


def record_rows(
    view: NDArray[np.uint8], offsets: NDArray[np.int64], width: int
) -> NDArray[np.uint8]:
    """``view[offsets[i] : offsets[i] + width]`` as rows of an (n, width) array.

    Evenly spaced offsets (a chunk of same-size records) give a strided view of ``view``
    without a copy; any others are gathered. Every row must lie inside ``view``.
    """
    n = len(offsets)
    if n > 1:
        step = int(offsets[1] - offsets[0])
        even = step >= width and bool(np.all(np.diff(offsets) == step))
    else:
        step, even = width, n == 1
    if even and int(offsets[0]) >= 0 and int(offsets[-1]) + width <= len(view):
        start = view[int(offsets[0]) :]
        rows: NDArray[np.uint8] = np.lib.stride_tricks.as_strided(
            start, (n, width), (step, 1), writeable=False
        )
        return rows
    gathered: NDArray[np.uint8] = view[offsets[:, None] + np.arange(width)]
    return gathered


def columns_of(rows: NDArray[np.uint8], at: int, size: int, kind: str) -> NDArray[Any]:
    """Bytes ``at : at + size`` of every row as one little-endian value each (int64 copy)."""
    values: NDArray[Any] = rows[:, at : at + size].view(kind)[:, 0]  # a view: rows' last
    return values.astype(np.int64)  # axis is contiguous; one copy here


def _uniform_offsets(buf: Buffer) -> NDArray[np.int64] | None:
    """Record offsets when every record is a Message of the first record's length."""
    size = len(buf)
    if size < 9 or buf[0] != OP_MESSAGE:
        return None
    stride = 9 + struct.unpack_from("<Q", buf, 1)[0]
    if stride <= 9 or size % stride:
        return None
    offsets = np.arange(0, size, stride, dtype=np.int64)
    view = np.frombuffer(buf, dtype=np.uint8)
    if np.any(view[offsets] != OP_MESSAGE):
        return None
    lengths = columns_of(record_rows(view, offsets, 9), 1, 8, "<u8")
    return offsets if np.all(lengths == stride - 9) else None


def walk_chunk(buf: Buffer) -> tuple[NDArray[np.int64], list[tuple[int, Buffer]]]:
    """Offsets of the Message records in ``buf`` and the other records as (opcode, content)."""
    offsets = _uniform_offsets(buf)
    if offsets is not None:
        return offsets, []
    found: list[int] = []
    others: list[tuple[int, Buffer]] = []
    unpack = struct.Struct("<BQ").unpack_from
    pos, end = 0, len(buf)
    while pos < end:
        if end - pos < 9:
            msg = "chunk ends inside a record header"
            raise ValueError(msg)
        opcode, length = unpack(buf, pos)
        if opcode == 0:
            msg = f"chunk record at byte {pos} has opcode 0x00, which MCAP reserves"
            raise ValueError(msg)
        if pos + 9 + length > end:
            msg = "chunk record runs past the chunk end"
            raise ValueError(msg)
        if opcode == OP_MESSAGE:
            if not found:  # the rest may be uniform (Schema / Channel records lead a chunk)
                rest = _uniform_offsets(memoryview(buf)[pos:])
                if rest is not None:
                    return rest + pos, others
            found.append(pos)
        elif opcode in (OP_SCHEMA, OP_CHANNEL):
            others.append((opcode, buf[pos + 9 : pos + 9 + length]))
        pos += 9 + length
    return np.asarray(found, dtype=np.int64), others


def message_batch(buf: Buffer, offsets: NDArray[np.int64]) -> MessageBatch:
    """Gather the Message fields at record ``offsets`` of ``buf``."""
    rows = record_rows(np.frombuffer(buf, dtype=np.uint8), offsets, 9 + MESSAGE_HEADER)

    def field(at: int, size: int, kind: str) -> NDArray[np.int64]:
        return columns_of(rows, at, size, kind)

    lengths = field(1, 8, "<u8") - MESSAGE_HEADER
    if np.any(lengths < 0):
        msg = "Message record shorter than its fixed fields"
        raise ValueError(msg)
    return MessageBatch(
        buffer=buf,
        channel_ids=field(9, 2, "<u2"),
        sequences=field(11, 4, "<u4"),
        log_times=field(15, 8, "<u8"),
        publish_times=field(23, 8, "<u8"),
        starts=offsets + 9 + MESSAGE_HEADER,
        lengths=lengths,
    )


OP_FOOTER, OP_CHUNK, OP_DATA_END = 0x02, 0x06, 0x0F
MAGIC = b"\x89MCAP0\r\n"


def read_records(stream: Any, size: int) -> Iterator[tuple[int, bytes | ChunkRecord]]:
    """Top-level records of an MCAP stream as (opcode, content), up to the Footer; a Chunk
    as its :class:`ChunkRecord` (its content bytes when they do not parse).

    Checks the leading and trailing magic, record lengths against the file ``size`` and
    the data-section CRC of the DataEnd record. Index records are read but not parsed, so
    their cost does not grow with one Python object per indexed message. An uncompressed
    chunk's records are CRC'd once, for both the data-section and the chunk's own CRC.
    """
    if stream.read(8) != MAGIC:
        msg = "no MCAP magic at the start"
        raise ValueError(msg)
    crc = zlib.crc32(MAGIC)
    header = struct.Struct("<BQ")
    pos = 8
    while True:
        head = stream.read(9)
        if len(head) < 9:
            msg = f"file ends at byte {pos} before the MCAP footer (truncated)"
            raise ValueError(msg)
        opcode, length = header.unpack(head)
        if opcode == 0:  # reserved: zeros where records belong (a sparse or zeroed file)
            msg = f"record at byte {pos} has opcode 0x00, which MCAP reserves (zeroed data)"
            raise ValueError(msg)
        if pos + 9 + length > size:
            msg = f"record at byte {pos} claims {length} bytes, past the end of the file"
            raise ValueError(msg)
        content = stream.read(length)
        if len(content) < length:
            msg = f"file ends inside the record at byte {pos} (truncated)"
            raise ValueError(msg)
        if opcode == OP_DATA_END:
            expected = struct.unpack_from("<I", content)[0] if length >= 4 else 0
            if expected and expected != crc:
                msg = "data section CRC mismatch"
                raise ValueError(msg)
        elif opcode == OP_CHUNK and (chunk := _crc_chunk(content)) is not None:
            record, before, after = chunk
            assert record.data_crc is not None
            crc = zlib.crc32(before, zlib.crc32(head, crc))
            crc = crc32_combine(crc, record.data_crc, len(record.data))
            crc = zlib.crc32(after, crc)
            pos += 9 + length
            yield opcode, record
            continue
        else:
            crc = zlib.crc32(content, zlib.crc32(head, crc))
        pos += 9 + length
        yield opcode, content
        if opcode == OP_FOOTER:
            if stream.read(8) != MAGIC:
                msg = "no MCAP magic after the footer"
                raise ValueError(msg)
            return


def _crc_chunk(content: bytes) -> tuple[ChunkRecord, memoryview, memoryview] | None:
    """An uncompressed Chunk with the CRC of its records, and the bytes before and after
    them; None for a compressed or unparsable one (CRC'd whole, parsed by the caller)."""
    try:
        record, at = _chunk_fields(content)
    except Exception:
        return None
    if record.compression != "":
        return None
    view = memoryview(content)
    data_crc = zlib.crc32(record.data)
    done = ChunkRecord(record.message_start_time, record.message_end_time,
                       record.uncompressed_size, record.uncompressed_crc, record.compression,
                       record.data, data_crc)  # fmt: skip
    return done, view[:at], view[at + len(record.data) :]


_CRC_SHIFTS: list[list[int]] = []  # GF(2) operators: append 2**k zero bytes to a CRC-32


def _gf2_times(matrix: list[int], vector: int) -> int:
    out, i = 0, 0
    while vector:
        if vector & 1:
            out ^= matrix[i]
        vector >>= 1
        i += 1
    return out


def crc32_combine(crc1: int, crc2: int, len2: int) -> int:
    """zlib's crc32_combine: the CRC-32 of A + B from crc32(A), crc32(B) and len(B)."""
    if not _CRC_SHIFTS:
        matrix = [0xEDB88320] + [1 << n for n in range(31)]  # shift by one zero bit
        for _ in range(3):  # 8 zero bits: one zero byte
            matrix = [_gf2_times(matrix, matrix[n]) for n in range(32)]
        _CRC_SHIFTS.append(matrix)
    while len(_CRC_SHIFTS) < len2.bit_length():  # built as far as lengths need (start-up)
        matrix = _CRC_SHIFTS[-1]
        _CRC_SHIFTS.append([_gf2_times(matrix, matrix[n]) for n in range(32)])
    k = 0
    while len2:
        if len2 & 1:
            crc1 = _gf2_times(_CRC_SHIFTS[k], crc1)
        len2 >>= 1
        k += 1
    return crc1 ^ crc2


def parse(opcode: int, content: Buffer) -> Any:
    """One record from its content bytes, with mcap's record classes."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Chunk, Message, Schema, Statistics

    stream = ReadDataStream(BytesIO(content))
    if opcode == OP_MESSAGE:
        return Message.read(stream, len(content))
    readers: dict[int, Any] = {
        OP_SCHEMA: Schema,
        OP_CHANNEL: Channel,
        OP_CHUNK: Chunk,
        OP_STATISTICS: Statistics,
    }
    return readers[opcode].read(stream)
