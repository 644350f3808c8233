"""``terrainctl synth-dataset``: a preset of the simulated world → log files + manifest.

A run writes ``OUT/.terrainctl-cache/synth-dataset.json`` last: what it recorded (preset,
seed, scale, format, options, terrainctl version) and the size of each file it wrote, the
manifest included. A re-run with the same request keeps the folder as it is while every
file is there with its size (unless ``force``); a killed run left no stamp, so the next
one records again.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from terrainctl import __version__
from terrainctl.errors import ConfigError, OutputError
from terrainctl.io.cache import cache_dir
from terrainctl.io.synth_writer import FORMATS, write_manifest, write_recording
from terrainctl.synthetic import PRESETS, SCALES, SynthRecording, load_tasks, record

if TYPE_CHECKING:
    from terrainctl.execution import Executor

STAMP = "synth-dataset.json"


@dataclass
class SynthSummary:
    """What one run wrote: per recording its file, label, split and message count.

    ``unchanged``: the folder was up to date and kept as it was."""

    out: Path
    preset: str
    files: list[dict[str, object]] = field(default_factory=list)
    manifest: Path | None = None
    unchanged: bool = False


@dataclass(frozen=True)
class SynthRequest:
    """What to record; two runs with equal requests write the same bytes."""

    preset: str
    seed: int
    scale: str
    fmt: str
    options: dict[str, int]  # bounce5's cycles_per_run / runs, when given


def _checked(preset: str, seed: int, scale: str, fmt: str,
             options: dict[str, int | None]) -> SynthRequest:  # fmt: skip
    """The request, or ConfigError naming the option and the values it takes."""
    if preset not in PRESETS:
        msg = f"--preset {preset!r}: unknown (available: {', '.join(sorted(PRESETS))})"
        raise ConfigError(msg)
    if scale not in SCALES:
        msg = f"--scale {scale!r}: use one of {', '.join(SCALES)}"
        raise ConfigError(msg)
    if fmt not in FORMATS:
        msg = f"--format {fmt!r}: use one of {', '.join(FORMATS)}"
        raise ConfigError(msg)
    given = {k: v for k, v in options.items() if v is not None}
    if given and preset != "bounce5":
        flags = ", ".join("--" + k.replace("_", "-") for k in given)
        msg = f"{flags}: only preset bounce5 records runs of gait cycles (not {preset!r})"
        raise ConfigError(msg)
    bad = [f"--{k.replace('_', '-')} {v}" for k, v in given.items() if v < 1]
    if bad:
        msg = f"{bad[0]}: must be at least 1"
        raise ConfigError(msg)
    return SynthRequest(preset, seed, scale, fmt, given)


def _stamp_doc(request: SynthRequest, summary: SynthSummary) -> dict[str, Any]:
    listed = [str(e["file"]) for e in summary.files] + ["manifest.toml"]
    sizes = {name: _size(summary.out / name) for name in listed}
    return {"request": asdict(request), "terrainctl_version": __version__,
            "files": summary.files, "sizes": sizes}  # fmt: skip


def _size(path: Path) -> int:
    """Bytes of a log file or of every file of a bag directory."""
    if path.is_dir():
        return sum(p.stat().st_size for p in sorted(path.rglob("*")) if p.is_file())
    return path.stat().st_size


def _up_to_date(out: Path, request: SynthRequest) -> SynthSummary | None:
    """The summary of the run that wrote ``out`` for ``request``, if nothing changed since."""
    stamp = cache_dir(out) / STAMP
    try:
        doc = json.loads(stamp.read_text(encoding="utf-8"))
        same = (doc["request"] == asdict(request) and doc["terrainctl_version"] == __version__
                and all(_size(out / f) == n for f, n in doc["sizes"].items()))  # fmt: skip
    except (OSError, ValueError, KeyError, TypeError):
        return None  # no stamp, an unreadable one or a file gone: record again
    if not same:
        return None
    return SynthSummary(out, request.preset, doc["files"], out / "manifest.toml", unchanged=True)


OnRecording = Callable[[SynthRecording, Path], None]


def _make(
    preset: str, task: tuple[Any, ...], out: Path, fmt: str
) -> tuple[Path, SynthRecording, dict[str, Any]]:
    """One recording made and written (in a worker): its path under ``out``, the recording
    without its streams (what the manifest needs) and its message counts."""
    rec = record(preset, task)
    path = write_recording(rec, out, fmt).relative_to(out)
    counts = {"messages": sum(len(s) for s in rec.streams),
              "topics": {s.topic: len(s) for s in rec.streams}}  # fmt: skip
    return path, replace(rec, streams=[]), counts


def _record(
    request: SynthRequest, out: Path, on_recording: OnRecording | None, executor: Executor
) -> SynthSummary:
    """Write every recording of the request (on ``executor``) and the manifest listing them."""
    from terrainctl.execution import ordered

    summary = SynthSummary(out, request.preset)
    written: list[tuple[Path, SynthRecording]] = []
    tasks = load_tasks(request.preset, request.seed, request.scale, **request.options)
    calls = [(request.preset, task, out.absolute(), request.fmt) for task in tasks]
    for relative, rec, counts in ordered(executor, _make, calls):
        path = out / relative
        written.append((path, rec))
        summary.files.append({"file": relative.as_posix(), "label": rec.label,
                              "split": rec.split, **counts})  # fmt: skip
        if on_recording is not None:
            on_recording(rec, path)
    summary.manifest = write_manifest(out, written)
    return summary


def _write_stamp(path: Path, doc: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def synth_dataset(
    out: Path,
    *,
    preset: str,
    seed: int = 0,
    scale: str = "small",
    fmt: str = "mcap",
    on_recording: OnRecording | None = None,
    cycles_per_run: int | None = None,
    runs: int | None = None,
    force: bool = False,
    executor: Executor | None = None,
) -> SynthSummary:
    """Write every recording of ``preset`` under ``out`` and a ``manifest.toml`` listing them.

    ``cycles_per_run`` / ``runs`` (bounce5 only): gait cycles per run and runs per terrain
    and gait, instead of the scale's. A folder this request already wrote is kept as it is
    (``unchanged``) unless ``force``. ``executor`` (default: this process) makes and writes
    the recordings; the bytes are the same whichever runs them. ``on_recording(rec, path)``
    follows each file written, in order (``rec`` without its streams)."""
    options = {"cycles_per_run": cycles_per_run, "runs": runs}
    request = _checked(preset, seed, scale, fmt, options)
    if not force and (kept := _up_to_date(out, request)) is not None:
        return kept
    stamp = cache_dir(out) / STAMP
    try:
        out.mkdir(parents=True, exist_ok=True)
        stamp.unlink(missing_ok=True)  # a run killed from here on leaves no stamp
    except OSError as err:
        reason = err.strerror or type(err).__name__
        raise OutputError(f"{out}: cannot be written ({reason}); choose another -o") from None
    if executor is None:
        from terrainctl.execution import Inline

        executor = Inline()
    summary = _record(request, out, on_recording, executor)
    _write_stamp(stamp, _stamp_doc(request, summary))
    return summary
