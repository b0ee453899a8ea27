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
