"""Support-surface estimate (the protrusion prior) on shapes with known heights."""

import numpy as np
import pytest

from rocksight.segmentation import ground
from rocksight.segmentation.ground import _local_plane, _smooth, ground_model, up_direction


def _sloped_ground_with_block(rng, slope=0.05, noise=0.005):
    xy = rng.uniform(-3, 3, (60000, 2))
    z = slope * xy[:, 0] + 0.05 * np.sin(xy[:, 1]) + rng.normal(0, noise, len(xy))
    block = np.all(np.abs(xy - [0.5, 0.5]) < 0.4, axis=1)
    z[block] += 0.3  # a 0.8 m wide, 0.3 m tall flat-topped block
    return np.column_stack([xy, z]), block


def test_heights_above_a_sloped_noisy_ground():
    rng = np.random.default_rng(0)
    xyz, block = _sloped_ground_with_block(rng)
    normals = np.tile([0.0, 0.0, 1.0], (len(xyz), 1))
    model = ground_model(xyz, normals, cell=0.1, window=0.15)
    assert np.allclose(model.up, [0, 0, 1])
    assert abs(np.median(model.height[~block])) < 0.01
    assert np.percentile(np.abs(model.height[~block]), 95) < 0.03
    assert abs(np.median(model.height[block]) - 0.3) < 0.03
    assert 0.003 < model.noise < 0.012  # the 5 mm noise, roughly


def test_up_direction_follows_a_tilted_camera_frame():
    # a ground plane seen from a camera: its normal is -y (optical frame: y down)
    n = np.tile([0.0, -1.0, 0.05], (1000, 1))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    up = up_direction(n)
    assert abs(abs(up[1]) - 1) < 0.01
    assert np.allclose(up_direction(np.tile([0.0, 0.0, 1.0], (10, 1))), [0, 0, 1])


def test_up_points_towards_the_camera_in_a_camera_frame_cloud():
    # optical frame: the ground 1 m below the camera is the plane y = +1, its up is -y
    n = np.tile([0.0, 1.0, 0.0], (100, 1))
    up = up_direction(n, centroid=np.array([0.0, 1.0, 3.0]))
    np.testing.assert_allclose(up, [0.0, -1.0, 0.0])


def test_up_in_a_camera_frame_when_a_rock_faces_the_camera():
    # optical frame, camera pitched 60 deg down: the ground normal is (0, -sin 60, -cos 60); a rock face
    # filling 60 % of the frame faces the camera (normal -z), so the dominant normal axis is the view axis
    rng = np.random.default_rng(0)
    g = np.array([0.0, -np.sin(np.radians(60)), -np.cos(np.radians(60))])
    normals = np.vstack([np.tile(g, (400, 1)), np.tile([0.0, 0.0, -1.0], (600, 1))])
    points = np.column_stack([rng.uniform(-0.2, 0.2, (1000, 2)), rng.uniform(0.5, 0.9, 1000)])
    up = up_direction(normals, points=points)
    assert up @ g > 0.99
    # the same normals in a world frame (points around the origin, not all in front of it): +z
    world = points - points.mean(axis=0)
    assert not np.allclose(up_direction(normals, points=world), g)


def test_noise_ignores_points_far_below_the_surface():
    rng = np.random.default_rng(1)
    xyz, block = _sloped_ground_with_block(rng)
    far_below = rng.random(len(xyz)) < 0.03  # multipath / points under a canopy: 0.3 m under the ground
    xyz[far_below, 2] -= 0.3
    model = ground_model(xyz, np.tile([0.0, 0.0, 1.0], (len(xyz), 1)), cell=0.1, window=0.15)
    ground = ~block & ~far_below
    assert abs(np.median(model.height[ground])) < 0.01  # the surface is not dragged down (was 0.28 m)
    assert abs(np.median(model.height[block & ~far_below]) - 0.3) < 0.03
    assert model.noise < 0.012  # the 5 mm noise, not the outliers (an RMS of h < 0 gives 7.5 cm)


def _close_range_soil_with_pebbles(rng, noise=0.001, relief=0.003):
    """A 0.6 m soil patch at close range (2 cm cells): 1 mm white noise, 3 mm relief correlated over ~2 cm
    (clods; block-matching stereo's correlated noise looks the same), 1 cm pebbles and a 12 cm rock."""
    from scipy.ndimage import gaussian_filter, map_coordinates
    from scipy.spatial import cKDTree

    xy = rng.uniform(-0.3, 0.3, (80000, 2))
    field = gaussian_filter(rng.normal(0, 1, (150, 150)), 4.0)
    field *= relief / field.std()
    z = (0.01 * np.sin(6.0 * xy[:, 0]) + map_coordinates(field, (xy.T + 0.3) / 0.6 * 149, order=1)
         + rng.normal(0, noise, len(xy)))
    d, _ = cKDTree(rng.uniform(-0.3, 0.3, (200, 2))).query(xy)
    pebble = d < 0.015  # domes 1 cm high, 3 cm across
    z[pebble] += 0.01 * np.sqrt(1 - (d[pebble] / 0.015) ** 2)
    r = np.linalg.norm(xy - [0.1, 0.0], axis=1)
    rock = r < 0.08
    z[rock] += 0.10 * np.sqrt(1 - (r[rock] / 0.08) ** 2) + 0.02
    pebble &= ~rock
    return np.column_stack([xy, z]), pebble, rock


def test_the_ground_band_holds_the_grounds_own_relief():
    # Pebbles of 1 cm on ground with 3 mm of relief at the cell scale and 1 mm of noise within a cell: a
    # noise-only peeling tolerance (3 in-cell sigmas) runs the surface under the relief and the band leaves
    # the pebbles out; the relief-aware one keeps most of them ground while the rock still stands out.
    rng = np.random.default_rng(3)
    xyz, pebble, rock = _close_range_soil_with_pebbles(rng)
    normals = np.tile([0.0, 0.0, 1.0], (len(xyz), 1))
    relief = ground_model(xyz, normals, cell=0.02, window=0.04, relief_sigmas=3.0)
    noise_only = ground_model(xyz, normals, cell=0.02, window=0.04)  # the default: noise alone
    band = lambda m: m.height <= 2.5 * m.noise
    assert np.mean(band(relief)[pebble]) > 0.8
    assert np.mean(band(relief)[pebble]) > np.mean(band(noise_only)[pebble]) + 0.1
    assert np.mean(band(relief)[~pebble & ~rock]) > 0.99
    assert np.median(relief.height[rock]) > 0.08  # the rock is 2-12 cm above the soil: still protruding
    assert np.mean(band(relief)[rock]) < 0.05


def _ground_with_wide_top(rng, noise=0.005):
    """A 1.6 m square flat-topped block, 0.25 m tall (10 smoothing windows wide), and a 1.2 m wide pocket of
    ground at ground level enclosed by a 0.3 m wall ring, on a gently sloped field with noise."""
    xy = rng.uniform(-4, 4, (120000, 2))
    z = 0.03 * xy[:, 0] + rng.normal(0, noise, len(xy))
    top = np.all(np.abs(xy - [-1.5, 0.0]) < 0.8, axis=1)
    z[top] += 0.25
    d = np.max(np.abs(xy - [1.8, 0.0]), axis=1)  # a square ring wall, 0.2 m thick, round a pocket
    wall = (d >= 0.6) & (d < 0.8)
    z[wall] += 0.3
    pocket = d < 0.5
    return np.column_stack([xy, z]), top, pocket


def test_a_raised_top_wider_than_the_window_is_not_ground():
    # Peeling stalls at the rim of a top many windows wide: without the island test its whole top is
    # "ground" (height ~0); with it the top stands 0.25 m above the surface, the pocket of ground inside the
    # wall ring (an island at the ground's level) stays ground, and the open field is unchanged.
    rng = np.random.default_rng(5)
    xyz, top, pocket = _ground_with_wide_top(rng)
    normals = np.tile([0.0, 0.0, 1.0], (len(xyz), 1))
    plain = ground_model(xyz, normals, cell=0.1, window=0.15)
    islands = ground_model(xyz, normals, cell=0.1, window=0.15, island_height=0.05)
    inner = top & np.all(np.abs(xyz[:, :2] - [-1.5, 0.0]) < 0.6, axis=1)
    assert abs(np.median(plain.height[inner])) < 0.03  # the failure the test is for
    assert abs(np.median(islands.height[inner]) - 0.25) < 0.03
    assert abs(np.median(islands.height[pocket])) < 0.01
    field = np.max(np.abs(xyz[:, :2]), axis=1) > 3.0
    assert np.percentile(np.abs(islands.height[field] - plain.height[field]), 99) < 1e-3


def test_a_terrace_reaching_the_border_stays_ground():
    # A 0.2 m step across the whole scene cuts the ground in two; the upper side touches the grid border,
    # so it is terrain, not an object top, and stays ground.
    rng = np.random.default_rng(6)
    xy = rng.uniform(-3, 3, (60000, 2))
    z = np.where(xy[:, 0] > 0.5, 0.2, 0.0) + rng.normal(0, 0.005, len(xy))
    xyz = np.column_stack([xy, z])
    normals = np.tile([0.0, 0.0, 1.0], (len(xyz), 1))
    m = ground_model(xyz, normals, cell=0.1, window=0.15, island_height=0.05)
    away = np.abs(xy[:, 0] - 0.5) > 0.4
    assert np.percentile(np.abs(m.height[away]), 95) < 0.03


@pytest.mark.parametrize("scale", [3.0, 7.5, 27.0])
def test_the_local_plane_is_exact_on_a_plane_with_gaps(scale):
    rows, cols = np.mgrid[0:40, 0:61]
    plane = 0.13 * cols - 0.05 * rows + 3.0
    valid = np.ones(plane.shape, dtype=bool)
    valid[10:20, 20:35] = False  # a peeled rock
    valid[:, 50:] = False  # beyond the scan
    scanned = cols < 50  # where there are points: the ground and the rock's gap, up to the scan's edge
    fit = _local_plane(np.where(valid, plane, np.nan), valid, scale)
    np.testing.assert_allclose(fit[scanned], plane[scanned], atol=1e-9)
    # the surface (plane + the smoothed departures from it) too, at the edges and across the gap
    surface = _smooth(np.where(valid, plane, np.nan), valid, scale / 3.0)
    np.testing.assert_allclose(surface[scanned], plane[scanned], atol=1e-9)


def test_sloping_ground_stays_ground_up_to_the_edges():
    # a close-range view of a bed sloping 8 deg (1 cm cells, 15 cm window): a weighted mean at the upslope edge
    # sits under the ground by ~ tan(8 deg) x 0.8 window = 1.7 cm, ten times the noise, and the peel would strip
    # the slope from the top down; the local plane keeps all of it, the rock out
    rng = np.random.default_rng(3)
    xy = rng.uniform(-0.5, 0.5, (80000, 2))
    z = np.tan(np.radians(8.0)) * xy[:, 0] + rng.normal(0.0, 0.001, len(xy))
    rock = np.hypot(xy[:, 0] - 0.3, xy[:, 1]) < 0.1
    z[rock] += 0.08 * np.sqrt(1.0 - (np.hypot(xy[rock, 0] - 0.3, xy[rock, 1]) / 0.1) ** 2)
    normals = np.tile([0.0, 0.0, 1.0], (len(xy), 1))
    model = ground_model(np.column_stack([xy, z]), normals, up=np.array([0.0, 0.0, 1.0]), cell=0.01, window=0.15)
    ground = ~rock
    assert np.mean(np.abs(model.height[ground]) < 3.0 * model.noise) > 0.97
    assert model.noise < 0.002
    top = rock & (np.hypot(xy[:, 0] - 0.3, xy[:, 1]) < 0.03)
    assert abs(np.median(model.height[top]) - 0.08) < 0.01


def test_the_local_plane_does_not_carry_a_steep_rise_beyond_its_cells():
    # ground cells rising at 60 deg (ledges up a cliff, soil patches on a face) and, beyond them, cells with
    # no ground (the face): the plane fitted to the ground cells is carried out to them at most at
    # MAX_GROUND_SLOPE_DEG, loose ground's angle of repose, not at the cells' own 60 deg
    rows, cols = np.mgrid[0:40, 0:30]
    cell = 0.1
    steep = np.tan(np.radians(60.0)) * cell * rows
    valid = rows < 20
    rise = np.tan(np.radians(ground.MAX_GROUND_SLOPE_DEG)) * cell
    held = _local_plane(np.where(valid, steep, np.nan), valid, 9.0, rise)
    free = _local_plane(np.where(valid, steep, np.nan), valid, 9.0)
    beyond = (rows >= 25) & (rows < 30)
    np.testing.assert_allclose(free[beyond], steep[beyond], atol=1e-9)  # unheld: the cells' own rise
    assert np.all(held[beyond] < steep[beyond] - 0.5)  # held: the rise not carried on (1 m below, 0.5-1 m out)
    assert np.all(np.diff(held[:, 15]) / cell < np.tan(np.radians(60.0)) - 0.3)
