"""Eq. 3 HSV features (seed 000) against hand-derived values of uniform and mixed patches.

OpenCV ``COLOR_RGB2HSV`` levels used below (hue q in 0..179, 2° each; S in 0..255):
(255, 0, 0) → q 0; (0, 255, 0) → q 60; (0, 0, 255) → q 120; (255, 0, 43) → q 175 (350°);
(255, 9, 0) → q 1 (2°); (255, 0, 9) → q 179 (358°); (0, 0, 128) → q 120, S 255, chroma 128;
(3, 1, 1) → q 0, S 170, chroma 2; (255, 255 − S, 255 − S) → q 0 and saturation S.
"""

from __future__ import annotations

import numpy as np
import pytest

from terrainctl.features.vision import HSV_NAMES, hsv_features, hsv_names

RED, GREEN, BLUE = (255, 0, 0), (0, 255, 0), (0, 0, 255)
GREY = (128, 128, 128)


def _patch(*parts: tuple[tuple[int, int, int], int], width: int = 4) -> np.ndarray:
    """(rows, width, 3) image made of horizontal bands: (colour, number of rows) each."""
    rows = [np.tile(np.array(c, dtype=np.uint8), (n, width, 1)) for c, n in parts]
    return np.concatenate(rows, axis=0)


def _onehot(k: int, bins: int = 10) -> np.ndarray:
    out = np.zeros(bins)
    out[k] = 1.0
    return out


def _circ_dist(a: float, b: float) -> float:
    """Distance on the hue circle, in turns."""
    d = abs(a - b) % 1.0
    return min(d, 1.0 - d)


def test_uniform_red_is_one_hue_fully_saturated() -> None:
    f = hsv_features(_patch((RED, 6)))
    assert f.shape == (24,) and f.dtype == np.float64
    np.testing.assert_array_equal(f[:4], [0.0, 0.0, 1.0, 0.0])
    np.testing.assert_array_equal(f[4:14], _onehot(0))
    np.testing.assert_array_equal(f[14:], _onehot(9))


def test_uniform_grey_has_no_hue_and_zero_saturation() -> None:
    # chroma 0 everywhere: hue undefined → h_mean 0, h_var 1, uniform hue histogram
    f = hsv_features(_patch((GREY, 5)))
    np.testing.assert_array_equal(f[:4], [0.0, 1.0, 0.0, 0.0])
    np.testing.assert_array_equal(f[4:14], np.full(10, 0.1))
    np.testing.assert_array_equal(f[14:], _onehot(0))


@pytest.mark.parametrize(("colour", "turn", "hue_bin"), [(GREEN, 1 / 3, 3), (BLUE, 2 / 3, 6)])
def test_uniform_primaries(colour: tuple[int, int, int], turn: float, hue_bin: int) -> None:
    f = hsv_features(_patch((colour, 3)))
    assert f[0] == pytest.approx(turn, abs=1e-12)
    assert f[1] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_array_equal(f[2:4], [1.0, 0.0])
    np.testing.assert_array_equal(f[4:14], _onehot(hue_bin))


def test_hue_wraps_red_at_0_and_350_degrees() -> None:
    # equal halves at 0° and 350°: circular mean 355°, R = cos 5°; the linear mean is 175°
    f = hsv_features(_patch((RED, 2), ((255, 0, 43), 2)))
    assert f[0] == pytest.approx(355.0 / 360.0, abs=1e-12)
    assert _circ_dist(f[0], 0.0) < 0.02  # red, not the cyan-ish 175° / 360° ≈ 0.486
    assert f[1] == pytest.approx(1.0 - np.cos(np.radians(5.0)), abs=1e-12)  # 0.0038
    np.testing.assert_allclose(f[4:14], 0.5 * (_onehot(0) + _onehot(9)), atol=1e-15)


def test_hue_at_2_and_358_degrees_averages_to_exact_red() -> None:
    f = hsv_features(_patch(((255, 9, 0), 1), ((255, 0, 9), 1)))
    assert _circ_dist(f[0], 0.0) < 1e-12
    assert 0.0 <= f[0] < 1.0
    assert f[1] == pytest.approx(1.0 - np.cos(np.radians(2.0)), abs=1e-12)


def test_two_colours_with_known_proportions() -> None:
    # 3/4 red (0°) + 1/4 blue (240°): z = 0.75 + 0.25·e^{i·240°} = 0.625 − 0.2165i
    f = hsv_features(_patch((RED, 3), (BLUE, 1)))
    zc, zs = 0.75 - 0.125, -0.25 * np.sqrt(3.0) / 2.0
    assert f[0] == pytest.approx(1.0 + np.arctan2(zs, zc) / (2 * np.pi), abs=1e-12)  # 0.9469
    assert f[1] == pytest.approx(1.0 - np.sqrt(0.4375), abs=1e-12)  # 0.3386
    np.testing.assert_allclose(f[4:14], 0.75 * _onehot(0) + 0.25 * _onehot(6), atol=1e-15)
    np.testing.assert_array_equal(f[2:4], [1.0, 0.0])
    np.testing.assert_array_equal(f[14:], _onehot(9))


def test_opposite_hues_cancel() -> None:
    # red (0°) and cyan (180°) in equal parts: R = 0 → h_var 1, h_mean set to 0
    f = hsv_features(_patch((RED, 2), ((0, 255, 255), 2)))
    assert f[0] == 0.0
    assert f[1] == pytest.approx(1.0, abs=1e-12)


def test_hue_is_weighted_by_chroma() -> None:
    # red chroma 255 vs dark blue (0, 0, 128) chroma 128: both S = 255
    f = hsv_features(_patch((RED, 2), ((0, 0, 128), 2)))
    np.testing.assert_allclose(f[4:14], (255 * _onehot(0) + 128 * _onehot(6)) / 383, atol=1e-15)
    np.testing.assert_array_equal(f[14:], _onehot(9))


def test_grey_pixels_do_not_vote_for_red() -> None:
    # OpenCV says grey has H = 0; with weight 0 the hue is that of the red half only
    f = hsv_features(_patch((RED, 2), (GREY, 2)))
    np.testing.assert_array_equal(f[:4], [0.0, 0.0, 0.5, 0.25])  # s ∈ {0, 1}: var 1/4
    np.testing.assert_array_equal(f[4:14], _onehot(0))
    np.testing.assert_array_equal(f[14:], 0.5 * (_onehot(0) + _onehot(9)))


def test_dark_noise_barely_counts_for_hue_but_fully_for_saturation() -> None:
    # (3, 1, 1): OpenCV S = 170 (s = 2/3, bin 6) yet chroma only 2 of 255
    f = hsv_features(_patch(((3, 1, 1), 2), (BLUE, 2)))
    np.testing.assert_allclose(f[4:14], (2 * _onehot(0) + 255 * _onehot(6)) / 257, atol=1e-15)
    assert f[2] == pytest.approx((170 / 255 + 1.0) / 2, abs=1e-15)
    assert f[3] == pytest.approx(((1.0 - 170 / 255) / 2) ** 2, abs=1e-15)
    np.testing.assert_array_equal(f[14:], 0.5 * (_onehot(6) + _onehot(9)))


@pytest.mark.parametrize(("sat", "s_bin"), [(25, 0), (26, 1), (51, 2), (204, 8), (255, 9)])
def test_saturation_bin_edges(sat: int, s_bin: int) -> None:
    # bin k holds s = S/255 in [k/10, (k+1)/10); S = 51 is exactly 0.2 → bin 2
    f = hsv_features(_patch(((255, 255 - sat, 255 - sat), 2)))
    assert f[2] == pytest.approx(sat / 255, abs=1e-15)
    np.testing.assert_array_equal(f[14:], _onehot(s_bin))


def test_crop_keeps_the_centre() -> None:
    img = np.tile(np.array(BLUE, dtype=np.uint8), (8, 12, 1))
    img[2:6, 3:9] = RED  # the central half of each side: rows 2..5, cols 3..8
    red = hsv_features(_patch((RED, 4), width=6))
    np.testing.assert_array_equal(hsv_features(img, crop=0.5), red)
    whole = hsv_features(img)
    np.testing.assert_allclose(whole[4:14], 0.25 * _onehot(0) + 0.75 * _onehot(6), atol=1e-15)
    odd = np.tile(np.array(BLUE, dtype=np.uint8), (5, 5, 1))
    odd[1:4, 1:4] = RED  # round(0.5·5) = 3 rows / columns from offset 1
    np.testing.assert_array_equal(hsv_features(odd, crop=0.5), red)
    assert hsv_features(odd, crop=0.7)[4 + 6] > 0  # round(3.5) = 4 rows: some blue


def test_batch_equals_per_image_and_single_image_is_1d() -> None:
    rng = np.random.default_rng(4)
    batch = rng.integers(0, 256, (5, 17, 23, 3), dtype=np.uint8)
    batch[1] = GREY
    got = hsv_features(batch, bins=7)
    assert got.shape == (5, 18)
    for i in range(5):
        np.testing.assert_array_equal(got[i], hsv_features(batch[i], bins=7))
    np.testing.assert_array_equal(hsv_features(batch, bins=7), got)  # deterministic
    np.testing.assert_allclose(got[:, 4:11].sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(got[:, 11:].sum(axis=1), 1.0, atol=1e-12)
    assert hsv_features(batch[:0]).shape == (0, 24)


def test_opencv_and_bincount_routes_are_identical(monkeypatch: pytest.MonkeyPatch) -> None:
    from terrainctl.features import vision

    rng = np.random.default_rng(5)
    batch = rng.integers(0, 256, (3, 20, 30, 3), dtype=np.uint8)
    batch[2] = GREY
    monkeypatch.setattr(vision, "_CV_HIST_MIN_PIXELS", 1)  # force cv2.calcHist
    by_cv = hsv_features(batch)
    monkeypatch.setattr(vision, "_CV_HIST_MAX_PIXELS", 1)  # force np.bincount
    np.testing.assert_array_equal(hsv_features(batch), by_cv)


def test_matches_a_per_pixel_reference() -> None:
    import cv2

    rng = np.random.default_rng(11)
    img = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV).reshape(-1, 3).astype(np.float64)
    w = (img.max(axis=2).astype(np.float64) - img.min(axis=2)).ravel()
    z = np.sum(w * np.exp(2j * np.pi * hsv[:, 0] / 180)) / w.sum()
    s = hsv[:, 1] / 255
    h_hist = np.bincount((hsv[:, 0] * 10 // 180).astype(int), weights=w, minlength=10) / w.sum()
    s_hist = np.bincount(np.minimum(hsv[:, 1] * 10 // 255, 9).astype(int), minlength=10) / s.size
    want = [np.angle(z) / (2 * np.pi) % 1, 1 - abs(z), s.mean(), s.var(), *h_hist, *s_hist]
    np.testing.assert_allclose(hsv_features(img), want, rtol=1e-12, atol=1e-14)


def test_non_contiguous_input() -> None:
    bgr_blue = _patch((BLUE, 3))
    np.testing.assert_array_equal(hsv_features(bgr_blue[..., ::-1]), hsv_features(_patch((RED, 3))))


def test_names() -> None:
    assert len(HSV_NAMES) == 24 and hsv_names(10) == HSV_NAMES
    assert HSV_NAMES[:5] == ("h_mean", "h_var", "s_mean", "s_var", "h_hist00")
    assert HSV_NAMES[13:15] == ("h_hist09", "s_hist00") and HSV_NAMES[-1] == "s_hist09"
    assert hsv_names(2)[4:] == ("h_hist00", "h_hist01", "s_hist00", "s_hist01")
    assert hsv_names(120)[-1] == "s_hist119"


@pytest.mark.parametrize(
    ("images", "match"),
    [
        (np.zeros((4, 4, 3)), "uint8"),
        (np.zeros((4, 4, 3), dtype=np.int64), "uint8"),
        ([[[0, 0, 0]]], "numpy array"),
        (np.zeros((4, 4), dtype=np.uint8), "shape"),
        (np.zeros((4, 4, 4), dtype=np.uint8), "shape"),
        (np.zeros((1, 2, 4, 4, 3), dtype=np.uint8), "shape"),
        (np.zeros((2, 0, 4, 3), dtype=np.uint8), "at least one pixel"),
    ],
)
def test_bad_images_raise(images: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        hsv_features(images)


@pytest.mark.parametrize("crop", [0.0, -0.5, 1.5, float("nan"), True, "0.5"])
def test_bad_crop_raises(crop: float) -> None:
    with pytest.raises(ValueError, match="crop"):
        hsv_features(_patch((RED, 2)), crop=crop)


@pytest.mark.parametrize("bins", [0, 181, 2.5, True])
def test_bad_bins_raise(bins: int) -> None:
    with pytest.raises(ValueError, match="bins"):
        hsv_features(_patch((RED, 2)), bins=bins)
    with pytest.raises(ValueError, match="bins"):
        hsv_names(bins)
