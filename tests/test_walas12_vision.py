"""Preset walas12's Kinect model: message shapes, stamps, sensor physics, complementarity."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from terrainctl.core.terrains import TERRAINS
from terrainctl.io.synth_writer import write_manifest, write_recording
from terrainctl.stages.ingest import ingest
from terrainctl.synthetic.streams import Stream, SynthRecording
from terrainctl.synthetic.walas12_surface import GRID_N, SURFACE, surface
from terrainctl.synthetic.walas12_vision import (
    BF,
    DISP_STEP_PX,
    RGB_H,
    RGB_W,
    Pose,
    kinect_cloud,
    planck_rgb,
    vision_session,
    vision_spot,
)

T0 = 1_700_000_000 * 10**9
FLAT = np.zeros((GRID_N, GRID_N))


@pytest.fixture(scope="module")
def grit() -> list[Stream]:
    return vision_session("grit", session=1, n_spots=2, light="daylight", seed=7, t0_ns=T0)


def _finite(cloud: np.ndarray) -> np.ndarray:
    return cloud[np.isfinite(cloud).all(axis=1)].astype(np.float64)


def _plane_residual(cloud: np.ndarray) -> float:
    """m, std of the points' distance to their least-squares plane."""
    pts = _finite(cloud)
    pts -= pts.mean(axis=0)
    normal = np.linalg.eigh(np.cov(pts.T))[1][:, 0]
    return float((pts @ normal).std())


def _hsv_mean(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV).reshape(-1, 3).mean(axis=0)


def test_session_topics_shapes_and_stamps(grit: list[Stream]) -> None:
    info, rgb, cloud = grit
    assert [s.topic for s in grit] == ["/kinect/camera_info", "/kinect/rgb", "/kinect/points"]
    assert [s.kind for s in grit] == ["camera_info", "image", "cloud"]
    assert {s.frame_id for s in grit} == {"kinect_depth"}
    assert info.t_ns.tolist() == [T0]
    assert (info.fields["width"], info.fields["height"]) == (160, 120)
    np.testing.assert_array_equal(info.fields["k"], [525, 0, 79.5, 0, 525, 59.5, 0, 0, 1])
    want = [T0, T0 + 500_000_000]
    assert rgb.t_ns.tolist() == want and cloud.t_ns.tolist() == want
    assert rgb.fields["encoding"] == "rgb8"
    assert rgb.fields["data"].shape == (2, RGB_H, RGB_W, 3) and rgb.fields["data"].dtype == np.uint8
    assert len(cloud.fields["points"]) == 2
    for pts in cloud.fields["points"]:
        assert pts.dtype == np.float32 and pts.ndim == 2 and pts.shape[1] == 3
        z = _finite(pts)[:, 2]
        assert z.min() > 0.45 and z.max() < 0.75  # ground ~0.57 m away on the optical axis


def test_nan_fraction_is_plausible_and_higher_in_daylight(grit: list[Stream]) -> None:
    for pts in grit[2].fields["points"]:
        assert 0.005 < np.isnan(pts[:, 0]).mean() < 0.25
    day, _ = vision_spot("rocks", session=0, spot=0, light="daylight", seed=2)
    fluo, _ = vision_spot("rocks", session=0, spot=0, light="fluorescent", seed=2)
    assert 0.01 < np.isnan(fluo[:, 0]).mean() < np.isnan(day[:, 0]).mean() < 0.35


def test_cloud_holds_a_full_density_patch_around_the_optical_axis() -> None:
    pose = Pose(0.40, np.radians(45.0))
    cloud = kinect_cloud(FLAT, pose, np.random.default_rng(0), dropout=0.0)
    centre, rot = pose.frame()
    ground = centre + _finite(cloud) @ rot.T  # back to the ground frame, spot at the origin
    assert len(ground) == len(cloud)  # flat, no dropouts: every point returned
    assert np.abs(ground[:, :2]).max() < 0.0665  # cropped to ±6.5 cm
    cells = np.floor(ground[:, :2] / 0.01).astype(int)
    inside = (np.abs(ground[:, 0]) < 0.05) & (np.abs(ground[:, 1]) < 0.05)
    _, counts = np.unique(cells[inside], axis=0, return_counts=True)
    # 10×10 cm at 0.566 m and 45°: (525 / 0.566)² · sin 45° ≈ 61 points per cm²
    assert len(counts) == 100 and counts.min() >= 40 and 5000 < inside.sum() < 7500


def test_depth_noise_grows_with_range_squared() -> None:
    sd = []
    for height in (0.5, 1.0):
        cloud = kinect_cloud(FLAT, Pose(height, np.pi / 2), np.random.default_rng(1), dropout=0.0)
        z = _finite(cloud)[:, 2]
        sd.append(float((z - height).std()))
        disparity = BF / z / DISP_STEP_PX  # quantised: whole 1/8 px steps
        np.testing.assert_allclose(disparity, np.round(disparity), atol=2e-3)
    assert 0.0003 < sd[0] < 0.0012
    assert 3.0 < sd[1] / sd[0] < 5.5  # ∝ z²: 4


def test_same_arguments_give_identical_arrays() -> None:
    a, b, c = (vision_session("sand", session=0, n_spots=1, light="fluorescent", seed=s, t0_ns=0)
               for s in (5, 5, 6))  # fmt: skip
    np.testing.assert_array_equal(a[1].fields["data"], b[1].fields["data"])
    np.testing.assert_array_equal(a[2].fields["points"][0], b[2].fields["points"][0])
    assert not np.array_equal(a[1].fields["data"], c[1].fields["data"])


def test_rubber_tiles_share_shape_but_not_colour() -> None:
    green, black = SURFACE["green_rubber_tiles"], SURFACE["black_rubber_tiles"]
    assert green.shape is black.shape and green.dropout == black.dropout
    draws = [
        [surface(p, np.random.default_rng(k)).height for k in range(3)] for p in (green, black)
    ]
    np.testing.assert_array_equal(draws[0], draws[1])  # the same height model, draw for draw
    (cg, ig), (cb, ib) = (vision_spot(t, session=0, spot=0, light="fluorescent", seed=4)
                          for t in ("green_rubber_tiles", "black_rubber_tiles"))  # fmt: skip
    assert abs(_plane_residual(cg) / _plane_residual(cb) - 1) < 0.35
    hg, hb = _hsv_mean(ig), _hsv_mean(ib)
    assert 40 < hg[0] < 65  # OpenCV hue (0..180): green
    assert hg[1] > hb[1] + 50 and hg[2] > hb[2] + 10  # black: unsaturated and darker


def test_pebbles_and_ceramic_tiles_share_texture_but_not_shape() -> None:
    pebbles, ceramic = SURFACE["pebbles"], SURFACE["ceramic_tiles"]
    assert pebbles.look is ceramic.look
    rms = [np.mean([surface(p, np.random.default_rng(k)).height.std() for k in range(3)])
           for p in (pebbles, ceramic)]  # fmt: skip
    assert rms[0] > 0.003 and rms[1] < 0.001
    (cp, _), (cc, _) = (vision_spot(t, session=0, spot=0, light="daylight", seed=4)
                        for t in ("pebbles", "ceramic_tiles"))  # fmt: skip
    assert _plane_residual(cp) > 3 * _plane_residual(cc)


def test_fluorescent_light_warms_and_saturates_grey_ground() -> None:
    ratio, sat = {}, {}
    for light in ("daylight", "fluorescent"):
        image = vision_spot("concrete_ground", session=0, spot=0, light=light, seed=9)[1]
        mean = image.reshape(-1, 3).mean(axis=0)
        ratio[light] = mean[0] / mean[2]
        sat[light] = _hsv_mean(image)[1]
    assert ratio["fluorescent"] > ratio["daylight"] + 0.1
    assert sat["fluorescent"] > sat["daylight"]


def test_black_body_colours() -> None:
    warm, d65 = planck_rgb(3000.0), planck_rgb(6500.0)
    assert warm[0] > 1.8 and warm[2] < 0.45  # incandescent: red, little blue
    assert np.all(np.abs(d65 - 1.0) < 0.1)  # ~neutral


def test_bad_terrain_or_light_is_refused() -> None:
    with pytest.raises(ValueError, match="terrain 'lava'"):
        vision_session("lava", session=0, n_spots=1, light="daylight", seed=0, t0_ns=0)
    with pytest.raises(ValueError, match="light 'led'"):
        vision_session("sand", session=0, n_spots=1, light="led", seed=0, t0_ns=0)
    assert set(SURFACE) == set(TERRAINS)


def test_session_writes_small_files_that_ingest(grit: list[Stream], tmp_path: Path) -> None:
    rec = SynthRecording("grit_s1", "grit", grit, group="s1")
    path = write_recording(rec, tmp_path / "ds", "mcap")
    write_manifest(tmp_path / "ds", [(path, rec)])
    assert path.stat().st_size < 2 * 250_000  # per spot: 58 kB image + ≤ 150 kB cloud
    (row,) = ingest(tmp_path / "ds", tmp_path / "cap").recordings
    assert row["error"] is None, row["error"]
    assert dict(row["tables"]) == {"rgb": 2, "cloud": 2, "camera_info": 1}
