"""IMU processing: still-start initialisation, forward propagation with the
error-state covariance, and the pose at any time inside a sweep (deskew).

Model (DESIGN §6.1, as FAST-LIO / FAST-LIVO2): between knots the bias-corrected
rate ``w = w_m - bg`` and specific force ``a = a_m - ba`` are held constant (the
mean of the linearly interpolated measurements at the interval's two ends),
and the nominal state is integrated in closed form over each interval::

    R' = R exp(w dt)
    v' = v + g dt + R J_l(w dt) a dt
    p' = p + v dt + g dt^2 / 2 + R H(w dt) a dt^2,   H(phi) = int_0^1 int_0^s exp(u phi) du ds

so a constant-rate, constant-acceleration motion is reproduced exactly.
The error state (see :mod:`rocksight.mapping.state`) is propagated with
``P' = F P F^T + Q`` where ``Q`` discretises the continuous white-noise
densities of :class:`~rocksight.io.sequences.base.ImuCalibration`.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from rocksight.io.sequences.base import ImuCalibration, ImuSample
from rocksight.mapping import so3
from rocksight.mapping.state import BA, BG, DIM, GRAV, POS, ROT, VEL, NavState

__all__ = [
    "ImuSamples",
    "ImuInitialisation",
    "initialise_from_still",
    "ImuPropagator",
    "ImuTrack",
    "Propagation",
    "deskew_points",
]


# --------------------------------------------------------------------------- samples


@dataclass(frozen=True, eq=False)
class ImuSamples:
    """IMU readings as arrays.

    stamps : (K,) float64, s, strictly increasing
    gyro : (K, 3) float64, rad/s
    accel : (K, 3) float64, m/s^2 (specific force)
    """

    stamps: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray

    def __post_init__(self) -> None:
        stamps = np.asarray(self.stamps, dtype=np.float64).reshape(-1)
        gyro = np.asarray(self.gyro, dtype=np.float64).reshape(-1, 3)
        accel = np.asarray(self.accel, dtype=np.float64).reshape(-1, 3)
        if not (len(stamps) == len(gyro) == len(accel)):
            raise ValueError(f"IMU arrays differ in length: {len(stamps)}, {len(gyro)}, {len(accel)}")
        if len(stamps) > 1 and np.any(np.diff(stamps) <= 0):
            raise ValueError("IMU stamps must be strictly increasing")
        object.__setattr__(self, "stamps", stamps)
        object.__setattr__(self, "gyro", gyro)
        object.__setattr__(self, "accel", accel)

    def __len__(self) -> int:
        return len(self.stamps)

    @classmethod
    def from_messages(cls, samples: Iterable[ImuSample]) -> "ImuSamples":
        samples = list(samples)
        if not samples:
            return cls(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)))
        return cls(np.array([s.stamp for s in samples]), np.array([s.gyro for s in samples]),
                   np.array([s.accel for s in samples]))

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gyro and accel linearly interpolated at times ``t`` (clamped to the span)."""
        if len(self) == 0:
            raise ValueError("no IMU samples")
        t = np.asarray(t, dtype=np.float64)
        gyro = np.stack([np.interp(t, self.stamps, self.gyro[:, k]) for k in range(3)], axis=-1)
        accel = np.stack([np.interp(t, self.stamps, self.accel[:, k]) for k in range(3)], axis=-1)
        return gyro, accel


# --------------------------------------------------------------------------- initialisation


@dataclass(frozen=True, eq=False)
class ImuInitialisation:
    """The state found from a still start, and whether the start was still.

    state : the nominal state at the last sample used (yaw 0, position 0, velocity 0)
    still : False when the readings vary more than a still IMU's noise allows
    reason : why the start is not still ('' when it is)
    acc_std, gyro_std : m/s^2 and rad/s, the largest per-axis standard deviation seen
    gravity : m/s^2, |mean specific force|
    """

    state: NavState
    still: bool
    reason: str
    acc_std: float
    gyro_std: float
    gravity: float


def initialise_from_still(imu: ImuSamples, *, acc_noise_density: float, gyro_noise_density: float,
                          min_acc_std: float = 0.05, min_gyro_std: float = 0.01,
                          noise_factor: float = 4.0) -> ImuInitialisation:
    """Roll, pitch and |g| from the mean specific force, gyro bias from the mean rate.

    On a still IMU the specific force is the reaction to gravity, ``f = R^T (0, 0, |g|)``,
    so ``R^T e_z = f / |f|`` fixes roll and pitch; yaw is unobservable and set to 0.
    The start counts as still when every axis's standard deviation stays below
    ``max(min_*_std, noise_factor * density * sqrt(rate))``: white noise alone gives
    ``density * sqrt(rate)``; a moving or shaking body gives more. Fooled by a
    motion with constant rate and acceleration (a perfect uniform spin), which a
    variance test cannot see; the caller should give the first second or so.
    """
    if len(imu) < 10:
        raise ValueError(f"need at least 10 IMU samples to initialise, got {len(imu)}")
    rate = (len(imu) - 1) / max(imu.stamps[-1] - imu.stamps[0], 1e-9)
    f = imu.accel.mean(axis=0)
    gravity = float(np.linalg.norm(f))
    acc_std = float(imu.accel.std(axis=0).max())
    gyro_std = float(imu.gyro.std(axis=0).max())
    acc_limit = max(min_acc_std, noise_factor * acc_noise_density * np.sqrt(rate))
    gyro_limit = max(min_gyro_std, noise_factor * gyro_noise_density * np.sqrt(rate))
    reasons = []
    if acc_std > acc_limit:
        reasons.append(f"accelerometer std {acc_std:.3g} m/s^2 > {acc_limit:.3g}")
    if gyro_std > gyro_limit:
        reasons.append(f"gyro std {gyro_std:.3g} rad/s > {gyro_limit:.3g}")
    if not 5.0 < gravity < 15.0:
        reasons.append(f"mean specific force {gravity:.3g} m/s^2 is not gravity")
    # R = Ry(pitch) Rx(roll), the rotation with zero yaw whose R^T e_z is f / |f|
    roll = np.arctan2(f[1], f[2])
    pitch = np.arctan2(-f[0], np.hypot(f[1], f[2]))
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    state = NavState(stamp=float(imu.stamps[-1]), R=Ry @ Rx, bg=imu.gyro.mean(axis=0), g=(0.0, 0.0, -gravity))
    return ImuInitialisation(state, not reasons, "; ".join(reasons), acc_std, gyro_std, gravity)


# --------------------------------------------------------------------------- propagation


def _double_integral_coefficients(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """c1, c2 of H(phi) = I/2 + c1 [phi]x + c2 [phi]x^2 at angle theta = |phi|."""
    theta2 = theta * theta
    small = theta < 1e-4
    t = np.where(small, 1.0, theta)
    t2 = t * t                                       # products, not float powers (a pow per element)
    c1 = np.where(small, 1.0 / 6.0 - theta2 / 120.0, 1.0 / t2 - np.sin(t) / (t2 * t))
    c2 = np.where(small, 1.0 / 24.0 - theta2 / 720.0, 0.5 / t2 - (1.0 - np.cos(t)) / (t2 * t2))
    return c1, c2


def _double_integral(phi: np.ndarray) -> np.ndarray:
    """H(phi) = int_0^1 int_0^s exp(u phi) du ds = I/2 + c1 [phi]x + c2 [phi]x^2, (..., 3) -> (..., 3, 3)."""
    c1, c2 = _double_integral_coefficients(np.linalg.norm(phi, axis=-1))
    K = so3.hat(phi)
    return 0.5 * np.eye(3) + c1[..., None, None] * K + c2[..., None, None] * (K @ K)


@dataclass(frozen=True, eq=False)
class ImuTrack:
    """The nominal motion over one propagation, for poses at any time inside it.

    stamps : (K+1,) knot times, s
    R : (K+1, 3, 3), p, v : (K+1, 3), the state at each knot
    omega, acc : (K, 3) bias-corrected body rate and specific force held on [t_k, t_k+1)
    g : (3,) gravity, m/s^2
    """

    stamps: np.ndarray
    R: np.ndarray
    p: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    acc: np.ndarray
    g: np.ndarray

    def poses_at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """R_world_body (N, 3, 3) and position (N, 3) at times ``t`` (N,), s.

        Times outside the span extrapolate with the first or last interval's motion.
        """
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        if len(self.omega) == 0:
            return np.broadcast_to(self.R[0], (len(t), 3, 3)).copy(), np.broadcast_to(self.p[0], (len(t), 3)).copy()
        k = np.clip(np.searchsorted(self.stamps, t, side="right") - 1, 0, len(self.omega) - 1)
        tau = t - self.stamps[k]
        phi = self.omega[k] * tau[:, None]
        Rk = self.R[k]
        R = Rk @ so3.exp(phi)
        # p = p_k + v_k tau + (g / 2 + R_k H(w tau) a) tau^2, the closed form of propagate()
        a_world = np.einsum("nij,nj->ni", Rk @ _double_integral(phi), self.acc[k])
        p = self.p[k] + self.v[k] * tau[:, None] + (0.5 * self.g + a_world) * tau[:, None] ** 2
        return R, p


    def points_to_world(self, points_body: np.ndarray, t: np.ndarray) -> np.ndarray:
        """(N, 3) world coordinates of body-frame points (N, 3), each taken at its own time t (N,).

        The same closed form as :meth:`poses_at` without forming a matrix per point:
        within an interval the rotation axis is shared, so Rodrigues' formula and
        ``H(w tau) a = a/2 + c1 tau (w x a) + c2 tau^2 w x (w x a)`` act on vectors
        (component by component, all points at once).
        """
        points_body = np.asarray(points_body, dtype=np.float64)
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        if len(self.omega) == 0:
            return points_body @ self.R[0].T + self.p[0]
        k = np.clip(np.searchsorted(self.stamps, t, side="right") - 1, 0, len(self.omega) - 1)
        # per interval (K,): start time, rate, rotation axis, w x a, w x (w x a), a, R_k, p_k, v_k as the
        # columns of one table, gathered once per point as rows (component arrays: 1-D arithmetic throughout)
        rate = np.linalg.norm(self.omega, axis=1)
        moving = rate > 1e-12
        axis = self.omega / np.where(moving, rate, 1.0)[:, None]           # a still interval: theta = 0
        wa = np.cross(self.omega, self.acc)
        n_k = len(self.omega)
        table = np.concatenate([self.stamps[:n_k, None], np.where(moving, rate, 0.0)[:, None], axis, wa,
                                np.cross(self.omega, wa), self.acc, self.R[:n_k].reshape(n_k, 9),
                                self.p[:n_k], self.v[:n_k]], axis=1)
        g = np.take(np.ascontiguousarray(table.T), k, axis=1, mode="clip")   # (29, N); k is in range
        tau = t - g[0]
        theta = g[1] * tau
        cos, sin = np.cos(theta), np.sin(theta)
        x, y, z = np.ascontiguousarray(points_body.T)
        a0, a1, a2 = g[2], g[3], g[4]
        d = (a0 * x + a1 * y + a2 * z) * (1.0 - cos)
        # Rodrigues on vectors: pb cos + (axis x pb) sin + axis (axis . pb)(1 - cos)
        rx = x * cos + (a1 * z - a2 * y) * sin + a0 * d
        ry = y * cos + (a2 * x - a0 * z) * sin + a1 * d
        rz = z * cos + (a0 * y - a1 * x) * sin + a2 * d
        c1, c2 = _double_integral_coefficients(theta)
        tau2 = tau * tau
        c1, c2 = c1 * tau, c2 * tau2
        # R_k (rotated + H(w tau) a tau^2) + p_k + v_k tau + g tau^2 / 2
        bx = rx + tau2 * (0.5 * g[11] + c1 * g[5] + c2 * g[8])
        by = ry + tau2 * (0.5 * g[12] + c1 * g[6] + c2 * g[9])
        bz = rz + tau2 * (0.5 * g[13] + c1 * g[7] + c2 * g[10])
        out = np.empty((len(t), 3))
        for i in range(3):
            out[:, i] = (g[14 + 3 * i] * bx + g[15 + 3 * i] * by + g[16 + 3 * i] * bz + g[23 + i]
                         + g[26 + i] * tau + (0.5 * self.g[i]) * tau2)
        return out


@dataclass(frozen=True, eq=False)
class Propagation:
    """The result of propagating to ``state.stamp``: the state, its covariance, the track."""

    state: NavState
    P: np.ndarray
    track: ImuTrack


class ImuPropagator:
    """Forward propagation of the nominal state and the 19-dim error-state covariance.

    Parameters
    ----------
    acc_noise_density : m/s^2/sqrt(Hz), white noise of the specific force
    gyro_noise_density : rad/s/sqrt(Hz), white noise of the rate
    acc_random_walk : m/s^3/sqrt(Hz), accelerometer bias random walk
    gyro_random_walk : rad/s^2/sqrt(Hz), gyro bias random walk
    """

    def __init__(self, *, acc_noise_density: float, gyro_noise_density: float,
                 acc_random_walk: float, gyro_random_walk: float):
        self.acc_noise = float(acc_noise_density)
        self.gyro_noise = float(gyro_noise_density)
        self.acc_walk = float(acc_random_walk)
        self.gyro_walk = float(gyro_random_walk)

    @classmethod
    def from_calibration(cls, imu: ImuCalibration) -> "ImuPropagator":
        return cls(acc_noise_density=imu.acc_noise_density, gyro_noise_density=imu.gyro_noise_density,
                   acc_random_walk=imu.acc_random_walk, gyro_random_walk=imu.gyro_random_walk)

    def propagate(self, state: NavState, P: np.ndarray, imu: ImuSamples, t_end: float) -> Propagation:
        """Propagate ``state`` (at ``state.stamp``) and its covariance ``P`` (19, 19) to ``t_end``.

        ``imu`` should cover ``[state.stamp, t_end]`` (with the last sample before
        ``state.stamp`` if there is one); readings are clamped outside its span.
        """
        if t_end < state.stamp:
            raise ValueError(f"cannot propagate backwards: {t_end} < {state.stamp}")
        inside = imu.stamps[(imu.stamps > state.stamp) & (imu.stamps < t_end)]
        knots = np.concatenate([[state.stamp], inside, [t_end]]) if t_end > state.stamp else np.array([state.stamp])
        gyro, accel = imu.at(knots)
        omega = 0.5 * (gyro[1:] + gyro[:-1]) - state.bg   # rate held on each interval
        acc = 0.5 * (accel[1:] + accel[:-1]) - state.ba    # specific force held on each interval
        dts = np.diff(knots)
        n = len(dts)
        R = np.empty((n + 1, 3, 3))
        p = np.empty((n + 1, 3))
        v = np.empty((n + 1, 3))
        R[0], p[0], v[0] = state.R, state.p, state.v
        g = state.g
        phis = omega * dts[:, None]
        dR = so3.exp(phis)
        Jl = so3.left_jacobian(phis)
        H = _double_integral(phis)
        Jr = so3.right_jacobian(phis)
        P = np.array(P, dtype=np.float64)
        for k in range(n):  # a few tens of IMU intervals per sweep: the recursion is inherently sequential
            dt = dts[k]
            Rk = R[k]
            R[k + 1] = Rk @ dR[k]
            v[k + 1] = v[k] + g * dt + Rk @ (Jl[k] @ acc[k]) * dt
            p[k + 1] = p[k] + v[k] * dt + 0.5 * g * dt**2 + Rk @ (H[k] @ acc[k]) * dt**2
            P = self._covariance_step(P, Rk, dR[k], Jr[k], acc[k], dt)
        new = NavState(stamp=float(t_end), R=R[-1], p=p[-1], v=v[-1], bg=state.bg, ba=state.ba, g=g,
                       inv_exposure=state.inv_exposure)
        return Propagation(new, 0.5 * (P + P.T), ImuTrack(knots, R, p, v, omega, acc, g.copy()))

    def _covariance_step(self, P: np.ndarray, R: np.ndarray, dR: np.ndarray, Jr: np.ndarray, a: np.ndarray,
                         dt: float) -> np.ndarray:
        """P' = F P F^T + Q over one interval of length dt."""
        I3 = np.eye(3)
        Ra = R @ so3.hat(a)
        F = np.eye(DIM)
        F[ROT, ROT] = dR.T                    # dtheta' = exp(-w dt) dtheta - J_r dt dbg
        F[ROT, BG] = -Jr * dt
        F[POS, ROT] = -0.5 * Ra * dt**2       # dp' = dp + dv dt + (-R[a]x dtheta - R dba + dg) dt^2/2
        F[POS, VEL] = I3 * dt
        F[POS, BA] = -0.5 * R * dt**2
        F[POS, GRAV] = 0.5 * I3 * dt**2
        F[VEL, ROT] = -Ra * dt                # dv' = dv + (-R[a]x dtheta - R dba + dg) dt
        F[VEL, BA] = -R * dt
        F[VEL, GRAV] = I3 * dt
        Q = np.zeros((DIM, DIM))
        Q[ROT, ROT] = Jr @ Jr.T * (self.gyro_noise**2 * dt)
        qa = self.acc_noise**2                # white specific-force noise, integrated once and twice
        Q[VEL, VEL] = I3 * qa * dt
        Q[POS, POS] = I3 * qa * dt**3 / 3.0
        Q[POS, VEL] = Q[VEL, POS] = I3 * qa * dt**2 / 2.0
        Q[BG, BG] = I3 * self.gyro_walk**2 * dt
        Q[BA, BA] = I3 * self.acc_walk**2 * dt
        return F @ P @ F.T + Q


# --------------------------------------------------------------------------- deskew


def deskew_points(xyz_lidar: np.ndarray, times: np.ndarray, track: ImuTrack, T_imu_lidar: np.ndarray,
                  t_ref: float | None = None) -> np.ndarray:
    """Points of a sweep moved into the LiDAR frame at one time (motion undistortion).

    Parameters
    ----------
    xyz_lidar : (N, 3) float64, m, each point in the LiDAR frame at its own time
    times : (N,) float64, s, IMU clock, each point's time
    track : the propagated motion covering the sweep
    T_imu_lidar : (4, 4) extrinsic, maps LiDAR into IMU coordinates
    t_ref : s, the time of the output frame; default the track's end (the scan's end)

    Returns
    -------
    (N, 3) float64, m, the points in the LiDAR frame at ``t_ref``.
    """
    xyz_lidar = np.asarray(xyz_lidar, dtype=np.float64)
    t_ref = float(track.stamps[-1] if t_ref is None else t_ref)
    R_il, t_il = T_imu_lidar[:3, :3], T_imu_lidar[:3, 3]
    R_e, p_e = track.poses_at(np.array([t_ref]))           # body pose at the reference time
    p_body = xyz_lidar @ R_il.T + t_il                     # LiDAR -> body at the point's time
    p_world = track.points_to_world(p_body, times)         # -> world, with the pose at each point's time
    p_body_ref = (p_world - p_e[0]) @ R_e[0]               # -> body at t_ref
    return (p_body_ref - t_il) @ R_il                      # -> LiDAR at t_ref
