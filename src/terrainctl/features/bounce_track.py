"""Two-feature SSD template tracking for the gait bounce of seed 001 (§III: "sum of squared
differences (SSD) template matching to track a feature").

Frames come as one array ``(N, H, W)`` of mono8 pixels; tracks go out as ``(N, 2, 2)``
float64 pixel coordinates ``(x, y)`` — x right, y down, integers at pixel centres (OpenCV's
convention) — of the (left, right) feature in each frame.

Initial detection (frame 0):

- without ``templates``: Otsu's threshold of frame 0, then the two largest bright connected
  components (8-connected, at least ``MIN_BLOB_PX`` pixels); each feature starts at its
  component's centroid and its template is the square of side ``template_px`` (default
  ``2 (⌊s / 2⌋ + 2) + 1`` px for a component whose larger side is s px) cut from frame 0
  around it (bilinear, at the sub-pixel centroid);
- with ``templates`` (two 2-D patches, left one first): each is located in frame 0 by
  full-frame SSD (its minimum, refined to sub-pixel) and tracked from there.

Tracking, for each later frame i and each feature: the SSD map
``S(u, v) = Σ_{a,b} (I_i(x + u + a, y + v + b) − T(a, b))²`` (``cv2.matchTemplate``,
``TM_SQDIFF``) over integer shifts ``|u|, |v| ≤ search_px`` around the previous position
(pixels outside the image replicate the border), its minimum refined to sub-pixel by a
parabola through the minimum and its two neighbours along each axis,
``δ = (S₋ − S₊) / (2 (S₋ − 2 S₀ + S₊))`` clipped to ±0.5 px. The template is cut again
(bilinear, at the sub-pixel position) from frame i − 1 every ``refresh`` frames, so that
it follows the features' growth as the robot approaches them.

A feature is *lost* — :class:`ValueError`, naming the feature and the frame — when the
residual of its best match exceeds ``max_residual`` times the template's own energy about
its mean, ``S_min / Σ (T − mean T)² > max_residual`` (1 = no better than a flat patch), or
when its template square no longer lies entirely inside the image.

Accuracy on bounce5 (paper scale, 160×120, features 31-96 px apart; one run per terrain and
gait, against the exact projections of the marker centres): bounce θ error 0.056° RMS;
roll φ error 0.26° RMS, 1.2° peak to peak over a 31-37 s run. Most of it is the slow drift
that template updates accumulate (up to ~2 px per feature over a run) plus 0.28° from the
first-frame centroids, a constant that Eq. 2 removes; Eq. 6 removes most of the drift from
the bounce features. Updating less often drifts less (``refresh`` 30: 0.20° / 0.029°; 60:
0.16° / 0.023°) but risks losing the features as they grow; 15 is the calibrated default.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

MIN_BLOB_PX = 4  # smallest connected component taken for a feature, px
TEMPLATE_MARGIN_PX = 2  # default template: the blob's half-size + this margin on each side, px


def _check_frames(frames: NDArray[Any]) -> NDArray[np.uint8]:
    f = np.asarray(frames)
    if f.ndim != 3 or f.dtype != np.uint8:
        msg = f"frames must be a (N, H, W) uint8 array, got {f.shape} {f.dtype}"
        raise ValueError(msg)
    if f.shape[0] < 1:
        msg = "frames is empty: need at least one frame"
        raise ValueError(msg)
    return np.ascontiguousarray(f)


def detect_blobs(
    frame: NDArray[np.uint8], *, template_px: int | None = None
) -> NDArray[np.float64]:
    """Initial features of one frame (H, W) uint8: (2, 3) rows ``(x, y, side)``, left first.

    Otsu threshold, the two largest 8-connected bright components of at least
    ``MIN_BLOB_PX`` pixels (centroids, px); the template side is ``template_px`` or
    ``2 (⌊s / 2⌋ + 2) + 1`` for a component of larger side s px, made odd.
    """
    import cv2

    img = np.ascontiguousarray(frame)
    if img.ndim != 2 or img.dtype != np.uint8:
        msg = f"frame must be a (H, W) uint8 array, got {img.shape} {img.dtype}"
        raise ValueError(msg)
    _, mask = cv2.threshold(img, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    count, _, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
    big = [k for k in range(1, count) if stats[k, cv2.CC_STAT_AREA] >= MIN_BLOB_PX]
    if len(big) < 2:
        msg = f"found {len(big)} bright blob(s) in the first frame, need 2 features to track"
        raise ValueError(msg)
    best = sorted(big, key=lambda k: (-int(stats[k, cv2.CC_STAT_AREA]), k))[:2]
    rows = []
    for k in best:
        larger = int(max(stats[k, cv2.CC_STAT_WIDTH], stats[k, cv2.CC_STAT_HEIGHT]))
        side = template_px or 2 * (larger // 2 + TEMPLATE_MARGIN_PX) + 1
        rows.append((float(cents[k][0]), float(cents[k][1]), float(side | 1)))
    return np.array(sorted(rows))


def _parabola(a: float, b: float, c: float) -> float:
    den = a - 2.0 * b + c
    return 0.0 if den <= 0.0 else float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))


def _peak(ssd: NDArray[Any]) -> tuple[float, float, float]:
    """Sub-pixel (x, y) of the minimum of an SSD map and the minimum itself."""
    import cv2

    low, _, (bx, by), _ = cv2.minMaxLoc(ssd)
    h, w = ssd.shape
    dx = _parabola(*map(float, ssd[by, bx - 1 : bx + 2])) if 0 < bx < w - 1 else 0.0
    dy = _parabola(*map(float, ssd[by - 1 : by + 2, bx])) if 0 < by < h - 1 else 0.0
    return bx + dx, by + dy, float(low)


def _energy(tmpl: NDArray[Any]) -> float:
    """Σ (T − mean T)² of a template, at least 1 (a flat template would never match)."""
    d = tmpl.astype(np.float64) - float(tmpl.mean())
    return max(float(np.sum(d * d)), 1.0)


def _inside(
    xy: NDArray[np.float64], size: tuple[int, int], shape: tuple[int, ...]
) -> NDArray[np.bool_]:
    """Whether each template square centred at ``xy`` (N, 2) lies inside a (H, W) image."""
    half = (np.array(size, dtype=np.float64) - 1.0) / 2.0
    high = np.array([shape[1], shape[0]], dtype=np.float64) - 1.0
    ok: NDArray[np.bool_] = np.all((xy - half >= -0.5) & (xy + half <= high + 0.5), axis=1)
    return ok


def _track_pair(
    f: NDArray[np.uint8],
    starts: list[tuple[float, float]],
    tmpls: list[NDArray[Any]],
    *,
    search_px: int,
    refresh: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Both features through all frames: positions (N, 2, 2) px and residual ratios (N, 2).

    A shift that would bring a feature closer to the other feature's previous position
    than to its own is excluded (its SSD set to the map's maximum), so that the two
    features never swap when their search windows overlap.
    """
    import cv2

    grid = np.arange(2 * search_px + 1, dtype=np.float64) - search_px
    gx, gy = np.meshgrid(grid, grid)
    sizes = [(t.shape[1], t.shape[0]) for t in tmpls]
    wins = [(w + 2 * search_px, h + 2 * search_px) for w, h in sizes]
    energy = [_energy(t) for t in tmpls]
    pos = np.empty((len(f), 2, 2))
    ratio = np.empty((len(f), 2))
    cur = [list(map(float, p)) for p in starts]
    for i in range(len(f)):
        prev = [list(p) for p in cur]
        for m in range(2):
            (x, y), (qx, qy) = prev[m], prev[1 - m]
            if i and i % refresh == 0:
                tmpls[m] = cv2.getRectSubPix(f[i - 1], sizes[m], (x, y), patchType=cv2.CV_32F)
                energy[m] = _energy(tmpls[m])
            rx, ry = round(x), round(y)
            win = cv2.getRectSubPix(f[i], wins[m], (float(rx), float(ry)), patchType=cv2.CV_32F)
            ssd = cv2.matchTemplate(win, tmpls[m], cv2.TM_SQDIFF)
            sx, sy, low = _peak(ssd)
            # new position p = (rx, ry) + shift must stay closer to its own previous position
            # than to the other's: shift · o < limit (o = other − own); rarely violated
            ox, oy = qx - x, qy - y
            limit = 0.5 * (ox * ox + oy * oy) - (rx - x) * ox - (ry - y) * oy
            if (sx - search_px) * ox + (sy - search_px) * oy >= limit:
                ssd[gx * ox + gy * oy >= limit] = ssd.max()
                sx, sy, low = _peak(ssd)
            cur[m] = [rx + sx - search_px, ry + sy - search_px]
            ratio[i, m] = low / energy[m]
        pos[i] = cur
    return pos, ratio


def _check_track(
    xy: NDArray[np.float64],
    ratio: NDArray[np.float64],
    sizes: list[tuple[int, int]],
    shape: tuple[int, ...],
    max_residual: float,
) -> None:
    """Raise for the first frame where a feature is lost or its template leaves the image."""
    lost = ratio > max_residual
    outside = np.stack([~_inside(xy[:, m], sizes[m], shape) for m in range(2)], axis=1)
    bad = np.argwhere(lost | outside)
    if not len(bad):
        return
    i, m = (int(v) for v in bad[0])
    side = ("left", "right")[m]
    if lost[i, m]:
        msg = (
            f"{side} feature lost at frame {i}: SSD residual {ratio[i, m]:.2f} of the template "
            f"energy > max_residual {max_residual}"
        )
    else:
        msg = (
            f"{side} feature left the image at frame {i}: ({xy[i, m, 0]:.1f}, "
            f"{xy[i, m, 1]:.1f}) px with a {sizes[m][0]}×{sizes[m][1]} template in a "
            f"{shape[1]}×{shape[0]} frame"
        )
    raise ValueError(msg)


def _initial(
    first: NDArray[np.uint8], templates: Sequence[NDArray[Any]] | None, template_px: int | None
) -> tuple[list[tuple[float, float]], list[NDArray[Any]]]:
    """Start positions and templates of the two features (see the module docstring)."""
    import cv2

    if templates is None:
        if template_px is not None and template_px < 3:
            msg = f"template_px must be >= 3, got {template_px}"
            raise ValueError(msg)
        blobs = detect_blobs(first, template_px=template_px)
        starts = [(float(x), float(y)) for x, y, _ in blobs]
        cuts: list[NDArray[Any]] = [
            cv2.getRectSubPix(first, (int(s), int(s)), (float(x), float(y)), patchType=cv2.CV_32F)
            for x, y, s in blobs
        ]
        return starts, cuts
    if template_px is not None:
        msg = "give either templates or template_px, not both"
        raise ValueError(msg)
    tmpls = [np.asarray(t, dtype=np.float32) for t in templates]
    if len(tmpls) != 2 or any(t.ndim != 2 or min(t.shape) < 3 for t in tmpls):
        msg = "templates must be two 2-D patches of at least 3×3 px (left feature first)"
        raise ValueError(msg)
    if any(t.shape[0] > first.shape[0] or t.shape[1] > first.shape[1] for t in tmpls):
        msg = f"templates {[t.shape for t in tmpls]} are larger than the frames {first.shape}"
        raise ValueError(msg)
    img = first.astype(np.float32)
    starts = []
    for t in tmpls:
        x, y, _ = _peak(cv2.matchTemplate(img, t, cv2.TM_SQDIFF))
        starts.append((x + (t.shape[1] - 1) / 2.0, y + (t.shape[0] - 1) / 2.0))
    if starts[0][0] > starts[1][0]:
        starts, tmpls = starts[::-1], tmpls[::-1]
    return starts, tmpls


def track_markers(
    frames: NDArray[np.uint8],
    *,
    templates: Sequence[NDArray[Any]] | None = None,
    search_px: int = 20,
    template_px: int | None = None,
    refresh: int = 15,
    max_residual: float = 1.0,
) -> NDArray[np.float64]:
    """Track two image features through a video by SSD template matching.

    Parameters
    ----------
    frames : (N, H, W) uint8
        Mono8 images, in time order.
    templates : sequence of two (h, w) arrays, optional
        Patches of the (left, right) features; located in frame 0 by full-frame SSD.
        Default: detected in frame 0 (Otsu threshold, two largest bright blobs).
    search_px : int
        Largest shift between two frames searched, px (each axis). bounce5's fastest
        gait moves the markers by up to ~15 px per frame at 30 Hz, hence 20.
    template_px : int, optional
        Side of the detected templates, px (>= 3; even values are made odd). Default:
        ``2 (⌊s / 2⌋ + 2) + 1`` for a blob of larger side s px (a 2 px margin). Only
        without ``templates``.
    refresh : int
        Re-cut each template from the previous frame every ``refresh`` frames (>= 1).
    max_residual : float
        Lost-feature threshold on ``S_min / Σ (T − mean T)²`` (see the module docstring).

    Returns
    -------
    (N, 2, 2) float64
        Pixel ``(x, y)`` (x right, y down) of the (left, right) feature per frame.

    Raises
    ------
    ValueError
        Bad input, fewer than two features in frame 0, or a feature lost (residual above
        ``max_residual``, or its template square leaving the image) — naming frame and
        feature.
    """
    f = _check_frames(frames)
    if search_px < 1 or refresh < 1 or not max_residual > 0.0:
        msg = (
            f"need search_px >= 1, refresh >= 1 and max_residual > 0; got {search_px}, "
            f"{refresh}, {max_residual}"
        )
        raise ValueError(msg)
    starts, tmpls = _initial(f[0], templates, template_px)
    sizes = [(t.shape[1], t.shape[0]) for t in tmpls]
    out, ratio = _track_pair(f, starts, tmpls, search_px=search_px, refresh=refresh)
    _check_track(out, ratio, sizes, f.shape[1:], max_residual)
    return out
