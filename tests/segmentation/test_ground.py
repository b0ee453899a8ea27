"""Support-surface estimate (the protrusion prior) on shapes with known heights."""

import numpy as np

from rocksight.segmentation.ground import ground_model, up_direction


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
