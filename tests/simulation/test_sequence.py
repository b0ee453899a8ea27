"""The simulated traverse against its own ground truth: IMU integration, LiDAR on the mesh,
LiDAR-camera consistency, determinism and the bag round trip."""

import json

import numpy as np
import pytest

from rocksight.io.sequences import CameraImage, ImuSample, LidarScan, open_sequence
from rocksight.simulation.camera import CameraModel
from rocksight.simulation.raycast import RayCaster
from rocksight.simulation.scenes import Semantic
from rocksight.simulation.sequence import SimulatedSequence, rig_calibration, simulate_sequence
from rocksight.simulation.sequence_spec import SEQUENCE_PRESETS, SequenceSpec, sequence_preset

#: the short preset with exact IMU readings, small range noise and a small image (quick)
TEST_SPEC = sequence_preset("short").replace(
    name="test", imu_noise=False, range_noise=0.004, width=320, height=256, intrinsics=(225.0, 225.0, 159.5, 127.5))
SCANS_KEPT = (5, 33, 36)  # sweep indices whose truth the fixture keeps (0.5 s standing, 3.3 s / 3.6 s walking)
IMAGES_KEPT = (33, 36)  # image indices (3.35 s and 3.65 s after the start)

#: a tiny spec for determinism and the bag round trip
TINY = sequence_preset("short").replace(name="tiny", duration=0.45, still=0.2, width=48, height=40,
                                        loop_radius=(1.2, 1.2), scene_margin=1.5,
                                        intrinsics=(34.0, 34.0, 23.5, 19.5), sky_rays=1)


@pytest.fixture(scope="module")
def run():
    """(sequence, messages without big truth, {scan index: (msg, sweep)}, {image index: (msg, rendering)})."""
    seq = SimulatedSequence(TEST_SPEC, seed=2)
    messages, scans, images = [], {}, {}
    n_scan = n_image = 0
    for msg, truth in seq.generate():
        messages.append(msg)
        if isinstance(msg, LidarScan):
            if n_scan in SCANS_KEPT:
                scans[n_scan] = (msg, truth)
            n_scan += 1
        elif isinstance(msg, CameraImage):
            if n_image in IMAGES_KEPT:
                images[n_image] = (msg, truth)
            n_image += 1
    return seq, messages, scans, images


def _quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _quat_to_matrix(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _matrix_to_quat(R):
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


def integrate_imu(t, gyro, accel, R0, p0, v0, gravity, substeps=4):
    """Reference strapdown integration: cubic-spline inputs, RK4 on (q, v, p); returns (R, p) per sample."""
    from scipy.interpolate import CubicSpline

    h = (t[1] - t[0]) / substeps
    fine = np.arange(2 * substeps * (len(t) - 1) + 1) * (h / 2) + t[0]
    W, F = CubicSpline(t, gyro)(fine), CubicSpline(t, accel)(fine)
    g = np.array([0.0, 0.0, -gravity])

    def deriv(q, v, j):
        R = _quat_to_matrix(q)
        return 0.5 * _quat_mul(q, np.r_[0.0, W[j]]), R @ F[j] + g, v

    q, v, p = _matrix_to_quat(R0), v0.copy(), p0.copy()
    Rs, ps = [R0], [p0.copy()]
    for k in range(len(t) - 1):
        for s in range(substeps):
            j = 2 * (k * substeps + s)
            k1 = deriv(q, v, j)
            k2 = deriv(q + 0.5 * h * k1[0], v + 0.5 * h * k1[1], j + 1)
            k3 = deriv(q + 0.5 * h * k2[0], v + 0.5 * h * k2[1], j + 1)
            k4 = deriv(q + h * k3[0], v + h * k3[1], j + 2)
            p = p + h / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
            v = v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            q /= np.linalg.norm(q)
        Rs.append(_quat_to_matrix(q))
        ps.append(p.copy())
    return np.array(Rs), np.array(ps)


def test_imu_integration_reproduces_groundtruth(run):
    seq, messages, _, _ = run
    imu = [m for m in messages if isinstance(m, ImuSample)]
    t = np.array([m.stamp for m in imu])
    gyro = np.array([m.gyro for m in imu])
    accel = np.array([m.accel for m in imu])
    gt = seq.groundtruth
    np.testing.assert_allclose(gt.stamps, t)
    s0 = seq.trajectory.state(t[:1])
    R, p = integrate_imu(t, gyro, accel, s0.R[0], s0.p[0], s0.v[0], seq.spec.gravity)
    pos_err = np.linalg.norm(p - gt.positions, axis=1)
    rel = np.einsum("nji,njk->nik", R, gt.rotations)
    ang_err = np.rad2deg(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    assert t[-1] - t[0] == pytest.approx(5.0) and t[0] == seq.spec.start_time
    assert np.linalg.norm(gt.positions[-1] - gt.positions[0]) > 1.0  # it did walk
    # measured 3e-5 m and 1.4e-4 deg (the reference integrator's own error): 10x below the brief's 1 cm / 0.05 deg
    assert pos_err.max() < 1e-3, pos_err.max()
    assert ang_err.max() < 5e-3, ang_err.max()


def test_still_start_then_walking(run):
    seq, messages, _, _ = run
    imu = [m for m in messages if isinstance(m, ImuSample)]
    t0 = seq.spec.start_time
    still = [m for m in imu if m.stamp < t0 + seq.spec.still]
    gyro = np.array([m.gyro for m in still])
    accel = np.array([m.accel for m in still])
    assert len(still) == 400
    assert np.abs(gyro).max() < 1e-12
    np.testing.assert_allclose(np.linalg.norm(accel, axis=1), 9.81, atol=1e-9)
    walking = np.array([m.gyro for m in imu if m.stamp > t0 + 3.0])
    assert np.abs(walking).max() > 0.05  # gait sway and vibration show in the gyro


def test_trajectory_derivatives_are_exact(run):
    traj = run[0].trajectory
    t0 = run[0].spec.start_time
    t = t0 + np.linspace(0.0, 5.0, 1001)
    e = 1e-6
    s, sp, sm = traj.state(t), traj.state(t + e), traj.state(t - e)
    np.testing.assert_allclose((sp.p - sm.p) / (2 * e), s.v, atol=1e-6)
    np.testing.assert_allclose((sp.v - sm.v) / (2 * e), s.a, atol=2e-4)
    W = np.einsum("nji,njk->nik", s.R, (sp.R - sm.R) / (2 * e))
    np.testing.assert_allclose(np.column_stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]]), s.omega, atol=1e-6)
    speed = np.linalg.norm(s.v[t > t0 + 3.5, :2], axis=1)
    assert 0.3 < speed.min() and speed.max() < 1.0


def test_body_stays_above_the_terrain_off_rocks(run):
    seq = run[0]
    scene, caster = seq.world.scene, seq.world.caster
    t = seq.spec.start_time + np.linspace(0.0, seq.spec.duration, 400)
    p = seq.trajectory.state(t).p
    down = np.broadcast_to([0.0, 0.0, -1.0], p.shape)
    hits = caster.first_hits(p + [0, 0, 1.0], down, max_distance=5.0)
    assert hits.hit.all()
    below = scene.face_semantic[hits.face]
    assert not np.isin(below, [Semantic.ROCK, Semantic.TRUNK]).any()
    clearance = p[:, 2] - scene.terrain.height(p[:, :2])
    assert np.abs(clearance - seq.spec.body_height).max() < 0.08


def _lidar_world(traj, T_imu_lidar, scan, times=None):
    """LiDAR points in the world with the exact pose at each point's time (or at ``times``)."""
    T = traj.poses(scan.times if times is None else times) @ T_imu_lidar
    return np.einsum("nij,nj->ni", T[:, :3, :3], scan.xyz) + T[:, :3, 3], T


def test_lidar_points_lie_on_the_mesh_only_when_deskewed(run):
    seq, _, scans, _ = run
    msg, sweep = scans[36]
    T_il = seq.calibration.lidar.T_imu_lidar
    world, T = _lidar_world(seq.trajectory, T_il, msg)
    # recast every point's ray from the sensor at the point's own time: the hit is at its range
    rng_dir = msg.xyz / np.linalg.norm(msg.xyz, axis=1, keepdims=True)
    d = np.einsum("nij,nj->ni", T[:, :3, :3], rng_dir)
    hits = RayCaster(seq.world.scene.vertices, seq.world.scene.faces).first_hits(T[:, :3, 3], d, max_distance=50)
    sigma = seq.spec.range_noise
    err = hits.distance - np.linalg.norm(msg.xyz, axis=1)
    assert len(msg) > 10_000
    assert np.mean(np.abs(err) < 3 * sigma) > 0.99
    assert np.std(err) == pytest.approx(sigma, rel=0.1)
    exact = np.linalg.norm(world - sweep.world_true, axis=1)
    naive_world, _ = _lidar_world(seq.trajectory, T_il, msg, np.full(len(msg), msg.stamp))
    naive = np.linalg.norm(naive_world - sweep.world_true, axis=1)
    assert np.median(naive) > 4 * np.median(exact)
    assert np.median(naive) > 0.01
    # per-point times span the sweep; the message completes at its last point
    assert msg.offsets.min() >= 0 and msg.offsets.max() <= 0.1
    assert msg.time == pytest.approx(msg.stamp + msg.offsets.max())
    # standing still, a scan needs no deskewing
    still_msg, still_sweep = scans[5]
    still_naive, _ = _lidar_world(seq.trajectory, T_il, still_msg, np.full(len(still_msg), still_msg.stamp))
    assert np.percentile(np.linalg.norm(still_naive - still_sweep.world_true, axis=1), 99) < 4 * sigma


def test_scans_and_images_agree(run):
    seq, _, scans, images = run
    cam_cal = seq.calibration.camera
    model = CameraModel(cam_cal)
    shader = seq.shader()
    for index in IMAGES_KEPT:
        image_msg, rendering = images[index]
        scan, sweep = scans[index]
        assert scan.stamp <= image_msg.stamp <= scan.stamp + 0.1
        world, _ = _lidar_world(seq.trajectory, seq.calibration.lidar.T_imu_lidar, scan)
        T_world_cam = seq.trajectory.poses(np.array([image_msg.stamp]))[0] @ cam_cal.T_imu_cam
        R, c = T_world_cam[:3, :3], T_world_cam[:3, 3]
        p_cam = (world - c) @ R
        uv, inside = model.project(p_cam)
        px = np.rint(uv[inside]).astype(int)
        idx = px[:, 1] * cam_cal.width + px[:, 0]
        depth = np.linalg.norm(p_cam[inside], axis=1)
        pixel_depth = rendering.hits.distance[idx]
        assert inside.sum() > 3000
        # pixels look at the surface the LiDAR hit: depth and class agree
        dz = np.abs(pixel_depth - depth)
        assert np.median(dz) < 0.02 and np.mean(dz < 0.1) > 0.9, (np.median(dz), np.mean(dz < 0.1))
        same = dz < 0.05
        face_pixel = rendering.hits.face[idx]
        sem = seq.world.scene.face_semantic
        assert np.mean(sem[face_pixel[same]] == sem[sweep.face[inside][same]]) > 0.97
        # the pixel's colour is the surface's colour at the LiDAR point (re-rendered along the exact ray)
        pts = sweep.world_true[inside][same]
        rays = pts - c
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        radiance, _ = shader.radiance(np.broadcast_to(c, rays.shape).copy(), rays, image_msg.stamp)
        linear = radiance * image_msg.exposure * seq.spec.sensitivity * shader.white_balance
        expected = 255.0 * np.clip(linear, 0, 1) ** (1 / 2.2)
        got = image_msg.image.reshape(-1, 3)[idx[same]].astype(float)
        err = np.abs(got - expected)
        assert np.median(err) < 6.0, np.median(err)
        # and is not what another image region shows: shuffled pixels are much further off
        shuffled = got[np.random.default_rng(0).permutation(len(got))]
        assert np.median(np.abs(shuffled - expected)) > 2 * np.median(err)


def test_exposure_changes_frame_to_frame(run):
    seq, messages, _, _ = run
    tau = np.array([m.exposure for m in messages if isinstance(m, CameraImage)])
    lo, hi = seq.spec.exposure_range
    assert (tau >= lo).all() and (tau <= hi).all()
    stamps = np.array([m.stamp for m in messages if isinstance(m, CameraImage)])
    walking = stamps[1:] > seq.spec.start_time + seq.spec.still + 0.5
    change = np.abs(np.diff(np.log(tau)))
    assert np.mean(change[walking] > 1e-3) > 0.8  # the view changes, the controller follows frame by frame
    assert tau.max() / tau.min() > 1.03
    recorded = np.array([e[1] for e in seq.stats.exposures])
    np.testing.assert_array_equal(recorded, tau)


def test_messages_ordered_with_expected_counts(run):
    _, messages, _, _ = run
    times = np.array([m.time for m in messages])
    assert (np.diff(times) >= 0).all()
    kinds = [type(m).__name__ for m in messages]
    assert kinds.count("ImuSample") == 1001 and kinds.count("LidarScan") == 50 and kinds.count("CameraImage") == 50


def test_camera_distortion_round_trip():
    model = CameraModel(rig_calibration(TEST_SPEC).camera)
    rays = model.pixel_rays()
    uv, inside = model.project(rays * 3.0)
    v, u = np.mgrid[0:model.height, 0:model.width]
    assert inside.all()
    np.testing.assert_allclose(uv, np.column_stack([u.ravel(), v.ravel()]), atol=1e-6)


# --------------------------------------------------------------------------- spec, determinism, folder


def test_spec_round_trip_and_presets():
    for name in SEQUENCE_PRESETS:
        spec = sequence_preset(name)
        data = json.loads(json.dumps(spec.to_dict()))
        assert SequenceSpec.from_dict(data) == spec
    assert sequence_preset("traverse").duration == 60 and sequence_preset("flat").scene.n_trees == (0, 0)
    spinning = sequence_preset("short", lidar="spinning16")
    assert abs(spinning.T_imu_lidar[2, 0]) < 0.02  # level, unlike the forward-down avia
    with pytest.raises(ValueError, match="lidar"):
        sequence_preset("short", lidar="velodyne")
    with pytest.raises(ValueError, match="unknown SequenceSpec keys"):
        SequenceSpec.from_dict({"bogus": 1})
    for T in (TEST_SPEC.T_imu_cam, TEST_SPEC.T_imu_lidar):
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    # the camera looks forward and down: its optical axis in the body frame
    z = TEST_SPEC.T_imu_cam[:3, 2]
    assert z[0] > 0.85 and -0.5 < z[2] < -0.2


@pytest.fixture(scope="module")
def tiny_messages():
    return list(SimulatedSequence(TINY, seed=5))


def test_same_seed_same_bytes(tiny_messages):
    again = list(SimulatedSequence(TINY, seed=5))
    assert len(again) == len(tiny_messages)
    for a, b in zip(tiny_messages, again):
        assert type(a) is type(b) and a.time == b.time
        if isinstance(a, LidarScan):
            assert a.xyz.tobytes() == b.xyz.tobytes() and a.intensity.tobytes() == b.intensity.tobytes()
        elif isinstance(a, CameraImage):
            assert a.image.tobytes() == b.image.tobytes() and a.exposure == b.exposure
        else:
            assert a.accel.tobytes() == b.accel.tobytes()
    # camera frames ray cast in a helper process give the same bytes
    helped = list(SimulatedSequence(TINY, seed=5, workers=1))
    assert [m.time for m in helped] == [m.time for m in tiny_messages]
    for a, b in zip(tiny_messages, helped):
        if isinstance(a, CameraImage):
            assert a.image.tobytes() == b.image.tobytes() and a.exposure == b.exposure
    other = next(m for m in SimulatedSequence(TINY, seed=6) if isinstance(m, LidarScan))
    first = next(m for m in tiny_messages if isinstance(m, LidarScan))
    assert other.xyz.shape != first.xyz.shape or not np.array_equal(other.xyz, first.xyz)


def test_folder_round_trip(tmp_path, tiny_messages):
    out = tmp_path / "seq"
    meta = simulate_sequence(TINY, 5, out)
    for name in ("bag", "calibration.yaml", "groundtruth.tum", "scene.ply", "exposure.csv", "sequence.json"):
        assert (out / name).exists(), name
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary left behind
    read = open_sequence(out)
    back = list(read)
    assert len(back) == len(tiny_messages) == sum(meta["counts"]["topics"].values())
    assert all(x.time <= y.time for x, y in zip(back, back[1:]))
    by_kind = lambda msgs: sorted(msgs, key=lambda m: (type(m).__name__, m.time))  # noqa: E731 (ties: any order)
    for a, b in zip(by_kind(tiny_messages), by_kind(back)):
        assert type(a) is type(b)
        assert abs(a.time - b.time) < 2e-6
        if isinstance(a, CameraImage):
            np.testing.assert_array_equal(a.image, b.image)
            # the true exposure comes back from exposure.csv (a ROS image cannot carry it)
            assert b.exposure == pytest.approx(a.exposure, rel=1e-8)
        elif isinstance(a, LidarScan):
            assert abs(a.stamp - b.stamp) < 2e-6
            np.testing.assert_allclose(b.xyz, a.xyz, atol=1e-5)
            np.testing.assert_allclose(b.offsets, a.offsets, atol=2e-9)
        else:
            np.testing.assert_allclose(b.gyro, a.gyro, atol=1e-12)
    cal = read.calibration
    np.testing.assert_allclose(cal.lidar.T_imu_lidar, TINY.T_imu_lidar, atol=1e-9)
    assert cal.camera.time_offset == TINY.camera_time_offset and cal.lidar.time_offset == TINY.lidar_time_offset
    gt = SimulatedSequence(TINY, seed=5).groundtruth
    np.testing.assert_allclose(read.groundtruth.positions, gt.positions, atol=1e-8)
    from plyfile import PlyData

    faces = PlyData.read(str(out / "scene.ply"))["face"]
    assert (np.asarray(faces["semantic"]) == Semantic.ROCK).any()
    assert meta["counts"]["camera"] == sum(isinstance(m, CameraImage) for m in tiny_messages)


def test_simulator_source_by_name():
    seq = open_sequence("sim:short:3")
    assert isinstance(seq, SimulatedSequence) and seq.seed == 3 and seq.spec.name == "short"
    from rocksight.errors import InputError

    with pytest.raises(InputError, match="unknown sequence preset"):
        open_sequence("sim:nope")


# --------------------------------------------------------------------------- sensors in detail


def test_dropouts_hit_dark_and_grazing_returns(run):
    from rocksight.simulation.sweep import LidarPattern, cast_sweep

    seq = run[0]
    world = seq.world
    pattern = LidarPattern.draw(np.random.default_rng(0), "avia", 10.0, 240_000.0)
    kw = dict(range_noise=0.0, min_range=0.5, max_range=40.0)
    full = cast_sweep(np.random.default_rng(1), world.caster, world.scene, world.trajectory, pattern, 36,
                      seq.spec.T_imu_lidar, dropout_reflectance=0.0, **kw)
    q0 = 12 * seq.spec.dropout_reflectance  # a less sensitive detector, so many returns are near its threshold
    some = cast_sweep(np.random.default_rng(1), world.caster, world.scene, world.trajectory, pattern, 36,
                      seq.spec.T_imu_lidar, dropout_reflectance=q0, **kw)
    assert len(some.xyz) < len(full.xyz)
    kept = np.isin(full.offsets, some.offsets)
    # the return strength of every ray that hit (face-mean albedo, incidence, range)
    scene = world.scene
    albedo = scene.vertex_albedo[scene.faces[full.face]].mean(axis=1) @ np.array([0.2126, 0.7152, 0.0722])
    r = np.linalg.norm(full.xyz, axis=1)
    R, p = world.trajectory.poses_fast(full.stamp + full.offsets)
    d = np.einsum("nij,nj->ni", R @ seq.spec.T_imu_lidar[:3, :3], full.xyz / r[:, None])
    q = albedo * np.abs(np.einsum("nc,nc->n", scene.face_normals[full.face], d)) * (10.0 / r) ** 2
    assert kept[q < 0.7 * q0].mean() < 0.3 and (q < 0.7 * q0).sum() > 200
    assert kept[q > 2 * q0].mean() > 0.9
    assert kept[r < 2.0].mean() > 0.9  # close returns are strong whatever the surface
    assert full.intensity.min() >= 0 and full.intensity.max() <= 255


def test_spinning_pattern_covers_360_with_rings(run):
    from rocksight.simulation.sweep import LidarPattern, cast_sweep

    seq = run[0]
    world = seq.world
    spec = seq.spec.replace(lidar="spinning16")
    pattern = LidarPattern.draw(np.random.default_rng(0), "spinning16", 10.0, 0.0)
    d, offsets, ring = pattern.rays(0)
    assert len(d) == 16 * 1800 and ring.max() == 15 and np.all(np.diff(offsets) > 0)
    sweep = cast_sweep(np.random.default_rng(1), world.caster, world.scene, world.trajectory, pattern, 40,
                       spec.T_imu_lidar, range_noise=0.0, min_range=0.4, max_range=40.0, dropout_reflectance=0.015)
    az = np.degrees(np.arctan2(sweep.xyz[:, 1], sweep.xyz[:, 0]))
    assert np.histogram(az, bins=12, range=(-180, 180))[0].min() > 50  # returns all around
    el = np.degrees(np.arcsin(sweep.xyz[:, 2] / np.linalg.norm(sweep.xyz, axis=1)))
    assert el.min() > -15.5 and el.max() < 15.5
    assert set(np.unique(sweep.ring)) <= set(range(16))


def test_motion_blur_samples_the_exposure(run):
    from rocksight.simulation.camera import render_image

    seq, _, _, images = run
    model = CameraModel(seq.calibration.camera)
    shader = seq.shader()
    t = seq.spec.start_time + 3.65
    T = seq.trajectory.poses(np.array([t]))[0] @ seq.spec.T_imu_cam
    kw = dict(sensitivity=seq.spec.sensitivity, sensor_noise=0.0)
    sharp = render_image(np.random.default_rng(0), shader, model, T, t, 0.004, **kw)
    same = render_image(np.random.default_rng(0), shader, model, T, t, 0.004, blur_poses=np.stack([T] * 4), **kw)
    np.testing.assert_array_equal(sharp.image, same.image)
    poses = seq.trajectory.poses(t + np.array([-0.03, -0.01, 0.01, 0.03])) @ seq.spec.T_imu_cam
    blurred = render_image(np.random.default_rng(0), shader, model, T, t, 0.004, blur_poses=poses, **kw)
    diff = np.abs(blurred.image.astype(int) - sharp.image.astype(int))
    assert 0 < np.mean(diff > 10) < 0.5  # edges move, flat regions stay


def test_imu_noise_statistics():
    from rocksight.simulation.imu import simulate_imu

    class Still:
        def imu_truth(self, t, gravity):
            return np.zeros((len(t), 3)), np.tile([0.0, 0.0, gravity], (len(t), 1))

    spec = TEST_SPEC.replace(imu_noise=True, duration=200.0)
    imu = simulate_imu(np.random.default_rng(4), Still(), spec)
    dt = 1 / spec.imu_rate
    white_g = imu.gyro - imu.gyro_true - imu.gyro_bias
    white_a = imu.accel - imu.accel_true - imu.accel_bias
    assert np.std(white_g) == pytest.approx(spec.gyro_noise_density * np.sqrt(spec.imu_rate), rel=0.02)
    assert np.std(white_a) == pytest.approx(spec.acc_noise_density * np.sqrt(spec.imu_rate), rel=0.02)
    assert np.std(np.diff(imu.gyro_bias, axis=0)) == pytest.approx(spec.gyro_random_walk * np.sqrt(dt), rel=0.02)
    assert np.std(np.diff(imu.accel_bias, axis=0)) == pytest.approx(spec.acc_random_walk * np.sqrt(dt), rel=0.02)
    assert np.abs(imu.gyro_bias[0]).max() > 0  # an initial bias is drawn


def test_traverse_pauses_in_front_of_rocks():
    from rocksight.simulation.sequence import build_world

    spec = sequence_preset("traverse")
    seeds = dict(zip(("path", "scene", "gait", "light", "sky", "imu", "lidar", "camera"),
                     np.random.SeedSequence([0, 0x5E9]).spawn(8)))
    world = build_world(spec, seeds)
    traj = world.trajectory
    t = spec.start_time + np.linspace(0.0, spec.duration, 6001)
    s = traj.state(t)
    speed = np.linalg.norm(s.v, axis=1)
    moving = speed > 1e-9
    # standing at the start, then n_pauses stops of pause_duration each
    changes = np.flatnonzero(np.diff(moving.astype(int)) == -1)
    assert not moving[t < spec.start_time + spec.still].any() and len(changes) == spec.n_pauses
    stopped_for = np.diff(t[np.flatnonzero(np.diff(moving.astype(int)) != 0)])[1::2]
    np.testing.assert_allclose(stopped_for, spec.pause_duration, atol=0.02)
    centres = np.array([r["center"][:2] for r in world.scene.rocks])
    ahead = 0
    for k in changes:
        p, heading = s.p[k, :2], s.R[k, :2, 0] / np.linalg.norm(s.R[k, :2, 0])
        rel = centres - p
        dist = np.linalg.norm(rel, axis=1)
        ahead += np.any((dist > 0.8) & (dist < 2.5) & (rel @ heading > np.cos(np.deg2rad(30)) * dist))
    assert ahead == spec.n_pauses
    # the loop keeps off rocks and trees: the ground under the body is never rock or trunk
    down = np.broadcast_to([0.0, 0.0, -1.0], s.p.shape)
    hits = world.caster.first_hits(s.p + [0, 0, 1.0], down, max_distance=5.0)
    assert not np.isin(world.scene.face_semantic[hits.face[hits.hit]], [Semantic.ROCK, Semantic.TRUNK]).any()
    walking = speed[t > spec.start_time + spec.still + spec.ramp]
    assert np.percentile(walking[walking > 0.25], 95) < 1.0 and np.median(walking[walking > 0.25]) > 0.4


def test_shadow_map_agrees_with_shadow_rays(run):
    seq, _, _, images = run
    shader = seq.shader()
    image_msg, rendering = images[36]
    hits = rendering.hits
    cam = seq.trajectory.poses(np.array([image_msg.stamp]))[0] @ seq.spec.T_imu_cam
    rays = CameraModel(seq.calibration.camera).pixel_rays() @ cam[:3, :3].T
    ok = np.flatnonzero(hits.hit)
    p = cam[:3, 3] + rays[ok] * hits.distance[ok, None]
    normal = seq.world.scene.face_normals[hits.face[ok]]
    sun = shader.lighting.sun
    facing = normal @ sun > 0.2  # lit side, away from the terminator
    p, normal = p[facing], normal[facing]
    traced = ~seq.world.caster.occluded(p + normal * 2e-3 + sun * 1e-3, np.broadcast_to(sun, p.shape).copy(),
                                        max_distance=100.0)
    mapped = shader.shadow.visibility(p, normal)
    assert len(p) > 10_000 and (~traced).sum() > 200  # some of the view is in cast shadow
    agree = np.mean((mapped > 0.5) == traced)
    assert agree > 0.97, agree
