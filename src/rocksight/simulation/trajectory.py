"""A quadruped-like body trajectory with exact derivatives.

Everything is analytic, so the IMU readings derived from it are exact:

- the ground track is a closed loop ``c(u)`` (a circle plus a few random
  Fourier harmonics: turns of varying sharpness), walked with the progress
  ``u(t) = omega * integral(g)`` where the gait envelope ``g(t)`` in [0, 1]
  is a sum of quintic smooth steps (0 while standing, 1 while walking): so
  position is C2 and its velocity and acceleration are closed-form;
- height is a Fourier fit of the terrain along the loop (the body follows
  the relief smoothed over ``terrain_smoothing`` metres) plus the body
  height, the trot bounce and a small vibration, all scaled by ``g``;
- attitude is Z-Y-X Euler angles: yaw from the loop's tangent, pitch from
  the smoothed slope plus gait sway and vibration, roll from gait sway and
  vibration; the body rate is the exact map of the Euler rates
  (``omega_body = vee(R^T dR/dt)``).

The body frame is the IMU frame (x forward, y left, z up); the world is
gravity-aligned, z up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BodyState", "BodyTrajectory", "GaitSchedule", "LoopPath", "euler_to_matrix", "fit_height", "gait_terms",
           "plan_loop", "plan_schedule"]


# --------------------------------------------------------------------------- small analytic pieces


def _smoothstep(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Quintic smooth step S(x) on [0, 1] (0 before, 1 after): (integral, S, S', S'')."""
    x = np.asarray(x, dtype=np.float64)
    c = np.clip(x, 0.0, 1.0)
    inside = (x > 0) & (x < 1)
    s = c**3 * (10 - 15 * c + 6 * c * c)
    ds = np.where(inside, 30 * c * c * (1 - c) ** 2, 0.0)
    dds = np.where(inside, 60 * c * (1 - c) * (1 - 2 * c), 0.0)
    integral = np.where(x <= 0, 0.0, np.where(x >= 1, 0.5 + (x - 1), c**4 * (2.5 - 3 * c + c * c)))
    return integral, s, ds, dds


def euler_to_matrix(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(N, 3, 3) ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (radians)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    R = np.empty((len(np.atleast_1d(roll)), 3, 3))
    R[:, 0, 0] = cy * cp
    R[:, 0, 1] = cy * sp * sr - sy * cr
    R[:, 0, 2] = cy * sp * cr + sy * sr
    R[:, 1, 0] = sy * cp
    R[:, 1, 1] = sy * sp * sr + cy * cr
    R[:, 1, 2] = sy * sp * cr - cy * sr
    R[:, 2, 0] = -sp
    R[:, 2, 1] = cp * sr
    R[:, 2, 2] = cp * cr
    return R


@dataclass(frozen=True, eq=False)
class LoopPath:
    """A closed ground track ``c(u) = sum_k a_k cos(k u) + b_k sin(k u)``, u in radians.

    ``cos_coef``, ``sin_coef`` : (K + 1, 2) metres (x, y) for harmonics 0..K.
    """

    cos_coef: np.ndarray
    sin_coef: np.ndarray

    def derivatives(self, u: np.ndarray, order: int = 2) -> list[np.ndarray]:
        """[c, c', c'', ...] up to ``order``, each (N, 2) metres per radian^k."""
        u = np.atleast_1d(np.asarray(u, dtype=np.float64))
        k = np.arange(len(self.cos_coef), dtype=np.float64)
        ku = np.outer(u, k)
        cos, sin = np.cos(ku), np.sin(ku)
        out = []
        for d in range(order + 1):
            # d-th derivative of cos(ku) is k^d cos(ku + d pi/2); of sin(ku) is k^d sin(ku + d pi/2)
            kd = k**d
            phase = d % 4
            c_d = [cos, -sin, -cos, sin][phase]
            s_d = [sin, cos, -sin, -cos][phase]
            out.append(np.einsum("nk,kc->nc", c_d * kd, self.cos_coef)
                       + np.einsum("nk,kc->nc", s_d * kd, self.sin_coef))
        return out

    def length(self, n: int = 4096) -> float:
        """Metres around the loop."""
        u = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        return float(np.linalg.norm(self.derivatives(u, 1)[1], axis=1).mean() * 2 * np.pi)

    def points(self, spacing: float) -> tuple[np.ndarray, np.ndarray]:
        """Points every ~``spacing`` metres: (u (M,), xy (M, 2))."""
        n = max(16, int(np.ceil(self.length() / spacing)))
        u = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        return u, self.derivatives(u, 0)[0]


def plan_loop(rng: np.random.Generator, walk_length: float, radius_bounds: tuple[float, float],
              wobble: float, n_harmonics: int = 3) -> LoopPath:
    """A random loop about the origin, sized so ``walk_length`` metres go once around.

    The start (u = 0) lies on the loop; harmonics 2..n_harmonics+1 with
    amplitude ``wobble * r / k`` make turns of varying sharpness.
    """
    r = float(np.clip(walk_length / (2 * np.pi), *radius_bounds))
    K = n_harmonics + 1
    cos_coef = np.zeros((K + 2, 2))
    sin_coef = np.zeros((K + 2, 2))
    direction = 1.0 if rng.uniform() < 0.5 else -1.0
    cos_coef[1] = (r, 0.0)
    sin_coef[1] = (0.0, direction * r)
    for k in range(2, K + 1):
        amp = wobble * r / k * rng.uniform(0.5, 1.0)
        phase = rng.uniform(0, 2 * np.pi)
        # a radial wobble (r + amp cos(k u + phase)) (cos u, dir sin u), expanded in harmonics k +- 1
        c, s = np.cos(phase), np.sin(phase)
        for m, sign in ((k + 1, 1.0), (k - 1, -1.0)):
            cos_coef[m] += 0.5 * amp * np.array([c, sign * direction * s])
            sin_coef[m] += 0.5 * amp * np.array([-s, sign * direction * c])
    # rotate the loop by a random angle (it stays centred on the origin)
    a = rng.uniform(0, 2 * np.pi)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return LoopPath(cos_coef @ R.T, sin_coef @ R.T)


@dataclass(frozen=True, eq=False)
class GaitSchedule:
    """When the robot walks: ``g(t) = sum_i S((t - up_i)/T) - S((t - down_i)/T)``.

    ``up`` and ``down`` (s) are the starts of the speed-up and slow-down ramps
    (``down`` may be +inf: still walking at the end); ``ramp`` T (s).
    The progress over one walking segment is ``omega * (down - up)``.
    """

    up: np.ndarray
    down: np.ndarray
    ramp: float

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(integral of g (s), g, g' (1/s), g'' (1/s^2)), each (N,)."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))[:, None]
        T = self.ramp
        iu, su, dsu, ddsu = _smoothstep((t - self.up[None, :]) / T)
        finite = np.isfinite(self.down)
        down = np.where(finite, self.down, 0.0)[None, :]
        idn, sdn, dsdn, ddsdn = _smoothstep((t - down) / T)
        idn, sdn, dsdn, ddsdn = (np.where(finite[None, :], x, 0.0) for x in (idn, sdn, dsdn, ddsdn))
        return (T * (iu - idn).sum(1), (su - sdn).sum(1), (dsu - dsdn).sum(1) / T, (ddsu - ddsdn).sum(1) / T**2)


@dataclass(frozen=True, eq=False)
class BodyState:
    """The body (IMU) frame at N times, world frame G (z up).

    p, v, a : (N, 3) m, m/s, m/s^2; R : (N, 3, 3) ``R_world_body``;
    omega : (N, 3) rad/s, body-frame angular rate; euler : (N, 3) roll, pitch, yaw (rad).
    """

    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    R: np.ndarray
    omega: np.ndarray
    euler: np.ndarray

    @property
    def T(self) -> np.ndarray:
        """(N, 4, 4) ``T_world_body``."""
        T = np.zeros((len(self.t), 4, 4))
        T[:, :3, :3] = self.R
        T[:, :3, 3] = self.p
        T[:, 3, 3] = 1.0
        return T


@dataclass(frozen=True, eq=False)
class BodyTrajectory:
    """The analytic body motion; :meth:`state` evaluates it at any times.

    Attributes
    ----------
    path : LoopPath, the ground track
    schedule : GaitSchedule, when the robot walks
    omega : rad/s, loop progress rate while walking
    height_cos, height_sin : (H + 1,) m, Fourier series in u of the smoothed terrain height
    body_height : m
    gait : dict of amplitudes (m, rad) and frequencies (Hz) of bounce, sway and vibration
    t0 : s, the clock at the sequence start (schedule times are relative to it)
    """

    path: LoopPath
    schedule: GaitSchedule
    omega: float
    height_cos: np.ndarray
    height_sin: np.ndarray
    body_height: float
    gait: dict
    t0: float = 0.0

    def _height(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        k = np.arange(len(self.height_cos), dtype=np.float64)
        ku = np.outer(u, k)
        c, s = np.cos(ku), np.sin(ku)
        hc, hs = self.height_cos, self.height_sin
        h = np.einsum("nk,k->n", c, hc) + np.einsum("nk,k->n", s, hs)
        dh = np.einsum("nk,k->n", c, k * hs) - np.einsum("nk,k->n", s, k * hc)
        ddh = -np.einsum("nk,k->n", c, k * k * hc) - np.einsum("nk,k->n", s, k * k * hs)
        return h, dh, ddh

    def state(self, t: np.ndarray) -> BodyState:
        """Pose, velocity, acceleration and body rate at times ``t`` ((N,) s)."""
        t_abs = np.atleast_1d(np.asarray(t, dtype=np.float64))
        t = t_abs - self.t0
        G, g, dg, ddg = self.schedule.evaluate(t)
        w = self.omega
        u, du, ddu = w * G, w * g, w * dg
        c, c1, c2, c3 = self.path.derivatives(u, 3)
        h, h1, h2 = self._height(u)

        # ground track and smoothed terrain height
        p = np.column_stack([c, h + self.body_height])
        v = np.column_stack([c1 * du[:, None], h1 * du])
        a = np.column_stack([c2 * du[:, None] ** 2 + c1 * ddu[:, None], h2 * du**2 + h1 * ddu])

        # yaw from the tangent; pitch from the smoothed slope along it
        speed2 = np.einsum("nk,nk->n", c1, c1)
        yaw = np.arctan2(c1[:, 1], c1[:, 0])
        dyaw_du = (c1[:, 0] * c2[:, 1] - c1[:, 1] * c2[:, 0]) / speed2
        ds = np.sqrt(speed2)  # |c'|
        dds = np.einsum("nk,nk->n", c1, c2) / ds
        slope = h1 / ds
        dslope_du = (h2 * ds - h1 * dds) / speed2
        pitch = -np.arctan(slope)
        dpitch = -dslope_du / (1 + slope**2) * du
        roll = np.zeros_like(t)
        droll = np.zeros_like(t)
        dyaw = dyaw_du * du

        # gait and vibration, scaled by the walking envelope g (zero while standing)
        gp = self.gait
        for axis, amp, freq, phase in gp["terms"]:
            wt = 2 * np.pi * freq
            s, ds_, dds_ = np.sin(wt * t + phase), wt * np.cos(wt * t + phase), -wt * wt * np.sin(wt * t + phase)
            val = amp * g * s
            d1 = amp * (dg * s + g * ds_)
            d2 = amp * (ddg * s + 2 * dg * ds_ + g * dds_)
            if axis in ("x", "y", "z"):
                k = "xyz".index(axis)
                p[:, k] += val
                v[:, k] += d1
                a[:, k] += d2
            elif axis == "roll":
                roll = roll + val
                droll = droll + d1
            elif axis == "pitch":
                pitch = pitch + val
                dpitch = dpitch + d1

        R = euler_to_matrix(roll, pitch, yaw)
        # body rate from Z-Y-X Euler rates: omega = droll e_x + Rx^T (dpitch e_y + Ry^T dyaw e_z)
        cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
        omega = np.column_stack([droll - sp * dyaw, cr * dpitch + sr * cp * dyaw, -sr * dpitch + cr * cp * dyaw])
        return BodyState(t_abs, p, v, a, R, omega, np.column_stack([roll, pitch, yaw]))

    def poses_fast(self, t: np.ndarray, step: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
        """(R (N, 3, 3), p (N, 3)) at many times ``t``: the exact state on a ``step`` grid, interpolated.

        For the LiDAR's per-point times (24k per sweep). Linear interpolation
        over 1 ms errs by ~|a| step^2 / 8 (~1 um at 10 m/s^2) in position and
        as little in rotation (the matrix is off orthonormal by ~1e-9).
        """
        t = np.asarray(t, dtype=np.float64)
        lo, hi = float(t.min()), float(t.max())
        n = max(2, int(np.ceil((hi - lo) / step)) + 1)
        grid = np.linspace(lo, hi, n) if hi > lo else np.array([lo, lo + step])
        s = self.state(grid)
        k = np.clip(np.searchsorted(grid, t, side="right") - 1, 0, len(grid) - 2)
        w = (t - grid[k]) / (grid[k + 1] - grid[k])
        R = s.R[k] + w[:, None, None] * (s.R[k + 1] - s.R[k])
        p = s.p[k] + w[:, None] * (s.p[k + 1] - s.p[k])
        return R, p

    def poses(self, t: np.ndarray) -> np.ndarray:
        """(N, 4, 4) ``T_world_body`` at times ``t``."""
        return self.state(t).T

    def imu_truth(self, t: np.ndarray, gravity: float = 9.81) -> tuple[np.ndarray, np.ndarray]:
        """Exact (gyro (N, 3) rad/s, specific force (N, 3) m/s^2) in the body frame.

        ``f = R^T (a - g)`` with ``g = (0, 0, -gravity)``: +gravity along body z when level and still.
        """
        s = self.state(t)
        f_world = s.a + np.array([0.0, 0.0, gravity])
        return s.omega, np.einsum("nji,nj->ni", s.R, f_world)


# --------------------------------------------------------------------------- building one


def fit_height(path: LoopPath, height, smoothing: float, footprint: float = 0.25, n: int = 2048
               ) -> tuple[np.ndarray, np.ndarray]:
    """Fourier series in u of the terrain height along the loop, keeping wavelengths >= ``smoothing``.

    ``height`` maps (M, 2) xy -> (M,) metres; it is averaged over a small
    footprint (the legs' stance) before the fit.
    """
    u = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    xy = path.derivatives(u, 0)[0]
    offsets = footprint * np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], dtype=np.float64)
    z = np.mean([height(xy + o) for o in offsets], axis=0)
    K = max(1, int(path.length() / smoothing))
    K = min(K, n // 4)
    coef = np.fft.rfft(z) / n
    cos_c = 2 * coef.real[: K + 1]
    sin_c = -2 * coef.imag[: K + 1]
    cos_c[0] /= 2
    sin_c[0] = 0.0
    return cos_c, sin_c


def plan_schedule(still: float, duration: float, ramp: float, omega: float, stops_u: list[float],
                  pause: float) -> GaitSchedule:
    """Walk from ``still``, stop with progress exactly at each of ``stops_u`` (rad), wait ``pause``."""
    up, down = [], []
    t, u = still, 0.0
    for us in stops_u:
        t_down = t + (us - u) / omega
        up.append(t)
        down.append(t_down)
        t, u = t_down + ramp + pause, us
    up.append(t)
    down.append(np.inf)
    return GaitSchedule(np.asarray(up), np.asarray(down), float(ramp))


def gait_terms(rng: np.random.Generator, spec) -> list[tuple[str, float, float, float]]:
    """(axis, amplitude, frequency Hz, phase) of the trot bounce, sway and vibration tones."""
    f = spec.gait_frequency
    terms = [("z", spec.bounce, f, rng.uniform(0, 2 * np.pi)),
             ("pitch", np.deg2rad(spec.pitch_sway_deg), f, rng.uniform(0, 2 * np.pi)),
             ("roll", np.deg2rad(spec.roll_sway_deg), f / 2, rng.uniform(0, 2 * np.pi))]
    for freq in spec.vibration_frequency:
        for axis in ("x", "z"):
            terms.append((axis, spec.vibration * rng.uniform(0.5, 1.0), freq * rng.uniform(0.97, 1.03),
                          rng.uniform(0, 2 * np.pi)))
        for axis in ("roll", "pitch"):
            terms.append((axis, np.deg2rad(spec.vibration_deg) * rng.uniform(0.5, 1.0),
                          freq * rng.uniform(0.97, 1.03), rng.uniform(0, 2 * np.pi)))
    return terms
