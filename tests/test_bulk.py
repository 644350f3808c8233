"""numpy bulk decoding agrees with rosbags' deserializers, and declines what it cannot do."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from terrainctl.io.logs.bulk import decode_batch

ROS2 = get_typestore(Stores.ROS2_HUMBLE)
ROS1 = get_typestore(Stores.ROS1_NOETIC)


def _imu(store, i: int, frame: str):  # type: ignore[no-untyped-def]
    t = store.types
    rng = np.random.default_rng(i)
    stamp = t["builtin_interfaces/msg/Time"]
    sec = {"sec": 1_600_000_000 + i}
    sec |= {"nanosec": 999_999_999 - i} if "nanosec" in stamp.__dataclass_fields__ else {"nsec": i}
    header_fields = {"stamp": stamp(**sec), "frame_id": frame}
    if "seq" in t["std_msgs/msg/Header"].__dataclass_fields__:
        header_fields["seq"] = i
    q = t["geometry_msgs/msg/Quaternion"](*rng.normal(size=4))
    v = [t["geometry_msgs/msg/Vector3"](*rng.normal(size=3)) for _ in range(2)]
    cov = [rng.normal(size=9) for _ in range(3)]
    return t["sensor_msgs/msg/Imu"](
        t["std_msgs/msg/Header"](**header_fields), q, cov[0], v[0], cov[1], v[1], cov[2]
    )


@pytest.mark.parametrize(("store", "encoding"), [(ROS2, "cdr"), (ROS1, "ros1")])
def test_imu_batch_matches_deserializer_for_any_frame_id_length(store, encoding) -> None:  # type: ignore[no-untyped-def]
    frames = ["", "a", "ab", "abc", "imu_link", "x" * 13, "ünïcode"]
    msgs = [_imu(store, i, frames[i % len(frames)]) for i in range(40)]
    ser = store.serialize_cdr if encoding == "cdr" else store.serialize_ros1
    datas = [bytes(ser(m, "sensor_msgs/msg/Imu")) for m in msgs]
    batch = decode_batch(datas, "sensor_msgs/msg/Imu", encoding)
    assert batch is not None
    for row, msg, frame in zip(batch.values, msgs, (m.header.frame_id for m in msgs), strict=True):
        want = np.concatenate([
            [msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w],
            msg.orientation_covariance,
            [msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z],
            msg.angular_velocity_covariance,
            [msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z],
            msg.linear_acceleration_covariance,
        ])  # fmt: skip
        np.testing.assert_array_equal(row, want)
        assert frame in frames
    assert batch.frame_id == [m.header.frame_id for m in msgs]
    assert batch.stamp_ns is not None
    nsec = [getattr(m.header.stamp, "nanosec", getattr(m.header.stamp, "nsec", 0)) for m in msgs]
    want_ns = [m.header.stamp.sec * 10**9 + n for m, n in zip(msgs, nsec, strict=True)]
    assert batch.stamp_ns.tolist() == want_ns


def test_negative_cdr_seconds_are_signed() -> None:
    msg = _imu(ROS2, 0, "f")
    msg.header.stamp.sec = -2
    data = bytes(ROS2.serialize_cdr(msg, "sensor_msgs/msg/Imu"))
    batch = decode_batch([data], "sensor_msgs/msg/Imu", "cdr")
    assert batch is not None and batch.stamp_ns is not None
    assert batch.stamp_ns[0] == -2 * 10**9 + msg.header.stamp.nanosec


def test_declines_big_endian_trailing_bytes_and_unknown_encodings() -> None:
    msg = _imu(ROS2, 1, "f")
    little = bytes(ROS2.serialize_cdr(msg, "sensor_msgs/msg/Imu"))
    big = bytes(ROS2.serialize_cdr(msg, "sensor_msgs/msg/Imu", little_endian=False))
    assert decode_batch([little, big], "sensor_msgs/msg/Imu", "cdr") is None
    assert decode_batch([little + b"\x00" * 8], "sensor_msgs/msg/Imu", "cdr") is None
    assert decode_batch([little], "sensor_msgs/msg/Imu", "json") is None
    assert decode_batch([little[:10]], "sensor_msgs/msg/Imu", "cdr") is None


def test_unstamped_wrench() -> None:
    t = ROS2.types
    vec = t["geometry_msgs/msg/Vector3"]
    msg = t["geometry_msgs/msg/Wrench"](force=vec(1.0, 2.0, 3.0), torque=vec(4.0, 5.0, 6.0))
    for store, enc in ((ROS2, "cdr"), (ROS1, "ros1")):
        ser = store.serialize_cdr if enc == "cdr" else store.serialize_ros1
        batch = decode_batch([bytes(ser(msg, "geometry_msgs/msg/Wrench"))] * 2,
                             "geometry_msgs/msg/Wrench", enc)  # fmt: skip
        assert batch is not None and batch.stamp_ns is None
        assert batch.values.tolist() == [[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]] * 2


@pytest.mark.parametrize(("store", "encoding"), [(ROS2, "cdr"), (ROS1, "ros1")])
@pytest.mark.parametrize("frames", [["imu_link"], ["imu_a", "imu_b"], [""]])
@pytest.mark.parametrize("gap", [0, 3])
def test_same_length_messages_evenly_or_unevenly_spaced(store, encoding, frames, gap) -> None:  # type: ignore[no-untyped-def]
    """One message length: the row-view path (strided when gap is 0, gathered otherwise)."""
    from terrainctl.io.logs.bulk import decode_fixed

    msgs = [_imu(store, i, frames[i % len(frames)]) for i in range(25)]
    ser = store.serialize_cdr if encoding == "cdr" else store.serialize_ros1
    datas = [bytes(ser(m, "sensor_msgs/msg/Imu")) for m in msgs]
    pad = [b"\xff" * (gap * (i % 2)) for i in range(len(datas))]
    blob = b"".join(p + d for p, d in zip(pad, datas, strict=True))
    lengths = np.array([len(d) for d in datas], dtype=np.int64)
    starts = np.cumsum([len(p) for p in pad]) + np.concatenate([[0], np.cumsum(lengths)[:-1]])
    batch = decode_fixed(blob, starts.astype(np.int64), lengths, "sensor_msgs/msg/Imu", encoding)
    assert batch is not None
    assert batch.frame_id == [m.header.frame_id for m in msgs]
    want = decode_batch(datas, "sensor_msgs/msg/Imu", encoding)
    assert want is not None
    np.testing.assert_array_equal(batch.values, want.values)
    assert batch.values[3, 0] == msgs[3].orientation.x
    assert batch.values[24, -1] == msgs[24].linear_acceleration_covariance[-1]
    assert batch.stamp_ns is not None and want.stamp_ns is not None
    assert batch.stamp_ns.tolist() == want.stamp_ns.tolist()
    nsec = getattr(msgs[7].header.stamp, "nanosec", getattr(msgs[7].header.stamp, "nsec", 0))
    assert batch.stamp_ns[7] == msgs[7].header.stamp.sec * 10**9 + nsec


def test_channel_id_helpers_equal_numpy_set_functions() -> None:
    from terrainctl.io.logs.records import among, channel_ids

    rng = np.random.default_rng(3)
    for drawn in (rng.integers(0, 7, 500), rng.integers(2**20, 2**31, 50), np.zeros(0)):
        ids = drawn.astype(np.int64)
        assert channel_ids(ids) == np.unique(ids).tolist()
        wanted = np.unique(ids).tolist()[::2]
        np.testing.assert_array_equal(among(ids, wanted), np.isin(ids, wanted))
