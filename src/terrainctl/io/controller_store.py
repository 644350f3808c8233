"""The files of a controller directory: controller.json, faudes .gen files, DOT, PNGs.

``controller.json`` (schema ``controller``) is what ``simulate`` reads back: the terrain →
event → state → v_down mapping, the transitions, the initial state.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from terrainctl.core.locomotion import LocomotionChart
from terrainctl.core.supervisor import Supervisor
from terrainctl.errors import OutputError
from terrainctl.io.documents import read_document, validate
from terrainctl.io.tables import atomic_path, write_bytes_atomic

# a DOT drawing above this many transitions is unreadable and slow to lay out
DOT_LIMIT = 400


def write_generator(gen: Any, path: Path, *, dot: bool = False) -> None:
    """faudes' own writer (``.gen`` tokens, or DOT) into a temp file, then renamed."""
    tmp = atomic_path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        (gen.DotWrite if dot else gen.Write)(str(tmp))
        os.replace(tmp, path)
    except (OSError, Exception) as err:  # faudes raises plain Exception on I/O errors
        tmp.unlink(missing_ok=True)
        msg = f"{path}: cannot be written ({err}); choose another output directory"
        raise OutputError(msg) from None


def write_controller_json(doc: dict[str, Any], path: Path) -> None:
    """Validate against the ``controller`` schema, then write atomically."""
    validate(doc, "controller", path)
    write_bytes_atomic((json.dumps(doc, indent=2, sort_keys=True) + "\n").encode(), path)


def read_controller(directory: Path) -> tuple[Supervisor, dict[str, Any]]:
    """The supervisor of ``DIR/controller.json`` and the whole document."""
    path = directory / "controller.json"
    missing = f"{path}: missing; write a controller with `terrainctl synth-controller`"
    doc = read_document(path, "controller", "controller file", missing=missing)
    s = doc["supervisor"]
    sup = Supervisor(
        states=list(s["states"]),
        speed={k: v if isinstance(v, str) else float(v) for k, v in s["states"].items()},
        events=sorted(s["events"]),
        target={e: v["state"] for e, v in s["events"].items()},
        terrain_event=dict(s["terrain_event"]),
        initial=s["initial"],
        marked=list(s["marked"]),
    )
    return sup, doc


def write_locomotion_json(doc: dict[str, Any], path: Path) -> None:
    """Validate against the ``locomotion`` schema, then write atomically."""
    validate(doc, "locomotion", path)
    write_bytes_atomic((json.dumps(doc, indent=2, sort_keys=True) + "\n").encode(), path)


def read_locomotion(directory: Path) -> LocomotionChart | None:
    """The chart of ``DIR/locomotion.json``, or ``None`` when the directory has none."""
    path = directory / "locomotion.json"
    if not path.is_file():
        return None
    doc = read_document(path, "locomotion", "locomotion chart")
    step = doc["step_detection"]
    return LocomotionChart(
        dict(doc["modes"]), tuple(step["rows"]), tuple(step["columns"]), float(step["threshold"])
    )
