"""sensor_msgs/PointCloud2 of any field layout → N×3 float32 points.

The fields are read through a numpy structured dtype built from the message's own
``fields`` (offsets, datatypes, ``is_bigendian``) with ``itemsize = point_step``, so
padding inside a point is skipped; rows are cut at ``row_step`` so padding after a row is
skipped too. Points with any non-finite coordinate (``is_dense = False`` clouds mark
missing returns with NaN) are dropped and counted.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrainctl.errors import MessageError
from terrainctl.io.logs.messages import integer

# sensor_msgs/PointField datatype → numpy kind
POINTFIELD_TYPES: dict[int, str] = {
    1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8",
}  # fmt: skip


def cloud_points(msg: Any) -> tuple[NDArray[np.float32], int]:
    """Return (finite points N×3 float32 in row-major order, number of points dropped)."""
    fields = {str(f.name): f for f in msg.fields}
    missing = [axis for axis in "xyz" if axis not in fields]
    if missing:
        have = ", ".join(fields) or "none"
        msg_ = f"PointCloud2 has no {'/'.join(missing)} field (fields: {have})"
        raise MessageError(msg_)
    step = integer(msg.point_step, "point_step", 0, 2**31 - 1)
    row_step = integer(msg.row_step, "row_step", 0, 2**31 - 1)
    height = integer(msg.height, "height", 0, 2**31 - 1)
    width = integer(msg.width, "width", 0, 2**31 - 1)
    order = ">" if msg.is_bigendian else "<"
    names: list[str] = []
    formats: list[str] = []
    offsets: list[int] = []
    for axis in "xyz":
        field = fields[axis]
        kind = POINTFIELD_TYPES.get(integer(field.datatype, f"fields.{axis}.datatype", 0, 255))
        if kind is None:
            msg_ = f"PointCloud2 field {axis!r} has unknown datatype {field.datatype}"
            raise MessageError(msg_)
        size = np.dtype(kind).itemsize
        offset = integer(field.offset, f"fields.{axis}.offset", 0, 2**31 - 1)
        if offset + size > step:
            msg_ = (
                f"PointCloud2 field {axis!r} (offset {field.offset}, {size} bytes) lies "
                f"outside point_step {step}"
            )
            raise MessageError(msg_)
        names.append(axis)
        formats.append(order + kind)
        offsets.append(offset)
    if row_step < width * step:
        msg_ = (
            f"PointCloud2 row_step {row_step} is smaller than width x point_step = {width * step}"
        )
        raise MessageError(msg_)
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if data.size != height * row_step:
        msg_ = (
            f"PointCloud2 data has {data.size} bytes but height x row_step = "
            f"{height} x {row_step} = {height * row_step}"
        )
        raise MessageError(msg_)
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": step})
    rows = np.ascontiguousarray(data.reshape(height, row_step)[:, : width * step])
    structured = rows.reshape(-1).view(dtype)
    points = np.stack([structured[a].astype(np.float32) for a in "xyz"], axis=1)
    finite = np.isfinite(points).all(axis=1)
    return np.ascontiguousarray(points[finite]), int((~finite).sum())
