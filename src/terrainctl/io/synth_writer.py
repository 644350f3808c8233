"""Write simulated recordings as ordinary ROS log files, with rosbags' writers.

``mcap`` writes a bare ROS2 MCAP file, ``db3`` a rosbag2 directory with sqlite3 storage,
``bag1`` a ROS1 bag. Messages of all streams are written in time order. Every file is
written under a temporary name and renamed when complete.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterable
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from terrainctl.errors import OutputError
from terrainctl.synthetic.streams import Stream, SynthRecording

FORMATS = ("mcap", "db3", "bag1")
GAIT_EVENT_TYPE = "terrainctl_msgs/msg/GaitEvent"
GAIT_EVENT_MSG = """std_msgs/Header header
string event
uint32 index
int32 leg
"""
MSGTYPES = {
    "wrench": "geometry_msgs/msg/WrenchStamped",
    "imu": "sensor_msgs/msg/Imu",
    "joint_state": "sensor_msgs/msg/JointState",
    "image": "sensor_msgs/msg/Image",
    "cloud": "sensor_msgs/msg/PointCloud2",
    "camera_info": "sensor_msgs/msg/CameraInfo",
    "gait_event": GAIT_EVENT_TYPE,
}
IMAGE_LAYOUT = {"16UC1": ("<u2", 1), "32FC1": ("<f4", 1), "rgb8": ("u1", 3),
                "bgr8": ("u1", 3), "mono8": ("u1", 1)}  # fmt: skip


@cache
def typestore(ros1: bool) -> Any:
    """The ROS typestore (Noetic or Humble) with terrainctl's GaitEvent registered."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(GAIT_EVENT_MSG, GAIT_EVENT_TYPE))
    return store


class _Builder:
    """Builds ROS message objects of one typestore from stream fields."""

    def __init__(self, ros1: bool) -> None:
        self.ros1 = ros1
        self.t = typestore(ros1).types

    def header(self, t_ns: int, frame_id: str, seq: int) -> Any:
        time = self.t["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9)
        extra = {"seq": seq} if self.ros1 else {}
        return self.t["std_msgs/msg/Header"](stamp=time, frame_id=frame_id, **extra)

    def vec(self, v: Any) -> Any:
        return self.t["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def build(self, stream: Stream, i: int) -> Any:
        t, f = self.t, stream.fields
        header = self.header(int(stream.t_ns[i]), stream.frame_id, i)
        kind = stream.kind
        if kind == "wrench":
            wrench = t["geometry_msgs/msg/Wrench"](
                force=self.vec(f["force"][i]), torque=self.vec(f["torque"][i])
            )
            return t["geometry_msgs/msg/WrenchStamped"](header=header, wrench=wrench)
        if kind == "imu":
            q = f["orientation"][i]
            zeros = np.zeros(9)
            return t["sensor_msgs/msg/Imu"](
                header=header,
                orientation=t["geometry_msgs/msg/Quaternion"](*map(float, q)),
                orientation_covariance=zeros,
                angular_velocity=self.vec(f["angular_velocity"][i]),
                angular_velocity_covariance=zeros,
                linear_acceleration=self.vec(f["linear_acceleration"][i]),
                linear_acceleration_covariance=zeros,
            )
        if kind == "joint_state":
            return t["sensor_msgs/msg/JointState"](
                header=header,
                name=list(f["name"]),
                position=np.asarray(f["position"][i], dtype=np.float64),
                velocity=np.asarray(f["velocity"][i], dtype=np.float64),
                effort=np.asarray(f["effort"][i], dtype=np.float64),
            )
        if kind == "image":
            return self._image(header, f["encoding"], f["data"][i])
        if kind == "cloud":
            return self._cloud(header, np.asarray(f["points"][i], dtype=np.float32))
        if kind == "camera_info":
            return self._camera_info(header, f)
        return t[GAIT_EVENT_TYPE](
            header=header, event=str(f["event"][i]), index=int(f["index"][i]), leg=int(f["leg"][i])
        )

    def _image(self, header: Any, encoding: str, pixels: Any) -> Any:
        kind, channels = IMAGE_LAYOUT[encoding]
        array = np.ascontiguousarray(pixels, dtype=np.dtype(kind))
        height, width = array.shape[:2]
        return self.t["sensor_msgs/msg/Image"](
            header=header, height=height, width=width, encoding=encoding, is_bigendian=0,
            step=width * channels * array.dtype.itemsize, data=array.reshape(-1).view(np.uint8),
        )  # fmt: skip

    def _cloud(self, header: Any, points: Any) -> Any:
        field = self.t["sensor_msgs/msg/PointField"]
        fields = [field(name=n, offset=4 * k, datatype=7, count=1) for k, n in enumerate("xyz")]
        return self.t["sensor_msgs/msg/PointCloud2"](
            header=header, height=1, width=len(points), fields=fields, is_bigendian=False,
            point_step=12, row_step=12 * len(points),
            data=np.ascontiguousarray(points).reshape(-1).view(np.uint8),
            is_dense=bool(np.isfinite(points).all()),
        )  # fmt: skip

    def _camera_info(self, header: Any, f: dict[str, Any]) -> Any:
        names = ("D", "K", "R", "P") if self.ros1 else ("d", "k", "r", "p")
        arrays = {n: np.asarray(f[n.lower()], dtype=np.float64) for n in names}
        roi = self.t["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        return self.t["sensor_msgs/msg/CameraInfo"](
            header=header, height=int(f["height"]), width=int(f["width"]),
            distortion_model="plumb_bob", binning_x=0, binning_y=0, roi=roi, **arrays,
        )  # fmt: skip


def _time_order(streams: list[Stream]) -> list[tuple[int, int]]:
    """(stream index, message index) of every message, by stamp then stream order."""
    if not streams:
        return []
    which = np.concatenate([np.full(len(s), k) for k, s in enumerate(streams)])
    index = np.concatenate([np.arange(len(s)) for s in streams])
    times = np.concatenate([s.t_ns for s in streams])
    order = np.lexsort((index, which, times))
    return list(zip(which[order].tolist(), index[order].tolist(), strict=True))


def write_recording(rec: SynthRecording, out: Path, fmt: str = "mcap") -> Path:
    """Write ``rec`` under ``out/<label>/``; return the file (or bag directory) written."""
    if fmt not in FORMATS:
        msg = f"--format {fmt!r}: use one of {', '.join(FORMATS)}"
        raise OutputError(msg)
    folder = out / rec.label
    folder.mkdir(parents=True, exist_ok=True)
    final = folder / (rec.name + {"mcap": ".mcap", "db3": "", "bag1": ".bag"}[fmt])
    with tempfile.TemporaryDirectory(dir=folder, prefix=".tmp-") as tmp:
        staging = Path(tmp) / ("bag" if fmt != "bag1" else "bag.bag")
        if fmt == "bag1":
            _write_ros1(rec, staging)
            produced = staging
        else:
            _write_ros2(rec, staging, fmt)
            produced = next(staging.glob("*.mcap")) if fmt == "mcap" else staging
        if final.is_dir():
            shutil.rmtree(final)
        os.replace(produced, final)
    return final


def _write_ros2(rec: SynthRecording, path: Path, fmt: str) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        _write_messages(rec, writer, ros1=False)


def _write_ros1(rec: SynthRecording, path: Path) -> None:
    from rosbags.rosbag1 import Writer

    with Writer(path) as writer:
        _write_messages(rec, writer, ros1=True)


def _write_messages(rec: SynthRecording, writer: Any, *, ros1: bool) -> None:
    """All messages of ``rec`` in time order through an open rosbags writer."""
    store, build = typestore(ros1), _Builder(ros1)
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    conns = [writer.add_connection(s.topic, MSGTYPES[s.kind], typestore=store)
             for s in rec.streams]  # fmt: skip
    for k, i in _time_order(rec.streams):
        stream = rec.streams[k]
        data = serialize(build.build(stream, i), MSGTYPES[stream.kind])
        writer.write(conns[k], int(stream.t_ns[i]), data)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(float(value)) if isinstance(value, float) else str(value)
    return json.dumps(str(value))


def write_manifest(out: Path, entries: Iterable[tuple[Path, SynthRecording]]) -> Path:
    """``out/manifest.toml`` listing every written file with label, split, group, params."""
    lines = ["# written by terrainctl synth-dataset", ""]
    for path, rec in entries:
        lines.append("[[recordings]]")
        lines.append(f"file = {json.dumps(path.relative_to(out).as_posix())}")
        lines.append(f"label = {json.dumps(rec.label)}")
        if rec.split:
            lines.append(f"split = {json.dumps(rec.split)}")
        if rec.group:
            lines.append(f"group = {json.dumps(rec.group)}")
        if rec.params:
            inner = ", ".join(f"{k} = {_toml_value(v)}" for k, v in sorted(rec.params.items()))
            lines.append(f"params = {{ {inner} }}")
        lines.append("")
    final = out / "manifest.toml"
    tmp = final.with_name(f".{final.name}.tmp-{os.getpid()}")
    tmp.write_text("\n".join(lines), encoding="utf-8")
    os.replace(tmp, final)
    return final
