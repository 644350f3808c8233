"""Classifier streams over a route, temporal filters and change detection (pure numpy).

Classes are integer indices into a class list throughout. Filters (each causal: the
decision at t uses samples up to t):

- :func:`vote_filter`, the majority vote of seed 002 §5.5: over the last N raw decisions
  a class holding at least half of the N votes wins, otherwise the previous decision
  stays. N must be odd: with an even N two classes can hold exactly half each. A clean
  switch is detected (N−1)/2 frames after it happens: seed 002 Table 4's convention, in
  which a decision is available in the frame it is made (0 ms at N = 1, 6 frames at
  N = 13; the paper's "approximate delay" row counts 30 ms a frame, 180 ms at 13).
- :func:`consecutive_filter`: switch after k identical raw decisions in a row.
- :func:`hmm_filter`: forward filtering of a discrete-emission HMM (an hmmlearn
  CategoricalHMM holds the parameters: a sticky transition matrix and the classifier's
  confusion rows as emissions). The forward recursion is written out because
  hmmlearn exposes only smoothed (forward-backward) posteriors, which look ahead.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrainctl.errors import ConfigError

IntArray = NDArray[np.intp]


def route_truth(segments: list[tuple[int, int]]) -> IntArray:
    """(class, samples) per segment → the true class of every sample."""
    return np.concatenate([np.full(n, c, dtype=np.intp) for c, n in segments])


def draw_stream(truth: IntArray, pools: dict[int, IntArray], seed: int) -> IntArray:
    """Per sample, a raw decision drawn (with replacement) from the pool of real held-out
    predictions for its true class."""
    rng = np.random.default_rng(seed)
    raw = np.empty_like(truth)
    for c in np.unique(truth):
        where = np.flatnonzero(truth == c)
        pool = pools[int(c)]
        raw[where] = pool[rng.integers(0, len(pool), size=len(where))]
    return raw


def recorded_stream(truth: IntArray, runs: dict[int, list[IntArray]], seed: int) -> IntArray:
    """Per route segment, consecutive real held-out predictions of its true class, in their
    recorded order: the class's test runs (each one recording's decisions in time order) are
    laid end to end in a seeded order, and the segment reads ``n`` decisions from a seeded
    start on, wrapping round. Errors keep their temporal clustering, unlike
    :func:`draw_stream`."""
    rng = np.random.default_rng(seed)
    tapes: dict[int, IntArray] = {}
    for c, class_runs in sorted(runs.items()):
        order = rng.permutation(len(class_runs))
        tapes[c] = np.concatenate([class_runs[i] for i in order]).astype(np.intp)
    raw = np.empty_like(truth)
    starts = np.flatnonzero(np.diff(truth, prepend=-1) != 0)
    for start, end in zip(starts, [*starts[1:], len(truth)], strict=True):
        tape = tapes[int(truth[start])]
        first = int(rng.integers(0, len(tape)))
        raw[start:end] = tape[(first + np.arange(end - start)) % len(tape)]
    return raw


def confusion_pools(confusion: NDArray[np.int64]) -> dict[int, IntArray]:
    """A report's confusion matrix as pools: row c holds each predicted class count times."""
    pools = {}
    for c, row in enumerate(np.asarray(confusion, dtype=np.int64)):
        if row.sum() > 0:
            pools[c] = np.repeat(np.arange(len(row), dtype=np.intp), row)
    return pools


def _check_window(n: int, what: str) -> None:
    if n < 1:
        msg = f"{what} {n}: must be at least 1"
        raise ConfigError(msg, param=what)


def vote_filter(raw: IntArray, window: int) -> IntArray:
    """Majority vote over the last ``window`` (odd) decisions; ties of the past keep it."""
    _check_window(window, "vote window")
    if window % 2 == 0:
        msg = (
            f"vote window {window}: even windows allow a 50/50 tie between two classes; "
            "use an odd window (the seed's rule: a class with at least half the votes)"
        )
        raise ConfigError(msg, param="vote window")
    need = (window + 1) // 2
    k = int(raw.max()) + 1 if len(raw) else 1
    onehot = np.zeros((len(raw) + 1, k), dtype=np.int64)
    onehot[np.arange(1, len(raw) + 1), raw] = 1
    cumulative = np.cumsum(onehot, axis=0)
    out = np.empty_like(raw)
    decision = raw[0] if len(raw) else 0
    for t in range(len(raw)):
        counts = cumulative[t + 1] - cumulative[max(0, t + 1 - window)]
        best = int(np.argmax(counts))
        if counts[best] >= need:
            decision = best
        out[t] = decision
    return out


def consecutive_filter(raw: IntArray, k: int) -> IntArray:
    """Switch to a class after ``k`` consecutive raw decisions of it."""
    _check_window(k, "run length")
    out = np.empty_like(raw)
    decision = raw[0] if len(raw) else 0
    run = 0
    for t in range(len(raw)):
        run = run + 1 if t and raw[t] == raw[t - 1] else 1
        if run >= k:
            decision = raw[t]
        out[t] = decision
    return out


def sticky_hmm(n_classes: int, stay: float, emission: NDArray[np.float64]) -> Any:
    """hmmlearn CategoricalHMM: uniform start, ``stay`` on the diagonal, given emissions."""
    from hmmlearn.hmm import CategoricalHMM

    if not 0 < stay < 1:
        msg = f"stickiness {stay}: must be between 0 and 1"
        raise ConfigError(msg, param="stickiness")
    model = CategoricalHMM(n_components=n_classes, n_features=n_classes, init_params="")
    model.startprob_ = np.full(n_classes, 1.0 / n_classes)
    off = (1.0 - stay) / max(n_classes - 1, 1)
    model.transmat_ = np.full((n_classes, n_classes), off) + np.eye(n_classes) * (stay - off)
    model.emissionprob_ = emission
    return model


def forward_posteriors(model: Any, observations: IntArray) -> NDArray[np.float64]:
    """P(state_t | obs_1..t) for every t: (T, K). Normalised each step (no underflow)."""
    start, trans, emit = model.startprob_, model.transmat_, model.emissionprob_
    alpha = np.empty((len(observations), len(start)))
    belief = start
    for t, o in enumerate(observations):
        belief = (belief if t == 0 else belief @ trans) * emit[:, o]
        belief = belief / belief.sum()
        alpha[t] = belief
    return alpha


def hmm_filter(raw: IntArray, model: Any) -> IntArray:
    """The forward-filtered most probable class at every sample."""
    decided: IntArray = np.argmax(forward_posteriors(model, raw), axis=1).astype(np.intp)
    return decided


def emission_from_confusion(
    confusion: NDArray[np.int64], prior: float = 1.0
) -> NDArray[np.float64]:
    """Rows of the confusion matrix + ``prior`` per cell (Laplace), normalised."""
    counts = np.asarray(confusion, dtype=np.float64) + prior
    rows: NDArray[np.float64] = counts / counts.sum(axis=1, keepdims=True)
    return rows


@dataclass
class Change:
    """One terrain change of the route and when the filter caught it."""

    at: int
    true: int
    delay: int | None  # frames after the change until the first correct decision (0: at once)


def detection_delays(truth: IntArray, decided: IntArray) -> list[Change]:
    """For each change of the true class: frames after it until ``decided`` shows it (0:
    in the frame of the change; None: never within the segment). A decision is available
    in the frame it is made (seed 002 Table 4). A route's first segment is not a change."""
    changes = []
    starts = np.flatnonzero(np.diff(truth) != 0) + 1
    ends = [*starts[1:], len(truth)] if starts.size else []
    for start, end in zip(starts, ends, strict=True):
        hits = np.flatnonzero(decided[start:end] == truth[start])
        changes.append(Change(int(start), int(truth[start]), int(hits[0]) if hits.size else None))
    return changes


def switches(sequence: NDArray[Any]) -> int:
    """How many times the sequence changes value."""
    return int(np.count_nonzero(sequence[1:] != sequence[:-1])) if len(sequence) else 0
