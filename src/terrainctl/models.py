"""The classifiers ``terrainctl train`` fits: scikit-learn pipelines, grids and folds.

Every model is a :class:`~sklearn.pipeline.Pipeline` ``scale → [map →] clf`` whose last step
has ``predict_proba`` (fusion needs probabilities). SVMs select their hyper-parameters on
the plain SVM's decisions; the saved model wraps the chosen SVM in
:class:`~sklearn.calibration.CalibratedClassifierCV` (sigmoid, grouped inner folds,
``ensemble=False``), so its probabilities are Platt-calibrated on held-out groups.

Cross-validation is grouped by default: the samples of one group (a run, a recording,
a session) are never on both sides of a fold.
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

from terrainctl.errors import ConfigError

Splits = list[tuple[NDArray[np.intp], NDArray[np.intp]]]
PROTOCOLS = ("grouped", "stratified")
SCALERS = ("minmax", "standard")


def _log2_range(start: int, stop: int, step: int) -> list[float]:
    return [float(2.0**e) for e in range(start, stop + 1, step)]


def _svc(kernel: str) -> Callable[[int], Any]:
    def make(seed: int) -> Any:
        from sklearn.svm import SVC

        return SVC(kernel=kernel, random_state=seed)

    return make


def _lda(seed: int) -> Any:
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

    return LinearDiscriminantAnalysis()


def _qda(seed: int) -> Any:
    from sklearn.discriminant_analysis import QuadraticDiscriminantAnalysis

    return QuadraticDiscriminantAnalysis()


def _logistic(seed: int) -> Any:
    from sklearn.linear_model import LogisticRegression

    return LogisticRegression(max_iter=5000, random_state=seed)


def _mlp(hidden: int) -> Callable[[int], Any]:
    def make(seed: int) -> Any:
        from sklearn.neural_network import MLPClassifier

        return MLPClassifier(hidden_layer_sizes=(hidden,), max_iter=3000, random_state=seed)

    return make


def _hmm_meta(seed: int) -> Any:
    from terrainctl.hmm_meta import HMMMetaClassifier

    return HMMMetaClassifier(random_state=seed)


def _linear_svc(seed: int) -> Any:
    from sklearn.svm import LinearSVC

    return LinearSVC(random_state=seed, max_iter=20000)


def _nystroem(seed: int) -> Any:
    from sklearn.kernel_approximation import Nystroem

    return Nystroem(kernel="rbf", n_components=500, random_state=seed)


@dataclass(frozen=True)
class ModelSpec:
    """One named model: its estimator, an optional feature map, its default grid.

    ``grid`` keys are pipeline parameter names (``clf__C``); ``calibrate`` says the
    estimator has no native probabilities and is wrapped for them after selection.
    """

    name: str
    summary: str
    make: Callable[[int], Any]
    grid: dict[str, list[Any]] = field(default_factory=dict)
    calibrate: bool = False
    feature_map: Callable[[int], Any] | None = None


# grids: LIBSVM's grid.py ranges (log2 C -5..15, log2 gamma 3..-15), as seed 000's grid search
MODELS: dict[str, ModelSpec] = {
    spec.name: spec
    for spec in (
        ModelSpec(
            "svm-rbf",
            "SVM, RBF kernel, grid over C and gamma (seed 000)",
            _svc("rbf"),
            {"clf__C": _log2_range(-5, 15, 2), "clf__gamma": _log2_range(-15, 3, 2)},
            calibrate=True,
        ),
        ModelSpec(
            "svm-linear",
            "SVM, linear kernel, LIBSVM defaults C=1 (seed 002)",
            _svc("linear"),
            calibrate=True,
        ),
        ModelSpec(
            "svm-poly",
            "SVM, polynomial kernel, grid over C and degree (seed 001)",
            _svc("poly"),
            {"clf__C": _log2_range(-5, 15, 4), "clf__degree": [2, 3]},
            calibrate=True,
        ),
        ModelSpec(
            "svm-sigmoid",
            "SVM, sigmoid kernel, grid over C and gamma (seed 001)",
            _svc("sigmoid"),
            {"clf__C": _log2_range(-5, 15, 4), "clf__gamma": _log2_range(-15, 3, 4)},
            calibrate=True,
        ),
        ModelSpec(
            "svm-rbf-approx",
            "RBF kernel approximated (Nystroem, 500 components) + linear SVM: for large tables",
            _linear_svc,
            {"clf__C": _log2_range(-5, 15, 4), "map__gamma": _log2_range(-15, 3, 4)},
            calibrate=True,
            feature_map=_nystroem,
        ),
        ModelSpec("lda", "linear discriminant analysis (seeds 001, 002)", _lda),
        ModelSpec(
            "qda",
            "quadratic discriminant analysis, grid over its regularisation (seed 001)",
            _qda,
            {"clf__reg_param": [0.0, 1e-3, 1e-2, 1e-1]},
        ),
        ModelSpec("logistic", "logistic regression: the LogDA of seed 001", _logistic),
        ModelSpec("mlp-10", "neural network, one hidden layer of 10 units (seed 001)", _mlp(10)),
        ModelSpec("mlp-15", "neural network, one hidden layer of 15 units (seed 001)", _mlp(15)),
        ModelSpec(
            "hmm-meta",
            "segment QDAs + one HMM per class over their decisions (seed 001; bounce fft_seg)",
            _hmm_meta,
        ),
    )
}


def model_spec(name: str) -> ModelSpec:
    """The spec of a model name, or a ConfigError listing the names."""
    if name not in MODELS:
        msg = f"--model {name!r}: unknown (available: {', '.join(MODELS)})"
        raise ConfigError(msg)
    return MODELS[name]


def _scaler(name: str) -> Any:
    from sklearn.preprocessing import MinMaxScaler, StandardScaler

    if name == "minmax":
        return MinMaxScaler()  # [0, 1], as seed 002 pre-scales
    if name == "standard":
        return StandardScaler()
    msg = f"--scaler {name!r}: unknown (use {' or '.join(SCALERS)})"
    raise ConfigError(msg)


def build_pipeline(spec: ModelSpec, *, scaler: str, seed: int) -> Any:
    """``scale → [map →] clf`` for a spec, unfitted, without probability calibration."""
    from sklearn.pipeline import Pipeline

    steps: list[tuple[str, Any]] = [("scale", _scaler(scaler))]
    if spec.feature_map is not None:
        steps.append(("map", spec.feature_map(seed)))
    steps.append(("clf", spec.make(seed)))
    return Pipeline(steps)


def resolve_grid(pipeline: Any, grid: dict[str, list[Any]]) -> dict[str, list[Any]]:
    """Map short names (``C``) to pipeline parameters (``clf__C``); unknown → ConfigError."""
    params = pipeline.get_params()
    resolved = {}
    for key, values in grid.items():
        if key in params:
            resolved[key] = values
            continue
        matches = [p for p in params if p.endswith(f"__{key}") and p.count("__") == 1]
        if len(matches) != 1:
            choices = sorted(p.split("__", 1)[1] for p in params if p.count("__") == 1)
            msg = f"--grid {key}: not a parameter of this model (one of: {', '.join(choices)})"
            raise ConfigError(msg)
        resolved[matches[0]] = values
    return resolved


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
                f"every class; {fewest!r} has {per_class[fewest]} — record more runs, or use "
                "--cv split / --cv stratified"
            )
            raise ConfigError(msg)
        smallest = int(min(np.unique(y, return_counts=True)[1]))
        n_splits = min(folds, len(set(groups.tolist())), smallest)
        splitter: Any = StratifiedGroupKFold(n_splits=n_splits, shuffle=True, random_state=seed)
        return [(tr, te) for tr, te in splitter.split(np.zeros(len(y)), y, groups)]
    if protocol == "stratified":
        smallest = int(min(np.unique(y, return_counts=True)[1]))
        if smallest < 2:
            msg = "stratified cross-validation needs at least two samples of every class"
            raise ConfigError(msg)
        splitter = StratifiedKFold(n_splits=min(folds, smallest), shuffle=True, random_state=seed)
        return [(tr, te) for tr, te in splitter.split(np.zeros(len(y)), y)]
    msg = f"--cv {protocol!r}: unknown (use grouped, stratified or split)"
    raise ConfigError(msg)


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


@contextmanager
def _quiet_fit() -> Iterator[None]:
    """Silence sklearn's per-fit chatter: a fold missing a class, a collinear QDA, an MLP
    that stops at max_iter are scored (or fitted) like any other."""
    from sklearn.exceptions import ConvergenceWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", (ConvergenceWarning, UserWarning, RuntimeWarning))
        yield


def _fold_scores(
    pipeline: Any, features: NDArray[Any], y: NDArray[Any], splits: Splits, jobs: int
) -> list[float]:
    from sklearn.model_selection import cross_val_score

    with _quiet_fit():
        scores = cross_val_score(
            pipeline, features, y, cv=splits, n_jobs=jobs, scoring="accuracy", error_score="raise"
        )
    return [float(s) for s in scores]


def _calibrated(
    pipeline: Any, y: NDArray[Any], groups: NDArray[Any], seed: int
) -> tuple[Any, dict[str, Any]]:
    """Wrap the pipeline's SVM in CalibratedClassifierCV with grouped inner folds."""
    from sklearn.calibration import CalibratedClassifierCV

    per_class = min(groups_per_class(y, groups).values())
    protocol = "grouped" if per_class >= 2 else "stratified"
    folds = min(5, per_class) if protocol == "grouped" else 3
    splits = cv_splits(protocol, y, groups, folds=folds, seed=seed)
    clf = pipeline.named_steps["clf"]
    pipeline.steps[-1] = (
        "clf",
        CalibratedClassifierCV(clf, method="sigmoid", cv=splits, ensemble=False),
    )
    return pipeline, {"method": "sigmoid", "folds": protocol, "n_folds": len(splits)}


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
) -> FitResult:
    """Select hyper-parameters by cross-validation, then fit on all of ``features``.

    features: (n, d); y: (n,) class names; groups: (n,) group ids for grouped folds.
    ``grid`` overrides the spec's default grid (an empty dict: no search).
    The reported CV score is the chosen candidate's mean fold accuracy.
    """
    from sklearn.base import clone
    from sklearn.model_selection import ParameterGrid

    classes = sorted(set(y.tolist()))
    if len(classes) < 2:
        only = classes[0] if classes else "none"
        msg = f"only one class ({only}) in the training samples; a classifier needs two or more"
        raise ConfigError(msg)
    start = time.perf_counter()
    base = build_pipeline(spec, scaler=scaler, seed=seed)
    space = resolve_grid(base, spec.grid if grid is None else grid)
    splits = cv_splits(protocol, y, groups, folds=folds, seed=seed)
    points = list(ParameterGrid(space)) if space else [{}]
    candidates = []
    failure = ""
    for i, params in enumerate(points):
        try:
            scores = _fold_scores(clone(base).set_params(**params), features, y, splits, jobs)
        except (ValueError, np.linalg.LinAlgError) as err:
            # e.g. QDA on a class with fewer samples than features: this point is unusable
            failure = f"{type(err).__name__}: {str(err).splitlines()[0]}"
        else:
            candidates.append(Candidate(dict(params), scores))
        if on_candidate is not None:
            on_candidate(i + 1, len(points))
    if not candidates:
        msg = (
            f"--model {spec.name} cannot be fit on these features at any grid point "
            f"({failure}); try another --model or --grid (e.g. qda: --grid solver=eigen "
            "--grid shrinkage=auto)"
        )
        raise ConfigError(msg)
    # the first of the best, as GridSearchCV picks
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
    report_audit = None
    if audit:
        other = "stratified" if protocol == "grouped" else "grouped"
        other_scores = _fold_scores(
            clone(base).set_params(**chosen.params),
            features,
            y,
            cv_splits(other, y, groups, folds=folds, seed=seed),
            jobs,
        )
        by_protocol = {protocol: chosen.mean, other: float(np.mean(other_scores))}
        report_audit = {
            "grouped": by_protocol["grouped"],
            "stratified": by_protocol["stratified"],
            "optimism": by_protocol["stratified"] - by_protocol["grouped"],
        }
    final = clone(base).set_params(**chosen.params)
    probability: dict[str, Any] = {"method": "native"}
    if spec.calibrate:
        final, probability = _calibrated(final, y, groups, seed)
    with _quiet_fit():
        final.fit(features, y)
    return FitResult(
        final,
        classes,
        dict(chosen.params),
        candidates,
        cv,
        report_audit,
        probability,
        time.perf_counter() - start,
    )


def repeated_splits(
    spec: ModelSpec,
    params: dict[str, Any],
    features: NDArray[np.float64],
    y: NDArray[Any],
    groups: NDArray[Any],
    *,
    scaler: str,
    protocol: str,
    repeats: int,
    test_size: float,
    seed: int,
    on_split: Callable[[int, int], None] | None = None,
    cycles: int = 1,
    recordings: NDArray[Any] | None = None,
    times_ns: NDArray[np.int64] | None = None,
    collapse: bool = False,
) -> dict[str, Any]:
    """Mean classification rate over ``repeats`` random train/test splits (seed 001's
    protocol: 50 splits), in total and per class, with ``params`` fixed.

    ``grouped`` holds whole groups out (GroupShuffleSplit); ``stratified`` splits samples
    at random within classes (StratifiedShuffleSplit), as the seed did. ``cycles`` > 1 also
    scores one decision per ``cycles`` consecutive test samples of a recording (the product
    of their probabilities: seed 001's multi-cycle decision). ``collapse`` scores
    ``label/param`` classes by their label alone (seed 001 Table IV's 10-way classifiers,
    rated per terrain).
    """
    from sklearn.base import clone
    from sklearn.metrics import recall_score
    from sklearn.model_selection import GroupShuffleSplit, StratifiedShuffleSplit

    from terrainctl.fusion import combine, consecutive_windows

    if repeats < 1 or not 0 < test_size < 1:
        msg = f"--repeat {repeats} / --test-size {test_size}: need repeat >= 1, 0 < test size < 1"
        raise ConfigError(msg)
    base = clone(build_pipeline(spec, scaler=scaler, seed=seed)).set_params(**params)

    def head(labels: NDArray[Any]) -> NDArray[Any]:
        if not collapse:
            return labels
        return np.array([str(v).split("/", 1)[0] for v in labels], dtype=object)

    classes = sorted(set(head(y).tolist()))
    if protocol == "grouped":
        splits = GroupShuffleSplit(n_splits=repeats, test_size=test_size, random_state=seed)
        pairs = splits.split(features, y, groups)
    else:
        splits = StratifiedShuffleSplit(n_splits=repeats, test_size=test_size, random_state=seed)
        pairs = splits.split(features, y)
    totals, per_class, multi = [], [], []
    for i, (train, test) in enumerate(pairs):
        try:
            with _quiet_fit():
                model = clone(base).fit(features[train], y[train])
        except (ValueError, np.linalg.LinAlgError) as err:
            msg = (
                f"--repeat: split {i + 1} cannot be fit ({str(err).splitlines()[0]}); "
                "a class has too few training samples there — raise --test-size's "
                "complement, record more runs, or use --cv stratified"
            )
            raise ConfigError(msg) from None
        predicted = head(model.predict(features[test]))
        truth = head(y[test])
        if cycles > 1 and recordings is not None and times_ns is not None:
            windows, _ = consecutive_windows(recordings[test], times_ns[test], cycles)
            if len(windows):
                proba = model.predict_proba(features[test])
                fused = combine(np.transpose(proba[windows], (1, 0, 2)), "product")
                decided = np.asarray(model.classes_)[np.argmax(fused, axis=1)]
                multi.append(float(np.mean(head(decided) == truth[windows[:, 0]])))
        totals.append(float(np.mean(predicted == truth)))
        present = [c for c in classes if (truth == c).any()]
        recalls = recall_score(truth, predicted, labels=present, average=None, zero_division=0.0)
        row = dict.fromkeys(classes, np.nan) | dict(zip(present, recalls, strict=True))
        per_class.append([row[c] for c in classes])
        if on_split is not None:
            on_split(i + 1, repeats)
    rates = np.nanmean(np.array(per_class, dtype=float), axis=0)
    return {
        "collapsed": collapse,
        "repeats": repeats,
        "protocol": protocol,
        "test_size": test_size,
        "total": float(np.mean(totals)),
        "total_std": float(np.std(totals)),
        "cycles": cycles,
        "total_cycles": float(np.mean(multi)) if multi else None,
        "per_class": {
            c: None if np.isnan(r) else float(r) for c, r in zip(classes, rates, strict=True)
        },
    }
