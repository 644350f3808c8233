"""Kinect depth and RGB of preset ``walas12`` (seed 000 §3.1 and §3.3: Microsoft Kinect).

A session = the Kinect carried around one terrain sample under one light (``daylight``
through side windows or ``fluorescent`` tubes), taking a snapshot of a fresh spot every
:data:`SPOT_PERIOD_NS`. For each spot the ground is drawn from the terrain's
:class:`~terrainctl.synthetic.walas12_surface.SurfaceParams` and seen from about 40 cm, the
camera tilted down (Fig. 3): height N(0.40, 0.015) m, optical axis N(45°, 3°) below the
horizon, roll N(0, 1.5°), so the spot centre on the optical axis is ~0.57 m away.

Depth (``/kinect/points``, frame ``kinect_depth``: x right, y down, z forward, m): rays of the
640×480, f = 525 px camera hit the height map; the IR projector :data:`BASELINE_M` to the
side casts shadows (no return); the depth becomes disparity BF / z (BF = baseline × IR
focal), low-passed by the correlation window (Gaussian, :data:`WINDOW_PX`), disturbed by
spatially correlated noise of :data:`SIGMA_DISP_PX` (so the depth noise grows with z²) and
quantised to 1/8 px; grazing rays, out-of-range depths and IR-dropout blobs (more in
daylight: sunlight washes out the speckle) are missing (NaN points). Only pixels whose ground
point lies within ±:data:`CROP_HALF_M` of the spot (a square aligned with the camera's
heading) are kept, full density, in row-major pixel order.

RGB (``/kinect/rgb``, ``rgb8``, :data:`RGB_H` × :data:`RGB_W`): the centre crop of the
Kinect's 640×480 colour image at native resolution (registered to the depth camera), so it
covers the same spot; ``/kinect/camera_info`` (one per session) gives its intrinsics
(fx = fy = 525, principal point at the crop centre). Light: ambient + directional (window
sun / overhead tubes) with colour temperatures from Planck's law, cast shadows, ambient
occlusion, specular gloss; the camera's auto exposure and white balance only partly undo the
light (:data:`AE_STRENGTH`, :data:`AWB_STRENGTH`), plus shot / read noise.

Randomness: ``numpy.random.default_rng([seed, terrain index, session, spot, SALT])`` per spot
and ``[seed, terrain index, session, SALT]`` for the session's light and loose-material
state. Pure numpy (+ cv2 blurs); no file I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from terrainctl.core.terrains import TERRAINS
from terrainctl.synthetic.streams import Stream, stamps
from terrainctl.synthetic.walas12_surface import (
    GRID_DX,
    GRID_N,
    SURFACE,
    SurfaceParams,
    albedo,
    surface,
)

TOPIC_POINTS, TOPIC_RGB, TOPIC_INFO = "/kinect/points", "/kinect/rgb", "/kinect/camera_info"
FRAME = "kinect_depth"
SALT = 0x715A  # vision streams of the rng seed sequence
LIGHTS = ("daylight", "fluorescent")
SPOT_PERIOD_NS = 500_000_000  # one snapshot every 0.5 s

FOCAL_PX = 525.0  # px, fx = fy of the (registered) 640×480 Kinect image
CX, CY = 319.5, 239.5  # px, principal point of the full image
SENSOR_W, SENSOR_H = 640, 480
BASELINE_M = 0.075  # m, IR projector to IR camera
BF = BASELINE_M * 580.0  # m·px, baseline × IR camera focal length: disparity = BF / z
SIGMA_DISP_PX = 0.10  # px, disparity noise (σ_z = 0.10 z² / 43.5 m: 0.75 mm at 0.57 m)
DISP_STEP_PX = 1.0 / 8.0  # px, disparity quantum (Kinect's 1/8-px sub-pixel steps)
WINDOW_PX = 1.5  # px, Gaussian σ of the stereo correlation window (lateral smoothing)
NOISE_CORR_PX = 0.8  # px, Gaussian σ of the noise's spatial correlation
RANGE_M = (0.45, 4.0)  # m, valid depth range
GRAZING_COS = 0.15  # no return below this cosine between ray and surface normal
DAYLIGHT_DROPOUT = 2.0  # × the terrain's dropout fraction under daylight
CROP_HALF_M = 0.065  # m, half side of the kept ground square around the spot
RGB_W, RGB_H = 160, 120  # px, centre crop of the colour image
AE_STRENGTH = 0.7  # 0..1, how fully auto exposure normalises the scene brightness
AWB_STRENGTH = 0.7  # 0..1, how fully auto white balance cancels the light's colour
SHOT, READ = 0.0015, 0.004  # shot-noise gain and read-noise σ (linear, full scale 1)

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class Pose:
    """Camera above the spot: ``height_m`` above the mean ground, optical axis ``tilt_rad``
    below the horizon (π/2 = straight down), ``roll_rad`` about the axis."""

    height_m: float
    tilt_rad: float
    roll_rad: float = 0.0

    def frame(self) -> tuple[F64, F64]:
        """(camera centre (3,) m, rotation (3, 3) whose columns are the camera x, y, z axes)
        in the ground frame (x forward, y left, z up, spot at the origin)."""
        c, s = np.cos(self.tilt_rad), np.sin(self.tilt_rad)
        axis = np.array([c, 0.0, -s])
        right = np.array([0.0, -1.0, 0.0])
        down = np.cross(axis, right)
        right = right * np.cos(self.roll_rad) + down * np.sin(self.roll_rad)
        down = np.cross(axis, right)
        return -self.height_m / s * axis, np.stack([right, down, axis], axis=1)


@dataclass(frozen=True)
class Light:
    """Irradiance on the ground, linear RGB: ``ambient`` (3,), ``direct`` (3,) from unit
    ``direction`` (3,) toward the source, and the ``white`` (3,) the camera balances for."""

    ambient: F64
    direct: F64
    direction: F64
    white: F64


def sample(grid: F64, x: F64, y: F64) -> F64:
    """Bilinear samples of a ground-grid array (N, N, ...) at ground points x, y (...) m."""
    o = (GRID_N - 1) / 2
    gx = np.clip(x / GRID_DX + o, 0.0, GRID_N - 1.001).ravel()
    gy = np.clip(y / GRID_DX + o, 0.0, GRID_N - 1.001).ravel()
    ix, iy = gx.astype(np.int64), gy.astype(np.int64)
    fx, fy = gx - ix, gy - iy
    i = iy * GRID_N + ix
    w = [(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy]
    offsets = (0, 1, GRID_N, GRID_N + 1)
    if grid.ndim == 2:  # one channel: 1-D gathers (the same products and sum, faster)
        flat = grid.ravel()
        out = sum(flat.take(i + d) * wk for d, wk in zip(offsets, w, strict=True))
    else:
        rows = grid.reshape(GRID_N * GRID_N, -1)
        out = sum(rows.take(i + d, axis=0) * wk[:, None] for d, wk in zip(offsets, w, strict=True))
    return np.asarray(out, dtype=np.float64).reshape(*x.shape, *grid.shape[2:])


_TILE = 8  # cells per side of the tiles whose maxima bound the ground (GRID_N = 72 tiles)
_SLACK = 1e-9  # m, far above the round-off of a bilinear sample (~1e-17 m)


def _tile_maxima(h: F64) -> F64:
    """(GRID_N / _TILE,) ** 2 upper bounds of ``h``: tile t's bound covers its cells and the
    next tile's, so every cell a bilinear sample in tile t reads (t·8 .. t·8 + 8)."""
    n = GRID_N // _TILE
    m = h.reshape(n, _TILE, n, _TILE).max(axis=(1, 3))
    m[:-1] = np.maximum(m[:-1], m[1:])
    m[:, :-1] = np.maximum(m[:, :-1], m[:, 1:])
    return np.asarray(m, dtype=np.float64)


def _ceiling(tops: F64, x: F64, y: F64) -> F64:
    """An upper bound of ``sample(h, x, y)`` (``tops`` = ``_tile_maxima(h)``), same shape as x."""
    o = (GRID_N - 1) / 2
    ix = np.clip(x / GRID_DX + o, 0.0, GRID_N - 1.001).astype(np.int64) // _TILE
    iy = np.clip(y / GRID_DX + o, 0.0, GRID_N - 1.001).astype(np.int64) // _TILE
    bound: F64 = tops[iy, ix]
    return bound


def first_hit(h: F64, origin: F64, dirs: F64) -> F64:
    """Ray parameter t (R,) of the first hit of rays origin + t·dirs (dirs (R, 3), pointing
    down) with the height map ``h``: a march through the height range in 1 mm steps of
    height (4 to 48 steps), then bisection."""
    lo_h, hi_h = float(h.min()), float(h.max())
    steps = int(np.clip(np.ceil((hi_h - lo_h) / 0.001), 4, 48))
    t_top = (hi_h - origin[2]) / dirs[:, 2]
    t_bot = (lo_h - origin[2]) / dirs[:, 2]
    ts = t_top + (t_bot - t_top) * np.linspace(0.0, 1.0, steps)[:, None]
    # k: the first step below the ground (0 if none), marching only the rays not yet below
    k = np.zeros(dirs.shape[0], dtype=np.int64)
    todo = np.arange(dirs.shape[0])
    tops = _tile_maxima(h)
    for j in range(steps):
        pts = origin + ts[j, todo][:, None] * dirs[todo]
        # a point above its tile's highest cell is not below the ground: no sample needed
        below = pts[:, 2] <= _ceiling(tops, pts[:, 0], pts[:, 1]) + _SLACK
        near = pts[below]
        below[below] = near[:, 2] <= sample(h, near[:, 0], near[:, 1])
        k[todo[below]] = j
        todo = todo[~below]
        if not todo.size:
            break
    cols = np.arange(dirs.shape[0])
    lo, hi = ts[np.maximum(k - 1, 0), cols], ts[k, cols]
    for _ in range(10):
        mid = (lo + hi) / 2
        p = origin + mid[:, None] * dirs
        under = p[:, 2] <= sample(h, p[:, 0], p[:, 1])
        lo, hi = np.where(under, lo, mid), np.where(under, mid, hi)
    return np.asarray((lo + hi) / 2, dtype=np.float64)


def occluded(
    h: F64, pts: F64, toward: F64, steps: int = 24, eps: float = 0.002
) -> NDArray[np.bool_]:
    """Whether the segment from each point (R, 3) along unit ``toward`` (R, 3) (up) meets the
    ground before it rises above the highest point of ``h`` (shadow test)."""
    s_end = (float(h.max()) - pts[:, 2]) / np.maximum(toward[:, 2], 1e-6)
    s = eps + np.maximum(s_end - eps, 0.0) * np.linspace(0.0, 1.0, steps)[:, None]
    q = pts + s[..., None] * toward
    # only points under their tile's highest cell can be under the ground
    hit = q[..., 2] < _ceiling(_tile_maxima(h), q[..., 0], q[..., 1]) - 0.0005 + _SLACK
    near = q[hit]
    hit[hit] = near[:, 2] < sample(h, near[:, 0], near[:, 1]) - 0.0005
    return np.asarray(hit.any(axis=0) & (s_end > eps), dtype=np.bool_)


def normals(h: F64) -> F64:
    """Unit surface normals (N, N, 3) of a height map."""
    gy, gx = np.gradient(h, GRID_DX)
    n = np.stack([-gx, -gy, np.ones_like(h)], axis=-1)
    return np.asarray(n / np.linalg.norm(n, axis=-1, keepdims=True), dtype=np.float64)


def _rays(pose: Pose, u: F64, v: F64) -> tuple[F64, F64, F64]:
    """(camera centre (3,), world ray directions (..., 3) with unit camera-z component, camera
    directions (..., 3)) for pixels (u, v) of the full 640×480 image."""
    centre, rot = pose.frame()
    cam = np.stack([(u - CX) / FOCAL_PX, (v - CY) / FOCAL_PX, np.ones_like(u)], axis=-1)
    return centre, cam @ rot.T, cam


def _blur(img: F64, sigma: float) -> F64:
    import cv2

    out = cv2.GaussianBlur(img, (0, 0), sigmaX=sigma, borderType=cv2.BORDER_REFLECT)
    return np.asarray(out, dtype=np.float64)


def kinect_cloud(
    h: F64, pose: Pose, rng: np.random.Generator, *, dropout: float,
    crop_half_m: float = CROP_HALF_M, normal_map: F64 | None = None,
) -> NDArray[np.float32]:  # fmt: skip
    """Kinect point cloud (M, 3) float32 m in frame ``kinect_depth`` of the ground ``h``
    within ±``crop_half_m`` of the spot; missing returns are NaN rows; ``dropout`` is the
    fraction of IR-dropout blobs; ``normal_map`` is ``normals(h)`` if already computed."""
    centre, rot = pose.frame()
    c = crop_half_m
    corners = np.array([[sx, sy, sz] for sx in (-c, c) for sy in (-c, c)
                        for sz in (h.min(), h.max())])  # fmt: skip
    cam = (corners - centre) @ rot
    u_img, v_img = FOCAL_PX * cam[:, 0] / cam[:, 2] + CX, FOCAL_PX * cam[:, 1] / cam[:, 2] + CY
    pad = 6
    u0, u1 = max(int(u_img.min()) - pad, 0), min(int(u_img.max()) + pad + 1, SENSOR_W)
    v0, v1 = max(int(v_img.min()) - pad, 0), min(int(v_img.max()) + pad + 1, SENSOR_H)
    u, v = np.meshgrid(np.arange(u0, u1, dtype=np.float64), np.arange(v0, v1, dtype=np.float64))
    centre, dirs, cam_dirs = _rays(pose, u, v)
    flat = dirs.reshape(-1, 3)
    t = first_hit(h, centre, flat)
    hit = centre + t[:, None] * flat
    projector = centre + BASELINE_M * rot[:, 0]
    to_proj = projector - hit
    shadow = occluded(h, hit, to_proj / np.linalg.norm(to_proj, axis=1, keepdims=True))
    n = sample(normals(h) if normal_map is None else normal_map, hit[:, 0], hit[:, 1])
    cos = -np.sum(n * flat, axis=1) / np.linalg.norm(flat, axis=1)
    shape = u.shape
    disp = _blur((BF / t).reshape(shape), WINDOW_PX)
    noise = _blur(rng.standard_normal(shape), NOISE_CORR_PX)
    disp = disp + SIGMA_DISP_PX * noise / max(float(noise.std()), 1e-12)
    z = BF / (np.round(disp / DISP_STEP_PX) * DISP_STEP_PX)
    blobs = _blur(rng.standard_normal(shape), 2.5)
    missing = (blobs > np.quantile(blobs, 1.0 - dropout)) if dropout > 0 else np.zeros(shape, bool)
    missing |= (shadow | (cos < GRAZING_COS)).reshape(shape)
    missing |= (z < RANGE_M[0]) | (z > RANGE_M[1])
    pts = z[..., None] * cam_dirs
    pts[missing] = np.nan
    keep = ((np.abs(hit[:, 0]) <= crop_half_m) & (np.abs(hit[:, 1]) <= crop_half_m)).reshape(shape)
    return pts[keep].astype(np.float32)


def planck_rgb(cct_k: float) -> F64:
    """Linear sRGB (3,) of a black body at ``cct_k`` K, green = 1 (CIE 1931 observer via the
    Wyman-Sloan-Shirley multi-lobe fit, 380-780 nm)."""
    lam = np.arange(380.0, 781.0, 5.0)

    def g(mu: float, s1: float, s2: float) -> F64:
        return np.exp(-0.5 * ((lam - mu) / np.where(lam < mu, s1, s2)) ** 2)

    xbar = (
        1.056 * g(599.8, 37.9, 31.0) + 0.362 * g(442.0, 16.0, 26.7) - 0.065 * g(501.1, 20.4, 26.2)
    )
    ybar = 0.821 * g(568.8, 46.9, 40.5) + 0.286 * g(530.9, 16.3, 31.1)
    zbar = 1.217 * g(437.0, 11.8, 36.0) + 0.681 * g(459.0, 26.0, 13.8)
    m = lam * 1e-9
    spd = 1.0 / (m**5 * (np.exp(1.4388e-2 / (m * cct_k)) - 1.0))
    xyz = np.array([np.sum(spd * b) for b in (xbar, ybar, zbar)])
    to_rgb = np.array([[3.2406, -1.5372, -0.4986], [-0.9689, 1.8758, 0.0415],
                       [0.0557, -0.2040, 1.0570]])  # fmt: skip
    rgb = np.maximum(to_rgb @ xyz, 1e-6)
    return np.asarray(rgb / rgb[1], dtype=np.float64)


def session_light(kind: str, rng: np.random.Generator) -> dict[str, float]:
    """The session's light: colour temperatures (K), level, direct share, source elevation."""
    if kind == "daylight":  # sun / sky through the side windows: bright, cool, directional
        return {"cct_dir": rng.uniform(4800, 6200), "cct_amb": rng.uniform(6000, 9000),
                "level": rng.uniform(0.9, 1.6), "share": rng.uniform(0.3, 0.7),
                "elev": rng.uniform(np.radians(15), np.radians(45)), "tint": 1.0}  # fmt: skip
    if kind == "fluorescent":  # overhead cool-white tubes: dim, greenish, diffuse
        cct = rng.uniform(3700, 4400)
        return {"cct_dir": cct, "cct_amb": cct, "level": rng.uniform(0.4, 0.55),
                "share": rng.uniform(0.25, 0.4),
                "elev": rng.uniform(np.radians(60), np.radians(85)), "tint": 1.05}  # fmt: skip
    msg = f"light {kind!r}: use one of {', '.join(LIGHTS)}"
    raise ValueError(msg)


def spot_light(sess: dict[str, float], rng: np.random.Generator) -> Light:
    """The light of one spot: the session's, seen from a new heading (random azimuth), with
    the daylight level drifting (clouds)."""
    tint = np.array([1.0, sess["tint"], 1.0 / sess["tint"]])
    level = sess["level"] * float(np.exp(rng.normal(0.0, 0.12 if sess["tint"] == 1.0 else 0.03)))
    amb = planck_rgb(sess["cct_amb"]) * tint * level * (1 - sess["share"])
    direct = planck_rgb(sess["cct_dir"]) * tint * level * sess["share"]
    az, el = rng.uniform(0.0, 2 * np.pi), sess["elev"]
    direction = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return Light(amb, direct, direction, amb + direct * np.sin(el))


def kinect_rgb(
    h: F64, alb: F64, p: SurfaceParams, pose: Pose, light: Light, rng: np.random.Generator,
    normal_map: F64 | None = None,
) -> NDArray[np.uint8]:  # fmt: skip
    """The RGB crop (RGB_H, RGB_W, 3) uint8 of ground ``h`` with albedo ``alb`` (N, N, 3);
    ``normal_map`` is ``normals(h)`` if already computed."""
    u, v = np.meshgrid(np.arange(RGB_W) + CX - (RGB_W - 1) / 2,
                       np.arange(RGB_H) + CY - (RGB_H - 1) / 2)  # fmt: skip
    centre, dirs, _ = _rays(pose, u.astype(np.float64), v.astype(np.float64))
    flat = dirs.reshape(-1, 3)
    hit = centre + first_hit(h, centre, flat)[:, None] * flat
    x, y = hit[:, 0], hit[:, 1]
    n = sample(normals(h) if normal_map is None else normal_map, x, y)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    ao = np.exp(-np.maximum(_blur(h, 8.0) - h, 0.0) / 0.004)
    toward = np.broadcast_to(light.direction, hit.shape)
    lit = ~occluded(h, hit, np.ascontiguousarray(toward))
    cos = np.maximum(n @ light.direction, 0.0) * lit
    view = centre - hit
    half = light.direction + view / np.linalg.norm(view, axis=1, keepdims=True)
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    spec = p.gloss * np.maximum(np.sum(n * half, axis=1), 0.0) ** 40 * lit
    a = sample(_blur_rgb(alb, 1.2), x, y)
    radiance = a * (light.ambient * sample(ao, x, y)[:, None] + light.direct * cos[:, None])
    radiance += spec[:, None] * light.direct
    sig = radiance.reshape(RGB_H, RGB_W, 3)
    sig = sig + rng.standard_normal(sig.shape) * np.sqrt(SHOT * np.maximum(sig, 0.0) + READ**2)
    sig = np.stack([_blur(sig[..., c], 0.6) for c in range(3)], axis=-1)
    wb = (light.white / light.white[1]) ** -AWB_STRENGTH * np.exp(rng.normal(0.0, 0.05, 3))
    sig = sig * wb
    lum = max(float(np.mean(sig @ np.array([0.2126, 0.7152, 0.0722]))), 1e-4)
    sig = np.clip(sig * (0.18 / lum) ** AE_STRENGTH, 0.0, 1.0)
    enc = np.where(sig <= 0.0031308, 12.92 * sig, 1.055 * sig ** (1 / 2.4) - 0.055)
    return np.asarray(np.round(enc * 255.0), dtype=np.uint8)


def _blur_rgb(img: F64, sigma: float) -> F64:
    return np.stack([_blur(np.ascontiguousarray(img[..., c]), sigma) for c in range(3)], -1)


def camera_info_fields() -> dict[str, object]:
    """CameraInfo of the RGB crop: 160×120, fx = fy = 525, principal point at its centre."""
    cx, cy = (RGB_W - 1) / 2, (RGB_H - 1) / 2
    k = np.array([FOCAL_PX, 0.0, cx, 0.0, FOCAL_PX, cy, 0.0, 0.0, 1.0])
    p = np.array([FOCAL_PX, 0.0, cx, 0.0, 0.0, FOCAL_PX, cy, 0.0, 0.0, 0.0, 1.0, 0.0])
    return {"height": RGB_H, "width": RGB_W, "k": k, "d": np.zeros(5), "r": np.eye(3).ravel(),
            "p": p}  # fmt: skip


def vision_spot(
    terrain: str, *, session: int, spot: int, light: str, seed: int,
    sess: dict[str, float] | None = None, jitter: float | None = None,
) -> tuple[NDArray[np.float32], NDArray[np.uint8]]:  # fmt: skip
    """(cloud (M, 3) float32 m, RGB (RGB_H, RGB_W, 3) uint8) of one spot; ``sess`` /
    ``jitter`` are the session's light and loose-material state (drawn if not given)."""
    p, tidx = SURFACE[terrain], TERRAINS.index(terrain)
    if sess is None or jitter is None:
        sess, jitter = _session_state(tidx, session, light, seed)
    rng = np.random.default_rng([seed, tidx, session, spot, SALT])
    height = float(np.clip(rng.normal(0.40, 0.015), 0.36, 0.44))
    pose = Pose(height, float(np.radians(rng.normal(45.0, 3.0))),
                float(np.radians(rng.normal(0.0, 1.5))))  # fmt: skip
    surf = surface(p, rng, jitter)
    alb = albedo(p, surf, rng)
    drop = p.dropout * (DAYLIGHT_DROPOUT if light == "daylight" else 1.0)
    normal_map = normals(surf.height)  # both cameras shade the same ground
    cloud = kinect_cloud(surf.height, pose, rng, dropout=drop, normal_map=normal_map)
    rgb = kinect_rgb(surf.height, alb, p, pose, spot_light(sess, rng), rng, normal_map)
    return cloud, rgb


def _session_state(
    tidx: int, session: int, light: str, seed: int
) -> tuple[dict[str, float], float]:
    rng = np.random.default_rng([seed, tidx, session, SALT])
    sess = session_light(light, rng)
    return sess, float(np.exp(rng.normal(0.0, 0.12)))


def vision_session(
    terrain: str, *, session: int, n_spots: int, light: str, seed: int, t0_ns: int
) -> list[Stream]:
    """Streams of one session: camera_info (1 message at ``t0_ns``), then per spot (every
    0.5 s from ``t0_ns``) one RGB image and one cloud with the same stamp."""
    if terrain not in SURFACE:
        msg = f"terrain {terrain!r}: not one of {', '.join(SURFACE)}"
        raise ValueError(msg)
    if light not in LIGHTS:
        msg = f"light {light!r}: use one of {', '.join(LIGHTS)}"
        raise ValueError(msg)
    sess, jitter = _session_state(TERRAINS.index(terrain), session, light, seed)
    spots = [vision_spot(terrain, session=session, spot=k, light=light, seed=seed, sess=sess,
                         jitter=jitter) for k in range(n_spots)]  # fmt: skip
    t = stamps(t0_ns, n_spots, 1e9 / SPOT_PERIOD_NS)
    images = np.stack([s[1] for s in spots]) if spots else np.zeros((0, RGB_H, RGB_W, 3), np.uint8)
    return [
        Stream(TOPIC_INFO, "camera_info", np.array([t0_ns], dtype=np.int64), camera_info_fields(),
               FRAME),
        Stream(TOPIC_RGB, "image", t, {"encoding": "rgb8", "data": images}, FRAME),
        Stream(TOPIC_POINTS, "cloud", t, {"points": [s[0] for s in spots]}, FRAME),
    ]  # fmt: skip


__all__ = ["LIGHTS", "Light", "Pose", "kinect_cloud", "kinect_rgb", "vision_session",
           "vision_spot"]  # fmt: skip
