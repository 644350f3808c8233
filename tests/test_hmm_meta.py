"""The HMM meta-classifier: sklearn's estimator checks, and a problem only order solves."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import pytest
import skops.io as sio
from sklearn.discriminant_analysis import QuadraticDiscriminantAnalysis
from sklearn.utils.estimator_checks import parametrize_with_checks

from terrainctl.core.hmm_meta import HMMMetaClassifier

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


@parametrize_with_checks(
    [
        HMMMetaClassifier(segments=1, n_states=1, n_iter=5),
        HMMMetaClassifier(segments=1, n_states=2, topology="ergodic", n_iter=5),
    ]
)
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
    model = HMMMetaClassifier(segments=4, n_states=4, random_state=0).fit(x, y)
    data = sio.dumps(model)
    untrusted = sio.get_untrusted_types(data=data)
    assert untrusted == ["terrainctl.core.hmm_meta.HMMMetaClassifier"]
    loaded = sio.loads(data, trusted=untrusted)
    np.testing.assert_array_equal(loaded.predict(x), model.predict(x))
    assert model.transmat_.shape == (3, 4, 4) and model.emissionprob_.shape == (3, 4, 3)
    assert io.BytesIO(data).getvalue()[:2] == b"PK"


def test_columns_must_split_into_the_segments() -> None:
    x, y = _cycles(10, seed=3)
    with pytest.raises(ValueError, match="do not split into segments=5"):
        HMMMetaClassifier(segments=5).fit(x, y)


def test_the_cycle_chain_is_what_baum_welch_gives_and_k_cycles_are_one_sequence() -> None:
    from hmmlearn.hmm import CategoricalHMM

    x, y = _cycles(30, seed=4)
    model = HMMMetaClassifier(segments=4, n_states=4, random_state=0).fit(x, y)
    # state s = segment s: start in 0, s -> s + 1, the last back to the first
    np.testing.assert_array_equal(model.startprob_[0], [1, 0, 0, 0])
    np.testing.assert_array_equal(model.transmat_[1], np.roll(np.eye(4), 1, axis=1))
    # Baum-Welch (emissions only) from that chain lands on the emissions fit() set
    codes = np.searchsorted(model.classes_, y)
    sequences = model.decisions(x)  # in-sample decisions: any sequences will do
    rows = sequences[codes == 0]
    bw = CategoricalHMM(
        n_components=4, n_features=3, init_params="", params="e", n_iter=5,
        emissionprob_prior=1.0 + model.pseudocount,
    )  # fmt: skip
    bw.startprob_, bw.transmat_ = model.startprob_[0], model.transmat_[0]
    bw.emissionprob_ = np.full((4, 3), 1 / 3)
    bw.fit(rows.reshape(-1, 1), lengths=[4] * len(rows))
    counts = np.full((4, 3), model.pseudocount)
    for segment in range(4):
        np.add.at(counts[segment], rows[:, segment], 1.0)
    np.testing.assert_allclose(bw.emissionprob_, counts / counts.sum(1, keepdims=True))
    # three cycles: one 12-symbol sequence scores as the sum of the three cycles' scores
    three = model.decisions(x[:3]).ravel()
    np.testing.assert_allclose(
        model.sequence_log_likelihoods(three), model.log_likelihoods(x[:3]).sum(axis=0)
    )


def _bounce5_cycles(runs: int, n_cycles: int) -> dict[str, np.ndarray]:
    """The bounce5 world's true pitch (its camera tracking is tested elsewhere) cut into
    cycles: fft_seg and fft_all features, run ids and terrains."""
    from terrainctl.features.bounce import cycle_features
    from terrainctl.synthetic import bounce5

    out: dict[str, list[object]] = {"fft_seg": [], "fft_all": [], "run": [], "label": []}
    step = int(bounce5.SIM_HZ / bounce5.CAMERA_HZ)
    for terrain in bounce5.TERRAINS:
        for gait in bounce5.GAITS:
            for run in range(runs):
                motion = bounce5.run_motion(0, terrain, gait, run, n_cycles)
                t_ns = np.round(motion.t_s[::step] * 1e9).astype(np.int64)
                edges = np.round(motion.cycle_s * 1e9).astype(np.int64)
                f = cycle_features(
                    motion.pitch[::step], motion.roll[::step], t_ns,
                    np.stack([edges[:-1], edges[1:]], axis=1), rate_hz=bounce5.CAMERA_HZ,
                )  # fmt: skip
                out["fft_seg"].append(f["fft_seg"])
                out["fft_all"].append(f["fft_all"])
                out["run"] += [f"{terrain}-{gait}-{run}"] * n_cycles
                out["label"] += [terrain] * n_cycles
    return {k: np.vstack(v) if k.startswith("fft") else np.array(v) for k, v in out.items()}


def _rates(proba: np.ndarray, classes: np.ndarray, labels: np.ndarray, runs: np.ndarray) -> Any:
    """One decision per cycle, and per 3 consecutive cycles of a run (product)."""
    one = float(np.mean(classes[proba.argmax(axis=1)] == labels))
    log_p, three = np.log(np.clip(proba, 1e-300, None)), []
    for run in dict.fromkeys(runs):
        rows = np.flatnonzero(runs == run)
        for s in range(0, len(rows) - 2, 3):
            w = rows[s : s + 3]
            three.append(classes[log_p[w].sum(axis=0).argmax()] == labels[w[0]])
    return one, float(np.mean(three))


def test_hmm_meta_beats_its_parts_and_the_best_single_cycle_classifier_on_bounce5() -> None:
    """Seed 001 §V-B: QDA 83 % per cycle; the meta-classifier 84 %, 90 % over three cycles.
    Held out by run (runs 6-7 of each terrain and gait), the train pipelines (minmax)."""
    from terrainctl.core.models import MODELS, build_pipeline

    d = _bounce5_cycles(runs=8, n_cycles=9)
    test = np.array([int(r.rsplit("-", 1)[1]) >= 6 for r in d["run"]])
    y, runs = d["label"], d["run"]
    meta = build_pipeline(MODELS["hmm-meta"], scaler="minmax", seed=0)
    meta.fit(d["fft_seg"][~test], y[~test])
    meta_one, meta_three = _rates(meta.predict_proba(d["fft_seg"][test]), meta.classes_, y[test],
                                  runs[test])  # fmt: skip
    # the best single-cycle classifier: QDA on either space at its best regularisation
    # *on the test runs* (generous to QDA)
    best_qda = 0.0
    for space in ("fft_seg", "fft_all"):
        for reg in (1e-5, 1e-4, 1e-3, 1e-2, 1e-1):
            qda = build_pipeline(MODELS["qda"], scaler="minmax", seed=0)
            try:
                qda.set_params(clf__reg_param=reg).fit(d[space][~test], y[~test])
            except np.linalg.LinAlgError:
                continue  # too little regularisation for these covariances
            best_qda = max(best_qda, float(np.mean(qda.predict(d[space][test]) == y[test])))
    # its parts: each segment's QDA alone
    clf = meta.named_steps["clf"]
    decisions = clf.decisions(meta.named_steps["scale"].transform(d["fft_seg"][test]))
    parts = [float(np.mean(clf.classes_[decisions[:, s]] == y[test])) for s in range(8)]
    assert max(parts) < 0.65 < meta_one  # every segment alone: 0.35-0.62
    # QDA's regularisation picked on the test runs: 0.906 (fft_seg, 1e-4); hmm-meta 0.967
    assert meta_three >= best_qda + 0.05, (meta_three, best_qda)
    assert meta_one >= best_qda - 0.03, (meta_one, best_qda)  # one cycle: 0.883 vs 0.906
