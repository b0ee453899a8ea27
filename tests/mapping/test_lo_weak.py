"""The LiDAR-only mode where the LiDAR barely constrains the pose: the shared error of a plane's matches,
the decaying motion prior, and a still sensor over a scene that constrains yaw and the ground's
translations only weakly (a floor and a few low bumps)."""

import numpy as np

from rocksight.config import MappingConfig
from rocksight.io.sequences.base import LidarCalibration, LidarScan, RigCalibration
from rocksight.mapping import so3
from rocksight.mapping.lidar_update import PointToPlane
from rocksight.mapping.odometry import LOdometry, run_odometry
from rocksight.mapping.state import NavState
from rocksight.mapping.voxel_map import VoxelMap, point_covariances


def _floor_map(rng, noise=0.01):
    """A voxel map of the floor z = 0.5 (1 m voxels), from 4000 points with ``noise`` m along z."""
    vm = VoxelMap(root_size=1.0, max_levels=1, min_points=5, max_points=400, max_thickness=0.01)
    xyz = np.c_[rng.uniform(0.05, 2.95, (4000, 2)), 0.5 + rng.normal(0.0, noise, 4000)]
    vm.insert(xyz, np.tile(np.diag([1e-6, 1e-6, noise**2]), (4000, 1, 1)))
    return vm


def test_shared_plane_errors_count_a_plane_once():
    rng = np.random.default_rng(3)
    vm = _floor_map(rng)
    assert vm.n_planes == 9
    # 10 points in each of two voxels, 1 in a third
    pts = np.r_[np.c_[rng.uniform(0.1, 0.9, (10, 2)), np.full(10, 0.5)],
                np.c_[rng.uniform(1.1, 1.9, (10, 2)), np.full(10, 0.5)], [[2.5, 0.5, 0.5]]]
    cov = np.tile(np.eye(3) * 1e-4, (len(pts), 1, 1))
    state = NavState(stamp=0.0)
    P = np.eye(6) * 1e-6
    plain = PointToPlane(vm, pts, cov).linearise(state, P)
    shared = PointToPlane(vm, pts, cov, shared_plane_errors=True).linearise(state, P)
    np.testing.assert_array_equal(plain.residuals, shared.residuals)
    # a plane's k matches: each variance is s_pt^2 + k s_plane^2, so the k carry k / (s_pt^2 + k s_plane^2)
    rows = vm.leaf_rows(pts)
    p_world = pts
    m = vm.match(p_world)
    J = np.c_[p_world[m.index] - m.centre, -m.normal]
    var_plane = np.einsum("ki,kij,kj->k", J, m.cov, J)
    var_pt = plain.variances - var_plane
    k = np.array([np.count_nonzero(rows == r) for r in rows])
    np.testing.assert_allclose(shared.variances, var_pt + k * var_plane, rtol=1e-12)
    # the floor's z information: per plane at most 1 / s_plane^2 instead of growing with k
    info_plain = np.sum(plain.H[:, 5] ** 2 / plain.variances)
    info_shared = np.sum(shared.H[:, 5] ** 2 / shared.variances)
    centre_var = m.cov[:, 5, 5]
    assert info_shared < info_plain
    assert info_shared <= 3.0 / centre_var.min() * 1.001
    np.testing.assert_allclose(shared.variances[-1], plain.variances[-1])     # a plane with one match: as before


def test_the_motion_prior_decays_with_its_time_constant():
    calib = RigCalibration(lidar=LidarCalibration(T_imu_lidar=np.eye(4), range_noise=0.01))
    odo = LOdometry.from_config(MappingConfig(lo_motion_time_constant=0.25), calib)
    odo.state = NavState(stamp=1.0)
    odo.velocity = np.array([0.5, 0.0, 0.0])
    odo.omega = np.array([0.0, 0.0, 0.2])
    prior, _ = odo._predict(1.1)
    decay = np.exp(-0.1 / 0.25)
    np.testing.assert_allclose(prior.p, [0.5 * 0.1 * decay, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(so3.log(prior.R), [0.0, 0.0, 0.2 * 0.1 * decay], atol=1e-12)
    odo.motion_time_constant = 0.0                     # constant velocity
    prior, _ = odo._predict(1.1)
    np.testing.assert_allclose(prior.p, [0.05, 0.0, 0.0], atol=1e-12)


def _weak_scene(rng, n):
    """A floor with three low bumps (5 cm): z and tilt strongly observed, x, y and yaw only by the bumps."""
    xy = rng.uniform([-1.0, -6.0], [12.0, 6.0], (n, 2))
    z = np.zeros(n)
    for cx, cy in [(4.0, 1.5), (6.5, -2.0), (9.0, 0.5)]:
        z += 0.05 * np.exp(-((xy[:, 0] - cx) ** 2 + (xy[:, 1] - cy) ** 2) / (2 * 0.35**2))
    return np.c_[xy, z]


def test_a_still_sensor_over_a_weak_scene_stays_put():
    """Twenty sweeps (with point times) from one pose: the LiDAR-only odometry must not invent motion.

    A noisy motion estimate re-used to deskew the sweep makes it fit worse (the re-deskew is then
    dropped) and decays in the prior; before, a re-deskew with noise amplified it sweep by sweep.
    """
    rng = np.random.default_rng(11)
    T_il = np.eye(4)
    T_il[:3, 3] = [0.0, 0.0, 0.6]                      # the LiDAR 0.6 m above the floor, looking ahead and down
    T_il[:3, :3] = so3.exp(np.array([0.0, 0.35, 0.0]))
    calib = RigCalibration(lidar=LidarCalibration(T_imu_lidar=T_il, range_noise=0.02))
    scans = []
    for k in range(20):
        world = _weak_scene(rng, 6000)
        world = world[world[:, 0] > 0.6]
        lidar = (world - T_il[:3, 3]) @ T_il[:3, :3]
        cov = point_covariances(lidar, 0.02, np.radians(0.1))
        lidar = lidar + np.einsum("nij,nj->ni", np.linalg.cholesky(cov), rng.normal(size=lidar.shape))
        scans.append(LidarScan(stamp=0.1 * k, xyz=lidar, offsets=np.sort(rng.uniform(0.0, 0.1, len(lidar)))))

    class _Seq:
        calibration = calib

        def __iter__(self):
            return iter(scans)

    odo = LOdometry.from_config(MappingConfig(), calib)
    traj = run_odometry(_Seq(), odo)
    assert len(traj.stamps) == 20
    drift = np.linalg.norm(traj.positions, axis=1)
    yaw = np.degrees(np.abs(so3.log(traj.rotations)[:, 2]))
    # measured: max 3.7 cm, 0.96 deg (seeds 12, 13: 5.8 / 1.5, 5.3 / 0.8); before the shared plane errors,
    # the decaying prior and the re-deskew check 44 cm, 4.6 deg. Not zero: the bumps leave yaw and the floor's
    # translations weak, and the map, built from these poses, follows them.
    assert drift.max() < 0.06 and yaw.max() < 1.5, (drift.max(), yaw.max())
