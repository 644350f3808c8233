"""Ingest one recording: read its log, fill the canonical tables, prove nothing was dropped."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from terrainctl.errors import MessageError, ReaderError, TerrainctlError
from terrainctl.io.dataset import DatasetConfig, RecordingSpec
from terrainctl.io.logs import messages as conv
from terrainctl.io.logs.decode import Decoder
from terrainctl.io.logs.formats import Format
from terrainctl.io.logs.records import Channel, ChunkMessages, RawMessage, among, channel_ids
from terrainctl.io.logs.routing import (
    TYPE_MODALITY,
    BulkHandler,
    CloudHandler,
    ConfidenceHandler,
    DepthHandler,
    DepthPairer,
    Handler,
    RgbHandler,
    RowHandler,
)
from terrainctl.io.logs.sources import open_source
from terrainctl.io.tables import TableWriter

Advance = Callable[[int, int | None], None]
PROGRESS_EVERY = 2000


@dataclass
class TopicCount:
    """Messages of one topic: read in the file, kept in the range, claimed by the index."""

    topic: str
    msgtype: str
    modality: str | None
    count: int = 0
    in_range: int = 0
    index_count: int | None = None


@dataclass
class CaptureResult:
    """What ingesting one recording produced."""

    topics: dict[str, TopicCount] = field(default_factory=dict)
    tables: dict[str, int] = field(default_factory=dict)
    t_start_ns: int | None = None
    t_end_ns: int | None = None
    warnings: list[str] = field(default_factory=list)


class _Router:
    """Creates one handler per channel and one writer per modality, lazily."""

    def __init__(
        self, path: Path, config: DatasetConfig, writers: Callable[[str], TableWriter]
    ) -> None:
        self.path = path
        self.decoder = Decoder(path, distro=config.ros_distro)
        self.topics = config.topics
        self.by_topic = {topic: modality for modality, topic in config.topics.items()}
        self.writers = writers
        self.handlers: dict[Channel, Handler | None] = {}
        self._by_key: dict[tuple[str, str, str], Handler | None] = {}
        self.pairer: DepthPairer | None = None
        self.modality_of: dict[str, str | None] = {}
        self.confidence_seen = False

    def modality(self, channel: Channel, raw: RawMessage) -> str | None:
        modality = self.by_topic.get(channel.topic)
        if modality is None:
            modality = TYPE_MODALITY.get(channel.msgtype)
            if modality == "image":
                modality = self._image_modality(channel, raw)
        if modality is None or channel.topic != self.topics.get(modality, channel.topic):
            return None
        return modality

    def _image_modality(self, channel: Channel, raw: RawMessage) -> str:
        if "confidence" in channel.topic.lower():
            return "confidence"
        encoding = str(getattr(self.decoder.decode(channel, raw.data), "encoding", ""))
        return "depth" if encoding in conv.DEPTH_ENCODINGS else "rgb"

    def handler(self, raw: RawMessage) -> Handler | None:
        channel = raw.channel
        key = (channel.topic, channel.msgtype, channel.encoding)
        if key in self._by_key:  # repeated channel records share one handler
            handler = self.handlers[channel] = self._by_key[key]
            return handler
        modality = self.modality(channel, raw)
        self.modality_of[channel.topic] = modality
        handler = self._make(modality, channel) if modality else None
        self.handlers[channel] = self._by_key[key] = handler
        return handler

    def _make(self, modality: str, channel: Channel) -> Handler:
        path, dec = self.path, self.decoder
        if modality in ("depth", "confidence"):
            if self.pairer is None:
                self.pairer = DepthPairer(self.writers("depth"))
            if modality == "confidence":
                self.confidence_seen = True
                return ConfidenceHandler(path, dec, self.pairer)
            return DepthHandler(path, dec, self.pairer)
        writer = self.writers(modality)
        if modality in ("ft", "imu"):
            return BulkHandler(path, dec, writer, modality, channel)
        if modality == "cloud":
            return CloudHandler(path, dec, writer)
        if modality == "rgb":
            return RgbHandler(path, dec, writer)
        func = {
            "joints": conv.joints_row,
            "camera_info": conv.camera_info_row,
            "gait": conv.gait_row,
        }[modality]
        return RowHandler(path, dec, writer, func)

    def disable(self, failed: Channel) -> None:
        """Stop converting the topic of ``failed`` (a malformed message; the recording fails)."""
        self.handlers[failed] = None
        self._by_key[(failed.topic, failed.msgtype, failed.encoding)] = None
        self.modality_of.setdefault(failed.topic, None)
        for channel in list(self.handlers):
            if channel.topic == failed.topic:
                self.handlers[channel] = None
        for key in self._by_key:
            if key[0] == failed.topic:
                self._by_key[key] = None

    def finish(self) -> list[str]:
        warnings: list[str] = []
        for handler in {id(h): h for h in self.handlers.values() if h is not None}.values():
            warnings += handler.finish()
        if self.pairer is not None:
            warnings += self.pairer.finish(self.confidence_seen)
        return warnings


def _first_log_time(spec: RecordingSpec) -> int | None:
    """Earliest log time of the file (a cheap raw pass; files need not be time-sorted)."""
    earliest: int | None = None
    with open_source(spec.path) as source:
        for raw in source.messages():
            if earliest is None or raw.log_time_ns < earliest:
                earliest = raw.log_time_ns
    return earliest


class _Capture:
    """State of one pass over a log: counters, range, handlers, malformed topics."""

    def __init__(
        self, spec: RecordingSpec, config: DatasetConfig, writers: Callable[[str], TableWriter]
    ) -> None:
        self.lo = self.hi = None
        if spec.start_s is not None or spec.end_s is not None:
            t0 = _first_log_time(spec) or 0
            self.lo = t0 + round((spec.start_s or 0.0) * 1e9)
            self.hi = t0 + round(spec.end_s * 1e9) if spec.end_s is not None else None
        self.result = CaptureResult()
        self.router = _Router(spec.path, config, writers)
        self.malformed: dict[str, str] = {}

    def counter(self, channel: Channel) -> TopicCount:
        counter = self.result.topics.get(channel.topic)
        if counter is None:
            counter = TopicCount(channel.topic, channel.msgtype, None)
            self.result.topics[channel.topic] = counter
        return counter

    def handler(self, raw: RawMessage) -> Handler | None:
        handlers = self.router.handlers
        return handlers[raw.channel] if raw.channel in handlers else self.router.handler(raw)

    def _span(self, start: int, end: int) -> None:
        r = self.result
        r.t_start_ns = start if r.t_start_ns is None else min(start, r.t_start_ns)
        r.t_end_ns = end if r.t_end_ns is None else max(end, r.t_end_ns)

    def _failed(self, channel: Channel, err: MessageError) -> None:
        # keep reading: the error then lists every malformed topic, not only the first
        self.malformed.setdefault(channel.topic, str(err))
        self.router.disable(channel)

    def message(self, raw: RawMessage) -> None:
        """Count one message and, inside the range, hand it to its channel's handler."""
        counter = self.counter(raw.channel)
        counter.count += 1
        t = raw.log_time_ns
        if (self.lo is not None and t < self.lo) or (self.hi is not None and t >= self.hi):
            return
        counter.in_range += 1
        self._span(t, t)
        try:
            handler = self.handler(raw)
            if handler is not None:
                handler.add(raw)
        except MessageError as err:
            self._failed(raw.channel, err)

    def chunk(self, chunk: ChunkMessages) -> None:
        """A whole MCAP chunk: fixed-layout channels in bulk, the rest message by message."""
        b = chunk.batch
        ids = b.channel_ids
        bulk: dict[int, BulkHandler] = {}
        for cid in channel_ids(ids):
            channel = chunk.channels[cid]
            first = int(np.argmax(ids == cid))
            try:
                handler = self.handler(RawMessage(channel, int(b.log_times[first]), b.data(first)))
            except MessageError as err:
                self._failed(channel, err)
                continue
            if isinstance(handler, BulkHandler):
                bulk[cid] = handler
        if not bulk:
            for raw in chunk.expand():
                self.message(raw)
            return
        in_bulk = among(ids, list(bulk))
        for i in np.flatnonzero(~in_bulk).tolist():
            cid = int(ids[i])
            self.message(
                RawMessage(chunk.channels[cid], int(b.log_times[i]), b.data(i),
                           int(b.publish_times[i]), int(b.sequences[i]))
            )  # fmt: skip
        for cid, handler in bulk.items():
            channel = chunk.channels[cid]
            sel = np.flatnonzero(ids == cid)
            counter = self.counter(channel)
            counter.count += len(sel)
            times = b.log_times[sel]
            keep = np.ones(len(sel), dtype=bool)
            if self.lo is not None:
                keep &= times >= self.lo
            if self.hi is not None:
                keep &= times < self.hi
            if not keep.all():
                sel, times = sel[keep], times[keep]
            counter.in_range += len(sel)
            if not len(sel):
                continue
            self._span(int(times.min()), int(times.max()))
            if self.router.handlers.get(channel) is not handler:
                continue  # disabled after a malformed message
            try:
                handler.add_arrays(b.buffer, b.starts[sel], b.lengths[sel], times)
            except MessageError as err:
                self._failed(channel, err)

    def finish(self) -> None:
        try:
            self.result.warnings += self.router.finish()
        except MessageError as err:
            self.malformed.setdefault("(buffered)", str(err))
        for topic, modality in self.router.modality_of.items():
            self.result.topics[topic].modality = modality


def capture_log(
    spec: RecordingSpec,
    fmt: Format,
    config: DatasetConfig,
    writers: Callable[[str], TableWriter],
    advance: Advance | None = None,
) -> CaptureResult:
    """Read the log of ``spec`` into capture tables (opened through ``writers``).

    Raises ReaderError when the file is unreadable, a configured topic is missing, a
    message is malformed, or fewer messages were read than the container's index lists.
    """
    state = _Capture(spec, config, writers)
    seen = reported = 0
    source = open_source(spec.path, fmt)
    with source:
        for item in source.items():
            if isinstance(item, RawMessage):
                state.message(item)
                seen += 1
            else:
                state.chunk(item)
                seen += len(item)
            if advance is not None and seen - reported >= PROGRESS_EVERY:
                advance(seen - reported, _total(source.index_counts))
                reported = seen
        state.finish()
    if advance is not None:
        advance(seen - reported, _total(source.index_counts))
    if state.malformed:
        raise _malformed_error(spec.path, state.malformed)
    result = state.result
    _check_counts(spec.path, result.topics, source.index_counts, result.warnings)
    _check_configured(spec.path, config, result.topics)
    return result


def _malformed_error(path: Path, malformed: dict[str, str]) -> MessageError:
    prefix = f"{path}: "
    reasons = [m.removeprefix(prefix) for m in malformed.values()]
    if len(reasons) == 1:
        return MessageError(prefix + reasons[0])
    return MessageError(
        f"{prefix}{len(reasons)} topics hold malformed messages: " + "; ".join(reasons)
    )


def _total(counts: dict[str, int] | None) -> int | None:
    return sum(counts.values()) if counts is not None else None


def _check_counts(
    path: Path,
    topics: dict[str, TopicCount],
    index: dict[str, int] | None,
    warnings: list[str],
) -> None:
    if index is None:
        warnings.append("the container has no message index or statistics to cross-check")
        return
    for topic, expected in sorted(index.items()):
        counter = topics.get(topic)
        got = counter.count if counter else 0
        if counter is not None:
            counter.index_count = expected
        if got < expected:
            msg = (
                f"{path}: topic {topic}: read {got} of the {expected} messages its index lists; "
                "the file is truncated or damaged (nothing was written for it)"
            )
            raise ReaderError(msg)
        if got > expected:
            warnings.append(f"topic {topic}: read {got} messages, index lists only {expected}")
    for topic in sorted(set(topics) - set(index)):
        warnings.append(f"topic {topic}: {topics[topic].count} messages not in the index")


def _check_configured(path: Path, config: DatasetConfig, topics: dict[str, TopicCount]) -> None:
    for modality, topic in sorted(config.topics.items()):
        if topic not in topics:
            have = ", ".join(sorted(topics)) or "none"
            msg = (
                f"{path}: topic {topic} (configured for {modality}) is not in the file "
                f"(topics: {have}); fix [topics] in terrainctl.toml or --topic"
            )
            raise ReaderError(msg)


def describe_error(err: TerrainctlError) -> str:
    """The one-line message of an error."""
    return str(err).splitlines()[0] if str(err) else type(err).__name__


def message_counts(result: CaptureResult) -> list[dict[str, Any]]:
    """Per-topic counts as plain records (for recordings.parquet and --json)."""
    return [
        {
            "topic": c.topic,
            "msgtype": c.msgtype,
            "modality": c.modality,
            "count": c.count,
            "in_range": c.in_range,
            "index_count": c.index_count,
        }
        for c in sorted(result.topics.values(), key=lambda c: c.topic)
    ]
