"""Route each channel of a log to the handler that fills its modality's capture table.

Topics map to modalities by message type; a topic named in ``terrainctl.toml`` /
``--topic`` wins, and a modality so named takes only that topic. ``sensor_msgs/Image``
topics become ``depth`` (16UC1 / 32FC1), ``confidence`` (a name containing
"confidence") or ``rgb`` (any other encoding), decided on the topic's first message.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from terrainctl.errors import MessageError
from terrainctl.io.logs import messages as conv
from terrainctl.io.logs.bulk import Batch, decode_batch, decode_fixed
from terrainctl.io.logs.decode import Decoder
from terrainctl.io.logs.pointcloud import cloud_points
from terrainctl.io.logs.records import Channel, RawMessage
from terrainctl.io.tables import Repeated, TableWriter

TYPE_MODALITY: dict[str, str] = {
    "geometry_msgs/msg/WrenchStamped": "ft",
    "geometry_msgs/msg/Wrench": "ft",
    "sensor_msgs/msg/Imu": "imu",
    "sensor_msgs/msg/JointState": "joints",
    "sensor_msgs/msg/Image": "image",
    "sensor_msgs/msg/CompressedImage": "rgb",
    "sensor_msgs/msg/PointCloud2": "cloud",
    "sensor_msgs/msg/CameraInfo": "camera_info",
    "terrainctl_msgs/msg/GaitEvent": "gait",
}
TOPIC_MODALITIES = (
    "ft", "imu", "joints", "depth", "confidence", "cloud", "rgb", "camera_info", "gait",
)  # fmt: skip

BULK_BATCH = 8192


# what a converter raises when a message lacks a field or holds a value of another type
CONVERSION_ERRORS = (
    AttributeError, KeyError, IndexError, TypeError, ValueError, OverflowError, pa.ArrowException,
)  # fmt: skip


def _message_error(path: Path, raw: RawMessage, err: Exception) -> MessageError:
    text = (
        f"{path}: topic {raw.channel.topic} ({raw.channel.msgtype}), message at log time "
        f"{raw.log_time_ns} ns: {_what(err, raw.channel.msgtype)}"
    )
    return MessageError(text)


def _what(err: Exception, msgtype: str) -> str:
    """What is wrong with one message, from the exception its conversion raised."""
    if isinstance(err, MessageError):
        return str(err)
    if isinstance(err, AttributeError) and getattr(err, "name", None):
        return (
            f"field {err.name!r} is missing; expected a {msgtype} with the standard fields "
            "(the stored definition or the message itself differs)"
        )
    if isinstance(err, KeyError) and err.args:
        return f"field {err.args[0]!r} is missing; expected a {msgtype} with the standard fields"
    text = str(err).strip().splitlines()[0] if str(err).strip() else ""
    return (
        f"a field does not hold what a {msgtype} holds ({type(err).__name__}: {text}); "
        "the stored definition or the message itself differs from the standard one"
    )


@contextmanager
def message_boundary(path: Path, raw: RawMessage) -> Iterator[None]:
    """Turn any conversion failure of ``raw`` into its one-line MessageError."""
    try:
        yield
    except MessageError as err:
        if str(err).startswith(f"{path}: "):
            raise  # already names the file and topic (from the decoder)
        raise _message_error(path, raw, err) from None
    except CONVERSION_ERRORS as err:
        raise _message_error(path, raw, err) from None


class Handler(ABC):
    """Turns the raw messages of one channel into rows of one table."""

    def __init__(self, path: Path, decoder: Decoder, writer: TableWriter) -> None:
        self.path, self.decoder, self.writer = path, decoder, writer

    def add(self, raw: RawMessage) -> None:
        with message_boundary(self.path, raw):
            msg = self.decoder.decode(raw.channel, raw.data)
            row = self.convert(msg, raw)
        if row is not None:
            self.writer.add(row)

    @abstractmethod
    def convert(self, msg: Any, raw: RawMessage) -> dict[str, Any] | None:
        """The table row of one decoded message (None when the handler writes it itself)."""

    def finish(self) -> list[str]:
        """Flush what is buffered; return warnings."""
        return []

    def _keys(self, msg: Any, raw: RawMessage) -> dict[str, Any]:
        row = conv.header_fields(msg, raw.log_time_ns)
        row["topic"], row["log_time_ns"] = raw.channel.topic, raw.log_time_ns
        return row


class RowHandler(Handler):
    """One row per message through a converter from :mod:`terrainctl.io.logs.messages`."""

    def __init__(self, path: Path, decoder: Decoder, writer: TableWriter, func: Any) -> None:
        super().__init__(path, decoder, writer)
        self.func = func

    def convert(self, msg: Any, raw: RawMessage) -> dict[str, Any]:
        row: dict[str, Any] = self.func(msg)
        return self._keys(msg, raw) | row


class CloudHandler(Handler):
    def convert(self, msg: Any, raw: RawMessage) -> dict[str, Any]:
        points, dropped = cloud_points(msg)
        return self._keys(msg, raw) | {
            "n_points": len(points),
            "n_dropped": dropped,
            "points": points,
            "source_height": conv.integer(msg.height, "height", 0, 2**31 - 1),
            "source_width": conv.integer(msg.width, "width", 0, 2**31 - 1),
        }


class RgbHandler(Handler):
    def convert(self, msg: Any, raw: RawMessage) -> dict[str, Any]:
        compressed = raw.channel.msgtype.endswith("CompressedImage")
        pixels = conv.compressed_rgb(msg) if compressed else conv.rgb_pixels(msg)
        return self._keys(msg, raw) | {
            "height": pixels.shape[0],
            "width": pixels.shape[1],
            "rgb": pixels,
            "source_encoding": str(msg.format if compressed else msg.encoding),
        }


class BulkHandler(Handler):
    """WrenchStamped / Wrench / Imu decoded in batches with numpy (see :mod:`bulk`).

    Messages arrive one at a time (:meth:`add`) or a chunk at a time (:meth:`add_arrays`);
    decoded blocks are concatenated into row groups of ``ROWS_PER_GROUP`` rows.
    """

    COLUMNS: ClassVar[dict[str, tuple[str, ...]]] = {
        "ft": ("fx", "fy", "fz", "tx", "ty", "tz"),
        "imu": ("qx", "qy", "qz", "qw", "orientation_cov", "gx", "gy", "gz",
                "angular_velocity_cov", "ax", "ay", "az", "linear_acceleration_cov"),
    }  # fmt: skip
    WIDTH: ClassVar[dict[str, int]] = {
        "orientation_cov": 9,
        "angular_velocity_cov": 9,
        "linear_acceleration_cov": 9,
    }
    ROWS_PER_GROUP = 65_536

    def __init__(
        self, path: Path, decoder: Decoder, writer: TableWriter, modality: str, channel: Channel
    ) -> None:
        super().__init__(path, decoder, writer)
        self.modality, self.channel = modality, channel
        self.func = conv.wrench_row if modality == "ft" else conv.imu_row
        self.datas: list[bytes | memoryview] = []
        self.times: list[int] = []
        self.blocks: list[dict[str, Any]] = []
        self.block_rows = 0

    def add(self, raw: RawMessage) -> None:
        self.datas.append(raw.data)
        self.times.append(raw.log_time_ns)
        if len(self.datas) >= BULK_BATCH:
            self._decode_pending()

    def add_arrays(
        self,
        buffer: bytes | memoryview,
        starts: NDArray[np.int64],
        lengths: NDArray[np.int64],
        log_times: NDArray[np.int64],
    ) -> None:
        """Add the messages ``buffer[starts[i] : starts[i] + lengths[i]]`` of this channel."""
        self._decode_pending()
        batch = decode_fixed(buffer, starts, lengths, self.channel.msgtype, self.channel.encoding)
        if batch is None:
            for start, n in zip(starts.tolist(), lengths.tolist(), strict=True):
                self.datas.append(buffer[start : start + n])
            self.times.extend(log_times.tolist())
            self._decode_pending()
        else:
            self._push_batch(batch, log_times)

    def _decode_pending(self) -> None:
        if not self.datas:
            return
        datas, times = self.datas, np.asarray(self.times, dtype=np.int64)
        self.datas, self.times = [], []
        batch = decode_batch(datas, self.channel.msgtype, self.channel.encoding)
        if batch is not None:
            self._push_batch(batch, times)
            return
        rows = []
        for data, t in zip(datas, times.tolist(), strict=True):
            raw = RawMessage(self.channel, t, data)
            with message_boundary(self.path, raw):
                msg = self.decoder.decode(self.channel, data)
                rows.append(self._keys(msg, raw) | self.func(msg))
        self._push({name: [r[name] for r in rows] for name in rows[0]}, len(rows))

    def _push_batch(self, batch: Batch, log_times: NDArray[np.int64]) -> None:
        n = len(log_times)
        frames = batch.frame_id or [""] * n
        same = n > 0 and frames.count(frames[0]) == n
        columns: dict[str, Any] = {
            "topic": Repeated(self.channel.topic, n),
            "log_time_ns": log_times,
            "t_ns": batch.stamp_ns if batch.stamp_ns is not None else log_times,
            "frame_id": Repeated(frames[0], n) if same else frames,
        }
        col = 0
        for name in self.COLUMNS[self.modality]:
            width = self.WIDTH.get(name, 1)
            block = batch.values[:, col : col + width]
            columns[name] = block if width > 1 else block[:, 0]
            col += width
        self._push(columns, n)

    def _push(self, columns: dict[str, Any], n: int) -> None:
        self.blocks.append(columns)
        self.block_rows += n
        if self.block_rows >= self.ROWS_PER_GROUP:
            self._write_blocks()

    def _write_blocks(self) -> None:
        if not self.blocks:
            return
        merged = {name: _concat([b[name] for b in self.blocks]) for name in self.blocks[0]}
        self.writer.add_columns(merged, self.block_rows)
        self.blocks, self.block_rows = [], 0

    def convert(self, msg: Any, raw: RawMessage) -> dict[str, Any]:
        row: dict[str, Any] = self._keys(msg, raw) | self.func(msg)
        return row

    def finish(self) -> list[str]:
        self._decode_pending()
        self._write_blocks()
        return []


def _concat(parts: list[Any]) -> Any:
    """Concatenate column blocks: numpy when all are arrays, one :class:`Repeated` when all
    repeat one string, else one Python list."""
    if all(isinstance(p, np.ndarray) for p in parts):
        return np.concatenate(parts)
    if all(isinstance(p, Repeated) and p.value == parts[0].value for p in parts):
        return Repeated(parts[0].value, sum(p.n for p in parts))
    out: list[Any] = []
    for part in parts:
        out.extend(part.tolist() if isinstance(part, np.ndarray | Repeated) else part)
    return out


class DepthPairer:
    """Joins depth frames with confidence maps of the same header stamp.

    At most ``window`` unmatched frames wait on either side (memory stays bounded); a depth
    frame that waits longer is written without confidence, and every such case is counted.
    """

    def __init__(self, writer: TableWriter, window: int = 64) -> None:
        self.writer, self.window = writer, window
        self.depth: dict[int, dict[str, Any]] = {}
        self.conf: dict[int, Any] = {}
        self.unpaired_depth = self.unpaired_conf = 0

    def add_depth(self, row: dict[str, Any]) -> None:
        conf = self.conf.pop(row["t_ns"], None)
        if conf is not None:
            self._emit(row, conf)
            return
        self.depth[row["t_ns"]] = row
        if len(self.depth) > self.window:
            self._emit(self.depth.pop(next(iter(self.depth))), None)

    def add_confidence(self, t_ns: int, conf: Any) -> None:
        row = self.depth.pop(t_ns, None)
        if row is not None:
            self._emit(row, conf)
            return
        self.conf[t_ns] = conf
        if len(self.conf) > self.window:
            self.conf.pop(next(iter(self.conf)))
            self.unpaired_conf += 1

    def _emit(self, row: dict[str, Any], conf: Any) -> None:
        if conf is None:
            self.unpaired_depth += 1
            row |= {"confidence": None, "confidence_dtype": None}
        else:
            if conf.shape != row["depth"].shape:
                msg = (
                    f"confidence map {conf.shape[1]}x{conf.shape[0]} does not match depth frame "
                    f"{row['width']}x{row['height']} at stamp {row['t_ns']} ns"
                )
                raise MessageError(msg)
            row |= {"confidence": conf, "confidence_dtype": conf.dtype.str}
        self.writer.add(row)

    def finish(self, has_confidence: bool) -> list[str]:
        for row in list(self.depth.values()):
            self._emit(row, None)
        self.unpaired_conf += len(self.conf)
        self.depth, self.conf = {}, {}
        warnings = []
        if has_confidence and self.unpaired_depth:
            warnings.append(f"{self.unpaired_depth} depth frames have no confidence map")
        if self.unpaired_conf:
            warnings.append(f"{self.unpaired_conf} confidence maps match no depth frame")
        return warnings


class DepthHandler(Handler):
    def __init__(self, path: Path, decoder: Decoder, pairer: DepthPairer) -> None:
        super().__init__(path, decoder, pairer.writer)
        self.pairer = pairer

    def convert(self, msg: Any, raw: RawMessage) -> None:
        depth, scale = conv.depth_stored(msg)
        self.pairer.add_depth(
            self._keys(msg, raw)
            | {
                "height": depth.shape[0],
                "width": depth.shape[1],
                "depth": depth,
                "depth_dtype": depth.dtype.str,
                "depth_scale": scale,
                "source_encoding": str(msg.encoding),
            }
        )


class ConfidenceHandler(Handler):
    def __init__(self, path: Path, decoder: Decoder, pairer: DepthPairer) -> None:
        super().__init__(path, decoder, pairer.writer)
        self.pairer = pairer

    def convert(self, msg: Any, raw: RawMessage) -> None:
        stamp, pixels = conv.stamp_ns(msg), conv.image_pixels(msg)
        self.pairer.add_confidence(stamp, pixels)
