"""The HMM meta-classifier: sklearn's estimator checks, and a problem only order solves."""

from __future__ import annotations

import io

import numpy as np
import pytest
import skops.io as sio
from sklearn.discriminant_analysis import QuadraticDiscriminantAnalysis
from sklearn.utils.estimator_checks import parametrize_with_checks

from terrainctl.hmm_meta import HMMMetaClassifier

# each class visits prototypes a (+2) and b (-2) twice in four segments, in its own order:
# per position two classes share a prototype, so one segment cannot tell them apart, and
# the counts are equal (2 a, 2 b), so only the order of the segments' decisions can
ORDERS = {"A": "aabb", "B": "bbaa", "C": "abab"}


def _cycles(n_per_class: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x, y = [], []
    for label, order in ORDERS.items():
        for _ in range(n_per_class):
            centre = np.array([2.0 if p == "a" else -2.0 for p in order])
            windows = centre[:, None] + 0.5 * rng.standard_normal((4, 3))  # 3 features each
            x.append(windows.ravel())
            y.append(label)
    return np.array(x), np.array(y)


@parametrize_with_checks([HMMMetaClassifier(segments=1, n_states=2, n_iter=5)])
def test_sklearn_estimator_checks(estimator: HMMMetaClassifier, check: object) -> None:
    check(estimator)  # type: ignore[operator]


def test_order_decides_where_single_segments_cannot() -> None:
    x, y = _cycles(60, seed=0)
    xt, yt = _cycles(40, seed=1)
    model = HMMMetaClassifier(segments=4, n_states=4, random_state=0).fit(x, y)
    accuracy = float(np.mean(model.predict(xt) == yt))
    assert accuracy >= 0.95
    # any one segment: one class is told apart, the other two are a coin flip: about 2/3
    for s in range(4):
        qda = QuadraticDiscriminantAnalysis(reg_param=0.01).fit(x[:, 3 * s : 3 * s + 3], y)
        single = float(np.mean(qda.predict(xt[:, 3 * s : 3 * s + 3]) == yt))
        assert single < 0.75
    proba = model.predict_proba(xt)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    assert list(model.classes_) == ["A", "B", "C"]


def test_skops_round_trip_keeps_only_arrays_and_sklearn_parts() -> None:
    x, y = _cycles(20, seed=2)
    model = HMMMetaClassifier(segments=4, n_states=3, random_state=0).fit(x, y)
    data = sio.dumps(model)
    untrusted = sio.get_untrusted_types(data=data)
    assert untrusted == ["terrainctl.hmm_meta.HMMMetaClassifier"]
    loaded = sio.loads(data, trusted=untrusted)
    np.testing.assert_array_equal(loaded.predict(x), model.predict(x))
    assert model.transmat_.shape == (3, 3, 3) and model.emissionprob_.shape == (3, 3, 3)
    assert io.BytesIO(data).getvalue()[:2] == b"PK"


def test_columns_must_split_into_the_segments() -> None:
    x, y = _cycles(10, seed=3)
    with pytest.raises(ValueError, match="do not split into segments=5"):
        HMMMetaClassifier(segments=5).fit(x, y)
