"""Model selection: grouped folds, the grid search and the final fit (calibrated where the
model needs it). Out-of-fold probabilities and repeated random splits, which score a chosen
point again, are in :mod:`terrainctl.core.resampling`.

Cross-validation is grouped by default: the samples of one group (a run, a recording,
a session) are never on both sides of a fold. The reported CV score is the chosen grid
point's mean fold accuracy.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrainctl.core.models import ModelSpec, build_pipeline, resolve_grid
from terrainctl.errors import ConfigError

Splits = list[tuple[NDArray[np.intp], NDArray[np.intp]]]
PROTOCOLS = ("grouped", "stratified")


def groups_per_class(y: NDArray[Any], groups: NDArray[Any]) -> dict[str, int]:
    """Number of distinct groups of each class."""
    return {str(c): len(set(groups[y == c].tolist())) for c in np.unique(y)}


def cv_splits(
    protocol: str, y: NDArray[Any], groups: NDArray[Any], *, folds: int, seed: int
) -> Splits:
    """Fold indices: ``grouped`` (StratifiedGroupKFold) or ``stratified`` (window level).

    The number of folds shrinks to what the data allow (groups, or the smallest class).
    """
    from sklearn.model_selection import StratifiedGroupKFold, StratifiedKFold

    if protocol == "grouped":
        per_class = groups_per_class(y, groups)
        fewest = min(per_class, key=lambda c: per_class[c])
        if per_class[fewest] < 2:
            msg = (
                f"grouped cross-validation needs two or more groups (runs/recordings) of "
                f"every class; {fewest!r} has {per_class[fewest]}"
            )
            raise ConfigError(msg, param="grouped cross-validation")
        smallest = int(min(np.unique(y, return_counts=True)[1]))
        n_splits = min(folds, len(set(groups.tolist())), smallest)
        splitter: Any = StratifiedGroupKFold(n_splits=n_splits, shuffle=True, random_state=seed)
        return [(tr, te) for tr, te in splitter.split(np.zeros(len(y)), y, groups)]
    if protocol == "stratified":
        smallest = int(min(np.unique(y, return_counts=True)[1]))
        if smallest < 2:
            msg = "stratified cross-validation needs at least two samples of every class"
            raise ConfigError(msg, param="stratified cross-validation")
        splitter = StratifiedKFold(n_splits=min(folds, smallest), shuffle=True, random_state=seed)
        return [(tr, te) for tr, te in splitter.split(np.zeros(len(y)), y)]
    msg = f"cross-validation protocol {protocol!r}: unknown (use {' or '.join(PROTOCOLS)})"
    raise ConfigError(msg, param="cross-validation protocol")


@dataclass
class Candidate:
    """One point of the grid and its fold scores (accuracy)."""

    params: dict[str, Any]
    scores: list[float]

    @property
    def mean(self) -> float:
        return float(np.mean(self.scores))

    @property
    def std(self) -> float:
        return float(np.std(self.scores))


@dataclass
class FitResult:
    """A fitted pipeline (with ``predict_proba``) and how it was chosen."""

    pipeline: Any
    classes: list[str]
    best_params: dict[str, Any]
    candidates: list[Candidate]
    cv: dict[str, Any]
    audit: dict[str, Any] | None
    probability: dict[str, Any]
    fit_time_s: float
    search: dict[str, Any] = field(default_factory=dict)


@contextmanager
def quiet_fit() -> Iterator[None]:
    """Silence sklearn's per-fit chatter: a fold missing a class, a collinear QDA, an MLP
    that stops at max_iter are scored (or fitted) like any other. OpenMP (HistGradientBoosting)
    runs on one thread: folds are the parallel unit (``jobs``), and OpenMP threads that wait
    for a busy core made an hgb fit 5-10x slower on a loaded 2-core machine."""
    from sklearn.exceptions import ConvergenceWarning
    from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]  # sklearn dep

    with warnings.catch_warnings(), threadpool_limits(limits=1, user_api="openmp"):
        warnings.simplefilter("ignore", (ConvergenceWarning, UserWarning, RuntimeWarning))
        yield


@contextmanager
def fit_threads() -> Iterator[None]:
    """joblib on threads: the calibration folds of LIBSVM (which releases the GIL) start in
    milliseconds instead of spawning worker processes."""
    from joblib import parallel_config

    with parallel_config(backend="threading"):
        yield


Decisions = NDArray[np.float64]


def _fold_fit(
    pipeline: Any,
    features: NDArray[Any],
    y: NDArray[Any],
    train: NDArray[np.intp],
    test: NDArray[np.intp],
    decide: bool,
) -> tuple[float, Decisions | None]:
    """Accuracy of ``pipeline`` fit on ``train``, scored on ``test`` (cross_val_score's
    "accuracy"), and with ``decide`` its (len(test), m) ``decision_function`` values (None
    when the training part lacks a class: the columns would not line up)."""
    from sklearn.metrics import accuracy_score

    pipeline.fit(features[train], y[train])
    x_test = features[test]
    accuracy = float(accuracy_score(y[test], pipeline.predict(x_test)))
    if not decide or len(pipeline.classes_) != len(np.unique(y)):
        return accuracy, None
    decided = np.asarray(pipeline.decision_function(x_test), dtype=np.float64)
    return accuracy, decided.reshape(len(test), -1)


def _fold_fits(
    pipeline: Any,
    features: NDArray[Any],
    y: NDArray[Any],
    splits: Splits,
    jobs: int,
    decide: bool = False,
) -> tuple[list[float], Decisions | None]:
    """Fold accuracies of one point and, with ``decide``, its (n, m) out-of-fold decisions
    (m = number of classes, 1 for two; None if a fold's training part lacks a class).
    ``splits`` must cover every row once when ``decide``."""
    from sklearn.base import clone
    from sklearn.utils.parallel import Parallel, delayed

    with quiet_fit():
        results = Parallel(n_jobs=jobs)(
            delayed(_fold_fit)(clone(pipeline), features, y, train, test, decide)
            for train, test in splits
        )
    scores = [score for score, _ in results]
    if not decide or any(decided is None for _, decided in results):
        return scores, None
    first = results[0][1]
    assert first is not None
    out = np.empty((len(y), first.shape[1]))
    for (_, test), (_, decided) in zip(splits, results, strict=True):
        out[test] = decided
    return scores, out


def _covers(splits: Splits, n: int) -> bool:
    """Whether the test parts of ``splits`` hold every row of ``n`` exactly once."""
    tested = np.sort(np.concatenate([test for _, test in splits]))
    return bool(np.array_equal(tested, np.arange(n)))


def _calibrated(
    pipeline: Any, y: NDArray[Any], groups: NDArray[Any], seed: int, jobs: int = 1
) -> tuple[Any, dict[str, Any]]:
    """Wrap the pipeline's SVM (or ridge) in CalibratedClassifierCV with grouped inner folds
    (its own cross-validation fits: used where the selection's decisions cannot serve — the
    out-of-fold models of ``out_of_fold``, stratified selection folds)."""
    from sklearn.calibration import CalibratedClassifierCV

    per_class = min(groups_per_class(y, groups).values())
    protocol = "grouped" if per_class >= 2 else "stratified"
    folds = min(5, per_class) if protocol == "grouped" else 3
    splits = cv_splits(protocol, y, groups, folds=folds, seed=seed)
    clf = pipeline.named_steps["clf"]
    pipeline.steps[-1] = (
        "clf",
        CalibratedClassifierCV(clf, method="sigmoid", cv=splits, ensemble=False, n_jobs=jobs),
    )
    info = {"method": "sigmoid", "folds": protocol, "n_folds": len(splits), "decisions": "inner"}
    return pipeline, info


SEARCHES = ("fast", "full")
# grids this small are searched in full even with search="fast"
_SMALL_GRID = 12
_REFINE_TOP = 2
_CLIMBS = 3


def _grid_axes(space: dict[str, list[Any]]) -> tuple[list[str], list[list[Any]]]:
    """Keys and value lists in ParameterGrid's order (sorted keys, last key fastest)."""
    keys = sorted(space)
    return keys, [list(space[k]) for k in keys]


def _coarse(sizes: list[int]) -> list[tuple[int, ...]]:
    """Every other value of each axis (axes of 1-2 values whole), in grid order; the last
    axis is staggered (odd values on every other row), so the coarse points lie on every
    diagonal of the grid — an RBF SVM's best points run along a C·gamma diagonal."""
    import itertools

    axes = [list(range(0, n, 2)) if n > 2 else list(range(n)) for n in sizes[:-1]]
    last = sizes[-1]
    points: list[tuple[int, ...]] = []
    for head in itertools.product(*axes):
        shift = sum(i // 2 for i in head) % 2 if last > 2 else 0
        tail = range(shift, last, 2) if last > 2 else range(last)
        points.extend((*head, j) for j in tail)
    return points


def _neighbours(point: tuple[int, ...], sizes: list[int]) -> list[tuple[int, ...]]:
    """Grid indices within one step of ``point`` on every axis (itself excluded)."""
    import itertools

    ranges = [range(max(0, i - 1), min(n, i + 2)) for i, n in zip(point, sizes, strict=True)]
    return [p for p in itertools.product(*ranges) if p != point]


@dataclass
class Selection:
    """The cross-validated choice of one model: candidates, the chosen one, the folds."""

    spec: ModelSpec
    candidates: list[Candidate]
    chosen: Candidate
    cv: dict[str, Any]
    splits: Splits
    search: dict[str, Any]
    # (n, m) out-of-fold decision_function values of the chosen point on ``splits``
    # (sorted class order, m = 1 for two classes), for models calibrated after selection;
    # None for the others or when a fold's training part lacks a class
    decisions: Decisions | None = None


def _score_points(
    base: Any,
    points: list[dict[str, Any]],
    features: NDArray[np.float64],
    y: NDArray[Any],
    splits: Splits,
    jobs: int,
    failures: list[str],
    decide: bool = False,
) -> tuple[list[list[float] | None], tuple[int, Decisions | None] | None]:
    """Fold scores of each point (None: this point cannot be fit; the reason is appended)
    and, with ``decide``, the best point's index (highest mean, first of ties) and its
    out-of-fold decisions — only the best one's are kept."""
    from sklearn.base import clone

    from terrainctl.core import kernel_cv

    if kernel_cv.applies(base, points, len(y)):
        with quiet_fit():
            table, decided = kernel_cv.fold_fits(
                base, points, features, y, splits, jobs, decide=decide
            )
        scored: list[list[float] | None] = list(table)
        best = _best_of(scored)
        if not decide or best is None or decided is None:
            return scored, None
        return scored, (best, decided[best])
    scored = []
    kept: tuple[int, Decisions | None] | None = None
    for params in points:
        try:
            scores, decisions = _fold_fits(
                clone(base).set_params(**params), features, y, splits, jobs, decide
            )
        except (ValueError, NotImplementedError, np.linalg.LinAlgError) as err:
            # e.g. a QDA without shrinkage on a class with fewer samples than features
            failures.append(f"{type(err).__name__}: {str(err).splitlines()[0]}")
            scored.append(None)
            continue
        scored.append(scores)
        if decide and _best_of(scored) == len(scored) - 1:
            kept = (len(scored) - 1, decisions)
    return scored, kept


def _best_of(scored: list[list[float] | None]) -> int | None:
    """Index of the highest mean score (the first of ties), None if none was scored."""
    means = [(float(np.mean(s)), -i) for i, s in enumerate(scored) if s is not None]
    return -max(means)[1] if means else None


def select(
    spec: ModelSpec,
    features: NDArray[np.float64],
    y: NDArray[Any],
    groups: NDArray[Any],
    *,
    scaler: str = "minmax",
    protocol: str = "grouped",
    folds: int = 5,
    seed: int = 0,
    grid: dict[str, list[Any]] | None = None,
    search: str = "fast",
    jobs: int = 1,
    on_candidate: Callable[[int, int], None] | None = None,
) -> Selection:
    """Cross-validate the grid (``fast``: coarse-to-fine, ``full``: every point); no final fit.

    ``fast`` scores every other value of each axis (``_coarse``), then every neighbour of
    the best ``_REFINE_TOP`` points on the full grid, then the neighbours of the best point
    while it has unscored ones (at most ``_CLIMBS`` times), and chooses among all points
    scored; grids of up to ``_SMALL_GRID`` points are scored in full. Ties go to the first
    point in grid order.
    """
    import itertools

    if search not in SEARCHES:
        msg = f"grid search {search!r}: unknown (use {' or '.join(SEARCHES)})"
        raise ConfigError(msg, param="grid search")
    base = build_pipeline(spec, scaler=scaler, seed=seed)
    space = resolve_grid(base, spec.grid if grid is None else grid)
    splits = cv_splits(protocol, y, groups, folds=folds, seed=seed)
    keys, values = _grid_axes(space)
    sizes = [len(v) for v in values]
    everything = list(itertools.product(*[range(n) for n in sizes]))
    order = {p: i for i, p in enumerate(everything)}
    fast = search == "fast" and len(everything) > _SMALL_GRID
    rounds = [_coarse(sizes)] if fast else [everything]
    scored: dict[tuple[int, ...], list[float] | None] = {}
    failures: list[str] = []
    # only the best point's out-of-fold decisions are kept, batch by batch
    decide = spec.calibrate and _covers(splits, len(y))
    kept: dict[tuple[int, ...], Decisions | None] = {}

    def run(batch: list[tuple[int, ...]]) -> None:
        points = [{k: values[a][i] for a, (k, i) in enumerate(zip(keys, p, strict=True))}
                  for p in batch]  # fmt: skip
        results, best = _score_points(base, points, features, y, splits, jobs, failures, decide)
        for p, scores in zip(batch, results, strict=True):
            scored[p] = scores
        if best is not None:
            kept[batch[best[0]]] = best[1]
            top = ranked()[0]
            for p in [p for p in kept if p != top]:
                del kept[p]
        if on_candidate is not None:
            on_candidate(len(scored), len(scored) if fast else len(everything))

    def ranked() -> list[tuple[int, ...]]:
        return sorted(
            (p for p, s in scored.items() if s is not None),
            key=lambda p: (-float(np.mean(scored[p])), order[p]),  # type: ignore[arg-type]
        )

    run(rounds[0])
    if fast:
        # the neighbours of the best coarse points, then of the best point while it moves
        tops = ranked()[:_REFINE_TOP]
        for _ in range(1 + _CLIMBS):
            extra = {n for p in tops for n in _neighbours(p, sizes)} - set(scored)
            if not extra:
                break
            run(sorted(extra, key=order.__getitem__))
            tops = ranked()[:1]
    candidates, where = [], []
    for p in sorted(scored, key=order.__getitem__):
        scores = scored[p]
        if scores is not None:
            params = {k: values[a][i] for a, (k, i) in enumerate(zip(keys, p, strict=True))}
            candidates.append(Candidate(params, scores))
            where.append(p)
    if not candidates and grid is None and spec.fallback is not None:
        reason = (failures[-1] if failures else "no grid point").split(". ")[0]
        again = select(
            spec, features, y, groups, scaler=scaler, protocol=protocol, folds=folds, seed=seed,
            grid=spec.fallback, search=search, jobs=jobs, on_candidate=on_candidate,
        )  # fmt: skip
        again.search["fallback"] = {"reason": reason, "space": dict(spec.fallback)}
        return again
    if not candidates:
        msg = (
            f"model {spec.name}: cannot be fit on these features at any grid point "
            f"({failures[-1] if failures else 'no grid point'})"
        )
        raise ConfigError(msg, param="model")
    # the first of the best in grid order, as GridSearchCV picks
    best = max(range(len(candidates)), key=lambda i: (candidates[i].mean, -i))
    chosen = candidates[best]
    cv = {
        "protocol": protocol,
        "n_folds": len(splits),
        "scoring": "accuracy",
        "mean": chosen.mean,
        "std": chosen.std,
        "per_fold": chosen.scores,
        "n_groups": len(set(groups.tolist())),
    }
    info = {"search": "fast" if fast else "full", "n_points": len(everything)}
    return Selection(spec, candidates, chosen, cv, splits, info, kept.get(where[best]))


def final_pipeline(
    spec: ModelSpec,
    params: dict[str, Any],
    y: NDArray[Any],
    groups: NDArray[Any],
    *,
    scaler: str,
    seed: int,
    jobs: int = 1,
) -> tuple[Any, dict[str, Any]]:
    """The unfitted pipeline the model file holds: chosen params, calibrated where needed."""
    from sklearn.base import clone

    final = clone(build_pipeline(spec, scaler=scaler, seed=seed)).set_params(**params)
    if spec.calibrate:
        return _calibrated(final, y, groups, seed, jobs)
    return final, {"method": "native"}


def _calibrated_on_selection(
    spec: ModelSpec,
    params: dict[str, Any],
    features: NDArray[np.float64],
    y: NDArray[Any],
    selection: Selection,
    *,
    scaler: str,
    seed: int,
) -> tuple[Any, dict[str, Any]]:
    """The pipeline fit once on all rows, its estimator wrapped in sigmoid maps fit on the
    selection's out-of-fold decisions of the chosen point (grouped folds): no more fits."""
    from sklearn.base import clone

    from terrainctl.core.calibration import sigmoid_on_decisions

    assert selection.decisions is not None
    final = clone(build_pipeline(spec, scaler=scaler, seed=seed)).set_params(**params)
    with quiet_fit():
        final.fit(features, y)
    clf = final.steps[-1][1]
    final.steps[-1] = ("clf", sigmoid_on_decisions(clf, selection.decisions, y, selection.splits))
    probability = {
        "method": "sigmoid",
        "folds": "grouped",
        "n_folds": len(selection.splits),
        "decisions": "selection",
    }
    return final, probability


def fit_model(
    spec: ModelSpec,
    features: NDArray[np.float64],
    y: NDArray[Any],
    groups: NDArray[Any],
    *,
    scaler: str = "minmax",
    protocol: str = "grouped",
    folds: int = 5,
    seed: int = 0,
    grid: dict[str, list[Any]] | None = None,
    audit: bool = False,
    jobs: int = 1,
    on_candidate: Callable[[int, int], None] | None = None,
    search: str = "fast",
    selection: Selection | None = None,
) -> FitResult:
    """Select hyper-parameters by cross-validation, then fit on all of ``features``.

    features: (n, d); y: (n,) class names; groups: (n,) group ids for grouped folds.
    ``grid`` overrides the spec's default grid (an empty dict: no search); ``search`` is
    ``fast`` (coarse-to-fine) or ``full``; a given ``selection`` (``select``'s) is reused.
    The reported CV score is the chosen candidate's mean fold accuracy.

    Models with ``calibrate`` (SVMs, ridge) are fit once more, on all rows; their sigmoid
    maps are fit on the chosen point's out-of-fold decisions on the selection's (grouped)
    folds. Without those (stratified folds, a fold's training part lacking a class) they
    are calibrated on grouped inner folds of their own (CalibratedClassifierCV's fits).
    """
    from sklearn.base import clone

    classes = sorted(set(y.tolist()))
    if len(classes) < 2:
        only = classes[0] if classes else "none"
        msg = f"only one class ({only}) in the training samples; a classifier needs two or more"
        raise ConfigError(msg)
    start = time.perf_counter()
    if selection is None:
        selection = select(
            spec, features, y, groups, scaler=scaler, protocol=protocol, folds=folds, seed=seed,
            grid=grid, search=search, jobs=jobs, on_candidate=on_candidate,
        )  # fmt: skip
    chosen = selection.chosen
    report_audit = None
    if audit:
        other = "stratified" if protocol == "grouped" else "grouped"
        base = build_pipeline(spec, scaler=scaler, seed=seed)
        other_scores = _score_points(
            clone(base), [dict(chosen.params)], features, y,
            cv_splits(other, y, groups, folds=folds, seed=seed), jobs, [],
        )[0][0]  # fmt: skip
        if other_scores is None:
            msg = f"leakage audit: {spec.name} cannot be fit on the {other} folds"
            raise ConfigError(msg, param="leakage audit")
        by_protocol = {protocol: chosen.mean, other: float(np.mean(other_scores))}
        report_audit = {
            "grouped": by_protocol["grouped"],
            "stratified": by_protocol["stratified"],
            "optimism": by_protocol["stratified"] - by_protocol["grouped"],
        }
    if spec.calibrate and selection.decisions is not None and selection.cv["protocol"] == "grouped":
        final, probability = _calibrated_on_selection(
            spec, chosen.params, features, y, selection, scaler=scaler, seed=seed
        )
    else:
        final, probability = final_pipeline(
            spec, chosen.params, y, groups, scaler=scaler, seed=seed, jobs=jobs
        )
        with quiet_fit(), fit_threads():
            final.fit(features, y)
        if spec.calibrate:
            final.set_params(clf__n_jobs=None)  # the model file does not depend on --jobs
    return FitResult(
        final,
        classes,
        dict(chosen.params),
        selection.candidates,
        selection.cv,
        report_audit,
        probability,
        time.perf_counter() - start,
        selection.search,
    )
