"""Dataset directories: which recordings they hold, with labels, ranges and parameters.

A dataset is either ``DATASET/<label>/<files>`` (the label is the first directory under the
root) or a ``manifest.toml`` / ``manifest.csv`` at its root listing every recording. An
optional ``terrainctl.toml`` maps topics to modalities. Both are validated against the JSON
Schemas in ``schemas/``. A single log file or bag directory is a dataset of one recording.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from terrainctl.errors import ConfigError, DatasetError
from terrainctl.io.documents import read_toml, validate
from terrainctl.io.logs.decode import ROS2_DISTROS
from terrainctl.io.logs.formats import LOG_SUFFIXES, sniff_format

MANIFEST_COLUMNS = ("file", "label", "start", "end", "split", "group")


@dataclass(frozen=True)
class RecordingSpec:
    """One recording to ingest: a log file (or bag directory) and what is known of it.

    ``start_s`` / ``end_s`` bound the labelled range in seconds after the recording's first
    message (None = open); ``params`` are free per-recording values such as ``v_lift``.
    """

    path: Path
    source: str
    label: str | None = None
    split: str | None = None
    group: str | None = None
    start_s: float | None = None
    end_s: float | None = None
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class DatasetConfig:
    """Parsed ``terrainctl.toml`` (all optional)."""

    topics: dict[str, str] = field(default_factory=dict)
    ros_distro: str = "humble"
    parquet_modality: str | None = None
    parquet_columns: dict[str, str] = field(default_factory=dict)


def load_config(
    root: Path, overrides: dict[str, str] | None = None, ros_distro: str | None = None
) -> DatasetConfig:
    """``terrainctl.toml`` at the dataset root (if any), with ``--topic`` / ``--ros-distro``
    overrides on top."""
    doc: dict[str, Any] = {}
    path = root / "terrainctl.toml"
    if root.is_dir() and path.is_file():
        doc = read_toml(path)
        validate(doc, "config", path)
    topics = dict(doc.get("topics", {}))
    topics.update(overrides or {})
    parquet = doc.get("parquet", {})
    if ros_distro is not None and ros_distro not in ROS2_DISTROS:
        msg = f"--ros-distro {ros_distro!r} is not one of {', '.join(ROS2_DISTROS)}"
        raise ConfigError(msg)
    return DatasetConfig(
        topics=topics,
        ros_distro=ros_distro or doc.get("ros_distro", "humble"),
        parquet_modality=parquet.get("modality"),
        parquet_columns=dict(parquet.get("columns", {})),
    )


def parse_topic_overrides(values: list[str], modalities: tuple[str, ...]) -> dict[str, str]:
    """``["ft=/foot/ft"]`` → ``{"ft": "/foot/ft"}``, rejecting unknown modalities."""
    out: dict[str, str] = {}
    for value in values:
        modality, sep, topic = value.partition("=")
        if not sep or not topic:
            msg = f"--topic {value!r}: expected MODALITY=TOPIC, e.g. ft=/foot/ft"
            raise ConfigError(msg)
        if modality not in modalities:
            msg = (
                f"--topic {value!r}: unknown modality {modality!r} (one of {', '.join(modalities)})"
            )
            raise ConfigError(msg)
        out[modality] = topic
    return out


class LabelPattern:
    """``--label-from``: the label read from a recording's path relative to the dataset root.

    Segments are separated by ``/`` and matched against the path's parts one to one:
    ``{label}`` is the label (once), ``{_}`` any one part, ``*`` any characters within a
    part, ``**`` any number of parts; anything else is literal. E.g. ``{_}/{label}/{_}``
    labels ``vulpi/gravel/run3.mcap`` gravel, ``**/{label}_*.mcap`` labels ``a/b/sand_2.mcap``
    sand.
    """

    def __init__(self, pattern: str) -> None:
        import re

        self.pattern = pattern
        segments = pattern.strip("/").split("/")
        if pattern.count("{label}") != 1:
            example = "'{_}/{label}/{_}'"
            msg = f"--label-from {pattern!r}: needs {{label}} exactly once, e.g. {example}"
            raise ConfigError(msg)
        unknown = sorted(set(re.findall(r"\{([^}]*)\}", pattern)) - {"label", "_"})
        if unknown or any(seg == "" for seg in segments):
            what = f"unknown field {{{unknown[0]}}}" if unknown else "an empty segment"
            msg = f"--label-from {pattern!r}: {what} (use {{label}}, {{_}}, * and **)"
            raise ConfigError(msg)
        regex = ""
        for i, seg in enumerate(segments):
            last = i == len(segments) - 1
            if seg == "**":
                regex = regex.removesuffix("/") + "(?:/[^/]+)*" if last else regex + "(?:[^/]+/)*"
                continue
            for token in re.split(r"(\{label\}|\{_\}|\*)", seg):
                regex += {"{label}": "(?P<label>[^/]+)", "{_}": "[^/]+", "*": "[^/]*"}.get(
                    token, re.escape(token)
                )
            regex += "" if last else "/"
        self._regex = re.compile(regex)

    def label(self, relative: str) -> str:
        """The label of a path relative to the root, or a DatasetError naming both."""
        match = self._regex.fullmatch(relative)
        if match is None or not match.group("label"):
            msg = (
                f"--label-from {self.pattern!r}: recording {relative!r} does not match "
                "(each / separates one folder level; {_} is any one level, ** any number)"
            )
            raise DatasetError(msg)
        return match.group("label")


def discover(root: Path, label_from: str | None = None) -> list[RecordingSpec]:
    """The recordings of dataset ``root``, in a deterministic (sorted) order.

    ``label_from`` (a :class:`LabelPattern`) labels each recording from its path relative
    to the root instead of the first folder level; a manifest's own labels still win.
    """
    pattern = LabelPattern(label_from) if label_from is not None else None
    if not root.exists():
        msg = f"{root}: no such file or directory"
        raise DatasetError(msg)
    if not root.is_dir() or (root / "metadata.yaml").is_file():  # a file: detect_format judges it
        only = pattern.label(root.name) if pattern else None
        return [RecordingSpec(path=root, source=root.name, label=only)]
    if (root / "manifest.toml").is_file():
        where = root / "manifest.toml"
        return _from_manifest(root, _manifest_toml(where), where, pattern)
    if (root / "manifest.csv").is_file():
        where = root / "manifest.csv"
        return _from_manifest(root, _manifest_csv(where), where, pattern)

    def label(path: Path) -> str | None:
        return pattern.label(path.relative_to(root).as_posix()) if pattern else _label(root, path)

    specs = [
        RecordingSpec(path=path, source=path.relative_to(root).as_posix(), label=label(path))
        for path in _walk_logs(root)
    ]
    if not specs:
        msg = (
            f"{root}: no log files found; expected DATASET/<label>/<recording>.(bag|db3|mcap|"
            "parquet), ROS2 bag directories, or a manifest.toml"
        )
        raise DatasetError(msg)
    return specs


def _label(root: Path, path: Path) -> str | None:
    parts = path.relative_to(root).parts
    return parts[0] if len(parts) > 1 else None


def _walk_logs(directory: Path) -> list[Path]:
    """Log files and bag directories under ``directory``; files inside a bag are not separate."""
    found: list[Path] = []
    for child in sorted(directory.iterdir()):
        if child.name.startswith("."):
            continue
        if child.is_dir():
            if (child / "metadata.yaml").is_file():
                found.append(child)
            else:
                found.extend(_walk_logs(child))
        elif child.suffix in LOG_SUFFIXES:
            found.append(child)  # a FIFO or device so named fails as its recording, unopened
        elif child.is_file() and sniff_format(child) is not None:
            found.append(child)
    return found


def _manifest_toml(path: Path) -> list[dict[str, Any]]:
    doc = read_toml(path)
    validate(doc, "manifest", path)
    return list(doc["recordings"])


def _manifest_csv(path: Path) -> list[dict[str, Any]]:
    try:
        with path.open(newline="", encoding="utf-8") as stream:
            rows = list(csv.DictReader(stream))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        msg = f"{path}: cannot be read as CSV ({err})"
        raise ConfigError(msg) from None
    entries = []
    for row in rows:
        entry: dict[str, Any] = {}
        params: dict[str, Any] = {}
        for key, value in row.items():
            if key is None or value is None or value == "":
                continue
            if key in ("start", "end"):
                entry[key] = _number(value, path, key)
            elif key in MANIFEST_COLUMNS:
                entry[key] = value
            else:
                params[key] = _scalar(value)
        if params:
            entry["params"] = params
        entries.append(entry)
    doc = {"recordings": entries}
    validate(doc, "manifest", path)
    return entries


def _number(value: str, path: Path, key: str) -> float:
    try:
        return float(value)
    except ValueError:
        msg = f"{path}: column {key!r} value {value!r} is not a number of seconds"
        raise ConfigError(msg) from None


def _scalar(value: str) -> float | str:
    try:
        return float(value)
    except ValueError:
        return value


def _from_manifest(
    root: Path, entries: list[dict[str, Any]], where: Path, pattern: LabelPattern | None = None
) -> list[RecordingSpec]:
    specs = []
    for entry in entries:
        path = Path(entry["file"])
        path = path if path.is_absolute() else root / path
        if not path.exists():
            msg = f"{where}: recording {entry['file']!r} does not exist under {root}"
            raise DatasetError(msg)
        start, end = entry.get("start"), entry.get("end")
        if start is not None and end is not None and end <= start:
            msg = f"{where}: recording {entry['file']!r}: end {end} s is not after start {start} s"
            raise ConfigError(msg)
        if entry.get("label"):
            label = entry["label"]
        elif path.is_relative_to(root):
            relative = path.relative_to(root).as_posix()
            label = pattern.label(relative) if pattern else _label(root, path)
        else:
            label = None
        specs.append(
            RecordingSpec(
                path=path,
                source=entry["file"],
                label=label,
                split=entry.get("split"),
                group=entry.get("group"),
                start_s=start,
                end_s=end,
                params=dict(entry.get("params", {})),
            )
        )
    return specs


# path (absolute) -> (its stat stamp when hashing began, the thread, where it puts the hash)
_AHEAD: dict[Path, tuple[Any, Any, dict[str, str]]] = {}


def _stamp(path: Path) -> Any:
    """What tells a changed file or bag directory apart; None when it cannot be read."""
    try:
        files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
        return [(str(f), f.stat().st_ino, f.stat().st_size, f.stat().st_mtime_ns) for f in files]
    except OSError:
        return None


def hash_ahead(dataset: Path) -> None:
    """Start hashing ``dataset`` on a thread when it is one log (a file or a bag directory),
    so the hash overlaps the start-up imports; :func:`content_sha256` collects it. Anything
    else, or a path that cannot be read, is left to :func:`content_sha256` itself."""
    import threading

    if not (dataset.is_file() or (dataset / "metadata.yaml").is_file()):
        return
    stamp = _stamp(dataset)
    if stamp is None:
        return
    box: dict[str, str] = {}

    def run() -> None:
        with contextlib.suppress(OSError):  # content_sha256 hashes again and reports it
            box["sha256"] = _sha256(dataset)

    thread = threading.Thread(target=run, name="terrainctl-hash-ahead", daemon=True)
    thread.start()
    _AHEAD[dataset.absolute()] = (stamp, thread, box)


def content_sha256(path: Path, chunk: int = 2**22) -> str:
    """SHA-256 of a file, or of a bag directory's files (names and bytes, in sorted order).

    A hash :func:`hash_ahead` computed is used when the file is unchanged since it began.
    """
    ahead = _AHEAD.pop(path.absolute(), None)
    if ahead is not None:
        stamp, thread, box = ahead
        thread.join()
        if "sha256" in box and _stamp(path) == stamp:
            return box["sha256"]
    return _sha256(path, chunk)


def _sha256(path: Path, chunk: int = 2**22) -> str:
    digest = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for file in files:
        if path.is_dir():
            digest.update(file.relative_to(path).as_posix().encode() + b"\0")
        with file.open("rb") as stream:
            while block := stream.read(chunk):
                digest.update(block)
    return digest.hexdigest()


def recording_id(sha256: str, spec: RecordingSpec) -> str:
    """Stable id from content hash and labelled range (never from the path)."""
    key = f"{sha256}|{spec.start_s}|{spec.end_s}"
    return hashlib.sha256(key.encode()).hexdigest()[:16]
