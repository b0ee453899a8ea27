"""The output map leaves out the range noise's tails: voxels off the surface holding few of its returns."""

import numpy as np

from rocksight.mapping.pipeline import OutputMap, typical_counts


def _ground(rng, n, noise):
    """n returns of the plane z = 0 over 2 x 2 m with Gaussian noise (m) along z, seen from above."""
    xy = rng.uniform(0, 2, (n, 2))
    return np.column_stack([xy, rng.normal(0, noise, n)])


def test_tails_of_a_noisy_ground_are_left_out_and_the_core_kept():
    rng = np.random.default_rng(0)
    kept, every = OutputMap(voxel=0.015), OutputMap(voxel=0.015, tail_ratio=0.0)
    for _ in range(10):                                   # 10 scans of 2 cm noise: a slab of voxels
        scan = _ground(rng, 40_000, 0.02)
        for out in (kept, every):
            out.insert(scan, np.array([1.0, 1.0, 1.5]), np.tile([0.0, 0.0, 1.0], (len(scan), 1)))
    z_all, z_kept = every.points()[0][:, 2], kept.points()[0][:, 2]
    # every voxel: the slab is the noise's width (about 2 sigma at the 84th percentile of |z|)
    assert np.percentile(np.abs(z_all), 84) > 0.025
    # the kept map is the slab's core: much nearer the surface, and still covering the ground
    assert np.percentile(np.abs(z_kept), 84) < 0.7 * np.percentile(np.abs(z_all), 84)   # measured 2.3 vs 3.7 cm
    assert np.median(np.abs(z_kept)) < 0.012
    cover = lambda z_xyz: len(np.unique(np.floor(z_xyz[:, :2] / 0.05).astype(int), axis=0))
    assert cover(kept.points()[0]) == cover(every.points()[0]) == 40 * 40


def test_a_thinly_seen_surface_keeps_most_of_its_voxels():
    rng = np.random.default_rng(1)
    out = OutputMap(voxel=0.015)
    scan = _ground(rng, 4000, 0.002)                      # one sparse scan, noise inside a voxel layer
    out.insert(scan, np.array([1.0, 1.0, 1.5]), np.zeros_like(scan))
    every = len(np.unique(np.floor(scan / 0.015).astype(int), axis=0))
    assert len(out.points()[0]) > 0.9 * every             # one or two returns per voxel: not tails


def test_typical_counts_is_the_count_weighted_mean_of_the_block():
    rng = np.random.default_rng(2)
    xyz = rng.uniform(0, 1, (500, 3))
    count = rng.integers(1, 30, 500)
    cell = 0.2
    got = typical_counts(xyz, count, cell)
    c = np.floor((xyz - xyz.min(axis=0)) / cell).astype(int)
    near = np.all(np.abs(c[:, None, :] - c[None, :, :]) <= 1, axis=2)     # brute force: the 3x3x3 blocks
    w = near * count[None, :]
    np.testing.assert_allclose(got, (w * count[None, :]).sum(1) / w.sum(1), rtol=1e-12)


class _Sequence:
    def __init__(self, calibration, messages):
        self.name, self.calibration, self.groundtruth, self.has_imu = "synthetic", calibration, None, True
        self._messages = messages

    def __iter__(self):
        return iter(self._messages)


def test_the_config_file_tail_parameters_reach_the_pipelines_output_map(tmp_path):
    from rocksight.config import load_config
    from rocksight.mapping.pipeline import MappingPipeline

    from .synthetic import make_run

    path = tmp_path / "c.toml"
    path.write_text("[mapping]\noutput_tail_ratio = 0.0\noutput_tail_cell = 5.0\n")
    config = load_config(path)
    calib, messages, _ = make_run(seed=0, duration=1.5, points_per_scan=500)
    pipe = MappingPipeline(_Sequence(calib, messages), config, mode="lio")
    assert pipe.output.tail_ratio == 0.0 and np.isclose(pipe.output.tail_cell, 5.0 * 0.015)
    # and it acts: with the config's 0 every voxel of a noisy slab stays, with the default the tails go
    rng = np.random.default_rng(2)
    scans = [_ground(rng, 40_000, 0.02) for _ in range(5)]
    counts = []
    for c in (config.mapping, load_config().mapping):
        out = OutputMap.from_config(c)
        for scan in scans:
            out.insert(scan, np.array([1.0, 1.0, 1.5]))
        counts.append(len(out.points()[0]))
    every = len(np.unique(np.floor(np.concatenate(scans) / 0.015).astype(int), axis=0))
    assert counts[0] == every and counts[1] < 0.8 * every


def test_remove_far_drops_exactly_the_voxels_beyond_the_radius_as_the_robot_moves():
    # remove_far skips its pass when no voxel can be beyond the radius: the result must match a full pass
    rng = np.random.default_rng(4)
    out = OutputMap(voxel=0.05, radius=3.0, tail_ratio=0.0)
    for step in range(12):                                # a robot walking along x, seeing 2 m around it
        sensor = np.array([0.5 * step, 0.0, 1.0])
        scan = sensor + rng.uniform(-2, 2, (3000, 3)) * [1, 1, 0] - [0, 0, 1.0]
        out.insert(scan, sensor)
        means = out.points()[0]
        beyond = int(np.count_nonzero(np.linalg.norm(means - sensor, axis=1) > 3.0))
        assert out.remove_far(sensor) == beyond
        assert np.linalg.norm(out.points()[0] - sensor, axis=1).max() <= 3.0
