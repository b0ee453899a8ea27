"""A synthetic LiDAR-inertial run with exact ground truth (for tests and benchmarks/bench_mapping.py).

A body starts still for ``still`` seconds, then drives a smooth curve while
rolling and pitching a little, inside a room of planes (floor, walls, ceiling,
slanted panels, a few boxes) placed off the voxel boundaries. The IMU's rate
and specific force are the exact derivatives of the pose (central differences
of analytic functions, ~1e-8); every LiDAR return is a point on a plane seen
from the pose at its own time, with range/bearing noise.
"""

from __future__ import annotations

import numpy as np

from rocksight.io.sequences.base import ImuSample, LidarCalibration, LidarScan, RigCalibration
from rocksight.mapping import so3
from rocksight.mapping.voxel_map import point_covariances

G = np.array([0.0, 0.0, -9.81])


def _ramp(s):
    s = np.maximum(s, 0.0)
    return s**3 / (1.0 + s**3)          # 0 with zero first and second derivatives at s = 0, -> 1


def pose(t, still=1.0):
    """R_world_body (N, 3, 3) and position (N, 3) at times t (N,)."""
    t = np.atleast_1d(np.asarray(t, dtype=np.float64))
    s = t - still
    w = _ramp(s)
    sp = np.maximum(s, 0.0)
    p = np.stack([w * 0.9 * sp, w * 0.4 * np.sin(0.8 * sp), w * 0.05 * np.sin(2.0 * sp)], axis=1)
    phi = np.stack([w * 0.04 * np.sin(3.0 * sp), w * 0.03 * np.sin(2.3 * sp), w * 0.35 * sp], axis=1)
    return so3.exp(phi), p


def imu_readings(t, still=1.0, h=1e-4):
    """Exact gyro (N, 3) and specific force (N, 3) in the body frame."""
    R, _ = pose(t, still)
    Rp, pp = pose(t + h, still)
    Rm, pm = pose(t - h, still)
    _, p0 = pose(t, still)
    omega = so3.vee(np.swapaxes(R, 1, 2) @ (Rp - Rm) / (2 * h))
    acc_world = (pp - 2 * p0 + pm) / h**2
    f = np.einsum("nji,nj->ni", R, acc_world - G)
    return omega, f


# planes: (point on the plane, unit normal, two in-plane axes, half extents)
def room_planes():
    planes = []

    def add(c, n, u, a, b):
        n, u = np.asarray(n, float), np.asarray(u, float)
        n /= np.linalg.norm(n)
        u -= (u @ n) * n
        u /= np.linalg.norm(u)
        planes.append((np.asarray(c, float), n, u, np.cross(n, u), a, b))

    add([2.0, 0.0, -0.43], [0, 0, 1], [1, 0, 0], 8.0, 8.0)          # floor
    add([2.0, 0.0, 3.61], [0, 0, -1], [1, 0, 0], 8.0, 8.0)          # ceiling
    add([9.87, 0.0, 1.5], [-1, 0, 0], [0, 1, 0], 8.0, 2.0)          # walls
    add([-5.93, 0.0, 1.5], [1, 0, 0], [0, 1, 0], 8.0, 2.0)
    add([2.0, 7.89, 1.5], [0, -1, 0], [1, 0, 0], 8.0, 2.0)
    add([2.0, -6.13, 1.5], [0, 1, 0], [1, 0, 0], 8.0, 2.0)
    add([4.1, 3.2, 0.7], [-0.6, -0.8, 0.3], [0, 0, 1], 1.2, 1.0)   # slanted panels
    add([-2.3, -3.1, 0.9], [0.7, 0.5, 0.2], [0, 0, 1], 1.0, 1.2)
    for cx, cy, hs in [(3.3, -2.2, 0.6), (-1.7, 2.6, 0.45), (6.6, 2.0, 0.5)]:   # boxes (4 sides and a top)
        add([cx + hs, cy, -0.43 + hs], [1, 0, 0], [0, 1, 0], hs, hs)
        add([cx - hs, cy, -0.43 + hs], [-1, 0, 0], [0, 1, 0], hs, hs)
        add([cx, cy + hs, -0.43 + hs], [0, 1, 0], [1, 0, 0], hs, hs)
        add([cx, cy - hs, -0.43 + hs], [0, -1, 0], [1, 0, 0], hs, hs)
        add([cx, cy, -0.43 + 2 * hs], [0, 0, 1], [1, 0, 0], hs, hs)
    return planes


def sample_surface(rng, n, planes=None):
    planes = room_planes() if planes is None else planes
    area = np.array([4 * a * b for *_, a, b in planes])
    which = rng.choice(len(planes), size=n, p=area / area.sum())
    out = np.empty((n, 3))
    for k, (c, nrm, u, v, a, b) in enumerate(planes):
        m = which == k
        uv = rng.uniform(-1, 1, size=(m.sum(), 2)) * [a, b]
        out[m] = c + uv[:, :1] * u + uv[:, 1:] * v
    return out


def T_imu_lidar():
    T = np.eye(4)
    T[:3, :3] = so3.exp(np.array([0.0, 0.0, 0.3])) @ so3.exp(np.array([0.0, -0.2, 0.0]))
    T[:3, 3] = [0.12, -0.03, 0.15]
    return T


def make_run(seed=0, duration=4.0, still=1.0, scan_rate=10.0, imu_rate=200.0, points_per_scan=6000,
             range_noise=0.01, bearing_noise=np.radians(0.05), imu_noise=True):
    """(calibration, time-ordered messages, truth function t -> (R, p))."""
    rng = np.random.default_rng(seed)
    calib = RigCalibration(lidar=LidarCalibration(T_imu_lidar=T_imu_lidar(), range_noise=range_noise))
    T_il = calib.lidar.T_imu_lidar
    imu_t = np.arange(0.0, duration + 1e-9, 1.0 / imu_rate)
    gyro, acc = imu_readings(imu_t, still)
    if imu_noise:
        gyro = gyro + rng.normal(scale=calib.imu.gyro_noise_density * np.sqrt(imu_rate), size=gyro.shape)
        acc = acc + rng.normal(scale=calib.imu.acc_noise_density * np.sqrt(imu_rate), size=acc.shape)
    messages = [ImuSample(t, g, a) for t, g, a in zip(imu_t, gyro, acc)]
    period = 1.0 / scan_rate
    for start in np.arange(0.0, duration - period + 1e-9, period):
        world = sample_surface(rng, points_per_scan)
        offsets = np.sort(rng.uniform(0.0, period, points_per_scan))
        R, p = pose(start + offsets, still)
        body = np.einsum("nji,nj->ni", R, world - p)
        lidar = (body - T_il[:3, 3]) @ T_il[:3, :3]
        cov = point_covariances(lidar, range_noise, bearing_noise)
        lidar = lidar + np.einsum("nij,nj->ni", np.linalg.cholesky(cov), rng.normal(size=lidar.shape))
        messages.append(LidarScan(stamp=float(start), xyz=lidar, offsets=offsets))
    messages.sort(key=lambda m: m.time)
    return calib, messages, lambda t: pose(t, still)
