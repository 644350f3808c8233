"""terrainctl simulate on a hand-made controller, probability table, report and route: the
replay summary, timeline, sweep and distance table computed by hand, and the errors."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from terrainctl.io.documents import validate
from terrainctl.io.probs import ProbTable, write_probs

from .learn_tables import invoke

PNG = b"\x89PNG\r\n\x1a\n"
LIFT = 0.8


def controller_doc(terrains: tuple[str, ...] = ("a", "b")) -> dict[str, Any]:
    """a → V08 (0.8), b → V06 (0.6), one event per terrain, initial V08."""
    optimum = {"a": 0.8, "b": 0.6}
    states = {"V08": 0.8, "V06": 0.6}
    target = {"a": "V08", "b": "V06"}
    events = {t: {"state": target[t], "terrains": [t]} for t in terrains}
    return {
        "terrainctl_version": "0",
        "lift": LIFT,
        "axis": "z",
        "events": "per-class",
        "normalisation": "per-lift min-max",
        "speed_tables": {
            str(LIFT): {
                "speeds": [0.6, 0.8],
                "performance": {"a": [0.3, 0.1], "b": [0.2, 0.4]},
                "optimum": optimum,
            }
        },
        "optimum": {t: optimum[t] for t in terrains},
        "supervisor": {
            "states": states,
            "events": events,
            "terrain_event": {t: t for t in terrains},
            "transitions": [[x, e, v["state"]] for x in states for e, v in events.items()],
            "initial": "V08",
            "marked": list(states),
        },
        "checks": {},
        "explanation": "",
        "files": ["controller.json"],
    }


def write_controller(directory: Path, terrains: tuple[str, ...] = ("a", "b")) -> Path:
    doc = controller_doc(terrains)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "controller.json"
    validate(doc, "controller", path)
    path.write_text(json.dumps(doc, indent=2))
    return directory


def write_perfect_probs(path: Path) -> Path:
    """Held-out (test) rows predict their own class; train rows all predict the other
    class, so a perfect raw stream also shows that only the test split is drawn from."""
    labels, splits, rows = [], [], []
    for label, own in (("a", [0.9, 0.1]), ("b", [0.2, 0.8])):
        for _ in range(6):
            labels.append(label)
            splits.append("test")
            rows.append(own)
        for _ in range(4):
            labels.append(label)
            splits.append("train")
            rows.append(own[::-1])
    n = len(labels)
    table = ProbTable(
        P=np.array(rows, dtype=np.float64),
        classes=["a", "b"],
        keys={
            "sample_id": np.array([f"s{i}" for i in range(n)], dtype=object),
            "label": np.array(labels, dtype=object),
            "split": np.array(splits, dtype=object),
        },
        source="hand",
    )
    write_probs(table, path)
    return path


def write_route(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


ROUTE_ABA = """
name = "a-b-a"
[[segment]]
terrain = "a"
duration_s = 5.0
[[segment]]
terrain = "b"
samples = 10
[[segment]]
terrain = "a"
duration_s = 5.0
"""


def write_report(path: Path, confusion: list[list[int]]) -> Path:
    c = np.array(confusion)
    n = int(c.sum())
    accuracy = float(np.trace(c) / n)
    per_class = {}
    for i, name in enumerate(("a", "b")):
        precision = float(c[i, i] / c[:, i].sum()) if c[:, i].sum() else 0.0
        recall = float(c[i, i] / c[i].sum()) if c[i].sum() else 0.0
        f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
        per_class[name] = {
            "precision": precision,
            "recall": recall,
            "f1": f1,
            "support": int(c[i].sum()),
        }
    doc = {
        "terrainctl_version": "0",
        "source": "vision",
        "model": None,
        "split": "test",
        "n_samples": n,
        "classes": ["a", "b"],
        "confusion": confusion,
        "accuracy": accuracy,
        "macro_precision": float(np.mean([v["precision"] for v in per_class.values()])),
        "macro_recall": float(np.mean([v["recall"] for v in per_class.values()])),
        "macro_f1": float(np.mean([v["f1"] for v in per_class.values()])),
        "per_class": per_class,
        "absent": [],
        "ece": 0.05,
        "pairing": None,
        "gates": [],
        "baseline": None,
        "passed": True,
        "failures": [],
    }
    validate(doc, "report", path)
    path.write_text(json.dumps(doc))
    return path


@pytest.fixture
def setup(tmp_path: Path) -> dict[str, Path]:
    return {
        "controller": write_controller(tmp_path / "ctl"),
        "probs": write_perfect_probs(tmp_path / "probs.parquet"),
        "route": write_route(tmp_path / "route.toml", ROUTE_ABA),
    }


def simulate(s: dict[str, Path], *args: str | Path, source: tuple[Any, ...] | None = None) -> Any:
    src = ("--probs", s["probs"]) if source is None else source
    code, stdout, message = invoke(
        "simulate", "--controller", s["controller"], "--route", s["route"], *src,
        "--rate", "2", "--json", *args,
    )  # fmt: skip
    assert code == 0, message
    return json.loads(stdout)


# --- the hand-computed replay -----------------------------------------------------------
#
# Route a × 10, b × 10, a × 10 at 2 Hz (duration_s 5 × 2 Hz = 10 samples); perfect
# held-out predictions, so raw == truth: a (t 0-9), b (t 10-19), a (t 20-29).
# Vote window 3 needs 2 of the last 3 decisions:
#   t=10: a a b → a (wrong)   t=11: a b b → b
#   t=20: b b a → b (wrong)   t=21: b a a → a
# so 2 wrong frames of 30: filtered accuracy 28/30, each change caught at its 2nd frame
# (delay 1 = (3-1)/2), the supervisor's state follows the filtered class: V08 × 11,
# V06 × 10, V08 × 9 → 2 gait switches and 2 frames (1.0 s at 2 Hz) in a wrong gait.


def test_vote_replay_by_hand(setup: dict[str, Path]) -> None:
    result = simulate(setup, "--filter", "vote", "--window", "3")
    s = result["summary"]
    assert result["filter"] == "vote"
    assert result["window"] == 3
    assert result["classifier"] == "hand"
    assert s["samples"] == 30
    assert s["rate_hz"] == 2.0
    assert s["duration_s"] == 15.0
    assert s["raw_accuracy"] == 1.0
    assert s["filtered_accuracy"] == pytest.approx(28 / 30)
    assert s["changes"] == [
        {"at_s": 5.0, "terrain": "b", "delay_frames": 1, "delay_s": 0.5},
        {"at_s": 10.0, "terrain": "a", "delay_frames": 1, "delay_s": 0.5},
    ]
    assert s["mean_delay_frames"] == 1.0
    assert s["missed_changes"] == 0
    assert s["raw_switches"] == 2
    assert s["filtered_switches"] == 2
    assert s["gait_switches"] == 2
    assert s["wrong_gait_s"] == pytest.approx(2 / 2)
    assert s["wrong_gait_fraction"] == pytest.approx(2 / 30)


def test_no_filter_replay(setup: dict[str, Path]) -> None:
    s = simulate(setup, "--filter", "none")["summary"]
    assert s["raw_accuracy"] == 1.0
    assert s["filtered_accuracy"] == 1.0
    assert s["mean_delay_frames"] == 0.0
    assert [c["delay_frames"] for c in s["changes"]] == [0, 0]
    assert s["wrong_gait_s"] == 0.0
    assert s["gait_switches"] == 2


def test_consecutive_replay(setup: dict[str, Path]) -> None:
    # 3 in a row: caught at the 3rd frame of each change → 2 wrong frames per change
    s = simulate(setup, "--filter", "consecutive", "--window", "3")["summary"]
    assert s["filtered_accuracy"] == pytest.approx(26 / 30)
    assert s["mean_delay_frames"] == 2.0
    assert s["wrong_gait_s"] == pytest.approx(4 / 2)


def test_route_rate_overrides_the_option(setup: dict[str, Path], tmp_path: Path) -> None:
    route = write_route(
        tmp_path / "r4.toml",
        'rate_hz = 4.0\n[[segment]]\nterrain = "a"\nduration_s = 2.5\n'
        '[[segment]]\nterrain = "b"\nduration_s = 1.0\n',
    )
    s = simulate({**setup, "route": route}, "--filter", "none")["summary"]
    assert s["rate_hz"] == 4.0
    assert s["samples"] == 10 + 4
    assert s["changes"] == [{"at_s": 2.5, "terrain": "b", "delay_frames": 0, "delay_s": 0.0}]


def test_operator_events_are_for_a_locomotion_chart(setup: dict[str, Path], tmp_path: Path) -> None:
    route = write_route(tmp_path / "op.toml", "[[operator]]\nat_s = 2.0\n")
    code, _, message = invoke(
        "simulate", "--controller", setup["controller"], "--route", route, "--probs", setup["probs"]
    )
    assert code == 2 and "[[operator]] events script a locomotion chart" in message


def test_human_readable_output(setup: dict[str, Path]) -> None:
    code, stdout, message = invoke(
        "simulate", "--controller", setup["controller"], "--route", setup["route"],
        "--probs", setup["probs"], "--rate", "2", "--window", "3",
    )  # fmt: skip
    assert code == 0, message
    assert "0.9333" in stdout  # filtered accuracy 28/30
    assert "1.0 frames (0.50 s)" in stdout


# --- --confusion ------------------------------------------------------------------------


def test_confusion_report_is_deterministic_per_seed(setup: dict[str, Path], tmp_path: Path) -> None:
    report = write_report(tmp_path / "report.json", [[7, 3], [2, 8]])
    src = ("--confusion", report)
    first = simulate(setup, "--seed", "5", "-o", tmp_path / "t1.parquet", source=src)
    again = simulate(setup, "--seed", "5", "-o", tmp_path / "t2.parquet", source=src)
    other = simulate(setup, "--seed", "6", "-o", tmp_path / "t3.parquet", source=src)
    assert first["classifier"] == "vision"
    assert first["summary"] == again["summary"]
    raw = [pq.read_table(tmp_path / f"t{i}.parquet")["raw"].to_pylist() for i in (1, 2, 3)]
    assert raw[0] == raw[1]
    assert raw[0] != raw[2]
    assert set(raw[0]) <= {"a", "b"}
    assert first["seed"] == 5
    assert other["seed"] == 6


def test_confusion_report_identical_json(setup: dict[str, Path], tmp_path: Path) -> None:
    report = write_report(tmp_path / "report.json", [[7, 3], [2, 8]])
    outputs = []
    for _ in range(2):
        code, stdout, message = invoke(
            "simulate", "--controller", setup["controller"], "--route", setup["route"],
            "--confusion", report, "--rate", "2", "--seed", "11", "--filter", "hmm", "--json",
        )  # fmt: skip
        assert code == 0, message
        outputs.append(stdout)
    assert outputs[0] == outputs[1]


def test_perfect_confusion_replays_like_perfect_probs(
    setup: dict[str, Path], tmp_path: Path
) -> None:
    report = write_report(tmp_path / "report.json", [[5, 0], [0, 5]])
    s = simulate(setup, "--window", "3", source=("--confusion", report))["summary"]
    assert s["raw_accuracy"] == 1.0
    assert s["filtered_accuracy"] == pytest.approx(28 / 30)


# --- timeline, sweep, plot --------------------------------------------------------------


def test_timeline_parquet(setup: dict[str, Path], tmp_path: Path) -> None:
    path = tmp_path / "timeline.parquet"
    result = simulate(setup, "--window", "3", "-o", path)
    assert result["timeline"] == str(path)
    table = pq.read_table(path)
    assert table.column_names == [
        "t_ns",
        "segment",
        "true",
        "raw",
        "filtered",
        "state",
        "v_down",
        "setting",
    ]
    assert table.num_rows == 30
    assert table.schema.field("t_ns").type == pa.int64()
    t = table["t_ns"].to_pylist()
    assert t == [i * 500_000_000 for i in range(30)]
    assert table["segment"].to_pylist() == [0] * 10 + [1] * 10 + [2] * 10
    truth = ["a"] * 10 + ["b"] * 10 + ["a"] * 10
    assert table["true"].to_pylist() == truth
    assert table["raw"].to_pylist() == truth
    assert table["filtered"].to_pylist() == ["a"] * 11 + ["b"] * 10 + ["a"] * 9
    assert table["state"].to_pylist() == ["V08"] * 11 + ["V06"] * 10 + ["V08"] * 9
    assert table["v_down"].to_pylist() == [0.8] * 11 + [0.6] * 10 + [0.8] * 9


def test_sweep_windows_and_plot(setup: dict[str, Path], tmp_path: Path) -> None:
    plot = tmp_path / "sweep.png"
    result = simulate(setup, "--sweep-window", "1..7", "--plot", plot)
    sweep = result["sweep"]
    assert [row["window"] for row in sweep] == [1, 3, 5, 7]
    # window N: each of the 2 changes is caught (N-1)/2 frames late (seed 002 Table 4),
    # costing that many wrong frames
    for row in sweep:
        n = row["window"]
        delay = (n - 1) // 2
        assert row["mean_delay_frames"] == delay
        assert row["mean_delay_s"] == delay / 2
        assert row["filtered_accuracy"] == pytest.approx((30 - 2 * delay) / 30)
        assert row["wrong_gait_fraction"] == pytest.approx(2 * delay / 30)
    assert plot.read_bytes()[:8] == PNG
    # two local processes replay the windows: the same rows, in window order
    assert simulate(setup, "--sweep-window", "1..7", "--jobs", "2")["sweep"] == sweep


def test_sweep_all_sizes_for_consecutive(setup: dict[str, Path]) -> None:
    result = simulate(setup, "--filter", "consecutive", "--sweep-window", "2..4")
    assert [row["window"] for row in result["sweep"]] == [2, 3, 4]
    assert [row["mean_delay_frames"] for row in result["sweep"]] == [1.0, 2.0, 3.0]


# --- --trials: distance walked ----------------------------------------------------------


def write_trials(captures: Path) -> Path:
    """Gait-grid captures. Speeds (cm/s) at v_lift 0.8:
    a: v_down 0.8 → mean(40/10, 60/10) = 5.0, v_down 0.6 → 30/10 = 3.0
    b: v_down 0.8 → 10/10 = 1.0, 0.6 → 20/10 = 2.0, 0.7 → 50/10 = 5.0
    plus trials that must be ignored: another lift, an error, missing params."""
    rows: list[tuple[str, str | None, dict[str, Any] | None]] = [
        ("a", None, {"v_lift": 0.8, "v_down": 0.8, "distance_cm": 40, "duration_s": 10}),
        ("a", None, {"v_lift": 0.8, "v_down": 0.8, "distance_cm": 60, "duration_s": 10}),
        ("a", None, {"v_lift": 0.8, "v_down": 0.6, "distance_cm": 30, "duration_s": 10}),
        ("b", None, {"v_lift": 0.8, "v_down": 0.8, "distance_cm": 10, "duration_s": 10}),
        ("b", None, {"v_lift": 0.8, "v_down": 0.6, "distance_cm": 20, "duration_s": 10}),
        ("b", None, {"v_lift": 0.8, "v_down": 0.7, "distance_cm": 50, "duration_s": 10}),
        ("a", None, {"v_lift": 0.5, "v_down": 0.8, "distance_cm": 999, "duration_s": 1}),
        ("a", "crashed", {"v_lift": 0.8, "v_down": 0.8, "distance_cm": 999, "duration_s": 1}),
        ("b", None, {"v_lift": 0.8, "v_down": 0.6}),
        ("b", None, None),
    ]
    captures.mkdir(parents=True, exist_ok=True)
    table = pa.table(
        {
            "recording_id": pa.array([f"r{i}" for i in range(len(rows))], pa.string()),
            "label": pa.array([r[0] for r in rows], pa.string()),
            "error": pa.array([r[1] for r in rows], pa.string()),
            "params": pa.array([None if r[2] is None else json.dumps(r[2]) for r in rows]),
        }
    )
    pq.write_table(table, captures / "recordings.parquet")
    return captures


def test_distance_table_by_hand(setup: dict[str, Path], tmp_path: Path) -> None:
    captures = write_trials(tmp_path / "captures")
    result = simulate(setup, "--window", "3", "--trials", captures)
    # states (vote 3): V08 t 0-10, V06 t 11-20, V08 t 21-29; each frame is 0.5 s
    # segment a (t 0-9):   10 × V08 (5.0 cm/s) × 0.5 s = 25.0 cm
    # segment b (t 10-19): V08 (1.0) + 9 × V06 (2.0) → (1 + 18) × 0.5 = 9.5 cm
    # segment a (t 20-29): V06 (3.0) + 9 × V08 (5.0) → (3 + 45) × 0.5 = 24.0 cm
    # best / worst over 5 s: a 5.0 (0.8) / 3.0 (0.6); b 5.0 (0.7) / 1.0 (0.8)
    expected = [
        ("a", 25.0, 25.0, 0.8, 15.0, 0.6),
        ("b", 9.5, 25.0, 0.7, 5.0, 0.8),
        ("a", 24.0, 25.0, 0.8, 15.0, 0.6),
    ]
    rows = result["distance"]
    assert len(rows) == 3
    for row, (terrain, walked, best, best_v, worst, worst_v) in zip(rows, expected, strict=True):
        assert row["terrain"] == terrain
        assert row["duration_s"] == 5.0
        assert row["controller_cm"] == pytest.approx(walked)
        assert row["best_cm"] == pytest.approx(best)
        assert row["best_v_down"] == best_v
        assert row["worst_cm"] == pytest.approx(worst)
        assert row["worst_v_down"] == worst_v
        assert row["controller_cm_s"] == pytest.approx(walked / 5)
        assert row["best_cm_s"] == pytest.approx(best / 5)
        assert row["worst_cm_s"] == pytest.approx(worst / 5)
    # seed 000 Tables 5-6 over the 3 segments, σ with N - 1:
    # distance best - worst [10, 20, 10]: μ 13.33, σ sqrt(66.67 / 2) = 5.774
    # distance best - controller [0, 15.5, 1]: μ 5.5, σ sqrt(150.5 / 2) = 8.675
    # speed = distance / 5 s: best - worst [2, 4, 2], best - controller [0, 3.1, 0.2]
    summary = result["distance_summary"]
    assert summary["segments"] == 3
    expected_stats = {
        ("distance_cm", "best_minus_worst"): (10.0, 20.0, 40 / 3, (200 / 3 / 2) ** 0.5),
        ("distance_cm", "best_minus_controller"): (0.0, 15.5, 5.5, (150.5 / 2) ** 0.5),
        ("speed_cm_s", "best_minus_worst"): (2.0, 4.0, 8 / 3, (200 / 3 / 2) ** 0.5 / 5),
        ("speed_cm_s", "best_minus_controller"): (0.0, 3.1, 1.1, (150.5 / 2) ** 0.5 / 5),
    }
    for (what, key), values in expected_stats.items():
        got = summary[what][key]
        assert [got[k] for k in ("min", "max", "mean", "std")] == pytest.approx(values)
    code, stdout, _ = invoke(
        "simulate", "--controller", setup["controller"], "--route", setup["route"],
        "--probs", setup["probs"], "--rate", "2", "--window", "3", "--trials", captures,
    )  # fmt: skip
    assert code == 0
    assert "Tables 5-6" in stdout and "5.77" in stdout and "8.67" in stdout


def test_trials_at_another_lift_only(setup: dict[str, Path], tmp_path: Path) -> None:
    captures = tmp_path / "caps"
    captures.mkdir()
    params = json.dumps({"v_lift": 0.5, "v_down": 0.8, "distance_cm": 1, "duration_s": 1})
    pq.write_table(
        pa.table({"label": ["a"], "error": pa.array([None], pa.string()), "params": [params]}),
        captures / "recordings.parquet",
    )
    code, _, text = invoke(
        "simulate", "--controller", setup["controller"], "--route", setup["route"],
        "--probs", setup["probs"], "--trials", captures,
    )  # fmt: skip
    assert code == 2
    assert "v_lift 0.8" in text


# --- errors -----------------------------------------------------------------------------


def _run(s: dict[str, Path], *args: str | Path) -> tuple[int, str]:
    code, _, text = invoke("simulate", "--controller", s["controller"], "--route", s["route"],
                           *args)  # fmt: skip
    return code, text


def test_route_terrain_unknown_to_the_classifier(setup: dict[str, Path], tmp_path: Path) -> None:
    route = write_route(tmp_path / "c.toml", '[[segment]]\nterrain = "c"\nsamples = 3\n')
    code, text = _run({**setup, "route": route}, "--probs", setup["probs"])
    assert code == 2
    assert "not a class" in text
    assert "'c'" in text


def test_route_segment_without_length(setup: dict[str, Path], tmp_path: Path) -> None:
    route = write_route(
        tmp_path / "bad.toml",
        '[[segment]]\nterrain = "a"\nsamples = 3\n[[segment]]\nterrain = "b"\n',
    )
    code, text = _run({**setup, "route": route}, "--probs", setup["probs"])
    assert code == 2
    assert "route.schema.json" in text
    assert "segment/1" in text


def test_route_not_toml(setup: dict[str, Path], tmp_path: Path) -> None:
    route = write_route(tmp_path / "bad.toml", "[[segment]\n")
    code, text = _run({**setup, "route": route}, "--probs", setup["probs"])
    assert code == 2
    assert "route TOML" in text


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--window", "4"), "--window 4: even windows"),
        (("--window", "0"), "--window 0: must be at least 1"),
        (("--filter", "consecutive", "--window", "0"), "--window 0: must be at least 1"),
        (("--filter", "median"), "--filter 'median': unknown"),
        (("--filter", "hmm", "--stickiness", "1.0"), "--stickiness 1.0: must be between"),
        (("--stream", "taped"), "--stream 'taped': unknown (use auto, recorded, drawn)"),
        (("--sweep-window", "7..1"), "--sweep-window"),
        (("--sweep-window", "x"), "--sweep-window"),
        (("--sweep-window", "2..2"), "no odd window"),
        (("--plot", "x.png"), "--plot draws the --sweep-window"),
    ],
    ids=[
        "even",
        "zero",
        "zero-run",
        "filter",
        "stickiness",
        "stream",
        "reversed",
        "garbage",
        "no-odd",
        "plot-alone",
    ],
)
def test_bad_options(setup: dict[str, Path], args: tuple[str, ...], message: str) -> None:
    code, text = _run(setup, "--probs", setup["probs"], *args)
    assert code == 2
    assert text.startswith(message) if message.startswith("--") else message in text


def test_classifier_sources(setup: dict[str, Path], tmp_path: Path) -> None:
    report = write_report(tmp_path / "report.json", [[7, 3], [2, 8]])
    for args in ((), ("--probs", setup["probs"], "--confusion", report)):
        code, text = _run(setup, *args)
        assert code == 2
        assert "exactly one" in text
    # --model without --features
    code, text = _run(setup, "--model", tmp_path / "m.skops")
    assert code == 2
    assert "exactly one" in text


def test_controller_without_an_event_for_a_class(setup: dict[str, Path], tmp_path: Path) -> None:
    controller = write_controller(tmp_path / "ctl-a", terrains=("a",))
    route = write_route(tmp_path / "a.toml", '[[segment]]\nterrain = "a"\nsamples = 3\n')
    code, text = _run(
        {**setup, "controller": controller, "route": route}, "--probs", setup["probs"]
    )
    assert code == 2
    assert "no event" in text
    assert "b" in text


def test_missing_controller(setup: dict[str, Path], tmp_path: Path) -> None:
    code, text = _run({**setup, "controller": tmp_path / "nowhere"}, "--probs", setup["probs"])
    assert code == 2
    assert "synth-controller" in text


def test_one_segment_route(setup: dict[str, Path], tmp_path: Path) -> None:
    # no terrain change: nothing to detect, every frame right
    route = write_route(tmp_path / "one.toml", '[[segment]]\nterrain = "b"\nsamples = 8\n')
    s = simulate({**setup, "route": route}, "--window", "3")["summary"]
    assert s["samples"] == 8
    assert s["changes"] == []
    assert s["mean_delay_frames"] is None
    assert s["missed_changes"] == 0
    assert s["filtered_accuracy"] == 1.0


def test_report_without_decisions_of_a_route_terrain(
    setup: dict[str, Path], tmp_path: Path
) -> None:
    report = write_report(tmp_path / "report.json", [[5, 0], [0, 0]])
    code, text = _run(setup, "--confusion", report)
    assert code == 2
    assert "no held-out decisions of 'b'" in text


def test_trials_lacking_a_speed_the_supervisor_uses(setup: dict[str, Path], tmp_path: Path) -> None:
    captures = tmp_path / "caps"
    captures.mkdir()
    trials = [("a", 0.8), ("a", 0.6), ("b", 0.8)]  # no b at 0.6, where V06 walks b
    params = [
        json.dumps({"v_lift": 0.8, "v_down": v, "distance_cm": 10, "duration_s": 10})
        for _, v in trials
    ]
    pq.write_table(
        pa.table(
            {
                "label": [t for t, _ in trials],
                "error": pa.array([None] * 3, pa.string()),
                "params": params,
            }
        ),
        captures / "recordings.parquet",
    )
    code, text = _run(setup, "--probs", setup["probs"], "--window", "3", "--trials", captures)
    assert code == 2
    assert "no trial of 'b' at v_down 0.6" in text


# --- recorded stream, in-sample tables --------------------------------------------------


def write_run_probs(path: Path, *, split: str = "test") -> Path:
    """One test run per class, rows written out of time order. Run ra (a) predicts, in
    time order, a a b b a a a a a a; run rb (b) predicts b throughout."""
    order = {"ra": "aabbaaaaaa", "rb": "bbbbbbbbbb"}
    rows = [(rid, t, p) for rid, seq in order.items() for t, p in enumerate(seq)]
    rows = rows[::-1]  # the table's row order is not the time order
    n = len(rows)
    table = ProbTable(
        P=np.array([[0.9, 0.1] if p == "a" else [0.1, 0.9] for _, _, p in rows]),
        classes=["a", "b"],
        keys={
            "sample_id": np.array([f"{rid}-{t:02d}" for rid, t, _ in rows], dtype=object),
            "recording_id": np.array([rid for rid, _, _ in rows], dtype=object),
            "label": np.array([rid[1] for rid, _, _ in rows], dtype=object),
            "split": np.array([split] * n, dtype=object),
            "t_start_ns": np.array([t * 10**9 for _, t, _ in rows], dtype=np.int64),
            "t_end_ns": np.array([t * 10**9 + 1 for _, t, _ in rows], dtype=np.int64),
        },
        source="runs",
    )
    write_probs(table, path)
    return path


def test_recorded_stream_is_the_default_and_the_sweep_shows_both(
    setup: dict[str, Path], tmp_path: Path
) -> None:
    probs = write_run_probs(tmp_path / "runs.parquet")
    for seed in range(4):
        result = simulate(setup, "--window", "3", "--seed", str(seed), source=("--probs", probs))
        # each 10-frame a segment reads the whole 10-frame run ra (a rotation of it): 8 of
        # 10 right, whatever the start; b is always right → 26 / 30
        assert result["stream"] == "recorded" and result["in_sample"] is False
        assert result["summary"]["raw_accuracy"] == pytest.approx(26 / 30)
    drawn = simulate(setup, "--stream", "drawn", source=("--probs", probs))
    assert drawn["stream"] == "drawn"
    result = simulate(setup, "--sweep-window", "1..3", source=("--probs", probs))
    for row in result["sweep"]:
        assert set(row["streams"]) == {"recorded", "drawn"}
        assert row["filtered_accuracy"] == row["streams"]["recorded"]["filtered_accuracy"]
    # window 1 of the recorded stream is the raw one; a vote of 3 keeps the block "b b"
    assert result["sweep"][0]["streams"]["recorded"]["filtered_accuracy"] == pytest.approx(26 / 30)
    code, _, message = invoke(
        "simulate", "--controller", setup["controller"], "--route", setup["route"],
        "--probs", setup["probs"], "--stream", "recorded",
    )  # fmt: skip
    assert code == 2 and message.startswith("--stream recorded:") and "drawn stream" in message


def test_a_table_without_a_test_split_is_refused_or_flagged(
    setup: dict[str, Path], tmp_path: Path
) -> None:
    probs = write_run_probs(tmp_path / "train.parquet", split="train")
    code, _, message = invoke(
        "simulate", "--controller", setup["controller"], "--route", setup["route"],
        "--probs", probs,
    )  # fmt: skip
    assert code == 2 and "no test split" in message and "--in-sample" in message
    result = simulate(setup, "--in-sample", source=("--probs", probs))
    assert result["in_sample"] is True
    code, stdout, message = invoke(
        "simulate", "--controller", setup["controller"], "--route", setup["route"],
        "--probs", probs, "--in-sample",
    )  # fmt: skip
    assert code == 0 and "IN-SAMPLE" in stdout and "IN-SAMPLE" in message


def test_result_to_json_is_what_simulate_json_prints(
    setup: dict[str, Path], tmp_path: Path
) -> None:
    from terrainctl.stages.simulate import simulate as run

    captures = write_trials(tmp_path / "captures")
    timeline = tmp_path / "t.parquet"
    args = ("--window", "3", "--sweep-window", "1..5", "--trials", captures, "-o", timeline)
    printed = simulate(setup, *args)
    result = run(
        setup["controller"], setup["route"], probs=setup["probs"], window=3, rate_hz=2.0,
        windows=[1, 3, 5], trials=captures, timeline=timeline,
    )  # fmt: skip
    assert result.to_json() == printed
    assert result.summary.filtered_accuracy == pytest.approx(28 / 30)
    assert [row.window for row in result.sweep or []] == [1, 3, 5]
    assert result.distance is not None and result.distance[1].controller_cm == pytest.approx(9.5)
    assert result.distance_summary is not None and result.distance_summary.segments == 3
    # what was not asked for is left out of the document, not printed as null
    bare = run(setup["controller"], setup["route"], probs=setup["probs"], rate_hz=2.0)
    assert set(bare.to_json()) == {"route", "controller", "classifier", "stream", "in_sample",
                                   "filter", "window", "seed", "summary"}  # fmt: skip
    assert set(bare.to_json()["summary"]) == {
        "stream", "samples", "rate_hz", "duration_s", "raw_accuracy", "filtered_accuracy",
        "changes", "mean_delay_frames", "missed_changes", "raw_switches", "filtered_switches",
        "gait_switches", "wrong_gait_s", "wrong_gait_fraction",
    }  # fmt: skip
