"""LiDAR-inertial odometry: the LIO core of the LVIO mapper (paper §2.1, DESIGN §6.1).

``LIOdometry.register_frame(scan, imus)`` runs one step of the method:
IMU propagation -> deskew -> downsample -> ESIKF point-to-plane update -> map
update: the LiDAR+IMU mode. :class:`LOdometry` is the LiDAR-only mode (a
constant-velocity prior and deskew from the previous motion in place of the
IMU). :class:`TrackMonitor` tells a lost track (a run of scans the LiDAR does
not constrain, or whose residuals the filter does not explain) from a
degenerate stretch (some directions unconstrained: they keep their prior and
its growing covariance). :func:`run_odometry` drives an odometry over a
:class:`~rocksight.io.sequences.base.Sequence`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace

import numpy as np

from rocksight.errors import InputError, RocksightError
from rocksight.io.sequences.base import ImuSample, LidarScan, RigCalibration, Sequence, Trajectory
from rocksight.mapping import so3
from rocksight.mapping.esikf import IteratedUpdate
from rocksight.mapping.imu import ImuPropagator, ImuSamples, deskew_points, initialise_from_still
from rocksight.mapping.lidar_update import PointNoise, PointToPlane, estimate_point_noise
from rocksight.mapping.state import BA, BG, DIM, EXPO, GRAV, POS, ROT, VEL, NavState
from rocksight.mapping.voxel_map import VoxelMap, point_covariances, voxel_keys

__all__ = ["LIOdometry", "LOdometry", "FrameResult", "TrackLost", "TrackMonitor", "voxel_downsample",
           "constant_velocity_deskew", "run_odometry"]

#: statuses of a scan the LiDAR did not constrain (the state is the prior's)
UNCONSTRAINED = ("imu-only", "prediction-only")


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
    scan_body : (M, 3) the deskewed, range-filtered scan at full resolution in the body frame at
        ``stamp`` (for the output map), or None while initialising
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
    scan_body: np.ndarray | None = None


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
        self.map_noise: tuple[float, float] | None = None   # (range m, bearing rad) of the map's points, if not these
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
                               max_normal_sigma=np.radians(c.max_normal_sigma), max_voxels=c.map_max_voxels),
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
        status = self._accept(result, prop.state, prop.P, "imu-only")              # LiDAR unusable: keep the IMU's
        clock.lap("update")
        return self._grow_map(xyz, body, status, result, clock)                    # grow and refine the map

    # ------------------------------------------------------------------ steps

    def _accept(self, result, prior: NavState, P: np.ndarray, fallback: str) -> str:
        """Take the update, or keep ``prior`` when the LiDAR matched too few points; the frame's status."""
        if result.n_measurements < self.min_matches:
            self.state, self.P = prior, P
            return fallback
        self.state, self.P = result.state, result.P
        return "tracking"

    def _grow_map(self, xyz: np.ndarray, body: np.ndarray, status: str, result, clock: _StageClock) -> FrameResult:
        """Insert the deskewed sweep into the map, drop far voxels (bounded memory), report the frame."""
        self._insert(self._prepare(xyz, self.map_downsample))
        self.map.remove_far(self.state.p, self.map_radius)
        clock.lap("map")
        return FrameResult(self.state.stamp, self.state.T_world_body, status, len(body), result.n_measurements,
                           result.iterations, result.degenerate, result.nis, clock.laps,
                           self._to_body(self._in_range(xyz)))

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
        return FrameResult(self.state.stamp, self.state.T_world_body, "initialised", len(lidar),
                           scan_body=self._to_body(self._in_range(scan.xyz)))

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

    def _in_range(self, xyz_lidar: np.ndarray) -> np.ndarray:
        """The points (LiDAR frame) within [min_range, max_range]."""
        r = np.linalg.norm(xyz_lidar, axis=1)
        return xyz_lidar[(r >= self.min_range) & (r <= self.max_range) & np.isfinite(r)]

    def _prepare(self, xyz_lidar: np.ndarray, size: float) -> np.ndarray:
        """Range-filtered points (LiDAR frame) downsampled at ``size`` (m)."""
        xyz = self._in_range(xyz_lidar)
        return xyz[voxel_downsample(xyz, size)]

    def _to_body(self, xyz_lidar: np.ndarray) -> np.ndarray:
        return xyz_lidar @ self.T_imu_lidar[:3, :3].T + self.T_imu_lidar[:3, 3]

    def _with_covariances(self, xyz_lidar: np.ndarray,
                          noise: tuple[float, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The points in the body frame (N, 3) and their range/bearing covariances there (N, 3, 3).

        ``noise`` (range m, bearing rad) in place of ``range_noise``, ``bearing_noise``.
        """
        range_noise, bearing_noise = noise if noise is not None else (self.range_noise, self.bearing_noise)
        R_il, t_il = self.T_imu_lidar[:3, :3], self.T_imu_lidar[:3, 3]
        cov = R_il @ point_covariances(xyz_lidar, range_noise, bearing_noise) @ R_il.T
        return xyz_lidar @ R_il.T + t_il, cov

    def _insert(self, xyz_lidar: np.ndarray) -> None:
        """Map update: points to the world with their noise plus the pose's uncertainty (VoxelMap)."""
        R, p = self.state.R, self.state.p
        R_il, t_il = self.T_imu_lidar[:3, :3], self.T_imu_lidar[:3, 3]
        used = self.map.accepting((xyz_lidar @ R_il.T + t_il) @ R.T + p)   # full (frozen) voxels ignore points
        body, cov_body = self._with_covariances(xyz_lidar[used], self.map_noise)
        world = body @ R.T + p
        # p_w = R exp(dtheta) p_b + p: d p_w / d dtheta = -R [p_b]x
        J = -R @ so3.hat(body)
        cross = J @ self.P[ROT, POS]
        cov = (R @ cov_body @ R.T + J @ self.P[ROT, ROT] @ np.swapaxes(J, 1, 2) + self.P[POS, POS]
               + cross + np.swapaxes(cross, 1, 2))
        self.map.insert(world, cov)


def constant_velocity_deskew(xyz_lidar: np.ndarray, times: np.ndarray, t_end: float, omega: np.ndarray,
                             velocity: np.ndarray, T_imu_lidar: np.ndarray) -> np.ndarray:
    """(N, 3) LiDAR points moved into the LiDAR frame at ``t_end``, the body moving at a constant twist.

    Parameters
    ----------
    xyz_lidar : (N, 3) m, each point in the LiDAR frame at its own time
    times : (N,) s, the points' times
    omega, velocity : (3,) rad/s and m/s, the body's angular and linear velocity in its own frame
    T_imu_lidar : (4, 4) the LiDAR in the body (IMU) frame

    With ``T_end_t = Exp(-(t_end - t) [omega, velocity])`` (first order in the translation), a body
    point ``p_t`` is ``R(-s omega) p_t - s velocity`` in the end frame, ``s = t_end - t``.
    """
    R_il, t_il = T_imu_lidar[:3, :3], T_imu_lidar[:3, 3]
    s = (t_end - np.asarray(times, dtype=np.float64))[:, None]
    body = xyz_lidar @ R_il.T + t_il
    rate = float(np.linalg.norm(omega))
    if rate > 1e-12:                                   # Rodrigues on vectors: one axis for the whole sweep
        axis = np.asarray(omega, dtype=np.float64) / rate
        theta = -rate * s
        cos, sin = np.cos(theta), np.sin(theta)
        body = body * cos + np.cross(axis, body) * sin + np.outer(body @ axis, axis) * (1.0 - cos)
    body = body - s * np.asarray(velocity, dtype=np.float64)
    return (body - t_il) @ R_il


class LOdometry(LIOdometry):
    """LiDAR-only odometry: the LIO's map and ESIKF update with a constant-velocity prior in place of the IMU.

    The prior of each scan is the last pose moved on by the last scan-to-scan motion (as a
    twist, scaled to this scan's period, and decaying with ``motion_time_constant``), and each
    sweep is deskewed with that twist when the points carry their times. The prior's pose
    covariance is the motion model's departure (``rotation_sigma``, ``position_sigma`` per 0.1 s,
    scaled with the period): the map is built from this odometry's own poses, so the pose is
    uncertain *relative to it* only by what the prediction misses. Directions the scan does not
    constrain (a degenerate stretch) keep the prediction. The world frame is the first scan's
    body frame (not gravity aligned: there is no IMU to tell where down is).

    Without an IMU the weakly observed directions (yaw and the ground plane's translations on flat
    ground) are where a LiDAR-only odometry fails, by feedback: a noisy motion estimate is
    extrapolated into the next prior and the next deskew, and the map, built from these poses,
    agrees with them. Three things break the loop (each measured on the flat preset, where
    without them seed 0 / 1 reach 0.45 / 11 m ATE):

    - the matches of one plane are weighted as sharing its error (``shared_plane_errors``,
      :class:`~rocksight.mapping.lidar_update.PointToPlane`): a plane counts once, so a
      direction only its tilt observes is not over-trusted against the prior;
    - the remembered motion decays with ``motion_time_constant`` (a first-order Gauss-Markov
      velocity), so a motion no scan confirms does not carry on forever;
    - a re-deskew (``deskew_iterations``) is kept only when the re-deskewed sweep fits the map
      better (a lower mean normalised residual): deskewing with a motion that is noise makes
      the fit worse, and keeping it amplified the noise threefold per sweep on a still start.

    Parameters
    ----------
    rotation_sigma : rad, position_sigma : m, per 0.1 s scan period
    deskew_iterations : after the update, the sweep is deskewed again with its own estimated motion
        and updated again, at most this many times (a legged gait's motion changes from sweep to
        sweep: on the short preset 0 / 1 / 2 give 5.8 / 3.5 / 2.2 cm ATE)
    motion_time_constant : s, the remembered twist decays as exp(-dt / this) (0: constant velocity)
    shared_plane_errors : weight the matches of one plane as sharing its error
    hold_matches : re-match only while an iterate moves the points by more than their own noise,
        then hold the matches (:class:`~rocksight.mapping.lidar_update.PointToPlane`). Re-matching at
        every iterate made the Gauss-Newton iterations cycle: points near a voxel face switch planes,
        the cost is piecewise and the step never falls below the tolerance (traverse 0: 484 of 600
        scans stopped at the 5-iteration limit; with 30 iterations a scan cycled with a period of 7
        steps of 0.04-0.14 deg, about its yaw's posterior sigma), so each scan's pose was wherever the
        cycle stood at the limit and the re-deskew's fit comparison compared two such poses. ATE cm,
        tuning seeds 0 / 1, re-matching every iterate -> holding: short 1.99 / 1.71 -> 1.82 / 1.80,
        flat 24.7 / 78.4 -> 29.3 / 33.9, traverse 11.8 / 4.67 -> 6.31 / (see bench_odometry). Holding
        after a fixed 2 or 3 iterates instead fails on real scans, whose first prior can be 0.5 m off
        (small_gicp's pair: 24 cm error): the schedule has to follow the motion, not a count.
    noise_from_scan : the range and bearing noise are measured from the first scan's own planes
        (:func:`~rocksight.mapping.lidar_update.estimate_point_noise`) instead of taken from the
        calibration and ``bearing_noise`` (both kept when the scan has too few flat planes). Two
        figures, for two uses: the map's points carry the sensor's noise (``measured_noise``, the
        scatter about the flattest planes, outliers dropped), so a voxel's flatness test and its
        plane's covariance judge the surface against the true noise; the update's points carry
        the scatter about every flat patch (``measured_scatter``, none dropped: the noise plus the
        roughness of surfaces the map accepts as planes, what a new point meets). On small_gicp's
        real pair (noise 6.5 mm / 0.000 deg, scatter 1.8 cm / 0.083 deg) 0.73 cm / 0.244 deg
        against its reference -> 0.57 cm / 0.165 deg; the sensor's noise in both diverges (51 cm:
        a wide prior's gate lets in mismatches weighted as if the surfaces were flat to 6 mm)
    everything else : as :class:`LIOdometry` (the IMU's noise and initialisation are unused)
    """

    def __init__(self, calibration: RigCalibration, *, rotation_sigma: float = np.radians(1.0),
                 position_sigma: float = 0.03, deskew_iterations: int = 2, motion_time_constant: float = 0.1,
                 shared_plane_errors: bool = True, noise_from_scan: bool = False, hold_matches: bool = True,
                 **kwargs):
        super().__init__(calibration, **kwargs)
        self.noise_from_scan = bool(noise_from_scan)
        self.measured_noise: PointNoise | None = None      # the sensor's noise, from the flat planes
        self.measured_scatter: PointNoise | None = None    # the scatter about every flat patch
        self.deskew_iterations = int(deskew_iterations)
        self.rotation_sigma = float(rotation_sigma)
        self.position_sigma = float(position_sigma)
        self.motion_time_constant = float(motion_time_constant)
        self.shared_plane_errors = bool(shared_plane_errors)
        self.hold_matches = bool(hold_matches)
        self.omega = np.zeros(3)       # rad/s, body frame: the last scan-to-scan motion as a twist
        self.velocity = np.zeros(3)    # m/s, body frame

    @classmethod
    def from_config(cls, config, calibration: RigCalibration) -> "LOdometry":
        """Built from a :class:`rocksight.config.MappingConfig` and the rig's calibration."""
        odo = super().from_config(config, calibration)    # the map, the update and the scan's filters
        odo.rotation_sigma = float(np.radians(config.lo_rotation_sigma))
        odo.position_sigma = float(config.lo_position_sigma)
        odo.deskew_iterations = int(config.lo_deskew_iterations)
        odo.downsample = float(config.lo_downsample)
        odo.motion_time_constant = float(config.lo_motion_time_constant)
        odo.noise_from_scan = bool(config.lo_noise_from_scan)
        odo.hold_matches = bool(config.lo_hold_matches)
        return odo

    def register_frame(self, scan: LidarScan, imus: Iterable[ImuSample] = ()) -> FrameResult:
        """Register one sweep (``imus`` is ignored: this is the LiDAR-only mode)."""
        if self.state is None:
            return self._initialise(scan)
        clock = _StageClock()
        prior, P = self._predict(scan.end)                                          # constant-velocity prior
        clock.lap("propagate")
        xyz = self._deskew_constant_velocity(scan)                                  # undistort with the last motion
        clock.lap("deskew")
        body, cov = self._with_covariances(self._prepare(xyz, self.downsample))   # range-filter, downsample, noise
        clock.lap("downsample")
        result = self.update.update(prior, P, self._model(body, cov))              # ESIKF point-to-plane update
        for _ in range(self.deskew_iterations if scan.offsets is not None else 0):
            if result.n_measurements < self.min_matches:
                break
            motion = self.omega, self.velocity
            self._remember_motion(self.state, result.state)                         # this sweep's own motion:
            xyz_again = self._deskew_constant_velocity(scan)                        # undistort again with it
            body_again, cov_again = self._with_covariances(self._prepare(xyz_again, self.downsample))
            again = self.update.update(prior, P, self._model(body_again, cov_again))
            if again.n_measurements < self.min_matches or not again.nis < result.nis:
                self.omega, self.velocity = motion      # the sweep fits the map worse (or barely): the motion was noise
                break
            result, xyz, body = again, xyz_again, body_again
        previous = self.state
        status = self._accept(result, prior, P, "prediction-only")                 # LiDAR unusable: keep the prior
        self._remember_motion(previous, self.state)
        clock.lap("update")
        return self._grow_map(xyz, body, status, result, clock)                    # grow and refine the map

    def _measure_noise(self, xyz_lidar: np.ndarray) -> None:
        """The map's and the update's noise from one scan (``noise_from_scan``), where it has the planes."""
        noise = estimate_point_noise(xyz_lidar)                                   # the flattest planes
        scatter = estimate_point_noise(xyz_lidar, outlier_ratio=np.inf)           # every flat patch
        if noise is None or scatter is None:
            return
        self.measured_noise, self.measured_scatter = noise, scatter
        self.map_noise = noise.range_noise, noise.bearing_noise
        self.range_noise, self.bearing_noise = scatter.range_noise, scatter.bearing_noise

    def _model(self, body: np.ndarray, cov: np.ndarray) -> PointToPlane:
        return PointToPlane(self.map, body, cov, gate_sigmas=self.gate_sigmas,
                            shared_plane_errors=self.shared_plane_errors, hold_matches=self.hold_matches)

    def _initialise(self, scan: LidarScan) -> FrameResult:
        # the first scan's body frame is the world; its pose is known by definition
        self.state = NavState(stamp=scan.end)
        self.P = np.eye(DIM) * 1e-10
        if self.noise_from_scan:
            self._measure_noise(self._in_range(scan.xyz))
        self._insert(self._prepare(scan.xyz, self.map_downsample))
        return FrameResult(scan.end, self.state.T_world_body, "initialised", 0,
                           scan_body=self._to_body(self._in_range(scan.xyz)))

    def _predict(self, t_end: float) -> tuple[NavState, np.ndarray]:
        dt = max(t_end - self.state.stamp, 0.0)
        decay = np.exp(-dt / self.motion_time_constant) if self.motion_time_constant > 0 else 1.0
        R = self.state.R @ so3.exp(decay * self.omega * dt)
        p = self.state.p + self.state.R @ (decay * self.velocity * dt)
        prior = replace(self.state, stamp=t_end, R=R, p=p)
        scale = dt / 0.1
        # Not carried over from the last posterior: carrying it (so a degenerate stretch would widen the
        # prior) let weak, biased constraints pull the unobserved directions on the flat preset (ATE
        # 0.45 -> 4.2 m); the weak directions keep this prediction instead.
        P = np.eye(DIM) * 1e-10
        P[ROT, ROT] = np.eye(3) * (self.rotation_sigma**2 * scale)
        P[POS, POS] = np.eye(3) * (self.position_sigma**2 * scale)
        return prior, P

    def _deskew_constant_velocity(self, scan: LidarScan) -> np.ndarray:
        if scan.offsets is None:
            return scan.xyz
        return constant_velocity_deskew(scan.xyz, scan.times, scan.end, self.omega, self.velocity,
                                        self.T_imu_lidar)

    def _remember_motion(self, before: NavState, after: NavState) -> None:
        dt = after.stamp - before.stamp
        if dt <= 0:
            return
        self.omega = so3.log(before.R.T @ after.R) / dt
        self.velocity = before.R.T @ (after.p - before.p) / dt


class TrackLost(RocksightError):
    """The odometry lost its track: a run of scans the LiDAR did not constrain or the filter did not explain.

    ``stamp`` is the sensor time (s) of the scan at which the run reached its limit, ``frame``
    its index among the registered scans, ``reason`` what the scans showed.
    """

    def __init__(self, message: str, *, stamp: float, frame: int, reason: str):
        super().__init__(message)
        self.stamp, self.frame, self.reason = float(stamp), int(frame), reason


class TrackMonitor:
    """Tells a lost track from a degenerate stretch, scan by scan.

    A scan is *unexplained* when the LiDAR did not constrain it (fewer matches than the
    odometry needs: the state is the IMU's or the motion model's prediction alone) or when its
    mean normalised squared residual (NIS) after the update is far beyond 1 (``max_nis``): the
    measurements contradict the filter's own uncertainty, the sign of a diverging filter or a
    map that no longer matches the world. ``max_frames`` unexplained scans in a row is a lost
    track (:class:`TrackLost`). A scan that constrains only some directions (degenerate) is not
    unexplained: its weak directions keep their prior and the covariance grows instead.
    What would fool it: a scene that changes (moving objects) raises the NIS without the track
    being lost; a filter confidently wrong with a self-consistent map keeps a small NIS.
    """

    def __init__(self, *, max_frames: int = 10, max_nis: float = 25.0):
        self.max_frames = int(max_frames)
        self.max_nis = float(max_nis)
        self.frames = 0
        self.run = 0
        self._reasons: list[str] = []

    def check(self, result: FrameResult) -> None:
        """Count ``result``; raises :class:`TrackLost` when the run of unexplained scans reaches its limit."""
        self.frames += 1
        if result.status in ("initialising", "initialised"):
            return
        if result.status in UNCONSTRAINED:
            reason = f"{result.n_matched} of {result.n_points} points matched a plane"
        elif np.isfinite(result.nis) and result.nis > self.max_nis:
            reason = f"residuals {result.nis:.0f}x their expected variance (NIS)"
        else:
            self.run, self._reasons = 0, []
            return
        self.run += 1
        self._reasons.append(reason)
        if self.run >= self.max_frames:
            raise TrackLost(f"track lost at t = {result.stamp:.3f} s (scan {self.frames}): {self.run} scans in a row "
                            f"the LiDAR did not constrain or the filter did not explain (last: {reason})",
                            stamp=result.stamp, frame=self.frames, reason=reason)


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
