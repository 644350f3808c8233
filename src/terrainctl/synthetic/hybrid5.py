"""Preset ``hybrid5`` (seed 002, Saudabayev et al. 2015): DS325 depth scans of five terrains.

A hybrid wheeled/legged quadruped carries a DS325-like time-of-flight camera
(:mod:`terrainctl.synthetic.ds325`) at the front of its platform, 60° from the ground
normal, and drives, climbs or walks over one of five terrains (:data:`CLASSES`). Each terrain
is a distribution of scenes (:data:`TERRAINS`, one table): a scene is drawn per scene id, and
a scan is the robot moving through it for 6 s (180 frames at 30 Hz).

Recordings, one per scan: ``/ds325/depth`` (16UC1, mm, 0 = invalid) and ``/ds325/confidence``
(16UC1 amplitude counts) with the same stamps at 30 Hz, frame ``ds325``. ``paper`` scale is
seed 002 §5.1: three datasets (``train``, ``test``, ``vote``), each 10 scans of 180 frames
per class (3 × 9000 frames), every scan in its own scene, 320×240. ``small`` keeps the
structure with 2 / 1 / 1 scans of 20 frames per class, read out 5×5-binned at 64×48
(20 320×240 frame pairs alone would be 6 MB). Scene ids never repeat across splits, and
``group`` names the scene. A last recording, label and split ``route``, strings fresh scenes
of the paper's route (§6.2) together; ``params["segments"]`` lists them as
``"<class>:<first>-<end>,..."``, half-open frame ranges (:func:`parse_segments`).

Randomness: the scene from ``default_rng([seed, class, scene, 0, 0])``, the scan's motion and
daylight from ``default_rng([seed, class, scene, scan, 1])``, frame i's sensor noise from
``default_rng([seed, class, scene, scan, 2, i])``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from terrainctl.synthetic.ds325 import (
    F64,
    RATE_HZ,
    TILT_DEG,
    Heightfield,
    Poses,
    SensorParams,
    World,
    intrinsics,
    render,
    smooth_noise,
    tile_texture,
)
from terrainctl.synthetic.streams import Stream, SynthRecording, stamps

CLASSES = ("level_ground", "nontraversable", "stair_down", "stair_up", "uneven")
U16 = NDArray[np.uint16]
R = tuple[float, float]  # a uniform range (lo, hi), drawn once per scene (or per scan: Motion)


@dataclass(frozen=True)
class Motion:
    """How the robot carries the camera through a scan."""

    cam_height_m: R  # optical centre over the ground under the front (seed 002 gives none)
    speed_mps: R  # forward speed
    vibration_deg: R  # std of the pitch and roll jitter (2-8 Hz)
    bounce_hz: R  # legged gait frequency (0: wheels)
    bounce_m: R  # vertical body bounce amplitude of the gait
    sway_deg: R  # pitch / roll sway amplitude of the gait


@dataclass(frozen=True)
class Floor:
    """The ground the robot stands on (IR albedo is the near-infrared reflectivity, 0-1)."""

    albedo: R
    tile_m: R  # floor tile size
    tile_contrast: R  # relative albedo spread between tiles
    clutter_prob: float = 0.0  # chance of a flat object on the floor (mat or threshold strip)
    wall_prob: float = 0.0  # chance of a wall 1.4-2.4 m ahead of the scan's start


@dataclass(frozen=True)
class Stairs:
    """A straight flight; ``direction`` +1 up, -1 down."""

    direction: int
    rise_m: R  # step height
    run_m: R  # tread depth
    steps: tuple[int, int]  # number of steps (inclusive range)
    width_m: R  # flight width
    edge_ahead_m: R  # first step edge ahead of the camera at the scan start (< 0: on it)
    albedo: R
    side_wall_prob: float


@dataclass(frozen=True)
class Obstacle:
    """A wooden box, or a block bench (a seat block over a recessed plinth)."""

    height_m: R  # box height
    width_m: R  # across the robot's path
    depth_m: R  # along the robot's path
    ahead_m: R  # front face ahead of the camera at the scan start
    bench_prob: float
    seat_height_m: R  # bench seat top
    plinth_m: R  # bench plinth height (set back from the seat's front by 0.05-0.12 m)
    albedo: R


@dataclass(frozen=True)
class Relief:
    """Soil with vegetation: a Gaussian random height field plus rocks and tufts."""

    amplitude_m: R  # std of the smooth relief
    scale_m: R  # its correlation length
    rocks_per_m2: R
    rock_radius_m: R
    tuft_frac: R  # share of the area under grass tufts
    tuft_height_m: R
    step_prob: float  # chance of a terrace step (seed 002 §6.2 added one to Uneven)
    step_height_m: R
    tuft_albedo: R  # vegetation (bright in the near IR); the soil's is the Floor's


@dataclass(frozen=True)
class Terrain:
    """One class: the robot's motion, the floor, and the class's geometry."""

    motion: Motion
    floor: Floor
    shape: Stairs | Obstacle | Relief | None = None


# Units: m, m/s, deg, Hz; albedo = near-IR reflectivity 0-1. One atrium (seed 002 §5.1):
# the same floor, flight and benches everywhere, scenes differ in layout and draws.
WHEELS = Motion((0.245, 0.255), (0.05, 0.12), (0.3, 0.8), (0, 0), (0, 0), (0, 0))
STOPPING = Motion((0.245, 0.255), (0.0, 0.05), (0.3, 0.8), (0, 0), (0, 0), (0, 0))
CLIMBING = Motion((0.245, 0.255), (0.03, 0.07), (0.5, 1.5), (0, 0), (0, 0), (0, 0))
LEGS = Motion((0.28, 0.30), (0.03, 0.06), (0.5, 1.0), (1.0, 1.5), (0.004, 0.01), (1.0, 2.5))
ATRIUM = Floor((0.4, 0.5), (0.45, 0.55), (0.05, 0.12))
FLIGHT = ((0.16, 0.17), (0.30, 0.31), (5, 10), (1.5, 2.0), (-0.6, 0.3), (0.4, 0.5), 0.5)
TERRAINS: dict[str, Terrain] = {
    "level_ground": Terrain(WHEELS, Floor((0.4, 0.5), (0.45, 0.55), (0.05, 0.12), 0.3, 0.3)),
    "nontraversable": Terrain(STOPPING, ATRIUM, Obstacle(
        height_m=(0.3, 0.5), width_m=(0.6, 1.5), depth_m=(0.35, 0.45), ahead_m=(0.3, 0.65),
        bench_prob=0.75, seat_height_m=(0.42, 0.45), plinth_m=(0.05, 0.12), albedo=(0.4, 0.5))),
    "stair_down": Terrain(CLIMBING, ATRIUM, Stairs(-1, *FLIGHT)),
    "stair_up": Terrain(CLIMBING, ATRIUM, Stairs(1, *FLIGHT)),
    "uneven": Terrain(LEGS, Floor((0.35, 0.45), (1.0, 1.0), (0.0, 0.0)), Relief(
        amplitude_m=(0.01, 0.03), scale_m=(0.05, 0.2), rocks_per_m2=(0.0, 6.0),
        rock_radius_m=(0.02, 0.06), tuft_frac=(0.1, 0.4), tuft_height_m=(0.01, 0.03),
        step_prob=0.2, step_height_m=(0.05, 0.12), tuft_albedo=(0.45, 0.6))),
}  # fmt: skip
AMBIENT = (0.0, 0.5)  # daylight IR per scan (SensorParams.ambient)
ROUTE = ("stair_down", "level_ground", "nontraversable", "stair_up", "nontraversable",
         "level_ground", "nontraversable", "level_ground", "uneven")  # seed 002 §6.2  # fmt: skip
SCALE_PLAN = {  # scenes (= scans) per class and split, frames per scan / route segment, binning
    "paper": dict(train=10, test=10, vote=10, frames=180, route_frames=180, binning=1),
    "small": dict(train=2, test=1, vote=1, frames=20, route_frames=10, binning=5),
}  # fmt: skip
WHEELBASE_M = 0.22  # front to rear ground contact of the platform (seed 002: 220 mm long)
T0_NS = 1_700_000_000 * 10**9
SCAN_SPACING_NS = 60 * 10**9  # each recording starts a minute after the previous one


def _u(rng: np.random.Generator, r: R) -> float:  # a draw from a range of the table
    return float(rng.uniform(r[0], r[1]))


@dataclass(frozen=True)
class Scene:
    """One drawn scene: the world, the ground height under the robot, and drawn values."""

    world: World
    profile: Callable[[F64], F64]  # ground height (m) on the robot's path at x (m)
    x_stop: float  # the robot stops here (m), e.g. 0.2 m before an obstacle
    values: dict[str, float]


def _draw_scene(rng: np.random.Generator, terrain: Terrain) -> Scene:
    """A random scene of ``terrain``; the camera starts at x = 0 over ground z = 0."""
    albedo, tile = _u(rng, terrain.floor.albedo), _u(rng, terrain.floor.tile_m)
    tex = tile_texture(rng, tile, _u(rng, terrain.floor.tile_contrast))
    rows: list[tuple[float, ...]] = []

    def add(lo: tuple[float, ...], hi: tuple[float, ...], a: float, textured: bool = False) -> None:
        rows.append((*lo, *hi, a, float(textured)))

    shape, ground, x_stop = terrain.shape, None, math.inf
    profile: Callable[[F64], F64] = np.zeros_like
    values = {"floor_albedo": albedo, "tile_m": tile}
    if isinstance(shape, Stairs):
        rise, run = _u(rng, shape.rise_m), _u(rng, shape.run_m)
        n = int(rng.integers(shape.steps[0], shape.steps[1] + 1))
        width, edge, a_st = (
            _u(rng, shape.width_m),
            _u(rng, shape.edge_ahead_m),
            _u(rng, shape.albedo),
        )
        ylo = float(rng.uniform(-0.15, 0.15)) - width / 2
        yhi, edges, sgn = ylo + width, edge + run * np.arange(n), shape.direction
        if sgn > 0:  # floor, then solid steps to the far end
            add((-3, -5, -1), (15, 5, 0), albedo, True)
            for k in range(n):
                add((edges[k], ylo, -1), (15, yhi, (k + 1) * rise), a_st)
        else:  # landing, treads, and the lower floor (also beside the flight)
            add((-3, -5, -1), (edge, 5, 0), albedo, True)
            for k in range(n):
                add((edges[k], ylo, -3), (edges[k] + run, yhi, -(k + 1) * rise), a_st)
            add((edge, -5, -3), (15, 5, -n * rise), albedo, True)
        if rng.random() < shape.side_wall_prob:
            for y in (ylo - 0.05, yhi):
                add((edge - 0.6, y, -3), (15, y + 0.05, 1.5), _u(rng, (0.3, 0.8)))

        def stair_profile(x: F64) -> F64:  # the wheels take an edge over 0.1 m
            ramp = np.clip((x[..., None] - edges) / 0.1, 0.0, 1.0)
            out: F64 = sgn * rise * (ramp * ramp * (3 - 2 * ramp)).sum(axis=-1)
            return out

        profile = stair_profile
        values |= {"rise_m": rise, "run_m": run, "steps": n, "width_m": width, "edge_m": edge}
    elif isinstance(shape, Relief):  # soil heightfield over a fallback floor far below
        add((-3, -5, -2), (15, 5, -1), albedo)
        ground, profile = _relief(rng, shape, albedo, values)
    else:
        add((-3, -5, -1), (15, 5, 0), albedo, True)
    if isinstance(shape, Obstacle):
        ahead, width, depth = _u(rng, shape.ahead_m), _u(rng, shape.width_m), _u(rng, shape.depth_m)
        a_ob, y0 = _u(rng, shape.albedo), float(rng.uniform(-0.25, 0.25)) - width / 2
        bench = bool(rng.random() < shape.bench_prob)
        if bench:  # seat block over a plinth set back by `inset`
            height, plinth = _u(rng, shape.seat_height_m), _u(rng, shape.plinth_m)
            inset = float(rng.uniform(0.05, 0.12))
            add((ahead, y0, plinth), (ahead + depth, y0 + width, height), a_ob)
            add((ahead + inset, y0 + inset, 0), (ahead + depth - inset, y0 + width - inset, plinth),
                a_ob * 0.6)  # fmt: skip
        else:
            height = _u(rng, shape.height_m)
            add((ahead, y0, 0), (ahead + depth, y0 + width, height), a_ob)
        x_stop = ahead - 0.2
        values |= {"obstacle_ahead_m": ahead, "obstacle_height_m": height,
                   "obstacle_width_m": width, "bench": float(bench)}  # fmt: skip
    if rng.random() < terrain.floor.clutter_prob:  # a mat (0.6 m) or a threshold strip (3 cm)
        x, h = float(rng.uniform(0.2, 0.9)), float(rng.uniform(0.004, 0.02))
        length = 0.03 if rng.random() < 0.5 else 0.6
        add((x, -3, 0), (x + length, 3, h), _u(rng, (0.3, 0.8)))
        values["clutter_height_m"] = h
    if rng.random() < terrain.floor.wall_prob:
        add((float(rng.uniform(1.4, 2.4)), -5, 0), (16, 5, 2.5), _u(rng, (0.3, 0.9)))
    b = np.array(rows)
    world = World(b[:, 0:3], b[:, 3:6], b[:, 6], b[:, 7] > 0, ground, tex)
    return Scene(world, profile, x_stop, values)


def _relief(rng: np.random.Generator, shape: Relief, soil: float, values: dict[str, float]
            ) -> tuple[Heightfield, Callable[[F64], F64]]:  # fmt: skip
    """Soil as a 5 mm heightfield over x -0.5..3.5 m, y -1.5..1.5 m, and its path profile."""
    cell, x0, y0, nx, ny = 0.005, -0.5, -1.5, 800, 600
    amp, scale = _u(rng, shape.amplitude_m), _u(rng, shape.scale_m)
    z = amp * smooth_noise(rng, (ny, nx), scale / cell)
    xs, ys = x0 + cell * np.arange(nx), y0 + cell * np.arange(ny)
    xx, yy = np.meshgrid(xs, ys)
    for _ in range(int(rng.poisson(_u(rng, shape.rocks_per_m2) * 4 * 3))):
        j, i, rad = int(rng.integers(0, nx)), int(rng.integers(0, ny)), _u(rng, shape.rock_radius_m)
        w = int(rad / cell) + 1
        sl = np.s_[max(i - w, 0) : i + w, max(j - w, 0) : j + w]
        bump = rad**2 - (xx[sl] - xs[j]) ** 2 - (yy[sl] - ys[i]) ** 2
        top = np.sqrt(np.maximum(bump, 0)) * 0.7 - 0.2 * rad + z[i, j]  # a half-buried ellipsoid
        z[sl] = np.maximum(z[sl], np.where(bump > 0, top, -9))
    tuft = smooth_noise(rng, (ny, nx), 0.15 / cell)
    tufts = tuft > np.quantile(tuft, 1 - _u(rng, shape.tuft_frac))
    grass = smooth_noise(rng, (ny, nx), 3.0)
    z = z + np.where(tufts, _u(rng, shape.tuft_height_m) * np.clip(1 + grass * 0.5, 0, 2), 0.0)
    step = _u(rng, shape.step_height_m) if rng.random() < shape.step_prob else 0.0
    z = z + step * np.clip((xx - float(rng.uniform(0.3, 1.2))) / 0.02, 0, 1)
    albedo = np.where(
        tufts, _u(rng, shape.tuft_albedo), soil * (1 + 0.25 * smooth_noise(rng, (ny, nx), 20))
    )
    hf = Heightfield(
        z.astype(np.float32), np.clip(albedo, 0.05, 1).astype(np.float32), x0, y0, cell
    )
    values |= {"relief_m": amp, "relief_scale_m": scale, "step_m": step}
    path = np.convolve(hf.z[np.abs(ys) < 0.12].mean(axis=0), np.ones(20) / 20, mode="same")

    def relief_profile(x: F64) -> F64:  # the body averages the ground over ~10 cm
        out: F64 = np.interp(x, xs, path)
        return out

    return hf, relief_profile


def _jitter(rng: np.random.Generator, t: F64, std: float) -> F64:
    """A smooth random wobble of standard deviation ``std``: three sines of 2-8 Hz."""
    freqs, phases = rng.uniform(2.0, 8.0, 3), rng.uniform(0, 2 * np.pi, 3)
    out: F64 = std * math.sqrt(2 / 3) * np.sin(2 * np.pi * freqs * t[:, None] + phases).sum(axis=1)
    return out


def _poses(rng: np.random.Generator, scene: Scene, motion: Motion, n: int
           ) -> tuple[Poses, dict[str, float]]:  # fmt: skip
    """``n`` camera poses at 30 Hz: forward at the drawn speed, following the ground profile."""
    t = np.arange(n) / RATE_HZ
    h, v = _u(rng, motion.cam_height_m), _u(rng, motion.speed_mps)
    vib = math.radians(_u(rng, motion.vibration_deg))
    yaw0, y0 = float(rng.normal(0, math.radians(3))), float(rng.uniform(-0.1, 0.1))
    x = np.minimum(v * t, max(scene.x_stop, 0.0))
    yaw = yaw0 + _jitter(rng, t, vib / 3)
    y = y0 + np.cumsum(np.sin(yaw)) * v / RATE_HZ
    front, rear = scene.profile(x - 0.02), scene.profile(x - 0.02 - WHEELBASE_M)
    pitch = np.clip(np.arctan2(front - rear, WHEELBASE_M), -0.35, 0.35) + _jitter(rng, t, vib)
    roll, z = _jitter(rng, t, vib), front + h
    f = _u(rng, motion.bounce_hz)
    if f > 0:  # legged gait: bounce, and sway in pitch (same period) and roll (two periods)
        phase, sway = rng.uniform(0, 2 * np.pi), math.radians(_u(rng, motion.sway_deg))
        z = z + _u(rng, motion.bounce_m) * np.sin(2 * np.pi * f * t + phase)
        pitch = pitch + sway * np.sin(2 * np.pi * f * t + phase + 1.0)
        roll = roll + sway * np.sin(np.pi * f * t + phase)
    return Poses(np.stack([x, y, z], axis=1), pitch, roll, yaw), {"cam_height_m": h, "speed_mps": v}


def scan(seed: int, cls: int, scene_id: int, scan_id: int, frames: int, binning: int = 1,
         stride: int = 1) -> tuple[U16, U16, dict[str, float]]:  # fmt: skip
    """Frames 0, stride, ... < ``frames`` of scan ``scan_id`` in scene ``scene_id`` of class
    index ``cls``: depth (n, H, W) mm and confidence (n, H, W), uint16, and the drawn values.
    """
    terrain = TERRAINS[CLASSES[cls]]
    scene = _draw_scene(np.random.default_rng([seed, cls, scene_id, 0, 0]), terrain)
    key = [seed, cls, scene_id, scan_id]
    rng = np.random.default_rng([*key, 1])
    poses, values = _poses(rng, scene, terrain.motion, frames)
    ambient = _u(rng, AMBIENT)
    keep = np.arange(0, frames, stride)
    depth, conf = render(scene.world, poses, keep, key, binning, SensorParams(ambient=ambient))
    return depth, conf, scene.values | values | {"ambient": ambient}


@dataclass(frozen=True)
class ScanSpec:
    """One scan of the plan."""

    split: str  # train, test, vote or route
    cls: int  # index into CLASSES
    scene: int  # scene id (unique across splits)
    frames: int
    binning: int  # 1: 320×240, 5: 64×48

    @property
    def label(self) -> str:
        return CLASSES[self.cls]

    @property
    def group(self) -> str:  # the scene: grouped CV never splits one
        return f"{self.label}-scene{self.scene:02d}"


def plan(scale: str) -> tuple[list[ScanSpec], list[ScanSpec]]:
    """The labelled scans of ``scale`` (train, test, vote) and the route's segments, in order."""
    p = SCALE_PLAN[scale]
    first = {"train": 0, "test": p["train"], "vote": p["train"] + p["test"]}
    scans = [ScanSpec(split, cls, scene, p["frames"], p["binning"])
             for split in ("train", "test", "vote") for cls in range(len(CLASSES))
             for scene in range(first[split], first[split] + p[split])]  # fmt: skip
    base = first["vote"] + p["vote"]
    route = [ScanSpec("route", CLASSES.index(label), base + j, p["route_frames"], p["binning"])
             for j, label in enumerate(ROUTE)]  # fmt: skip
    return scans, route


def _recording(name: str, label: str, split: str, group: str, index: int, depth: U16, conf: U16,
               params: dict[str, float | str]) -> SynthRecording:  # fmt: skip
    t = stamps(T0_NS + index * SCAN_SPACING_NS, len(depth), RATE_HZ)
    pairs = (("/ds325/depth", depth), ("/ds325/confidence", conf))
    streams = [Stream(topic, "image", t.copy(), {"encoding": "16UC1", "data": data}, "ds325")
               for topic, data in pairs]  # fmt: skip
    intr = intrinsics(int(params["binning"]))
    params = params | {"fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy,
                       "tilt_deg": TILT_DEG, "frames": len(depth)}  # fmt: skip
    return SynthRecording(name, label, streams, split, group, params)


def generate(seed: int, scale: str) -> Iterator[SynthRecording]:
    """The preset: every scan of every class and split (see :func:`plan`), then the route."""
    for task in tasks(seed, scale):
        yield record(*task)


def tasks(seed: int, scale: str) -> list[tuple[int, int, list[ScanSpec]]]:
    """One task per scan, then the route's: :func:`record` makes its recording."""
    scans, route = plan(scale)
    return [(seed, index, [sp]) for index, sp in enumerate(scans)] + [(seed, len(scans), route)]


def record(seed: int, index: int, specs: list[ScanSpec]) -> SynthRecording:
    """Recording ``index``: one labelled scan, or the route over its segments' scans
    (split ``route``); independent of the others."""
    if specs[0].split != "route":
        (sp,) = specs
        depth, conf, values = scan(seed, sp.cls, sp.scene, 0, sp.frames, sp.binning)
        params: dict[str, float | str] = {"scene": sp.scene, "binning": sp.binning, **values}
        return _recording(f"{sp.label}_{sp.split}_scene{sp.scene:02d}", sp.label, sp.split,
                          sp.group, index, depth, conf, params)  # fmt: skip
    return _route(seed, index, specs)


def _route(seed: int, index: int, route: list[ScanSpec]) -> SynthRecording:
    parts = [scan(seed, sp.cls, sp.scene, 0, sp.frames, sp.binning)[:2] for sp in route]
    ends = np.cumsum([len(d) for d, _ in parts])
    segments = ",".join(
        f"{sp.label}:{e - sp.frames}-{e}" for sp, e in zip(route, ends, strict=True)
    )
    params: dict[str, float | str] = {"segments": segments, "binning": route[0].binning,
                                      "scene": route[0].scene}  # fmt: skip
    depth, conf = (np.concatenate([p[k] for p in parts]) for k in (0, 1))
    return _recording("route", "route", "route", "route", index, depth, conf, params)


def parse_segments(text: str) -> list[tuple[str, int, int]]:
    """``"a:0-10,b:10-25"`` → ``[("a", 0, 10), ("b", 10, 25)]`` (half-open frame ranges)."""
    spans = [(label, span.split("-")) for label, span in (p.split(":") for p in text.split(","))]
    return [(label, int(lo), int(hi)) for label, (lo, hi) in spans]
