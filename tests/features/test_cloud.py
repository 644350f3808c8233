"""Eq. 1 cloud-patch features: golden values on planes, noise, corrugation; invariances."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from numpy.typing import NDArray

from terrainctl.features import cloud
from terrainctl.features._open3d import open3d
from terrainctl.features.cloud import (
    CLOUD_NAMES,
    _fine_normals,
    _icp_to_ground,
    _smallest_eigenvectors,
    centre_index,
    cloud_patch,
    cloud_patches,
)

F64 = NDArray[np.float64]
UNIFORM_STD = 0.10 / np.sqrt(12.0)  # std of a coordinate uniform over a 10 cm side


def grid(step: float = 0.0013, half: float = 0.10) -> F64:
    """Ground points (N, 2) m on a regular grid over ±half, one of them at (0, 0)."""
    k = np.arange(-round(half / step), round(half / step) + 1) * step
    gx, gy = np.meshgrid(k, k)
    return np.column_stack([gx.ravel(), gy.ravel()])


def scatter(n: int = 24_000, half: float = 0.10, seed: int = 0) -> F64:
    """Ground points (n, 2) m uniform over ±half, the first one at (0, 0)."""
    xy = np.random.default_rng(seed).uniform(-half, half, (n, 2))
    xy[0] = 0.0
    return xy


def view(
    xy: F64, height: Callable[[F64, F64], F64] | F64 | None = None, *, tilt_deg: float = 45.0,
    dist: float = 0.45, roll_deg: float = 0.0,
) -> NDArray[np.float32]:  # fmt: skip
    """Kinect-frame cloud (N, 3) float32 of the ground (X forward, Y left, Z up) seen from a
    camera whose optical axis hits (0, 0, 0) at ``dist`` m, ``tilt_deg`` below the horizon,
    rolled by ``roll_deg`` about the optical axis."""
    if height is None:
        z = np.zeros(len(xy))
    elif callable(height):
        z = height(xy[:, 0], xy[:, 1])
    else:
        z = height
    ground = np.column_stack([xy, z])
    t, r = np.radians(tilt_deg), np.radians(roll_deg)
    zc = np.array([np.cos(t), 0.0, -np.sin(t)])  # optical axis
    xc0 = np.array([0.0, -1.0, 0.0])  # image right
    yc0 = np.cross(zc, xc0)  # image down
    xc, yc = np.cos(r) * xc0 + np.sin(r) * yc0, -np.sin(r) * xc0 + np.cos(r) * yc0
    cam: NDArray[np.float32] = ((ground + dist * zc) @ np.stack([xc, yc, zc]).T).astype(np.float32)
    return cam


def rough(xy: F64) -> F64:
    """Deterministic rough ground (N,) m: oblique bumps of 1-3 mm plus 0.5 mm noise."""
    x, y = xy[:, 0], xy[:, 1]
    bumps = 0.003 * np.sin(2 * np.pi * (0.8 * x + 0.6 * y) / 0.05) + 0.001 * np.cos(
        2 * np.pi * (x - 2 * y) / 0.013
    )
    return bumps + np.random.default_rng(7).normal(0.0, 0.0005, len(x))


def feats(points: NDArray[np.float32], **kw: float | bool | int) -> F64:
    out = cloud_patch(points, **kw)  # type: ignore[arg-type]
    assert out is not None
    return out


def test_names() -> None:
    assert CLOUD_NAMES == ("std_x", "std_y", "std_z", "std_nx", "std_ny", "std_nz")


def test_centre_is_the_ray_nearest_the_optical_axis() -> None:
    # tan² = (x² + y²) / z²: 0.01, 0.0008, 0.0001, behind the camera
    pts = np.array([[0.1, 0, 1], [0.01, 0.01, 0.5], [0.0, 0.02, 2.0], [0, 0, -1.0]])
    assert centre_index(pts) == 2
    assert centre_index(np.array([[0.0, 0, -1], [1.0, 0, 0]])) == -1
    # a tie goes to the lowest row
    assert centre_index(np.array([[0.1, 0, 1], [0, 0.1, 1.0]])) == 0


@pytest.mark.parametrize("tilt", [30.0, 60.0])
def test_tilted_plane_is_levelled(tilt: float) -> None:
    f = feats(view(grid(), tilt_deg=tilt))
    std_x, std_y, std_z, std_nx, std_ny, std_nz = f
    assert std_z < 1e-4
    assert max(std_nx, std_ny, std_nz) < 1e-4
    assert std_x == pytest.approx(UNIFORM_STD, rel=0.05)
    assert std_y == pytest.approx(UNIFORM_STD, rel=0.05)


def test_gaussian_height_noise_gives_its_sigma() -> None:
    xy = scatter(30_000)
    sigma = 0.002
    z = np.random.default_rng(3).normal(0.0, sigma, len(xy))
    f = feats(view(xy, z, tilt_deg=40.0))
    assert f[2] == pytest.approx(sigma, rel=0.05)
    assert f[0] == pytest.approx(UNIFORM_STD, rel=0.05)
    assert f[1] == pytest.approx(UNIFORM_STD, rel=0.05)


def test_corrugation_spreads_the_normals_along_it() -> None:
    xy = grid()
    flat = feats(view(xy))
    # ridges across the viewing direction: slopes along X (forward), none along Y
    wavy = feats(view(xy, lambda x, _y: 0.001 * np.sin(2 * np.pi * x / 0.04)))
    assert max(flat[3:]) < 1e-5
    assert wavy[5] > 100 * max(flat[5], 1e-9)
    assert wavy[3] > 0.05
    assert wavy[3] > 100 * wavy[4]
    # std of a sampled sine of amplitude 1 mm, within 10 %
    assert wavy[2] == pytest.approx(0.001 / np.sqrt(2), rel=0.1)


def test_nan_and_inf_rows_are_ignored() -> None:
    pts = view(grid(0.002), rough(grid(0.002)))
    dirty = np.insert(pts, [0, 10, 500, 500, len(pts)], np.nan, axis=0)
    dirty[10, 1] = np.inf
    np.testing.assert_array_equal(feats(dirty), feats(pts))


def test_too_sparse_returns_none() -> None:
    assert cloud_patch(view(grid(0.02))) is None  # 11 × 11 points in the 10 cm square
    assert cloud_patch(np.full((500, 3), np.nan, np.float32)) is None
    behind = view(grid(0.002))
    behind[:, 2] *= -1
    assert cloud_patch(behind) is None
    assert cloud_patch(view(grid(0.02)), min_points=10) is not None


def test_rotation_about_the_optical_axis_changes_nothing() -> None:
    xy = scatter(24_000, seed=1)
    z = rough(xy)
    ref = feats(view(xy, z))
    assert ref[2] > 1e-3 and ref[3] > 0.05  # a genuinely rough, anisotropic patch
    for roll in (37.0, -110.0, 180.0, 251.3):
        np.testing.assert_allclose(feats(view(xy, z, roll_deg=roll)), ref, rtol=1e-6)


def test_other_viewpoints_of_the_same_spot() -> None:
    # tilt, range and roll all change: a rigid motion of the patch in the camera frame
    xy = scatter(24_000, seed=1)
    z = rough(xy)
    ref = feats(view(xy, z))
    for tilt, dist, roll in [(60.0, 0.50, 37.0), (35.0, 0.40, -110.0), (52.0, 0.62, 8.0)]:
        other = feats(view(xy, z, tilt_deg=tilt, dist=dist, roll_deg=roll))
        # Z and hence std(Z), std(nz) and the total in-plane normal spread are the same ...
        np.testing.assert_allclose(other[[2, 5]], ref[[2, 5]], rtol=5e-4)
        spread = np.hypot(other[3], other[4])
        assert spread == pytest.approx(np.hypot(ref[3], ref[4]), rel=5e-4)
        # ... the in-plane axes turn by ~10 mrad (module docstring, step 5)
        np.testing.assert_allclose(other, ref, rtol=0.02)


def test_icp_levels_a_misaligned_plane() -> None:
    xy = scatter(8000, half=0.07)
    a, b = np.radians(3.0), np.radians(-2.0)
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    plane = np.column_stack([xy, np.zeros(len(xy))]) @ (ry @ rx).T
    assert np.abs(plane[:, 2]).max() > 3e-3
    levelled = _icp_to_ground(plane, 0.05, 0.12)
    assert np.abs(levelled[:, 2]).max() < 1e-9


def test_icp_refines_a_coarse_normal() -> None:
    # a 4 mm neighbourhood of a noisy plane gives a poor coarse normal; ICP levels the patch
    xy = scatter(30_000, seed=2)
    sigma = 0.001
    pts = view(xy, np.random.default_rng(4).normal(0.0, sigma, len(xy)), tilt_deg=50.0)
    with_icp = feats(pts, normal_radius=0.004)
    without = feats(pts, normal_radius=0.004, icp=False)
    assert with_icp[2] == pytest.approx(sigma, rel=0.05)
    assert without[2] > 1.5 * sigma


def test_deterministic_and_thread_limit_restored() -> None:
    o3d = open3d()
    pts = view(scatter(20_000, seed=5), rough(scatter(20_000, seed=5)), roll_deg=12.0)
    before = o3d.utility.get_max_threads()
    runs = [feats(pts) for _ in range(3)]
    assert o3d.utility.get_max_threads() == before
    for r in runs[1:]:
        np.testing.assert_array_equal(r, runs[0])


def test_batch_marks_invalid_rows() -> None:
    good = view(grid(0.002))
    out, valid = cloud_patches([good, view(grid(0.02)), good])
    assert out.shape == (3, 6) and out.dtype == np.float64
    assert valid.tolist() == [True, False, True]
    np.testing.assert_array_equal(out[1], np.zeros(6))
    np.testing.assert_array_equal(out[0], feats(good))
    empty, none_valid = cloud_patches([])
    assert empty.shape == (0, 6) and none_valid.shape == (0,)


@pytest.mark.parametrize(
    ("points", "kw", "match"),
    [
        (np.zeros((10, 2), np.float32), {}, "shape"),
        (np.zeros((10, 3), np.int32), {}, "floating"),
        (np.zeros((10, 3), np.float32), {"patch_size": 0.0}, "patch_size"),
        (np.zeros((10, 3), np.float32), {"fine_radius": float("nan")}, "fine_radius"),
        (np.zeros((10, 3), np.float32), {"normal_radius": -1.0}, "normal_radius"),
        (np.zeros((10, 3), np.float32), {"min_points": 2}, "min_points"),
        (np.zeros((10, 3), np.float32), {"min_points": 5.0}, "integer"),
    ],
)
def test_bad_input_raises(points: F64, kw: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        cloud_patch(points, **kw)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- Open3D reference
# The previous implementation, kept here: Open3D's own ICP (KD-tree correspondences) and
# estimate_normals over the whole crop + margin; the fast path must give the same features.


def icp_open3d(aligned: F64, max_dist: float, half_extent: float) -> F64:
    o3d = open3d()
    reg = o3d.pipelines.registration
    source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(aligned))
    criteria = reg.ICPConvergenceCriteria(relative_fitness=cloud.ICP_TOL,
                                          relative_rmse=cloud.ICP_TOL,
                                          max_iteration=cloud.ICP_MAX_ITER)  # fmt: skip
    with cloud._one_thread():
        result = reg.registration_icp(source, cloud._ground_grid(half_extent), max_dist,
                                      np.eye(4), reg.TransformationEstimationPointToPlane(),
                                      criteria)  # fmt: skip
    t = np.asarray(result.transformation)
    out: F64 = aligned @ t[:3, :3].T + t[:3, 3]
    return out


def normals_open3d(local: F64, radius: float) -> F64:
    o3d = open3d()
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(local))
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamRadius(radius))
    pc.orient_normals_to_align_with_direction(np.array([0.0, 0.0, 1.0]))
    out: F64 = np.asarray(pc.normals)
    return out


def aligned_patch(seed: int) -> F64:
    """A rough, tilted, offset 14 cm ground patch (N, 3) m, ground frame."""
    xy = scatter(12_000, half=0.07, seed=seed)
    a, b = np.radians(2.0), np.radians(-1.5)
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    out: F64 = np.column_stack([xy, rough(xy) + 0.002]) @ (ry @ rx).T
    return out


@pytest.mark.parametrize("seed", [0, 1])
def test_icp_matches_open3d_registration_icp(seed: int) -> None:
    patch = aligned_patch(seed)
    far = patch.copy()
    far[:40, 2] += 0.08  # outliers beyond the 5 cm correspondence distance
    for pts in (patch, far):
        np.testing.assert_allclose(_icp_to_ground(pts, 0.05, 0.12),
                                   icp_open3d(pts, 0.05, 0.12), rtol=0, atol=1e-13)  # fmt: skip


def test_fine_normals_match_open3d_estimate_normals() -> None:
    local = aligned_patch(2)
    local = np.vstack([local, [[0.5, 0.5, 0.0], [0.5, 0.505, 0.0]]])  # 2 lone points
    query = np.abs(local[:, 0]) <= 0.04
    query[-2:] = True
    ours = _fine_normals(local, query, 0.01)
    ref = normals_open3d(local, 0.01)[query]
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-11)
    np.testing.assert_array_equal(ours[-2:], [[0.0, 0.0, 1.0]] * 2)  # fewer than 3 neighbours


def test_smallest_eigenvectors_hand_cases() -> None:
    rng = np.random.default_rng(0)
    q = np.linalg.qr(rng.normal(size=(50, 3, 3)))[0]
    evals = np.sort(rng.uniform(0.0, 1.0, (50, 3)), axis=1)
    evals[:10, 0] = 0.0  # exactly planar neighbourhoods
    evals[10:20, 1] = evals[10:20, 0] * (1 + 1e-9)  # a line: two equal small eigenvalues
    cov = np.einsum("kij,kj,klj->kil", q, evals, q)
    got = _smallest_eigenvectors(cov)
    want = q[:, :, 0]
    good = slice(20, 50)
    np.testing.assert_allclose(np.abs((got[good] * want[good]).sum(axis=1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.abs((got[:10] * want[:10]).sum(axis=1)), 1.0, atol=1e-12)
    # the line: any unit vector in the plane of the two small eigenvalues
    np.testing.assert_allclose(np.abs((got[10:20] * q[10:20, :, 2]).sum(axis=1)), 0.0, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-12)
    special = np.array([np.zeros((3, 3)), np.diag([2.0, 1.0, 3.0]), np.diag([1.0, 1.0, 1.0]),
                        np.diag([0.5, 2.0, 2.0])])  # fmt: skip
    np.testing.assert_array_equal(_smallest_eigenvectors(special),
                                  [[0, 0, 1], [0, 1, 0], [0, 0, 1], [1, 0, 0]])  # fmt: skip


def test_cloud_patch_matches_the_open3d_reference(monkeypatch: pytest.MonkeyPatch) -> None:
    from terrainctl.core.terrains import TERRAINS
    from terrainctl.synthetic.walas12_vision import vision_spot

    spots = [vision_spot(TERRAINS[k], session=0, spot=k, light="daylight", seed=0)[0]
             for k in (2, 8)]  # fmt: skip
    spots.append(view(scatter(24_000, seed=1), rough(scatter(24_000, seed=1)), roll_deg=20.0))
    fast = [feats(p) for p in spots]
    monkeypatch.setattr(cloud, "_icp_to_ground", icp_open3d)
    monkeypatch.setattr(cloud, "_fine_normals",
                        lambda local, query, r: normals_open3d(local, r)[query])  # fmt: skip
    for p, f in zip(spots, fast, strict=True):
        np.testing.assert_allclose(f, feats(p), rtol=0, atol=1e-9)
        np.testing.assert_allclose(f, feats(p), rtol=1e-9)
