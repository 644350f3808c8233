"""demo/tables.py pairs seed 000 Table 1's columns with the comparable figures."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

DEMO = Path(__file__).resolve().parents[1] / "demo" / "tables.py"


def test_table1_pairs_paper_recall_with_macro_precision(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = importlib.util.spec_from_file_location("demo_tables", DEMO)
    assert spec is not None and spec.loader is not None
    tables = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tables)
    monkeypatch.setenv("COLUMNS", "120")
    # a balanced test set: macro recall = accuracy, so the paper's 'precision' (0.8611)
    # compares with accuracy and its 'recall' (0.9053) with macro precision
    report = {"n_samples": 144, "accuracy": 0.875, "macro_precision": 0.885, "macro_recall": 0.875}
    (tmp_path / "tactile-fft.json").write_text(json.dumps(report))
    tables.table1(tmp_path)
    text = capsys.readouterr().out
    header = next(line for line in text.splitlines() if "features" in line)
    row = next(line for line in text.splitlines() if "tactile-fft" in line)
    names = [c.strip() for c in header.strip("┃ ").split("┃")]
    cells = [c.strip() for c in row.strip("│ ").split("│")]
    assert names == ["features", "samples", "accuracy", "paper P", "macro P", "paper R"]
    assert cells == ["tactile-fft", "144", "0.8750", "0.8611", "0.8850", "0.9053"]
    assert "compares with macro precision" in " ".join(text.split())
