"""The simulated robot world: terrain models that produce sensor streams (pure numpy).

Each preset is a generator ``generate(seed, scale) -> Iterator[SynthRecording]``, listed
in :data:`PRESETS`; :mod:`terrainctl.io.synth_writer` writes what it yields as log files.
Its module also offers ``tasks(seed, scale) -> list[tuple]`` and ``record(*task)``: each
recording made on its own (``generate`` is ``record`` over ``tasks``), so that
``synth-dataset --jobs`` can make them in parallel with the same bytes.

May import: core/ (the papers' terrain names) and :mod:`terrainctl.errors`. Never io/,
stages/ or cli/: the real pipeline does not depend on the simulated world.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from terrainctl.synthetic.streams import Stream, SynthRecording

Preset = Callable[[int, str], Iterator["SynthRecording"]]
SCALES = ("small", "paper")

# preset name → "module:function" (imported on use, so the CLI starts fast)
PRESETS: dict[str, str] = {
    "bounce5": "terrainctl.synthetic.bounce5:generate",
    "gait-grid": "terrainctl.synthetic.gait_grid:generate",
    "hybrid5": "terrainctl.synthetic.hybrid5:generate",
    "walas12": "terrainctl.synthetic.walas12:generate",
}
# preset name → what it records, one line (``synth-dataset --help`` lists them)
PRESET_HELP: dict[str, str] = {
    "bounce5": "TerminatorBot's swimming gait over five terrains, one camera (seed 001)",
    "gait-grid": "a hexapod's gait-speed grid over 12 terrains, IMU + gait events (seed 000 §5)",
    "hybrid5": "DS325 depth scans of five terrains from a wheeled/legged quadruped (seed 002)",
    "walas12": "12 terrains seen by a foot F/T sensor and a Kinect (seed 000)",
}


def load_preset(name: str) -> Preset:
    """The generator function of preset ``name``."""
    module, func = PRESETS[name].split(":")
    preset: Preset = getattr(import_module(module), func)
    return preset


def load_tasks(name: str, seed: int, scale: str, **options: int) -> list[tuple[Any, ...]]:
    """The tasks of preset ``name``: one per recording, in ``generate``'s order."""
    module = import_module(PRESETS[name].split(":")[0])
    tasks: list[tuple[Any, ...]] = module.tasks(seed, scale, **options)
    return tasks


def record(name: str, task: tuple[Any, ...]) -> SynthRecording:
    """The recording of one task of preset ``name``."""
    module = import_module(PRESETS[name].split(":")[0])
    rec: SynthRecording = module.record(*task)
    return rec


def __getattr__(name: str) -> Any:
    """Stream and SynthRecording on first use: the CLI reads PRESET_HELP without numpy."""
    if name in ("Stream", "SynthRecording"):
        from terrainctl.synthetic import streams

        return getattr(streams, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "PRESETS",
    "PRESET_HELP",
    "SCALES",
    "Preset",
    "Stream",
    "SynthRecording",
    "load_preset",
    "load_tasks",
    "record",
]
