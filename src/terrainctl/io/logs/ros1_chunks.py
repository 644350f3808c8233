"""ROS1 bag chunks read in bulk: the index as numpy arrays, messages as :class:`MessageBatch`.

rosbags' ROS1 reader builds one Python tuple per index entry when it opens a bag and one
``(connection, time, bytes)`` per message when it reads: for small fixed-layout messages that
is most of an ingest. Here the bag's connections, chunk infos and chunk headers are read with
rosbags' own record readers, each chunk's IndexData is read into numpy at once, and the
messages are yielded in exactly the order ``Reader.messages()`` yields them (by time; ties
by connection order, then file order) as one batch per run of messages of the same chunk.

A bag this module does not open the same way (no index, encryption, an IndexData version
other than 1, any parse error) returns None from :func:`open_index`, and the caller reads it
with rosbags as before: its error messages stay rosbags'.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrainctl.io.logs.mcap_chunks import MessageBatch, columns_of, record_rows

_ENTRY = np.dtype([("sec", "<u4"), ("nsec", "<u4"), ("offset", "<u4")])


@dataclass
class BagIndex:
    """Every message of a bag as arrays in ``Reader.messages()`` order."""

    reader: Any  # a rosbags Reader whose connections / chunks are filled in, bio open
    conn_ids: NDArray[np.int64]
    times: NDArray[np.int64]
    chunk_pos: NDArray[np.int64]
    offsets: NDArray[np.int64]
    counts: dict[int, int]  # connection id -> index entries


def open_index(reader: Any) -> BagIndex | None:
    """Read the index of the bag of the unopened rosbags ``reader``; None to fall back."""
    try:
        bio = reader.path.open("rb")
    except OSError:
        return None
    reader.bio = bio
    index = None
    try:
        index = _read_index(reader, bio)
    except Exception:  # rosbags' own open reports what is wrong with the file
        index = None
    finally:
        if index is None:
            bio.close()
            reader.bio = None
    return index


def _read_index(reader: Any, bio: Any) -> BagIndex | None:
    """:func:`open_index` on the open file ``bio``; None (or an exception) to fall back."""
    from rosbags.rosbag1.reader import Header, RecordType, read_uint32

    if bio.readline() != b"#ROSBAG V2.0\n":
        return None
    header = Header.read(bio, RecordType.BAGHEADER)
    if "encryptor" in header and header.get_string("encryptor"):
        return None
    index_pos = header.get_uint64("index_pos")
    conn_count, chunk_count = header.get_uint32("conn_count"), header.get_uint32("chunk_count")
    if index_pos == 0 or chunk_count == 0:
        return None
    bio.seek(index_pos)
    connections = [reader.read_connection() for _ in range(conn_count)]
    chunk_infos = [reader.read_chunk_info() for _ in range(chunk_count)]
    reader.chunks = {}
    order = {c.id: k for k, c in enumerate(connections)}
    if len(order) != len(connections):
        return None
    conns, times, chunks, offsets = [], [], [], []
    for info in chunk_infos:
        bio.seek(info.pos)
        reader.chunks[info.pos] = reader.read_chunk()
        for _ in range(len(info.connection_counts)):
            idx = Header.read(bio, RecordType.IDXDATA)
            if idx.get_uint32("ver") != 1:
                return None
            conn, count = idx.get_uint32("conn"), idx.get_uint32("count")
            size = read_uint32(bio)
            if conn not in order or size != count * 12:
                return None
            raw = bio.read(size)
            if len(raw) != size:
                return None
            entries = np.frombuffer(raw, dtype=_ENTRY)
            times.append(entries["sec"].astype(np.int64) * 1_000_000_000 + entries["nsec"])
            offsets.append(entries["offset"].astype(np.int64))
            conns.append(np.full(count, conn, dtype=np.int64))
            chunks.append(np.full(count, info.pos, dtype=np.int64))
    reader.connections = connections
    cat = (
        np.concatenate(a) if a else np.zeros(0, np.int64) for a in (conns, times, chunks, offsets)
    )
    conn_ids, t, chunk_pos, offs = cat
    # Reader.messages(): heapq.merge of each connection's index sorted by time (stable, so
    # file order on ties); equal times across connections come in connection order
    rank = (
        np.array([order[c] for c in conn_ids.tolist()], dtype=np.int64)
        if len(conn_ids)
        else conn_ids
    )
    seq = np.arange(len(t))
    perm = np.lexsort((seq, rank, t))
    counts = {cid: int(np.count_nonzero(conn_ids == cid)) for cid in order}
    return BagIndex(reader, conn_ids[perm], t[perm], chunk_pos[perm], offs[perm], counts)


def _header_fields(buf: bytes, pos: int) -> dict[bytes, tuple[int, int]]:
    """Fields of the record header at ``pos``: name -> (value offset from pos, value size)."""
    size = int.from_bytes(buf[pos : pos + 4], "little")
    fields: dict[bytes, tuple[int, int]] = {}
    at, end = pos + 4, pos + 4 + size
    while at + 4 <= end:
        n = int.from_bytes(buf[at : at + 4], "little")
        name, sep, _ = buf[at + 4 : at + 4 + n].partition(b"=")
        if not sep or at + 4 + n > end:
            msg = "record header field could not be parsed"
            raise ValueError(msg)
        fields[name] = (at + 4 + len(name) + 1 - pos, n - len(name) - 1)
        at += 4 + n
    return fields


Spans = tuple[NDArray[np.int64], NDArray[np.int64]]


def _locate(
    buf: bytes, offsets: NDArray[np.int64], conn: NDArray[np.int64], times: NDArray[np.int64]
) -> Spans | None:
    """(data starts, data lengths) when every record at ``offsets`` is a MSGDATA record with
    the first one's header layout and the index's connection and time; else None."""
    view = np.frombuffer(buf, dtype=np.uint8)
    first = int(offsets[0])
    if first + 4 > len(buf):
        return None
    fields = _header_fields(buf, first)
    if not all(k in fields for k in (b"op", b"conn", b"time")) or fields[b"op"][1] != 1:
        return None
    if fields[b"conn"][1] != 4 or fields[b"time"][1] != 8:
        return None
    hl = int.from_bytes(buf[first : first + 4], "little")
    if int(offsets.min()) < 0 or int(offsets.max()) + 8 + hl > len(buf):
        return None
    rows = record_rows(view, offsets, 8 + hl)  # header length, header, data length
    if np.any(columns_of(rows, 0, 4, "<u4") != hl) or np.any(rows[:, fields[b"op"][0]] != 2):
        return None
    if np.any(columns_of(rows, fields[b"conn"][0], 4, "<u4") != conn):
        return None
    at = fields[b"time"][0]
    stamps = columns_of(rows, at, 4, "<u4") * 1_000_000_000 + columns_of(rows, at + 4, 4, "<u4")
    if np.any(stamps != times):
        return None
    lengths = columns_of(rows, 4 + hl, 4, "<u4")
    starts = offsets + 8 + hl
    if np.any(starts + lengths > len(buf)):
        msg = "message data runs past the end of its chunk"
        raise ValueError(msg)
    return starts, lengths


def _locate_each(
    buf: bytes, offsets: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """As ``Reader.messages()`` reads one message: connection records skipped, then MSGDATA."""
    starts, lengths = np.empty(len(offsets), np.int64), np.empty(len(offsets), np.int64)
    for i, record in enumerate(offsets.tolist()):
        pos = record
        while True:
            fields = _header_fields(buf, pos)
            hl = int.from_bytes(buf[pos : pos + 4], "little")
            at, size = fields.get(b"op", (0, 0))
            op = buf[pos + at] if size == 1 else -1
            data_len = int.from_bytes(buf[pos + 4 + hl : pos + 8 + hl], "little")
            if op != 7:  # CONNECTION records are skipped
                break
            pos += 8 + hl + data_len
        if op != 2:
            msg = "Expected to find message data."
            raise ValueError(msg)
        starts[i], lengths[i] = pos + 8 + hl, data_len
        if pos + 8 + hl + data_len > len(buf):
            msg = "message data runs past the end of its chunk"
            raise ValueError(msg)
    return starts, lengths


def batches(index: BagIndex) -> Iterator[tuple[MessageBatch, NDArray[np.int64]]]:
    """(batch, connection ids) per run of consecutive messages of one chunk, in order."""
    from rosbags.rosbag1.reader import read_bytes

    reader, n = index.reader, len(index.times)
    if not n:
        return
    cuts = np.flatnonzero(np.diff(index.chunk_pos)) + 1
    bounds = np.concatenate([[0], cuts, [n]]).tolist()
    current, buf = -1, b""
    for lo, hi in itertools.pairwise(bounds):
        pos = int(index.chunk_pos[lo])
        if pos != current:
            chunk = reader.chunks[pos]
            reader.bio.seek(chunk.datapos)
            buf = chunk.decompressor(read_bytes(reader.bio, chunk.datasize))
            current = pos
        offs, conn, t = index.offsets[lo:hi], index.conn_ids[lo:hi], index.times[lo:hi]
        found = _locate(buf, offs, conn, t)
        starts, lengths = found if found is not None else _locate_each(buf, offs)
        zeros = np.zeros(hi - lo, dtype=np.int64)
        yield MessageBatch(bytes(buf), conn, t, zeros, zeros, starts, lengths), conn
