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


INT64_MAX = 2**63 - 1


def _array(value: Any, dtype: type | str = np.float64, name: str = "") -> NDArray[Any]:
    try:
        array = np.asarray(value if value is not None else [], dtype=dtype)
    except (TypeError, ValueError, OverflowError):
        msg_ = f"field {name!r} is {_shown(value)}; expected a list of numbers"
        raise MessageError(msg_) from None
    if array.ndim != 1:
        msg_ = f"field {name!r} has shape {array.shape}; expected a flat list of numbers"
        raise MessageError(msg_)
    return array


def _shown(value: Any) -> str:
    text = repr(value)
    return (
        f"{text[:40]}... ({type(value).__name__})"
        if len(text) > 40
        else f"{text} ({type(value).__name__})"
    )


def number(value: Any, name: str) -> float:
    """A float field; a string, None or a list is an error naming the field."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        msg_ = f"field {name!r} is {_shown(value)}; expected a number"
        raise MessageError(msg_)
    return float(value)


def integer(value: Any, name: str, lo: int, hi: int) -> int:
    """An integer field inside [lo, hi] (the range of its table column)."""
    whole_float = isinstance(value, float | np.floating) and float(value).is_integer()
    if (isinstance(value, bool) or not isinstance(value, int | np.integer)) and not whole_float:
        msg_ = f"field {name!r} is {_shown(value)}; expected an integer"
        raise MessageError(msg_)
    whole = int(value)
    if not lo <= whole <= hi:
        msg_ = f"field {name!r} is {whole}; expected an integer in [{lo}, {hi}]"
        raise MessageError(msg_)
    return whole


def stamp_ns(msg: Any) -> int:
    """Header stamp of ``msg`` in int ns (ROS2 ``nanosec`` or ROS1 ``nsec``), int64-checked."""
    stamp = msg.header.stamp
    nsec = getattr(stamp, "nanosec", None)
    nsec_name = "header.stamp.nanosec"
    if nsec is None:
        nsec, nsec_name = stamp.nsec, "header.stamp.nsec"
    sec = integer(stamp.sec, "header.stamp.sec", -(2**62) // 10**9, (2**62) // 10**9)
    return sec * 1_000_000_000 + integer(nsec, nsec_name, 0, 2**32 - 1)


def header_fields(msg: Any, log_time_ns: int) -> Row:
    """``t_ns`` and ``frame_id`` from the header, or the log time when there is none."""
    header = getattr(msg, "header", None)
    if header is None:
        return {"t_ns": log_time_ns, "frame_id": ""}
    frame = header.frame_id
    if not isinstance(frame, str):
        msg_ = f"field 'header.frame_id' is {_shown(frame)}; expected a string"
        raise MessageError(msg_)
    return {"t_ns": stamp_ns(msg), "frame_id": frame}


def wrench_row(msg: Any) -> Row:
    """WrenchStamped or Wrench → fx..tz in N and N·m."""
    w = msg.wrench if hasattr(msg, "header") else getattr(msg, "wrench", msg)
    row: Row = {}
    for part in ("force", "torque"):
        vector = getattr(w, part)
        for axis in "xyz":
            row[f"{part[0]}{axis}"] = number(getattr(vector, axis), f"{part}.{axis}")
    return row


def imu_row(msg: Any) -> Row:
    """Imu → orientation quaternion, angular velocity (rad/s), acceleration (m/s²), covariances."""
    row: Row = {}
    for prefix, part, axes in (("q", "orientation", "xyzw"), ("g", "angular_velocity", "xyz"),
                               ("a", "linear_acceleration", "xyz")):  # fmt: skip
        vector = getattr(msg, part)
        for axis in axes:
            row[prefix + axis] = number(getattr(vector, axis), f"{part}.{axis}")
    for part in ("orientation", "angular_velocity", "linear_acceleration"):
        name = f"{part}_covariance"
        row[f"{part}_cov"] = _array(getattr(msg, name), name=name).tolist()
    return row


def joints_row(msg: Any) -> Row:
    """JointState → per-joint lists; each list may be empty, as ROS allows."""
    names = list(msg.name)
    if not all(isinstance(n, str) for n in names):
        msg_ = f"field 'name' is {_shown(names)}; expected a list of strings"
        raise MessageError(msg_)
    row: Row = {"name": names}
    for key in ("position", "velocity", "effort"):
        values = _array(getattr(msg, key), name=key).tolist()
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
        values: list[float] = _array(value, name=name).tolist()
        return values

    model = msg.distortion_model
    if not isinstance(model, str):
        msg_ = f"field 'distortion_model' is {_shown(model)}; expected a string"
        raise MessageError(msg_)
    return {
        "height": integer(msg.height, "height", 0, 2**31 - 1),
        "width": integer(msg.width, "width", 0, 2**31 - 1),
        "distortion_model": model,
        "d": field("d"),
        "k": field("k"),
        "r": field("r"),
        "p": field("p"),
    }


def gait_row(msg: Any) -> Row:
    """terrainctl_msgs/GaitEvent → event name, step/cycle index, leg (-1 = body)."""
    return {
        "event": str(msg.event),
        "index": integer(msg.index, "index", -(2**63), INT64_MAX),
        "leg": integer(msg.leg, "leg", -(2**31), 2**31 - 1),
    }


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
    height = integer(msg.height, "height", 0, 2**31 - 1)
    width = integer(msg.width, "width", 0, 2**31 - 1)
    step = integer(msg.step, "step", 0, 2**31 - 1)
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


def depth_stored(msg: Any) -> tuple[NDArray[Any], float]:
    """Depth Image as stored in a capture table: (16UC1 uint16 mm, 0.001) or (32FC1 → float32
    metres with NaN = invalid, 1.0); metres = pixels × scale (:func:`depth_metres`)."""
    if str(msg.encoding) == "16UC1":
        pixels = image_pixels(msg)
        if pixels.dtype == np.uint16:
            return np.ascontiguousarray(pixels, dtype="<u2"), 0.001
    return depth_metres(msg), 1.0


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
