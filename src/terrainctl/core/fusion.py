"""Classifier fusion by Kittler's combination rules (Walas 2015, Eqs. 5-8) and sample alignment.

Pure array code: ``combine`` fuses the class probabilities of R classifiers (one per modality
or modality subset) into one probability table, ``decide`` turns it into class indices, and the
``align_*`` helpers say which rows of R separately produced tables describe the same sample.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrainctl.errors import ConfigError

RULES = ("min", "max", "median", "product", "sum", "mean")

# probabilities may exceed 1 by float round-off from a renormalisation, not by more
_ONE_TOLERANCE = 1e-9


def _validate_probs(probs: NDArray[np.float64]) -> NDArray[np.float64]:
    arr = np.asarray(probs, dtype=np.float64)
    if arr.ndim != 3:
        raise ConfigError(
            f"probs has shape {arr.shape}; expected (classifiers, samples, classes), "
            "stack the R tables with np.stack"
        )
    if arr.shape[0] < 1 or arr.shape[2] < 1:
        raise ConfigError(f"probs has shape {arr.shape}; need at least one classifier and class")
    if np.isnan(arr).any():
        raise ConfigError("probs contains NaN; drop or impute those samples before fusion")
    if (arr < 0).any():
        raise ConfigError(f"probs contains a negative value ({arr.min()}); pass probabilities")
    if (arr > 1 + _ONE_TOLERANCE).any():
        raise ConfigError(
            f"probs contains a value above 1 ({arr.max()}); pass probabilities, not scores"
        )
    return np.minimum(arr, 1.0)


def _normalise_rows(scores: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n, k) non-negative scores → rows summing to 1; an all-zero row becomes uniform 1/k."""
    total = scores.sum(axis=1, keepdims=True)
    uniform = np.full_like(scores, 1.0 / scores.shape[1])
    result: NDArray[np.float64] = np.divide(scores, total, out=uniform, where=total > 0)
    return result


def _product(probs: NDArray[np.float64]) -> NDArray[np.float64]:
    zeros = (probs == 0).sum(axis=0)  # (n, k) classifiers vetoing each class
    with np.errstate(divide="ignore"):
        logs = np.where(probs > 0, np.log(probs), 0.0).sum(axis=0)
    contender = zeros == zeros.min(axis=1, keepdims=True)
    logits = np.where(contender, logs, -np.inf)
    logits -= logits.max(axis=1, keepdims=True)
    weights = np.exp(logits)
    result: NDArray[np.float64] = weights / weights.sum(axis=1, keepdims=True)
    return result


def combine(probs: NDArray[np.float64], rule: str) -> NDArray[np.float64]:
    """Fuse R classifiers' class probabilities with one of Kittler's rules.

    ``probs`` has shape (R, n, k) = (classifiers, samples, classes), each value in [0, 1].
    Returns (n, k) fused probabilities whose rows sum to 1.

    ``min``, ``max``, ``median``, ``sum`` and ``mean`` take that statistic over the R
    classifiers for every sample and class, then renormalise each row (a row of zeros
    becomes uniform 1/k); ``sum`` and ``mean`` therefore give the same result.

    ``product`` is computed in log space, so it never underflows. Exact zeros are handled
    explicitly: for every sample and class, count the classifiers that give it 0. The
    classes with the fewest zeros are the contenders; each scores the sum of the logs of
    its non-zero probabilities, and the output is the softmax of those scores over the
    contenders, 0 for every other class. So a class vetoed by one classifier loses to any
    class vetoed by none, and when every class is vetoed by someone the least-vetoed
    classes compete on their remaining evidence. Without zeros this is exactly the
    normalised product of the R probabilities.
    """
    if rule not in RULES:
        raise ConfigError(f"unknown fusion rule {rule!r}; use one of {', '.join(RULES)}")
    arr = _validate_probs(probs)
    if rule == "product":
        return _product(arr)
    if rule == "min":
        scores = arr.min(axis=0)
    elif rule == "max":
        scores = arr.max(axis=0)
    elif rule == "median":
        scores = np.median(arr, axis=0)
    else:  # sum, mean: identical once rows are renormalised
        scores = arr.sum(axis=0)
    return _normalise_rows(scores)


def decide(fused: NDArray[np.float64]) -> NDArray[np.intp]:
    """(n, k) fused probabilities → (n,) class indices, argmax per row.

    Ties go to the lowest class index; callers sort classes by name, so a tie goes to the
    alphabetically first class.
    """
    arr = np.asarray(fused, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] < 1:
        raise ConfigError(f"fused has shape {arr.shape}; expected (samples, classes)")
    decisions: NDArray[np.intp] = np.argmax(arr, axis=1).astype(np.intp)
    return decisions


def _as_str_array(values: NDArray[np.str_] | Sequence[str]) -> NDArray[np.str_]:
    arr = np.asarray(values, dtype=np.str_)
    if arr.ndim != 1:
        raise ConfigError(f"a key/label column has shape {arr.shape}; pass one value per row")
    return arr


def _check_tables(count: int, what: str) -> None:
    if count < 1:
        raise ConfigError(f"no {what} tables given; pass one {what} column per table")


def align_by_key(keys: Sequence[NDArray[np.str_] | Sequence[str]]) -> list[NDArray[np.intp]]:
    """Inner join of R tables on a shared sample key.

    ``keys[r]`` has shape (n_r,). Returns R index arrays of equal length m: ``idx[r][j]`` is
    the row of table r holding the j-th common key, in the row order of table 0. A key that
    occurs twice within one table is a ConfigError.
    """
    _check_tables(len(keys), "key")
    tables = [_as_str_array(k) for k in keys]
    sorted_tables: list[tuple[NDArray[np.intp], NDArray[np.str_]]] = []
    for r, table in enumerate(tables):
        order = np.argsort(table, kind="stable")
        ordered = table[order]
        dup = ordered[1:] == ordered[:-1]
        if dup.any():
            key = str(ordered[1:][dup][0])
            raise ConfigError(
                f"key {key!r} occurs more than once in table {r}; make sample keys unique"
            )
        sorted_tables.append((order.astype(np.intp), ordered))

    reference = tables[0]
    found = np.ones(reference.shape[0], dtype=bool)
    positions: list[NDArray[np.intp]] = []
    for order, ordered in sorted_tables:
        if ordered.size == 0:
            found[:] = False
            positions.append(np.zeros(reference.shape[0], dtype=np.intp))
            continue
        pos = np.minimum(np.searchsorted(ordered, reference), ordered.size - 1)
        found &= ordered[pos] == reference
        positions.append(order[pos])
    return [p[found] for p in positions]


def align_nearest(
    recordings: Sequence[NDArray[np.str_] | Sequence[str]],
    times_ns: Sequence[NDArray[np.int64]],
    tolerance_ns: int,
) -> list[NDArray[np.intp]]:
    """Pair samples of R tables by recording and nearest timestamp.

    ``recordings[r]`` and ``times_ns[r]`` have shape (n_r,), times in nanoseconds. Table 0 is
    the reference: for each of its samples, every other table contributes the sample of the
    same recording whose time is nearest, if |dt| <= ``tolerance_ns`` (ties go to the earlier
    sample; one sample may partner several reference samples). Reference samples without a
    partner in every table are dropped. Returns R index arrays of equal length, in the row
    order of table 0.
    """
    _check_tables(len(recordings), "recording")
    if len(times_ns) != len(recordings):
        raise ConfigError(
            f"{len(recordings)} recording columns but {len(times_ns)} time columns; "
            "pass one of each per table"
        )
    if tolerance_ns < 0:
        raise ConfigError(f"tolerance_ns is {tolerance_ns}; use a non-negative tolerance")
    recs = [_as_str_array(r) for r in recordings]
    times = [np.asarray(t, dtype=np.int64) for t in times_ns]
    for r, (rec, t) in enumerate(zip(recs, times, strict=True)):
        if t.shape != rec.shape:
            raise ConfigError(
                f"table {r} has {rec.shape[0]} recording ids but {t.size} times; "
                "pass one time per sample"
            )

    n_ref = recs[0].shape[0]
    match = [np.arange(n_ref, dtype=np.intp)]
    match += [np.full(n_ref, -1, dtype=np.intp) for _ in recs[1:]]
    for name in np.unique(recs[0]):
        ref_rows = np.flatnonzero(recs[0] == name)
        t_ref = times[0][ref_rows]
        for r in range(1, len(recs)):
            rows = np.flatnonzero(recs[r] == name)
            if rows.size == 0:
                continue
            order = np.argsort(times[r][rows], kind="stable")
            rows = rows[order]
            t_sorted = times[r][rows]
            # right = first candidate at or after t_ref, left = the one before it
            right = np.searchsorted(t_sorted, t_ref, side="left")
            left = right - 1
            far = np.iinfo(np.int64).max  # no candidate on that side
            dt_left = np.where(left >= 0, t_ref - t_sorted[np.maximum(left, 0)], far)
            dt_right = np.where(
                right < rows.size, t_sorted[np.minimum(right, rows.size - 1)] - t_ref, far
            )
            take_left = dt_left <= dt_right  # tie → earlier sample
            best = np.where(take_left, left, right)
            best_dt = np.where(take_left, dt_left, dt_right)
            ok = best_dt <= tolerance_ns
            match[r][ref_rows[ok]] = rows[best[ok]]
    keep = np.all(np.stack(match) >= 0, axis=0)
    return [m[keep] for m in match]


def align_by_label(
    labels: Sequence[NDArray[np.str_] | Sequence[str]], per_class: int | None = None
) -> list[NDArray[np.intp]]:
    """Pair samples of R separately recorded tables by true class (the papers' pairing).

    ``labels[r]`` has shape (n_r,). Within each class the i-th sample (in table order) of
    every table is paired; a class contributes min over tables of its count (capped at
    ``per_class`` if given). Classes missing from any table are left out. Returns R index
    arrays of equal length, ordered by class name, then by i.
    """
    _check_tables(len(labels), "label")
    if per_class is not None and per_class < 1:
        raise ConfigError(f"per_class is {per_class}; use a positive count or None")
    tables = [_as_str_array(lab) for lab in labels]
    common = np.unique(tables[0])
    for table in tables[1:]:
        common = np.intersect1d(common, table)
    parts: list[list[NDArray[np.intp]]] = [[] for _ in tables]
    for name in common:
        rows = [np.flatnonzero(table == name) for table in tables]
        count = min(r.size for r in rows)
        if per_class is not None:
            count = min(count, per_class)
        for part, r in zip(parts, rows, strict=True):
            part.append(r[:count].astype(np.intp))
    return [
        np.concatenate(part).astype(np.intp) if part else np.empty(0, dtype=np.intp)
        for part in parts
    ]


def modality_subsets(names: Sequence[str], min_size: int = 1) -> list[tuple[str, ...]]:
    """Every subset of ``names`` with at least ``min_size`` members.

    Ordered by size, then by the order of ``names`` (3 names → 7 subsets; min_size=2 → 4).
    """
    if len(set(names)) != len(names):
        raise ConfigError(f"modality names {list(names)} repeat a name; list each once")
    if not 1 <= min_size <= len(names):
        raise ConfigError(
            f"min_size is {min_size} for {len(names)} modalities; use 1..{len(names)}"
        )
    return [
        subset
        for size in range(min_size, len(names) + 1)
        for subset in itertools.combinations(names, size)
    ]


__all__ = [
    "RULES",
    "align_by_key",
    "align_by_label",
    "align_nearest",
    "combine",
    "decide",
    "modality_subsets",
]


def consecutive_windows(
    recordings: Sequence[str] | NDArray[Any], times_ns: NDArray[np.int64], k: int
) -> tuple[NDArray[np.intp], int]:
    """Non-overlapping runs of ``k`` consecutive samples of one recording: (m, k) row
    indices in time order, and how many trailing samples no full window held."""
    if k < 1:
        raise ConfigError(f"window size {k}: must be at least 1", param="window size")
    recs = np.asarray(recordings, dtype=object)
    windows: list[NDArray[np.intp]] = []
    left = 0
    for rec in dict.fromkeys(recs.tolist()):
        rows = np.flatnonzero(recs == rec)
        rows = rows[np.argsort(times_ns[rows], kind="stable")]
        full = len(rows) // k * k
        windows += list(rows[:full].reshape(-1, k))
        left += len(rows) - full
    shaped = np.array(windows, dtype=np.intp).reshape(-1, k)
    return shaped, left
