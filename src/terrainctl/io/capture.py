"""Ingest one recording: read its log, fill the canonical tables, prove nothing was dropped."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from terrainctl.errors import MessageError, ReaderError, TerrainctlError
from terrainctl.io import messages as conv
from terrainctl.io.dataset import DatasetConfig, RecordingSpec
from terrainctl.io.decode import Decoder
from terrainctl.io.formats import Format
from terrainctl.io.routing import (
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
from terrainctl.io.sources import Channel, RawMessage, open_source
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
        self.handlers: dict[int, Handler | None] = {}
        self._topic_of: dict[int, str] = {}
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
            handler = self.handlers[channel.id] = self._by_key[key]
            self._topic_of[channel.id] = channel.topic
            return handler
        modality = self.modality(channel, raw)
        self.modality_of[channel.topic] = modality
        handler = self._make(modality, channel) if modality else None
        self.handlers[channel.id] = self._by_key[key] = handler
        self._topic_of[channel.id] = channel.topic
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
        func = {"joints": conv.joints_row, "camera_info": conv.camera_info_row}[modality]
        return RowHandler(path, dec, writer, func)

    def disable(self, topic: str) -> None:
        """Stop converting ``topic`` (after a malformed message; the recording will fail)."""
        for cid, handler in list(self.handlers.items()):
            if handler is not None and self._topic_of.get(cid) == topic:
                self.handlers[cid] = None
        for key in self._by_key:
            if key[0] == topic:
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


def capture_log(
    spec: RecordingSpec,
    fmt: Format,
    config: DatasetConfig,
    writers: Callable[[str], TableWriter],
    advance: Advance | None = None,
) -> CaptureResult:
    """Read the log of ``spec`` into capture tables (opened through ``writers``).

    Raises ReaderError when the file is unreadable, a configured topic is missing, or fewer
    messages were read than the container's index lists.
    """
    lo = hi = None
    if spec.start_s is not None or spec.end_s is not None:
        t0 = _first_log_time(spec) or 0
        lo = t0 + round((spec.start_s or 0.0) * 1e9)
        hi = t0 + round(spec.end_s * 1e9) if spec.end_s is not None else None
    result = CaptureResult()
    router = _Router(spec.path, config, writers)
    topics = result.topics
    handlers = router.handlers
    seen = 0
    malformed: dict[str, str] = {}
    source = open_source(spec.path, fmt)
    with source:
        for raw in source.messages():
            channel = raw.channel
            counter = topics.get(channel.topic)
            if counter is None:
                counter = topics[channel.topic] = TopicCount(channel.topic, channel.msgtype, None)
            counter.count += 1
            seen += 1
            if advance is not None and seen % PROGRESS_EVERY == 0:
                advance(PROGRESS_EVERY, _total(source.index_counts))
            t = raw.log_time_ns
            if (lo is not None and t < lo) or (hi is not None and t >= hi):
                continue
            counter.in_range += 1
            if result.t_start_ns is None or t < result.t_start_ns:
                result.t_start_ns = t
            if result.t_end_ns is None or t > result.t_end_ns:
                result.t_end_ns = t
            handler = handlers[channel.id] if channel.id in handlers else router.handler(raw)
            if handler is not None:
                try:
                    handler.add(raw)
                except MessageError as err:
                    # keep reading: the error then lists every malformed topic, not the first
                    malformed.setdefault(channel.topic, str(err))
                    router.disable(channel.topic)
        try:
            result.warnings += router.finish()
        except MessageError as err:
            malformed.setdefault("(buffered)", str(err))
    if advance is not None:
        advance(seen % PROGRESS_EVERY, _total(source.index_counts))
    for topic, modality in router.modality_of.items():
        topics[topic].modality = modality
    if malformed:
        raise _malformed_error(spec.path, malformed)
    _check_counts(spec.path, topics, source.index_counts, result.warnings)
    _check_configured(spec.path, config, topics)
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
