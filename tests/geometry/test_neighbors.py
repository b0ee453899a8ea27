"""Radius graph and k-NN helpers against brute force."""

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from rocksight.geometry.neighbors import (
    half_adjacency,
    knn,
    kth_neighbor_distance,
    median_spacing,
    near_target_mask,
    radius_graph,
    radius_pairs,
    select_pairs,
    spacing_and_kth_distance,
)


def test_radius_graph_matches_brute_force_and_is_symmetric():
    xyz = np.random.default_rng(0).uniform(0, 1, (400, 3))
    r = 0.15
    g = radius_graph(xyz, r)
    d = cdist(xyz, xyz)
    expected = {(i, j) for i, j in zip(*np.nonzero(np.triu(d <= r, k=1)))}
    got = {(int(i), int(j)) for i, j in g.pairs}
    assert got == expected
    a = g.adjacency
    assert (a != a.T).nnz == 0 and a.diagonal().sum() == 0
    np.testing.assert_array_equal(g.degree(), (d <= r).sum(axis=1) - 1)
    np.testing.assert_array_equal(np.asarray(a.sum(axis=1)).ravel(), g.degree())


def test_radius_pairs_edge_cases():
    assert radius_pairs(np.zeros((0, 3)), 0.1).shape == (0, 2)
    assert radius_pairs(np.zeros((1, 3)), 0.1).shape == (0, 2)
    with pytest.raises(ValueError):
        radius_pairs(np.zeros((3, 3)), 0.0)
    with pytest.raises(ValueError):
        radius_pairs(np.array([[0.0, np.nan, 0.0]]), 0.1)


def test_knn_matches_brute_force():
    xyz = np.random.default_rng(1).uniform(0, 1, (300, 3))
    dist, idx = knn(xyz, 5)
    d = cdist(xyz, xyz)
    np.testing.assert_allclose(dist, np.sort(d, axis=1)[:, :5])
    assert np.all(idx[:, 0] == np.arange(300))
    dist2, idx2 = knn(xyz, 5, include_self=False)
    np.testing.assert_allclose(dist2, np.sort(d, axis=1)[:, 1:6])
    dist3, _ = knn(xyz[:2], 10)
    assert dist3.shape == (2, 2)


def test_spacing_follows_the_grid_and_the_units():
    h = 0.02
    u = np.arange(50) * h
    x, y = np.meshgrid(u, u)
    xyz = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    assert median_spacing(xyz) == pytest.approx(h)
    # duplicated points do not make the spacing zero
    assert median_spacing(np.concatenate([xyz, xyz])) == pytest.approx(h)
    # the same cloud in millimetres: spacing and k-th neighbour radius scale by 1000
    assert median_spacing(xyz * 1000) == pytest.approx(h * 1000)
    assert kth_neighbor_distance(xyz * 1000, 8) == pytest.approx(1000 * kth_neighbor_distance(xyz, 8))
    # the 8th neighbour on a square grid is at distance h*sqrt(2) (4 at h, 4 at h sqrt 2)
    assert kth_neighbor_distance(xyz, 8) == pytest.approx(h * np.sqrt(2))
    assert median_spacing(np.zeros((1, 3))) == 0.0


def test_spacing_and_kth_distance_against_brute_force():
    rng = np.random.default_rng(4)
    xyz = rng.uniform(0, 1, (300, 3)) * [2.0, 2.0, 0.05]  # fewer points than the sample: every point queried
    xyz[:20] = xyz[20:40]  # duplicates: skipped by the spacing, counted by the k-th distance
    d = np.linalg.norm(xyz[:, None] - xyz[None], axis=2)
    np.fill_diagonal(d, np.inf)
    d.sort(axis=1)  # row i: distances to the other points, ascending
    for k in (3, 30):
        spacing, kth = spacing_and_kth_distance(xyz, k)
        assert spacing == pytest.approx(np.median(np.where(d[:, 0] > 0, d[:, 0], d[:, 1])))
        assert kth == pytest.approx(np.median(d[:, k - 1]))
    small = xyz[40:43]  # k clipped to N - 1 = 2: the farthest other point
    ds = np.linalg.norm(small[:, None] - small[None], axis=2)
    assert spacing_and_kth_distance(small, 30)[1] == pytest.approx(np.median(ds.max(axis=1)))
    assert spacing_and_kth_distance(xyz[:1], 5) == (0.0, 0.0)


def test_the_scale_sample_is_chosen_by_place_not_by_order():
    from rocksight.geometry.neighbors import _sample, spatial_sample

    xyz = np.random.default_rng(7).normal(size=(20_000, 3)) * [3.0, 3.0, 0.2]
    idx = spatial_sample(xyz, 5000)
    assert len(idx) == 5000 and (np.diff(idx) > 0).all() and idx[-1] < len(xyz)
    perm = np.random.default_rng(8).permutation(len(xyz))
    moved = spatial_sample(xyz[perm], 5000)
    np.testing.assert_array_equal(np.sort(perm[moved]), idx)  # the same points, whatever the order
    # spread at random in space: every tenth of the index order and every x-decile asked in proportion
    for key in (idx * 10 // len(xyz), np.searchsorted(np.quantile(xyz[:, 0], np.linspace(0.1, 0.9, 9)), xyz[idx, 0])):
        counts = np.bincount(key, minlength=10)
        assert np.abs(counts - 500).max() < 5 * np.sqrt(500)
    # unit-free and overflow-free: huge coordinates, a sign-of-zero change, millimetres
    far = spatial_sample(xyz + 5e6, 100)  # UTM-sized coordinates: no overflow, and still by place
    assert len(np.unique(far)) == 100
    np.testing.assert_array_equal(np.sort(perm[spatial_sample((xyz + 5e6)[perm], 100)]), far)
    zero = np.zeros((8000, 3))
    zero[:, 0] = np.arange(8000.0)
    signed = zero.copy()
    signed[:, 1] = -0.0
    np.testing.assert_array_equal(spatial_sample(zero, 50), spatial_sample(signed, 50))
    assert len(spatial_sample(xyz * 1000.0, 5000)) == 5000
    small = xyz[:10]
    assert _sample(small, None, 20) is small  # fewer points than the sample: all of them


def test_pairs_grouped_by_first_index_and_selection_keeps_order():
    xyz = np.random.default_rng(5).uniform(0, 1, (3000, 3))
    pairs = radius_pairs(xyz, 0.08)
    assert np.all(np.diff(pairs[:, 0]) >= 0) and np.all(pairs[:, 0] < pairs[:, 1])
    keep = np.random.default_rng(6).random(len(pairs)) < 0.4
    np.testing.assert_array_equal(select_pairs(pairs, keep), pairs[keep])
    assert select_pairs(pairs, np.zeros(len(pairs), bool)).shape == (0, 2)
    # any order of the same pairs gives the same half adjacency
    shuffled = pairs[np.random.default_rng(7).permutation(len(pairs))]
    assert (half_adjacency(shuffled, len(xyz)) != half_adjacency(pairs, len(xyz))).nnz == 0


def test_near_target_mask_keeps_every_point_in_reach():
    rng = np.random.default_rng(8)
    query = rng.uniform(0, 3, (4000, 3))
    targets = rng.uniform(1, 2, (300, 3)) * [1.0, 1.0, 0.1]
    for d in (0.05, 0.2):
        mask = near_target_mask(query, targets, d)
        dist = cdist(query, targets).min(axis=1)
        assert np.all(mask[dist <= d])  # never drops a point in reach
        assert not np.any(mask[dist > 2 * np.sqrt(3) * d])  # and keeps none far beyond
        assert 0 < mask.sum() < len(query)
    assert near_target_mask(query[:, :2], targets[:, :2], 0.1).shape == (4000,)  # any dimension
    assert not near_target_mask(query, targets[:0], 0.1).any()


def test_neighbourhood_sums_are_scipys_sparse_products_bit_for_bit():
    from rocksight.geometry.neighbors import neighbourhood_sums

    rng = np.random.default_rng(4)
    xyz = rng.uniform(0, 1, (3000, 3))
    pairs = radius_pairs(xyz, 0.08)
    values = rng.normal(size=(3000, 10)) * 10.0 ** rng.uniform(-6, 6, 10)
    upper = half_adjacency(pairs, len(xyz))
    expected = upper @ values
    expected += upper.T @ values
    expected += values
    np.testing.assert_array_equal(neighbourhood_sums(pairs, len(xyz), values), expected)
    graph = radius_graph(xyz, 0.08)  # its row pointer reused: the same sums
    np.testing.assert_array_equal(graph.row_starts, half_adjacency(pairs, len(xyz)).indptr)
    np.testing.assert_array_equal(neighbourhood_sums(graph.pairs, len(xyz), values, row_starts=graph.row_starts),
                                  expected)
    shuffled = pairs[rng.permutation(len(pairs))]  # not grouped by i: grouped first, as half_adjacency does
    upper = half_adjacency(shuffled, len(xyz))
    expected = upper @ values + upper.T @ values + values
    np.testing.assert_array_equal(neighbourhood_sums(shuffled, len(xyz), values), expected)
    with pytest.raises(ValueError):
        neighbourhood_sums(pairs, len(xyz) + 1, values)


@pytest.mark.parametrize("seed", range(3))
def test_connected_components_number_as_scipy_does(seed):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components as scipy_components

    from rocksight.geometry.neighbors import connected_components

    rng = np.random.default_rng(seed)
    n = 5000
    xyz = rng.uniform(0, 1, (n, 3)) * [1.0, 1.0, 0.05]
    pairs = radius_pairs(xyz, 0.02)
    pairs = pairs[rng.random(len(pairs)) < 0.5 + 0.1 * seed]  # break some up
    pairs = np.concatenate([pairs, pairs[:50, ::-1], pairs[:20]])  # either direction, repeats
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)).tocsr()
    count, expected = scipy_components(graph, directed=False)
    got = connected_components(n, pairs)
    assert got.dtype == np.int32 and count > 10
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(connected_components(4, np.empty((0, 2), int)), np.arange(4))
    # a long chain numbered from its far end (many hooking rounds)
    chain = np.stack([np.arange(1, 2000), np.arange(0, 1999)], 1)[::-1]
    np.testing.assert_array_equal(connected_components(2001, chain), np.r_[np.zeros(2000, int), 1])


def test_the_segmenter_imports_no_scipy_package_and_the_tree_still_does_everything():
    from rocksight.geometry import neighbors

    if not neighbors.PRIVATE_KERNELS:
        pytest.skip(f"scipy {neighbors.installed_scipy_minor()} is not in CHECKED_SCIPY: the public imports are used")
    import subprocess
    import sys

    code = ("import sys\nimport rocksight.pipeline, rocksight.segmentation.multimodal\n"
            "print(sorted(m for m in ('scipy', 'scipy._lib._util', 'scipy.sparse', 'scipy.spatial', 'scipy.ndimage') "
            "if m in sys.modules))\n"
            "import numpy as np\nfrom rocksight.geometry.neighbors import cKDTree, _COPY_IF_NEEDED\n"
            "t = cKDTree(np.random.default_rng(0).random((200, 3)))\n"
            "print(type(t.sparse_distance_matrix(t, 0.2)).__name__)\n"  # uses scipy.sparse: imported now
            "import scipy._lib._util\nprint(scipy._lib._util.copy_if_needed is _COPY_IF_NEEDED)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[:3] == ["[]", "dok_matrix", "True"]


def test_scipys_public_path_gives_the_same_labels(tmp_path):
    """On a scipy the fast path was not checked against (forced here) the segmenter takes scipy's public
    imports and functions; its labels and clusters must be the fast path's, exactly."""
    import os
    import subprocess
    import sys

    from rocksight.geometry import neighbors

    code = ("import sys, numpy as np\n"
            "from rocksight.geometry import neighbors\n"
            "from rocksight.simulation import simulate_scene\n"
            "from rocksight.config import RocksightConfig\n"
            "from rocksight.segmentation.factory import make_segmenter\n"
            "scene = simulate_scene('S1', seed=2)\n"
            "result = make_segmenter(RocksightConfig()).segment(scene.cloud)\n"
            "np.savez(sys.argv[1], label=result.label, cluster=result.cluster, private=neighbors.PRIVATE_KERNELS)\n")
    env = dict(os.environ)
    runs = {}
    for name, public in (("fast", False), ("public", True)):
        env.pop("ROCKSIGHT_SCIPY_PUBLIC", None)
        env.pop("ROCKSIGHT_NO_KERNELS", None)
        if public:  # and no compiled kernels, so that scipy's own functions do the work
            env["ROCKSIGHT_SCIPY_PUBLIC"] = "1"
            env["ROCKSIGHT_NO_KERNELS"] = "1"
        out = tmp_path / f"{name}.npz"
        subprocess.run([sys.executable, "-c", code, str(out)], env=env, check=True, capture_output=True, text=True)
        runs[name] = np.load(out)
    assert not runs["public"]["private"]
    assert bool(runs["fast"]["private"]) == (neighbors.installed_scipy_minor() in neighbors.CHECKED_SCIPY)
    assert runs["fast"]["label"].sum() > 1000  # rock was found at all
    np.testing.assert_array_equal(runs["fast"]["label"], runs["public"]["label"])
    np.testing.assert_array_equal(runs["fast"]["cluster"], runs["public"]["cluster"])
