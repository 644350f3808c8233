"""What a simulated recording is: sensor streams as arrays, before any file format.

The models in :mod:`terrainctl.synthetic` produce :class:`SynthRecording` objects; the
writer in :mod:`terrainctl.io.synth_writer` turns them into ordinary ROS log files. Nothing
here knows about ROS message classes.

Stream kinds and their ``fields`` (leading dimension N = number of messages):

- ``wrench``: ``force`` (N, 3) N, ``torque`` (N, 3) N·m → geometry_msgs/WrenchStamped
- ``imu``: ``orientation`` (N, 4) xyzw, ``angular_velocity`` (N, 3) rad/s,
  ``linear_acceleration`` (N, 3) m/s² → sensor_msgs/Imu
- ``joint_state``: ``name`` list of J str, ``position`` / ``velocity`` / ``effort`` (N, J)
  → sensor_msgs/JointState
- ``image``: ``encoding`` str (16UC1, 32FC1, rgb8, bgr8, mono8), ``data`` (N, H, W) or
  (N, H, W, C) in that encoding's dtype → sensor_msgs/Image
- ``cloud``: ``points`` list of N (M_i, 3) float32 arrays, metres → sensor_msgs/PointCloud2
  (x, y, z float32, height 1; NaN points allowed, then ``is_dense`` is False)
- ``camera_info``: ``height``, ``width`` int, ``k`` (9,), ``d`` (5,), ``r`` (9,), ``p`` (12,),
  one message per stamp → sensor_msgs/CameraInfo
- ``gait_event``: ``event`` list of N str (step_start, step_end, cycle_start, ...),
  ``index`` (N,) int, ``leg`` (N,) int (-1 = body) → terrainctl_msgs/GaitEvent
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

KINDS = ("wrench", "imu", "joint_state", "image", "cloud", "camera_info", "gait_event")


@dataclass(frozen=True)
class Stream:
    """One topic: header stamps (int64 ns; also the log times) and per-message fields."""

    topic: str
    kind: str
    t_ns: NDArray[np.int64]
    fields: dict[str, Any]
    frame_id: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            msg = f"unknown stream kind {self.kind!r} (one of {', '.join(KINDS)})"
            raise ValueError(msg)

    def __len__(self) -> int:
        return len(self.t_ns)


@dataclass(frozen=True)
class SynthRecording:
    """One simulated log file and what the manifest says about it."""

    name: str
    label: str
    streams: list[Stream]
    split: str | None = None
    group: str | None = None
    params: dict[str, float | str] = field(default_factory=dict)


def stamps(t0_ns: int, n: int, rate_hz: float) -> NDArray[np.int64]:
    """``n`` stamps from ``t0_ns`` at ``rate_hz``, rounded to whole ns."""
    return t0_ns + np.round(np.arange(n) * (1e9 / rate_hz)).astype(np.int64)
