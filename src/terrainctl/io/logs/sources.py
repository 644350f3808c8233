"""Raw message sources: one reader per container, yielding undecoded messages.

Every reader is a context manager whose :meth:`messages` yields :class:`RawMessage` records
in file order; decoding is a separate step (:mod:`terrainctl.io.logs.decode`). After the
messages are exhausted, :attr:`index_counts` holds the per-topic counts the container's own
index or metadata claims, so the caller can prove nothing was dropped.

Library exceptions (rosbags, mcap, sqlite3, compression codecs) are caught here, at the
boundary, and re-raised as :class:`~terrainctl.errors.ReaderError` naming the file.
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, Self

from terrainctl.errors import ReaderError
from terrainctl.io.logs.formats import Format, detect_format
from terrainctl.io.logs.mcap_chunks import (
    OP_CHANNEL,
    OP_CHUNK,
    OP_MESSAGE,
    OP_SCHEMA,
    OP_STATISTICS,
    ChunkRecord,
    chunk_record,
    decompress,
    message_batch,
    parse,
    read_records,
    walk_chunk,
)
from terrainctl.io.logs.records import (
    Channel,
    ChunkMessages,
    RawMessage,
    channel_ids,
    normalize_msgtype,
)

if TYPE_CHECKING:
    import sqlite3


class _Base(ABC):
    """Shared context-manager plumbing; subclasses implement ``_items``."""

    format: Format

    def __init__(self, path: Path) -> None:
        self.path = path
        self.index_counts: dict[str, int] | None = None

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        return None

    def items(self) -> Iterator[RawMessage | ChunkMessages]:
        """Yield messages in file order, whole MCAP chunks as :class:`ChunkMessages`.

        Library errors become ReaderError naming the file.
        """
        try:
            yield from self._items()
        except ReaderError:
            raise
        except Exception as err:  # third-party readers raise anything
            raise ReaderError(_describe(self.path, err)) from err

    def messages(self) -> Iterator[RawMessage]:
        """Yield every message in file order, one at a time."""
        for item in self.items():
            if isinstance(item, RawMessage):
                yield item
            else:
                yield from item.expand()

    @abstractmethod
    def _items(self) -> Iterator[RawMessage | ChunkMessages]:
        """The container's messages, in file order (library errors may escape)."""


def _describe(path: Path, err: BaseException) -> str:
    text = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
    return (
        f"{path}: cannot be read, the file looks truncated or corrupt "
        f"({type(err).__name__}: {text}); re-copy or re-record it"
    )


class Ros1Source(_Base):
    """ROS1 ``.bag`` (uncompressed, bz2 or lz4 chunks, unsorted chunks) via rosbags."""

    format = Format.ROS1

    def _items(self) -> Iterator[RawMessage | ChunkMessages]:
        from rosbags.rosbag1 import Reader

        from terrainctl.io.logs.ros1_chunks import open_index

        reader = Reader(self.path)
        index = open_index(reader)
        if index is None:  # rosbags opens it (and names what is wrong with it)
            yield from self._rosbags_items()
            return
        try:
            yield from self._bulk_items(index)
        finally:
            if reader.bio is not None:
                reader.bio.close()

    def _channels(self, connections: Any) -> dict[int, Channel]:
        return {
            conn.id: Channel(
                id=conn.id,
                topic=conn.topic,
                msgtype=normalize_msgtype(conn.msgtype),
                encoding="ros1",
                msgdef=conn.msgdef.data,
                msgdef_format="msg" if conn.msgdef.data else "",
            )
            for conn in connections
        }

    def _bulk_items(self, index: Any) -> Iterator[RawMessage | ChunkMessages]:
        """Messages in ``Reader.messages()`` order, a chunk's run at a time (ros1_chunks)."""
        from terrainctl.io.logs.ros1_chunks import batches

        reader = index.reader
        channels = self._channels(reader.connections)
        counts: dict[str, int] = {}
        for conn in reader.connections:
            counts[conn.topic] = counts.get(conn.topic, 0) + index.counts[conn.id]
        self.index_counts = counts
        try:
            for batch, _ in batches(index):
                yield ChunkMessages(batch, channels)
        except Exception as err:
            raise ReaderError(_ros1_chunk_error(self.path, reader, err)) from err

    def _rosbags_items(self) -> Iterator[RawMessage | ChunkMessages]:
        from rosbags.rosbag1 import Reader

        with Reader(self.path) as reader:
            channels = self._channels(reader.connections)
            counts: dict[str, int] = {}
            for conn in reader.connections:
                counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
            self.index_counts = counts
            try:
                for conn, timestamp, data in reader.messages():
                    yield RawMessage(channels[conn.id], int(timestamp), bytes(data))
            except Exception as err:
                raise ReaderError(_ros1_chunk_error(self.path, reader, err)) from err


def _ros1_chunk_error(path: Path, reader: Any, err: Exception) -> str:
    """Name the first chunk that does not decompress (bz2 / lz4), else describe ``err``."""
    from rosbags.rosbag1.reader import decompressors

    codecs = {id(func): name for name, func in decompressors.items()}
    for pos, chunk in sorted(getattr(reader, "chunks", {}).items()):
        codec = codecs.get(id(chunk.decompressor), "none")
        if codec == "none":
            continue
        try:
            reader.bio.seek(chunk.datapos)
            chunk.decompressor(reader.bio.read(chunk.datasize))
        except Exception as inner:  # the codec's own error
            text = str(inner).strip().splitlines()[0] if str(inner).strip() else ""
            return (
                f"{path}: {codec} chunk at offset {pos} does not decompress "
                f"({type(inner).__name__}: {text}); the file is corrupt, re-copy or re-record it"
            )
    if isinstance(err, AssertionError):
        return (
            f"{path}: cannot be read, the file looks corrupt (the message index does not "
            "match the chunk data); re-copy or re-record it"
        )
    return _describe(path, err)


class McapSource(_Base):
    """Any MCAP file, read sequentially so every conformance layout variant works.

    Records are read in file order (mcap's seeking reader fails on chunk indexes without
    repeated schemas/channels); chunks are parsed in bulk (:mod:`mcap_chunks`). Counts
    come from the Statistics record when the file has one.
    """

    format = Format.MCAP

    def _items(self) -> Iterator[RawMessage | ChunkMessages]:
        schemas: dict[int, Any] = {}
        channels: dict[int, Channel] = {}
        with self.path.open("rb") as stream:
            size = os.fstat(stream.fileno()).st_size
            for opcode, content in read_records(stream, size):
                if isinstance(content, ChunkRecord) or opcode == OP_CHUNK:
                    record = content if isinstance(content, ChunkRecord) else chunk_record(content)
                    chunk = self._chunk(record, schemas, channels)
                    if chunk is not None:
                        yield chunk
                    continue
                if opcode == OP_MESSAGE:
                    record = parse(opcode, content)
                    channel = channels.get(record.channel_id)
                    if channel is None:
                        msg = (
                            f"{self.path}: message on channel {record.channel_id} before that "
                            "channel is defined; the file is malformed"
                        )
                        raise ReaderError(msg)
                    yield RawMessage(
                        channel, record.log_time, record.data, record.publish_time, record.sequence
                    )
                elif opcode == OP_SCHEMA:
                    record = parse(opcode, content)
                    schemas[record.id] = record
                elif opcode == OP_CHANNEL:
                    record = parse(opcode, content)
                    channels[record.id] = _mcap_channel(record, schemas.get(record.schema_id))
                elif opcode == OP_STATISTICS:
                    counts: dict[str, int] = {}
                    for cid, count in parse(opcode, content).channel_message_counts.items():
                        topic = channels[cid].topic if cid in channels else f"<channel {cid}>"
                        counts[topic] = counts.get(topic, 0) + count
                    self.index_counts = counts

    def _chunk(
        self, record: Any, schemas: dict[int, Any], channels: dict[int, Channel]
    ) -> ChunkMessages | None:
        buf = decompress(record)
        offsets, others = walk_chunk(buf)
        for opcode, content in others:
            inner = parse(opcode, content)
            if opcode == OP_SCHEMA:
                schemas[inner.id] = inner
            else:
                channels[inner.id] = _mcap_channel(inner, schemas.get(inner.schema_id))
        if not len(offsets):
            return None
        batch = message_batch(buf, offsets)
        unknown = set(channel_ids(batch.channel_ids)) - set(channels)
        if unknown:
            msg = (
                f"{self.path}: messages on channel(s) {sorted(unknown)} that are never "
                "defined; the file is malformed"
            )
            raise ReaderError(msg)
        return ChunkMessages(batch, dict(channels))


_MCAP_SCHEMA_FORMAT = {
    "ros1msg": "msg",
    "ros2msg": "msg",
    "ros2idl": "idl",
    "jsonschema": "jsonschema",
}


def _mcap_channel(record: Any, schema: Any) -> Channel:
    name = schema.name if schema is not None else ""
    encoding = schema.encoding if schema is not None else ""
    data = schema.data if schema is not None else b""
    fmt = _MCAP_SCHEMA_FORMAT.get(encoding, "")
    return Channel(
        id=record.id,
        topic=record.topic,
        msgtype=normalize_msgtype(name),
        encoding=record.message_encoding,
        msgdef=data.decode("utf-8", errors="replace") if fmt else "",
        msgdef_format=fmt,
    )


class Sqlite3Source(_Base):
    """A rosbag2 sqlite3 storage file (``.db3``), read with SQL directly.

    Reading the storage file itself, not the bag directory, is deliberate: rosbags'
    directory reader drops every message when the QoS strings in ``metadata.yaml`` and the
    storage differ (rosbag2's own ``talker`` test bag).
    """

    format = Format.SQLITE3

    def _items(self) -> Iterator[RawMessage | ChunkMessages]:
        import sqlite3  # here: only .db3 files need it (start-up of the other formats)
        from urllib.parse import quote

        # quoted: %, # and ? are ordinary characters of a file name; read-only, never created
        uri = f"file:{quote(str(self.path.resolve()))}?mode=ro&immutable=1"
        conn = sqlite3.connect(uri, uri=True)
        try:
            tables = {row[0] for row in conn.execute("SELECT name FROM sqlite_master")}
            if not {"topics", "messages"} <= tables:
                msg = f"{self.path}: SQLite file without rosbag2 'topics'/'messages' tables"
                raise ReaderError(msg)
            definitions = _sqlite_definitions(conn, tables)
            channels: dict[int, Channel] = {}
            for tid, name, typ, fmt in conn.execute(
                "SELECT id, name, type, serialization_format FROM topics"
            ):
                msgtype = normalize_msgtype(typ)
                text, dfmt = definitions.get(typ, definitions.get(msgtype, ("", "")))
                channels[tid] = Channel(tid, name, msgtype, fmt, text, dfmt)
            counts: dict[str, int] = {}
            for tid, count in conn.execute(
                "SELECT topic_id, COUNT(*) FROM messages GROUP BY topic_id"
            ):
                topic = channels[tid].topic if tid in channels else f"<topic id {tid}>"
                counts[topic] = counts.get(topic, 0) + count
            self.index_counts = counts
            rows = conn.execute(
                "SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id"
            )
            for tid, timestamp, data in rows:
                channel = channels.get(tid)
                if channel is None:
                    msg = f"{self.path}: message refers to topic id {tid}, absent from 'topics'"
                    raise ReaderError(msg)
                yield RawMessage(channel, int(timestamp), bytes(data))
        finally:
            conn.close()


def _sqlite_definitions(conn: sqlite3.Connection, tables: set[str]) -> dict[str, tuple[str, str]]:
    """Type definitions stored in newer rosbag2 sqlite3 files, keyed by type name."""
    if "message_definitions" not in tables:
        return {}
    out: dict[str, tuple[str, str]] = {}
    query = "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"
    for typ, encoding, text in conn.execute(query):
        fmt = {"ros2msg": "msg", "ros2idl": "idl"}.get(encoding, "")
        if fmt and text:
            out[typ] = (text, fmt)
    return out


class Ros2DirSource(_Base):
    """A rosbag2 bag directory: ``metadata.yaml`` plus one or more storage files.

    Each storage file is read directly (see :class:`Sqlite3Source`); the per-topic counts
    of ``metadata.yaml`` are the index the caller checks against.
    """

    format = Format.ROS2_DIR

    def _items(self) -> Iterator[RawMessage | ChunkMessages]:
        info = _read_metadata(self.path)
        if info.get("compression_mode") or info.get("compression_format"):
            msg = (
                f"{self.path}: compressed rosbag2 ({info.get('compression_mode')} mode, "
                f"{info.get('compression_format')}) is not supported; "
                "run `ros2 bag decompress` first"
            )
            raise ReaderError(msg)
        if "topics_with_message_count" in info:
            counts: dict[str, int] = {}
            for entry in info.get("topics_with_message_count") or []:
                topic = entry["topic_metadata"]["name"]
                counts[topic] = counts.get(topic, 0) + int(entry.get("message_count", 0))
            self.index_counts = counts
        for storage in _storage_files(self.path, info.get("relative_file_paths")):
            reader = open_source(storage)
            with reader:
                yield from reader.items()


def _storage_files(bag: Path, listed: Any) -> list[Path]:
    """The storage files ``metadata.yaml`` lists: each once, inside the bag, regular files.

    A file outside the bag would not be part of the content hash, so a change to it
    would go unnoticed by the next run; a file listed twice would be read twice.
    """
    where = f"{bag}/metadata.yaml"
    if not listed:
        msg = f"{where}: lists no storage file (relative_file_paths); the file may be truncated"
        raise ReaderError(msg)
    if not isinstance(listed, list) or not all(isinstance(r, str) for r in listed):
        msg = f"{where}: relative_file_paths is not a list of file names"
        raise ReaderError(msg)
    root = bag.resolve()
    seen: dict[Path, str] = {}
    out: list[Path] = []
    for rel in listed:
        storage = (bag / rel).resolve()
        if Path(rel).is_absolute() or not storage.is_relative_to(root) or storage == root:
            msg = (
                f"{where}: relative_file_paths entry {rel!r} points outside the bag directory; "
                "move the storage file into the bag and list it by its name"
            )
            raise ReaderError(msg)
        if storage in seen:
            msg = (
                f"{where}: relative_file_paths lists {rel!r} twice (also as {seen[storage]!r}); "
                "list each storage file once"
            )
            raise ReaderError(msg)
        seen[storage] = rel
        if not storage.exists():
            msg = f"{bag}: metadata.yaml lists storage file {rel!r}, which is missing"
            raise ReaderError(msg)
        if not storage.is_file():
            msg = f"{bag}: metadata.yaml lists storage file {rel!r}, which is not a regular file"
            raise ReaderError(msg)
        out.append(bag / rel)
    for extra in sorted(bag.glob("*")):
        if extra.suffix in {".mcap", ".db3"} and extra.resolve() not in seen:
            msg = (
                f"{where}: storage file {extra.name!r} is in the bag but not in "
                "relative_file_paths (a truncated metadata.yaml?); list it or move it out"
            )
            raise ReaderError(msg)
    return out


def _read_metadata(path: Path) -> dict[str, Any]:
    import yaml

    try:
        doc = yaml.safe_load((path / "metadata.yaml").read_text(encoding="utf-8"))
        info = doc["rosbag2_bagfile_information"]
    except (OSError, yaml.YAMLError, KeyError, TypeError) as err:
        msg = f"{path}/metadata.yaml: not a rosbag2 metadata file ({type(err).__name__}: {err})"
        raise ReaderError(msg) from None
    if not isinstance(info, dict):
        msg = f"{path}/metadata.yaml: 'rosbag2_bagfile_information' is not a mapping"
        raise ReaderError(msg)
    return info


READERS: dict[Format, type[_Base]] = {
    Format.ROS1: Ros1Source,
    Format.MCAP: McapSource,
    Format.SQLITE3: Sqlite3Source,
    Format.ROS2_DIR: Ros2DirSource,
}


def open_source(path: Path, fmt: Format | None = None) -> _Base:
    """Return the reader for the log at ``path`` (format detected from content if not given)."""
    fmt = fmt or detect_format(path)
    try:
        return READERS[fmt](path)
    except KeyError:
        msg = f"{path}: {fmt} is a table, not a message log"
        raise ReaderError(msg) from None
