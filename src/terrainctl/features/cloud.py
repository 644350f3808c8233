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
   only composing the tilts adds a second-order yaw). It converges in 2-5 iterations. The
   loop is ``registration_icp``'s, each step Open3D's ``compute_transformation``; the
   nearest grid node of a point is found by rounding its X, Y to the grid (the grid is
   regular: a KD-tree finds the same node, at ~90 % of ICP's time). It runs with one Open3D
   thread: with two, its parallel reductions gave different bits run to run.
7. **Crop** to ``|X|, |Y| <= patch_size / 2``; fewer than ``min_points`` points → ``None``.
8. **Fine normals**: Open3D's ``estimate_normals`` estimator with
   ``KDTreeSearchParamRadius(fine_radius)``, oriented to +Z
   (``orient_normals_to_align_with_direction``), for the cropped points, each seeing its
   neighbours in the crop plus a ``fine_radius`` margin (normals of the crop alone are biased
   at its border: on walas12 clouds the normal spreads came out 5-17 % larger). Only the
   cropped points' normals are computed, from one SciPy KD-tree pair query over crop + margin
   (:func:`_fine_normals`; same neighbours, same covariance, features within 3e-15 m / 1e-13
   relative of Open3D's own ``estimate_normals`` on walas12 clouds). A point with fewer than 3
   neighbours gets Open3D's fallback normal (0, 0, 1).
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
    """Point-to-plane ICP of ``aligned`` (N, 3) m against the plane Z = 0 → (N, 3) m.

    Open3D's ``registration_icp`` loop (correspondences, ``compute_transformation``, the
    same stopping rule on fitness and RMSE) with the ground grid's nearest node found by
    rounding: the grid is regular, so its KD-tree search (~90 % of the time) gives the same
    node.
    """
    o3d = open3d()
    reg = o3d.pipelines.registration
    target = _ground_grid(half_extent)
    n = math.ceil(half_extent / GRID_STEP)
    estimation = reg.TransformationEstimationPointToPlane()
    source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(aligned))
    moving = np.asarray(source.points)  # a view: follows ``source.transform``
    limit = max_dist * max_dist

    def match() -> tuple[Any, float, float]:
        """Correspondences (source row, grid node), fitness, inlier RMSE (m)."""
        ix = np.clip(np.rint(moving[:, 0] / GRID_STEP), -n, n)
        iy = np.clip(np.rint(moving[:, 1] / GRID_STEP), -n, n)
        d2 = (moving[:, 0] - ix * GRID_STEP) ** 2 + (moving[:, 1] - iy * GRID_STEP) ** 2
        d2 += moving[:, 2] ** 2
        ok = d2 < limit  # nanoflann keeps distances strictly below the radius
        rows = np.flatnonzero(ok)
        node = (iy[ok] + n) * (2 * n + 1) + (ix[ok] + n)
        pairs = np.column_stack([rows, node]).astype(np.int32)
        if not len(rows):
            return pairs, 0.0, 0.0
        return pairs, len(rows) / len(moving), math.sqrt(float(d2[ok].sum()) / len(rows))

    transformation = np.eye(4)
    with _one_thread():
        pairs, fitness, rmse = match()
        for _ in range(ICP_MAX_ITER):
            corres = o3d.utility.Vector2iVector(pairs)
            update = np.asarray(estimation.compute_transformation(source, target, corres))
            transformation = update @ transformation
            source.transform(update)
            previous = (fitness, rmse)
            pairs, fitness, rmse = match()
            if abs(previous[0] - fitness) < ICP_TOL and abs(previous[1] - rmse) < ICP_TOL:
                break
    t = transformation
    moved: F64 = aligned @ t[:3, :3].T + t[:3, 3]
    return moved


def _fine_normals(local: F64, query: NDArray[np.bool_], radius: float) -> F64:
    """Normals (Q, 3) of the ``query`` rows of ``local`` (N, 3) m, neighbours from all of it.

    Open3D's ``estimate_normals(KDTreeSearchParamRadius(radius))`` then
    ``orient_normals_to_align_with_direction(+Z)``, for the queried points only: the
    neighbours are the points within ``radius`` (the point itself included), the covariance
    is formed from the neighbourhood's mean moments as Open3D forms it, the normal is the
    eigenvector of its smallest eigenvalue, flipped to ``nz >= 0``; fewer than 3 neighbours
    (or a zero covariance) give (0, 0, 1). All neighbour pairs come from one SciPy KD-tree
    query (Open3D searches point by point and has no call for a subset of query points).
    The one difference: a neighbour at exactly ``radius`` counts here (SciPy's ``<=``), not
    in Open3D (``<``); distances are real measurements, so no cloud has met it.
    """
    from scipy.sparse import coo_array
    from scipy.spatial import cKDTree

    rows = np.flatnonzero(query)
    pairs = cKDTree(local).query_pairs(radius, output_type="ndarray")
    x, y, z = local[:, 0], local[:, 1], local[:, 2]
    moments = np.column_stack([np.ones(len(local)), x, y, z, x * x, x * y, x * z, y * y,
                               y * z, z * z])  # fmt: skip
    # each pair adds each point's moments to the other's sums
    near = coo_array((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(local),) * 2)
    sums = (moments + near @ moments + near.T @ moments)[rows]
    count = sums[:, 0]
    c = sums[:, 1:] / count[:, None]
    cov = np.empty((len(rows), 3, 3))
    cov[:, 0, 0] = c[:, 3] - c[:, 0] * c[:, 0]
    cov[:, 1, 1] = c[:, 6] - c[:, 1] * c[:, 1]
    cov[:, 2, 2] = c[:, 8] - c[:, 2] * c[:, 2]
    cov[:, 0, 1] = cov[:, 1, 0] = c[:, 4] - c[:, 0] * c[:, 1]
    cov[:, 0, 2] = cov[:, 2, 0] = c[:, 5] - c[:, 0] * c[:, 2]
    cov[:, 1, 2] = cov[:, 2, 1] = c[:, 7] - c[:, 1] * c[:, 2]
    normals = _smallest_eigenvectors(cov)
    normals[count < 3] = (0.0, 0.0, 1.0)
    normals[normals[:, 2] < 0] *= -1.0
    return normals


def _smallest_eigenvectors(cov: F64) -> F64:
    """Unit eigenvectors (K, 3) of the smallest eigenvalue of symmetric ``cov`` (K, 3, 3).

    Closed form (eigenvalues from the characteristic cubic, the eigenvector as the longest
    cross product of two rows of ``cov - λ I``), ~10x faster than batched ``eigh`` on 3 × 3
    matrices; rows where that is ill-conditioned (the product of the other two eigenvalues'
    gaps to the smallest below ~1e-6 of the largest eigenvalue squared: a line, not a
    surface) go to ``numpy.linalg.eigh``. A zero matrix gives (0, 0, 1), a diagonal
    one the axis of its smallest entry (the last of equal ones), as Open3D.
    """
    scale = np.abs(cov).reshape(len(cov), 9).max(axis=1)
    zero = scale == 0
    a = cov / np.where(zero, 1.0, scale)[:, None, None]
    q = np.trace(a, axis1=1, axis2=2) / 3.0
    b = a - q[:, None, None] * np.eye(3)
    p = np.sqrt((b * b).sum(axis=(1, 2)) / 6.0)
    flat = p == 0  # a multiple of the identity
    b00, b11, b22 = b[:, 0, 0], b[:, 1, 1], b[:, 2, 2]
    b01, b02, b12 = b[:, 0, 1], b[:, 0, 2], b[:, 1, 2]
    det = (b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02)
           + b02 * (b01 * b12 - b11 * b02)) / np.where(flat, 1.0, p) ** 3  # fmt: skip
    angle = np.arccos(np.clip(0.5 * det, -1.0, 1.0)) / 3.0
    smallest = q + 2.0 * p * np.cos(angle + 2.0 * np.pi / 3.0)
    m = a - smallest[:, None, None] * np.eye(3)
    crosses = np.stack([np.cross(m[:, 0], m[:, 1]), np.cross(m[:, 0], m[:, 2]),
                        np.cross(m[:, 1], m[:, 2])], axis=1)  # fmt: skip
    length2 = (crosses * crosses).sum(axis=2)
    best = np.argmax(length2, axis=1)
    pick = np.arange(len(cov))
    out: F64 = crosses[pick, best] / np.sqrt(np.maximum(length2[pick, best], 1e-300))[:, None]
    shaky = ~zero & (length2[pick, best] < 1e-12)
    if shaky.any():
        out[shaky] = np.linalg.eigh(a[shaky])[1][:, :, 0]
    diagonal = ~zero & (np.abs(a[:, [0, 0, 1], [1, 2, 2]]).max(axis=1) == 0)
    if diagonal.any():
        d = np.diagonal(a[diagonal], axis1=1, axis2=2)
        axis = np.where((d[:, 0] < d[:, 1]) & (d[:, 0] < d[:, 2]), 0,
                        np.where((d[:, 1] < d[:, 0]) & (d[:, 1] < d[:, 2]), 1, 2))  # fmt: skip
        out[diagonal] = np.eye(3)[axis]
    out[zero] = (0.0, 0.0, 1.0)
    return out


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
    normals = _fine_normals(local, inside, fine_radius)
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
