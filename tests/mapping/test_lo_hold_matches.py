"""The LiDAR-only update's re-matching schedule (PointToPlane hold_matches): re-match while the iterate
moves the points by more than their noise, then hold the matches, so Gauss-Newton converges."""

import numpy as np

from rocksight.mapping import so3
from rocksight.mapping.esikf import IteratedUpdate
from rocksight.mapping.lidar_update import PointToPlane
from rocksight.mapping.state import DIM, POS, ROT, NavState
from rocksight.mapping.voxel_map import VoxelMap, point_covariances

from .synthetic import sample_surface

NOISE = 0.01   # m, range noise of map and scan


def _room_map(rng):
    vm = VoxelMap(root_size=1.0, max_levels=3, min_points=10, max_points=200, max_thickness=0.05)
    xyz = sample_surface(rng, 60000)
    vm.insert(xyz + rng.normal(0.0, NOISE, xyz.shape), point_covariances(xyz, NOISE, 1e-3))
    return vm


def _scan(rng, R, p, n=3000):
    """A scan of the room taken at the pose (R, p): its points in that body frame and their covariances."""
    world = sample_surface(rng, n) + rng.normal(0.0, NOISE, (n, 3))
    body = (world - p) @ R
    return body, point_covariances(body, NOISE, 1e-3)


def _prior(sigma_rot, sigma_pos):
    P = np.eye(DIM) * 1e-10
    P[ROT, ROT] = np.eye(3) * sigma_rot**2
    P[POS, POS] = np.eye(3) * sigma_pos**2
    return P


def test_held_matches_converge_to_the_pose_and_stay_held():
    rng = np.random.default_rng(11)
    vm = _room_map(rng)
    R_true, p_true = so3.exp(np.array([0.01, -0.015, 0.03])), np.array([0.06, -0.04, 0.02])
    update = IteratedUpdate(max_iterations=10, rotation_tolerance=np.radians(0.01), position_tolerance=1.5e-4)
    P = _prior(np.radians(1.0), 0.03)
    held_iterations, errors = [], []
    for trial in range(6):
        body, cov = _scan(rng, R_true, p_true)
        held = PointToPlane(vm, body, cov, shared_plane_errors=True, hold_matches=True)
        result = update.update(NavState(stamp=0.0), P, held)
        assert result.converged
        held_iterations.append(result.iterations)
        errors.append((np.degrees(np.linalg.norm(so3.log(R_true.T @ result.state.R))),
                       np.linalg.norm(result.state.p - p_true)))
        # an iterate that moved no point by more than the noise holds the matches: a later iterate,
        # 5 cm away, is linearised with the same points and planes
        held.linearise(result.state, P[:6, :6])
        before = held.matched.copy()
        held.linearise(result.state.boxplus(np.r_[np.zeros(3), 0.05, 0.0, 0.0, np.zeros(DIM - 6)]), P[:6, :6])
        np.testing.assert_array_equal(held.matched, before)
    errors = np.array(errors)
    assert np.max(held_iterations) < 10
    assert errors[:, 0].max() < 0.05 and errors[:, 1].max() < 0.005, errors


def test_matches_are_not_held_while_the_iterate_still_travels():
    """A prior 0.4 m and 3 deg off (the first scans of a real run): the matching follows the iterate
    until it has arrived (a fixed count of re-matchings stops short of it)."""
    rng = np.random.default_rng(5)
    vm = _room_map(rng)
    R_true, p_true = so3.exp(np.array([0.0, 0.0, np.radians(3.0)])), np.array([0.4, 0.1, 0.0])
    body, cov = _scan(rng, R_true, p_true)
    update = IteratedUpdate(max_iterations=15, rotation_tolerance=np.radians(0.01), position_tolerance=1.5e-4)
    result = update.update(NavState(stamp=0.0), _prior(np.radians(5.0), 0.5),
                           PointToPlane(vm, body, cov, shared_plane_errors=True, hold_matches=True))
    assert np.linalg.norm(result.state.p - p_true) < 0.01
    assert np.degrees(np.linalg.norm(so3.log(R_true.T @ result.state.R))) < 0.1
