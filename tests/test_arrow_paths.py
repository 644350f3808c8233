"""Arrow columns built from numpy buffers (no pandas import) equal pyarrow's own conversion;
depth stored as uint16 mm reads back as the same metres."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from terrainctl.io.tables import _column_array, _constant, table_from_pylist
from terrainctl.stages.ingest import RECORDINGS_SCHEMA, ingest

from .bags import STORE, wrench, write_bag

WRENCH = "geometry_msgs/msg/WrenchStamped"

ROWS = [
    {"recording_id": "a1", "source": "x/é.bag", "sha256": "00", "format": "ros1", "label": None,
     "split": "train", "group": "g", "start_s": None, "end_s": 2.5, "params": "{}",
     "topics": [{"topic": "/ft", "msgtype": "geometry_msgs/msg/WrenchStamped",
                 "modality": "ft", "count": 3, "in_range": 2, "index_count": None}],
     "tables": [("ft", 2)], "n_messages": 3, "t_start_ns": -(2**62), "t_end_ns": 2**62,
     "duration_s": 1e-9, "warnings": ["w1", "w2"], "error": None},
    {"recording_id": "b2", "source": "", "sha256": "", "format": "mcap", "label": "sand",
     "split": None, "group": "", "start_s": 0.0, "end_s": None, "params": "",
     "topics": [], "tables": [], "n_messages": 0, "t_start_ns": None, "t_end_ns": None,
     "duration_s": None, "warnings": [], "error": "bad file"},
]  # fmt: skip


def test_recordings_table_equals_from_pylist() -> None:
    got = table_from_pylist(ROWS, RECORDINGS_SCHEMA)
    want = pa.Table.from_pylist(ROWS, schema=RECORDINGS_SCHEMA)
    assert got.equals(want, check_metadata=True)
    assert got.to_pylist() == want.to_pylist()
    empty = table_from_pylist([], RECORDINGS_SCHEMA)
    assert empty.equals(pa.Table.from_pylist([], schema=RECORDINGS_SCHEMA))


@pytest.mark.parametrize(
    ("values", "typ"),
    [
        (np.array([1.5, np.nan, -0.0]), pa.float64()),
        (np.array([1.5, 2.25], dtype=np.float32), pa.float64()),
        (np.array([3, -4], dtype=np.int32), pa.int64()),
        (np.array([7, 9], dtype=np.uint16), pa.uint16()),
        (np.arange(6.0).reshape(3, 2), pa.list_(pa.float64())),
        (["foot", "", "ü"], pa.string()),
        (["a", None], pa.string()),
        ([1, None, 3], pa.int64()),
    ],
)
def test_columns_equal_pa_array(values: object, typ: pa.DataType) -> None:
    got = _column_array(values, typ)
    want = pa.array(values.tolist() if isinstance(values, np.ndarray) else values, typ)
    assert got.type == want.type and got.null_count == want.null_count
    assert repr(got.to_pylist()) == repr(want.to_pylist())  # repr: NaN and -0.0 compare too


@pytest.mark.parametrize(
    ("value", "typ"),
    [("rec-1", pa.string()), ("", pa.string()), (None, pa.string()), (5, pa.int64()),
     (2.5, pa.float64()), (True, pa.bool_())],
)  # fmt: skip
def test_constants_equal_pa_repeat(value: object, typ: pa.DataType) -> None:
    for n in (0, 1, 5):
        assert _constant(value, typ, n).equals(pa.repeat(pa.scalar(value, typ), n))


def test_a_fixed_layout_ingest_does_not_import_pandas(tmp_path: Path) -> None:
    # pandas, jsonschema, cv2, open3d, sklearn: none is needed to ingest WrenchStamped
    log = write_bag(tmp_path / "ft.mcap", [("/ft", WRENCH, wrench(i)) for i in range(50)])
    code = (
        "import sys; from pathlib import Path; from terrainctl.stages.ingest import ingest; "
        f"ingest(Path({str(log)!r}), Path({str(tmp_path / 'c')!r}), force=True); "
        f"ingest(Path({str(log)!r}), Path({str(tmp_path / 'c')!r}), force=True); "
        "print(sorted(m for m in ('pandas', 'jsonschema', 'cv2', 'open3d', 'sklearn', "
        "'pyarrow.dataset') if m in sys.modules))"
    )  # the second ingest reads the first one's recordings.parquet
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    table = pq.read_table(next((tmp_path / "c" / "ft").glob("*.parquet")))
    assert table.column("fx").to_pylist() == [float(i) for i in range(50)]
    assert set(table.column("frame_id").to_pylist()) == {"f"}


def test_depth_is_stored_as_uint16_mm_and_read_back_as_the_same_metres(tmp_path: Path) -> None:
    from terrainctl.features.depth import confidence_filter_frames, quadtree_features
    from terrainctl.io.capture_reader import read_recording, read_recordings
    from terrainctl.io.logs.messages import depth_metres

    from .bags import image

    rng = np.random.default_rng(3)
    mm = [rng.integers(0, 3000, (48, 64), dtype=np.uint16) for _ in range(4)]
    mm[0][:5, :5] = 0  # no return
    conf = [rng.integers(0, 900, (48, 64), dtype=np.uint16) for _ in range(4)]
    msgs = []
    for k in range(4):
        for topic, pixels in (("/depth", mm[k]), ("/confidence", conf[k])):
            data = pixels.astype("<u2").tobytes()
            msgs.append((topic, "sensor_msgs/msg/Image", image(k, height=48, width=64, data=data)))
    log = write_bag(tmp_path / "d.mcap", msgs)
    ingest(log, tmp_path / "c", force=True)
    (table,) = (tmp_path / "c" / "depth").glob("*.parquet")
    stored = pq.read_table(table)
    assert set(stored.column("depth_dtype").to_pylist()) == {"<u2"}
    assert set(stored.column("depth_scale").to_pylist()) == {0.001}
    assert [len(b) for b in stored.column("depth").to_pylist()] == [48 * 64 * 2] * 4
    (row,) = read_recordings(tmp_path / "c")
    frames = read_recording(tmp_path / "c", row, ("depth",)).frames["depth"]
    # the float32 metres ingest stored before: uint16 mm * float32(0.001), NaN where 0
    before = [depth_metres(STORE.deserialize_cdr(STORE.serialize_cdr(m, t), t))
              for _, t, m in msgs[::2]]  # fmt: skip
    for got, want in zip(frames.data, before, strict=True):
        np.testing.assert_array_equal(got, want)
    depth, c = np.stack(frames.data), np.stack(frames.confidence).astype(np.float32)
    feats = quadtree_features(confidence_filter_frames(depth, c)[0], level=3)
    want_feats = quadtree_features(confidence_filter_frames(np.stack(before), c)[0], level=3)
    assert np.array_equal(feats, want_feats)


def test_depth_rows_of_tables_written_before_depth_dtype_read_as_float32_metres() -> None:
    from terrainctl.io.tables import row_array

    metres = np.array([[0.5, np.nan], [1.25, 3.0]], dtype="<f4")
    old = {"height": 2, "width": 2, "depth": metres.tobytes()}  # no depth_dtype / depth_scale
    got = row_array(old, "depth", "depth")
    assert got.dtype == np.float32 and repr(got.tolist()) == repr(metres.tolist())
    new = {"height": 1, "width": 2, "depth": np.array([[0, 1500]], "<u2").tobytes(),
           "depth_dtype": "<u2", "depth_scale": 0.001}  # fmt: skip
    want = np.array([[np.nan, np.float32(1500) * np.float32(0.001)]], dtype=np.float32)
    np.testing.assert_array_equal(row_array(new, "depth", "depth"), want)
