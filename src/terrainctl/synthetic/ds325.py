"""A SoftKinetic DepthSense DS325-like time-of-flight camera looking at a simple world.

Pure numpy (and scipy for the Gaussian of random fields). Four parts:

1. Optics: :func:`intrinsics` (320×240, 74°×58° FOV, pinhole, optionally binned) and
   :func:`camera_rotation` (the mount: optical axis 60° from the ground normal, plus the
   robot's pitch / roll / yaw).
2. Geometry: a :class:`World` of axis-aligned solid boxes (floors, stair steps, boxes,
   benches, walls) plus an optional :class:`Heightfield` (uneven ground; built with
   :func:`smooth_noise`) and floor tiles (:func:`tile_texture`); :func:`cast`
   returns, per ray, the range to the first surface, the cosine of the incidence angle and
   the surface's infrared albedo.
3. The sensor (:func:`measure`): the modulated amplitude a pixel receives — the DS325
   "confidence" map — falls as albedo · cos(incidence) / range² and with the LED's
   cos³ illumination cone, and is cut outside the nominal 0.15–1 m working range (near:
   saturation, far: a soft roll-off); log-normal speckle and read noise on top. Depth noise is
   inversely proportional to the amplitude (phase noise); pixels under a confidence floor read
   0 (invalid); valid pixels of low confidence sometimes read a random range (garbage); pixels
   that straddle a depth edge mix both ranges at a reduced amplitude ("flying pixels").
   Daylight IR (``ambient``, 0-1) raises the depth noise and the garbage, and saturates a
   few random pixels (depth 0, low confidence).
4. :func:`render`: a sequence of camera :class:`Poses` → depth and confidence frames.

Frames: world x forward, y left, z up (metres). Camera optical frame x right, y down, z along
the optical axis. Depth images hold z-depth (along the optical axis) in mm, ``uint16``,
0 = invalid, like the DS325's 16-bit depth map; confidence is the ``uint16`` amplitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import fourier_gaussian

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]
Floats = NDArray[np.floating[Any]]

WIDTH, HEIGHT = 320, 240  # pixels (QVGA depth)
HFOV_DEG, VFOV_DEG = 74.0, 58.0  # nominal field of view (seed 002, Table 1)
RATE_HZ = 30.0  # frames per second
TILT_DEG = 60.0  # optical axis from the ground normal (seed 002, §3)
T_MAX = 2.0  # m: rays that hit nothing nearer read as "no return" (amplitude ~0 there)


@dataclass(frozen=True)
class SensorParams:
    """The DS325 signal model; amplitudes are in confidence counts (uint16)."""

    gain: float = 100.0  # counts · m²: amplitude of a white (albedo 1) frontal surface at 1 m
    led_power: float = 3.0  # exponent of the cos^n illumination cone
    near_m: float = 0.15  # nominal working range: below it the pixel saturates
    far_m: float = 1.0  # nominal working range: beyond it the amplitude rolls off ...
    far_rolloff_m: float = 0.12  # ... as exp(-(r - far_m) / far_rolloff_m)
    saturated_conf: float = 15.0  # counts reported for saturated (too near) pixels
    read_noise: float = 3.0  # counts: std of the additive amplitude noise
    speckle: float = 0.35  # std of the log-normal per-pixel amplitude speckle
    conf_floor: float = 18.0  # counts: below it the depth reads 0 (invalid)
    noise_mm_at_100: float = 15.0  # mm: depth noise std at an amplitude of 100 counts
    max_noise_mm: float = 400.0  # mm: cap of the depth noise std
    garbage_conf: float = 40.0  # counts: below it a valid pixel may read a random range ...
    garbage_prob: float = 0.3  # ... with this chance at the floor (linear to 0 at garbage_conf)
    garbage_m: tuple[float, float] = (0.15, 1.5)  # ... drawn uniformly from this span
    ambient: float = 0.0  # daylight IR, 0-1: noise × (1 + 2a), garbage × (0.2 + 1.6a), and ...
    dropout: float = 0.003  # ... a share dropout · a of saturated pixels (depth 0, conf low)
    edge_m: float = 0.04  # m: a z step larger than this between neighbours is a depth edge
    flying_fraction: float = 0.6  # share of edge pixels that mix both ranges


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels (pixel centres at integer coordinates)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def k(self) -> F64:
        """The 3×3 camera matrix, row-major (9,) — CameraInfo's ``k``."""
        return np.array([self.fx, 0, self.cx, 0, self.fy, self.cy, 0, 0, 1], dtype=np.float64)


def intrinsics(binning: int = 1) -> Intrinsics:
    """DS325-like intrinsics for a 320×240 sensor read out with ``binning``×``binning`` bins."""
    width, height = WIDTH // binning, HEIGHT // binning
    fx = (width / 2) / math.tan(math.radians(HFOV_DEG / 2))
    fy = (height / 2) / math.tan(math.radians(VFOV_DEG / 2))
    return Intrinsics(width, height, fx, fy, (width - 1) / 2, (height - 1) / 2)


def camera_rays(intr: Intrinsics) -> F64:
    """Unit ray directions in the optical frame, (H, W, 3)."""
    u = (np.arange(intr.width) - intr.cx) / intr.fx
    v = (np.arange(intr.height) - intr.cy) / intr.fy
    uu, vv = np.meshgrid(u, v)
    rays = np.stack([uu, vv, np.ones_like(uu)], axis=-1)
    out: F64 = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    return out


def camera_rotation(pitch: float, roll: float, yaw: float, tilt_deg: float = TILT_DEG) -> F64:
    """Optical frame → world, (3, 3); robot ``pitch`` (nose up +), ``roll``, ``yaw`` in rad.

    With zero body angles the optical axis points forward and down, ``tilt_deg`` from the
    ground normal (−z), and image x points to the robot's right (−y).
    """
    tilt = math.radians(tilt_deg)
    z_cam = np.array([math.sin(tilt), 0.0, -math.cos(tilt)])
    x_cam = np.array([0.0, -1.0, 0.0])
    mount = np.stack([x_cam, np.cross(z_cam, x_cam), z_cam], axis=1)
    cp, sp = math.cos(-pitch), math.sin(-pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    cy, sy = math.cos(yaw), math.sin(yaw)
    r_pitch = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    r_roll = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    r_yaw = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    out: F64 = r_yaw @ r_pitch @ r_roll @ mount
    return out


@dataclass(frozen=True)
class Heightfield:
    """Ground height z(x, y) on a regular grid (nearest-cell lookup; the edge cells extend it).

    ``z`` and ``albedo`` are (ny, nx); cell (i, j) covers x0 + j·cell .. x0 + (j+1)·cell.
    """

    z: F32
    albedo: F32
    x0: float
    y0: float
    cell: float
    zmin: float = field(init=False)
    zmax: float = field(init=False)
    grad: tuple[F32, F32] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "zmin", float(self.z.min()))
        object.__setattr__(self, "zmax", float(self.z.max()))
        gy, gx = np.gradient(self.z.astype(np.float64), self.cell)
        object.__setattr__(self, "grad", (gx.astype(np.float32), gy.astype(np.float32)))

    def index(self, x: F64, y: F64) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
        """Flat cell index of points (clipped) and whether they lie on the grid."""
        ny, nx = self.z.shape
        j = np.floor((x - self.x0) / self.cell).astype(np.intp)
        i = np.floor((y - self.y0) / self.cell).astype(np.intp)
        inside = (j >= 0) & (j < nx) & (i >= 0) & (i < ny)
        return np.clip(i, 0, ny - 1) * nx + np.clip(j, 0, nx - 1), inside


def smooth_noise(rng: np.random.Generator, shape: tuple[int, int], sigma_cells: float) -> F64:
    """Periodic white noise smoothed by a Gaussian of ``sigma_cells``, scaled to unit std."""
    f = fourier_gaussian(np.fft.rfft2(rng.normal(0.0, 1.0, shape)), sigma_cells, n=shape[1])
    z: F64 = np.fft.irfft2(f, s=shape)
    return z / max(float(z.std()), 1e-12)


def tile_texture(rng: np.random.Generator, tile_m: float, contrast: float) -> Heightfield:
    """Albedo factors of square floor tiles (normal, std ``contrast``), 1 cm grid over
    x -1.5..4.5 m, y -2.5..2.5 m (use it as a :class:`World` ``texture``)."""
    jj, ii = np.meshgrid(np.arange(600), np.arange(500))
    per_tile = rng.normal(0.0, 1.0, (int(6 / tile_m) + 2, int(5 / tile_m) + 2))
    scale = (
        1.0
        + contrast * per_tile[(jj * 0.01 / tile_m).astype(int), (ii * 0.01 / tile_m).astype(int)]
    )
    grid = np.clip(scale, 0.3, 1.7).astype(np.float32)
    return Heightfield(np.zeros_like(grid), grid, -1.5, -2.5, 0.01)


@dataclass(frozen=True)
class World:
    """Solid boxes ``lo``/``hi`` (N, 3) m with albedo (N,), plus an optional heightfield.

    A box with ``textured[k]`` takes its albedo from ``texture`` (a heightfield-shaped albedo
    grid, e.g. floor tiles) times ``albedo[k]``.
    """

    lo: F64
    hi: F64
    albedo: F64
    textured: NDArray[np.bool_]
    ground: Heightfield | None = None
    texture: Heightfield | None = None


def _cast_boxes(world: World, origin: F64, d: F32) -> tuple[F32, F32, NDArray[np.intp]]:
    """Per ray (P, 3): range to the nearest box (inf if none), |cos incidence|, box index.

    Slab test, one box at a time on contiguous per-axis arrays; boxes whose nearest point is
    beyond :data:`T_MAX` are skipped.
    """
    p = len(d)
    inv = [np.float32(1.0) / np.where(np.abs(d[:, a]) < 1e-9, np.float32(1e-9), d[:, a])
           for a in range(3)]  # fmt: skip
    best = np.full(p, np.inf, np.float32)
    cos = np.zeros(p, np.float32)
    which = np.zeros(p, np.intp)
    gap = np.maximum(np.maximum(world.lo - origin, origin - world.hi), 0.0)
    for k in np.flatnonzero(np.linalg.norm(gap, axis=1) < T_MAX):
        t_in = np.full(p, -np.inf, np.float32)
        t_out = np.full(p, np.inf, np.float32)
        axis = np.zeros(p, np.int8)
        for a in range(3):
            t1 = (np.float32(world.lo[k, a] - origin[a])) * inv[a]
            t2 = (np.float32(world.hi[k, a] - origin[a])) * inv[a]
            near = np.minimum(t1, t2)
            larger = near > t_in
            axis[larger] = a
            np.maximum(t_in, near, out=t_in)
            np.minimum(t_out, np.maximum(t1, t2), out=t_out)
        closer = (t_out >= t_in) & (t_in > 1e-6) & (t_in < best)
        best[closer] = t_in[closer]
        rows = np.flatnonzero(closer)
        cos[rows] = np.abs(d[rows, axis[rows]])
        which[rows] = k
    return best, cos, which


def _cast_ground(hf: Heightfield, origin: F64, d: F32, t_far: F32, samples: int) -> tuple[F32, F32]:
    """First crossing of rays with the heightfield before ``t_far``: (range or inf, |cos|).

    ``samples`` steps between where a ray enters and leaves the heightfield's z range, then
    bisection on the first step that ends below the ground.
    """
    f32 = np.float32
    dz = np.where(np.abs(d[:, 2]) < 1e-6, f32(-1e-6), d[:, 2])
    t_a = np.clip((f32(hf.zmax + 1e-3 - origin[2])) / dz, 0.0, None)
    t_b = (f32(hf.zmin - 1e-3 - origin[2])) / dz
    t_b = np.where(t_b > 0, t_b, f32(T_MAX))
    if origin[2] < hf.zmax:
        t_a[:] = 0.0
    t_b = np.minimum(t_b, t_far)
    frac = np.linspace(0.0, 1.0, samples, dtype=f32)
    ny, nx = hf.z.shape
    flat = hf.z.ravel()
    ox, oy = f32((origin[0] - hf.x0) / hf.cell), f32((origin[1] - hf.y0) / hf.cell)
    ux, uy = d[:, 0] / f32(hf.cell), d[:, 1] / f32(hf.cell)

    def ground(t: Floats) -> tuple[Floats, NDArray[np.intp]]:
        j = np.clip((ox + t * ux[..., None] if t.ndim > 1 else ox + t * ux), 0, nx - 1)
        i = np.clip((oy + t * uy[..., None] if t.ndim > 1 else oy + t * uy), 0, ny - 1)
        idx = i.astype(np.intp) * nx + j.astype(np.intp)
        return flat[idx], idx

    ts = t_a[:, None] + (t_b - t_a)[:, None] * frac[None, :]  # (P, K)
    g, _ = ground(ts)
    below = f32(origin[2]) + ts * d[:, 2:3] <= g
    below[:, 0] = False
    first = np.argmax(below, axis=1)
    found = below[np.arange(len(d)), first] & (t_b > t_a)
    rows = np.arange(len(d))
    lo = ts[rows, np.maximum(first - 1, 0)]
    hi = ts[rows, first]
    for _ in range(6):
        mid = f32(0.5) * (lo + hi)
        gm, _ = ground(mid)
        under = f32(origin[2]) + mid * d[:, 2] <= gm
        hi = np.where(under, mid, hi)
        lo = np.where(under, lo, mid)
    _, i = ground(hi)
    gx, gy = hf.grad[0].ravel()[i], hf.grad[1].ravel()[i]
    cos = np.abs(-gx * d[:, 0] - gy * d[:, 1] + d[:, 2]) / np.sqrt(gx * gx + gy * gy + 1.0)
    return np.where(found, hi, f32(np.inf)), cos.astype(f32)


def cast(
    world: World, origin: F64, rays_world: F64, samples: int = 32
) -> tuple[Floats, Floats, Floats]:
    """Range (m, inf = no return), |cos incidence| and albedo per ray; rays (..., 3) unit."""
    shape = rays_world.shape[:-1]
    d = np.ascontiguousarray(rays_world.reshape(-1, 3), dtype=np.float32)
    t, cos, kk = _cast_boxes(world, origin, d)
    albedo = world.albedo[kk]
    if world.texture is not None and world.textured.any():
        tex = world.texture
        pts = origin + np.where(np.isfinite(t), t, 0.0)[:, None] * d
        i, inside = tex.index(pts[:, 0], pts[:, 1])
        scale = np.where(inside, tex.albedo.ravel()[i], 1.0)
        albedo = np.where(world.textured[kk], albedo * scale, albedo)
    if world.ground is not None:
        hf = world.ground
        tg, cg = _cast_ground(hf, origin, d, np.minimum(t, np.float32(T_MAX)), samples)
        nearer = tg < t
        pts = origin + np.where(nearer, tg, 0.0)[:, None] * d
        i, _ = hf.index(pts[:, 0], pts[:, 1])
        t = np.where(nearer, tg, t)
        cos = np.where(nearer, cg, cos)
        albedo = np.where(nearer, hf.albedo.ravel()[i], albedo)
    t = np.where(t <= T_MAX, t, np.inf)
    return t.reshape(shape), cos.reshape(shape), albedo.reshape(shape)


def measure(
    rng: np.random.Generator,
    t: Floats,
    cos: Floats,
    albedo: Floats,
    rays_cam: F64,
    sensor: SensorParams | None = None,
) -> tuple[NDArray[np.uint16], NDArray[np.uint16]]:
    """One DS325 frame from the true range ``t`` (H, W) m (inf: no return), the incidence
    cosine and albedo of the surface hit, and the optical-frame rays (H, W, 3).

    Returns (depth mm, confidence counts), both (H, W) uint16; depth 0 = invalid.
    """
    s = sensor or SensorParams()
    axial = rays_cam[..., 2]
    hit = np.isfinite(t)
    r = np.where(hit, t, T_MAX)
    z = r * axial
    mixed = np.zeros(z.shape, dtype=bool)  # flying pixels: an edge pixel sees both surfaces
    z_mix = z.copy()
    for axis in (0, 1):
        nb = np.roll(z, -1, axis=axis)
        edge = np.abs(nb - z) > s.edge_m
        edge[(slice(-1, None), slice(None)) if axis == 0 else (slice(None), slice(-1, None))] = (
            False
        )
        pick = edge & ~mixed & (rng.random(z.shape) < s.flying_fraction)
        alpha = rng.uniform(0.2, 0.8, z.shape)
        z_mix = np.where(pick, z + alpha * (nb - z), z_mix)
        mixed |= pick
    amp = s.gain * albedo * cos * axial**s.led_power / np.maximum(r, 1e-3) ** 2
    amp = amp * np.exp(-np.clip(r - s.far_m, 0.0, None) / s.far_rolloff_m)
    amp = np.where(hit, amp, 0.0) * np.where(mixed, rng.uniform(0.15, 0.5, z.shape), 1.0)
    amp = np.where(hit & (r < s.near_m), s.saturated_conf, amp)
    amp = amp * np.exp(rng.normal(0.0, s.speckle, z.shape))
    conf = np.clip(amp + rng.normal(0.0, s.read_noise, z.shape), 0.0, 65535.0)
    noise = s.noise_mm_at_100 * (1 + 2 * s.ambient)
    sigma_mm = np.minimum(noise * 100.0 / np.maximum(conf, 1.0), s.max_noise_mm)
    depth_mm = z_mix * 1000.0 + rng.normal(0.0, 1.0, z.shape) * sigma_mm * axial
    low = np.clip((s.garbage_conf - conf) / (s.garbage_conf - s.conf_floor), 0.0, 1.0)
    junk = rng.random(z.shape) < s.garbage_prob * (0.2 + 1.6 * s.ambient) * low
    depth_mm = np.where(junk, rng.uniform(*s.garbage_m, z.shape) * 1000.0 * axial, depth_mm)
    drop = rng.random(z.shape) < s.dropout * s.ambient
    conf = np.where(drop, rng.uniform(0.0, s.conf_floor, z.shape), conf)
    valid = hit & (conf >= s.conf_floor) & (r >= s.near_m) & ~drop
    depth = np.where(valid, np.clip(np.rint(depth_mm), 0, 65535), 0).astype(np.uint16)
    return depth, np.rint(conf).astype(np.uint16)


@dataclass(frozen=True)
class Poses:
    """Camera poses per frame: optical centre (n, 3) m; body pitch, roll, yaw (n,) rad."""

    pos: F64
    pitch: F64
    roll: F64
    yaw: F64


def render(
    world: World, poses: Poses, frames: NDArray[np.intp], key: list[int], binning: int = 1,
    sensor: SensorParams | None = None,
) -> tuple[NDArray[np.uint16], NDArray[np.uint16]]:  # fmt: skip
    """Depth (n, H, W) mm and confidence (n, H, W) counts of ``world`` from ``poses[frames]``.

    Frame i's noise comes from ``default_rng([*key, 2, i])``: any subset of a sequence's
    frames renders exactly as in the whole sequence.
    """
    intr = intrinsics(binning)
    rays = camera_rays(intr)
    depth = np.zeros((len(frames), intr.height, intr.width), np.uint16)
    conf = np.zeros_like(depth)
    for k, i in enumerate(frames):
        rot = camera_rotation(poses.pitch[i], poses.roll[i], poses.yaw[i])
        t, cos, albedo = cast(world, poses.pos[i], rays @ rot.T)
        rng = np.random.default_rng([*key, 2, int(i)])
        depth[k], conf[k] = measure(rng, t, cos, albedo, rays, sensor)
    return depth, conf
