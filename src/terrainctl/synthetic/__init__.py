"""The simulated robot world: terrain models that produce sensor streams (pure numpy).

Each preset is a generator ``generate(seed, scale) -> Iterator[SynthRecording]``, listed
in :data:`PRESETS`; :mod:`terrainctl.io.synth_writer` writes what it yields as log files.
Presets in :data:`TASKS` also give ``tasks(seed, scale)``: one picklable call per recording,
in the generator's order, so that the recordings can be built in parallel.

May import: core/ (the papers' terrain names) and :mod:`terrainctl.errors`. Never io/,
stages/ or cli/: the real pipeline does not depend on the simulated world.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from importlib import import_module

from terrainctl.synthetic.streams import Stream, SynthRecording

Preset = Callable[[int, str], Iterator[SynthRecording]]
SCALES = ("small", "paper")

# preset name → "module:function" (imported on use, so the CLI starts fast)
PRESETS: dict[str, str] = {
    "bounce5": "terrainctl.synthetic.bounce5:generate",
    "gait-grid": "terrainctl.synthetic.gait_grid:generate",
    "hybrid5": "terrainctl.synthetic.hybrid5:generate",
    "walas12": "terrainctl.synthetic.walas12:generate",
}


# preset name → "module:function" of its ``tasks(seed, scale) -> list[() -> SynthRecording]``
TASKS: dict[str, str] = {"walas12": "terrainctl.synthetic.walas12:tasks"}


def load_tasks(name: str) -> Callable[[int, str], list[Callable[[], SynthRecording]]] | None:
    """The ``tasks`` function of preset ``name``, None if it has none."""
    if name not in TASKS:
        return None
    module, func = TASKS[name].split(":")
    found: Callable[[int, str], list[Callable[[], SynthRecording]]] = getattr(
        import_module(module), func
    )
    return found


def load_preset(name: str) -> Preset:
    """The generator function of preset ``name``."""
    module, func = PRESETS[name].split(":")
    preset: Preset = getattr(import_module(module), func)
    return preset


__all__ = [
    "PRESETS",
    "SCALES",
    "TASKS",
    "Preset",
    "Stream",
    "SynthRecording",
    "load_preset",
    "load_tasks",
]
