"""Canonical capture tables: their Arrow schemas, a streaming atomic writer, array access.

One Parquet file per (modality, recording): ``CAPTURES/<modality>/<recording_id>.parquet``;
the files of one modality read together as one table with
``pyarrow.dataset.dataset("CAPTURES/<modality>")``. Row groups are flushed as messages
arrive, so memory stays bounded whatever the log size; a file appears under its final name
only when complete.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from terrainctl import __version__
from terrainctl.errors import MessageError, OutputError

F64 = pa.float64()
F64_LIST = pa.list_(pa.float64())

KEY_FIELDS = [
    pa.field("recording_id", pa.string(), nullable=False),
    pa.field("label", pa.string()),
    pa.field("split", pa.string()),
    pa.field("group", pa.string()),
    pa.field("topic", pa.string(), nullable=False),
    pa.field("t_ns", pa.int64(), nullable=False),
    pa.field("log_time_ns", pa.int64(), nullable=False),
    pa.field("frame_id", pa.string()),
]

MODALITY_FIELDS: dict[str, list[pa.Field]] = {
    "ft": [pa.field(n, F64) for n in ("fx", "fy", "fz", "tx", "ty", "tz")],
    "imu": [pa.field(n, F64) for n in ("qx", "qy", "qz", "qw", "gx", "gy", "gz", "ax", "ay", "az")]
    + [
        pa.field(n, F64_LIST)
        for n in ("orientation_cov", "angular_velocity_cov", "linear_acceleration_cov")
    ],
    "joints": [
        pa.field("name", pa.list_(pa.string())),
        pa.field("position", F64_LIST),
        pa.field("velocity", F64_LIST),
        pa.field("effort", F64_LIST),
    ],
    "depth": [
        pa.field("height", pa.int32()),
        pa.field("width", pa.int32()),
        pa.field("depth", pa.large_binary()),
        pa.field("depth_dtype", pa.string()),
        pa.field("depth_scale", pa.float64()),
        pa.field("confidence", pa.large_binary()),
        pa.field("confidence_dtype", pa.string()),
        pa.field("source_encoding", pa.string()),
    ],
    "cloud": [
        pa.field("n_points", pa.int32()),
        pa.field("n_dropped", pa.int32()),
        pa.field("points", pa.large_binary()),
        pa.field("source_height", pa.int32()),
        pa.field("source_width", pa.int32()),
    ],
    "rgb": [
        pa.field("height", pa.int32()),
        pa.field("width", pa.int32()),
        pa.field("rgb", pa.large_binary()),
        pa.field("source_encoding", pa.string()),
    ],
    "gait": [
        pa.field("event", pa.string()),
        pa.field("index", pa.int64()),
        pa.field("leg", pa.int32()),
    ],
    "camera_info": [
        pa.field("height", pa.int32()),
        pa.field("width", pa.int32()),
        pa.field("distortion_model", pa.string()),
        pa.field("d", F64_LIST),
        pa.field("k", F64_LIST),
        pa.field("r", F64_LIST),
        pa.field("p", F64_LIST),
    ],
}
MODALITIES = tuple(MODALITY_FIELDS)

# How to turn a binary column back into an array: (dtype, shape as column names / ints).
ARRAY_COLUMNS: dict[str, dict[str, tuple[str, tuple[str | int, ...]]]] = {
    # depth as the sensor sent it: dtype in the row's depth_dtype column ("<u2" millimetres,
    # 0 = no return; "<f4" metres, NaN = invalid), metres per unit in depth_scale
    "depth": {"depth": ("depth_dtype", ("height", "width"))},
    "cloud": {"points": ("<f4", ("n_points", 3))},
    "rgb": {"rgb": ("|u1", ("height", "width", 3))},
}


def modality_schema(modality: str) -> pa.Schema:
    """Arrow schema of a modality's capture table, with its layout in the metadata."""
    meta = {
        "terrainctl.modality": modality,
        "terrainctl.version": __version__,
        "terrainctl.arrays": json.dumps(ARRAY_COLUMNS.get(modality, {})),
        "terrainctl.units": json.dumps(
            {
                "t_ns": "ns",
                "fx": "N",
                "tx": "N m",
                "ax": "m/s^2",
                "gx": "rad/s",
                "depth": "depth_scale m",
            }
        ),
    }
    return pa.schema(KEY_FIELDS + MODALITY_FIELDS[modality], metadata=meta)


def stored_array(row: dict[str, Any], column: str, modality: str) -> NDArray[Any]:
    """The numpy array stored in ``row[column]`` of a ``modality`` table, as stored."""
    dtype, shape = ARRAY_COLUMNS[modality][column]
    if column == "confidence":
        dtype, shape = row["confidence_dtype"], ("height", "width")
    if dtype == "depth_dtype":  # in the row; tables written before it held float32 metres
        dtype = row.get("depth_dtype") or "<f4"
    dims = tuple(int(row[d]) if isinstance(d, str) else d for d in shape)
    return np.frombuffer(row[column], dtype=np.dtype(dtype)).reshape(dims)


def row_array(row: dict[str, Any], column: str, modality: str) -> NDArray[Any]:
    """The array of ``row[column]``; depth frames as float32 metres, NaN where invalid.

    Depth is stored as the sensor sent it (16UC1 millimetres: half the bytes of float32
    metres) and converted here the way ingest converted it before: ``mm * float32(scale)``.
    """
    stored = stored_array(row, column, modality)
    if modality != "depth" or column != "depth" or stored.dtype == np.float32:
        return stored
    metres = stored.astype(np.float32) * np.float32(row["depth_scale"])
    metres[stored == 0] = np.nan
    return metres


def confidence_array(row: dict[str, Any]) -> NDArray[Any] | None:
    """The confidence map of a depth row, or None when the frame had none."""
    if row.get("confidence") is None:
        return None
    return np.frombuffer(row["confidence"], dtype=np.dtype(row["confidence_dtype"])).reshape(
        int(row["height"]), int(row["width"])
    )


def writer_options(schema: pa.Schema) -> dict[str, Any]:
    """Parquet options: zstd, except raw pixel/point payloads; dictionaries for strings only.

    Measured on this project's benchmarks: dictionary-encoding float columns halves the
    write speed of a 200,000-row ft table; zstd on float32 depth frames makes image
    ingest ~5x slower for a 1.7x smaller file. Payloads are therefore stored uncompressed.
    """
    strings = [f.name for f in schema if pa.types.is_string(f.type)]
    payloads = {f.name for f in schema if pa.types.is_large_binary(f.type)}
    codecs = {f.name: "none" if f.name in payloads else "zstd" for f in schema}
    levels = {f.name: 1 for f in schema if f.name not in payloads}
    return {"compression": codecs, "compression_level": levels, "use_dictionary": strings}


def atomic_path(final: Path, tag: str = "") -> Path:
    """The temporary sibling a file is written to before being renamed to ``final``.

    Temporary siblings of ``final`` that a killed run (a dead pid) left are removed here.
    ``tag`` (``.<task>``) keeps the temporary files of two tasks of one process apart.
    """
    from terrainctl.io.output_lock import remove_stale_siblings

    remove_stale_siblings(final)
    return final.with_name(f".{final.name}{tag}.tmp-{os.getpid()}")


class TableWriter:
    """Streams rows of one modality into ``final`` (temp file + rename on :meth:`commit`).

    ``constants`` are the recording columns every row shares (recording_id, label, split,
    group). Row groups are flushed every ``rows_per_group`` rows or ``max_bytes`` of
    buffered binary payload.
    """

    def __init__(
        self,
        final: Path,
        modality: str,
        constants: dict[str, str | None],
        *,
        rows_per_group: int = 65_536,
        max_bytes: int = 32 * 2**20,
        tag: str = "",
    ) -> None:
        self.final = final
        self.schema = modality_schema(modality)
        self.constants = constants
        self.rows_per_group = rows_per_group
        self.max_bytes = max_bytes
        self.rows = 0
        self._tmp = atomic_path(final, tag)
        self._columns: dict[str, list[Any]] = {n: [] for n in self.schema.names}
        self._own = [n for n in self.schema.names if n not in constants]
        self._buffered = self._bytes = 0
        self._writer: pq.ParquetWriter | None = None

    def add(self, row: dict[str, Any]) -> None:
        """Append one row (every non-constant column must be present)."""
        columns = self._columns
        for name in self._own:
            value = row[name]
            if isinstance(value, np.ndarray):
                self._bytes += value.nbytes
            columns[name].append(value)
        self._buffered += 1
        if self._buffered >= self.rows_per_group or self._bytes >= self.max_bytes:
            self.flush()

    def add_columns(self, columns: dict[str, Any], n: int) -> None:
        """Append ``n`` rows given as whole columns (numpy arrays or lists)."""
        if self._buffered:
            self.flush()
        try:
            arrays = []
            for field in self.schema:
                if field.name in self.constants:
                    arrays.append(_constant(self.constants[field.name], field.type, n))
                else:
                    arrays.append(_column_array(columns[field.name], field.type))
            table = pa.Table.from_arrays(arrays, schema=self.schema)
        except (pa.ArrowException, OverflowError, TypeError, ValueError) as err:
            msg = f"a column does not convert to its table type ({type(err).__name__}: {err})"
            raise MessageError(msg) from None
        self._write(table)
        self.rows += n

    def flush(self) -> None:
        """Write the buffered rows as one row group."""
        n = self._buffered
        if not n:
            return
        arrays = []
        for field in self.schema:
            if field.name in self.constants:
                arrays.append(_constant(self.constants[field.name], field.type, n))
            elif pa.types.is_large_binary(field.type):
                arrays.append(_payload_array(self._columns[field.name]))
            else:
                arrays.append(self._checked(field))
        self._write(pa.Table.from_arrays(arrays, schema=self.schema))
        self.rows += n
        self._columns = {name: [] for name in self.schema.names}
        self._buffered = self._bytes = 0

    def _checked(self, field: pa.Field) -> pa.Array:
        """The buffered values of ``field`` as an Arrow array; a value that does not fit the
        column is a MessageError naming the topic, the log time and the column."""
        values = self._columns[field.name]
        try:
            return arrow_from_python(values, field.type)
        except (pa.ArrowException, OverflowError, TypeError, ValueError):
            pass
        for i, value in enumerate(values):
            try:
                pa.array([value], field.type)
            except (pa.ArrowException, OverflowError, TypeError, ValueError):
                topic, t = self._columns["topic"][i], self._columns["log_time_ns"][i]
                shown = repr(value)[:40]
                msg = (
                    f"topic {topic}, message at log time {t} ns: column {field.name!r} cannot "
                    f"hold {shown} ({type(value).__name__}); expected {field.type}"
                )
                raise MessageError(msg) from None
        raise MessageError(f"column {field.name!r}: values do not convert to {field.type}")

    def _write(self, table: pa.Table) -> None:
        try:
            if self._writer is None:
                self.final.parent.mkdir(parents=True, exist_ok=True)
                self._writer = pq.ParquetWriter(
                    self._tmp, self.schema, **writer_options(self.schema)
                )
            self._writer.write_table(table, row_group_size=max(len(table), 1))
        except OSError as err:
            raise _output_error(self.final, err) from None

    def close(self) -> None:
        """Flush and close the temporary file (the step that needs disk space)."""
        self.flush()
        if self._writer is None:
            self._write(self.schema.empty_table())
        assert self._writer is not None
        try:
            self._writer.close()
        except OSError as err:
            raise _output_error(self.final, err) from None

    @property
    def temporary(self) -> Path:
        """The file rows are written to until :meth:`publish`."""
        return self._tmp

    def publish(self) -> None:
        """Move the closed temporary file to its final name (a rename: atomic)."""
        try:
            os.replace(self._tmp, self.final)
        except OSError as err:
            raise _output_error(self.final, err) from None

    def commit(self) -> None:
        """Flush, close and move the file to its final name."""
        self.close()
        self.publish()

    def abort(self) -> None:
        """Close and delete the temporary file; nothing appears under the final name."""
        if self._writer is not None:
            with contextlib.suppress(OSError):  # a full disk: the file is deleted anyway
                self._writer.close()
        self._tmp.unlink(missing_ok=True)


def _output_error(final: Path, err: OSError) -> OutputError:
    import re

    found = re.search(r"errno (\d+)", str(err))  # pyarrow's OSErrors carry it in the text
    errno = err.errno or (int(found.group(1)) if found else None)
    reason = os.strerror(errno) if errno else (err.strerror or type(err).__name__)
    return OutputError(
        f"{final}: cannot be written ({reason}); free space or choose another output"
    )


# Arrow types built straight from numpy buffers. pa.array / pa.scalar import pandas when it
# is installed (0.3-0.7 s), which an ingest of fixed-layout messages never needs.
_NUMPY_OF: dict[pa.DataType, np.dtype[Any]] = {
    t: np.dtype(d)
    for t, d in (
        (pa.float64(), "<f8"), (pa.float32(), "<f4"), (pa.int64(), "<i8"), (pa.int32(), "<i4"),
        (pa.int16(), "<i2"), (pa.int8(), "i1"), (pa.uint64(), "<u8"), (pa.uint32(), "<u4"),
        (pa.uint16(), "<u2"), (pa.uint8(), "u1"),
    )
}  # fmt: skip


def _from_numpy(values: NDArray[Any], typ: pa.DataType) -> pa.Array:
    """1-D numpy column of Arrow type ``typ`` without a copy through Python objects."""
    data = np.ascontiguousarray(values, dtype=_NUMPY_OF[typ])
    return pa.Array.from_buffers(typ, len(data), [None, pa.py_buffer(data)])


def _from_strings(values: list[str]) -> pa.Array:
    """string column from a list of str (all str, no None)."""
    encoded = [v.encode() for v in values]
    offsets = np.zeros(len(encoded) + 1, dtype=np.int64)
    np.cumsum(np.fromiter(map(len, encoded), np.int64, len(encoded)), out=offsets[1:])
    if offsets[-1] >= 2**31:
        return pa.array(values, pa.string())
    buffers = [None, pa.py_buffer(offsets.astype(np.int32)), pa.py_buffer(b"".join(encoded))]
    return pa.Array.from_buffers(pa.string(), len(encoded), buffers)


def _constant(value: Any, typ: pa.DataType, n: int) -> pa.Array:
    """A column of ``n`` copies of ``value``."""
    if value is None:
        return pa.nulls(n, typ)
    if isinstance(value, str) and typ == pa.string() and n * len(value.encode()) < 2**31:
        size = len(value.encode())
        offsets = np.arange(n + 1, dtype=np.int32) * np.int32(size)
        data = pa.py_buffer(value.encode() * n)
        return pa.Array.from_buffers(typ, n, [None, pa.py_buffer(offsets), data])
    if typ in _NUMPY_OF and isinstance(value, int | float) and not isinstance(value, bool):
        with contextlib.suppress(OverflowError, ValueError):
            full = np.full(n, value, dtype=_NUMPY_OF[typ])
            if full.size == 0 or full[0] == value:
                return _from_numpy(full, typ)
    return pa.repeat(pa.scalar(value, typ), n)


def _payload_array(values: list[Any]) -> pa.Array:
    """large_binary column from numpy arrays (or None) with one copy: concatenated bytes."""
    sizes = np.fromiter((0 if v is None else v.nbytes for v in values), np.int64, len(values))
    offsets = np.zeros(len(values) + 1, dtype=np.int64)
    np.cumsum(sizes, out=offsets[1:])
    present = [np.ascontiguousarray(v).reshape(-1).view(np.uint8) for v in values if v is not None]
    data = np.concatenate(present) if present else np.zeros(0, dtype=np.uint8)
    validity = None
    if len(present) < len(values):
        mask = np.fromiter((v is not None for v in values), bool, len(values))
        validity = pa.array(mask).buffers()[1]
    return pa.LargeBinaryArray.from_buffers(
        pa.large_binary(), len(values), [validity, pa.py_buffer(offsets), pa.py_buffer(data)],
        null_count=len(values) - len(present),
    )  # fmt: skip


class Repeated(NamedTuple):
    """A column of ``n`` copies of one string (a topic, a frame_id) without a Python list."""

    value: str
    n: int

    def tolist(self) -> list[str]:
        return [self.value] * self.n


def _column_array(values: Any, typ: pa.DataType) -> pa.Array | pa.ChunkedArray:
    """Arrow array from a list, numpy or :class:`Repeated` column; a 2-D array fills a list
    column row by row."""
    if isinstance(values, pa.Array | pa.ChunkedArray):
        return values
    if isinstance(values, Repeated):
        if typ == pa.string() and type(values.value) is str and values.n:
            return _constant(values.value, typ, values.n)
        values = values.tolist()
    if isinstance(values, np.ndarray) and values.ndim == 2:
        offsets = np.arange(0, values.size + 1, max(values.shape[1], 1), dtype=np.int32)
        flat = _from_numpy(values.ravel(), pa.float64())
        return pa.ListArray.from_arrays(_from_numpy(offsets, pa.int32()), flat)
    if isinstance(values, np.ndarray) and values.ndim == 1 and typ in _NUMPY_OF:
        kind = values.dtype.kind
        if (
            kind == "f"
            and _NUMPY_OF[typ].kind == "f"
            and values.itemsize <= _NUMPY_OF[typ].itemsize
        ):
            return _from_numpy(values, typ)
        if (
            kind in "iu"
            and _NUMPY_OF[typ].kind in "iu"
            and np.can_cast(values.dtype, _NUMPY_OF[typ])
        ):
            return _from_numpy(values, typ)
    if typ == pa.string() and isinstance(values, list) and values:
        distinct = _distinct(values)
        if distinct is not None and all(type(v) is str for v in distinct):
            if len(distinct) == 1:  # a topic or frame_id column: one string n times
                return _constant(values[0], typ, len(values))
            return _from_strings(values)
    return pa.array(values, typ)


def _distinct(values: list[Any]) -> set[Any] | None:
    """The distinct values of ``values`` (None when one is unhashable)."""
    try:
        return set(values)
    except TypeError:
        return None


def write_bytes_atomic(data: bytes, final: Path) -> None:
    """Write ``data`` to ``final`` via a temporary file and rename (model files, cards, PNGs)."""
    tmp = atomic_path(final)
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_bytes(data)
        os.replace(tmp, final)
    except OSError as err:
        _unlink_quietly(tmp)
        raise _output_error(final, err) from None


def write_table_atomic(table: pa.Table, final: Path) -> None:
    """Write a whole table to ``final`` via a temporary file and rename."""
    tmp = atomic_path(final)
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, tmp, **writer_options(table.schema))
        os.replace(tmp, final)
    except OSError as err:
        _unlink_quietly(tmp)
        raise _output_error(final, err) from None


def _unlink_quietly(path: Path) -> None:
    with contextlib.suppress(OSError):  # a read-only directory: the file was never made
        path.unlink(missing_ok=True)


def _validity(values: list[Any]) -> tuple[pa.Buffer | None, int]:
    """Arrow validity bitmap of ``values`` (None = null) and the null count."""
    mask = np.fromiter((v is not None for v in values), dtype=bool, count=len(values))
    nulls = len(values) - int(mask.sum())
    if not nulls:
        return None, 0
    return pa.py_buffer(np.packbits(mask, bitorder="little")), nulls


def arrow_from_python(values: list[Any], typ: pa.DataType) -> pa.Array:
    """Arrow array of ``typ`` from Python values (None = null) through numpy buffers.

    For strings, integers, floats and lists / structs / maps of them: ``pa.array`` on
    Python objects imports pandas when it is installed (0.3-0.7 s of start-up per run).
    Any other type goes through ``pa.array``.
    """
    n = len(values)
    valid, nulls = _validity(values)
    if typ == pa.string() and all(v is None or type(v) is str for v in values):
        encoded = [b"" if v is None else v.encode() for v in values]
        offsets = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.fromiter(map(len, encoded), np.int64, n), out=offsets[1:])
        if offsets[-1] < 2**31:
            data = [valid, pa.py_buffer(offsets.astype(np.int32)), pa.py_buffer(b"".join(encoded))]
            return pa.Array.from_buffers(typ, n, data, null_count=nulls)
    elif typ in _NUMPY_OF:
        dtype = _NUMPY_OF[typ]
        filled = [(0 if v is None else v) for v in values]
        if dtype.kind == "f":  # Python floats, or ints a float64 holds exactly
            plain = all(type(v) is float or (type(v) is int and abs(v) <= 2**53) for v in filled)
        else:  # Python ints only: no bools, numpy scalars or str
            plain = all(type(v) is int for v in filled)
        if plain:
            with contextlib.suppress(OverflowError, TypeError, ValueError):
                data_arr = np.array(filled, dtype=dtype)
                buffers = [valid, pa.py_buffer(data_arr)]
                return pa.Array.from_buffers(typ, n, buffers, null_count=nulls)
    elif pa.types.is_list(typ) or pa.types.is_map(typ):
        items = [() if v is None else v for v in values]
        offsets = np.zeros(n + 1, dtype=np.int32)
        np.cumsum(np.fromiter(map(len, items), np.int64, n), out=offsets[1:])
        flat = [x for item in items for x in item]
        mask = None if not nulls else pa.array(np.fromiter((v is None for v in values), bool, n))
        if pa.types.is_map(typ):
            keys = arrow_from_python([k for k, _ in flat], typ.key_type)
            vals = arrow_from_python([v for _, v in flat], typ.item_type)
            return pa.MapArray.from_arrays(_from_numpy(offsets, pa.int32()), keys, vals,
                                           type=typ, mask=mask)  # fmt: skip
        child = arrow_from_python(flat, typ.value_type)
        return pa.ListArray.from_arrays(_from_numpy(offsets, pa.int32()), child, type=typ,
                                        mask=mask)  # fmt: skip
    elif pa.types.is_struct(typ) and not nulls:
        children = [arrow_from_python([v.get(f.name) for v in values], f.type) for f in typ]
        return pa.StructArray.from_arrays(children, fields=list(typ))
    return pa.array(values, typ)


def table_from_pylist(rows: list[dict[str, Any]], schema: pa.Schema) -> pa.Table:
    """``pa.Table.from_pylist(rows, schema=schema)`` without importing pandas."""
    columns = [arrow_from_python([r.get(f.name) for r in rows], f.type) for f in schema]
    return pa.Table.from_arrays(columns, schema=schema)
