"""Eqs. 7-8 by hand, the energy table of a captures folder, and the energy supervisor."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from terrainctl.core.energy import energy_joules, run_energy
from terrainctl.errors import DatasetError

from .learn_tables import invoke


def test_eq7_by_hand() -> None:
    # 5 samples at 10 Hz, two motors: currents sum to 1, 2, 3, 2, 1 A; V = 7.2 V
    # E = V * sum(i) / f = 7.2 * 9 / 10 = 6.48 J
    t = np.arange(5, dtype=np.int64) * 100_000_000
    current = np.array([[0.5, 0.5], [1.5, 0.5], [2.0, 1.0], [1.0, 1.0], [0.25, 0.75]])
    assert energy_joules(t, current, 7.2) == pytest.approx(6.48)
    run = run_energy(t, current, 7.2, distance_cm=3.0)
    # P = E / (0.4 s) = 16.2 W; Eq. 8: F = 6.48 / 3 = 2.16 J/cm
    assert run.watts == pytest.approx(16.2) and run.joules_per_cm == pytest.approx(2.16)
    with pytest.raises(DatasetError, match="positive distance"):
        run_energy(t, current, 7.2, distance_cm=0.0)


def _captures(root: Path) -> Path:
    """Two terrains × two gaits, one run each: joints tables with effort and manifest params."""
    cap = root / "cap"
    (cap / "joints").mkdir(parents=True)
    rows = []
    # (terrain, gait, current per motor A, distance cm): 10 Hz, 11 samples, 2 motors, 2 cycles
    runs = [
        ("sand", "g1", 1.0, 10.0),
        ("sand", "g2", 2.0, 40.0),
        ("rock", "g1", 1.0, 40.0),
        ("rock", "g2", 1.5, 20.0),
    ]
    for k, (terrain, gait, amps, cm) in enumerate(runs):
        rid = f"r{k}"
        n = 11
        table = pa.table(
            {
                "recording_id": [rid] * n,
                "t_ns": pa.array(np.arange(n) * 100_000_000, pa.int64()),
                "topic": ["/joints"] * n,
                "name": [["m1", "m2"]] * n,
                "position": [[0.0, 0.0]] * n,
                "velocity": [[0.0, 0.0]] * n,
                "effort": [[amps, amps]] * n,
            }
        )
        pq.write_table(table, cap / "joints" / f"{rid}.parquet")
        params = {"distance_cm": cm, "gait": gait, "cycles": 2, "voltage_v": 5.0}
        rows.append(
            {
                "recording_id": rid,
                "source": f"{terrain}/{gait}.mcap",
                "label": terrain,
                "params": json.dumps(params),
                "tables": [("joints", n)],
                "error": None,
                "t_start_ns": 0,
                "t_end_ns": (n - 1) * 100_000_000,
            }
        )
    schema = pa.schema(
        [
            ("recording_id", pa.string()),
            ("source", pa.string()),
            ("label", pa.string()),
            ("params", pa.string()),
            ("tables", pa.map_(pa.string(), pa.int64())),
            ("error", pa.string()),
            ("t_start_ns", pa.int64()),
            ("t_end_ns", pa.int64()),
        ]
    )
    pq.write_table(pa.Table.from_pylist(rows, schema=schema), cap / "recordings.parquet")
    return cap


def test_energy_table_and_the_gait_supervisor(tmp_path: Path) -> None:
    cap = _captures(tmp_path)
    code, stdout, message = invoke("energy", cap, "-o", tmp_path / "e.parquet", "--json")
    assert code == 0, message
    doc = json.loads(stdout)
    by = {(r["terrain"], r["gait"]): r for r in doc["rows"]}
    # sand g1: E = 5 V * (11 * 2 A) / 10 Hz = 11 J over 2 cycles → 16.5 J for 3; 11/10 J/cm
    assert by[("sand", "g1")]["joules"] == pytest.approx(16.5)
    assert by[("sand", "g1")]["joules_per_cm"] == pytest.approx(1.1)
    # sand g2: 22 J / 40 cm = 0.55 J/cm (cheaper); rock g1 11/40 = 0.275 < g2 16.5/20 = 0.825
    assert doc["cheapest"] == {"rock": "g1", "sand": "g2"}
    code, stdout, message = invoke(
        "synth-controller", "--energy", tmp_path / "e.parquet", "-o", tmp_path / "ctl", "--json"
    )
    assert code == 0, message
    ctl = json.loads(stdout)
    assert ctl["performance"] == "energy" and ctl["optimum"] == {"rock": "g1", "sand": "g2"}
    assert ctl["supervisor"]["states"] == {"g1": "g1", "g2": "g2"}
    assert ctl["checks"]["spec_equals_supremal"] is True


def test_energy_without_current_or_distance_is_a_clear_error(tmp_path: Path) -> None:
    cap = tmp_path / "cap"
    cap.mkdir()
    rows = [
        {
            "recording_id": "r0",
            "source": "x.mcap",
            "label": "sand",
            "params": json.dumps({"gait": "g1"}),
            "tables": [],
            "error": None,
        }
    ]
    pq.write_table(pa.Table.from_pylist(rows), cap / "recordings.parquet")
    code, _, message = invoke("energy", cap)
    assert code == 2 and "distance_cm" in message


def test_gait_cycles_and_the_deprecated_cycles(tmp_path: Path) -> None:
    cap = _captures(tmp_path)
    code, stdout, message = invoke("energy", cap, "--gait-cycles", "5", "--json")
    assert code == 0, message
    doc = json.loads(stdout)
    assert set(doc) == {"cycles", "rows", "cheapest", "skipped"}
    assert doc["cycles"] == 5.0 and doc["skipped"] == {}
    by = {(r["terrain"], r["gait"]): r for r in doc["rows"]}
    assert set(by[("sand", "g1")]) == {"terrain", "gait", "runs", "joules", "watts",
                                       "joules_per_cm"}  # fmt: skip
    # sand g1: 11 J over 2 cycles → 27.5 J for 5; J/cm does not depend on the cycles
    assert by[("sand", "g1")]["joules"] == pytest.approx(27.5)
    assert by[("sand", "g1")]["joules_per_cm"] == pytest.approx(1.1)
    # the old spelling still works, with a one-line notice on stderr
    code, old, notice = invoke("energy", cap, "--cycles", "5", "--json")
    assert code == 0 and json.loads(old) == doc
    assert notice.strip() == "warning: energy --cycles is deprecated; use --gait-cycles"
    code, _, message = invoke("energy", cap, "--gait-cycles", "0")
    assert code == 2 and message == "--gait-cycles 0.0: must be positive"
    code, _, message = invoke("energy", cap, "--cycles", "-1")
    assert code == 2 and message == "--cycles -1.0: must be positive"
    code, help_text, _ = invoke("energy", "--help")
    assert "--gait-cycles" in help_text and "--cycles " not in help_text


def test_energy_table_to_json_is_the_written_table(tmp_path: Path) -> None:
    from terrainctl.io.energy_table import read_energy_choice, write_energy
    from terrainctl.stages.energy import energy_table

    table = energy_table(_captures(tmp_path), cycles=3.0)
    write_energy(table, tmp_path / "e.parquet")
    assert pq.read_table(tmp_path / "e.parquet").to_pylist() == table.to_json()["rows"]
    assert read_energy_choice(tmp_path / "e.parquet") == table.cheapest()
    code, _, message = invoke(
        "synth-controller", "--energy", tmp_path / "missing.parquet", "-o", tmp_path / "c"
    )
    assert code == 2 and message.startswith(f"--energy {tmp_path / 'missing.parquet'}: ")
