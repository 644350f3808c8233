"""Depth-frame features of seed 002: the confidence-weighted filter (Eq. 4) and quadtree stats.

Eq. 4: ``D_filt(i, j) = Σ D·C / Σ C`` over the 3×3 neighbourhood (pixels outside the image
contribute nothing). A neighbourhood whose confidence sums to zero has no estimate: it is
set to 0 m — the DS325's own "no data" value — and counted, never left as NaN. NaN depth
pixels count as confidence 0.

Quadtree (Fig. 10): level 1 is the whole frame, each level splits every region into four;
"level L" means all regions of levels 1..L, each giving (min, max, mean, std) — 4, 20, 84,
340 and 1364 values for L = 1..5. All statistics are computed in one pass at the finest
grid (per-cell min, max, sum, sum of squares, count) and combined upwards.
:func:`filtered_quadtree` does both, frame by frame while the filtered frame is in cache.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
from numpy.typing import NDArray

QUAD_STATS = ("min", "max", "mean", "std")


def confidence_filter(
    depth: NDArray[np.floating], confidence: NDArray[np.number]
) -> tuple[NDArray[np.float32], int]:
    """Eq. 4 on one frame (H, W): (filtered depth float32 m, number of pixels set to 0)."""
    d = np.asarray(depth, dtype=np.float32)
    c = np.asarray(confidence, dtype=np.float32)
    if d.shape != c.shape or d.ndim != 2:
        msg = f"depth {d.shape} and confidence {c.shape} must be equal 2-D shapes"
        raise ValueError(msg)
    out, empty = confidence_filter_frames(d[None], c[None])
    return out[0], int(empty[0])


def confidence_filter_frames(
    depth: NDArray[np.floating], confidence: NDArray[np.number]
) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """Eq. 4 on a stack (F, H, W): (filtered frames, pixels set to 0 per frame (F,)).

    Frame by frame: one frame's buffers stay in cache, which measured 4x faster than one
    OpenCV call over the whole stack.
    """
    d, c = _frame_stacks(depth, confidence)
    out = np.empty(d.shape, dtype=np.float32)
    counts = np.zeros(len(d), dtype=np.int64)
    scratch = _FilterScratch(d.shape[1:])
    with _one_cv_thread():
        for k in range(len(d)):
            counts[k] = scratch.run(d[k], c[k], out[k], check=True)
    return out, counts


def _frame_stacks(
    depth: NDArray[np.floating], confidence: NDArray[np.number]
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    d = np.asarray(depth, dtype=np.float32)
    c = np.asarray(confidence, dtype=np.float32)
    if d.shape != c.shape or d.ndim != 3:
        msg = f"depth {d.shape} and confidence {c.shape} must be equal (F, H, W) shapes"
        raise ValueError(msg)
    return d, c


@contextmanager
def _one_cv_thread() -> Iterator[None]:
    """OpenCV limited to the calling thread, the previous limit restored afterwards: on a
    320×240 frame its thread hand-offs cost more than the two 3×3 box sums (~2x)."""
    import cv2

    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


class _FilterScratch:
    """Eq. 4 on one frame into ``out``, with three reused (H, W) buffers (a fresh 300 KB
    array per frame costs page faults)."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.prod, self.num, self.den = (np.empty(shape, dtype=np.float32) for _ in range(3))

    def run(self, dk: NDArray[np.float32], ck: NDArray[np.float32], out: NDArray[np.float32],
            *, check: bool) -> int:  # fmt: skip
        """Filter one frame; the number of pixels set to 0.

        With ``check=False`` the caller promises to redo the frame with ``check=True`` if
        ``out`` is not finite: a NaN / inf depth makes its own output pixel non-finite
        unless its 3×3 confidence sum is <= 0, and then this checks anyway.
        """
        import cv2

        if check:
            dk, ck = _mask_bad_depth(dk, ck)
        border = cv2.BORDER_CONSTANT  # pixels outside the image contribute nothing
        np.multiply(dk, ck, out=self.prod)
        cv2.boxFilter(self.prod, -1, (3, 3), dst=self.num, normalize=False, borderType=border)
        cv2.boxFilter(ck, -1, (3, 3), dst=self.den, normalize=False, borderType=border)
        count = 0
        if self.den.min() <= 0:
            if not check and not np.isfinite(dk).all():
                return self.run(dk, ck, out, check=True)
            empty = self.den <= 0
            self.den[empty] = 1.0
            self.num[empty] = 0.0
            count = int(empty.sum())
        np.divide(self.num, self.den, out=out)
        return count


def _mask_bad_depth(
    dk: NDArray[np.float32], ck: NDArray[np.float32]
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """NaN / inf depth pixels as depth 0 with confidence 0."""
    bad = ~np.isfinite(dk)
    if bad.any():
        return np.where(bad, np.float32(0), dk), np.where(bad, np.float32(0), ck)
    return dk, ck


def region_count(level: int) -> int:
    """Number of quadtree regions of levels 1..``level`` (1, 5, 21, 85, 341)."""
    return sum(4**k for k in range(level))


def _edges(size: int, parts: int) -> NDArray[np.intp]:
    return (np.arange(parts) * size) // parts


def _cells(x: NDArray[np.float32], g: int) -> tuple[NDArray[np.float64], ...]:
    """Per finest cell (F, g, g): count, mean, M2 (sum of squared deviations), min, max."""
    _, h, w = x.shape
    if h % g == 0 and w % g == 0:
        return _cells_even(x, g)
    rows, cols = _edges(h, g), _edges(w, g)
    rsize, csize = np.diff(np.append(rows, h)), np.diff(np.append(cols, w))

    def reduce(ufunc: np.ufunc, a: NDArray[np.floating]) -> NDArray[np.float64]:
        out: NDArray[np.float64] = ufunc.reduceat(
            ufunc.reduceat(a.astype(np.float64), rows, axis=1), cols, axis=2
        )
        return out

    n = np.outer(rsize, csize).astype(np.float64)
    mean = reduce(np.add, x) / n
    full = np.repeat(np.repeat(mean, rsize, axis=1), csize, axis=2)
    m2 = reduce(np.add, (x - full) ** 2)
    return n, mean, m2, reduce(np.minimum, x), reduce(np.maximum, x)


class _Cells:
    """Per finest cell (F, g, g) of frames (F, H, W), g dividing H and W: count, mean, M2
    (sum of squared deviations), min, max, filled one frame at a time.

    Rows first (reducing a middle axis is an element-wise pass over whole rows), then the
    g cells of each row band; the centred squares go through one reused float32 buffer.
    """

    def __init__(self, frames: int, h: int, w: int, g: int) -> None:
        self.g, self.rh, self.cw = g, h // g, w // g
        self.n = np.full((g, g), self.rh * self.cw, dtype=np.float64)
        self.mean, self.m2, self.mins, self.maxs = (
            np.empty((frames, g, g), dtype=np.float64) for _ in range(4)
        )
        self.centred = np.empty((g, self.rh, w), dtype=np.float32)

    def add(self, k: int, frame: NDArray[np.float32]) -> bool:
        """Statistics of ``frame`` (H, W) as frame ``k``; whether its values are finite."""
        g, cw = self.g, self.cw
        rows = frame.reshape(g, self.rh, -1)
        self.mins[k] = np.minimum.reduce(rows, axis=1).reshape(g, g, cw).min(axis=2)
        self.maxs[k] = np.maximum.reduce(rows, axis=1).reshape(g, g, cw).max(axis=2)
        sums = rows.sum(axis=1, dtype=np.float64).reshape(g, g, cw).sum(axis=2)
        mean = np.divide(sums, self.n, out=self.mean[k])
        cell_mean = np.repeat(mean.astype(np.float32), cw, axis=1)  # (g, W)
        np.subtract(rows, cell_mean[:, None, :], out=self.centred)
        np.multiply(self.centred, self.centred, out=self.centred)
        m2 = self.centred.sum(axis=1, dtype=np.float64).reshape(g, g, cw).sum(axis=2)
        self.m2[k] = m2
        return bool(np.isfinite(sums).all())

    def stats(self) -> tuple[NDArray[np.float64], ...]:
        return self.n, self.mean, self.m2, self.mins, self.maxs


def _cells_even(x: NDArray[np.float32], g: int) -> tuple[NDArray[np.float64], ...]:
    """:func:`_cells` when g divides H and W: reshapes only, frame by frame."""
    f, h, w = x.shape
    cells = _Cells(f, h, w, g)
    for k in range(len(x)):
        cells.add(k, x[k])
    return cells.stats()


def _check_level(shape: tuple[int, ...], level: int) -> int:
    """The finest grid 2^(level-1) for frames of ``shape`` (F, H, W) (else ValueError)."""
    if level < 1 or len(shape) != 3:
        msg = f"need level >= 1 and frames (F, H, W), got level {level} and shape {shape}"
        raise ValueError(msg)
    g = 1 << (level - 1)
    if shape[1] < g or shape[2] < g:
        msg = f"a {shape[2]}x{shape[1]} frame is too small for quadtree level {level}"
        raise ValueError(msg)
    return g


def quadtree_features(frames: NDArray[np.floating], *, level: int) -> NDArray[np.float64]:
    """(F, H, W) frames → (F, 4 · region_count(level)) features, region by region.

    Regions are ordered level by level, row-major within a level; per region the values
    are :data:`QUAD_STATS`; std is the population std. Cells are combined upwards with
    the pairwise (Chan et al.) update, so std stays exact for nearly flat regions.
    """
    x = np.asarray(frames, dtype=np.float32)
    if x.ndim == 2:
        x = x[None]
    g = _check_level(x.shape, level)
    return _levels(*_cells(x, g))


def filtered_quadtree(
    depth: NDArray[np.floating], confidence: NDArray[np.number], *, level: int
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Eq. 4 then :func:`quadtree_features` of a stack (F, H, W): (features, pixels set to
    0 per frame (F,)), the same values as ``quadtree_features(confidence_filter_frames(
    depth, confidence)[0], level=level)``, each frame's statistics taken while its
    filtered copy is still in cache."""
    d, c = _frame_stacks(depth, confidence)
    f, h, w = d.shape
    g = _check_level(d.shape, level)
    if h % g or w % g:
        filtered, counts = confidence_filter_frames(d, c)
        return quadtree_features(filtered, level=level), counts
    counts = np.zeros(f, dtype=np.int64)
    scratch, cells = _FilterScratch((h, w)), _Cells(f, h, w, g)
    frame = np.empty((h, w), dtype=np.float32)
    with _one_cv_thread():
        for k in range(f):
            counts[k] = scratch.run(d[k], c[k], frame, check=False)
            if not cells.add(k, frame):  # a NaN / inf depth pixel: redo it masked
                counts[k] = scratch.run(d[k], c[k], frame, check=True)
                cells.add(k, frame)
    return _levels(*cells.stats()), counts


def _levels(
    n: NDArray[np.float64], mean: NDArray[np.float64], m2: NDArray[np.float64],
    mins: NDArray[np.float64], maxs: NDArray[np.float64],
) -> NDArray[np.float64]:  # fmt: skip
    """Features (F, 4 · regions) from the finest cells' statistics (F, g, g), combined up."""
    frames = len(mean)
    n = np.broadcast_to(n, mean.shape)
    per_level = []
    while True:
        std = np.sqrt(np.maximum(m2 / n, 0.0))
        per_level.append(np.stack([mins, maxs, mean, std], axis=3).reshape(frames, -1))
        if mean.shape[1] == 1:
            break
        parts = [(a[:, 0::2, 0::2], a[:, 0::2, 1::2], a[:, 1::2, 0::2], a[:, 1::2, 1::2])
                 for a in (n, mean, m2)]  # fmt: skip
        n_new = sum(parts[0][1:], parts[0][0])
        mean_new = sum((ni * mi for ni, mi in zip(parts[0], parts[1], strict=True)),
                       np.zeros_like(n_new)) / n_new  # fmt: skip
        m2 = sum(
            (m2i + ni * (mi - mean_new) ** 2
             for ni, mi, m2i in zip(parts[0], parts[1], parts[2], strict=True)),
            np.zeros_like(n_new),
        )  # fmt: skip
        n, mean = n_new, mean_new
        mins, maxs = _pool(mins, np.minimum), _pool(maxs, np.maximum)
    return np.concatenate(per_level[::-1], axis=1)


def _pool(a: NDArray[np.float64], ufunc: np.ufunc) -> NDArray[np.float64]:
    """Combine 2×2 blocks of cells (F, 2k, 2k) → (F, k, k)."""
    out: NDArray[np.float64] = ufunc.reduce(
        [a[:, 0::2, 0::2], a[:, 0::2, 1::2], a[:, 1::2, 0::2], a[:, 1::2, 1::2]], axis=0
    )
    return out


def quadtree_names(level: int) -> list[str]:
    """Column names: ``q{level}_{row}_{col}_{stat}`` in the order of quadtree_features."""
    names = []
    for lv in range(1, level + 1):
        g = 2 ** (lv - 1)
        names += [f"q{lv}_{r}_{c}_{s}" for r in range(g) for c in range(g) for s in QUAD_STATS]
    return names
