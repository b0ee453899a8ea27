import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from rocksight.mapping import so3
from rocksight.mapping.imu import ImuPropagator, ImuSamples, deskew_points, initialise_from_still
from rocksight.mapping.state import BA, BG, DIM, POS, ROT, VEL, NavState

G = np.array([0.0, 0.0, -9.81])


def circle_truth(t, speed=1.5, yaw_rate=0.8):
    """A body driving a horizontal circle, heading along the tangent: closed form."""
    r = speed / yaw_rate
    t = np.atleast_1d(t)
    p = np.stack([r * np.sin(yaw_rate * t), r * (1 - np.cos(yaw_rate * t)), np.zeros_like(t)], axis=1)
    v = np.stack([speed * np.cos(yaw_rate * t), speed * np.sin(yaw_rate * t), np.zeros_like(t)], axis=1)
    R = Rotation.from_euler("z", (yaw_rate * t)[:, None]).as_matrix()
    gyro = np.array([0.0, 0.0, yaw_rate])
    accel = np.array([0.0, speed * yaw_rate, 9.81])  # centripetal + reaction to gravity, body frame
    return R, p, v, gyro, accel


def samples(stamps, gyro, accel, bg=np.zeros(3), ba=np.zeros(3)):
    n = len(stamps)
    return ImuSamples(stamps, np.tile(gyro + bg, (n, 1)), np.tile(accel + ba, (n, 1)))


def propagator(scale=1.0):
    return ImuPropagator(acc_noise_density=2e-3 * scale, gyro_noise_density=2e-4 * scale,
                         acc_random_walk=3e-4 * scale, gyro_random_walk=2e-5 * scale)


def test_circle_matches_the_closed_form_with_biases():
    bg, ba = np.array([0.01, -0.02, 0.005]), np.array([0.05, 0.1, -0.08])
    R0, p0, v0, gyro, accel = circle_truth(0.0)
    stamps = np.arange(0.0, 5.0, 1 / 200)
    imu = samples(stamps, gyro, accel, bg, ba)
    state = NavState(stamp=0.0, R=R0[0], p=p0[0], v=v0[0], bg=bg, ba=ba, g=G)
    P = np.zeros((DIM, DIM))
    for t_end in (0.0537, 1.3, 2.71234, 4.0):   # ends between samples, in several calls
        out = propagator().propagate(state, P, imu, t_end)
        state, P = out.state, out.P
    R, p, v, *_ = circle_truth(4.0)
    assert np.linalg.norm(so3.log(R[0].T @ state.R)) < 1e-10
    assert np.abs(state.p - p[0]).max() < 1e-9
    assert np.abs(state.v - v[0]).max() < 1e-9


def test_tumbling_body_matches_numerical_integration():
    # constant body rate about a tilted axis and constant body specific force: the
    # nominal state against an independent high-accuracy ODE solution
    omega = np.array([0.7, -0.4, 1.1])
    f = np.array([0.5, -1.0, 9.0])
    R0 = Rotation.from_euler("xyz", [0.2, -0.1, 0.5]).as_matrix()
    v0, p0 = np.array([0.3, 0.0, -0.2]), np.array([1.0, 2.0, 0.5])

    def rhs(t, y):
        R = so3.exp(omega * t)
        return np.concatenate([y[3:], R0 @ R @ f + G])

    sol = solve_ivp(rhs, (0, 2.0), np.concatenate([p0, v0]), rtol=1e-12, atol=1e-12)
    imu = samples(np.arange(0, 2.05, 1 / 400), omega, f)
    out = propagator().propagate(NavState(stamp=0.0, R=R0, p=p0, v=v0, g=G), np.zeros((DIM, DIM)), imu, 2.0)
    assert np.allclose(out.state.R, R0 @ so3.exp(omega * 2.0), atol=1e-10)
    assert np.abs(out.state.p - sol.y[:3, -1]).max() < 1e-8
    assert np.abs(out.state.v - sol.y[3:, -1]).max() < 1e-8
    # and the track gives the same motion at any time inside
    Rm, pm = out.track.poses_at(np.array([0.7777]))
    sol_m = solve_ivp(rhs, (0, 0.7777), np.concatenate([p0, v0]), rtol=1e-12, atol=1e-12)
    assert np.abs(pm[0] - sol_m.y[:3, -1]).max() < 1e-8
    assert np.allclose(Rm[0], R0 @ so3.exp(omega * 0.7777), atol=1e-10)


def test_still_imu_covariance_grows_as_the_noise_densities_say():
    prop = propagator()
    t = 10.0
    imu = samples(np.arange(0, t + 0.01, 1 / 200), np.zeros(3), -G)
    out = prop.propagate(NavState(g=G), np.zeros((DIM, DIM)), imu, t)
    P = out.P
    sa, sg, wa, wg, g = prop.acc_noise, prop.gyro_noise, prop.acc_walk, prop.gyro_walk, 9.81
    # vertical: white accel noise integrated twice, accel bias walk three times
    var_z = sa**2 * t**3 / 3 + wa**2 * t**5 / 20
    # horizontal: plus the tilt error (gyro noise, gyro bias walk) coupling gravity in
    var_x = var_z + g**2 * (sg**2 * t**5 / 20 + wg**2 * t**7 / 252)
    assert P[POS, POS][2, 2] == pytest.approx(var_z, rel=0.01)
    assert P[POS, POS][0, 0] == pytest.approx(var_x, rel=0.01)
    assert P[POS, POS][1, 1] == pytest.approx(var_x, rel=0.01)
    assert P[VEL, VEL][2, 2] == pytest.approx(sa**2 * t + wa**2 * t**3 / 3, rel=0.01)
    assert P[ROT, ROT][0, 0] == pytest.approx(sg**2 * t + wg**2 * t**3 / 3, rel=0.01)
    assert P[BG, BG][0, 0] == pytest.approx(wg**2 * t, rel=1e-9)
    assert P[BA, BA][0, 0] == pytest.approx(wa**2 * t, rel=1e-9)
    # and a Monte Carlo of the noisy IMU agrees with the vertical variance
    rng = np.random.default_rng(3)
    rate, T, n_runs = 100.0, 1.0, 200
    stamps = np.arange(0, T + 1e-9, 1 / rate)
    finals = []
    for _ in range(n_runs):
        acc = -G + rng.normal(scale=sa * np.sqrt(rate), size=(len(stamps), 3))
        o = prop.propagate(NavState(g=G), np.zeros((DIM, DIM)), ImuSamples(stamps, np.zeros((len(stamps), 3)), acc), T)
        finals.append(o.state.v[2])
    # sampled white noise of std sa sqrt(rate) integrates to a velocity std sa sqrt(T):
    # within 3 sigma of the estimate of a std from 200 runs (5 %)
    assert np.std(finals) == pytest.approx(sa * np.sqrt(T), rel=0.15)


def test_deskew_restores_the_true_points():
    rng = np.random.default_rng(7)
    world = rng.uniform(-10, 10, size=(5000, 3))
    T_imu_lidar = np.eye(4)
    T_imu_lidar[:3, :3] = Rotation.from_euler("xyz", [0.05, -0.3, 1.2]).as_matrix()
    T_imu_lidar[:3, 3] = [0.1, -0.05, 0.2]
    t0, t1 = 1.0, 1.1
    times = np.sort(rng.uniform(t0, t1, len(world)))
    R, p, v, gyro, accel = circle_truth(times, speed=2.0, yaw_rate=1.5)
    # what the LiDAR measures: each point in the LiDAR frame at its own time
    body = np.einsum("nji,nj->ni", R, world - p)
    lidar = (body - T_imu_lidar[:3, 3]) @ T_imu_lidar[:3, :3]
    R0, p0, v0, *_ = circle_truth(t0, speed=2.0, yaw_rate=1.5)
    imu = samples(np.arange(0.9, 1.2, 1 / 200), gyro, accel)
    out = propagator().propagate(NavState(stamp=t0, R=R0[0], p=p0[0], v=v0[0], g=G), np.zeros((DIM, DIM)), imu, t1)
    undistorted = deskew_points(lidar, times, out.track, T_imu_lidar)
    Re, pe, *_ = circle_truth(t1, speed=2.0, yaw_rate=1.5)
    expected = ((world - pe[0]) @ Re[0] - T_imu_lidar[:3, 3]) @ T_imu_lidar[:3, :3]
    assert np.abs(undistorted - expected).max() < 1e-9
    # without deskew the sweep's motion (20 cm, 8.6 deg) displaces far points by decimetres
    assert np.abs(lidar - expected).max() > 0.5


def test_initialisation_from_a_tilted_still_start():
    rng = np.random.default_rng(11)
    R_true = Rotation.from_euler("ZYX", [0.0, 0.12, -0.2]).as_matrix()  # yaw 0, pitch, roll
    bias = np.array([0.003, -0.002, 0.001])
    rate, n = 200.0, 400
    f = R_true.T @ np.array([0.0, 0.0, 9.80])
    imu = ImuSamples(np.arange(n) / rate, bias + rng.normal(scale=2e-4 * np.sqrt(rate), size=(n, 3)),
                     f + rng.normal(scale=2e-3 * np.sqrt(rate), size=(n, 3)))
    init = initialise_from_still(imu, acc_noise_density=2e-3, gyro_noise_density=2e-4)
    assert init.still, init.reason
    assert np.degrees(np.linalg.norm(so3.log(R_true.T @ init.state.R))) < 0.05
    assert np.abs(init.state.bg - bias).max() < 3 * 2e-4 * np.sqrt(rate) / np.sqrt(n) + 1e-6
    assert init.gravity == pytest.approx(9.80, abs=0.01)
    assert np.allclose(init.state.g, [0, 0, -init.gravity])
    # a start that is walking (1 Hz sway of 0.5 m/s^2 and 0.3 rad/s) is flagged
    t = imu.stamps
    sway = np.sin(2 * np.pi * t)[:, None]
    moving = ImuSamples(t, imu.gyro + 0.3 * sway, imu.accel + 0.5 * sway)
    flagged = initialise_from_still(moving, acc_noise_density=2e-3, gyro_noise_density=2e-4)
    assert not flagged.still and "std" in flagged.reason
