"""Seed selection (2.11) and refinement (drop small, merge close)."""

import numpy as np

from rocksight.segmentation.refine import drop_small_clusters, merge_close_clusters
from rocksight.segmentation.result import compact_cluster_ids
from rocksight.segmentation.seeds import seed_rounds, spread_seeds, statistical_threshold


def test_seeds_are_the_densest_and_spread_out():
    rng = np.random.default_rng(0)
    xyz = rng.uniform(0, 4, (3000, 3))
    score = rng.uniform(size=3000)
    score[:50] += 10  # a dense knot: 50 top candidates within 5 cm of each other
    xyz[:50] = 2.0 + rng.normal(0, 0.02, (50, 3))
    seeds = spread_seeds(np.arange(3000), xyz, score, 5, 0.5)
    assert len(seeds) == 5
    assert seeds[0] == int(np.argmax(score))
    d = np.linalg.norm(xyz[seeds][:, None] - xyz[seeds][None], axis=2)
    assert d[np.triu_indices(5, 1)].min() >= 0.5
    assert np.sum(seeds < 50) == 1  # one seed in the knot, not five


def test_seed_rounds_use_up_grown_components():
    xyz = np.column_stack([np.arange(10.0), np.zeros(10), np.zeros(10)])
    components = np.array([0, 0, 0, 1, 1, 2, 2, 2, 3, 4])
    score = np.arange(10.0)
    candidate = np.ones(10, bool)
    candidate[9] = False
    seeds, rounds = seed_rounds(xyz, score, candidate, components, k=2, separation=0.5, rounds=0)
    assert set(components[seeds]) == {0, 1, 2, 3}  # every component with a candidate grown
    assert len(seeds) == 4 and rounds == 2  # one seed per region: 8, 7 then 4, 2
    one, r1 = seed_rounds(xyz, score, candidate, components, k=2, separation=0.5, rounds=1)
    np.testing.assert_array_equal(one, [8, 7])  # densest first: the paper's single round
    assert r1 == 1


def test_statistical_threshold():
    assert statistical_threshold(np.arange(101.0), 30) == 30.0
    assert statistical_threshold(np.arange(101.0), 30, fixed=7.0) == 7.0
    assert statistical_threshold(np.array([np.nan, 1.0]), 50) == 1.0
    assert statistical_threshold(np.zeros(0), 50) == 0.0


def test_drop_small_and_merge_close():
    line = np.column_stack([np.arange(0, 1, 0.01), np.zeros(100), np.zeros(100)])
    cluster = np.repeat([0, 1, 2, 3], 25)
    xyz = line.copy()
    xyz[50:] += [0.05, 0, 0]  # gap of 6 cm between clusters 1 and 2
    xyz[75:] += [0.3, 0, 0]  # gap of 31 cm before cluster 3
    merged = merge_close_clusters(xyz, cluster, 0.10, spacing=0.01)
    assert len(set(merged[:75])) == 1 and merged[80] != merged[0]
    small = drop_small_clusters(np.r_[np.zeros(10, int), np.ones(3, int), -np.ones(2, int)], 5)
    np.testing.assert_array_equal(small, np.r_[np.zeros(10, int), -np.ones(5, int)])
    np.testing.assert_array_equal(compact_cluster_ids(np.array([7, 7, -1, 3, 7, 3, 9])), [0, 0, -1, 1, 0, 1, 2])


def test_local_reference_density_makes_density_relative():
    from rocksight.segmentation.seeds import local_reference_density

    # two patches, one sampled 4x denser than the other: relative density ~1 in both
    rng = np.random.default_rng(0)
    xyz = np.vstack([np.column_stack([rng.uniform(0, 2, (8000, 2)), np.zeros(8000)]),
                     np.column_stack([rng.uniform(5, 7, (2000, 2)), np.zeros(2000)])])
    density = np.r_[np.full(8000, 40.0), np.full(2000, 10.0)]
    density[:100] = 5.0  # sparse returns inside the dense patch
    ref = local_reference_density(xyz, density, window=1.0)
    rel = density / ref
    assert abs(np.median(rel[100:8000]) - 1) < 0.05 and abs(np.median(rel[8000:]) - 1) < 0.05
    assert np.all(rel[:100] < 0.2)


def test_drop_small_clusters_with_weights():
    cluster = np.r_[np.zeros(10, int), np.ones(3, int)]
    weights = np.r_[np.full(10, 0.4), np.full(3, 2.0)]  # 10 dense points = 4, 3 sparse points = 6
    out = drop_small_clusters(cluster, 5, weights)
    np.testing.assert_array_equal(out, np.r_[np.full(10, -1), np.ones(3, int)])
    # with a floor of real points the 3 sparse points are dropped however much area they stand for
    floor = drop_small_clusters(np.r_[np.zeros(10, int), np.ones(3, int)], 3, weights, min_points=5)
    np.testing.assert_array_equal(floor, np.r_[np.zeros(10, int), np.full(3, -1)])


def test_merge_keeps_a_rougher_neighbour_apart():
    # Three clusters in a row, 6 cm apart: a rock face (residual 0.5 cm), a second face of it (0.8 cm) and a
    # gravel bed (2.0 cm). Distance alone merges all three; with the texture test the faces merge (1.6 x) and
    # the gravel (2.5 x the nearer face) stays apart; an empty id (NaN texture) does not block anything.
    xyz = np.column_stack([np.arange(0, 0.75, 0.01), np.zeros(75), np.zeros(75)])
    cluster = np.repeat([0, 2, 3], 25)  # id 1 is empty
    xyz[25:] += [0.05, 0, 0]
    xyz[50:] += [0.05, 0, 0]
    texture = np.array([0.005, np.nan, 0.008, 0.020])
    plain = merge_close_clusters(xyz, cluster, 0.10, spacing=0.01)
    assert len(set(plain)) == 1
    split = merge_close_clusters(xyz, cluster, 0.10, spacing=0.01, texture=texture, max_texture_ratio=2.0)
    assert split[0] == split[30] and split[60] != split[0]
    loose = merge_close_clusters(xyz, cluster, 0.10, spacing=0.01, texture=texture, max_texture_ratio=3.0)
    assert len(set(loose)) == 1


def test_merge_is_the_same_on_the_numpy_path(monkeypatch):
    """The compiled path lists the clusters in contact, the numpy path the point pairs: the same merges."""
    from rocksight import _kernels
    rng = np.random.default_rng(11)
    centres = rng.uniform(0, 3, (40, 3)) * [1, 1, 0.1]
    xyz = np.concatenate([c + 0.04 * rng.standard_normal((150, 3)) for c in centres])
    cluster = np.repeat(np.arange(40, dtype=np.int32), 150)
    cluster[::17] = -1
    texture = rng.uniform(0.002, 0.02, 40)
    fast = [merge_close_clusters(xyz, cluster, 0.10, spacing=0.01),
            merge_close_clusters(xyz, cluster, 0.10, spacing=0.01, texture=texture, max_texture_ratio=2.0)]
    monkeypatch.setattr(_kernels, "_LIB", False)
    slow = [merge_close_clusters(xyz, cluster, 0.10, spacing=0.01),
            merge_close_clusters(xyz, cluster, 0.10, spacing=0.01, texture=texture, max_texture_ratio=2.0)]
    for f, s in zip(fast, slow):
        np.testing.assert_array_equal(f, s)
    assert len(np.unique(fast[0][fast[0] >= 0])) < 40  # some merged
    assert len(np.unique(fast[1][fast[1] >= 0])) > len(np.unique(fast[0][fast[0] >= 0]))  # texture splits some


def test_seed_rounds_are_the_same_on_the_numpy_path(monkeypatch):
    """The compiled rounds take the same seeds in the same order, and run the same number of rounds."""
    from rocksight import _kernels
    rng = np.random.default_rng(12)
    xyz = rng.uniform(0, 4, (5000, 3)) * [1, 1, 0.1]
    score = rng.integers(0, 50, 5000).astype(float)  # ties: broken by index
    candidate = rng.random(5000) < 0.4
    components = rng.integers(0, 300, 5000)
    cases = [dict(k=10, separation=0.3, rounds=0), dict(k=3, separation=0.05, rounds=4),
             dict(k=50, separation=1.0, rounds=1)]
    fast = [seed_rounds(xyz, score, candidate, components, **c) for c in cases]
    monkeypatch.setattr(_kernels, "_LIB", False)
    slow = [seed_rounds(xyz, score, candidate, components, **c) for c in cases]
    for (fs, fd), (ss, sd) in zip(fast, slow):
        np.testing.assert_array_equal(fs, ss)
        assert fd == sd and len(fs) > 0
    assert fast[1][1] == 4 and fast[2][1] == 1
