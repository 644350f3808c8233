"""The forward mono camera of preset ``bounce5``: two square markers on a dark wall ahead.

World frame: x forward (towards the wall), y left, z up, metres; the rear contact of the
body starts at x = 0 and the wall is the plane x = ``Scene.wall_x_m``. The wall is a
backdrop larger than the field of view (no floor is drawn, so the image carries nothing of
the terrain's appearance). The body rotation is R = Rz(yaw) · Ry(−pitch) · Rx(roll); the
camera sits at ``CAMERA_OFFSET_M`` in the body frame, looking along the body's x axis.

Image formation: the wall texture (``TEXELS_PER_M``) is warped through the plane-to-image
homography onto a ``supersample``-times finer grid, once per sub-exposure sample (motion
blur), averaged, area-downsampled, defocused (Gaussian), shaded by vignetting, scaled by a
per-run illumination gain with per-frame flicker, given shot and read noise, and rounded to
mono8. Pixel coordinates: x right, y down, integers at pixel centres.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]
CAMERA_OFFSET_M = (0.0, 0.0, 0.09)  # added to (body length, 0, 0): camera above the nose
TEXELS_PER_M = 200.0
WALL_Y_M = (-2.0, 2.0)  # extent of the drawn wall
WALL_Z_M = (-1.8, 2.0)
MARKER_M = 0.20  # side of a bright marker
CORE_M = 0.08  # side of the dark square at its centre
MARKER_LEVEL, CORE_LEVEL, WALL_LEVEL = 0.78, 0.30, 0.16  # reflectance, 1
# optical axes (x right, y down, z forward) from body axes (x forward, y left, z up)
OPTICAL = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


@dataclass(frozen=True)
class CameraSpec:
    """Pinhole camera with square pixels and the principal point at the image centre."""

    width: int  # px
    height: int  # px
    hfov_deg: float = 50.0  # horizontal field of view, deg
    supersample: int = 2  # render grid / output grid
    exposure_samples: int = 3  # sub-exposure samples, one per simulation step (3.3 ms)
    blur_px: float = 0.6  # defocus Gaussian sigma, output px
    read_noise_dn: float = 1.5  # DN RMS
    shot_dn: float = 0.06  # shot-noise variance per DN of signal, DN
    flicker: float = 0.01  # RMS frame-to-frame illumination change, 1

    @property
    def focal_px(self) -> float:
        """Focal length in output pixels."""
        return self.width / 2.0 / float(np.tan(np.radians(self.hfov_deg) / 2.0))

    def intrinsics(self, scale: int = 1) -> F64:
        """3×3 K of the output grid (``scale`` = 1) or of a ``scale``-times finer grid."""
        f = self.focal_px * scale
        cx = scale * (self.width - 1) / 2.0 + (scale - 1) / 2.0
        cy = scale * (self.height - 1) / 2.0 + (scale - 1) / 2.0
        return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])


# small: 48×36 keeps the small preset well under 10 MB; same field of view as paper scale
CAMERAS = {"paper": CameraSpec(160, 120), "small": CameraSpec(48, 36)}


@dataclass(frozen=True)
class Scene:
    """The wall: its distance from the starting rear contact and the marker centres (y, z)."""

    wall_x_m: float
    markers: tuple[tuple[float, float], tuple[float, float]]  # (left, right) centres, m


def scene_for_run(rng: np.random.Generator, wall_x_m: float) -> Scene:
    """Markers about 0.6 m apart, 0.1 m above the camera, misaligned by ~2 cm in height."""
    dy, dz = rng.normal(0.0, 0.02, 2), rng.normal(0.0, 0.01, 2)
    left = (0.30 + float(dy[0]), 0.20 + float(dz[0]))
    right = (-0.30 + float(dy[1]), 0.18 + float(dz[1]))
    return Scene(wall_x_m, (left, right))


def marker_points(scene: Scene) -> F64:
    """World centres of the (left, right) markers: (2, 3) m."""
    return np.array([[scene.wall_x_m, y, z] for y, z in scene.markers])


def wall_texture(scene: Scene, rng: np.random.Generator) -> NDArray[np.float32]:
    """Reflectance of the wall, rows from the top (z high) and columns from the left (y high)."""
    r = TEXELS_PER_M
    rows = int((WALL_Z_M[1] - WALL_Z_M[0]) * r)
    cols = int((WALL_Y_M[1] - WALL_Y_M[0]) * r)
    mottle = cv2.GaussianBlur(rng.standard_normal((rows, cols)).astype(np.float32), (0, 0), 15)
    grain = cv2.GaussianBlur(rng.standard_normal((rows, cols)).astype(np.float32), (0, 0), 1.2)
    tex = WALL_LEVEL + 0.6 * mottle + 0.05 * grain
    zz = WALL_Z_M[1] - (np.arange(rows)[:, None] + 0.5) / r
    yy = WALL_Y_M[1] - (np.arange(cols)[None, :] + 0.5) / r
    for y, z in scene.markers:
        dist = np.maximum(np.abs(yy - y), np.abs(zz - z))
        tex = np.where(dist < MARKER_M / 2, MARKER_LEVEL + 0.1 * grain, tex)
        tex = np.where(dist < CORE_M / 2, CORE_LEVEL + 0.1 * grain, tex)
    return np.asarray(cv2.GaussianBlur(tex.astype(np.float32), (0, 0), 0.7), dtype=np.float32)


def _rotations(pitch: F64, roll: F64, yaw: F64) -> F64:
    """Body → world rotations Rz(yaw) · Ry(−pitch) · Rx(roll): (..., 3, 3)."""
    cp, sp = np.cos(-pitch), np.sin(-pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    cy, sy = np.cos(yaw), np.sin(yaw)
    one, zero = np.ones_like(pitch), np.zeros_like(pitch)
    rz = np.stack([cy, -sy, zero, sy, cy, zero, zero, zero, one], -1).reshape(*pitch.shape, 3, 3)
    ry = np.stack([cp, zero, sp, zero, one, zero, -sp, zero, cp], -1).reshape(*pitch.shape, 3, 3)
    rx = np.stack([one, zero, zero, zero, cr, -sr, zero, sr, cr], -1).reshape(*pitch.shape, 3, 3)
    out: F64 = rz @ ry @ rx
    return out


def body_poses(
    pitch: F64, roll: F64, yaw: F64, x_m: F64, z_m: F64, body_m: float
) -> tuple[F64, F64]:
    """Camera rotation (..., 3, 3) (body → world) and centre (..., 3) m from the body state."""
    rot = _rotations(pitch, roll, yaw)
    offset = np.array([body_m, 0.0, 0.0]) + np.array(CAMERA_OFFSET_M)
    pivot = np.stack([x_m, np.zeros_like(x_m), z_m], -1)
    centre: F64 = pivot + rot @ offset
    return rot, centre


def project(spec: CameraSpec, rot: F64, centre: F64, points: F64) -> F64:
    """Pixel (x, y) of world ``points`` (P, 3) from poses (..., 3, 3) / (..., 3): (..., P, 2)."""
    cam = np.einsum("ij,...kj,...pk->...pi", OPTICAL, rot, points - centre[..., None, :])
    pix = np.einsum("ij,...pj->...pi", spec.intrinsics(), cam)
    out: F64 = pix[..., :2] / pix[..., 2:3]
    return out


def _homographies(spec: CameraSpec, scene: Scene, rot: F64, centre: F64) -> F64:
    """Texel (col, row, 1) → render-grid pixel homographies: (..., 3, 3)."""
    r = TEXELS_PER_M
    plane = np.array([[0.0, 0.0, scene.wall_x_m], [-1.0 / r, 0.0, WALL_Y_M[1] - 0.5 / r],
                      [0.0, -1.0 / r, WALL_Z_M[1] - 0.5 / r]])  # fmt: skip
    shifted = np.broadcast_to(plane, (*centre.shape[:-1], 3, 3)).copy()
    shifted[..., :, 2] -= centre
    k = spec.intrinsics(spec.supersample)
    out: F64 = k @ OPTICAL @ np.swapaxes(rot, -1, -2) @ shifted
    return out


def render(
    spec: CameraSpec, scene: Scene, poses: tuple[F64, F64], rng: np.random.Generator
) -> NDArray[np.uint8]:
    """Frames (N, H, W) mono8 from poses (N, S, 3, 3) / (N, S, 3), S sub-exposure samples."""
    rot, centre = poses
    tex = wall_texture(scene, rng)
    homs = _homographies(spec, scene, rot, centre)
    n, subs = homs.shape[:2]
    size = (spec.width * spec.supersample, spec.height * spec.supersample)
    yy, xx = np.mgrid[0 : spec.height, 0 : spec.width]
    k = spec.intrinsics()
    radius2 = ((xx - k[0, 2]) ** 2 + (yy - k[1, 2]) ** 2) / k[0, 0] ** 2
    shade = (255.0 * rng.uniform(0.9, 1.1) / (1.0 + 0.5 * radius2) ** 2).astype(np.float32)
    flicker = 1.0 + spec.flicker * rng.standard_normal(size=(int(n),))
    out = np.empty((n, spec.height, spec.width), dtype=np.uint8)
    acc = np.empty((size[1], size[0]), dtype=np.float32)
    for i in range(n):
        acc[:] = 0.0
        for j in range(subs):
            acc += cv2.warpPerspective(tex, homs[i, j], size, flags=cv2.INTER_LINEAR,
                                       borderMode=cv2.BORDER_REPLICATE)  # fmt: skip
        img = cv2.resize(acc, (spec.width, spec.height), interpolation=cv2.INTER_AREA)
        img = cv2.GaussianBlur(img, (0, 0), spec.blur_px) * (shade * (flicker[i] / subs))
        noise = rng.standard_normal((2, spec.height, spec.width), dtype=np.float32)
        img += np.sqrt(spec.shot_dn * np.maximum(img, 0.0)) * noise[0]
        img += spec.read_noise_dn * noise[1]
        out[i] = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return out


def camera_info(spec: CameraSpec) -> dict[str, Any]:
    """Fields of the one CameraInfo message (no distortion, identity rectification)."""
    k = spec.intrinsics()
    p = np.hstack([k, np.zeros((3, 1))])
    return {"height": spec.height, "width": spec.width, "k": k.ravel(), "d": np.zeros(5),
            "r": np.eye(3).ravel(), "p": p.ravel()}  # fmt: skip
