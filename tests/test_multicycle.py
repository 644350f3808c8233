"""k-cycle decisions, terrain × gait labels collapsed back, repeated random splits."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from terrainctl.core.fusion import consecutive_windows
from terrainctl.errors import ConfigError
from terrainctl.io.probs import ProbTable
from terrainctl.stages.evaluate import collapse_classes, multi_cycle

from .learn_tables import invoke, make_samples, write_feature_table


def test_consecutive_windows_stay_inside_a_recording_in_time_order() -> None:
    recordings = np.array(["r1", "r1", "r2", "r1", "r2", "r2", "r2"], dtype=object)
    times = np.array([30, 10, 5, 20, 1, 3, 2], dtype=np.int64)
    windows, left = consecutive_windows(recordings, times, 2)
    # r1 by time: rows 1 (10), 3 (20), 0 (30) → one window, one left;
    # r2 by time: rows 4 (1), 6 (2), 5 (3), 2 (5) → two windows
    assert windows.tolist() == [[1, 3], [4, 6], [5, 2]] and left == 1
    # the core says what is wrong with the value; the CLI names its option
    with pytest.raises(ConfigError, match="^window size 0: must be at least 1$") as info:
        consecutive_windows(recordings, times, 0)
    assert info.value.param == "window size"
    assert str(info.value.spelt("--decision-cycles")) == "--decision-cycles 0: must be at least 1"


def test_three_cycles_multiply_their_probabilities() -> None:
    # two weak cycles for the true class a and one strong wrong one: the product
    # (.6·.6·.2 = .072 vs .4·.4·.8 = .128) goes to b; single-cycle argmax is right 2 of 3
    P = np.array([[0.6, 0.4], [0.6, 0.4], [0.2, 0.8]])  # noqa: N806
    keys = {
        "sample_id": np.array(["s0", "s1", "s2"], dtype=object),
        "recording_id": np.array(["r", "r", "r"], dtype=object),
        "label": np.array(["a", "a", "a"], dtype=object),
        "t_start_ns": np.array([0, 1, 2], dtype=np.int64),
    }
    fused, left = multi_cycle(ProbTable(P, ["a", "b"], keys, "x"), 3)
    np.testing.assert_allclose(fused.P, [[0.072 / 0.2, 0.128 / 0.2]])
    assert left == 0 and fused.keys["sample_id"].tolist() == ["s0"]


def test_collapse_sums_the_gaits_of_a_terrain() -> None:
    P = np.array([[0.1, 0.2, 0.3, 0.4]])  # noqa: N806
    classes = ["rock/g1", "rock/g2", "sand/g1", "sand/g2"]
    keys = {
        "sample_id": np.array(["s"], dtype=object),
        "label": np.array(["sand/g2"], dtype=object),
    }
    out = collapse_classes(ProbTable(P, classes, keys, "x"))
    assert out.classes == ["rock", "sand"]
    np.testing.assert_allclose(out.P, [[0.3, 0.7]])
    assert out.keys["label"].tolist() == ["sand"]


def _with_captures(tmp_path: Path) -> tuple[Path, Path]:
    """A feature table (3 classes × 4 runs × 6 samples) and captures whose params give each
    run a gait: runs 0, 2 → g1; runs 1, 3 → g2."""
    samples = make_samples(seed=4)
    table = write_feature_table(tmp_path / "features" / "synthetic.parquet", samples)
    rids = sorted(set(samples.keys["recording_id"].tolist()))
    rows = [
        {"recording_id": r, "params": json.dumps({"gait": f"g{int(r[-1]) % 2 + 1}"}), "error": None}
        for r in rids
    ]
    cap = tmp_path / "captures"
    cap.mkdir()
    pq.write_table(pa.Table.from_pylist(rows), cap / "recordings.parquet")
    return table, cap


def test_train_repeat_and_label_with(tmp_path: Path) -> None:
    table, _ = _with_captures(tmp_path)
    model = tmp_path / "m.skops"
    code, stdout, message = invoke(
        "train",
        table,
        "-o",
        model,
        "--model",
        "lda",
        "--cv",
        "stratified",
        "--repeat",
        "5",
        "--label-with",
        "gait",
        "--json",
    )
    assert code == 0, message  # ../captures beside the features folder is found
    card = json.loads(stdout)
    assert card["label_with"] == "gait"
    assert card["classes"] == [
        f"{c}/{g}" for c in ("grass", "gravel", "sand") for g in ("g1", "g2")
    ]
    assert card["repeats"]["repeats"] == 5 and card["repeats"]["protocol"] == "stratified"
    # the repeats rate terrain × gait decisions per terrain (seed 001 Table IV)
    assert card["repeats"]["collapsed"] is True
    assert set(card["repeats"]["per_class"]) == {"grass", "gravel", "sand"}
    assert 0 <= card["repeats"]["total"] <= 1
    # scored on the 6 terrain × gait classes, or collapsed back to the 3 terrains
    code, stdout, message = invoke("evaluate", model, table, "--split", "all", "--json")
    assert code == 0, message
    assert len(json.loads(stdout)["classes"]) == 6
    code, stdout, message = invoke(
        "evaluate", model, table, "--split", "all", "--collapse", "--json"
    )
    assert code == 0, message
    assert json.loads(stdout)["classes"] == ["grass", "gravel", "sand"]
    code, stdout, message = invoke(
        "evaluate", model, table, "--split", "all", "--collapse", "--decision-cycles", "3",
        "--json",
    )  # fmt: skip
    report = json.loads(stdout)
    # 12 runs × 6 samples in windows of 3 → 24 decisions
    assert code == 0 and report["n_samples"] == 24 and report["cycles"] == 3
    assert "deprecated" not in message
    # the old name: the same report, and a one-line notice on stderr
    code, old, message = invoke(
        "evaluate", model, table, "--split", "all", "--collapse", "--cycles", "3", "--json"
    )
    assert code == 0 and old == stdout
    assert message.strip() == ("warning: evaluate --cycles is deprecated; use --decision-cycles")
    code, _, message = invoke("evaluate", model, table, "--decision-cycles", "0")
    assert (
        code == 2 and message == "--decision-cycles 0: give 1 or more (1: one decision per sample)"
    )
    code, _, message = invoke("evaluate", model, table, "--split", "all", "--decision-cycles", "7")
    assert code == 2
    assert message == "--decision-cycles 7: no recording has 7 consecutive samples in this split"


def test_train_repeat_cycles_and_its_old_name(tmp_path: Path) -> None:
    table, _ = _with_captures(tmp_path)
    args = ("train", table, "-o", tmp_path / "m.skops", "--model", "lda", "--cv", "stratified",
            "--repeat", "3", "--json")  # fmt: skip
    code, stdout, message = invoke(*args, "--repeat-cycles", "3")
    assert code == 0 and "deprecated" not in message
    new = json.loads(stdout)
    assert new["repeats"]["cycles"] == 3 and new["repeats"]["total_cycles"] is not None
    code, stdout, message = invoke(*args, "--cycles", "3")
    assert code == 0
    assert message.strip() == ("warning: train --cycles is deprecated; use --repeat-cycles")
    old = json.loads(stdout)
    new.pop("fit_time_s"), old.pop("fit_time_s")
    assert old == new
    assert "--cycles" not in invoke("train", "--help")[1]


def test_three_cycle_decisions_beat_one_cycle_on_bounce5(tmp_path: Path) -> None:
    """The bounce5 world's true pitch (no camera: its tracking is tested elsewhere), cut
    into cycles and mapped to FFT-all features; QDA held out by run, one decision per
    cycle vs one per three consecutive cycles of a run."""
    from terrainctl.features.bounce import cycle_features, fft_all_names
    from terrainctl.synthetic import bounce5

    x, rows = [], []
    step = int(bounce5.SIM_HZ / bounce5.CAMERA_HZ)
    for terrain in bounce5.TERRAINS:
        for gait in bounce5.GAITS:
            for run in range(6):
                motion = bounce5.run_motion(0, terrain, gait, run, 9)
                t_ns = np.round(motion.t_s[::step] * 1e9).astype(np.int64)
                edges = np.round(motion.cycle_s * 1e9).astype(np.int64)
                cycles = np.stack([edges[:-1], edges[1:]], axis=1)
                feats = cycle_features(
                    motion.pitch[::step],
                    motion.roll[::step],
                    t_ns,
                    cycles,
                    rate_hz=bounce5.CAMERA_HZ,
                )
                x.append(feats["fft_all"])
                rid = f"{terrain}-{gait}-{run}"
                rows += [(rid, terrain, int(c[0])) for c in cycles]
    names = fft_all_names()
    samples = make_samples()  # only for its Samples container
    samples.X, samples.names = np.vstack(x), names
    samples.keys = {
        "sample_id": np.array([f"{r}-c{i:05d}" for i, (r, _, _) in enumerate(rows)], dtype=object),
        "recording_id": np.array([r for r, _, _ in rows], dtype=object),
        "label": np.array([t for _, t, _ in rows], dtype=object),
        "group": np.array([r for r, _, _ in rows], dtype=object),
        "split": np.array([None] * len(rows), dtype=object),
        "t_start_ns": np.array([t for _, _, t in rows], dtype=np.int64),
        "t_end_ns": np.array([t + 1 for _, _, t in rows], dtype=np.int64),
    }
    table = write_feature_table(tmp_path / "bounce.parquet", samples, extractor="bounce")
    code, stdout, message = invoke(
        "train",
        table,
        "-o",
        tmp_path / "q.skops",
        "--model",
        "qda",
        "--repeat",
        "10",
        "--repeat-cycles",
        "3",
        "--json",
    )
    assert code == 0, message
    r = json.loads(stdout)["repeats"]
    assert r["protocol"] == "grouped" and r["cycles"] == 3
    assert r["total_cycles"] > r["total"] + 0.05, r
