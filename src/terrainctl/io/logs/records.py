"""Plain records every log reader yields: channels, raw messages, whole MCAP chunks."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from terrainctl.io.logs.mcap_chunks import MessageBatch


def normalize_msgtype(name: str) -> str:
    """``sensor_msgs/Imu`` → ``sensor_msgs/msg/Imu``; ROS2 names pass unchanged."""
    parts = name.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name


def channel_ids(ids: NDArray[np.int64]) -> list[int]:
    """The distinct ids in ``ids``, ascending (``np.unique`` imports numpy.ma: 15-50 ms)."""
    if not len(ids):
        return []
    if int(ids.min()) >= 0 and int(ids.max()) < 2**20:
        return np.flatnonzero(np.bincount(ids)).tolist()
    return sorted(set(ids.tolist()))


def among(ids: NDArray[np.int64], wanted: list[int]) -> NDArray[np.bool_]:
    """``np.isin(ids, wanted)`` for channel ids."""
    out = np.zeros(len(ids), dtype=bool)
    for cid in wanted:
        out |= ids == cid
    return out


@dataclass(frozen=True)
class Channel:
    """One topic connection of a container.

    ``encoding`` is the message serialization (``cdr``, ``ros1``, ``json``, ...);
    ``msgdef`` the type definition stored in the file (``""`` when it stores none) in
    ``msgdef_format`` (``msg``, ``idl``, ``jsonschema`` or ``""``).
    """

    id: int
    topic: str
    msgtype: str
    encoding: str
    msgdef: str = ""
    msgdef_format: str = ""


@dataclass(frozen=True, slots=True)
class RawMessage:
    """One undecoded message: its channel, log time (int ns) and serialized bytes (a
    memoryview into its chunk for MCAP: ``bytes(data)`` where bytes are needed)."""

    channel: Channel
    log_time_ns: int
    data: bytes | memoryview
    publish_time_ns: int = 0
    sequence: int = 0


@dataclass(frozen=True, slots=True)
class ChunkMessages:
    """The messages of one MCAP chunk as arrays (see :mod:`terrainctl.io.logs.mcap_chunks`)."""

    batch: MessageBatch
    channels: dict[int, Channel]

    def __len__(self) -> int:
        return len(self.batch)

    def expand(self) -> Iterator[RawMessage]:
        """One RawMessage per message, in file order."""
        b = self.batch
        for i, cid in enumerate(b.channel_ids.tolist()):
            yield RawMessage(
                self.channels[cid],
                int(b.log_times[i]),
                b.data(i),
                int(b.publish_times[i]),
                int(b.sequences[i]),
            )
