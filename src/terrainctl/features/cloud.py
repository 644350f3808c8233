"""Point-cloud patch features of seed 000, Eq. 1 (Walas 2015, §3.2 "depth data").

Eq. 1: ``x_pc = [std(X), std(Y), std(Z), std(Nx), std(Ny), std(Nz)]`` over the m points of a
10 × 10 cm ground patch, aligned so that the ground is the plane Z = 0, with the normals
estimated at a 1 cm radius (Walas, J Intell Robot Syst 78:401-423, 2015).

Pipeline of :func:`cloud_patch` on one Kinect cloud (camera frame: x right, y down, z
forward, metres; the camera sits at the origin):

1. Rows with a NaN or inf coordinate are dropped.
2. **Centre point**: among the points in front of the camera (z > 0), the one whose ray is
   closest to the optical axis, ``argmin (x² + y²) / z²`` (tan² of the angle between the ray
   and the axis; ties → the lowest row index). It is the pixel nearest the image centre.
3. **Patch**: the points within ``patch_size / √2`` (3-D distance) of the centre point, the
   ball that holds the ``patch_size`` square whatever its orientation in the ground plane.
   Its mean is the **centroid**.
4. **Coarse normal** at the centroid: the eigenvector of the smallest eigenvalue of the
   (population) covariance of the cloud's points within ``normal_radius`` of the centroid —
   Open3D's ``estimate_normals`` definition, evaluated in numpy at that one query point
   (``estimate_normals`` at 5 cm computes every point's normal: ~3 s for a Kinect patch, only
   to read one), signed towards the camera
   (``n · (0 - centroid) > 0``), which looks down at the ground: "up".
5. **Alignment**: centroid → origin, then the rotation whose rows are X = the viewing ray
   ``centroid / |centroid|`` projected on the plane ⊥ n (ground direction away from the
   camera; the camera's up axis -y projected if the ray is within 1e-6 of n), Y = Z × X
   (left), Z = n. The frame depends only on the cloud relative to the camera centre, so the
   features are exactly invariant to a rotation of the cloud about the camera centre that
   keeps the centre point (a roll about the optical axis). Seen from another tilt or height,
   the same spot keeps its Z axis, but X turns by about (tilt of the patch plane) ×
   Δtan(view elevation): 12 mrad for a 1.3° patch tilt between 35° and 60° views, moving
   std(nx), std(ny) of an anisotropic surface by ~1 % and std(Z), std(nz) by < 0.05 %.
6. **ICP refinement** (``icp=True``): Open3D point-to-plane ICP of the aligned patch against a
   flat ground grid (plane Z = 0, normals +Z, :data:`GRID_STEP` spacing), maximum
   correspondence distance ``patch_size / 2``, at most :data:`ICP_MAX_ITER` iterations,
   relative fitness / RMSE tolerance :data:`ICP_TOL`. With every target normal equal to +Z
   the residual is the height ``Z``, so ICP is a Gauss-Newton least-squares fit of the
   ground plane to the points within ``patch_size / 2`` of it (tilt about X and Y, offset in
   Z; yaw and in-plane shift have zero Jacobian, Open3D's LDLT solve leaves them 0, and
   only composing the tilts adds a second-order yaw). It converges in ~5 iterations. It runs
   with one Open3D thread: with two, its parallel reductions gave different bits run to run.
7. **Crop** to ``|X|, |Y| <= patch_size / 2``; fewer than ``min_points`` points → ``None``.
8. **Fine normals**: Open3D ``estimate_normals`` with ``KDTreeSearchParamRadius(fine_radius)``
   on the crop plus a ``fine_radius`` margin, so that every cropped point sees its whole
   neighbourhood (normals of the crop alone are biased at its border: on walas12 clouds the
   normal spreads came out 5-17 % larger, for 22 % less time), oriented to +Z
   (``orient_normals_to_align_with_direction``). A point with fewer than 3 neighbours gets
   Open3D's fallback normal (0, 0, 1).
9. **Features**: population standard deviations (ddof = 0) of X, Y, Z (m) and of the
   normal components (unitless) over the cropped points, in :data:`CLOUD_NAMES` order.

Pure numpy + Open3D, no file I/O, deterministic (same input → same output bits).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from functools import cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrainctl.features._open3d import open3d

CLOUD_NAMES = ("std_x", "std_y", "std_z", "std_nx", "std_ny", "std_nz")
GRID_STEP = 0.005  # m, spacing of the ground grid ICP registers against
ICP_MAX_ITER = 30  # ICP iterations at most
ICP_TOL = 1e-10  # relative fitness and relative RMSE change that stop ICP
_PARALLEL_EPS = 1e-6  # |ray ⊥ n| below which the viewing ray is taken as parallel to n

F64 = NDArray[np.float64]


def _check(
    points: NDArray[np.floating], patch_size: float, normal_radius: float, fine_radius: float,
    min_points: int,
) -> F64:  # fmt: skip
    """Validated finite rows (M', 3) float64 of ``points``."""
    p = np.asarray(points)
    if p.ndim != 2 or p.shape[1] != 3:
        msg = f"points must have shape (M, 3), got {p.shape}"
        raise ValueError(msg)
    if not np.issubdtype(p.dtype, np.floating):
        msg = f"points must be floating point, got dtype {p.dtype}"
        raise ValueError(msg)
    for name, value in (("patch_size", patch_size), ("normal_radius", normal_radius),
                        ("fine_radius", fine_radius)):  # fmt: skip
        if not (math.isfinite(value) and value > 0):
            msg = f"{name} must be a finite length > 0 m, got {value}"
            raise ValueError(msg)
    if isinstance(min_points, bool) or not isinstance(min_points, int | np.integer):
        msg = f"min_points must be an integer, got {min_points!r}"
        raise ValueError(msg)
    if min_points < 3:
        msg = f"min_points must be >= 3 (a plane needs 3 points), got {min_points}"
        raise ValueError(msg)
    q = np.asarray(p, dtype=np.float64)
    finite: F64 = q[np.isfinite(q).all(axis=1)]
    return finite


def centre_index(points: F64) -> int:
    """Row of the point nearest the optical axis: ``argmin (x² + y²) / z²`` over z > 0.

    ``points`` (M, 3) finite, camera frame (m). Ties → the lowest row; -1 when no point
    lies in front of the camera.
    """
    front = np.flatnonzero(points[:, 2] > 0)
    if front.size == 0:
        return -1
    p = points[front]
    tan2 = (p[:, 0] ** 2 + p[:, 1] ** 2) / p[:, 2] ** 2
    return int(front[np.argmin(tan2)])


def _ground_frame(centroid: F64, normal: F64) -> F64:
    """Rotation (3, 3) whose rows are the ground axes X (away from the camera), Y, Z = n."""
    ray = centroid / np.linalg.norm(centroid)
    x = ray - (ray @ normal) * normal
    if np.linalg.norm(x) < _PARALLEL_EPS:
        up = np.array([0.0, -1.0, 0.0])
        x = up - (up @ normal) * normal
    x = x / np.linalg.norm(x)
    return np.stack([x, np.cross(normal, x), normal])


@cache
def _ground_grid(half_extent: float) -> Any:
    """Open3D cloud of the plane Z = 0 over ±``half_extent`` m, normals +Z (cached)."""
    o3d = open3d()
    n = math.ceil(half_extent / GRID_STEP)
    g = np.arange(-n, n + 1) * GRID_STEP
    gx, gy = np.meshgrid(g, g)
    grid = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(grid))
    cloud.normals = o3d.utility.Vector3dVector(np.tile([0.0, 0.0, 1.0], (gx.size, 1)))
    return cloud


@contextmanager
def _one_thread() -> Iterator[None]:
    """Open3D limited to the calling thread, the previous limit restored afterwards."""
    o3d = open3d()
    before = int(o3d.utility.get_max_threads())
    if before == 1:
        yield
        return
    o3d.utility.set_max_threads(1)
    try:
        yield
    finally:
        o3d.utility.set_max_threads(before)


def _icp_to_ground(aligned: F64, max_dist: float, half_extent: float) -> F64:
    """Point-to-plane ICP of ``aligned`` (N, 3) m against the plane Z = 0 → (N, 3) m."""
    o3d = open3d()
    reg = o3d.pipelines.registration
    source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(aligned))
    criteria = reg.ICPConvergenceCriteria(
        relative_fitness=ICP_TOL, relative_rmse=ICP_TOL, max_iteration=ICP_MAX_ITER
    )
    with _one_thread():
        result = reg.registration_icp(
            source, _ground_grid(half_extent), max_dist, np.eye(4),
            reg.TransformationEstimationPointToPlane(), criteria,
        )  # fmt: skip
    t = np.asarray(result.transformation, dtype=np.float64)
    moved: F64 = aligned @ t[:3, :3].T + t[:3, 3]
    return moved


def _fine_normals(points: F64, radius: float) -> F64:
    """Open3D normals (N, 3) at ``radius`` m of ``points`` (N, 3), oriented to +Z."""
    o3d = open3d()
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamRadius(radius))
    cloud.orient_normals_to_align_with_direction(np.array([0.0, 0.0, 1.0]))
    return np.asarray(cloud.normals, dtype=np.float64)


def cloud_patch(
    points: NDArray[np.floating], *, patch_size: float = 0.10, normal_radius: float = 0.05,
    fine_radius: float = 0.01, icp: bool = True, min_points: int = 50,
) -> F64 | None:  # fmt: skip
    """Eq. 1 features of the ground patch at the image centre of one cloud.

    ``x_pc = [std(X), std(Y), std(Z), std(Nx), std(Ny), std(Nz)]`` (seed 000, Eq. 1) of the
    ``patch_size`` square around the point nearest the optical axis, aligned to the ground
    plane (module docstring: steps 1-9).

    Parameters
    ----------
    points : (M, 3) float, m, camera frame (x right, y down, z forward); NaN / inf rows are
        ignored.
    patch_size : side of the square patch, m.
    normal_radius : radius of the coarse normal at the patch centroid, m.
    fine_radius : radius of the per-point normals whose spread is measured, m.
    icp : refine the alignment by ICP against the ground plane.
    min_points : fewest finite points in the patch (and in the crop) for a result.

    Returns
    -------
    (6,) float64 in :data:`CLOUD_NAMES` order (m, m, m, 1, 1, 1), or ``None`` when the patch
    is too sparse (the caller drops and counts it).

    Raises
    ------
    ValueError: ``points`` not (M, 3) float, a radius or size not > 0, ``min_points`` < 3.
    """
    p = _check(points, patch_size, normal_radius, fine_radius, min_points)
    if len(p) < min_points:
        return None
    c = centre_index(p)
    if c < 0:
        return None
    half = 0.5 * patch_size
    reach = half * math.sqrt(2.0)
    patch = p[np.sum((p - p[c]) ** 2, axis=1) <= reach * reach]
    if len(patch) < min_points:
        return None
    centroid = patch.mean(axis=0)
    near = p[np.sum((p - centroid) ** 2, axis=1) <= normal_radius * normal_radius]
    if len(near) < 3:
        return None
    d = near - near.mean(axis=0)
    _, vecs = np.linalg.eigh(d.T @ d / len(near))
    normal = vecs[:, 0]
    if normal @ centroid > 0:  # make it point at the camera (origin)
        normal = -normal
    aligned = (patch - centroid) @ _ground_frame(centroid, normal).T
    if icp:
        aligned = _icp_to_ground(aligned, half, reach + half)
    margin = half + fine_radius
    local = aligned[(np.abs(aligned[:, 0]) <= margin) & (np.abs(aligned[:, 1]) <= margin)]
    inside = (np.abs(local[:, 0]) <= half) & (np.abs(local[:, 1]) <= half)
    if int(inside.sum()) < min_points:
        return None
    normals = _fine_normals(local, fine_radius)[inside]
    return np.concatenate([local[inside].std(axis=0), normals.std(axis=0)])


def cloud_patches(
    clouds: Sequence[NDArray[np.floating]], *, patch_size: float = 0.10,
    normal_radius: float = 0.05, fine_radius: float = 0.01, icp: bool = True,
    min_points: int = 50,
) -> tuple[F64, NDArray[np.bool_]]:  # fmt: skip
    """:func:`cloud_patch` of P clouds (each (M_i, 3) m, camera frame).

    Returns (features (P, 6) float64 in :data:`CLOUD_NAMES` order, valid (P,) bool); rows of
    too-sparse patches are all 0 with ``valid`` false.
    """
    feats = np.zeros((len(clouds), len(CLOUD_NAMES)))
    valid = np.zeros(len(clouds), dtype=np.bool_)
    for i, cloud in enumerate(clouds):
        row = cloud_patch(cloud, patch_size=patch_size, normal_radius=normal_radius,
                          fine_radius=fine_radius, icp=icp, min_points=min_points)  # fmt: skip
        if row is not None:
            feats[i], valid[i] = row, True
    return feats, valid


__all__ = ["CLOUD_NAMES", "centre_index", "cloud_patch", "cloud_patches"]
