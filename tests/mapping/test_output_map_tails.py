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
