"""The classifiers ``terrainctl train`` fits: scikit-learn pipelines and their grids.

Every model is a :class:`~sklearn.pipeline.Pipeline` ``scale → [map →] clf`` whose last step
has ``predict_proba`` (fusion needs probabilities). SVMs and ridge select their
hyper-parameters on the plain decisions; the saved model wraps the chosen estimator in
:class:`~sklearn.calibration.CalibratedClassifierCV` (sigmoid, ``ensemble=False``) whose
Platt maps are fit on the selection's out-of-fold decisions (grouped folds), so its
probabilities are calibrated on held-out groups.

Selection (folds, grid, fit, repeated splits) lives in :mod:`terrainctl.core.model_selection`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from terrainctl.errors import ConfigError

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


def _ridge(seed: int) -> Any:
    from sklearn.linear_model import RidgeClassifier

    return RidgeClassifier()


def _hgb(seed: int) -> Any:
    from sklearn.ensemble import HistGradientBoostingClassifier

    # 63 bins and small trees: ~4x faster than the defaults on 2.7k x 200, same accuracy
    return HistGradientBoostingClassifier(max_bins=63, random_state=seed)


def _extra_trees(seed: int) -> Any:
    from sklearn.ensemble import ExtraTreesClassifier

    return ExtraTreesClassifier(n_estimators=300, random_state=seed)


def _mlp(hidden: int) -> Callable[[int], Any]:
    """Seed 001's ANN: log-sigmoid hidden units, gradient descent with (classical) momentum
    and an adaptive learning rate (Matlab's traingdx, 1000 epochs; scikit-learn's ``adaptive``
    divides the rate by 5 when two epochs fail to lower the loss, from 0.01)."""

    def make(seed: int) -> Any:
        from sklearn.neural_network import MLPClassifier

        return MLPClassifier(
            hidden_layer_sizes=(hidden,),
            activation="logistic",
            solver="sgd",
            momentum=0.9,
            nesterovs_momentum=False,
            learning_rate="adaptive",
            learning_rate_init=0.01,
            max_iter=1000,  # traingdx's default epochs
            random_state=seed,
        )

    return make


def _mlp_adam(seed: int) -> Any:
    from sklearn.neural_network import MLPClassifier

    return MLPClassifier(hidden_layer_sizes=(15,), max_iter=3000, random_state=seed)


def _hmm_meta(seed: int) -> Any:
    from terrainctl.core.hmm_meta import HMMMetaClassifier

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
    estimator has no native probabilities and is wrapped for them after selection;
    ``fallback`` is the grid searched instead when no point of the default grid can be fit.
    """

    name: str
    summary: str
    make: Callable[[int], Any]
    grid: dict[str, list[Any]] = field(default_factory=dict)
    calibrate: bool = False
    feature_map: Callable[[int], Any] | None = None
    fallback: dict[str, list[Any]] | None = None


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
            # wide tables (168 features) or classes with fewer samples than features: the
            # svd solver fits nowhere; eigen + shrinkage toward the mean variance keeps every
            # class covariance full rank (tol only guards exact zeros: minmax-scaled FFT bins
            # have tiny variances)
            fallback={
                "clf__solver": ["eigen"],
                "clf__tol": [1e-12],
                "clf__shrinkage": [0.01, 0.1, 0.3, 0.7],
            },
        ),
        ModelSpec("logistic", "logistic regression: the LogDA of seed 001", _logistic),
        ModelSpec(
            "ridge",
            "ridge classifier (MiniRocket's), grid over alpha, sigmoid-calibrated",
            _ridge,
            {"clf__alpha": [float(10.0**e) for e in range(-3, 4)]},
            calibrate=True,
        ),
        ModelSpec(
            "hgb",
            "histogram gradient boosting, grid over the leaves per tree",
            _hgb,
            {"clf__max_leaf_nodes": [7, 15]},
        ),
        ModelSpec(
            "extra-trees",
            "extremely randomised trees (300), grid over the features tried per split",
            _extra_trees,
            {"clf__max_features": ["sqrt", 0.3]},
        ),
        ModelSpec("mlp-10", "seed 001's ANN: 10 log-sigmoid units, SGD + momentum", _mlp(10)),
        ModelSpec("mlp-15", "seed 001's ANN: 15 log-sigmoid units, SGD + momentum", _mlp(15)),
        ModelSpec("mlp-adam", "neural network, 15 ReLU units, Adam (a modern variant)", _mlp_adam),
        ModelSpec(
            "hmm-meta",
            "segment QDAs + one HMM per class over their decisions (seed 001; bounce fft_seg)",
            _hmm_meta,
        ),
    )
}


# what `train --model auto` cross-validates (same grouped folds) before keeping the best
AUTO_PORTFOLIO = ("svm-rbf", "hgb", "extra-trees", "logistic", "ridge")


def model_spec(name: str) -> ModelSpec:
    """The spec of a model name, or a ConfigError (param ``model name``) listing the names."""
    if name not in MODELS:
        msg = f"model name {name!r}: unknown (available: {', '.join(MODELS)})"
        raise ConfigError(msg, param="model name")
    return MODELS[name]


def _scaler(name: str) -> Any:
    from sklearn.preprocessing import MinMaxScaler, StandardScaler

    if name == "minmax":
        return MinMaxScaler()  # [0, 1], as seed 002 pre-scales
    if name == "standard":
        return StandardScaler()
    msg = f"scaler {name!r}: unknown (use {' or '.join(SCALERS)})"
    raise ConfigError(msg, param="scaler")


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
            msg = (
                f"grid parameter {key}: not a parameter of this model "
                f"(one of: {', '.join(choices)})"
            )
            raise ConfigError(msg, param="grid parameter")
        resolved[matches[0]] = values
    return resolved
