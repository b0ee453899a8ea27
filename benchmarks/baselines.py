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


#: The GICP baseline as a careful user tunes it, on the short preset and traverse seed 0 only (other
#: presets and seeds held out). ATE RMSE (SE(3)-aligned) short-0 / traverse-0, cm, tried in this order:
#:   untuned VGICP (0.15 m downsampling, 0.5 m voxels, 1 m max correspondence)      4.2 / 40.9
#:   GICP vs. a local map of the last 20 keyframes (kd-tree), 0.05 m, 10 neighbours,
#:     0.15 m max correspondence (best of 9 keyframe variants on short: 1.8-4.8)    1.8 / 22.6
#:   VGICP 0.05 m downsampling, 0.1 m voxels, 15 neighbours, 0.3 m correspondence   2.3 /  9.6
#:   the same with 20 neighbours                                                     2.1 /  9.0   <- chosen
#:   VGICP 0.1 m downsampling, 0.2 m voxels, 10 neighbours, 0.5 m                   2.7 / 28.3
#: (on short, 0.15 m voxels 2.3, 0.2 m correspondence 2.3, 0.07 m downsampling 2.1:
#: the short preset does not separate them). Slower than real time on this machine (0.05 m grid).
GICP_TUNED = {"map_kind": "vgicp", "downsampling": 0.05, "num_neighbors": 20, "map_voxel": 0.1, "max_correspondence": 0.3}
#: small_gicp's odometry-example settings (a user's first try: untuned)
GICP_UNTUNED = {"map_kind": "vgicp", "downsampling": 0.15, "num_neighbors": 10, "map_voxel": 0.5, "max_correspondence": 1.0}


def gicp_odometry(sequence, *, map_kind: str = "vgicp", downsampling: float = 0.05, num_neighbors: int = 20,
                  map_voxel: float = 0.1, keyframes: int = 20, keyframe_distance: float = 0.1,
                  keyframe_angle: float = 5.0, max_correspondence: float = 0.3, deskew: bool = True,
                  max_iterations: int = 20) -> tuple[Trajectory, dict]:
    """Scan-to-local-map GICP with small_gicp, a constant-velocity prediction and, with ``deskew``,
    constant-velocity deskew. Pose stamp: the end of the sweep. The defaults are :data:`GICP_TUNED`.

    map_kind : ``"vgicp"``: VGICP against small_gicp's Gaussian voxel map (``map_voxel`` m voxels, LRU
        horizon 100 scans; its odometry example). ``"keyframes"``: GICP (per-point covariances from
        ``num_neighbors`` neighbours, kd-tree correspondences within ``max_correspondence`` m) against
        the last ``keyframes`` keyframes' points, a keyframe every ``keyframe_distance`` m or
        ``keyframe_angle`` degrees of motion (the map and its kd-tree are rebuilt at each keyframe).
    """
    import small_gicp

    T_world_lidar = np.eye(4)
    delta = np.eye(4)
    stamps, poses, busy = [], [], 0.0
    if map_kind == "vgicp":
        target = small_gicp.GaussianVoxelMap(map_voxel)
        target.set_lru(horizon=100, clear_cycle=10)
    elif map_kind != "keyframes":
        raise ValueError(f"unknown map_kind {map_kind!r}")
    frames: list[np.ndarray] = []        # keyframes' downsampled points in the world frame
    target_cloud = target_tree = None
    T_last_key = None
    for scan in _scans(sequence):
        t0 = time.perf_counter()
        points = _deskew_constant_velocity(scan, delta) if deskew else scan.xyz
        cloud, _tree = small_gicp.preprocess_points(points, downsampling, num_neighbors=num_neighbors, num_threads=2)
        if map_kind == "vgicp":
            if target.size() == 0:
                target.insert(cloud)
            else:
                result = small_gicp.align(target, cloud, T_world_lidar @ delta,
                                          max_correspondence_distance=max_correspondence, num_threads=2,
                                          max_iterations=max_iterations)
                delta = np.linalg.inv(T_world_lidar) @ result.T_target_source
                T_world_lidar = result.T_target_source
                target.insert(cloud, T_world_lidar)
        else:
            if target_cloud is not None:
                result = small_gicp.align(target_cloud, cloud, target_tree, T_world_lidar @ delta,
                                          registration_type="GICP", max_correspondence_distance=max_correspondence,
                                          num_threads=2, max_iterations=max_iterations)
                delta = np.linalg.inv(T_world_lidar) @ result.T_target_source
                T_world_lidar = result.T_target_source
            moved = None if T_last_key is None else np.linalg.inv(T_last_key) @ T_world_lidar
            if moved is None or (np.linalg.norm(moved[:3, 3]) > keyframe_distance or np.degrees(
                    np.linalg.norm(Rotation.from_matrix(moved[:3, :3]).as_rotvec())) > keyframe_angle):
                xyz = cloud.points()[:, :3]
                frames = (frames + [xyz @ T_world_lidar[:3, :3].T + T_world_lidar[:3, 3]])[-keyframes:]
                target_cloud, target_tree = small_gicp.preprocess_points(
                    np.concatenate(frames), downsampling, num_neighbors=num_neighbors, num_threads=2)
                T_last_key = T_world_lidar.copy()
        busy += time.perf_counter() - t0
        stamps.append(scan.end)
        poses.append(T_world_lidar.copy())
    return Trajectory(np.array(stamps), np.array(poses)), {"seconds": busy, "scans": len(stamps)}


def body_trajectory(lidar: Trajectory, T_imu_lidar: np.ndarray) -> Trajectory:
    """``T_world_lidar`` per scan -> ``T_world_imu`` (the frame ground truth is given in)."""
    return Trajectory(lidar.stamps, lidar.T @ np.linalg.inv(T_imu_lidar))
