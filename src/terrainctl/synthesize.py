"""``terrainctl synth-dataset``: a preset of the simulated world → log files + manifest."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from terrainctl.errors import ConfigError
from terrainctl.io.synth_writer import FORMATS, write_manifest, write_recording
from terrainctl.synthetic import PRESETS, SCALES, SynthRecording, load_preset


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
) -> SynthSummary:
    """Write every recording of ``preset`` under ``out`` and a ``manifest.toml`` listing them."""
    if preset not in PRESETS:
        msg = f"--preset {preset!r}: unknown (available: {', '.join(sorted(PRESETS))})"
        raise ConfigError(msg)
    if scale not in SCALES:
        msg = f"--scale {scale!r}: use one of {', '.join(SCALES)}"
        raise ConfigError(msg)
    if fmt not in FORMATS:
        msg = f"--format {fmt!r}: use one of {', '.join(FORMATS)}"
        raise ConfigError(msg)
    out.mkdir(parents=True, exist_ok=True)
    summary = SynthSummary(out, preset)
    written: list[tuple[Path, SynthRecording]] = []
    for rec in load_preset(preset)(seed, scale):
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
    return summary
