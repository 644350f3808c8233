"""The HMM meta-classifier of seed 001 §V-B: segment classifiers → decision sequences → HMMs.

Each gait cycle is cut into ``segments`` overlapping windows (the ``fft_seg`` feature space
of the ``bounce`` extractor: ``segments × bins`` columns, window by window). One QDA per
segment classifies its window; the cycle's eight decisions form an observation sequence.
One discrete-emission HMM per class (hmmlearn ``CategoricalHMM``) scores it, and a cycle
goes to the class whose HMM gives its sequence the highest log-likelihood.

The reading of the paper chosen here (``topology="cycle"``, the default): "5 hidden Markov
models (one for each terrain class) consisting of 8 states (one for each cycle segment)"
— state s emits the decision of segment s and leads to state s + 1, the last back to the
first, so k cycles are one 8k-symbol sequence through the same HMM ("the observation
sequence can be of any length without altering the classifier"). Baum-Welch from that
chain (start in state 0) re-estimating the emissions only (the chain is the reading, and a
cycle's 8 symbols never show the last → first transition) gives, on a deterministic chain,
the per-segment decision counts with a Dirichlet pseudocount in one step: those are set
directly. The decisions the HMMs learn from are *cross-fitted* (each training cycle decided
by segment QDAs fit on the other folds), so the HMMs see held-out decisions of all the
training cycles while the final QDAs are fit on all of them; each segment QDA's
regularisation is chosen from ``reg_params`` by that cross-fitted accuracy.
``topology="ergodic"`` is the earlier reading, for comparison: randomly initialised fully
connected HMMs of ``n_states`` states trained by Baum-Welch.

``predict_proba`` is the softmax of the log-likelihoods, so the product of the
probabilities of k cycles ranks classes as the sum of their log-likelihoods, which with
the cyclic chain equals the log-likelihood of the 8k-symbol sequence (``evaluate
--decision-cycles k``). Only arrays are kept after ``fit`` (start, transition and emission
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
    ``n_states`` (hidden states per HMM; ``cycle`` needs one per segment), ``topology``
    (``cycle``: state s = segment s, see the module docstring; ``ergodic``: random init),
    ``reg_params`` (candidate QDA regularisations, one chosen per segment), ``folds``
    (cross-fitting of the decisions the HMMs learn from), ``pseudocount`` (Dirichlet prior
    of the HMMs, hmmlearn's ``*_prior = 1 + pseudocount``), ``n_iter`` (Baum-Welch
    iterations), ``random_state``.
    """

    def __init__(
        self,
        segments: int = 8,
        n_states: int = 8,
        topology: str = "cycle",
        reg_params: tuple[float, ...] = (1e-5, 1e-4, 1e-3, 1e-2),
        folds: int = 5,
        pseudocount: float = 0.5,
        n_iter: int = 50,
        random_state: int = 0,
    ) -> None:
        self.segments = segments
        self.n_states = n_states
        self.topology = topology
        self.reg_params = reg_params
        self.folds = folds
        self.pseudocount = pseudocount
        self.n_iter = n_iter
        self.random_state = random_state

    def _windows(self, X: NDArray[np.float64]) -> list[NDArray[np.float64]]:  # noqa: N803
        width = X.shape[1] // self.segments
        return [X[:, s * width : (s + 1) * width] for s in range(self.segments)]

    def _check_params(self, n_columns: int) -> None:
        if self.segments < 1 or n_columns % self.segments:
            msg = (
                f"{n_columns} feature columns do not split into segments={self.segments} "
                "equal windows (use the bounce extractor's fft_seg space)"
            )
            raise ValueError(msg)
        if self.topology not in ("cycle", "ergodic"):
            msg = f"topology={self.topology!r}: use 'cycle' or 'ergodic'"
            raise ValueError(msg)
        if self.topology == "cycle" and self.n_states != self.segments:
            msg = (
                f"topology='cycle' has one state per segment: n_states={self.n_states} "
                f"!= segments={self.segments}"
            )
            raise ValueError(msg)
        if not self.reg_params:
            msg = "reg_params: give at least one QDA regularisation"
            raise ValueError(msg)

    def _segment_qdas(
        self,
        X: NDArray[np.float64],  # noqa: N803
        codes: NDArray[np.intp],
        folds: int,
    ) -> tuple[list[Any], NDArray[np.intp]]:
        """Per segment the QDA of best cross-fitted accuracy over ``reg_params``, refit on
        all rows, and the (n, segments) cross-fitted decisions of that choice."""
        from sklearn.discriminant_analysis import QuadraticDiscriminantAnalysis
        from sklearn.model_selection import StratifiedKFold, cross_val_predict

        cv = StratifiedKFold(folds, shuffle=True, random_state=self.random_state)
        qdas, decisions = [], []
        for window in self._windows(X):
            best: tuple[float, float, NDArray[np.intp]] | None = None
            for reg in self.reg_params:
                qda = QuadraticDiscriminantAnalysis(reg_param=reg)
                try:
                    oof = cross_val_predict(qda, window, codes, cv=cv)
                except (ValueError, np.linalg.LinAlgError):
                    continue  # a covariance too singular at this regularisation
                accuracy = float(np.mean(oof == codes))
                if best is None or accuracy > best[0]:
                    best = (accuracy, reg, oof)
            if best is None:
                msg = f"no reg_params value {self.reg_params} lets the segment QDAs fit"
                raise ValueError(msg)
            qdas.append(QuadraticDiscriminantAnalysis(reg_param=best[1]).fit(window, codes))
            decisions.append(best[2])
        return qdas, np.column_stack(decisions).astype(np.intp)

    def fit(self, X: Any, y: Any) -> HMMMetaClassifier:  # noqa: N803
        """X: (n, segments·bins) fft_seg features of n cycles; y: (n,) class labels."""
        from hmmlearn.hmm import CategoricalHMM

        X, y = validate_data(self, X, y)  # noqa: N806
        self._check_params(X.shape[1])
        self.classes_ = unique_labels(y)
        if len(self.classes_) < 2:
            msg = "HMMMetaClassifier needs samples of at least two classes; got 1 class"
            raise ValueError(msg)
        codes = np.searchsorted(self.classes_, y)
        fewest = int(np.bincount(codes).min())
        if fewest < 2:
            msg = (
                f"HMMMetaClassifier needs 2 or more samples per class (the HMMs learn from "
                f"cross-fitted segment decisions); a class has {fewest} sample"
            )
            raise ValueError(msg)
        self.segment_classifiers_, sequences = self._segment_qdas(X, codes, min(self.folds, fewest))
        k, s = len(self.classes_), self.n_states
        self.startprob_ = np.empty((k, s))
        self.transmat_ = np.empty((k, s, s))
        self.emissionprob_ = np.empty((k, s, k))
        for c in range(k):
            rows = sequences[codes == c]
            model = CategoricalHMM(
                n_components=s,
                n_features=k,
                n_iter=self.n_iter,
                random_state=self.random_state,
                init_params="" if self.topology == "cycle" else "ste",
                params="e" if self.topology == "cycle" else "ste",  # the chain is the reading
                emissionprob_prior=1.0 + self.pseudocount,
                transmat_prior=1.0 + (0.0 if self.topology == "cycle" else self.pseudocount),
                startprob_prior=1.0 + (0.0 if self.topology == "cycle" else self.pseudocount),
            )
            if self.topology == "cycle":
                model.startprob_ = np.eye(s)[0]
                model.transmat_ = np.roll(np.eye(s), 1, axis=1)  # s → s + 1, last → first
                counts = np.full((s, k), self.pseudocount)
                for segment in range(s):
                    np.add.at(counts[segment], rows[:, segment], 1.0)
                # Baum-Welch on this chain (emissions only) converges to exactly these
                # counts in one step (tests/test_hmm_meta.py), so it is not run
                model.emissionprob_ = counts / counts.sum(axis=1, keepdims=True)
            else:
                model.fit(rows.reshape(-1, 1), lengths=[self.segments] * len(rows))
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

    def sequence_log_likelihoods(self, sequence: NDArray[np.intp]) -> NDArray[np.float64]:
        """(classes,) log P(sequence | HMM of class) of one decision sequence of any length
        (k cycles: their 8k decisions in order)."""
        from hmmlearn.hmm import CategoricalHMM

        check_is_fitted(self)
        k = len(self.classes_)
        out = np.empty(k)
        for c in range(k):
            model = CategoricalHMM(n_components=self.n_states, n_features=k, init_params="")
            model.startprob_ = self.startprob_[c]
            model.transmat_ = self.transmat_[c]
            model.emissionprob_ = self.emissionprob_[c]
            out[c] = model.score(np.asarray(sequence, dtype=np.intp).reshape(-1, 1))
        return out

    def decisions(self, X: Any) -> NDArray[np.intp]:  # noqa: N803
        """(n, segments) the segment QDAs' decisions (class codes) of n cycles."""
        check_is_fitted(self)
        return self._sequences(validate_data(self, X, reset=False))

    def log_likelihoods(self, X: Any) -> NDArray[np.float64]:  # noqa: N803
        """(n, classes) log P(sequence | HMM of class) per cycle."""
        sequences = self.decisions(X)
        # many cycles share a decision sequence: score each distinct one once
        distinct, inverse = np.unique(sequences, axis=0, return_inverse=True)
        scores = np.array([self.sequence_log_likelihoods(seq) for seq in distinct])
        out: NDArray[np.float64] = scores.reshape(len(distinct), -1)[np.ravel(inverse)]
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
