"""A wheeled robot's logs (IMU 50 Hz, wheel joints 15 Hz) → features from the CLI and library."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from terrainctl.cli import app
from terrainctl.errors import ConfigError
from terrainctl.io.feature_tables import join_tables, read_feature_table
from terrainctl.io.synth_writer import write_manifest, write_recording
from terrainctl.stages.features import extract_features, load_params
from terrainctl.stages.ingest import ingest
from terrainctl.synthetic.streams import Stream, SynthRecording, stamps

T0 = 1_700_000_000 * 10**9
SECONDS = 10.2  # 6 windows of 1.7 s
WHEELS = ["left_wheel", "right_wheel"]


def _robot(name: str, label: str, seed: int) -> SynthRecording:
    rng = np.random.default_rng(seed)
    n_imu, n_joints = round(SECONDS * 50), round(SECONDS * 15)
    imu = {
        "orientation": np.tile([0.0, 0.0, 0.0, 1.0], (n_imu, 1)),
        "angular_velocity": rng.normal(scale=0.1, size=(n_imu, 3)),
        "linear_acceleration": rng.normal(scale=0.5, size=(n_imu, 3)) + np.array([0, 0, 9.81]),
    }
    velocity = np.column_stack(
        [
            np.full(n_joints, 0.5),  # left wheel held at 0.5 rad/s
            0.25 + rng.normal(scale=0.01, size=n_joints),
        ]
    )
    effort = np.column_stack([np.full(n_joints, 2.0), np.full(n_joints, 1.0)])
    joints = {"name": WHEELS, "position": np.zeros((n_joints, 0)), "velocity": velocity,
              "effort": effort}  # fmt: skip
    streams = [
        Stream("/imu/data", "imu", stamps(T0, n_imu, 50.0), imu, "imu_link"),
        Stream("/wheels/joint_states", "joint_state", stamps(T0, n_joints, 15.0), joints),
    ]
    return SynthRecording(name, label, streams, split="train", group=name)


@pytest.fixture(scope="module")
def captures(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("wheels")
    recs = [_robot("run_a", "grass", 1), _robot("run_b", "gravel", 2)]
    written = [(write_recording(r, root / "ds"), r) for r in recs]
    write_manifest(root / "ds", written)
    ingest(root / "ds", root / "cap")
    return root / "cap"


def test_default_extractor_per_modality_and_the_join(captures: Path, tmp_path: Path) -> None:
    summaries = extract_features(captures, tmp_path)  # no extractor named: imu and joints
    assert [(s.name, s.samples, dict(s.dropped)) for s in summaries] == [
        ("signal-window@imu", 12, {}), ("signal-window@joints", 12, {})]  # fmt: skip
    imu = read_feature_table(tmp_path / "signal-window@imu.parquet")
    joints = read_feature_table(tmp_path / "signal-window@joints.parquet")
    assert imu.keys["sample_id"].tolist() == joints.keys["sample_id"].tolist()
    assert (imu.keys["t_end_ns"] - imu.keys["t_start_ns"] == 1_700_000_000).all()
    # 12 stats + 12 bands + 3 spectral per channel: 6 axes + |a| + |ω|; 15 axis pairs
    assert imu.X.shape[1] == 8 * 27 + 15
    assert joints.X.shape[1] == 6 * 27 + 6 + 2  # 4 + 2 lr diffs; 6 pairs; 2 ratios
    col = {n: i for i, n in enumerate(joints.names)}
    held = joints.X[:, col["left_wheel_velocity_std"]]
    assert held.tolist() == [0.0] * 12  # the constant wheel is kept, its std 0
    np.testing.assert_allclose(joints.X[:, col["left_wheel_velocity_mean"]], 0.5)
    np.testing.assert_allclose(joints.X[:, col["left_wheel_effort_per_speed"]], 4.0)
    np.testing.assert_allclose(joints.X[:, col["effort_lr_diff_mean"]], 1.0)
    both = join_tables([imu, joints])
    assert len(both) == 12 and both.X.shape[1] == imu.X.shape[1] + joints.X.shape[1]
    assert len(set(both.names)) == len(both.names)


def test_cli_modality_window_hop_and_json(captures: Path, tmp_path: Path) -> None:
    args = ["features", str(captures), "-o", str(tmp_path), "--modality", "imu,joints",
            "--window", "2", "--hop", "1", "--json"]  # fmt: skip
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    doc = {d["extractor"]: d for d in json.loads(result.stdout)}
    # 10.2 s of samples: 2 s windows every 1 s start at 0..8 s → 9 per recording
    assert {k: v["samples"] for k, v in doc.items()} == {
        "signal-window@imu": 18,
        "signal-window@joints": 18,
    }
    meta = pq.read_schema(tmp_path / "signal-window@joints.parquet").metadata
    params = json.loads(meta[b"terrainctl.params"])
    assert (params["modality"], params["window_s"], params["hop_s"]) == ("joints", 2.0, 1.0)
    result = CliRunner().invoke(app, [*args[:4], "--modality", "wheels"])
    assert isinstance(result.exception, ConfigError) and result.exception.exit_code == 2
    assert "--modality 'wheels': not a continuous signal" in str(result.exception)


def test_paper_extractor_reads_the_modality_present(captures: Path, tmp_path: Path) -> None:
    (s,) = extract_features(captures, tmp_path, extractors=["tactile-stats"], modalities=["imu"],
                            window_s=1.7)  # fmt: skip
    assert (s.name, s.samples, s.features) == ("tactile-stats@imu", 12, 24)
    # no --modality: the default ft is absent, so every signal present is read
    names = [s.name for s in extract_features(captures, tmp_path, extractors=["tactile-stats"])]
    assert names == ["tactile-stats@imu", "tactile-stats@joints"]


def test_a_run_writing_no_sample_is_an_error(captures: Path, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"signal-window@imu: 0 samples .*no_whole_window: 2.*"
                       r"shorter --window"):  # fmt: skip
        extract_features(captures, tmp_path, modalities=["imu"], window_s=60.0)
    params = {"tactile-fft": {"samples": 400}}  # the old default: 400 per 1.7 s of 15 Hz
    with pytest.raises(ConfigError, match=r"too_few_samples: 12\).*samples = 0"):
        extract_features(captures, tmp_path, extractors=["tactile-fft"], params=params,
                         modalities=["joints"], window_s=1.7)  # fmt: skip
    with pytest.raises(ConfigError, match="no ft table in the captures"):
        extract_features(captures, tmp_path, modalities=["ft"])
    assert not list(tmp_path.glob("*.parquet"))  # nothing half-written


@pytest.mark.slow
def test_minirocket_same_seed_same_bytes(captures: Path, tmp_path: Path) -> None:
    def run(out: Path, seed: int) -> bytes:
        params = {"minirocket": {"num_kernels": 84, "seed": seed}}
        (s,) = extract_features(captures, out, extractors=["minirocket"], params=params,
                                modalities=["imu"])  # fmt: skip
        assert (s.samples, s.features) == (12, 84)
        return (out / "minirocket@imu.parquet").read_bytes()

    one, two, other = run(tmp_path / "a", 0), run(tmp_path / "b", 0), run(tmp_path / "c", 1)
    assert one == two and one != other
    table = read_feature_table(tmp_path / "a" / "minirocket@imu.parquet")
    assert table.names[0] == "imu_mr0000"
    assert ((table.X >= 0) & (table.X <= 1)).all()  # proportions of positive values


def test_readme_features_toml_example_loads(tmp_path: Path) -> None:
    readme = (Path(__file__).resolve().parents[2] / "docs/commands/features.md").read_text()
    block = readme.split('```toml\n["tactile-stats+fft"]', 1)[1].split("```", 1)[0]
    block = '["tactile-stats+fft"]' + block  # the features.toml example, as printed
    (tmp_path / "features.toml").write_text(block)
    params = load_params(tmp_path / "features.toml")
    assert params["tactile-stats+fft"]["window_s"] == 1.7 and params["signal-window"]["bands"] == 16
    (tmp_path / "bad.toml").write_text("[signal-window]\nbands = 0\n")
    with pytest.raises(ConfigError, match="signal-window/bands: 0 is less than the minimum"):
        load_params(tmp_path / "bad.toml")
