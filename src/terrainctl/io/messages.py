"""Decoded ROS messages → canonical rows (plain dicts of numbers, strings and bytes).

Each converter takes a message object (rosbags class or JSON namespace; ROS1 and ROS2
field spellings both accepted) and returns the row of its modality's table without the
recording columns. Image-like payloads come back as numpy arrays; the table writer stores
their raw bytes with shape and dtype so a reader gets the array back without decoding.
A malformed message raises :class:`~terrainctl.errors.MessageError` (the caller adds the
file and topic).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrainctl.errors import MessageError

Row = dict[str, Any]


def _array(value: Any, dtype: type | str = np.float64) -> NDArray[Any]:
    return np.asarray(value if value is not None else [], dtype=dtype)


def stamp_ns(msg: Any) -> int:
    """Header stamp of ``msg`` in int ns (ROS2 ``nanosec`` or ROS1 ``nsec``)."""
    stamp = msg.header.stamp
    nsec = getattr(stamp, "nanosec", None)
    if nsec is None:
        nsec = stamp.nsec
    return int(stamp.sec) * 1_000_000_000 + int(nsec)


def header_fields(msg: Any, log_time_ns: int) -> Row:
    """``t_ns`` and ``frame_id`` from the header, or the log time when there is none."""
    header = getattr(msg, "header", None)
    if header is None:
        return {"t_ns": log_time_ns, "frame_id": ""}
    return {"t_ns": stamp_ns(msg), "frame_id": str(header.frame_id)}


def wrench_row(msg: Any) -> Row:
    """WrenchStamped or Wrench → fx..tz in N and N·m."""
    w = getattr(msg, "wrench", msg)
    f, t = w.force, w.torque
    return {"fx": f.x, "fy": f.y, "fz": f.z, "tx": t.x, "ty": t.y, "tz": t.z}


def imu_row(msg: Any) -> Row:
    """Imu → orientation quaternion, angular velocity (rad/s), acceleration (m/s²), covariances."""
    q, g, a = msg.orientation, msg.angular_velocity, msg.linear_acceleration
    return {
        "qx": q.x, "qy": q.y, "qz": q.z, "qw": q.w,
        "gx": g.x, "gy": g.y, "gz": g.z,
        "ax": a.x, "ay": a.y, "az": a.z,
        "orientation_cov": _array(msg.orientation_covariance).tolist(),
        "angular_velocity_cov": _array(msg.angular_velocity_covariance).tolist(),
        "linear_acceleration_cov": _array(msg.linear_acceleration_covariance).tolist(),
    }  # fmt: skip


def joints_row(msg: Any) -> Row:
    """JointState → per-joint lists; each list may be empty, as ROS allows."""
    names = [str(n) for n in msg.name]
    row: Row = {"name": names}
    for key in ("position", "velocity", "effort"):
        values = _array(getattr(msg, key)).tolist()
        if values and len(values) != len(names):
            msg_ = f"JointState has {len(names)} names but {len(values)} {key} values"
            raise MessageError(msg_)
        row[key] = values
    return row


def camera_info_row(msg: Any) -> Row:
    """CameraInfo → intrinsics, with ROS1 ``D/K/R/P`` or ROS2 ``d/k/r/p`` field names."""

    def field(name: str) -> list[float]:
        value = getattr(msg, name, None)
        if value is None:
            value = getattr(msg, name.upper())
        values: list[float] = _array(value).tolist()
        return values

    return {
        "height": int(msg.height),
        "width": int(msg.width),
        "distortion_model": str(msg.distortion_model),
        "d": field("d"),
        "k": field("k"),
        "r": field("r"),
        "p": field("p"),
    }


def gait_row(msg: Any) -> Row:
    """terrainctl_msgs/GaitEvent → event name, step/cycle index, leg (-1 = body)."""
    return {"event": str(msg.event), "index": int(msg.index), "leg": int(msg.leg)}


# encoding → (dtype, channels)
IMAGE_ENCODINGS: dict[str, tuple[str, int]] = {
    "rgb8": ("u1", 3), "bgr8": ("u1", 3), "rgba8": ("u1", 4), "bgra8": ("u1", 4),
    "mono8": ("u1", 1), "mono16": ("u2", 1), "8UC1": ("u1", 1), "8UC3": ("u1", 3),
    "16UC1": ("u2", 1), "32FC1": ("f4", 1),
}  # fmt: skip
DEPTH_ENCODINGS = frozenset({"16UC1", "32FC1"})


def image_pixels(msg: Any) -> NDArray[Any]:
    """sensor_msgs/Image → H×W or H×W×C array in native dtype, honouring step padding."""
    encoding = str(msg.encoding)
    if encoding not in IMAGE_ENCODINGS:
        known = ", ".join(IMAGE_ENCODINGS)
        msg_ = f"Image encoding {encoding!r} is not supported (supported: {known})"
        raise MessageError(msg_)
    kind, channels = IMAGE_ENCODINGS[encoding]
    dtype = np.dtype(kind).newbyteorder(">" if msg.is_bigendian else "<")
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.frombuffer(bytes(msg.data) if not isinstance(msg.data, np.ndarray) else msg.data,
                         dtype=np.uint8)  # fmt: skip
    row_bytes = width * channels * dtype.itemsize
    if step < row_bytes:
        msg_ = f"Image step {step} is smaller than width x pixel size = {row_bytes}"
        raise MessageError(msg_)
    if data.size != height * step:
        msg_ = (
            f"Image data has {data.size} bytes but height x step = {height} x {step} = "
            f"{height * step} ({width}x{height} {encoding})"
        )
        raise MessageError(msg_)
    rows = data.reshape(height, step)[:, :row_bytes]
    pixels = np.ascontiguousarray(rows).view(dtype).reshape(height, width, channels)
    pixels = pixels.astype(dtype.newbyteorder("="), copy=False)
    return pixels[:, :, 0] if channels == 1 else pixels


def depth_metres(msg: Any) -> NDArray[np.float32]:
    """16UC1 (mm, 0 = no return) or 32FC1 (m) depth Image → H×W float32 metres, NaN = invalid."""
    if str(msg.encoding) not in DEPTH_ENCODINGS:
        msg_ = f"depth Image has encoding {msg.encoding!r}; expected 16UC1 (mm) or 32FC1 (m)"
        raise MessageError(msg_)
    pixels = image_pixels(msg)
    if pixels.dtype == np.uint16:
        depth = pixels.astype(np.float32) * np.float32(0.001)
        depth[pixels == 0] = np.nan
        return depth
    depth = pixels.astype(np.float32)
    depth[~np.isfinite(depth) | (depth <= 0)] = np.nan
    return depth


def rgb_pixels(msg: Any) -> NDArray[np.uint8]:
    """Image (rgb8, bgr8, rgba8, bgra8, mono8, mono16) → H×W×3 uint8 in RGB order.

    Alpha is dropped; mono is replicated to three channels; mono16 keeps its high byte.
    """
    pixels = image_pixels(msg)
    encoding = str(msg.encoding)
    if pixels.ndim == 2:
        if pixels.dtype != np.uint8:
            if pixels.dtype != np.uint16:
                msg_ = f"Image encoding {encoding!r} is not a colour or mono image"
                raise MessageError(msg_)
            pixels = (pixels >> 8).astype(np.uint8)
        return np.repeat(pixels[:, :, None], 3, axis=2)
    if encoding.startswith("bgr"):
        pixels = pixels[:, :, 2::-1]
    return np.ascontiguousarray(pixels[:, :, :3])


def compressed_rgb(msg: Any) -> NDArray[np.uint8]:
    """CompressedImage (jpeg, png) → H×W×3 uint8 in RGB order, decoded with OpenCV."""
    import cv2

    raw = np.frombuffer(bytes(msg.data) if not isinstance(msg.data, np.ndarray) else msg.data,
                        dtype=np.uint8)  # fmt: skip
    image = cv2.imdecode(raw, cv2.IMREAD_COLOR) if raw.size else None
    if image is None:
        msg_ = f"CompressedImage ({msg.format!r}, {raw.size} bytes) cannot be decoded as an image"
        raise MessageError(msg_)
    return np.ascontiguousarray(image[:, :, ::-1])
