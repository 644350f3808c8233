"""Real wheeled-robot logs (../shared/realterrain/vulpi): ingest → features → joined windows.

Three short runs of three terrains (IMU 50 Hz, wheel joints 15 Hz), 1.7 s non-overlapping
windows, from the CLI. Skipped when the data set is absent (it is not part of this repo).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

from terrainctl.cli import app
from terrainctl.io.feature_tables import join_tables, read_feature_table

pytestmark = pytest.mark.realterrain

REALTERRAIN = Path(
    os.environ.get("TERRAINCTL_REALTERRAIN")
    or Path(__file__).resolve().parents[1].parent / "shared" / "realterrain"
)
# run → 1.7 s windows in its IMU span (last stamp + one 20 ms period): 7.887 s, 17.90 s,
# 32.42 s; the 15 Hz joints spans (7.933 s, 17.95 s, 32.47 s) hold as many
RUNS = {"CONCRETE/run_2": 4, "PLOUGHED/run_5": 10, "UNPLOUGHED/run_1": 19}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    vulpi = REALTERRAIN / "vulpi"
    if not vulpi.is_dir():
        pytest.skip(f"../shared/realterrain not found: {vulpi} (set TERRAINCTL_REALTERRAIN)")
    root = tmp_path_factory.mktemp("vulpi")
    for run in RUNS:
        (root / run).parent.mkdir(exist_ok=True)
        (root / run).symlink_to(vulpi / run, target_is_directory=True)
    return root


def test_vulpi_windows_from_the_cli(dataset: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    result = runner.invoke(app, ["ingest", str(dataset), "-o", str(tmp_path / "cap"), "--json"])
    assert result.exit_code == 0, result.output
    args = ["features", str(tmp_path / "cap"), "-o", str(tmp_path / "feat"), "--window", "1.7",
            "--json"]  # fmt: skip
    result = runner.invoke(app, args)  # no --extractor, no --modality: imu and joints found
    assert result.exit_code == 0, result.output
    doc = {d["extractor"]: d for d in json.loads(result.stdout)}
    windows = sum(RUNS.values())
    assert {k: (v["samples"], v["dropped"]) for k, v in doc.items()} == {
        "signal-window@imu": (windows, {}), "signal-window@joints": (windows, {})}  # fmt: skip
    tables = [read_feature_table(Path(doc[k]["path"])) for k in sorted(doc)]
    both = join_tables(tables)
    assert len(both) == windows
    counts = {str(lab): int((both.keys["label"] == lab).sum()) for lab in set(both.keys["label"])}
    assert counts == {run.split("/")[0]: n for run, n in RUNS.items()}
    assert both.X.shape[1] == 8 * 27 + 15 + 6 * 27 + 6 + 2


# two runs of each of three terrains: 1.7 s windows in each run's IMU span (as RUNS)
SUBSET = {
    "CONCRETE/run_2": 4,
    "CONCRETE/run_4": 8,
    "PLOUGHED/run_5": 10,
    "PLOUGHED/run_6": 11,
    "UNPLOUGHED/run_1": 19,
    "UNPLOUGHED/run_2": 29,
}


def test_vulpi_subset_trains_under_grouped_cv(tmp_path: Path) -> None:
    """ingest → features --modality imu → train --model logistic: grouped 2-fold CV by run."""
    vulpi = REALTERRAIN / "vulpi"
    if not vulpi.is_dir():
        pytest.skip(f"../shared/realterrain not found: {vulpi} (set TERRAINCTL_REALTERRAIN)")
    root = tmp_path / "vulpi"
    for run in SUBSET:
        (root / run).parent.mkdir(parents=True, exist_ok=True)
        (root / run).symlink_to(vulpi / run, target_is_directory=True)
    runner = CliRunner()
    steps = [
        ["ingest", str(root), "-o", str(tmp_path / "cap")],
        ["features", str(tmp_path / "cap"), "-o", str(tmp_path / "feat"), "--window", "1.7",
         "--modality", "imu"],
        ["train", str(tmp_path / "feat"), "--extractor", "signal-window@imu", "-o",
         str(tmp_path / "m.skops"), "--model", "logistic",
         "--folds", "2", "--oof-probs", str(tmp_path / "oof.parquet")],
    ]  # fmt: skip
    for args in steps:
        result = runner.invoke(app, [*args, "--json"])
        assert result.exit_code == 0, (args[0], result.output)
    card = json.loads((tmp_path / "m.card.json").read_text())
    training = card["training"]
    assert training["n_samples"] == sum(SUBSET.values())
    assert training["n_groups"] == len(SUBSET)
    assert training["per_class"] == {
        "CONCRETE": 12, "PLOUGHED": 21, "UNPLOUGHED": 48}  # fmt: skip
    assert (card["cv"]["protocol"], card["cv"]["n_folds"]) == ("grouped", 2)
    assert len(card["cv"]["per_fold"]) == 2
    assert card["out_of_fold"]["n_samples"] == sum(SUBSET.values())
