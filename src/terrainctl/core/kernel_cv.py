"""Cross-validated accuracy of an RBF SVM over a C × gamma grid from cached kernels.

For each fold the scaler is fit on the training part and the squared distances are
computed once; for each gamma the kernel ``exp(-gamma · d²)`` is computed once and every C
is fit on it (``SVC(kernel="precomputed")``). LIBSVM then looks kernel values up instead of
recomputing them: the same fold scores as fitting ``SVC(kernel="rbf")`` point by point
(up to float round-off in the kernel), several times faster. Folds × gammas run on threads
(LIBSVM releases the GIL). The saved model is still an ordinary RBF ``SVC``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

# above this many rows the folds' cached distance matrices (about 1.2 n² float64 in all,
# plus two kernels per thread) get too large
MAX_ROWS = 5000
_KEYS = {"clf__C", "clf__gamma"}


def applies(pipeline: Any, points: list[dict[str, Any]], n_rows: int) -> bool:
    """Whether ``pipeline`` is ``scale → SVC(rbf)`` and ``points`` vary only numeric C, gamma."""
    from sklearn.svm import SVC

    names = [name for name, _ in pipeline.steps]
    clf = pipeline.steps[-1][1]
    if names != ["scale", "clf"] or type(clf) is not SVC or clf.kernel != "rbf":
        return False
    if n_rows > MAX_ROWS or any(set(p) - _KEYS for p in points):
        return False
    gammas = [p.get("clf__gamma", clf.gamma) for p in points]
    return all(isinstance(g, int | float) and not isinstance(g, bool) for g in gammas)


def _sq_distances(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n, m) squared Euclidean distances between the rows of a (n, d) and b (m, d)."""
    d2 = (a * a).sum(axis=1)[:, None] + (b * b).sum(axis=1)[None, :] - 2.0 * (a @ b.T)
    result: NDArray[np.float64] = np.maximum(d2, 0.0)
    return result


def fold_scores(
    pipeline: Any,
    points: list[dict[str, Any]],
    features: NDArray[np.float64],
    y: NDArray[Any],
    splits: list[tuple[NDArray[np.intp], NDArray[np.intp]]],
    jobs: int,
) -> list[list[float]]:
    """Accuracy on every fold for every point (``applies`` must hold): (points, folds)."""
    return fold_fits(pipeline, points, features, y, splits, jobs)[0]


def fold_fits(
    pipeline: Any,
    points: list[dict[str, Any]],
    features: NDArray[np.float64],
    y: NDArray[Any],
    splits: list[tuple[NDArray[np.intp], NDArray[np.intp]]],
    jobs: int,
    *,
    decide: bool = False,
) -> tuple[list[list[float]], list[NDArray[np.float64] | None] | None]:
    """Fold accuracies (points, folds) and, with ``decide``, each point's out-of-fold
    ``decision_function`` values: (n, k) in sorted class order ((n, 1) for two classes),
    None for a point whose folds' training parts lack a class. The folds must cover every
    row once."""
    from joblib import Parallel, delayed
    from sklearn.base import clone
    from sklearn.svm import SVC

    clf = pipeline.steps[-1][1]
    base = clf.get_params() | {"kernel": "precomputed"}
    gammas = sorted({float(p.get("clf__gamma", clf.gamma)) for p in points})
    by_gamma = {
        g: [i for i, p in enumerate(points) if float(p.get("clf__gamma", clf.gamma)) == g]
        for g in gammas
    }
    n_classes = len(np.unique(y))

    def distances(fold: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        train, test = splits[fold]
        scaler = clone(pipeline.steps[0][1]).fit(features[train])
        a = np.asarray(scaler.transform(features[train]), dtype=np.float64)
        b = np.asarray(scaler.transform(features[test]), dtype=np.float64)
        return _sq_distances(a, a), _sq_distances(b, a)

    pool = Parallel(n_jobs=jobs, prefer="threads")
    cached = pool(delayed(distances)(f) for f in range(len(splits)))

    def run(fold: int, gamma: float) -> list[tuple[int, float, NDArray[np.float64] | None]]:
        train, test = splits[fold]
        k_train = np.exp(-gamma * cached[fold][0])
        k_test = np.exp(-gamma * cached[fold][1])
        scores = []
        for i in by_gamma[gamma]:
            C = float(points[i].get("clf__C", clf.C))  # noqa: N806
            model = SVC(**(base | {"C": C})).fit(k_train, y[train])
            if decide and len(model.classes_) == n_classes:
                predicted, decided = _predict_and_decide(model, k_test)
            else:
                predicted, decided = model.predict(k_test), None
            scores.append((i, float(np.mean(predicted == y[test])), decided))
        return scores

    tasks = [(f, g) for f in range(len(splits)) for g in gammas]
    results = pool(delayed(run)(f, g) for f, g in tasks)
    table = np.zeros((len(points), len(splits)))
    width = 1 if n_classes == 2 else n_classes
    decisions: list[NDArray[np.float64] | None] = [np.empty((len(y), width)) for _ in points]
    for (fold, _), scores in zip(tasks, results, strict=True):
        for i, value, decided in scores:
            table[i, fold] = value
            out = decisions[i]
            if out is not None:
                decisions[i] = None if decided is None else _put(out, splits[fold][1], decided)
    rows = [[float(v) for v in row] for row in table]
    return rows, decisions if decide else None


def _predict_and_decide(
    model: Any, k_test: NDArray[np.float64]
) -> tuple[NDArray[Any], NDArray[np.float64]]:
    """``model.predict`` and ``model.decision_function`` (ovr shape) from one pass of
    LIBSVM's one-vs-one decision values d (pairs (i, j), i < j, in LIBSVM's order):
    LIBSVM's vote (d > 0: i, else j; the first of the most voted) and scikit-learn's ovr
    transform (votes for d >= 0 / d < 0 plus confidence sums / (3 (|sum| + 1)); the sums in
    matrix order, equal to scikit-learn's up to round-off)."""
    classes = model.classes_
    if len(classes) == 2:  # scikit-learn's sign: >= 0 is classes[1], as LIBSVM's vote
        value = np.asarray(model.decision_function(k_test), dtype=np.float64)
        return classes[(value >= 0).astype(np.intp)], value
    model.set_params(decision_function_shape="ovo")
    pairs = np.asarray(model.decision_function(k_test), dtype=np.float64)
    model.set_params(decision_function_shape="ovr")
    first, second = _pair_members(len(classes))
    votes = (pairs > 0) @ first + (pairs <= 0) @ second
    ovr_votes = (pairs >= 0) @ first + (pairs < 0) @ second
    sums = pairs @ (first - second)
    decided = ovr_votes + sums / (3 * (np.abs(sums) + 1))
    return classes[np.argmax(votes, axis=1)], decided


def _pair_members(k: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(P, k) one-hot of each pair's first class i and of its second class j (i < j)."""
    pairs = [(i, j) for i in range(k) for j in range(i + 1, k)]
    first, second = np.zeros((len(pairs), k)), np.zeros((len(pairs), k))
    for p, (i, j) in enumerate(pairs):
        first[p, i] = second[p, j] = 1.0
    return first, second


def _put(
    out: NDArray[np.float64], rows: NDArray[np.intp], values: NDArray[np.float64]
) -> NDArray[np.float64]:
    out[rows] = values.reshape(len(rows), -1)
    return out
