import numpy as np
import pytest

from rocksight.config import MappingConfig
from rocksight.evaluation.trajectory import absolute_trajectory_error
from rocksight.io.sequences.base import CameraImage, Trajectory
from rocksight.mapping.camera_model import PinholeRadTan
from rocksight.mapping.colouring import colour_map
from rocksight.mapping.lvio import LVIOdometry, colour_views, run_lvio
from rocksight.mapping.odometry import LIOdometry, run_odometry

GAINS = (1.0, 0.75, 1.15, 0.6, 0.9)


class _Messages:
    def __init__(self, seq, messages):
        self.name, self.calibration, self.groundtruth = "lvio-test", seq.calibration, seq.groundtruth
        self._messages = messages

    def __iter__(self):
        return iter(self._messages)


@pytest.fixture(scope="module")
def short_run():
    """The short preset's first 2.2 s (1.2 s walking) at a quarter of the image size, seed 3 (not a benchmark seed)."""
    from rocksight.simulation.sequence import SimulatedSequence
    from rocksight.simulation.sequence_spec import sequence_preset

    spec = sequence_preset("short").replace(name="lvio-test", duration=2.2, width=256, height=192,
                                            intrinsics=(180.0, 180.0, 127.5, 95.5))
    sim = SimulatedSequence(spec, seed=3)
    messages, gains = [], {}
    # the simulator's auto-exposure moves little in these 2 s: every image also gets a known gain
    # (applied to its linear intensity, as a shorter or longer exposure would), 0.6 to 1.15
    for m in sim:
        if isinstance(m, CameraImage):
            g = GAINS[len(gains) % len(GAINS)]
            gains[m.stamp] = g
            linear = (m.image / 255.0) ** 2.2 * g
            m = CameraImage(m.stamp, np.clip(np.rint(np.clip(linear, 0, 1) ** (1 / 2.2) * 255), 0, 255).astype(np.uint8),
                            exposure=m.exposure * g, topic=m.topic)
        messages.append(m)
    return sim, _Messages(sim, messages), gains


@pytest.fixture(scope="module")
def lvio_run(short_run):
    _, seq, _ = short_run
    odo = LVIOdometry.from_config(MappingConfig(), seq.calibration)
    return odo, run_lvio(seq, odo)


def _ate(results, truth):
    ok = [r for r in results if r.status != "initialising"]
    est = Trajectory(np.array([r.stamp for r in ok]), np.array([r.T_world_body for r in ok]))
    return absolute_trajectory_error(est, truth, alignment="se3", max_diff=0.02).rmse


def test_lvio_tracks_pose_and_exposure_on_the_short_preset(short_run, lvio_run):
    sim, seq, gains = short_run
    odo, results = lvio_run
    lio_results = []
    run_odometry(seq, LIOdometry.from_config(MappingConfig(), seq.calibration), on_frame=lio_results.append)
    ate, ate_lio = _ate(results, seq.groundtruth), _ate(lio_results, seq.groundtruth)
    # measured: LVIO 0.8 mm, LIO 2.8 mm
    assert ate < 0.002 and ate < 0.6 * ate_lio, (ate, ate_lio)
    updated = [r for r in results if r.photometric_iterations > 0]
    assert len(updated) >= 12
    assert all(r.n_inliers >= 0.8 * r.n_visual for r in updated)
    # tau is relative to the first image: tau_k / tau_0 = e_0 / e_k, but a passing cloud dims the sun
    # meanwhile and tau takes that up too (as far as the scene is sunlit): tau e lies between 1 and the
    # sun's own ratio (measured: tau e within 2 % of the sun's ratio, which reaches 1.07, while the gains
    # swing 0.6 to 1.15)
    truth = {t: (e, sun) for t, e, sun, _ in sim.stats.exposures}
    track = odo.camera_track
    e = np.array([truth[min(truth, key=lambda s: abs(s - t))][0] * gains[t] for t in track.stamps])
    sun = np.array([truth[min(truth, key=lambda s: abs(s - t))][1] for t in track.stamps])
    tau = np.array(track.inv_exposure)
    x = tau * e / (tau[0] * e[0])
    sun_ratio = sun[0] / sun
    assert np.ptp(e) / e.mean() > 0.4                                     # the exposure did change
    assert np.all(x > np.minimum(1.0, sun_ratio) - 0.02) and np.all(x < np.maximum(1.0, sun_ratio) + 0.02), \
        (x, sun_ratio)


def test_colour_views_stream_the_registered_images(short_run, lvio_run):
    _, seq, _ = short_run
    odo, _ = lvio_run
    views = list(colour_views(seq, odo.camera_track))
    assert len(views) == len(odo.camera_track.stamps) > 10
    assert all(v.image.shape == (192, 256, 3) for v in views)
    naive = list(colour_views(seq, odo.camera_track, exposure=False, every=2))
    assert len(naive) == (len(views) + 1) // 2 and all(v.inv_exposure == 1.0 for v in naive)
    # the ground in front of the robot at the start gets a colour from them
    cam = PinholeRadTan.from_calibration(seq.calibration.camera)
    T0 = odo.camera_track.T_world_cam[0]
    ahead = T0[:3, 3] + 2.0 * T0[:3, 2]
    pts = ahead + np.random.default_rng(0).uniform(-0.3, 0.3, size=(50, 3))
    out = colour_map(pts, None, views, cam)
    assert (out.n_views > 0).mean() > 0.5
    assert isinstance(next(m for m in seq if isinstance(m, CameraImage)), CameraImage)


def test_the_map_coloured_while_mapping_matches_the_true_shaded_albedo(short_run):
    """rocksight map --mode lvio's colouring (VoxelColourer, as keyframes arrive): each map point's colour
    against the simulator's radiance of the surface there (albedo x sun/shadow/sky shading x texture) as the
    first image recorded it, after one global gain (the map is in the first frame's exposure, which the
    images' extra gains 0.6-1.15 must not disturb)."""
    from rocksight.config import RocksightConfig
    from rocksight.evaluation.trajectory import absolute_trajectory_error
    from rocksight.mapping.pipeline import MappingPipeline

    sim, seq, gains = short_run
    pipe = MappingPipeline(seq, RocksightConfig(), mode="lvio")
    summary = pipe.run()
    assert summary["status"] == "ok" and summary["map"]["colour"]
    assert summary["stage_seconds"]["colour"] > 0
    cloud = pipe.cloud
    ate = absolute_trajectory_error(pipe.trajectory, seq.groundtruth, alignment="se3", max_diff=0.02)
    T = np.array(ate.T_ref_est)
    P = cloud.xyz @ T[:3, :3].T + T[:3, 3]
    N = cloud.normals @ T[:3, :3].T
    t0 = pipe.odometry.camera_track.stamps[0]
    e0 = next(e for t, e, _, _ in sim.stats.exposures if abs(t - t0) < 1e-3) * gains[t0]
    shader = sim.shader()
    origins = P + 0.3 * N                                   # normals face the sensor: a ray back onto the point
    rad, hits = shader.radiance(np.ascontiguousarray(origins), np.ascontiguousarray(-N), t0)
    truth = rad * e0 * sim.spec.sensitivity * shader.white_balance
    est = (cloud.rgb / 255.0) ** 2.2
    coloured = ~(cloud.rgb == 128).all(axis=1)
    ok = coloured & hits.hit & (np.abs(hits.distance - 0.3) < 0.05) & (truth > 0.01).all(axis=1) & (truth < 0.95).all(axis=1)
    assert coloured.mean() > 0.6 and ok.sum() > 2000, (coloured.mean(), ok.sum())
    # the end-of-run colouring it replaced, from the same keyframes' images and poses
    from rocksight.mapping.colouring import KeyframeColourer, colour_map

    keyframes = KeyframeColourer(pipe.odometry.camera, pipe.odometry.T_imu_cam)
    for v in colour_views(seq, pipe.odometry.camera_track):
        keyframes.add_frame(v.image, T_world_cam=v.T_world_cam, inv_exposure=v.inv_exposure)
    end = colour_map(cloud.xyz, cloud.normals, keyframes.views, pipe.odometry.camera).linear
    ok &= np.isfinite(end).all(axis=1)                      # the points both coloured

    def error(est):
        gain = np.exp(np.median(np.log(np.maximum(est[ok], 1e-6) / truth[ok]), axis=0))
        return np.median(np.abs(est[ok] / gain - truth[ok]) / truth[ok]), gain

    rel, gain = error(est)
    rel_end, _ = error(end)
    # measured: median 12.5 % (quarter-size images: a 1.5 cm voxel is under a pixel beyond ~2 m, the texture
    # blurs), the end-of-run colouring of the same points 12.5 %; the gain within 1 % of 1 although the
    # images' gains swing 0.6-1.15
    assert rel < 0.15 and rel < rel_end + 0.01 and np.all(np.abs(gain - 1.0) < 0.05), (rel, rel_end, gain)
