"""Ground surfaces of preset ``walas12``: per-terrain height and colour models (pure numpy).

Each terrain of seed 000's Fig. 2 is a :class:`SurfaceParams` in :data:`SURFACE`: a
:class:`Shape` (how high the ground is where, drawn fresh for every spot) and a :class:`Look`
(what colour it is there). Both are sampled on one square ground grid of :data:`GRID_N` ×
:data:`GRID_N` cells of :data:`GRID_DX` m centred on the spot (x forward, y left, z up, the
mean ground at z = 0), which :mod:`terrainctl.synthetic.walas12_vision` renders into Kinect
depth and RGB.

Shapes (``kind``): ``field`` a Gaussian random field with power spectrum
∝ (1 + (k·corr)²)^-slope (grass, sand, concrete); ``stones`` ellipsoidal stones dropped
on a substrate, the highest wins (grit, pebbles, rocks); ``tiles`` a square grid with joints,
lippage and tilt (rubber, PVC, ceramic, carpet); ``boards`` long planks with gaps (wood).
Every shape adds its random field on top. Looks (``texture``): ``stones`` one colour per
stone (the shape's own stones, else stones drawn for the print alone), ``cells`` one colour
per irregular cell of ``scale_m``, ``fibres`` anisotropic streaks, ``noise`` isotropic blotches.

The paper's complementarity is built into the table: green and black rubber tiles share
one :class:`Shape` object (same geometry) but not their :class:`Look`; pebbles and ceramic
tiles share one :class:`Look` (a pebble-print glaze) but not their :class:`Shape`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

GRID_N = 576  # cells per side of the ground grid
GRID_DX = 0.0005  # m per cell (the grid spans 0.288 m)

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class Shape:
    """Geometry of one terrain (heights in m; see the module docstring for ``kind``)."""

    kind: str  # "field" | "stones" | "tiles" | "boards"
    rms_m: float  # m, RMS height of the random-field component
    corr_m: float  # m, correlation length of the random field
    slope: float  # 1, spectral exponent: PSD ∝ (1 + (k·corr)²)^-slope (larger = smoother)
    loose: bool  # loose material, re-laid between sessions (session-level jitter)
    size_m: float = 0.0  # m, stone diameter / tile side / board width
    size_cv: float = 0.0  # 1, log-std of stone diameter
    aspect: float = 0.0  # 1, stone height / diameter
    cover: float = 0.0  # 1, stones per area relative to one closely packed layer
    gap_m: float = 0.0  # m, joint width between tiles / boards
    gap_depth_m: float = 0.0  # m, joint depth
    tilt_rad: float = 0.0  # rad, std of per-tile / per-board tilt
    step_m: float = 0.0  # m, std of per-tile / per-board height offset (lippage)


@dataclass(frozen=True)
class Look:
    """Colour and texture of one terrain (HSV of the diffuse albedo, sRGB-encoded)."""

    hue_deg: float  # deg 0..360, mean hue of the elements
    sat: float  # 0..1, mean saturation
    val: float  # 0..1, mean value (≈ albedo, encoded)
    hue_sd_deg: float  # deg, element-to-element hue spread
    sat_sd: float  # 1, element-to-element saturation spread
    val_sd: float  # 1, element-to-element value spread
    texture: str  # "stones" | "cells" | "fibres" | "noise"
    scale_m: float  # m, texture element size (stone, cell, fibre width, blotch)
    contrast: float  # 1, relative value noise inside elements
    aniso: float = 1.0  # 1, fibre length / width ("fibres")
    gap_val: float = 0.5  # 1, value of joints / interstices relative to ``val``
    mix_frac: float = 0.0  # 0..1, fraction of elements with the second colour
    mix_hsv: tuple[float, float, float] = (0.0, 0.0, 0.0)  # deg, 1, 1: that colour
    drift: tuple[float, float, float] = (8.0, 0.09, 0.12)  # deg, 1, 1: spot-to-spot std of the
    # whole patch's hue, saturation and relative value (wear, dirt, moisture, dye lot)


@dataclass(frozen=True)
class SurfaceParams:
    """One terrain: geometry, look and how the Kinect's IR projector sees it."""

    shape: Shape
    look: Look
    dropout: float  # 0..1, fraction of missing depth returns under fluorescent light
    gloss: float  # 0..1, specular reflectance (highlights in RGB)


# fmt: off
_RUBBER_SHAPE = Shape("tiles", 0.0004, 0.0015, 1.5, False, size_m=0.5, gap_m=0.002,
                      gap_depth_m=0.004, tilt_rad=0.004, step_m=0.0006)
_PEBBLE_LOOK = Look(32.0, 0.22, 0.60, 10.0, 0.07, 0.12, "stones", 0.02, 0.08, gap_val=0.45,
                    mix_frac=0.25, mix_hsv=(20.0, 0.10, 0.45))
SURFACE: dict[str, SurfaceParams] = {
    "artificial_grass": SurfaceParams(
        Shape("field", 0.0022, 0.0020, 1.5, False),
        Look(100.0, 0.55, 0.45, 10.0, 0.10, 0.15, "fibres", 0.0012, 0.30, aniso=6.0,
             mix_frac=0.10, mix_hsv=(50.0, 0.45, 0.55)), 0.05, 0.05),
    "grit": SurfaceParams(
        Shape("stones", 0.0003, 0.002, 1.5, True, size_m=0.006, size_cv=0.35, aspect=0.45,
              cover=1.6),
        Look(35.0, 0.12, 0.55, 15.0, 0.06, 0.15, "stones", 0.006, 0.08, gap_val=0.4,
             mix_frac=0.2, mix_hsv=(25.0, 0.20, 0.40)), 0.03, 0.0),
    "pebbles": SurfaceParams(
        Shape("stones", 0.0002, 0.002, 1.5, True, size_m=0.02, size_cv=0.30, aspect=0.40,
              cover=1.4), _PEBBLE_LOOK, 0.03, 0.05),
    "sand": SurfaceParams(
        Shape("field", 0.0015, 0.025, 1.2, True),
        Look(34.0, 0.26, 0.66, 4.0, 0.04, 0.04, "noise", 0.0015, 0.06,
             drift=(4.0, 0.08, 0.15)), 0.02, 0.0),
    "green_rubber_tiles": SurfaceParams(
        _RUBBER_SHAPE,
        Look(105.0, 0.50, 0.40, 12.0, 0.08, 0.10, "cells", 0.0025, 0.08, gap_val=0.5), 0.04, 0.02),
    "concrete_ground": SurfaceParams(
        Shape("field", 0.00035, 0.030, 1.5, False),
        Look(40.0, 0.07, 0.58, 20.0, 0.03, 0.06, "noise", 0.004, 0.08), 0.02, 0.0),
    "black_rubber_tiles": SurfaceParams(
        _RUBBER_SHAPE,
        Look(30.0, 0.10, 0.22, 30.0, 0.06, 0.05, "cells", 0.0025, 0.10, gap_val=0.5), 0.04, 0.02),
    "wooden_boards": SurfaceParams(
        Shape("boards", 0.0003, 0.004, 1.5, False, size_m=0.14, gap_m=0.003,
              gap_depth_m=0.003, tilt_rad=0.008, step_m=0.0010),
        Look(30.0, 0.40, 0.55, 5.0, 0.08, 0.10, "fibres", 0.0015, 0.12, aniso=15.0,
             gap_val=0.3), 0.03, 0.10),
    "rocks": SurfaceParams(
        Shape("stones", 0.0008, 0.004, 1.5, True, size_m=0.07, size_cv=0.35, aspect=0.35,
              cover=1.3),
        Look(30.0, 0.10, 0.35, 15.0, 0.06, 0.12, "stones", 0.07, 0.10, gap_val=0.35,
             mix_frac=0.3, mix_hsv=(210.0, 0.06, 0.50)), 0.05, 0.02),
    "pvc_tiles": SurfaceParams(
        Shape("tiles", 0.0002, 0.003, 1.5, False, size_m=0.30, gap_m=0.001,
              gap_depth_m=0.001, tilt_rad=0.003, step_m=0.0003),
        Look(210.0, 0.10, 0.60, 10.0, 0.03, 0.04, "noise", 0.006, 0.04, gap_val=0.7), 0.03, 0.25),
    "ceramic_tiles": SurfaceParams(
        Shape("tiles", 0.0001, 0.003, 1.5, False, size_m=0.30, gap_m=0.003,
              gap_depth_m=0.0015, tilt_rad=0.003, step_m=0.0005), _PEBBLE_LOOK, 0.04, 0.40),
    "carpet_tiles": SurfaceParams(
        Shape("tiles", 0.0006, 0.0015, 1.5, False, size_m=0.5, gap_m=0.001,
              gap_depth_m=0.002, tilt_rad=0.002, step_m=0.0005),
        Look(215.0, 0.08, 0.28, 8.0, 0.04, 0.08, "fibres", 0.0015, 0.20, aniso=3.0), 0.03, 0.0),
}
# fmt: on


@dataclass(frozen=True)
class Surface:
    """One spot's ground on the grid: ``height`` (N, N) m, ``ids`` (N, N) int element index
    (stone or tile; -1 = substrate / none), ``gap`` (N, N) bool joint or interstice mask."""

    height: F64
    ids: NDArray[np.int64]
    gap: NDArray[np.bool_]


def grid_xy() -> tuple[F64, F64]:
    """Ground coordinates (x, y) m of the grid cells, each (N, N), row = y, column = x."""
    c = (np.arange(GRID_N) - (GRID_N - 1) / 2) * GRID_DX
    x, y = np.meshgrid(c, c)
    return x, y


@functools.lru_cache(maxsize=16)
def _amplitude(corr_m: float, slope: float, aniso: float, angle: float = 0.0) -> F64:
    """sqrt(PSD) (N, N) of :func:`random_field` on the FFT grid (read-only)."""
    k = 2 * np.pi * np.fft.fftfreq(GRID_N, GRID_DX)
    kx, ky = np.meshgrid(k, k)
    ku = kx * np.cos(angle) + ky * np.sin(angle)
    kv = -kx * np.sin(angle) + ky * np.cos(angle)
    psd = (1.0 + (ku * corr_m * aniso) ** 2 + (kv * corr_m) ** 2) ** (-slope)
    out: F64 = np.sqrt(psd)
    out.flags.writeable = False
    return out


def random_field(
    rng: np.random.Generator, corr_m: float, slope: float, aniso: float = 1.0, angle: float = 0.0
) -> F64:
    """Zero-mean, unit-RMS Gaussian field (N, N), PSD ∝ (1 + (k·corr)²)^-slope; ``aniso``
    stretches the correlation length along direction ``angle`` (rad)."""
    # the filters of angle 0 (all but the fibres') are few per terrain: kept, not recomputed
    if angle == 0.0:
        amplitude = _amplitude(corr_m, slope, aniso)
    else:
        amplitude = _amplitude.__wrapped__(corr_m, slope, aniso, angle)
    white = rng.standard_normal((GRID_N, GRID_N))
    field = np.real(np.fft.ifft2(np.fft.fft2(white) * amplitude))
    field -= field.mean()
    sd = float(field.std())
    return field / sd if sd > 0 else field


def stones(
    rng: np.random.Generator, size_m: float, size_cv: float, aspect: float, cover: float
) -> tuple[F64, NDArray[np.int64]]:
    """Ellipsoidal stones dropped at random: (height (N, N) m, stone index (N, N), -1 = none).

    Diameters are lognormal about ``size_m``; plan axis ratio 0.6-1, random orientation;
    each stone sits 0-50 % embedded in a substrate half a stone height below z = 0.
    """
    half = GRID_N * GRID_DX / 2 + size_m
    count = rng.poisson(cover * (2 * half) ** 2 / (np.pi / 4 * size_m**2))
    centre = rng.uniform(-half, half, (count, 2))
    diam = size_m * np.exp(rng.normal(-0.5 * size_cv**2, size_cv, count))
    ratio, theta = rng.uniform(0.6, 1.0, count), rng.uniform(0.0, np.pi, count)
    tall = aspect * diam * rng.uniform(0.8, 1.2, count)
    base = -rng.uniform(0.0, 0.5, count) * tall
    height = np.full((GRID_N, GRID_N), -0.5 * aspect * size_m)
    ids = np.full((GRID_N, GRID_N), -1, dtype=np.int64)
    origin = (GRID_N - 1) / 2
    # every stone's window of cells, [lo, hi) per axis, as Python ints (cheap in the loop)
    lows = np.floor((centre - diam[:, None] / 2) / GRID_DX + origin).astype(int).clip(0, GRID_N)
    highs = np.ceil((centre + diam[:, None] / 2) / GRID_DX + origin + 1).astype(int)
    highs = highs.clip(0, GRID_N)
    for i, (lo, hi) in enumerate(zip(lows.tolist(), highs.tolist(), strict=True)):
        a = diam[i] / 2
        if hi[0] <= lo[0] or hi[1] <= lo[1]:
            continue
        xs = (np.arange(lo[0], hi[0]) - origin) * GRID_DX - centre[i, 0]
        ys = (np.arange(lo[1], hi[1]) - origin) * GRID_DX - centre[i, 1]
        dx, dy = xs[None, :], ys[:, None]
        c, s = np.cos(theta[i]), np.sin(theta[i])
        r2 = ((c * dx + s * dy) / a) ** 2 + ((c * dy - s * dx) / (a * ratio[i])) ** 2
        cap = base[i] + tall[i] * np.sqrt(np.maximum(1.0 - r2, 0.0))
        win = (slice(lo[1], hi[1]), slice(lo[0], hi[0]))
        top = (r2 < 1.0) & (cap > height[win])
        height[win] = np.where(top, cap, height[win])
        ids[win] = np.where(top, i, ids[win])
    return height, ids


def tiles(rng: np.random.Generator, shape: Shape) -> Surface:
    """Tiles (square grid) or boards (planks 1 m long, staggered) at a random orientation and
    offset (a random place on the sample), with per-element tilt and lippage and joints."""
    x, y = grid_xy()
    angle = rng.uniform(0.0, np.pi)
    size = shape.size_m
    u = x * np.cos(angle) + y * np.sin(angle) + rng.uniform(0.0, size)
    v = -x * np.sin(angle) + y * np.cos(angle) + rng.uniform(0.0, 1.0)
    iu = np.floor(u / size).astype(np.int64)
    length = size if shape.kind == "tiles" else 1.0
    if shape.kind == "boards":  # each row of planks has its own joint offset
        stagger = rng.uniform(0.0, length, int(iu.max() - iu.min()) + 1)
        v = v + stagger[iu - iu.min()]
    iv = np.floor(v / length).astype(np.int64)
    key = (iu - iu.min()) * (int(iv.max() - iv.min()) + 1) + (iv - iv.min())
    uniq, ids = np.unique(key, return_inverse=True)
    ids = ids.reshape(key.shape)
    n = len(uniq)
    fu, fv = u - iu * size - size / 2, v - iv * length - length / 2
    step = rng.normal(0.0, shape.step_m, n)
    tu, tv = rng.normal(0.0, shape.tilt_rad, n), rng.normal(0.0, shape.tilt_rad, n)
    height = step[ids] + np.tan(tu[ids]) * fu + np.tan(tv[ids]) * fv
    edge = np.minimum(size / 2 - np.abs(fu), length / 2 - np.abs(fv))  # m to the nearest joint
    gap = edge < shape.gap_m / 2
    bevel = np.clip(1.0 - (edge - shape.gap_m / 2) / 0.001, 0.0, 1.0)  # 1 mm rounded edge
    height = np.where(gap, -shape.gap_depth_m, height - 0.3 * shape.gap_depth_m * bevel**2)
    return Surface(height, ids.astype(np.int64), gap)


def surface(p: SurfaceParams, rng: np.random.Generator, jitter: float = 1.0) -> Surface:
    """One spot's ground (heights re-centred to zero mean); ``jitter`` scales loose
    material's roughness (the session's re-laying of grit, sand, pebbles, rocks)."""
    sh = p.shape
    scale = jitter if sh.loose else 1.0
    if sh.kind == "stones":
        h, ids = stones(rng, sh.size_m, sh.size_cv, sh.aspect, sh.cover * scale)
        surf = Surface(h * scale, ids, ids < 0)
    elif sh.kind in ("tiles", "boards"):
        surf = tiles(rng, sh)
    else:
        n = (GRID_N, GRID_N)
        surf = Surface(np.zeros(n), np.full(n, -1, dtype=np.int64), np.zeros(n, dtype=bool))
    h = surf.height + sh.rms_m * scale * random_field(rng, sh.corr_m, sh.slope)
    return Surface(h - h.mean(), surf.ids, surf.gap)


def hsv_to_rgb(h_deg: F64, s: F64, v: F64) -> F64:
    """HSV (hue deg, saturation and value 0..1), each (N, N), → RGB (N, N, 3) in 0..1."""
    import cv2

    hsv = np.stack([np.mod(h_deg, 360.0), s, v], axis=-1).astype(np.float32)
    return np.asarray(cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB), dtype=np.float64)


def srgb_to_linear(c: F64) -> F64:
    """sRGB-encoded 0..1 → linear light 0..1 (IEC 61966-2-1)."""
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def albedo(p: SurfaceParams, surf: Surface, rng: np.random.Generator) -> F64:
    """Linear-light diffuse albedo (N, N, 3) of one spot's ground."""
    lk, n = p.look, (GRID_N, GRID_N)
    ids, gap = surf.ids, surf.gap
    if lk.texture == "stones" and p.shape.kind != "stones":  # a print of stones on a flat face
        ids = stones(rng, lk.scale_m, 0.3, 0.4, 1.4)[1]
        gap = gap | (ids < 0)
    elif lk.texture == "cells":
        x, y = grid_xy()
        warp = [0.6 * lk.scale_m * random_field(rng, lk.scale_m, 2.0) for _ in range(2)]
        cu = np.floor((x + warp[0]) / lk.scale_m).astype(np.int64)
        cv = np.floor((y + warp[1]) / lk.scale_m).astype(np.int64)
        ids = np.unique((cu - cu.min()) * (cv.max() - cv.min() + 1) + cv - cv.min(),
                        return_inverse=True)[1].reshape(n)  # fmt: skip
    m = int(ids.max()) + 2  # element colours; index -1 (substrate) → the last entry
    d_hue, d_sat, d_val = rng.normal(0.0, 1.0, 3) * lk.drift
    hue = lk.hue_deg + d_hue + rng.normal(0.0, lk.hue_sd_deg, m)
    sat = lk.sat + d_sat + rng.normal(0.0, lk.sat_sd, m)
    val = lk.val * (1 + d_val) * (1 + rng.normal(0.0, lk.val_sd, m))
    mixed = rng.random(m) < lk.mix_frac
    hue, sat = np.where(mixed, lk.mix_hsv[0], hue), np.where(mixed, lk.mix_hsv[1], sat)
    val = np.where(mixed, lk.mix_hsv[2] * (1 + rng.normal(0.0, lk.val_sd, m)), val)
    hh, ss, vv = hue[ids], sat[ids], val[ids]
    if lk.texture == "fibres":  # streaks: hue / saturation / value vary along each fibre
        angle = rng.uniform(0.0, np.pi)
        if p.shape.kind == "boards":  # wood grain runs along the boards
            angle = 0.0
        f = [random_field(rng, lk.scale_m, 1.5, lk.aniso, angle) for _ in range(3)]
        hh = hh + lk.hue_sd_deg * f[0]
        ss = ss + lk.sat_sd * f[1]
        vv = vv * (1 + lk.contrast * f[2])
        if lk.mix_frac > 0:  # thatch / dry blades
            dry = f[0] > np.quantile(f[0], 1 - lk.mix_frac)
            hh, ss = np.where(dry, lk.mix_hsv[0], hh), np.where(dry, lk.mix_hsv[1], ss)
    else:
        vv = vv * (1 + lk.contrast * random_field(rng, lk.scale_m / 4, 1.5))
    if lk.texture == "noise":  # isotropic blotches
        hh = hh + lk.hue_sd_deg * random_field(rng, lk.scale_m, 1.5)
        ss = ss + lk.sat_sd * random_field(rng, lk.scale_m, 1.5)
        vv = vv * (1 + lk.val_sd * random_field(rng, 4 * lk.scale_m, 1.5))
    vv = np.where(gap, vv * lk.gap_val, vv)
    rgb = hsv_to_rgb(hh, np.clip(ss, 0.0, 1.0), np.clip(vv, 0.0, 1.0))
    return srgb_to_linear(rgb)


__all__ = ["GRID_DX", "GRID_N", "SURFACE", "Look", "Shape", "Surface", "SurfaceParams",
           "albedo", "surface"]  # fmt: skip
