"""ROS1 chunks read in bulk give rosbags' ``Reader.messages()`` sequence, message for message."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores, get_typestore

from terrainctl.io.logs.records import ChunkMessages
from terrainctl.io.logs.sources import Ros1Source
from terrainctl.stages.ingest import ingest

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "dataset" / "gravel"
STORE = get_typestore(Stores.ROS1_NOETIC)
WRENCH, STRING = "geometry_msgs/msg/WrenchStamped", "std_msgs/msg/String"


def wrench(i: int, stamp_ns: int) -> bytes:
    t = STORE.types
    vec = t["geometry_msgs/msg/Vector3"]
    msg = t[WRENCH](
        header=t["std_msgs/msg/Header"](
            seq=i, stamp=t["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9,
                                                          nanosec=stamp_ns % 10**9),
            frame_id="foot",
        ),
        wrench=t["geometry_msgs/msg/Wrench"](force=vec(x=float(i), y=-1.0, z=2.0),
                                             torque=vec(x=0.5, y=0.0, z=float(-i))),
    )  # fmt: skip
    return bytes(STORE.serialize_ros1(msg, WRENCH))


def interleaved_bag(path: Path, compression: str | None) -> Path:
    """Two WrenchStamped topics and a String topic, times out of order with ties, chunks of
    ~4 KB so that there are many and they overlap in time."""
    rng = np.random.default_rng(5)
    times = (1_700_000_000 * 10**9 + rng.integers(0, 40, 600) * 1_000_000).tolist()
    writer = Writer(path)
    if compression:
        writer.set_compression(Writer.CompressionFormat[compression])
    writer.chunk_threshold = 4096
    with writer:
        conns = [writer.add_connection("/ft/left", WRENCH, typestore=STORE),
                 writer.add_connection("/ft/right", WRENCH, typestore=STORE),
                 writer.add_connection("/note", STRING, typestore=STORE)]  # fmt: skip
        for i, t in enumerate(times):
            k = i % 3
            if k == 2:
                data = bytes(STORE.serialize_ros1(STORE.types[STRING](data=f"n{i}"), STRING))
            else:
                data = wrench(i, t)
            writer.write(conns[k], t, data)
    return path


def sequences(path: Path) -> tuple[list[tuple[object, ...]], list[tuple[object, ...]], bool]:
    bulk, per_message = Ros1Source(path), Ros1Source(path)
    items = list(bulk.items())
    fast = [(m.channel, m.log_time_ns, m.data, m.publish_time_ns, m.sequence)
            for item in items for m in ([item] if not isinstance(item, ChunkMessages)
                                         else item.expand())]  # fmt: skip
    slow = [(m.channel, m.log_time_ns, m.data, m.publish_time_ns, m.sequence)
            for m in per_message._rosbags_items()]  # type: ignore[union-attr]  # fmt: skip
    counts_equal = bulk.index_counts == per_message.index_counts
    return fast, slow, counts_equal and all(isinstance(i, ChunkMessages) for i in items)


@pytest.mark.parametrize("name", ["full_ros1.bag", "full_ros1_bz2.bag", "full_ros1_lz4.bag"])
def test_fixture_bags_same_messages_in_the_same_order(name: str) -> None:
    fast, slow, bulk_and_counts = sequences(FIXTURES / name)
    assert fast == slow and len(fast) == 69 and bulk_and_counts


@pytest.mark.parametrize("compression", [None, "BZ2", "LZ4"])
def test_overlapping_chunks_ties_and_several_connections(
    tmp_path: Path, compression: str | None
) -> None:
    bag = interleaved_bag(tmp_path / "x.bag", compression)
    fast, slow, bulk_and_counts = sequences(bag)
    assert fast == slow and len(fast) == 600 and bulk_and_counts
    times = [t for _, t, *_ in fast]
    assert times == sorted(times)


def test_ingest_of_the_bulk_path_equals_the_per_message_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    bag = interleaved_bag(tmp_path / "x.bag", "LZ4")
    ingest(bag, tmp_path / "bulk", force=True)
    from terrainctl.io.logs import ros1_chunks

    monkeypatch.setattr(ros1_chunks, "open_index", lambda reader: None)
    ingest(bag, tmp_path / "slow", force=True)
    tables = sorted(
        p.relative_to(tmp_path / "bulk") for p in (tmp_path / "bulk").rglob("*.parquet")
    )
    assert len(tables) >= 2
    for rel in tables:
        assert pq.read_table(tmp_path / "bulk" / rel).equals(pq.read_table(tmp_path / "slow" / rel))
    ft = pq.read_table(next((tmp_path / "bulk" / "ft").glob("*.parquet")))
    assert ft.num_rows == 400 and set(ft.column("frame_id").to_pylist()) == {"foot"}
