"""train's default --jobs: small tables fit their folds on threads (no worker processes to
start), large ones on loky processes, an explicit --jobs as given; same model bytes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from terrainctl import execution
from terrainctl.core import model_selection

from .learn_tables import invoke, make_samples
from .learn_tables import write_feature_table as write_table


def _backend() -> str:
    from joblib.parallel import get_active_backend

    return type(get_active_backend()[0]).__name__


def test_fold_parallelism_threads_small_tables_only(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(execution, "default_jobs", lambda: 2)
    small = execution.SMALL_TABLE_ROWS - 1
    with execution.fold_parallelism(None, small) as n:
        assert (n, _backend()) == (2, "ThreadingBackend")
    with execution.fold_parallelism(None, execution.SMALL_TABLE_ROWS) as n:
        assert (n, _backend()) == (2, "LokyBackend")
    for given in (1, 3, -1):  # --jobs N (or Dask's -1) is honoured on the ambient backend
        with execution.fold_parallelism(given, small) as n:
            assert (n, _backend()) == (given, "LokyBackend")
    monkeypatch.setattr(execution, "default_jobs", lambda: 1)
    with execution.fold_parallelism(None, small) as n:
        assert (n, _backend()) == (1, "LokyBackend")


@pytest.mark.parametrize("name", ["lda", "ridge"])
def test_default_jobs_fits_small_folds_on_threads_same_bytes(
    name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    features = write_table(tmp_path / "features" / "t.parquet", make_samples(per_group=8))
    monkeypatch.setattr(execution, "default_jobs", lambda: 2)
    seen: list[tuple[int, str]] = []
    fold_fits = model_selection._fold_fits

    def spy(pipeline: Any, features: Any, y: Any, splits: Any, jobs: int, decide: bool) -> Any:
        seen.append((jobs, _backend()))
        return fold_fits(pipeline, features, y, splits, jobs, decide)

    monkeypatch.setattr(model_selection, "_fold_fits", spy)
    models = {}
    for label, jobs in {"default": [], "one": ["--jobs", "1"], "two": ["--jobs", "2"]}.items():
        seen.clear()
        models[label] = tmp_path / f"{label}.skops"
        code, _, message = invoke(
            "train", features, "-o", models[label], "--model", name, "--folds", "3", *jobs
        )
        assert code == 0, message
        expected = {"default": (2, "ThreadingBackend"), "one": (1, "LokyBackend"),
                    "two": (2, "LokyBackend")}[label]  # fmt: skip
        assert seen and set(seen) == {expected}
    assert models["default"].read_bytes() == models["one"].read_bytes()
    assert models["two"].read_bytes() == models["one"].read_bytes()
