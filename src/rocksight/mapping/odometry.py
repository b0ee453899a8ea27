"""LiDAR-inertial odometry: the LIO core of the LVIO mapper (paper §2.1, DESIGN §6.1).

``LIOdometry.register_frame(scan, imus)`` runs one step of the method:
IMU propagation -> deskew -> downsample -> ESIKF point-to-plane update -> map
update. No camera yet (the photometric update is the next increment), so this
is the LiDAR+IMU mode. :func:`run_odometry` drives it over a
:class:`~rocksight.io.sequences.base.Sequence`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace

import numpy as np

from rocksight.errors import InputError
from rocksight.io.sequences.base import ImuSample, LidarScan, RigCalibration, Sequence, Trajectory
from rocksight.mapping import so3
from rocksight.mapping.esikf import IteratedUpdate
from rocksight.mapping.imu import ImuPropagator, ImuSamples, deskew_points, initialise_from_still
from rocksight.mapping.lidar_update import PointToPlane
from rocksight.mapping.state import BA, BG, DIM, EXPO, GRAV, POS, ROT, VEL, NavState
from rocksight.mapping.voxel_map import VoxelMap, point_covariances, voxel_keys

__all__ = ["LIOdometry", "FrameResult", "voxel_downsample", "run_odometry"]


def voxel_downsample(xyz: np.ndarray, size: float) -> np.ndarray:
    """Indices (K,), ascending, of one point per occupied voxel of edge ``size`` (m): its first in scan order.

    A real return is kept (not a centroid, which at an edge would float between two surfaces).
    """
    if size <= 0 or len(xyz) == 0:
        return np.arange(len(xyz))
    _, first = np.unique(voxel_keys(xyz, size), return_index=True)
    return np.sort(first)


@dataclass(frozen=True, eq=False)
class FrameResult:
    """What one registered scan gave.

    stamp : s, the scan's end (the state's time)
    T_world_body : (4, 4) the body pose at ``stamp``
    status : 'initialising', 'initialised', 'tracking', or 'imu-only' (too few matches: the
        LiDAR did not constrain this frame; a run of these means the track is lost)
    n_points, n_matched : downsampled points, and those matched to a plane
    iterations : ESIKF iterations
    degenerate : (K, 6) pose directions the LiDAR did not constrain
    nis : mean normalised squared point-to-plane residual after the update (~1 when consistent)
    timings : s, wall time of each step (propagate, deskew, downsample, update, map)
    """

    stamp: float
    T_world_body: np.ndarray
    status: str
    n_points: int = 0
    n_matched: int = 0
    iterations: int = 0
    degenerate: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    nis: float = float("nan")
    timings: dict[str, float] = field(default_factory=dict)


class _StageClock:
    """Seconds spent in each step of one frame (for progress displays and benchmarks)."""

    def __init__(self):
        self.laps: dict[str, float] = {}
        self._t = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.laps[name] = now - self._t
        self._t = now


class LIOdometry:
    """LiDAR-inertial odometry with a voxel-plane map and an iterated error-state Kalman filter.

    Parameters
    ----------
    calibration : the rig (IMU noise densities, T_imu_lidar, range noise)
    voxel_map, propagator, update : the map, the IMU propagation and the ESIKF update
    downsample : m, voxel edge of the scan's downsampling for the update
    map_downsample : m, voxel edge of the (finer) downsampling of the points inserted into the map
    min_range, max_range : m, returns outside are dropped (the robot's own body, far noise)
    bearing_noise : rad, 1-sigma beam direction noise (the range noise is the calibration's)
    gate_sigmas : association gate of the point-to-plane matches, innovation sigmas
    map_radius : m, voxels farther than this from the robot are dropped
    init_duration : s, still IMU data needed before the first scan is used
    min_matches : fewer matched points than this: the frame is IMU-only
    init_sigmas : (velocity m/s, gyro bias rad/s, accel bias m/s^2, gravity m/s^2) standard
        deviations of the initial state (the gyro bias's on top of its still mean's noise); the first pose defines the world frame, and gravity's
        direction in it is uncertain as the accelerometer bias is (the two are correlated)
    """

    def __init__(self, calibration: RigCalibration, *, voxel_map: VoxelMap, propagator: ImuPropagator,
                 update: IteratedUpdate, downsample: float = 0.1, map_downsample: float = 0.05,
                 min_range: float = 0.3,
                 max_range: float = 60.0, bearing_noise: float = np.radians(0.1), gate_sigmas: float = 3.0,
                 map_radius: float = 50.0, init_duration: float = 0.5, min_matches: int = 50,
                 init_sigmas: tuple[float, float, float, float] = (0.01, 2e-4, 0.05, 0.005)):
        self.calibration = calibration
        self.map = voxel_map
        self.propagator = propagator
        self.update = update
        self.downsample = float(downsample)
        self.map_downsample = float(map_downsample)
        self.min_range, self.max_range = float(min_range), float(max_range)
        self.bearing_noise = float(bearing_noise)
        self.range_noise = float(calibration.lidar.range_noise)
        self.gate_sigmas = float(gate_sigmas)
        self.map_radius = float(map_radius)
        self.init_duration = float(init_duration)
        self.min_matches = int(min_matches)
        self.init_sigmas = tuple(float(s) for s in init_sigmas)
        self.T_imu_lidar = np.asarray(calibration.lidar.T_imu_lidar, dtype=np.float64)
        self.state: NavState | None = None
        self.P = np.zeros((DIM, DIM))
        self._imu: list[ImuSample] = []

    @classmethod
    def from_config(cls, config, calibration: RigCalibration) -> "LIOdometry":
        """Built from a :class:`rocksight.config.MappingConfig` and the rig's calibration."""
        c = config
        return cls(
            calibration,
            voxel_map=VoxelMap(root_size=c.root_voxel_size, max_levels=c.max_levels, min_points=c.min_points,
                               max_points=c.max_points, max_thickness=c.max_thickness,
                               max_normal_sigma=np.radians(c.max_normal_sigma)),
            propagator=ImuPropagator.from_calibration(calibration.imu),
            update=IteratedUpdate(max_iterations=c.max_iterations, rotation_tolerance=np.radians(c.rotation_tolerance),
                                  position_tolerance=c.position_tolerance, min_information=c.min_information,
                                  min_information_ratio=c.min_information_ratio),
            downsample=c.downsample, map_downsample=c.map_downsample, min_range=c.min_range, max_range=c.max_range,
            bearing_noise=np.radians(c.bearing_noise), gate_sigmas=c.gate_sigmas, map_radius=c.map_radius,
            init_duration=c.init_duration, min_matches=c.min_matches,
            init_sigmas=(c.init_velocity_sigma, c.init_gyro_bias_sigma, c.init_accel_bias_sigma,
                         c.init_gravity_sigma))

    # ------------------------------------------------------------------ the method

    def register_frame(self, scan: LidarScan, imus: Iterable[ImuSample]) -> FrameResult:
        """Register one sweep given the IMU samples that arrived since the last call."""
        self._imu.extend(imus)
        if self.state is None:
            return self._initialise(scan)
        clock = _StageClock()
        imu = self._imu_window(scan.end)
        prop = self.propagator.propagate(self.state, self.P, imu, scan.end)       # IMU prediction to the sweep's end
        clock.lap("propagate")
        xyz = self._deskew(scan, prop.track)                                       # undistort into the end frame
        clock.lap("deskew")
        body, cov = self._with_covariances(self._prepare(xyz, self.downsample))   # range-filter, downsample, noise
        clock.lap("downsample")
        model = PointToPlane(self.map, body, cov, gate_sigmas=self.gate_sigmas)
        result = self.update.update(prop.state, prop.P, model)                     # ESIKF point-to-plane update
        if result.n_measurements < self.min_matches:                               # LiDAR unusable: keep the IMU's
            self.state, self.P = prop.state, prop.P
            status = "imu-only"
        else:
            self.state, self.P = result.state, result.P
            status = "tracking"
        clock.lap("update")
        self._insert(self._prepare(xyz, self.map_downsample))                      # grow and refine the map
        self.map.remove_far(self.state.p, self.map_radius)                         # bounded memory
        clock.lap("map")
        return FrameResult(self.state.stamp, self.state.T_world_body, status, len(body), result.n_measurements,
                           result.iterations, result.degenerate, result.nis, clock.laps)

    # ------------------------------------------------------------------ steps

    def _initialise(self, scan: LidarScan) -> FrameResult:
        imu = ImuSamples.from_messages(s for s in self._imu if s.stamp <= scan.end)
        if len(imu) < 10 or imu.stamps[-1] - imu.stamps[0] < self.init_duration:
            return FrameResult(scan.end, np.eye(4), "initialising")
        cal = self.calibration.imu
        init = initialise_from_still(imu, acc_noise_density=cal.acc_noise_density,
                                     gyro_noise_density=cal.gyro_noise_density)
        if not init.still:
            raise InputError(f"the sequence does not start still, which IMU initialisation needs: {init.reason}")
        s_vel, s_bg, s_ba, s_g = self.init_sigmas
        # The first pose defines the world frame (and the first scan's map in it): its rotation
        # and position are known by definition. Gravity in that frame is known only together
        # with the accelerometer bias: the still reading is f = R^T (-g) + ba, so errors satisfy
        # dg = R dba (the tilt that a bias fakes) up to the small noise of the mean (s_g).
        # Correlating them keeps the still start's acceleration exactly zero in the filter.
        R0 = init.state.R
        P_ba = np.eye(3) * s_ba**2
        P = np.zeros((DIM, DIM))
        P[ROT, ROT] = np.eye(3) * 1e-10
        P[POS, POS] = np.eye(3) * 1e-10
        P[VEL, VEL] = np.eye(3) * s_vel**2
        # the gyro bias is the still mean: as uncertain as white noise averaged over the window
        window = float(imu.stamps[-1] - imu.stamps[0])
        P[BG, BG] = np.eye(3) * (cal.gyro_noise_density**2 / window + s_bg**2)
        P[BA, BA] = P_ba
        P[GRAV, GRAV] = R0 @ P_ba @ R0.T + np.eye(3) * s_g**2
        P[GRAV, BA] = R0 @ P_ba
        P[BA, GRAV] = P[GRAV, BA].T
        P[EXPO, EXPO] = 1e-4
        # the still body stays where it was: the state moves to the scan's end unchanged
        self.state = replace(init.state, stamp=scan.end)
        self.P = P
        lidar = self._prepare(scan.xyz, self.map_downsample)   # still: no motion to undo
        self._insert(lidar)
        self._imu = [s for s in self._imu if s.stamp >= scan.end - 0.05]
        return FrameResult(self.state.stamp, self.state.T_world_body, "initialised", len(lidar))

    def _imu_window(self, t_end: float) -> ImuSamples:
        """The buffered samples covering [state time, t_end] (with the one before), and trim the buffer."""
        t0 = self.state.stamp
        stamps = np.array([s.stamp for s in self._imu])
        before = np.flatnonzero(stamps <= t0)
        start = before[-1] if len(before) else 0
        window = self._imu[start:]
        after = np.flatnonzero(stamps >= t_end)
        keep_from = max(after[0] - 1, 0) if len(after) else max(len(self._imu) - 1, 0)
        self._imu = self._imu[keep_from:]
        return ImuSamples.from_messages(window)

    def _deskew(self, scan: LidarScan, track) -> np.ndarray:
        if scan.offsets is None:
            return scan.xyz
        return deskew_points(scan.xyz, scan.times, track, self.T_imu_lidar, t_ref=scan.end)

    def _prepare(self, xyz_lidar: np.ndarray, size: float) -> np.ndarray:
        """Range-filtered points (LiDAR frame) downsampled at ``size`` (m)."""
        r = np.linalg.norm(xyz_lidar, axis=1)
        xyz = xyz_lidar[(r >= self.min_range) & (r <= self.max_range) & np.isfinite(r)]
        return xyz[voxel_downsample(xyz, size)]

    def _with_covariances(self, xyz_lidar: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The points in the body frame (N, 3) and their range/bearing covariances there (N, 3, 3)."""
        R_il, t_il = self.T_imu_lidar[:3, :3], self.T_imu_lidar[:3, 3]
        cov = R_il @ point_covariances(xyz_lidar, self.range_noise, self.bearing_noise) @ R_il.T
        return xyz_lidar @ R_il.T + t_il, cov

    def _insert(self, xyz_lidar: np.ndarray) -> None:
        """Map update: points to the world with their noise plus the pose's uncertainty (VoxelMap)."""
        R, p = self.state.R, self.state.p
        R_il, t_il = self.T_imu_lidar[:3, :3], self.T_imu_lidar[:3, 3]
        used = self.map.accepting((xyz_lidar @ R_il.T + t_il) @ R.T + p)   # full (frozen) voxels ignore points
        body, cov_body = self._with_covariances(xyz_lidar[used])
        world = body @ R.T + p
        # p_w = R exp(dtheta) p_b + p: d p_w / d dtheta = -R [p_b]x
        J = -R @ so3.hat(body)
        cross = J @ self.P[ROT, POS]
        cov = (R @ cov_body @ R.T + J @ self.P[ROT, ROT] @ np.swapaxes(J, 1, 2) + self.P[POS, POS]
               + cross + np.swapaxes(cross, 1, 2))
        self.map.insert(world, cov)


def run_odometry(sequence: Sequence, odometry: LIOdometry,
                 on_frame: Callable[[FrameResult], None] | None = None) -> Trajectory:
    """Run the odometry over every scan of a sequence; the trajectory of the tracked frames."""
    pending: list[ImuSample] = []
    stamps, poses = [], []
    for message in sequence:
        if isinstance(message, ImuSample):
            pending.append(message)
        elif isinstance(message, LidarScan):
            result = odometry.register_frame(message, pending)
            pending = []
            if on_frame is not None:
                on_frame(result)
            if result.status != "initialising" and (not stamps or result.stamp > stamps[-1]):
                stamps.append(result.stamp)
                poses.append(result.T_world_body)
    if not stamps:
        return Trajectory(np.zeros(0), np.zeros((0, 4, 4)))
    return Trajectory(np.array(stamps), np.array(poses))
