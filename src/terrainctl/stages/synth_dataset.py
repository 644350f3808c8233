"""``terrainctl synth-dataset``: a preset of the simulated world → log files + manifest."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from terrainctl.errors import ConfigError
from terrainctl.execution import Executor, ordered
from terrainctl.io.synth_writer import FORMATS, write_manifest, write_recording
from terrainctl.synthetic import PRESETS, SCALES, SynthRecording, load_preset, load_tasks


@dataclass
class SynthSummary:
    """What one run wrote: per recording its file, label, split and message count."""

    out: Path
    preset: str
    files: list[dict[str, object]] = field(default_factory=list)
    manifest: Path | None = None


def synth_dataset(
    out: Path,
    *,
    preset: str,
    seed: int = 0,
    scale: str = "small",
    fmt: str = "mcap",
    on_recording: Callable[[SynthRecording, Path], None] | None = None,
    cycles_per_run: int | None = None,
    runs: int | None = None,
    executor: Executor | None = None,
) -> SynthSummary:
    """Write every recording of ``preset`` under ``out`` and a ``manifest.toml`` listing them.

    ``cycles_per_run`` / ``runs`` (bounce5 only): gait cycles per run and runs per terrain
    and gait, instead of the scale's. With an ``executor``, presets that give ``tasks``
    (walas12) build their recordings on it; they are written in the same order, same bytes."""
    if preset not in PRESETS:
        msg = f"--preset {preset!r}: unknown (available: {', '.join(sorted(PRESETS))})"
        raise ConfigError(msg)
    if scale not in SCALES:
        msg = f"--scale {scale!r}: use one of {', '.join(SCALES)}"
        raise ConfigError(msg)
    if fmt not in FORMATS:
        msg = f"--format {fmt!r}: use one of {', '.join(FORMATS)}"
        raise ConfigError(msg)
    options = {
        k: v for k, v in (("cycles_per_run", cycles_per_run), ("runs", runs)) if v is not None
    }
    if options and preset != "bounce5":
        flags = ", ".join("--" + k.replace("_", "-") for k in options)
        msg = f"{flags}: only preset bounce5 records runs of gait cycles (not {preset!r})"
        raise ConfigError(msg)
    bad = [f"--{k.replace('_', '-')} {v}" for k, v in options.items() if v < 1]
    if bad:
        msg = f"{bad[0]}: must be at least 1"
        raise ConfigError(msg)
    out.mkdir(parents=True, exist_ok=True)
    summary = SynthSummary(out, preset)
    tasks = load_tasks(preset) if executor is not None else None
    recordings: Iterator[SynthRecording]
    if tasks is not None and executor is not None:
        recordings = ordered(executor, _build, [(task,) for task in tasks(seed, scale)])
    else:
        generate = load_preset(preset)
        recordings = generate(seed, scale, **options) if options else generate(seed, scale)
    try:
        _write_all(recordings, out, fmt, summary, on_recording)
    finally:  # a failed write cancels the recordings not yet built
        close = getattr(recordings, "close", None)
        if close is not None:
            close()
    return summary


def _build(task: Callable[[], SynthRecording]) -> SynthRecording:
    return task()


def _write_all(
    recordings: Iterator[SynthRecording],
    out: Path,
    fmt: str,
    summary: SynthSummary,
    on_recording: Callable[[SynthRecording, Path], None] | None,
) -> None:
    written: list[tuple[Path, SynthRecording]] = []
    for rec in recordings:
        path = write_recording(rec, out, fmt)
        written.append((path, rec))
        summary.files.append(
            {
                "file": path.relative_to(out).as_posix(),
                "label": rec.label,
                "split": rec.split,
                "messages": sum(len(s) for s in rec.streams),
                "topics": {s.topic: len(s) for s in rec.streams},
            }
        )
        if on_recording is not None:
            on_recording(rec, path)
    summary.manifest = write_manifest(out, written)
