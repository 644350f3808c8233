"""Shared test fixtures: the generated fixture dataset, ingested once per session."""

from __future__ import annotations

import importlib.util
import shutil
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pyarrow.parquet as pq
import pytest

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "fixtures"
DATASET = FIXTURES / "dataset"


def _load_fixture_module() -> ModuleType:
    spec = importlib.util.spec_from_file_location("make_fixtures", FIXTURES / "make_fixtures.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["make_fixtures"] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def fixture_module() -> ModuleType:
    """fixtures/make_fixtures.py, imported (its expected_messages() is the ground truth)."""
    return _load_fixture_module()


@pytest.fixture(scope="session")
def expected(fixture_module: ModuleType) -> dict[str, list[dict[str, Any]]]:
    """Topic → the messages the fixture generator wrote, in order."""
    result: dict[str, list[dict[str, Any]]] = fixture_module.expected_messages()
    return result


@pytest.fixture(scope="session")
def fixture_captures(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shipped fixture dataset ingested once (read-only for the tests)."""
    from terrainctl.stages.ingest import ingest

    out = tmp_path_factory.mktemp("captures")
    summary = ingest(DATASET, out)
    assert not summary.failed, summary.failed
    return out


@pytest.fixture
def dataset_copy(tmp_path: Path) -> Path:
    """A writable copy of the fixture dataset."""
    copy = tmp_path / "dataset"
    shutil.copytree(DATASET, copy)
    return copy


def recordings(captures: Path) -> list[dict[str, Any]]:
    """Rows of captures/recordings.parquet."""
    rows: list[dict[str, Any]] = pq.read_table(captures / "recordings.parquet").to_pylist()
    return rows
