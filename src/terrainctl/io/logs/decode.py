"""Turn raw message bytes into message objects with rosbags' typestores.

Definitions stored in the file win; a file that stores none (old rosbag2 sqlite3 bags) is
decoded with the default typestore of a ROS distribution (``--ros-distro``). JSON-encoded
MCAP channels are parsed into attribute-access namespaces with the same field names, so
the converters in :mod:`terrainctl.io.logs.messages` see one shape whatever the encoding.
"""

from __future__ import annotations

import json
from functools import cache
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

from terrainctl.errors import ConfigError, MessageError

if TYPE_CHECKING:
    from pathlib import Path

    from rosbags.typesys.store import Typestore

    from terrainctl.io.logs.records import Channel

ROS2_DISTROS = ("humble", "iron", "jazzy", "kilted", "foxy", "galactic")


@cache
def default_typestore(encoding: str, distro: str) -> Typestore:
    """The built-in typestore for ``ros1`` (Noetic) or CDR (``distro``) messages."""
    from rosbags.typesys import Stores, get_typestore

    if encoding == "ros1":
        return get_typestore(Stores.ROS1_NOETIC)
    if distro not in ROS2_DISTROS:
        msg = f"unknown ROS 2 distribution {distro!r}; use one of {', '.join(ROS2_DISTROS)}"
        raise ConfigError(msg)
    return get_typestore(Stores[f"ROS2_{distro.upper()}"])


@cache
def _file_typestore(msgtype: str, msgdef: str, fmt: str) -> Typestore:
    """A typestore holding one type and its dependencies, parsed from a stored definition."""
    from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    if fmt == "msg":
        store.register(get_types_from_msg(msgdef, msgtype))
    else:
        sep = "=" * 80 + "\n"
        parts = msgdef.split(sep)[1:] if msgdef.startswith(f"{sep}IDL: ") else [msgdef]
        for part in parts:
            idl = part.split("\n", 1)[1] if part.startswith("IDL: ") else part
            store.register(get_types_from_idl(idl))
    return store


class Decoder:
    """Deserialize the messages of one file; one instance per file."""

    def __init__(self, path: Path, *, distro: str = "humble") -> None:
        self.path = path
        self.distro = distro
        self._funcs: dict[int, Any] = {}

    def decode(self, channel: Channel, data: bytes | memoryview) -> Any:
        """Return the message as an object with ROS field names (``msg.header.stamp.sec``).

        A memoryview is decoded in place: arrays of the message may be views of it."""
        func = self._funcs.get(channel.id)
        if func is None:
            func = self._funcs[channel.id] = self._resolve(channel)
        try:
            return func(data)
        except MessageError:
            raise
        except Exception as err:
            msg = (
                f"{self.path}: topic {channel.topic} ({channel.msgtype}): message cannot be "
                f"decoded ({type(err).__name__}: {err}); the file is corrupt or its type "
                "definition does not match the data"
            )
            raise MessageError(msg) from None

    def _resolve(self, channel: Channel) -> Any:
        if channel.encoding == "json":
            return _decode_json
        if channel.encoding not in {"cdr", "ros1"}:
            msg = (
                f"{self.path}: topic {channel.topic}: message encoding "
                f"{channel.encoding!r} is not supported (use cdr, ros1 or json)"
            )
            raise MessageError(msg)
        store = self._store(channel)
        if channel.encoding == "ros1":
            return lambda data: store.deserialize_ros1(data, channel.msgtype)
        return lambda data: store.deserialize_cdr(data, channel.msgtype)

    def _store(self, channel: Channel) -> Typestore:
        if channel.msgdef and channel.msgdef_format in {"msg", "idl"}:
            try:
                store = _file_typestore(channel.msgtype, channel.msgdef, channel.msgdef_format)
            except Exception as err:
                msg = (
                    f"{self.path}: topic {channel.topic}: the stored definition of "
                    f"{channel.msgtype} cannot be parsed ({type(err).__name__})"
                )
                raise MessageError(msg) from None
            if channel.msgtype in store.fielddefs:
                return store
        store = default_typestore(channel.encoding, self.distro)
        if channel.msgtype not in store.fielddefs:
            msg = (
                f"{self.path}: topic {channel.topic}: the file stores no definition of "
                f"{channel.msgtype} and ROS {self.distro} does not know it"
            )
            raise MessageError(msg)
        return store


def _decode_json(data: bytes | memoryview) -> Any:
    return json.loads(bytes(data), object_hook=lambda d: SimpleNamespace(**d))
