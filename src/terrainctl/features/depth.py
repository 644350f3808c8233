"""Depth-frame features of seed 002: the confidence-weighted filter (Eq. 4) and quadtree stats.

Eq. 4: ``D_filt(i, j) = Σ D·C / Σ C`` over the 3×3 neighbourhood (pixels outside the image
contribute nothing). A neighbourhood whose confidence sums to zero has no estimate: it is
set to 0 m — the DS325's own "no data" value — and counted, never left as NaN. NaN depth
pixels count as confidence 0.

Quadtree (Fig. 10): level 1 is the whole frame, each level splits every region into four;
"level L" means all regions of levels 1..L, each giving (min, max, mean, std) — 4, 20, 84,
340 and 1364 values for L = 1..5. All statistics are computed in one pass at the finest
grid (per-cell min, max, sum, sum of squares, count) and combined upwards.
"""

from __future__ import annotations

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
    import cv2

    d = np.asarray(depth, dtype=np.float32)
    c = np.asarray(confidence, dtype=np.float32)
    if d.shape != c.shape or d.ndim != 3:
        msg = f"depth {d.shape} and confidence {c.shape} must be equal (F, H, W) shapes"
        raise ValueError(msg)
    out = np.empty(d.shape, dtype=np.float32)
    counts = np.zeros(len(d), dtype=np.int64)
    border = cv2.BORDER_CONSTANT  # pixels outside the image contribute nothing
    # one frame's three scratch buffers, reused: a fresh 300 KB array per step costs page faults
    prod, num, den = (np.empty(d.shape[1:], dtype=np.float32) for _ in range(3))
    for k in range(len(d)):
        dk, ck = d[k], c[k]
        bad = ~np.isfinite(dk)
        if bad.any():  # NaN depth counts as confidence 0
            dk = np.where(bad, np.float32(0), dk)
            ck = np.where(bad, np.float32(0), ck)
        np.multiply(dk, ck, out=prod)
        cv2.boxFilter(prod, -1, (3, 3), dst=num, normalize=False, borderType=border)
        cv2.boxFilter(ck, -1, (3, 3), dst=den, normalize=False, borderType=border)
        empty = den <= 0
        if empty.any():
            den[empty] = 1.0
            num[empty] = 0.0
            counts[k] = int(empty.sum())
        np.divide(num, den, out=out[k])
    return out, counts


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


CELL_FRAMES = 8  # frames reduced at once: their buffers (~2.5 MB at 320×240) stay in cache


def _cells_even(x: NDArray[np.float32], g: int) -> tuple[NDArray[np.float64], ...]:
    """:func:`_cells` when g divides H and W: reshapes only, :data:`CELL_FRAMES` at a time.

    Rows first (reducing a middle axis is an element-wise pass over whole rows), then the
    g cells of each row band; the centred squares go through one reused float32 buffer.
    """
    f, h, w = x.shape
    rh, cw = h // g, w // g
    n = np.full((g, g), rh * cw, dtype=np.float64)
    mean, m2, mins, maxs = (np.empty((f, g, g), dtype=np.float64) for _ in range(4))
    centred = np.empty((min(CELL_FRAMES, f), g, rh, w), dtype=np.float32)
    for k in range(0, f, CELL_FRAMES):
        rows = slice(k, k + CELL_FRAMES)
        blocks = x[rows].reshape(-1, g, rh, w)
        m = len(blocks)
        mins[rows] = blocks.min(axis=2).reshape(m, g, g, cw).min(axis=3)
        maxs[rows] = blocks.max(axis=2).reshape(m, g, g, cw).max(axis=3)
        mean[rows] = blocks.sum(axis=2, dtype=np.float64).reshape(m, g, g, cw).sum(axis=3) / n
        c = centred[:m]
        cell_mean = np.repeat(mean[rows].astype(np.float32), cw, axis=2)  # (m, g, W)
        np.subtract(blocks, cell_mean[:, :, None, :], out=c)
        np.multiply(c, c, out=c)
        m2[rows] = c.sum(axis=2, dtype=np.float64).reshape(m, g, g, cw).sum(axis=3)
    return n, mean, m2, mins, maxs


def quadtree_features(frames: NDArray[np.floating], *, level: int) -> NDArray[np.float64]:
    """(F, H, W) frames → (F, 4 · region_count(level)) features, region by region.

    Regions are ordered level by level, row-major within a level; per region the values
    are :data:`QUAD_STATS`; std is the population std. Cells are combined upwards with
    the pairwise (Chan et al.) update, so std stays exact for nearly flat regions.
    """
    x = np.asarray(frames, dtype=np.float32)
    if x.ndim == 2:
        x = x[None]
    if level < 1 or x.ndim != 3:
        msg = f"need level >= 1 and frames (F, H, W), got level {level} and shape {x.shape}"
        raise ValueError(msg)
    g = 2 ** (level - 1)
    if x.shape[1] < g or x.shape[2] < g:
        msg = f"a {x.shape[2]}x{x.shape[1]} frame is too small for quadtree level {level}"
        raise ValueError(msg)
    n, mean, m2, mins, maxs = _cells(x, g)
    n = np.broadcast_to(n, mean.shape)
    per_level = []
    while True:
        std = np.sqrt(np.maximum(m2 / n, 0.0))
        per_level.append(np.stack([mins, maxs, mean, std], axis=3).reshape(len(x), -1))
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
