"""LiDAR patterns and ray-cast returns against simple geometry."""

import numpy as np
import pytest
import trimesh

from rocksight.simulation.lidar import AVIA_FOV_DEG, SPINNING_ELEVATION_DEG, Viewpoint, scan, scan_directions
from rocksight.simulation.raycast import RayCaster


def test_rosette_stays_in_the_avia_field_of_view():
    d = scan_directions(np.random.default_rng(0), "rosette", 20000)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    az = np.rad2deg(np.arctan2(d[:, 1], d[:, 0]))
    el = np.rad2deg(np.arcsin(d[:, 2]))
    assert np.abs(az).max() <= AVIA_FOV_DEG[0] / 2 + 1e-9
    assert np.abs(el).max() <= AVIA_FOV_DEG[1] / 2 + 1e-9
    assert np.abs(az).max() > 0.95 * AVIA_FOV_DEG[0] / 2  # fills the field of view
    # non-repetitive: a second integration does not retrace the first
    d2 = scan_directions(np.random.default_rng(1), "rosette", 20000)
    assert not np.allclose(d[:100], d2[:100])


def test_spinning_pattern_elevations():
    d = scan_directions(np.random.default_rng(0), "spinning", 5000)
    el = np.rad2deg(np.arcsin(d[:, 2]))
    assert SPINNING_ELEVATION_DEG[0] - 0.5 < el.min() and el.max() < SPINNING_ELEVATION_DEG[1] + 0.5
    beams = np.linspace(*SPINNING_ELEVATION_DEG, 32)
    assert np.abs(el[:, None] - beams[None]).min(axis=1).max() < 0.3  # discrete beams
    az = np.rad2deg(np.arctan2(d[:, 1], d[:, 0]))
    assert az.min() < -170 and az.max() > 170  # all around


def test_viewpoint_rotation_points_the_sensor():
    vp = Viewpoint((0.0, 0.0, 1.0), yaw=np.pi / 2, pitch=-np.pi / 6)
    fwd = vp.R_world_lidar @ np.array([1.0, 0.0, 0.0])
    np.testing.assert_allclose(fwd, [0.0, np.cos(np.pi / 6), -0.5], atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(vp.R_world_lidar), 1.0)


def _plane_and_box():
    plane = trimesh.creation.box(extents=(40, 40, 0.02))
    plane.apply_translation((0, 0, -0.01))
    box = trimesh.creation.box(extents=(0.5, 2.0, 2.0))
    box.apply_translation((3.0, 0.0, 1.0))
    mesh = trimesh.util.concatenate([plane, box])
    return mesh, RayCaster(mesh.vertices, mesh.faces)


@pytest.mark.parametrize("sigma", [0.0, 0.02])
def test_returns_on_geometry_with_range_noise(sigma):
    mesh, caster = _plane_and_box()
    vps = [Viewpoint((0.0, 0.0, 0.6), 0.0, np.deg2rad(-20))]
    ret = scan(np.random.default_rng(0), caster, vps, pattern="rosette", n_target=20000, range_noise=sigma,
               min_range=0.3, max_range=8.0)
    assert len(ret) >= 20000
    # true points lie on the mesh: on the plane z=0 or on the box faces
    on_plane = np.abs(ret.xyz_true[:, 2]) < 1e-4
    on_box = (np.abs(ret.xyz_true[:, 0] - 2.75) < 1e-4) & ~on_plane
    assert (on_plane | on_box).mean() > 0.999
    assert ret.range_true.max() <= 8.0 + 1e-6 and ret.range_true.min() >= 0.3
    # noise is along the ray, with the specified sigma
    along = np.einsum("nc,nc->n", ret.xyz - ret.xyz_true, ret.direction)
    across = ret.xyz - ret.xyz_true - along[:, None] * ret.direction
    assert np.abs(across).max() < 1e-6
    if sigma == 0:
        assert np.abs(along).max() < 1e-6
    else:
        assert np.std(along) == pytest.approx(sigma, rel=0.05)
        assert abs(np.mean(along)) < 0.1 * sigma
    # occlusion: nothing returned from the ground hidden behind the box (first hit only)
    behind = on_plane & (ret.xyz_true[:, 0] > 3.3) & (np.abs(ret.xyz_true[:, 1]) < 0.5)
    assert not behind.any()
    # density falls with range: more ground points per m^2 near than far
    r = np.hypot(ret.xyz_true[on_plane, 0], ret.xyz_true[on_plane, 1])
    near = np.count_nonzero((r > 1.5) & (r < 2.0)) / (2.0**2 - 1.5**2)
    far = np.count_nonzero((r > 5.0) & (r < 5.5)) / (5.5**2 - 5.0**2)
    assert near > 3 * far


def test_scan_is_deterministic():
    _, caster = _plane_and_box()
    vps = [Viewpoint((0.0, 0.0, 0.6), 0.3, -0.3), Viewpoint((1.0, 1.0, 0.7), -0.5, -0.2)]
    kw = dict(pattern="rosette", n_target=3000, range_noise=0.01, min_range=0.3, max_range=10.0, wander=0.3)
    a = scan(np.random.default_rng(5), caster, vps, **kw)
    b = scan(np.random.default_rng(5), caster, vps, **kw)
    np.testing.assert_array_equal(a.xyz, b.xyz)
    assert set(np.unique(a.view)) == {0, 1}
