"""A MEMS IMU: exact readings from the body trajectory, plus noise and drifting biases.

Discrete model at rate ``f`` (period ``dt``), per axis:

- white noise with ``sigma = density * sqrt(f)`` (density in unit/sqrt(Hz));
- a bias that starts at a drawn value (std ``acc_bias`` / ``gyro_bias``) and
  random-walks with steps of std ``random_walk * sqrt(dt)``.

``reading = truth + bias + white``. The truth comes from
:meth:`~rocksight.simulation.trajectory.BodyTrajectory.imu_truth`: angular
rate in the body frame and specific force ``R^T (a - g)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ImuReadings", "simulate_imu"]


@dataclass(frozen=True, eq=False)
class ImuReadings:
    """IMU samples and their truth.

    t : (N,) s; gyro, accel : (N, 3) rad/s, m/s^2 (what the sensor reports);
    gyro_true, accel_true : (N, 3) exact values; gyro_bias, accel_bias : (N, 3) the biases in them.
    """

    t: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    gyro_true: np.ndarray
    accel_true: np.ndarray
    gyro_bias: np.ndarray
    accel_bias: np.ndarray


def _bias_walk(rng: np.random.Generator, n: int, initial_std: float, walk: float, dt: float) -> np.ndarray:
    start = rng.normal(0.0, initial_std, 3)
    steps = rng.normal(0.0, walk * np.sqrt(dt), (n, 3))
    steps[0] = 0.0
    return start + np.cumsum(steps, axis=0)


def simulate_imu(rng: np.random.Generator, trajectory, spec, t: np.ndarray | None = None) -> ImuReadings:
    """IMU samples at ``spec.imu_rate`` over ``[0, spec.duration]`` (or at times ``t``).

    Parameters
    ----------
    rng : Generator for the noise and biases (unused when ``spec.imu_noise`` is False)
    trajectory : BodyTrajectory
    spec : SequenceSpec (rate, densities, random walks, initial bias stds, gravity)
    """
    dt = 1.0 / spec.imu_rate
    if t is None:
        t = np.arange(int(np.floor(spec.duration * spec.imu_rate + 1e-9)) + 1) * dt
    t = np.asarray(t, dtype=np.float64)
    gyro_true, accel_true = trajectory.imu_truth(t, spec.gravity)
    n = len(t)
    if not spec.imu_noise:
        zero = np.zeros((n, 3))
        return ImuReadings(t, gyro_true.copy(), accel_true.copy(), gyro_true, accel_true, zero, zero.copy())
    sqrt_rate = np.sqrt(spec.imu_rate)
    gyro_bias = _bias_walk(rng, n, spec.gyro_bias, spec.gyro_random_walk, dt)
    accel_bias = _bias_walk(rng, n, spec.acc_bias, spec.acc_random_walk, dt)
    gyro = gyro_true + gyro_bias + rng.normal(0.0, spec.gyro_noise_density * sqrt_rate, (n, 3))
    accel = accel_true + accel_bias + rng.normal(0.0, spec.acc_noise_density * sqrt_rate, (n, 3))
    return ImuReadings(t, gyro, accel, gyro_true, accel_true, gyro_bias, accel_bias)
