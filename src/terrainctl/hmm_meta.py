"""The HMM meta-classifier of seed 001 §V-B: segment classifiers → decision sequences → HMMs.

Each gait cycle is cut into ``segments`` overlapping windows (the ``fft_seg`` feature space
of the ``bounce`` extractor: ``segments × bins`` columns, window by window). One QDA per
segment classifies its window; the cycle's eight decisions form an observation sequence.
One discrete-emission HMM per class (hmmlearn ``CategoricalHMM``, ``n_states`` hidden
states) is trained on the sequences of a *different* subset of the training cycles than
the QDAs saw, and a cycle goes to the class whose HMM gives its sequence the highest
log-likelihood. ``predict_proba`` is the softmax of those log-likelihoods, so the product
of the probabilities of k cycles ranks classes as the sum of their log-likelihoods: the
paper's multi-cycle decision (``terrainctl evaluate --cycles k``).

Only arrays are kept after ``fit`` (the HMMs' start, transition and emission
probabilities; the QDAs are scikit-learn's), so the model is a plain skops file.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.utils.multiclass import unique_labels
from sklearn.utils.validation import check_is_fitted, validate_data


def _rows_sum_to_one(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rows that Baum-Welch never updated (a state or transition no sequence used, e.g.
    one-window cycles) come back as zeros: make them uniform, as hmmlearn initialises."""
    p = np.array(p, dtype=np.float64, copy=True)
    flat = p.reshape(-1, p.shape[-1])
    dead = ~np.isfinite(flat).all(axis=1) | (flat.sum(axis=1) <= 0)
    flat[dead] = 1.0 / flat.shape[1]
    return flat.reshape(p.shape)


class HMMMetaClassifier(ClassifierMixin, BaseEstimator):  # type: ignore[misc]
    """Segment QDAs + one CategoricalHMM per class over the segment decisions.

    Parameters: ``segments`` (windows per cycle; the columns must split evenly),
    ``n_states`` (hidden states per HMM), ``hmm_fraction`` (share of the training cycles,
    per class, kept aside for the HMMs), ``shrinkage`` (of the QDAs' covariances, scikit-
    learn's ``solver="eigen"``; "auto" = Ledoit-Wolf), ``pseudocount`` (Dirichlet prior of
    the HMMs, hmmlearn's ``*_prior = 1 + pseudocount``: no probability is estimated as
    exactly 0 from few sequences), ``n_iter`` (Baum-Welch iterations), ``random_state``.
    """

    def __init__(
        self,
        segments: int = 8,
        n_states: int = 8,
        hmm_fraction: float = 0.5,
        shrinkage: float | str = "auto",
        pseudocount: float = 0.1,
        n_iter: int = 50,
        random_state: int = 0,
    ) -> None:
        self.segments = segments
        self.n_states = n_states
        self.hmm_fraction = hmm_fraction
        self.shrinkage = shrinkage
        self.pseudocount = pseudocount
        self.n_iter = n_iter
        self.random_state = random_state

    def _windows(self, X: NDArray[np.float64]) -> list[NDArray[np.float64]]:  # noqa: N803
        width = X.shape[1] // self.segments
        return [X[:, s * width : (s + 1) * width] for s in range(self.segments)]

    def _split(self, y: NDArray[np.intp]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Per class: a share for the QDAs and the rest for the HMMs (each at least one)."""
        rng = np.random.default_rng(self.random_state)
        qda, hmm = [], []
        for c in np.unique(y):
            rows = rng.permutation(np.flatnonzero(y == c))
            k = round(len(rows) * self.hmm_fraction)
            k = min(max(k, 1), len(rows) - 2)  # fit checks at least 3 rows per class
            hmm.append(rows[:k])
            qda.append(rows[k:])
        return np.concatenate(qda), np.concatenate(hmm)

    def fit(self, X: Any, y: Any) -> HMMMetaClassifier:  # noqa: N803
        """X: (n, segments·bins) fft_seg features of n cycles; y: (n,) class labels."""
        from hmmlearn.hmm import CategoricalHMM
        from sklearn.discriminant_analysis import QuadraticDiscriminantAnalysis

        X, y = validate_data(self, X, y)  # noqa: N806
        if self.segments < 1 or X.shape[1] % self.segments:
            msg = (
                f"{X.shape[1]} feature columns do not split into segments={self.segments} "
                "equal windows (use the bounce extractor's fft_seg space)"
            )
            raise ValueError(msg)
        self.classes_ = unique_labels(y)
        if len(self.classes_) < 2:
            msg = "HMMMetaClassifier needs samples of at least two classes; got 1 class"
            raise ValueError(msg)
        codes = np.searchsorted(self.classes_, y)
        fewest = int(np.bincount(codes).min())
        if fewest < 2:
            msg = (
                f"HMMMetaClassifier needs 2 or more samples per class (one for the segment "
                f"QDAs, one for the HMMs); a class has {fewest} sample"
            )
            raise ValueError(msg)
        qda_rows, hmm_rows = self._split(codes)
        self.segment_classifiers_ = []
        for window in self._windows(X):
            # tol: FFT magnitudes are strongly correlated, small eigenvalues are real
            qda = QuadraticDiscriminantAnalysis(solver="eigen", shrinkage=self.shrinkage, tol=1e-12)
            self.segment_classifiers_.append(qda.fit(window[qda_rows], codes[qda_rows]))
        sequences = self._sequences(X)
        k, s = len(self.classes_), self.n_states
        self.startprob_ = np.empty((k, s))
        self.transmat_ = np.empty((k, s, s))
        self.emissionprob_ = np.empty((k, s, k))
        for c in range(k):
            rows = hmm_rows[codes[hmm_rows] == c]
            model = CategoricalHMM(
                n_components=s,
                n_features=k,
                n_iter=self.n_iter,
                random_state=self.random_state,
                init_params="ste",
            )
            model.fit(sequences[rows].reshape(-1, 1), lengths=[self.segments] * len(rows))
            self.startprob_[c] = _rows_sum_to_one(model.startprob_)
            self.transmat_[c] = _rows_sum_to_one(model.transmat_)
            self.emissionprob_[c] = _rows_sum_to_one(model.emissionprob_)
        return self

    def _sequences(self, X: NDArray[np.float64]) -> NDArray[np.intp]:  # noqa: N803
        """(n, segments) the segment classifiers' decisions, as class codes."""
        columns = [
            qda.predict(w)
            for qda, w in zip(self.segment_classifiers_, self._windows(X), strict=True)
        ]
        return np.column_stack(columns).astype(np.intp)

    def log_likelihoods(self, X: Any) -> NDArray[np.float64]:  # noqa: N803
        """(n, classes) log P(sequence | HMM of class) per cycle."""
        from hmmlearn.hmm import CategoricalHMM

        check_is_fitted(self)
        X = validate_data(self, X, reset=False)  # noqa: N806
        sequences = self._sequences(X)
        # many cycles share a decision sequence: score each distinct one once
        distinct, inverse = np.unique(sequences, axis=0, return_inverse=True)
        k = len(self.classes_)
        scores = np.empty((len(distinct), k))
        for c in range(k):
            model = CategoricalHMM(n_components=self.n_states, n_features=k, init_params="")
            model.startprob_ = self.startprob_[c]
            model.transmat_ = self.transmat_[c]
            model.emissionprob_ = self.emissionprob_[c]
            for i, sequence in enumerate(distinct):
                scores[i, c] = model.score(sequence.reshape(-1, 1))
        out: NDArray[np.float64] = scores[np.ravel(inverse)]
        return out

    def predict_proba(self, X: Any) -> NDArray[np.float64]:  # noqa: N803
        """Softmax of the per-class log-likelihoods (uniform class prior)."""
        ll = self.log_likelihoods(X)
        ll = ll - ll.max(axis=1, keepdims=True)
        p = np.exp(ll)
        proba: NDArray[np.float64] = p / p.sum(axis=1, keepdims=True)
        return proba

    def predict(self, X: Any) -> NDArray[Any]:  # noqa: N803
        """The class of the most likely HMM."""
        ll = self.log_likelihoods(X)
        labels: NDArray[Any] = self.classes_[np.argmax(ll, axis=1)]
        return labels
