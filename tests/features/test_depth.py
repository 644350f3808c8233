"""Eq. 4 filter and quadtree statistics: golden values on constant, ramp and hand cases."""

from __future__ import annotations

import numpy as np
import pytest

from terrainctl.features.depth import (
    confidence_filter,
    confidence_filter_frames,
    filtered_quadtree,
    quadtree_features,
    quadtree_names,
    region_count,
)


@pytest.mark.parametrize(("level", "n"), [(1, 4), (2, 20), (3, 84), (4, 340), (5, 1364)])
def test_feature_counts_per_level(level: int, n: int) -> None:
    frames = np.ones((2, 240, 320))
    assert quadtree_features(frames, level=level).shape == (2, n)
    assert len(quadtree_names(level)) == n == 4 * region_count(level)


def test_constant_frame() -> None:
    feats = quadtree_features(np.full((240, 320), 1.5), level=3).reshape(21, 4)
    np.testing.assert_allclose(feats, np.tile([1.5, 1.5, 1.5, 0.0], (21, 1)), atol=1e-7)


def test_ramp_frame() -> None:
    # depth = column index: the left half at level 2 holds columns 0..159
    ramp = np.tile(np.arange(320, dtype=np.float64), (240, 1))
    feats = quadtree_features(ramp, level=2).reshape(5, 4)
    whole, top_left, top_right = feats[0], feats[1], feats[2]
    assert whole.tolist()[:3] == [0.0, 319.0, 159.5]
    assert whole[3] == pytest.approx(np.std(np.arange(320)), rel=1e-6)
    assert top_left.tolist()[:3] == [0.0, 159.0, 79.5]
    assert top_right.tolist()[:3] == [160.0, 319.0, 239.5]
    assert top_left[3] == pytest.approx(np.std(np.arange(160)), rel=1e-6)


def test_matches_a_per_region_loop_on_odd_sizes() -> None:
    rng = np.random.default_rng(1)
    frame = 1 + rng.random((241, 317))
    feats = quadtree_features(frame, level=3)[0]
    want = []
    for lv in range(1, 4):
        g = 2 ** (lv - 1)
        for r in range(g):
            for c in range(g):
                reg = frame[r * 241 // g : (r + 1) * 241 // g, c * 317 // g : (c + 1) * 317 // g]
                want += [reg.min(), reg.max(), reg.mean(), reg.std()]
    np.testing.assert_allclose(feats, want, rtol=1e-6)


def test_confidence_filter_hand_case() -> None:
    depth = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]])
    conf = np.array([[1.0, 0.0, 0.0], [0.0, 3.0, 0.0], [0.0, 0.0, 0.0]])
    out, empty = confidence_filter(depth, conf)
    # centre: (1·1 + 5·3) / 4; corner (0,0) sees (0,0) and (1,1): same; (2,2) sees only (1,1)
    assert out[1, 1] == pytest.approx(4.0)
    assert out[0, 0] == pytest.approx(4.0)
    assert out[2, 2] == pytest.approx(5.0)
    assert empty == 0


def test_zero_confidence_neighbourhood_is_zero_and_counted() -> None:
    depth = np.full((5, 5), 2.0)
    conf = np.zeros((5, 5))
    conf[0, 0] = 1.0
    depth[4, 4] = np.nan
    out, empty = confidence_filter(depth, conf)
    assert np.isfinite(out).all()
    assert out[0, 0] == pytest.approx(2.0) and out[4, 4] == 0.0
    assert empty == 25 - 4  # only the 2x2 corner sees pixel (0, 0)


def _one_shot_cells(x: np.ndarray, g: int) -> tuple[np.ndarray, ...]:
    """The previous even-size cells (all frames in one reshape), kept to hold the bits."""
    f, h, w = x.shape
    blocks = x.reshape(f, g, h // g, w)
    mins = blocks.min(axis=2).reshape(f, g, g, w // g).min(axis=3)
    maxs = blocks.max(axis=2).reshape(f, g, g, w // g).max(axis=3)
    sums = blocks.sum(axis=2, dtype=np.float64).reshape(f, g, g, w // g).sum(axis=3)
    n = np.full((g, g), (h // g) * (w // g), dtype=np.float64)
    mean = sums / n
    centred = blocks.reshape(f, g, h // g, g, w // g) - mean.astype(np.float32)[:, :, None, :, None]
    m2 = (centred * centred).reshape(f, g, h // g, w).sum(axis=2, dtype=np.float64)
    m2 = m2.reshape(f, g, g, w // g).sum(axis=3)
    return n, mean, m2, mins.astype(np.float64), maxs.astype(np.float64)


@pytest.mark.parametrize("n_frames", [1, 8, 9, 17])
def test_chunked_cells_and_reused_filter_buffers_keep_the_bits(n_frames: int) -> None:
    from terrainctl.features import depth

    rng = np.random.default_rng(n_frames)
    d = rng.uniform(0.3, 3.0, (n_frames, 240, 320)).astype(np.float32)
    c = rng.uniform(0.0, 1000.0, d.shape).astype(np.float32)
    d[0, 5:9, 5:9] = np.nan
    c[-1, 100:110, 100:110] = 0.0
    filtered, empty = confidence_filter_frames(d, c)
    for k in range(n_frames):  # the stack gives each frame's own filter, bit for bit
        one, count = confidence_filter(d[k], c[k])
        assert np.array_equal(one, filtered[k]) and count == empty[k]
    for g in (4, 16):
        got = depth._cells(filtered, g)
        want = _one_shot_cells(filtered, g)
        assert all(np.array_equal(a, b) for a, b in zip(got, want, strict=True))


@pytest.mark.parametrize(("shape", "level"), [((240, 320), 3), ((240, 320), 5), ((239, 317), 4)])
def test_filtered_quadtree_is_filter_then_quadtree(shape: tuple[int, int], level: int) -> None:
    import cv2

    rng = np.random.default_rng(level)
    d = rng.uniform(0.3, 3.0, (7, *shape)).astype(np.float32)
    c = rng.uniform(0.0, 1000.0, d.shape).astype(np.float32)
    d[0, 5, 5], d[1, 0, 0], d[1, 9, 9] = np.nan, np.inf, -np.inf  # masked as confidence 0
    c[2, 100:110, 100:110] = 0.0  # pixels set to 0 and counted
    c[3, 40:50, 40:50] = 0.0
    d[3, 45, 45] = np.nan  # a NaN inside a zero-confidence patch
    c[4] = 0.0  # a frame without any confidence
    c[5, 60, 60] = -5.0  # a negative confidence beside a NaN depth
    d[5, 60, 61] = np.nan
    before = cv2.getNumThreads()
    feats, empty = filtered_quadtree(d, c, level=level)
    assert cv2.getNumThreads() == before
    filtered, want_empty = confidence_filter_frames(d, c)
    assert np.array_equal(feats, quadtree_features(filtered, level=level))
    assert np.array_equal(empty, want_empty) and empty[4] == d[4].size and empty[2] > 0
    assert np.isfinite(feats).all()
    # and the regions' own statistics, straight from the filtered frames
    h, w = shape
    for k in (0, 3, 5):
        want = []
        for lv in range(1, level + 1):
            g = 2 ** (lv - 1)
            for r in range(g):
                for q in range(g):
                    reg = filtered[k, r * h // g : (r + 1) * h // g, q * w // g : (q + 1) * w // g]
                    reg = reg.astype(np.float64)
                    want += [reg.min(), reg.max(), reg.mean(), reg.std()]
        np.testing.assert_allclose(feats[k], want, rtol=1e-6, atol=1e-9)
