"""Ingest third-party ROS logs (../shared/realbags) and compare with what other readers saw.

The corpus is not part of this repository: every test here is marked ``realbags`` and skips
with a visible reason when the folder is absent. Set ``TERRAINCTL_REALBAGS`` to point at it
elsewhere.

Ground truth comes from the corpus itself:

* ``INVENTORY.txt``: per file or bag directory, the topics and message counts that
  rosbags 0.11.9 and mcap 1.6.0 read (see :func:`parse_inventory` for how it is read);
* ``mcap-conformance/TenMessages/*.json``: the upstream conformance suite's expected records.
"""

from __future__ import annotations

import json
import os
import re
import sqlite3
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from terrainctl.errors import TerrainctlError
from terrainctl.io.logs.sources import open_source
from terrainctl.stages.ingest import RECORDINGS_FILE, ingest

pytestmark = pytest.mark.realbags

REALBAGS = Path(
    os.environ.get("TERRAINCTL_REALBAGS")
    or Path(__file__).resolve().parents[1].parent / "shared" / "realbags"
)
INVENTORY = REALBAGS / "INVENTORY.txt"
CONFORMANCE = REALBAGS / "mcap-conformance"

IMAGE_TOPIC = "/test/sensor_msgs/image"
TALKER_DIRS = (
    "ros2-rosbag2/rosbag2_py/test/resources/mcap/talker",
    "ros2-rosbag2/rosbag2_py/test/resources/sqlite3/talker",
)
MALFORMED_IMAGE_LOGS = (
    "rosbags-rs/test_bag_sqlite3",
    "rosbags-rs/test_bag_sqlite3/test_bag_sqlite3.db3",
    "rosbags-rs/test_bag_mcap",
    "rosbags-rs/test_bag_mcap/test_bag_mcap.mcap",
)
# Damaged copies: ROS1 uncompressed and lz4-chunked, sqlite3, MCAP zstd-chunked and plain.
DAMAGE_SOURCES = (
    "rosbag-js/example.bag",
    "rosbag-js/example-lz4.bag",
    "ros2-rosbag2/rosbag2_py/test/resources/sqlite3/talker/talker.db3",
    "ros2-rosbag2/rosbag2_cpp/test/rosbag2_cpp/bags/topics_and_services.db3",
    "ros2-rosbag2/rosbag2_py/test/resources/mcap/talker/talker.mcap",
    "ros2-rosbag2/rosbag2_tests/resources/mcap/cdr_test/cdr_test_0.mcap",
)
MISSING = "realbags-missing"  # the one parameter id used when the corpus is absent


# --------------------------------------------------------------------------- inventory


@dataclass
class _Entry:
    """One INVENTORY.txt block while it is parsed."""

    path: str
    is_dir: bool
    mcap: dict[str, int] | None = None  # the `MCAP ...` sub-block's topic lines
    rosbags: dict[str, int] | None = None  # the `rosbags: ...` sub-block's topic lines
    rosbags_total: int | None = None  # its msgs(index/metadata)=N
    mismatch: bool = False  # rosbags yielded fewer than the metadata claims
    errors: list[str] = field(default_factory=list)


_HEADER = re.compile(r"^(?P<path>\S.*?)  \((?P<size>\d+) bytes\)(?P<dir> \[rosbag2 dir\])?$")
_TOPIC = re.compile(r"^    (?P<topic>\S+)  \[(?P<type>[^\]]+)\]  x(?P<count>\d+)$")
_ROSBAGS = re.compile(
    r"^  rosbags: msgs\(index/metadata\)=(?P<total>\d+) yielded=(?P<yielded>\d+) .*?"
    r"(?P<mismatch><-- MISMATCH: messages silently dropped)?$"
)


def _blocks(text: str) -> list[_Entry]:
    """Split INVENTORY.txt into entries; any line of an unknown shape is an error."""
    entries: list[_Entry] = []
    block: dict[str, int] | None = None  # the sub-block topic lines currently go to
    for number, line in enumerate(text.splitlines(), 1):
        where = f"INVENTORY.txt:{number}: {line!r}"
        if not line.strip():
            block = None
        elif header := _HEADER.match(line):
            entries.append(_Entry(header["path"], header["dir"] is not None))
            block = None
        elif not entries:
            raise ValueError(f"{where}: sub-block before the first entry")
        elif line.startswith("  MCAP "):
            block = entries[-1].mcap = {}
        elif rosbags := _ROSBAGS.match(line):
            entry = entries[-1]
            entry.rosbags_total = int(rosbags["total"])
            entry.mismatch = rosbags["mismatch"] is not None
            if not entry.mismatch and int(rosbags["yielded"]) != entry.rosbags_total:
                raise ValueError(f"{where}: yielded != total without a MISMATCH flag")
            block = entry.rosbags = {}
        elif line.startswith("  rosbags AnyReader: "):
            entries[-1].errors.append(line.strip())
            block = None
        elif topic := _TOPIC.match(line):
            if block is None:
                raise ValueError(f"{where}: topic line outside an MCAP/rosbags sub-block")
            name = topic["topic"]
            block[name] = block.get(name, 0) + int(topic["count"])
        else:
            raise ValueError(f"{where}: unrecognised line")
    return entries


def parse_inventory(text: str) -> dict[str, dict[str, int] | None]:
    """INVENTORY.txt → {path relative to the corpus: {topic: message count}, or None}.

    None means the inventory holds no trustworthy count for that path (only an error line,
    e.g. rosbags' "Bag contains no type definitions"). Decisions:

    * A file read by both libraries takes the MCAP block's counts.
    * A file or bag directory with only a ``rosbags:`` block takes its topic lines, which
      must add up to its ``msgs(index/metadata)`` total (0 with no topic lines:
      ``no-messages.bag``).
    * A ``[rosbag2 dir]`` flagged ``MISMATCH: messages silently dropped`` (rosbags yielded 0
      because of QoS differences) has no topic lines of its own: its counts are those of the
      storage file(s) listed below it, and they must add up to the metadata total.
    * Extension of that rule: a ``[rosbag2 dir]`` whose own read only produced an error line
      also takes its storage files' counts, when every storage file listed below it has
      counts (``rosbag2_tests/resources/mcap/bag_with_topics_and_service_events``).
    """
    entries = _blocks(text)
    own: dict[str, dict[str, int] | None] = {}
    for entry in entries:
        if entry.mcap is not None:
            own[entry.path] = entry.mcap
        elif entry.rosbags is not None and not entry.mismatch:
            if sum(entry.rosbags.values()) != entry.rosbags_total:
                msg = f"{entry.path}: topic lines do not add up to {entry.rosbags_total}"
                raise ValueError(msg)
            own[entry.path] = entry.rosbags
        else:
            own[entry.path] = None
    result = dict(own)
    for entry in entries:
        if not entry.is_dir or own[entry.path] is not None:
            continue
        children = [e for e in entries if not e.is_dir and e.path.startswith(entry.path + "/")]
        if entry.mismatch and not children:
            raise ValueError(f"{entry.path}: MISMATCH entry without a storage file below it")
        if not children or any(own[c.path] is None for c in children):
            if entry.mismatch:
                raise ValueError(f"{entry.path}: MISMATCH entry whose storage has no counts")
            continue
        merged: dict[str, int] = {}
        for child in children:
            for topic, count in (own[child.path] or {}).items():
                merged[topic] = merged.get(topic, 0) + count
        if entry.mismatch and sum(merged.values()) != entry.rosbags_total:
            msg = (
                f"{entry.path}: storage files hold {sum(merged.values())} messages, "
                f"metadata says {entry.rosbags_total}"
            )
            raise ValueError(msg)
        result[entry.path] = merged
    return result


def _load_inventory() -> dict[str, dict[str, int] | None]:
    return parse_inventory(INVENTORY.read_text(encoding="utf-8")) if INVENTORY.is_file() else {}


INVENTORY_COUNTS = _load_inventory()


def _params(values: list[str] | tuple[str, ...]) -> list[Any]:
    """Parameters named by their corpus path; one placeholder when the corpus is absent."""
    if not REALBAGS.is_dir():
        return [pytest.param(None, id=MISSING)]
    return [pytest.param(value, id=value) for value in values]


def _conformance_files() -> list[str]:
    folder = CONFORMANCE / "TenMessages"
    return sorted(p.name for p in folder.glob("*.mcap")) if folder.is_dir() else []


# ----------------------------------------------------------------------------- helpers


@pytest.fixture(scope="session")
def realbags() -> Path:
    if not REALBAGS.is_dir():
        pytest.skip(f"../shared/realbags not found: {REALBAGS} (set TERRAINCTL_REALBAGS)")
    if not INVENTORY.is_file():
        pytest.fail(f"{INVENTORY} is missing: the corpus is incomplete")
    return REALBAGS


def _ingest_one(path: Path, captures: Path) -> dict[str, Any]:
    """Ingest one log with keep_going; return its row (a per-recording error is a row)."""
    try:
        summary = ingest(path, captures, keep_going=True)
    except TerrainctlError as err:
        pytest.fail(f"ingest(keep_going=True) raised {type(err).__name__} instead of a row: {err}")
    assert len(summary.recordings) == 1, summary.recordings
    row = summary.recordings[0]
    stored = pq.read_table(captures / RECORDINGS_FILE).to_pylist()
    assert [r["error"] for r in stored] == [row["error"]]
    return row


def _read_counts(row: dict[str, Any]) -> dict[str, int]:
    """Messages read per topic (a topic listed with 0 messages carries no message)."""
    counts: dict[str, int] = {}
    for topic in row["topics"]:
        if topic["count"]:
            counts[topic["topic"]] = counts.get(topic["topic"], 0) + topic["count"]
    return counts


def _assert_clean_error(error: str | None, path: Path) -> None:
    """A failure is reported as one non-empty line that names the file or directory."""
    assert error is not None
    assert error.strip(), "empty error message"
    assert "\n" not in error and "\r" not in error, f"error is not one line: {error!r}"
    assert path.name in error, f"error does not name {path.name!r}: {error}"


def _assert_strict_raises(path: Path, captures: Path, row_error: str) -> None:
    """Without keep_going the same failure is raised, as a TerrainctlError."""
    with pytest.raises(TerrainctlError) as info:
        ingest(path, captures)
    first_line = str(info.value).splitlines()[0] if str(info.value) else ""
    assert first_line == row_error


# ----------------------------------------------------------------------------- tests


def test_inventory_parser(realbags: Path) -> None:
    """Spot checks of parse_inventory against INVENTORY.txt (read by eye once)."""
    inv = INVENTORY_COUNTS
    assert len(inv) == 71
    assert all((realbags / path).exists() for path in inv)
    # MISMATCH directories: metadata total, topics of the storage file below.
    assert inv["ros2-rosbag2/rosbag2_py/test/resources/mcap/talker"] == {
        "/rosout": 10,
        "/topic": 10,
    }
    assert inv["ros2-rosbag2/rosbag2_py/test/resources/sqlite3/talker"] == {
        "/rosout": 10,
        "/topic": 10,
    }
    for bag in (
        "ros2-rosbag2/rosbag2_py/test/resources/mcap/convert_a",
        "ros2-rosbag2/rosbag2_transport/test/resources/mcap/rewriter_a",
    ):
        assert inv[bag] == {"a_empty": 100, "b_basictypes": 50}
    # Dirs read fine by rosbags, split over several storage files.
    wbag = inv["ros2-rosbag2/rosbag2_py/test/resources/mcap/wbag"]
    assert wbag is not None and sum(wbag.values()) == 6074 and wbag["AAA"] == 804
    # MCAP block preferred over the rosbags one; error-only directory takes its storage's.
    assert inv["ros2-rosbag2/rosbag2_cpp/test/rosbag2_cpp/bags/only_services.mcap"] == {
        "/add_two_ints/_service_event": 12
    }
    assert inv["ros2-rosbag2/rosbag2_tests/resources/mcap/bag_with_topics_and_service_events"] == {
        "/test_service1/_service_event": 4,
        "/test_service2/_service_event": 4,
        "/test_topic1": 1,
        "/test_topic2": 1,
    }
    # ROS1, rosbags only; empty bag; error-only entries.
    example = inv["rosbag-js/example.bag"]
    assert example is not None and sum(example.values()) == 8647 and example["/tf"] == 2688
    assert inv["rosbag-js/no-messages.bag"] == {}
    assert inv["rosbag-js/empty-file.bag"] is None
    assert inv["foxglove-mcap/chatter.db3"] is None
    assert inv["ros2-rosbag2/rosbag2_py/test/resources/sqlite3/wbag"] is None
    rs = inv["rosbags-rs/test_bag_sqlite3"]
    assert rs is not None and len(rs) == 94 and sum(rs.values()) == 188


@pytest.mark.parametrize("rel", _params(sorted(INVENTORY_COUNTS)))
def test_inventory_entry(realbags: Path, rel: str, tmp_path: Path) -> None:
    """Every entry: the inventory's exact per-topic counts, or one clean error line.

    Only the files known to be broken may be rejected (EXPECTED_REJECTIONS); a good file
    that starts failing, even cleanly, fails this test. Where the inventory has no counts
    (sqlite3 files without stored definitions), SQL on the storage file is the oracle.
    """
    path = realbags / rel
    row = _ingest_one(path, tmp_path / "captures")
    if rel in EXPECTED_REJECTIONS:
        assert row["error"] is not None, f"{rel} is known to be malformed but was accepted"
        assert EXPECTED_REJECTIONS[rel] in row["error"]
    else:
        assert row["error"] is None, row["error"]
    if row["error"] is None:
        expected = INVENTORY_COUNTS[rel]
        if expected is None:
            expected = _sql_counts(path)
        assert _read_counts(row) == expected
    else:
        _assert_clean_error(row["error"], path)
        _assert_strict_raises(path, tmp_path / "strict", row["error"])


# entry → text its error must contain
EXPECTED_REJECTIONS = {
    "rosbag-js/empty-file.bag": "file is empty (0 bytes)",
    "rosbags-rs/test_bag_mcap": "topic /test/sensor_msgs/image (sensor_msgs/msg/Image)",
    "rosbags-rs/test_bag_mcap/test_bag_mcap.mcap": "topic /test/sensor_msgs/image",
    "rosbags-rs/test_bag_sqlite3": "topic /test/sensor_msgs/image (sensor_msgs/msg/Image)",
    "rosbags-rs/test_bag_sqlite3/test_bag_sqlite3.db3": "topic /test/sensor_msgs/image",
}


def _sql_counts(path: Path) -> dict[str, int]:
    """Per-topic message counts of a rosbag2 sqlite3 file (or bag directory), by SQL."""
    files = sorted(path.glob("*.db3")) if path.is_dir() else [path]
    assert files, f"no inventory counts and no .db3 storage for {path}"
    counts: dict[str, int] = {}
    for file in files:
        with sqlite3.connect(f"file:{file}?mode=ro", uri=True) as conn:
            query = (
                "SELECT topics.name, COUNT(*) FROM messages "
                "JOIN topics ON messages.topic_id = topics.id GROUP BY topics.name"
            )
            for topic, n in conn.execute(query):
                counts[topic] = counts.get(topic, 0) + n
    return counts


def _expected_json(name: str) -> Path:
    """The expected records for one conformance file.

    TenMessages/*.json are the expectations at the pinned commit (d8a4ef8f905a). The
    corpus README says expected_HEAD/ holds the *current* upstream expectations for the 77
    variants whose .mcap is unchanged since (listed in IDENTICAL_TO_HEAD.txt): for those
    the file bytes are the same as upstream HEAD's, so HEAD's expectation supersedes. The
    other variants changed upstream, so only the pinned JSON describes the bytes here.
    (Today both JSONs hold the same records, in another key order, with `meta` moved.)
    """
    listed = CONFORMANCE / "IDENTICAL_TO_HEAD.txt"
    identical = set(listed.read_text(encoding="utf-8").split()) if listed.is_file() else set()
    if name in identical:
        head = CONFORMANCE / "expected_HEAD" / Path(name).with_suffix(".json").name
        assert head.is_file(), f"{name} is listed in IDENTICAL_TO_HEAD.txt but {head} is missing"
        return head
    return CONFORMANCE / "TenMessages" / Path(name).with_suffix(".json").name


def _expected_messages(document: dict[str, Any]) -> list[tuple[str, int, int, int, bytes]]:
    """Message records as (topic, log_time, publish_time, sequence, data), in file order.

    Fields are [name, value] pairs; integers are decimal strings and ``data`` is a list
    of decimal byte strings. The topic is that of the Channel record with the id.
    """
    topics: dict[int, str] = {}
    out: list[tuple[str, int, int, int, bytes]] = []
    for record in document["records"]:
        fields = dict(record["fields"])
        if record["type"] == "Channel":
            topics[int(fields["id"])] = fields["topic"]
        elif record["type"] == "Message":
            out.append(
                (
                    topics[int(fields["channel_id"])],
                    int(fields["log_time"]),
                    int(fields["publish_time"]),
                    int(fields["sequence"]),
                    bytes(int(b) for b in fields["data"]),
                )
            )
    return out


@pytest.mark.parametrize("name", _params(_conformance_files()))
def test_mcap_conformance(realbags: Path, name: str) -> None:
    """Raw messages of every TenMessages variant match the conformance JSON, in order."""
    document = json.loads(_expected_json(name).read_text(encoding="utf-8"))
    expected = _expected_messages(document)
    assert expected, "conformance JSON without Message records"
    with open_source(CONFORMANCE / "TenMessages" / name) as reader:
        got = [
            (m.channel.topic, m.log_time_ns, m.publish_time_ns, m.sequence, m.data)
            for m in reader.messages()
        ]
    assert got == expected


@pytest.mark.parametrize("rel", _params(MALFORMED_IMAGE_LOGS))
def test_malformed_image_rejected(realbags: Path, rel: str, tmp_path: Path) -> None:
    """rosbags-rs' Image claims 480x640 rgb8 but carries 30 bytes: a clear error."""
    path = realbags / rel
    row = _ingest_one(path, tmp_path / "captures")
    _assert_clean_error(row["error"], path)
    assert re.search(re.escape(IMAGE_TOPIC) + r"(?![\w/])", row["error"]), row["error"]
    assert "bytes" in row["error"], row["error"]
    _assert_strict_raises(path, tmp_path / "strict", row["error"])


@pytest.mark.parametrize("rel", _params(TALKER_DIRS))
def test_talker_directory_yields_all_messages(realbags: Path, rel: str, tmp_path: Path) -> None:
    """rosbags yields 0 messages for these directories (QoS mismatch); we must read 20."""
    row = _ingest_one(realbags / rel, tmp_path / "captures")
    assert row["error"] is None, row["error"]
    assert _read_counts(row) == {"/rosout": 10, "/topic": 10}
    assert row["n_messages"] == 20


def _damaged(data: bytes, how: str) -> bytes:
    if how == "truncated":
        return data[: len(data) // 2]
    middle = len(data) // 2
    return data[:middle] + bytes([data[middle] ^ 0xFF]) + data[middle + 1 :]


@pytest.mark.parametrize("how", ["truncated", "flipped"])
@pytest.mark.parametrize("rel", _params(DAMAGE_SOURCES))
def test_damaged_copy(realbags: Path, rel: str, how: str, tmp_path: Path) -> None:
    """A half-length or byte-flipped copy fails naming the file, or reads every message."""
    source = realbags / rel
    intact = INVENTORY_COUNTS[rel]
    assert intact is not None, f"{rel}: no inventory count to compare with"
    copy = tmp_path / how / source.name
    copy.parent.mkdir()
    copy.write_bytes(_damaged(source.read_bytes(), how))
    row = _ingest_one(copy, tmp_path / "captures")
    if row["error"] is None:
        assert row["n_messages"] == sum(intact.values()), (
            f"{how} copy of {rel} read {row['n_messages']} of {sum(intact.values())} "
            "messages without an error"
        )
        assert _read_counts(row) == intact
    else:
        _assert_clean_error(row["error"], copy)
        _assert_strict_raises(copy, tmp_path / "strict", row["error"])
