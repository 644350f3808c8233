"""terrainctl synth-controller on a hand-made accel-trial table (no simulator): Eq. 9 minima
known in advance, the written controller directory, and the errors."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from terrainctl.io.documents import validate
from terrainctl.io.feature_tables import KEY_COLUMNS, names_sha256

from .learn_tables import invoke

NAMES = ["ax_mean", "ax_std", "ay_mean", "ay_std", "az_mean", "az_std"]
PNG = b"\x89PNG\r\n\x1a\n"

# std(a_z) per (v_lift, terrain) over v_down 0.6, 0.7, 0.8; one trial per cell.
#
# v_lift 0.8: min 1, max 5 → normalised (s - 1) / 4; performance (1 - v + norm) / 2
#   sand  1, 1,   1 → 0, 0,   0   → .2, .15,  .1  → 0.8
#   rocks 1, 2,   5 → 0, .25, 1   → .2, .275, .6  → 0.6
#   grit  1, 1.2, 3 → 0, .05, .5  → .2, .175, .35 → 0.7
# v_lift 0.5: min 2, max 4 → normalised (s - 2) / 2
#   sand  2, 3, 4 → 0, .5, 1 → .2, .4,  .6  → 0.6
#   rocks 2, 2, 2 → 0, 0,  0 → .2, .15, .1  → 0.8
#   grit  4, 2, 3 → 1, 0, .5 → .7, .15, .35 → 0.7
STD_Z: dict[float, dict[str, list[float]]] = {
    0.8: {"sand": [1.0, 1.0, 1.0], "rocks": [1.0, 2.0, 5.0], "grit": [1.0, 1.2, 3.0]},
    0.5: {"sand": [2.0, 3.0, 4.0], "rocks": [2.0, 2.0, 2.0], "grit": [4.0, 2.0, 3.0]},
}
DOWNS = [0.6, 0.7, 0.8]
PERFORMANCE = {
    0.8: {"grit": [0.2, 0.175, 0.35], "rocks": [0.2, 0.275, 0.6], "sand": [0.2, 0.15, 0.1]},
    0.5: {"grit": [0.7, 0.15, 0.35], "rocks": [0.2, 0.15, 0.1], "sand": [0.2, 0.4, 0.6]},
}
OPTIMUM = {
    0.8: {"grit": 0.7, "rocks": 0.6, "sand": 0.8},
    0.5: {"grit": 0.7, "rocks": 0.8, "sand": 0.6},
}
FILES = [
    "controller.json",
    "performance-lift0.5.png",
    "performance-lift0.8.png",
    "plant.gen",
    "spec.gen",
    "supcon.gen",
    "supervisor.dot",
    "supervisor.gen",
    "supervisor.png",
]


def _trials() -> list[dict[str, Any]]:
    """One dict per trial: recording_id, terrain, v_lift, v_down, az_std."""
    rows = []
    for lift, terrains in STD_Z.items():
        for terrain, stds in terrains.items():
            for down, std in zip(DOWNS, stds, strict=True):
                rid = f"rec-{terrain}-l{lift}-d{down}"
                rows.append(
                    {"recording_id": rid, "terrain": terrain, "v_lift": lift, "v_down": down,
                     "az_std": std}
                )  # fmt: skip
    return rows


def write_dataset(
    root: Path,
    trials: list[dict[str, Any]] | None = None,
    *,
    extractor: str = "accel-trial",
    params: dict[str, dict[str, Any]] | None = None,
    table_dir: str = "features",
    captures_dir: str = "captures",
) -> tuple[Path, Path]:
    """``root/features/accel-trial.parquet`` and ``root/captures/recordings.parquet``.

    ``params`` overrides the manifest params of the recordings it names.
    """
    trials = _trials() if trials is None else trials
    n = len(trials)
    columns: dict[str, pa.Array] = {
        "sample_id": pa.array([f"{t['recording_id']}-0" for t in trials], pa.string()),
        "recording_id": pa.array([t["recording_id"] for t in trials], pa.string()),
        "label": pa.array([t["terrain"] for t in trials], pa.string()),
        "group": pa.array([t["recording_id"] for t in trials], pa.string()),
        "split": pa.array(["train"] * n, pa.string()),
        "t_start_ns": pa.array([0] * n, pa.int64()),
        "t_end_ns": pa.array([5_000_000_000] * n, pa.int64()),
    }
    assert list(columns) == list(KEY_COLUMNS)
    for name in NAMES:
        if name == "az_std":
            values = [t["az_std"] for t in trials]
        elif name == "az_mean":
            values = [9.81] * n
        elif name.endswith("_std"):
            values = [0.5] * n
        else:
            values = [0.0] * n
        columns[name] = pa.array(values, pa.float64())
    meta = {
        b"terrainctl.extractor": extractor.encode(),
        b"terrainctl.extractor_version": b"1",
        b"terrainctl.params": b"{}",
        b"terrainctl.feature_names_sha256": names_sha256(NAMES).encode(),
    }
    table = root / table_dir / f"{extractor}.parquet"
    table.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(columns).replace_schema_metadata(meta), table)

    overrides = params or {}
    recordings = {
        "recording_id": pa.array([t["recording_id"] for t in trials], pa.string()),
        "params": pa.array(
            [
                json.dumps(
                    overrides.get(t["recording_id"], {"v_lift": t["v_lift"], "v_down": t["v_down"]})
                )
                for t in trials
            ],
            pa.string(),
        ),
        "error": pa.array([None] * n, pa.string()),
    }
    captures = root / captures_dir
    captures.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(recordings), captures / "recordings.parquet")
    return table, captures


@pytest.fixture
def dataset(tmp_path: Path) -> tuple[Path, Path]:
    # captures outside the guessed places, so --captures is needed
    return write_dataset(tmp_path, captures_dir="caps")


def test_grouped_controller_directory(dataset: tuple[Path, Path], tmp_path: Path) -> None:
    table, captures = dataset
    out = tmp_path / "ctl"
    code, stdout, message = invoke(
        "synth-controller", table, "--captures", captures, "-o", out, "--events", "grouped"
    )
    assert code == 0, message
    doc = json.loads((out / "controller.json").read_text())
    validate(doc, "controller", out / "controller.json")
    assert doc["lift"] == 0.8
    assert doc["axis"] == "z"
    assert doc["events"] == "grouped"
    assert doc["optimum"] == OPTIMUM[0.8]
    assert set(doc["speed_tables"]) == {"0.5", "0.8"}
    for lift, key in ((0.8, "0.8"), (0.5, "0.5")):
        got = doc["speed_tables"][key]
        assert got["speeds"] == DOWNS
        assert got["optimum"] == OPTIMUM[lift]
        assert set(got["performance"]) == set(PERFORMANCE[lift])
        for terrain, row in PERFORMANCE[lift].items():
            assert got["performance"][terrain] == pytest.approx(row, abs=1e-12)
    sup = doc["supervisor"]
    # one terrain per speed: the default group is the fastest, 0.8 (sand → nt)
    assert sup["states"] == {"V08": 0.8, "V07": 0.7, "V06": 0.6}
    assert sup["events"] == {
        "grt": {"state": "V07", "terrains": ["grit"]},
        "nt": {"state": "V08", "terrains": ["sand"]},
        "roc": {"state": "V06", "terrains": ["rocks"]},
    }
    assert sup["terrain_event"] == {"grit": "grt", "rocks": "roc", "sand": "nt"}
    assert sup["initial"] == "V08"
    assert sup["marked"] == ["V08", "V07", "V06"]
    assert len(sup["transitions"]) == 9  # 3 states × 3 events
    checks = doc["checks"]
    assert checks["spec_controllable"] is True
    assert checks["step_event_modelled"] is False
    # 3 × 3 current@required states; 9 × 3 terrain-event transitions + 6 commands = 33
    assert checks["supremal_states"] == 9
    assert checks["supremal_transitions"] == 33
    assert checks["spec_equals_supremal"] is True
    assert doc["explanation"] == ""
    assert doc["files"] == FILES
    for name in FILES:
        assert (out / name).is_file(), name
    for name in FILES:
        if name.endswith(".png"):
            assert (out / name).read_bytes()[:8] == PNG, name
    assert "wrote" in stdout


def test_two_runs_are_byte_identical(dataset: tuple[Path, Path], tmp_path: Path) -> None:
    table, captures = dataset
    for name in ("a", "b"):
        code, _, message = invoke(
            "synth-controller", table, "--captures", captures, "-o", tmp_path / name
        )
        assert code == 0, message
    for name in FILES:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name


def test_json_prints_controller_json(dataset: tuple[Path, Path], tmp_path: Path) -> None:
    table, captures = dataset
    out = tmp_path / "ctl"
    code, stdout, message = invoke(
        "synth-controller", table, "--captures", captures, "-o", out, "--lift", "0.5", "--json"
    )
    assert code == 0, message
    doc = json.loads(stdout)
    assert doc == json.loads((out / "controller.json").read_text())
    assert doc["lift"] == 0.5
    assert doc["optimum"] == OPTIMUM[0.5]
    # per-class (the default): each terrain raises its own abbreviation
    assert doc["events"] == "per-class"
    assert doc["supervisor"]["terrain_event"] == {"grit": "grt", "rocks": "roc", "sand": "snd"}
    assert {e: v["state"] for e, v in doc["supervisor"]["events"].items()} == {
        "grt": "V07",
        "roc": "V08",
        "snd": "V06",
    }


def test_captures_found_next_to_the_table(tmp_path: Path) -> None:
    # ROOT/features/accel-trial.parquet + ROOT/captures: no --captures needed
    table, _ = write_dataset(tmp_path)
    code, _, message = invoke("synth-controller", table, "-o", tmp_path / "ctl", "--json")
    assert code == 0, message


def test_step_event_makes_the_supremal_supervisor_empty(
    dataset: tuple[Path, Path], tmp_path: Path
) -> None:
    table, captures = dataset
    out = tmp_path / "ctl"
    code, stdout, message = invoke(
        "synth-controller", table, "--captures", captures, "-o", out, "--step-event"
    )
    assert code == 0, message
    assert "empty" in stdout
    checks = json.loads((out / "controller.json").read_text())["checks"]
    assert checks["step_event_modelled"] is True
    assert checks["spec_controllable"] is False
    assert checks["supremal_empty"] is True


def _drop(trials: list[dict[str, Any]], terrain: str, lift: float, down: float) -> list[Any]:
    cell = (terrain, lift, down)
    return [t for t in trials if (t["terrain"], t["v_lift"], t["v_down"]) != cell]


def _nan(trials: list[dict[str, Any]]) -> list[dict[str, Any]]:
    trials[4]["az_std"] = math.nan
    return trials


@pytest.mark.parametrize(
    ("trials", "message"),
    [
        (_drop(_trials(), "grit", 0.8, 0.7), "no trial of 'grit' at v_down 0.7"),
        ([t for t in _trials() if t["v_down"] == 0.6], "only one v_down"),
        (_nan(_trials()), "NaN"),
    ],
    ids=["hole", "one-speed", "nan"],
)
def test_bad_grids(tmp_path: Path, trials: list[dict[str, Any]], message: str) -> None:
    table, captures = write_dataset(tmp_path, trials, captures_dir="caps")
    code, _, text = invoke("synth-controller", table, "--captures", captures, "-o", tmp_path / "o")
    assert code == 2
    assert message in text


def test_absent_lift_speed(dataset: tuple[Path, Path], tmp_path: Path) -> None:
    table, captures = dataset
    code, _, text = invoke(
        "synth-controller", table, "--captures", captures, "-o", tmp_path / "o", "--lift", "0.3"
    )
    assert code == 2
    assert "--lift 0.3" in text
    assert "0.5, 0.8" in text


def test_recording_without_v_lift(tmp_path: Path) -> None:
    rid = _trials()[0]["recording_id"]
    table, captures = write_dataset(tmp_path, params={rid: {"v_down": 0.6}}, captures_dir="caps")
    code, _, text = invoke("synth-controller", table, "--captures", captures, "-o", tmp_path / "o")
    assert code == 2
    assert "v_lift" in text
    assert rid in text


def test_no_captures_found(tmp_path: Path) -> None:
    table, _ = write_dataset(tmp_path, captures_dir="elsewhere")
    code, _, text = invoke("synth-controller", table, "-o", tmp_path / "o")
    assert code == 2
    assert "--captures" in text


def test_another_extractors_table(tmp_path: Path) -> None:
    table, captures = write_dataset(tmp_path, extractor="ft-window", captures_dir="caps")
    code, _, text = invoke("synth-controller", table, "--captures", captures, "-o", tmp_path / "o")
    assert code == 2
    assert "accel-trial" in text
    assert "ft-window" in text


def test_unknown_axis(dataset: tuple[Path, Path], tmp_path: Path) -> None:
    table, captures = dataset
    code, _, text = invoke(
        "synth-controller", table, "--captures", captures, "-o", tmp_path / "o", "--axis", "w"
    )
    assert code == 2
    assert "--axis" in text


@pytest.mark.parametrize(
    ("args", "start"),
    [
        (("--events", "by-colour"), "--events 'by-colour': unknown (use per-class or grouped)"),
        (("--initial", "V05"), "--initial 'V05': not a state (states: V08, V07, V06)"),
        (("--lift", "0.3"), "--lift 0.3: no trials at that lift speed"),
        (("--axis", "w"), "--axis 'w': use x, y or z"),
    ],
    ids=["events", "initial", "lift", "axis"],
)
def test_errors_name_the_option_typed(
    dataset: tuple[Path, Path], tmp_path: Path, args: tuple[str, ...], start: str
) -> None:
    # the library names the value ("events", "initial state"); the CLI spells it as its flag
    table, captures = dataset
    code, _, text = invoke(
        "synth-controller", table, "--captures", captures, "-o", tmp_path / "o", *args
    )
    assert code == 2
    assert text.startswith(start), text


def test_summary_document_is_the_written_controller_json(
    dataset: tuple[Path, Path], tmp_path: Path
) -> None:
    from terrainctl.stages.synth_controller import synth_controller, synth_locomotion

    table, captures = dataset
    summary = synth_controller(table, tmp_path / "ctl", captures=captures, plots=False)
    written = json.loads((tmp_path / "ctl" / "controller.json").read_text())
    assert summary.to_json() == written
    assert summary.files == written["files"] == sorted(summary.files)
    assert "controller.json" in summary.files and "supervisor.png" not in summary.files
    chart = synth_locomotion(tmp_path / "chart", plots=False)
    assert chart.to_json() == json.loads((tmp_path / "chart" / "locomotion.json").read_text())
    assert chart.files == ["chart.dot", "chart.gen", "locomotion.json"]
    assert chart.modes["nontraversable"] == "stop"
