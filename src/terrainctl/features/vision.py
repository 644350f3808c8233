"""RGB patch colour features of seed 000, Eq. 3 (Walas 2015, §3.3 "Visual Perception").

``x_vs = [mean(H), var(H), mean(S), var(S), hist10(H), hist10(S)]`` — 24 values per patch.
The paper converts to HSV and takes plain means, variances and 10-bin histograms; it says
nothing about hue being an angle. This module fixes the conventions:

* **Colour space.** OpenCV ``cv2.COLOR_RGB2HSV`` on uint8 RGB: hue is an integer level
  ``q`` in 0..179 (2° per level, 180 ≡ 0), S and V in 0..255. The 180-level scale (not
  ``COLOR_RGB2HSV_FULL``'s 256) is chosen because each of 10 hue bins then holds exactly 18
  levels (36°), and it matches the project's vision calibration.
* **Hue is circular.** Pixel hue angle ``θ = 2π·q / 180``. With pixel weights ``w``,
  ``z = Σ w·exp(iθ) / Σ w`` is the mean resultant vector, ``R = |z|`` its length.
  ``h_mean = arg(z) / 2π mod 1`` — the circular mean as a fraction of the circle in [0, 1)
  (0 = red, 1/3 = green, 2/3 = blue), so red at 2° and 358° averages to red (0.0), not cyan.
  ``h_var = 1 − R`` — the circular variance (Mardia & Jupp 2000, *Directional Statistics*,
  §2.3.1), in [0, 1]: 0 for a single hue, 1 for hues that cancel. If ``R < 1e-9`` (no
  dominant hue) ``h_mean`` is 0. The hue histogram bins the circle: bin ``k`` of ``bins``
  covers the angles ``[k, k+1)·360°/bins`` (level bin ``q·bins // 180``).
* **Undefined hue.** Hue is undefined for grey pixels and meaningless for dark ones (OpenCV
  gives grey H = 0, i.e. red, and a dark (3, 1, 1) pixel S = 0.67). All hue statistics —
  mean, variance and histogram — are therefore weighted by the pixel's *chroma*
  ``w = (max(R, G, B) − min(R, G, B)) / 255``, the radius of the colour in the HSV hexagon
  (= S·V): grey pixels weigh nothing, dark noise almost nothing, saturated bright colours
  fully. The weighted hue histogram is normalised to sum 1. A patch with no chroma at all
  (every pixel grey) has no hue: ``h_mean = 0``, ``h_var = 1`` and a uniform hue histogram
  (``1/bins`` each) — deterministic, finite, and not confusable with a saturated red patch.
* **Saturation.** ``s = S / 255`` in [0, 1], every pixel counted equally; ``s_mean`` and the
  *population* variance ``s_var = mean((s − s_mean)²)``; histogram bin ``k`` covers
  ``[k, k+1)/bins`` with ``s = 1`` in the last bin (exact integer ``S·bins // 255``).

Statistics come from exact per-image level counts (180 chroma-weighted hue levels, 256
saturation levels), so batch and single-image results are bit-identical.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

HUE_LEVELS = 180  # OpenCV 8-bit hue levels (2° each) of COLOR_RGB2HSV
SAT_LEVELS = 256
_TINY_R = 1e-9
# cv2.calcHist route per image between these sizes: below, one np.bincount over the batch is
# faster; above, OpenCV's float32 counts would no longer be exact
_CV_HIST_MIN_PIXELS = 10_000
_CV_HIST_MAX_PIXELS = 2**24


def hsv_names(bins: int = 10) -> tuple[str, ...]:
    """Column names of :func:`hsv_features` for ``bins`` histogram bins (4 + 2·bins names).

    ``("h_mean", "h_var", "s_mean", "s_var", "h_hist00", …, "s_hist00", …)``; bin numbers
    are zero-padded to two digits (more when ``bins > 100``).
    """
    _check_bins(bins)
    width = max(2, len(str(bins - 1)))
    hist = [f"{c}_hist{k:0{width}d}" for c in ("h", "s") for k in range(bins)]
    return ("h_mean", "h_var", "s_mean", "s_var", *hist)


def _check_bins(bins: int) -> None:
    if isinstance(bins, bool) or not isinstance(bins, int | np.integer):
        msg = f"bins must be an integer, got {bins!r}"
        raise ValueError(msg)
    if not 1 <= bins <= HUE_LEVELS:
        msg = f"bins must be in 1..{HUE_LEVELS} (hue has {HUE_LEVELS} levels), got {bins}"
        raise ValueError(msg)


def _check_images(images: NDArray[np.uint8], crop: float) -> NDArray[np.uint8]:
    """Validate, promote to (F, H, W, 3) and cut the central ``crop`` fraction of each side."""
    if not isinstance(images, np.ndarray):
        msg = f"images must be a numpy array, got {type(images).__name__}"
        raise ValueError(msg)
    if images.dtype != np.uint8:
        msg = f"images must be uint8 RGB (0..255), got dtype {images.dtype}"
        raise ValueError(msg)
    if images.ndim not in (3, 4) or images.shape[-1] != 3:
        msg = f"images must have shape (F, H, W, 3) or (H, W, 3), got {images.shape}"
        raise ValueError(msg)
    x = images[None] if images.ndim == 3 else images
    h, w = x.shape[1:3]
    if h == 0 or w == 0:
        msg = f"images must have at least one pixel, got H×W = {h}×{w}"
        raise ValueError(msg)
    if isinstance(crop, bool) or not isinstance(crop, int | float | np.floating | np.integer):
        msg = f"crop must be a number in (0, 1], got {crop!r}"
        raise ValueError(msg)
    if not 0.0 < float(crop) <= 1.0:  # NaN fails too
        msg = f"crop must be in (0, 1], got {crop}"
        raise ValueError(msg)
    ch = min(h, max(1, int(np.floor(crop * h + 0.5))))
    cw = min(w, max(1, int(np.floor(crop * w + 0.5))))
    r0, c0 = (h - ch) // 2, (w - cw) // 2
    return x[:, r0 : r0 + ch, c0 : c0 + cw]


def _level_bins(levels: int, full: int, bins: int) -> NDArray[np.float64]:
    """One-hot (levels, bins) matrix of level → bin ``min(level·bins // full, bins − 1)``."""
    idx = np.minimum(np.arange(levels) * bins // full, bins - 1)
    onehot = np.zeros((levels, bins), dtype=np.float64)
    onehot[np.arange(levels), idx] = 1.0
    return onehot


def _level_sums(
    hue: NDArray[np.uint8], chroma: NDArray[np.uint8], sat: NDArray[np.uint8]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per image (F, 180) Σ chroma per hue level and (F, 256) pixel count per S level.

    Both are exact integers, whichever route: a joint (hue, chroma) ``cv2.calcHist`` per
    mid-sized image (float32 counts, exact below 2**24 pixels), else one weighted
    ``np.bincount`` over the whole batch.
    """
    import cv2

    f, h, w = hue.shape
    if _CV_HIST_MIN_PIXELS <= h * w < _CV_HIST_MAX_PIXELS:
        hue_w = np.empty((f, HUE_LEVELS), dtype=np.float64)
        sat_n = np.empty((f, SAT_LEVELS), dtype=np.float64)
        chroma_lv = np.arange(SAT_LEVELS, dtype=np.float64)
        hist_range = [0, HUE_LEVELS, 0, SAT_LEVELS]
        for i in range(f):  # C calls per image, no per-pixel Python
            joint = cv2.calcHist(
                [hue[i], chroma[i]], [0, 1], None, [HUE_LEVELS, SAT_LEVELS], hist_range
            )  # (180, 256) pixel counts per (hue level, chroma level)
            hue_w[i] = joint.astype(np.float64) @ chroma_lv
            sat_n[i] = cv2.calcHist([sat[i]], [0], None, [SAT_LEVELS], [0, SAT_LEVELS]).ravel()
        return hue_w, sat_n
    img = np.arange(f, dtype=np.intp)[:, None]
    sums = np.bincount(
        (hue.reshape(f, -1) + img * HUE_LEVELS).ravel(),
        weights=chroma.ravel().astype(np.float64),
        minlength=f * HUE_LEVELS,
    ).astype(np.float64)
    counts = np.bincount((sat.reshape(f, -1) + img * SAT_LEVELS).ravel(), minlength=f * SAT_LEVELS)
    return sums.reshape(f, HUE_LEVELS), counts.reshape(f, SAT_LEVELS).astype(np.float64)


def hsv_features(
    images: NDArray[np.uint8], *, crop: float = 1.0, bins: int = 10
) -> NDArray[np.float64]:
    """Eq. 3 colour features of RGB patches: hue and saturation moments and histograms.

    Parameters
    ----------
    images : np.ndarray [shape=(F, H, W, 3) or (H, W, 3)], uint8
        RGB patches (channel order R, G, B; values 0..255).
    crop : float in (0, 1]
        Keep only the central ``crop`` fraction of each side: ``round(crop·H)`` rows and
        ``round(crop·W)`` columns (at least 1, half-up rounding), offset ``(H − h) // 2``.
    bins : int in 1..180
        Number of hue and of saturation histogram bins.

    Returns
    -------
    features : np.ndarray [shape=(F, 4 + 2·bins) or (4 + 2·bins,)], float64
        Per image, in the order of :func:`hsv_names`: ``h_mean`` (fraction of the hue
        circle, [0, 1)), ``h_var`` (circular variance ``1 − R``, [0, 1]), ``s_mean`` and
        ``s_var`` (saturation in [0, 1], population variance), the chroma-weighted hue
        histogram and the saturation histogram (each sums to 1). One image in → 1-D out.

    Notes
    -----
    With hue angle ``θ = 2π·q/180`` (OpenCV level ``q``) and chroma weight
    ``w = (max(RGB) − min(RGB))/255``: ``z = Σ w·e^{iθ} / Σ w``, ``h_mean = arg z / 2π mod 1``,
    ``h_var = 1 − |z|`` (Mardia & Jupp 2000, §2.3.1). A patch with ``Σ w = 0`` gives
    ``h_mean = 0``, ``h_var = 1`` and a uniform hue histogram. See the module docstring
    for why (Walas 2015, Eq. 3 leaves hue's circularity open).

    Raises
    ------
    ValueError
        If ``images`` is not a uint8 array of shape (F, H, W, 3) or (H, W, 3) with
        H, W ≥ 1, or ``crop`` / ``bins`` are out of range.
    """
    import cv2

    _check_bins(bins)
    single = isinstance(images, np.ndarray) and images.ndim == 3
    x = _check_images(images, crop)
    f, h, w = x.shape[:3]
    n_out = 4 + 2 * bins
    if f == 0:
        return np.zeros((0, n_out), dtype=np.float64)
    rgb = np.ascontiguousarray(x).reshape(f * h, w, 3)
    planes = cv2.split(cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV))
    hue, sat, val = (np.asarray(p, dtype=np.uint8).reshape(f, h, w) for p in planes)
    red, green, blue = (np.asarray(p, dtype=np.uint8).reshape(f, h, w) for p in cv2.split(rgb))
    low = np.minimum(red, green)
    np.minimum(low, blue, out=low)
    chroma = np.subtract(val, low, out=low)  # max − min, since V = max(R, G, B)
    hue_w, sat_n = _level_sums(hue, chroma, sat)

    out = np.empty((f, n_out), dtype=np.float64)
    # hue: circular mean and variance of the chroma-weighted levels
    theta = 2.0 * np.pi * np.arange(HUE_LEVELS) / HUE_LEVELS
    total = hue_w.sum(axis=1)
    has_hue = total > 0
    safe = np.where(has_hue, total, 1.0)
    zc = (hue_w * np.cos(theta)).sum(axis=1) / safe
    zs = (hue_w * np.sin(theta)).sum(axis=1) / safe
    r = np.minimum(np.hypot(zc, zs), 1.0)
    turn = np.mod(np.arctan2(zs, zc) / (2.0 * np.pi), 1.0)
    turn = np.where((r < _TINY_R) | (turn >= 1.0), 0.0, turn)
    out[:, 0] = np.where(has_hue, turn, 0.0)
    out[:, 1] = np.where(has_hue, 1.0 - r, 1.0)
    h_hist = (hue_w @ _level_bins(HUE_LEVELS, HUE_LEVELS, bins)) / safe[:, None]
    out[:, 4 : 4 + bins] = np.where(has_hue[:, None], h_hist, 1.0 / bins)
    # saturation: population moments of s = S/255 from the level counts
    s_lv = np.arange(SAT_LEVELS, dtype=np.float64) / 255.0
    n_px = float(h * w)
    s_mean = (sat_n * s_lv).sum(axis=1) / n_px
    out[:, 2] = s_mean
    out[:, 3] = (sat_n * (s_lv[None, :] - s_mean[:, None]) ** 2).sum(axis=1) / n_px
    out[:, 4 + bins :] = (sat_n @ _level_bins(SAT_LEVELS, 255, bins)) / n_px
    return out[0] if single else out


HSV_NAMES: tuple[str, ...] = hsv_names(10)
