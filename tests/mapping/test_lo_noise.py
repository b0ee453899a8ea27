"""The LiDAR's range and bearing noise measured from a scan's own planes (estimate_point_noise)."""

import numpy as np

from rocksight.mapping.lidar_update import estimate_point_noise
from rocksight.mapping.voxel_map import point_covariances


def _room_scan(rng, range_noise, bearing_noise, n=60000):
    """A sensor inside a 16 x 12 x 4 m box (floor, ceiling, four walls), rays uniform on the sphere,
    each return perturbed by range noise along the ray and bearing noise across it."""
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    lo, hi = np.array([-6.0, -4.0, -1.5]), np.array([10.0, 8.0, 2.5])   # walls on voxel faces
    with np.errstate(divide="ignore"):
        t = np.where(d > 0, hi / d, lo / d)                  # the distance to each axis's wall
    xyz = d * np.min(t, axis=1)[:, None]
    cov = point_covariances(xyz, range_noise, max(bearing_noise, 1e-9))
    return xyz + np.einsum("nij,nj->ni", np.linalg.cholesky(cov), rng.normal(size=xyz.shape))


def test_the_noise_of_a_scan_of_planes_is_measured():
    for seed, range_noise, bearing_deg in [(0, 0.02, 0.1), (1, 0.005, 0.05), (2, 0.03, 0.0)]:
        xyz = _room_scan(np.random.default_rng(seed), range_noise, np.radians(bearing_deg))
        est = estimate_point_noise(xyz)
        assert est is not None and est.n_planes > 100
        # measured: within 4 % / 0.005 deg (the along-ray part is separated from the across-ray one
        # by the planes' incidences and ranges)
        assert abs(est.range_noise - range_noise) < 0.1 * range_noise, (seed, est)
        assert abs(np.degrees(est.bearing_noise) - bearing_deg) < 0.1 * bearing_deg + 0.01, (seed, est)


def test_rough_surfaces_do_not_count_and_too_few_planes_is_no_estimate():
    rng = np.random.default_rng(5)
    xyz = _room_scan(rng, 0.01, np.radians(0.05))
    # a third of the returns from a rough heap (5 cm bumps) in front of the sensor
    heap = rng.uniform([2.0, -2.0, -1.5], [5.0, 2.0, -1.0], (30000, 3))
    heap[:, 2] += 0.05 * np.sin(9 * heap[:, 0]) * np.cos(7 * heap[:, 1])
    est = estimate_point_noise(np.r_[xyz, heap])
    assert est is not None
    assert abs(est.range_noise - 0.01) < 0.002 and abs(np.degrees(est.bearing_noise) - 0.05) < 0.015, est
    assert estimate_point_noise(rng.normal(size=(3000, 3)) * 5.0) is None      # a cloud without planes


def test_the_lidar_only_mode_takes_the_measured_noise_only_from_a_dense_scan():
    from rocksight.config import MappingConfig
    from rocksight.io.sequences.base import LidarCalibration, LidarScan, RigCalibration
    from rocksight.mapping.odometry import LIOdometry, LOdometry

    rng = np.random.default_rng(7)
    calib = RigCalibration(lidar=LidarCalibration(T_imu_lidar=np.eye(4), range_noise=0.05))
    dense = _room_scan(rng, 0.01, np.radians(0.05))
    odo = LOdometry.from_config(MappingConfig(), calib)
    odo.register_frame(LidarScan(stamp=0.0, xyz=dense))
    # the map's points carry the flattest planes' noise, the update's the scatter about every flat patch;
    # in a box of true planes the two agree with the truth
    assert abs(odo.map_noise[0] - 0.01) < 0.001 and abs(np.degrees(odo.map_noise[1]) - 0.05) < 0.01
    assert abs(odo.range_noise - 0.01) < 0.002 and abs(np.degrees(odo.bearing_noise) - 0.05) < 0.015
    sparse = LOdometry.from_config(MappingConfig(), calib)
    sparse.register_frame(LidarScan(stamp=0.0, xyz=dense[:3000]))        # too few planes: the stated noise
    assert sparse.measured_noise is None and sparse.map_noise is None and sparse.range_noise == 0.05
    assert sparse.bearing_noise == np.radians(MappingConfig().bearing_noise)
    lio = LIOdometry.from_config(MappingConfig(), calib)                  # the LIO takes the stated noise
    assert lio.range_noise == 0.05 and lio.map_noise is None
