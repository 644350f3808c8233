"""The result of running one extractor on one recording."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

# sample kind → the letter in sample ids (``<recording_id>-s00003``)
KIND_LETTER = {"step": "s", "window": "w", "frame": "f", "patch": "p", "cycle": "c",
               "trial": "t"}  # fmt: skip


@dataclass
class FeatureBlock:
    """Samples of one recording: segments (S, 2) ns, values (S, K), their ordinal numbers.

    ``ordinals`` number the samples among all candidate segments of the recording (a
    dropped sample leaves a gap), so ids stay stable and the windows of two extractors
    over the same segmentation share their ids.
    """

    kind: str
    names: list[str]
    segments: NDArray[np.int64]
    values: NDArray[np.float64]
    ordinals: NDArray[np.int64]
    dropped: Counter[str] = field(default_factory=Counter)
    window_shape: tuple[int, int] | None = None  # (C, N) when values are raw windows (C·N)

    @classmethod
    def empty(cls, kind: str, names: list[str]) -> FeatureBlock:
        return cls(kind, names, np.zeros((0, 2), np.int64), np.zeros((0, len(names))),
                   np.zeros(0, np.int64))  # fmt: skip

    def sample_ids(self, recording_id: str) -> list[str]:
        letter = KIND_LETTER[self.kind]
        return [f"{recording_id}-{letter}{k:05d}" for k in self.ordinals.tolist()]


def keep(
    kind: str,
    names: list[str],
    segments: NDArray[np.int64],
    values: NDArray[np.float64],
    valid: NDArray[np.bool_],
    dropped: Counter[str],
) -> FeatureBlock:
    """A block of the valid rows (the caller has counted why the others are invalid).

    A valid row whose features are not all finite is dropped too, and counted.
    """
    finite = np.isfinite(values).all(axis=1) & valid
    if n_bad := int((valid & ~finite).sum()):
        dropped["non_finite_feature"] += n_bad
    ordinals = np.flatnonzero(finite).astype(np.int64)
    return FeatureBlock(kind, names, segments[finite], values[finite], ordinals, dropped)
