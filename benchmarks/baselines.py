"""LiDAR-only odometry baselines a Python user would assemble today, run on a
rocksight sequence: KISS-ICP (defaults, deskew on) and a scan-to-local-map
GICP with small_gicp (constant-velocity prediction and deskew).

Both give ``T_world_lidar`` per scan; :func:`body_trajectory` turns that into
the IMU/body trajectory that ``groundtruth.tum`` holds (world = the first
scan's LiDAR frame; an SE(3) alignment before the ATE removes the difference).

    pip install kiss-icp small_gicp          # or: pip install -e '.[baselines]'
"""

from __future__ import annotations

import time

import numpy as np
from scipy.spatial.transform import Rotation

from rocksight.io.sequences import LidarScan, Trajectory


def _scans(sequence):
    for message in sequence:
        if isinstance(message, LidarScan) and len(message) > 100:
            yield message


def _fraction(scan: LidarScan) -> np.ndarray:
    """Each point's time as a fraction 0..1 of the sweep (zeros without per-point times)."""
    if scan.offsets is None:
        return np.zeros(len(scan))
    span = float(scan.offsets.max() - scan.offsets.min())
    return (scan.offsets - scan.offsets.min()) / span if span > 0 else np.zeros(len(scan))


def kiss_icp_odometry(sequence, **overrides) -> tuple[Trajectory, dict]:
    """KISS-ICP with its defaults (deskew on). Pose stamp: mid-sweep (KISS-ICP deskews to 0.5)."""
    from kiss_icp.config import load_config
    from kiss_icp.kiss_icp import KissICP

    config = load_config(None)
    for key, value in overrides.items():
        section, name = key.split(".")
        setattr(getattr(config, section), name, value)
    if config.mapping.voxel_size is None:
        config.mapping.voxel_size = float(config.data.max_range / 100.0)
    odometry = KissICP(config)
    stamps, poses, busy = [], [], 0.0
    for scan in _scans(sequence):
        t0 = time.perf_counter()
        odometry.register_frame(scan.xyz, _fraction(scan))
        busy += time.perf_counter() - t0
        half = 0.5 * (scan.end - scan.stamp)
        stamps.append(scan.stamp + half)
        poses.append(odometry.last_pose.copy())
    return Trajectory(np.array(stamps), np.array(poses)), {"seconds": busy, "scans": len(stamps)}


def _deskew_constant_velocity(scan: LidarScan, delta: np.ndarray) -> np.ndarray:
    """Points moved into the sweep's end frame, assuming the sweep moved by ``delta``
    (T_prev_end_current_end) at constant velocity."""
    f = _fraction(scan)
    if not f.any():
        return scan.xyz
    # the sensor at fraction f, seen from the end frame: T_end_f ~ inv(delta)^(1-f)
    # (rotation and translation scaled separately: fine for one sweep's motion)
    inv = np.linalg.inv(delta)
    rotvec = Rotation.from_matrix(inv[:3, :3]).as_rotvec()
    R = Rotation.from_rotvec((1.0 - f)[:, None] * rotvec).as_matrix()
    t = (1.0 - f)[:, None] * inv[:3, 3]
    return np.einsum("nij,nj->ni", R, scan.xyz) + t


def gicp_odometry(sequence, *, downsampling: float = 0.15, map_voxel: float = 0.5,
                  max_correspondence: float = 1.0, deskew: bool = True) -> tuple[Trajectory, dict]:
    """Scan-to-local-map voxelised GICP (small_gicp's Gaussian voxel map, as in its odometry example), a
    constant-velocity prediction and, with ``deskew``, constant-velocity deskew.
    Pose stamp: the end of the sweep."""
    import small_gicp

    target = small_gicp.GaussianVoxelMap(map_voxel)
    target.set_lru(horizon=100, clear_cycle=10)
    T_world_lidar = np.eye(4)
    delta = np.eye(4)
    stamps, poses, busy = [], [], 0.0
    for scan in _scans(sequence):
        t0 = time.perf_counter()
        points = _deskew_constant_velocity(scan, delta) if deskew else scan.xyz
        cloud, _tree = small_gicp.preprocess_points(points, downsampling, num_neighbors=10, num_threads=2)
        if target.size() == 0:
            target.insert(cloud)
        else:
            result = small_gicp.align(target, cloud, T_world_lidar @ delta,
                                      max_correspondence_distance=max_correspondence, num_threads=2)
            delta = np.linalg.inv(T_world_lidar) @ result.T_target_source
            T_world_lidar = result.T_target_source
            target.insert(cloud, T_world_lidar)
        busy += time.perf_counter() - t0
        stamps.append(scan.end)
        poses.append(T_world_lidar.copy())
    return Trajectory(np.array(stamps), np.array(poses)), {"seconds": busy, "scans": len(stamps)}


def body_trajectory(lidar: Trajectory, T_imu_lidar: np.ndarray) -> Trajectory:
    """``T_world_lidar`` per scan -> ``T_world_imu`` (the frame ground truth is given in)."""
    return Trajectory(lidar.stamps, lidar.T @ np.linalg.inv(T_imu_lidar))
