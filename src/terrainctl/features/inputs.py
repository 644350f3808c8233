"""What extractors receive: one recording's captures as plain numpy containers.

:mod:`terrainctl.io.capture_reader` builds these from the canonical Parquet tables; the
extractors never see Arrow, Parquet or ROS.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Signal:
    """A multichannel signal: stamps (N,) int64 ns, values (N, C), channel names (C)."""

    t_ns: NDArray[np.int64]
    values: NDArray[np.float64]
    channels: list[str]


@dataclass(frozen=True)
class Events:
    """Gait events: stamps (E,) int64 ns, event names, step/cycle index, leg."""

    t_ns: NDArray[np.int64]
    event: list[str]
    index: NDArray[np.int64]
    leg: NDArray[np.int64]


@dataclass(frozen=True)
class Frames:
    """Images: stamps (F,), pixel arrays, optional confidence maps (one per frame or None)."""

    t_ns: NDArray[np.int64]
    data: list[NDArray[Any]]
    confidence: list[NDArray[Any] | None] = field(default_factory=list)


@dataclass(frozen=True)
class Clouds:
    """Point clouds: stamps (P,), one (M_i, 3) float32 array of metres each."""

    t_ns: NDArray[np.int64]
    points: list[NDArray[np.float32]]


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics from CameraInfo: fx, fy, cx, cy in pixels."""

    fx: float
    fy: float
    cx: float
    cy: float


@dataclass(frozen=True)
class RecordingData:
    """Everything an extractor may need of one recording (absent modalities are None)."""

    recording_id: str
    t_start_ns: int
    t_end_ns: int
    signals: dict[str, Signal] = field(default_factory=dict)  # ft, imu, joints
    events: Events | None = None
    frames: dict[str, Frames] = field(default_factory=dict)  # depth, rgb
    clouds: Clouds | None = None
    intrinsics: Intrinsics | None = None
