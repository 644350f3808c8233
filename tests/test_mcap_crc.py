"""MCAP CRCs: an uncompressed chunk's records are CRC'd once for the chunk and data-section
checks (crc32_combine); a flipped byte is still caught by the check that covers it."""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import pytest
from mcap.writer import CompressionType, Writer

from terrainctl.errors import ReaderError
from terrainctl.io.logs.mcap_chunks import crc32_combine
from terrainctl.io.logs.sources import open_source


@pytest.mark.parametrize(("n1", "n2"), [(0, 0), (3, 0), (0, 9), (7, 13), (4096, 1), (9, 300_001)])
def test_crc32_combine_equals_zlib(n1: int, n2: int) -> None:
    a, b = os.urandom(n1), os.urandom(n2)
    assert crc32_combine(zlib.crc32(a), zlib.crc32(b), len(b)) == zlib.crc32(a + b)


def _write(path: Path, compression: CompressionType) -> bytes:
    with path.open("wb") as stream:
        writer = Writer(stream, compression=compression, chunk_size=400, enable_data_crcs=True)
        writer.start()
        schema = writer.register_schema("t/msg/Blob", "jsonschema", b"{}")
        channel = writer.register_channel("/blob", "json", schema)
        for i in range(60):
            writer.add_message(channel, log_time=i, publish_time=i, data=b'{"v": %d}' % i)
        writer.finish()
    return path.read_bytes()


def _messages(path: Path) -> list[bytes]:
    with open_source(path) as source:
        return [bytes(m.data) for m in source.messages()]


@pytest.mark.parametrize("compression", [CompressionType.NONE, CompressionType.ZSTD])
def test_intact_file_reads_every_message(tmp_path: Path, compression: CompressionType) -> None:
    path = tmp_path / "ok.mcap"
    _write(path, compression)
    assert _messages(path) == [b'{"v": %d}' % i for i in range(60)]


def test_flipped_payload_byte_fails_the_chunk_crc(tmp_path: Path) -> None:
    path = tmp_path / "bad.mcap"
    data = bytearray(_write(path, CompressionType.NONE))
    at = data.index(b'{"v": 37}') + 6
    data[at] ^= 0x01  # 3 -> 2: still valid JSON, so only a CRC can tell
    path.write_bytes(bytes(data))
    with pytest.raises(ReaderError, match="chunk CRC mismatch"):
        _messages(path)


def test_flipped_chunk_header_byte_fails_the_data_section_crc(tmp_path: Path) -> None:
    path = tmp_path / "bad.mcap"
    data = bytearray(_write(path, CompressionType.NONE))
    chunk = 8  # walk the records after the magic to the first Chunk
    while data[chunk] != 0x06:
        chunk += 9 + struct.unpack_from("<Q", data, chunk + 1)[0]
    data[chunk + 9] ^= 0x01  # message_start_time: covered only by the data-section CRC
    path.write_bytes(bytes(data))
    with pytest.raises(ReaderError, match="data section CRC mismatch"):
        _messages(path)


@pytest.mark.parametrize("tail", [b"", b"\x05" + struct.pack("<Q", 23) + bytes(23)])
def test_walk_chunk_with_leading_schema_and_channel_records(tail: bytes) -> None:
    from terrainctl.io.logs.mcap_chunks import walk_chunk

    def record(opcode: int, body: bytes) -> bytes:
        return bytes([opcode]) + struct.pack("<Q", len(body)) + body

    lead = record(0x03, b"schema") + record(0x04, b"channel!")
    messages = b"".join(record(0x05, bytes([i]) * 30) for i in range(50))
    offsets, others = walk_chunk(lead + messages + tail)  # tail: one shorter Message
    want = [len(lead) + 39 * i for i in range(50)] + ([len(lead) + len(messages)] if tail else [])
    assert offsets.tolist() == want
    assert [(op, bytes(body)) for op, body in others] == [(3, b"schema"), (4, b"channel!")]
