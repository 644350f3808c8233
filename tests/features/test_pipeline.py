"""features end to end: synthetic logs → ingest → feature tables with known values."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from terrainctl.errors import ConfigError
from terrainctl.features.tactile import tactile_fft, tactile_stats
from terrainctl.io.feature_tables import names_sha256
from terrainctl.io.synth_writer import write_manifest, write_recording
from terrainctl.stages.features import extract_features, load_params
from terrainctl.stages.ingest import ingest
from terrainctl.synthetic.streams import Stream, SynthRecording, stamps

T0 = 1_600_000_000 * 10**9
STEP = 400


def _ft_recording(name: str, label: str, steps: int, seed: int) -> SynthRecording:
    rng = np.random.default_rng(seed)
    n = steps * STEP
    t = stamps(T0 + seed * 10**12, n, 200.0)
    force = rng.normal(size=(n, 3)) + np.array([0.0, 0.0, 20.0])
    torque = rng.normal(size=(n, 3))
    first = np.arange(steps) * STEP
    ev_t = np.stack([t[first], t[first + STEP - 1]], 1).ravel()
    events = {"event": ["step_start", "step_end"] * steps,
              "index": np.repeat(np.arange(steps), 2), "leg": np.zeros(2 * steps, int)}  # fmt: skip
    imu = {"orientation": np.tile([0.0, 0.0, 0.0, 1.0], (n // 2, 1)),
           "angular_velocity": np.zeros((n // 2, 3)),
           "linear_acceleration": np.tile([0.0616, 0.0303, 9.8217], (n // 2, 1))
           + rng.normal(scale=0.1, size=(n // 2, 3))}  # fmt: skip
    streams = [
        Stream("/foot/ft", "wrench", t, {"force": force, "torque": torque}, "foot"),
        Stream("/gait/events", "gait_event", ev_t, events),
        Stream("/imu", "imu", stamps(int(t[0]), n // 2, 100.0), imu),
    ]
    return SynthRecording(name, label, streams, split="train", group=name)


@pytest.fixture(scope="module")
def captures(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("feat")
    recs = [_ft_recording("run_a", "sand", 3, 1), _ft_recording("run_b", "grit", 2, 2)]
    written = [(write_recording(r, root / "ds"), r) for r in recs]
    write_manifest(root / "ds", written)
    ingest(root / "ds", root / "cap")
    return root / "cap"


def test_tactile_steps_from_events_match_direct_computation(captures: Path, tmp_path: Path) -> None:
    (summary,) = extract_features(captures, tmp_path, extractors=["tactile-stats+fft"])
    assert (summary.samples, summary.features, summary.recordings) == (5, 168, 2)
    table = pq.read_table(tmp_path / "tactile-stats+fft.parquet")
    rows = table.to_pylist()
    assert [r["label"] for r in rows] == ["sand"] * 3 + ["grit"] * 2
    assert rows[0]["sample_id"].endswith("-s00000") and rows[2]["sample_id"].endswith("-s00002")
    # step 1 of run_a: samples 400..799 → recompute from the generator's arrays
    rec = _ft_recording("run_a", "sand", 3, 1)
    ft = rec.streams[0]
    window = np.concatenate([ft.fields["force"], ft.fields["torque"]], 1)[STEP : 2 * STEP].T
    stats, _ = tactile_stats(window[None])
    want = np.concatenate([stats, tactile_fft(window[None])], axis=1)[0]
    got = np.array([rows[1][c] for c in table.column_names[7:]])
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert (
        rows[1]["t_start_ns"] == ft.t_ns[STEP] and rows[1]["t_end_ns"] == ft.t_ns[2 * STEP - 1] + 1
    )
    meta = table.schema.metadata
    assert meta[b"terrainctl.extractor"] == b"tactile-stats+fft"
    assert json.loads(meta[b"terrainctl.params"])["samples"] == 0  # native: 400 per step
    assert meta[b"terrainctl.feature_names_sha256"].decode() == names_sha256(table.column_names[7:])


def test_windows_share_ids_across_modalities(captures: Path, tmp_path: Path) -> None:
    params = {"tactile-stats": {"segmentation": "window", "window_s": 1.0, "hop_s": 0.5,
                                "samples": 0},
              "tactile-fft": {"modality": "imu", "window_s": 1.0, "hop_s": 0.5, "samples": 0,
                              "fft_bins": 10}}  # fmt: skip
    extract_features(captures, tmp_path, extractors=["tactile-stats", "tactile-fft"], params=params)
    ft = pq.read_table(tmp_path / "tactile-stats.parquet").to_pylist()
    imu = pq.read_table(tmp_path / "tactile-fft.parquet").to_pylist()
    key = {(r["sample_id"], r["t_start_ns"], r["t_end_ns"]) for r in ft}
    assert key == {(r["sample_id"], r["t_start_ns"], r["t_end_ns"]) for r in imu}
    # 6 s and 4 s of samples (the last one's 5 ms period counted); 1 s windows every 0.5 s:
    # starts 0..5 s and 0..3 s
    assert len(ft) == 11 + 7


def test_accel_trial_removes_the_bias(captures: Path, tmp_path: Path) -> None:
    extract_features(captures, tmp_path, extractors=["accel-trial"])
    rows = pq.read_table(tmp_path / "accel-trial.parquet").to_pylist()
    assert len(rows) == 2
    for row in rows:
        assert abs(row["az_mean"]) < 0.02 and row["az_std"] == pytest.approx(0.1, rel=0.1)


def test_jobs_do_not_change_the_bytes(captures: Path, tmp_path: Path) -> None:
    extract_features(captures, tmp_path / "one", extractors=["tactile-stats+fft"], jobs=1)
    extract_features(captures, tmp_path / "two", extractors=["tactile-stats+fft"], jobs=2)
    one = (tmp_path / "one" / "tactile-stats+fft.parquet").read_bytes()
    assert one == (tmp_path / "two" / "tactile-stats+fft.parquet").read_bytes()


def test_bad_parameters_and_unknown_extractors(captures: Path, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="unknown \\(available"):
        extract_features(captures, tmp_path, extractors=["nope"])
    config = tmp_path / "features.toml"
    config.write_text("[depth-quadtree]\nlevel = 9\n")
    with pytest.raises(ConfigError, match="depth-quadtree/level: 9 is greater than the maximum"):
        load_params(config)
    with pytest.raises(ConfigError, match="unknown parameter"):
        extract_features(captures, tmp_path, extractors=["accel-trial"],
                         params={"accel-trial": {"levels": 2}})  # fmt: skip


def test_bounce_cycles_from_a_simulated_run(tmp_path: Path) -> None:
    from terrainctl.synthetic.bounce5 import generate

    rec = next(generate(0, "small"))
    write_recording(rec, tmp_path / "ds")
    ingest(tmp_path / "ds", tmp_path / "cap")
    (summary,) = extract_features(tmp_path / "cap", tmp_path / "f", extractors=["bounce"])
    cycles = rec.params["cycles"]
    # the paper's feature space by default: 15 |FFT| bins of the bounce, no gait roll
    assert summary.samples == cycles and summary.features == 15
    rows = pq.read_table(tmp_path / "f" / "bounce.parquet").to_pylist()
    assert not any(name.startswith("roll_") for name in rows[0])
    (with_roll,) = extract_features(
        tmp_path / "cap", tmp_path / "g", extractors=["bounce"], params={"bounce": {"roll": True}}
    )
    assert with_roll.features == 15 + 3
    assert [r["sample_id"][-6:] for r in rows] == [f"c{k:05d}" for k in range(int(cycles))]
    assert all(r["label"] == rec.label for r in rows)
