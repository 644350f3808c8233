"""Write small ROS2 bags in tests with rosbags' own writer."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

STORE = get_typestore(Stores.ROS2_HUMBLE)
T0 = 1_700_000_000


def header(i: int, frame: str = "f") -> Any:
    """A std_msgs/Header with stamp T0 + i ms."""
    time = STORE.types["builtin_interfaces/msg/Time"]
    return STORE.types["std_msgs/msg/Header"](
        stamp=time(sec=T0, nanosec=i * 1_000_000), frame_id=frame
    )


def wrench(i: int) -> Any:
    """A WrenchStamped with fx = i."""
    t = STORE.types
    vec = t["geometry_msgs/msg/Vector3"]
    return t["geometry_msgs/msg/WrenchStamped"](
        header=header(i),
        wrench=t["geometry_msgs/msg/Wrench"](force=vec(x=float(i), y=0.0, z=1.0),
                                             torque=vec(x=0.0, y=0.0, z=0.0)),
    )  # fmt: skip


def image(i: int, *, height: int = 2, width: int = 3, encoding: str = "16UC1",
          data: bytes | None = None, step: int | None = None) -> Any:  # fmt: skip
    """A sensor_msgs/Image; ``data`` defaults to a consistent buffer."""
    bpp = {"16UC1": 2, "rgb8": 3, "32FC1": 4, "mono8": 1}[encoding]
    step = step if step is not None else width * bpp
    raw = data if data is not None else bytes(height * step)
    return STORE.types["sensor_msgs/msg/Image"](
        header=header(i), height=height, width=width, encoding=encoding, is_bigendian=0,
        step=step, data=np.frombuffer(raw, dtype=np.uint8),
    )  # fmt: skip


def write_bag(path: Path, messages: list[tuple[str, str, Any]], *, bare: bool = True) -> Path:
    """Write (topic, msgtype, message) tuples as a ROS2 MCAP bag; return the .mcap (or dir)."""
    bagdir = path.with_suffix("") if bare else path
    if bagdir.exists():
        shutil.rmtree(bagdir)
    with Writer(bagdir, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns: dict[str, Any] = {}
        for i, (topic, msgtype, msg) in enumerate(messages):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=STORE)
            data = STORE.serialize_cdr(msg, msgtype)
            writer.write(conns[topic], (T0 * 10**9) + i * 1_000_000, data)
    if not bare:
        return bagdir
    (storage,) = bagdir.glob("*.mcap")
    path.parent.mkdir(parents=True, exist_ok=True)
    shutil.move(storage, path)
    shutil.rmtree(bagdir)
    return path
