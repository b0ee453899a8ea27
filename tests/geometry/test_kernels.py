"""The compiled kernels (rocksight._kernels) against the numpy / scipy path they replace: the same bits.

Each comparison runs the function twice, with the kernels and with them switched off (as
``ROCKSIGHT_NO_KERNELS=1`` does), and asserts exact equality; the kernel-side tests are skipped
where the install could not build them (no C compiler), the numpy-side ones always run.
"""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from rocksight import _kernels
from rocksight.geometry import features, neighbors
from rocksight.segmentation import growing

needs_kernels = pytest.mark.skipif(not _kernels.available(), reason="compiled kernels not built here")


@pytest.fixture
def numpy_path(monkeypatch):
    """Within the test, every caller takes its numpy / scipy path (the kernels look unbuilt)."""
    monkeypatch.setattr(_kernels, "_LIB", False)
    assert not _kernels.available()


def _clouds():
    rng = np.random.default_rng(3)
    surface = rng.uniform(0, 4, (6000, 3)) * [1, 1, 0.02]  # a rough plane, scan-like density
    blob = rng.normal(0, 0.05, (3000, 3)) + [2, 2, 0.5]  # a dense cluster
    far = rng.uniform(-50, 50, (40, 3))  # isolated points: many empty cells
    grid = np.stack(np.meshgrid(*[np.arange(8.0)] * 3, indexing="ij"), -1).reshape(-1, 3)  # exact distances
    offset = rng.uniform(0, 1, (2000, 3)) + 6.0e5  # UTM-like coordinates
    dup = np.repeat(rng.uniform(0, 1, (300, 3)), 3, axis=0)  # every point three times
    return {"scene": (np.vstack([surface, blob, far]), 0.08), "grid": (grid, 1.0), "utm": (offset, 0.1),
            "duplicates": (dup, 0.05)}


@pytest.mark.parametrize("name", list(_clouds()))
def test_radius_pairs_are_the_trees_pairs_in_canonical_order(name, request):
    xyz, r = _clouds()[name]
    tree_pairs = cKDTree(xyz).query_pairs(r, output_type="ndarray")
    expected = tree_pairs[np.lexsort((tree_pairs[:, 1], tree_pairs[:, 0]))]
    for path in ("kernels", "numpy"):
        if path == "kernels" and not _kernels.available():
            continue
        if path == "numpy":
            request.getfixturevalue("numpy_path")
        graph = neighbors.radius_graph(xyz, r)
        np.testing.assert_array_equal(graph.pairs, expected)
        np.testing.assert_array_equal(graph.row_starts, np.r_[0, np.cumsum(np.bincount(expected[:, 0],
                                                                                        minlength=len(xyz)))])
    if name == "grid":  # pairs at exactly the radius are in (<=), as in the tree
        assert len(expected) == 3 * 7 * 8 * 8


@needs_kernels
@pytest.mark.parametrize("name", list(_clouds()))
def test_knn_distances_are_the_trees(name):
    """All k, and (head) only the head nearest ascending and the k-th: the tree's distances, the same bits."""
    xyz, _ = _clouds()[name]
    xyz = np.ascontiguousarray(xyz)
    query = xyz[:: max(1, len(xyz) // 500)].copy()
    for k, head in ((1, 0), (4, 0), (31, 4), (5, 4), (9, 1)):
        dist, _ = cKDTree(xyz).query(query, k=k)
        dist = np.asarray(dist).reshape(len(query), k)
        np.testing.assert_array_equal(np.sqrt(_kernels.knn_sq_distances(xyz, query, k, 0.37)), dist)
        if head:
            part = np.sqrt(_kernels.knn_sq_distances(xyz, query, k, 0.37, head=head))
            assert part.shape == (len(query), head + 1)
            np.testing.assert_array_equal(part[:, :head], dist[:, :head])
            np.testing.assert_array_equal(part[:, head], dist[:, k - 1])
    # head >= k: the full answer
    assert _kernels.knn_sq_distances(xyz, query, 4, 0.37, head=4).shape == (len(query), 4)


@needs_kernels
def test_knn_distances_in_sparse_parts_are_the_trees():
    """A dense patch in a halo thinning outwards (a scan's far range): most queries search the coarser grids."""
    rng = np.random.default_rng(5)
    r = 0.2 * np.exp(rng.uniform(0, 5, 6000))  # 0.2-30 m from the centre, ever sparser
    angle = rng.uniform(0, 2 * np.pi, len(r))
    halo = np.column_stack([r * np.cos(angle), r * np.sin(angle), 0.02 * rng.standard_normal(len(r))])
    xyz = np.ascontiguousarray(np.vstack([rng.uniform(-1, 1, (20000, 3)) * [1, 1, 0.01], halo]))
    query = np.ascontiguousarray(np.vstack([xyz[::25], rng.uniform(-40, 40, (300, 3))]))
    for k, cell in ((1, 0.02), (4, 0.02), (31, 0.02), (31, 1.0)):
        d2 = _kernels.knn_sq_distances(xyz, query, k, cell)
        dist, _ = cKDTree(xyz).query(query, k=k)
        np.testing.assert_array_equal(np.sqrt(d2), np.asarray(dist).reshape(len(query), k))


@needs_kernels
def test_knn_distances_of_queries_outside_the_cloud_are_the_trees():
    """Queries beyond the points' box (below a flat cloud, far off): cells the grid does not hold."""
    rng = np.random.default_rng(4)
    xyz = np.ascontiguousarray(rng.uniform(-3, 3, (2000, 3)) * [1, 1, 0.05])
    query = np.ascontiguousarray(np.vstack([rng.uniform(-5, 5, (500, 3)), [[100.0, 0, 0], [0, 0, -200.0]]]))
    for k, cell in ((1, 3.0), (8, 3.0), (30, 0.01), (30, 0.2)):
        d2 = _kernels.knn_sq_distances(xyz, query, k, cell)
        dist, _ = cKDTree(xyz).query(query, k=k)
        np.testing.assert_array_equal(np.sqrt(d2), np.asarray(dist).reshape(len(query), k))


@needs_kernels
@pytest.mark.parametrize("name", [*_clouds(), "two points"])
def test_pairs_distances_and_sums_are_the_same_bits_on_any_number_of_threads(name):
    xyz, r = _clouds()[name] if name != "two points" else (np.array([[0.0, 0, 0], [0.5, 0, 0]]), 1.0)
    xyz = np.ascontiguousarray(xyz)
    out = {}
    try:
        for threads in (1, 2, 3, 8):
            assert _kernels.set_threads(threads, 0)  # threads on every size (the default: 20 000 points or more)
            indptr, pairs = _kernels.radius_csr(xyz, r)
            centred = np.ascontiguousarray(xyz - xyz.mean(axis=0))
            sums = _kernels.moment_sums(centred, indptr, np.ascontiguousarray(pairs[:, 1]))
            # the per-pair kernels on the same pairs: seeded normals + chromaticities and bits
            rng = np.random.default_rng(7)
            table = rng.normal(size=(len(xyz), 6)).astype(np.float32)
            table[:, :3] /= np.linalg.norm(table[:, :3], axis=1, keepdims=True)
            active = rng.random(len(xyz)) < 0.8
            edges = _kernels.growth_edges(pairs, table, np.float32(0.3), np.float32(3.0), active, xyz, 0.7 * r * r if name != "grid" else 1.01 * r * r)
            bits = rng.integers(0, 4, len(xyz)).astype(np.uint8)
            mask = _kernels.pair_mask(pairs, bits, 1, 2, edges)
            out[threads] = (indptr, pairs, _kernels.knn_sq_distances(xyz, xyz, min(9, len(xyz)), 0.37), sums,
                            edges, mask)
    finally:
        _kernels.set_threads(_kernels.default_threads())
    for threads in (2, 3, 8):
        for one, many in zip(out[1], out[threads]):
            np.testing.assert_array_equal(many, one)
    if len(out[1][1]) > 100:  # the per-pair kernels' verdicts are not all one value (the test can fail)
        assert 0 < out[1][4].sum() < len(out[1][4]) and 0 < out[1][5].sum() < len(out[1][5])
    if name == "two points":  # fewer cells than threads
        np.testing.assert_array_equal(out[1][1], [[0, 1]])
        np.testing.assert_array_equal(out[1][2], [[0.0, 0.25], [0.0, 0.25]])
        np.testing.assert_array_equal(out[1][3][:, [0, 3, 9]], [[0.0, 0.125, 2], [0.0, 0.125, 2]])


def test_thread_count_comes_from_the_environment(monkeypatch):
    monkeypatch.setenv("ROCKSIGHT_THREADS", "1")
    assert _kernels.default_threads() == 1
    monkeypatch.setenv("ROCKSIGHT_THREADS", "64")
    assert _kernels.default_threads() == 8  # kernels.c's RS_MAX_THREADS
    monkeypatch.setenv("ROCKSIGHT_THREADS", "many")  # not a number: the default, one
    assert _kernels.default_threads() == 1
    monkeypatch.delenv("ROCKSIGHT_THREADS")
    assert _kernels.default_threads() == 1


@needs_kernels
@pytest.mark.parametrize("name", list(_clouds()))
def test_features_and_scales_are_the_same_bits_on_both_paths(name, monkeypatch):
    xyz, r = _clouds()[name]
    got = {}
    for path in ("kernels", "numpy"):
        if path == "numpy":
            monkeypatch.setattr(_kernels, "_LIB", False)
        scales = neighbors.spacing_and_kth_distance(xyz, 30, rng=np.random.default_rng(1), sample=700)
        f = features.covariance_features(xyz, r)
        got[path] = (scales, f)
    assert got["kernels"][0] == got["numpy"][0]
    for field in ("density", "normals", "eigenvalues", "roughness"):
        np.testing.assert_array_equal(getattr(got["kernels"][1], field), getattr(got["numpy"][1], field))


@needs_kernels
def test_compiled_eigen_solve_is_the_numpy_one_with_its_eigh_rows():
    rng = np.random.default_rng(5)
    line = np.c_[np.linspace(0, 1, 400), np.zeros(400), np.zeros(400)] + rng.normal(0, 1e-9, (400, 3))
    xyz = np.vstack([_clouds()["scene"][0], line + 10.0])  # points on a line: lambda2 ~ lambda3, eigh's rows
    graph = neighbors.radius_graph(xyz, 0.08)
    sums = features._compiled_sums(np.ascontiguousarray(xyz - xyz.mean(axis=0)), graph)
    values, normals = features._compiled_eigen(sums)
    mean = sums[:, :9] / sums[:, 9:]
    mx, my, mz = mean[:, 0], mean[:, 1], mean[:, 2]
    expected = features._eigen3(mean[:, 3] - mx * mx, mean[:, 4] - my * my, mean[:, 5] - mz * mz,
                                mean[:, 6] - mx * my, mean[:, 7] - mx * mz, mean[:, 8] - my * mz)
    np.testing.assert_array_equal(values, expected[0])
    np.testing.assert_array_equal(normals, expected[1])
    ill = _kernels.eigen_finish(*_eigen_cos(sums))[2]
    assert 10 < ill.sum() < len(xyz) // 2  # both branches ran


def _eigen_cos(sums):
    work, safe, det = _kernels.eigen_prep(sums)
    phi = np.arccos(np.clip(det / (2.0 * safe**3), -1.0, 1.0)) / 3.0
    return work, np.cos(phi), np.cos(phi + 2.0 * np.pi / 3.0)


@needs_kernels
def test_components_and_growth_edges_are_the_numpy_paths(monkeypatch):
    rng = np.random.default_rng(5)
    xyz, r = _clouds()["scene"]
    xyz = xyz[:6000]  # the rough plane
    pairs = neighbors.radius_pairs(xyz, r)
    normals = rng.normal(size=(len(xyz), 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    normals[rng.random(len(xyz)) < 0.8] = [0, 0, 1]  # many pairs pass
    color = features.chromaticity(100 + rng.integers(0, 20, (len(xyz), 3)))
    color[rng.random(len(xyz)) < 0.05] = np.nan  # unknown colour passes (2.13)
    active = rng.random(len(xyz)) < 0.9
    in_range = rng.random(len(xyz)) < 0.7
    cases = [{"color": color, "max_distance": 0.9 * r, "active": active},
             {"color": None, "max_distance": np.inf, "active": None},
             {"color": color, "max_distance": np.inf, "active": active, "in_range": in_range, "eps_in": np.inf},
             {"color": color, "max_distance": 0.9 * r, "active": None, "in_range": in_range, "eps_in": 0.12}]
    for case in cases:
        kw = {"max_color_difference": 0.08, "max_normal_angle": np.radians(12.0),
              "max_distance": case["max_distance"], "active": case["active"],
              "in_range": case.get("in_range"), "max_color_difference_in_range": case.get("eps_in")}
        with_kernels = growing.growth_edges(pairs, xyz, case["color"], normals, **kw)
        labels_kernels = neighbors.connected_components(len(xyz), neighbors.select_pairs(pairs, with_kernels))
        with monkeypatch.context() as m:
            m.setattr(_kernels, "_LIB", False)
            without = growing.growth_edges(pairs, xyz, case["color"], normals, **kw)
            labels_numpy = neighbors.connected_components(len(xyz), neighbors.select_pairs(pairs, without))
        assert 0.05 < with_kernels.mean() < 0.95
        np.testing.assert_array_equal(with_kernels, without)
        np.testing.assert_array_equal(labels_kernels, labels_numpy)
        assert 10 < labels_kernels.max() < len(xyz) - 10
    heights = rng.normal(size=len(xyz))
    summed = neighbors.pair_sums(pairs, len(xyz), heights)
    monkeypatch.setattr(_kernels, "_LIB", False)
    np.testing.assert_array_equal(summed, neighbors.pair_sums(pairs, len(xyz), heights))
    near = np.linalg.norm(xyz[:300, None] - xyz[None], axis=2) <= r  # the first 300 points by brute force
    near[np.arange(300), np.arange(300)] = False
    np.testing.assert_allclose(summed[:300], near @ heights, rtol=1e-12, atol=1e-12)


@needs_kernels
def test_segmenter_labels_are_the_same_on_both_paths(monkeypatch):
    from rocksight.config import RocksightConfig
    from rocksight.segmentation.factory import make_segmenter
    from rocksight.simulation import simulate_scene

    scene = simulate_scene("S2", seed=1)
    segmenter = make_segmenter(RocksightConfig())
    fast = segmenter.segment(scene.cloud)
    monkeypatch.setattr(_kernels, "_LIB", False)
    slow = segmenter.segment(scene.cloud)
    assert fast.label.sum() > 1000
    np.testing.assert_array_equal(fast.label, slow.label)
    np.testing.assert_array_equal(fast.cluster, slow.cluster)


def test_environment_variable_switches_the_kernels_off(monkeypatch):
    monkeypatch.setattr(_kernels, "_LIB", None)
    monkeypatch.setenv("ROCKSIGHT_NO_KERNELS", "1")
    assert not _kernels.available()
    assert _kernels.radius_csr(np.zeros((3, 3)), 1.0) is None
    monkeypatch.delenv("ROCKSIGHT_NO_KERNELS")
    monkeypatch.setattr(_kernels, "_LIB", None)
    assert _kernels.available() == (_kernels.library_path() is not None)


def _hop_case(seed: int, n_seeds: int, allowed_share: float):
    """The radius pairs of 6000 scene points, ``n_seeds`` of them labelled with ids 0-6, the rest -1, and a
    random ``allowed_share`` of the points allowed to join."""
    rng = np.random.default_rng(seed)
    xyz, r = _clouds()["scene"]
    xyz = xyz[:6000]
    edges = neighbors.radius_pairs(xyz, r)
    clusters = np.full(len(xyz), -1, dtype=np.int32)
    clusters[rng.choice(len(xyz), n_seeds, replace=False)] = rng.integers(0, 7, n_seeds)
    return edges, clusters, rng.random(len(xyz)) < allowed_share


@needs_kernels
def test_cluster_hops_are_the_numpy_paths(monkeypatch):
    from rocksight.segmentation.multimodal import RockSegmenter

    edges, clusters, allowed = _hop_case(8, 60, 0.7)  # a few seeds of 7 ids
    got = {}
    for path in ("kernels", "numpy"):
        if path == "numpy":
            monkeypatch.setattr(_kernels, "_LIB", False)
        got[path] = [RockSegmenter._hop(clusters, edges, allowed, hops) for hops in (0, 1, 3)]
    for a, b in zip(got["kernels"], got["numpy"]):
        np.testing.assert_array_equal(a, b)
    assert (got["kernels"][2] >= 0).sum() > 2 * (got["kernels"][1] >= 0).sum() > 2 * 60  # it grows each hop
    assert not (got["kernels"][2][~allowed & (clusters < 0)] >= 0).any()  # only allowed points join


@needs_kernels
def test_cluster_hops_with_the_share_rule_are_the_numpy_paths(monkeypatch):
    from rocksight.segmentation.multimodal import RockSegmenter

    edges, clusters, allowed = _hop_case(18, 600, 0.8)
    n = len(clusters)
    degree = np.bincount(edges[:, 0], minlength=n) + np.bincount(edges[:, 1], minlength=n)
    got = {}
    for path in ("kernels", "numpy"):
        if path == "numpy":
            monkeypatch.setattr(_kernels, "_LIB", False)
        got[path] = [RockSegmenter._hop(clusters, edges, allowed, hops, degree=degree, min_share=share)
                     for hops in (1, 3) for share in (0.0, 0.1, 0.25)]
    for a, b in zip(got["kernels"], got["numpy"]):
        np.testing.assert_array_equal(a, b)
    one, three = got["kernels"][:3], got["kernels"][3:]
    # the share holds points back: fewer join at a higher share, and more hops reach further
    assert (one[0] >= 0).sum() > (one[1] >= 0).sum() > (one[2] >= 0).sum() > 600
    assert (three[1] >= 0).sum() > (one[1] >= 0).sum()


@needs_kernels
def test_label_pairs_are_the_numpy_paths(monkeypatch):
    rng = np.random.default_rng(19)
    pairs = neighbors.radius_pairs(_clouds()["scene"][0][:6000], 0.08)
    flag = rng.random(6000) < 0.6
    for k, offset in ((1, 0), (5, 0), (5, 195), (5, 19995)):  # the numpy path's codes: uint8, int16 and int64
        labels = rng.integers(-1, k, 6000).astype(np.int32)
        labels[labels >= 0] += offset
        fast = neighbors.label_pairs(pairs, labels, flag)
        with monkeypatch.context() as m:
            m.setattr(_kernels, "_LIB", False)
            slow = neighbors.label_pairs(pairs, labels, flag)
        for a, b in zip(fast, slow):
            np.testing.assert_array_equal(a, b)
        li, lj = labels[pairs[:, 0]], labels[pairs[:, 1]]
        np.testing.assert_array_equal(fast[0], np.flatnonzero((li == lj) & (li >= 0)))
        np.testing.assert_array_equal(fast[1], li[fast[0]])
        np.testing.assert_array_equal(fast[2], np.flatnonzero(flag[pairs[:, 0]] & flag[pairs[:, 1]]))
        assert fast[0].size > 0 and fast[2].size > 0


def _mask_inputs():
    """The pair-mask tests' inputs: a field scene's radius pairs, a random 2-bit table per point, a random
    ``where`` per pair, and the both / either / where cases."""
    rng = np.random.default_rng(9)
    pairs = neighbors.radius_pairs(_clouds()["scene"][0][:6000], 0.08)
    bits = rng.integers(0, 4, 6000).astype(np.uint8)
    where = rng.random(len(pairs)) < 0.5
    cases = [{"both": 1}, {"both": 1, "either": 2}, {"both": 2, "either": 1, "where": where}, {"either": 3}]
    return pairs, bits, where, cases


@needs_kernels
def test_pair_masks_are_the_numpy_paths(monkeypatch):
    pairs, bits, where, cases = _mask_inputs()
    cases.append({"both": 1, "where": where})
    fast = [neighbors.pair_mask(pairs, bits, **case) for case in cases]
    fast.append(neighbors.pair_mask(pairs, bits == 1, both=1))  # a bool mask is bit 1
    monkeypatch.setattr(_kernels, "_LIB", False)
    slow = [neighbors.pair_mask(pairs, bits, **case) for case in cases]
    slow.append(neighbors.pair_mask(pairs, bits == 1, both=1))
    for a, b in zip(fast, slow):
        np.testing.assert_array_equal(a, b)
        assert 0 < a.sum() < len(pairs)
    bi, bj = bits[pairs[:, 0]], bits[pairs[:, 1]]
    np.testing.assert_array_equal(fast[1], (bi & bj & 1 > 0) & ((bi | bj) & 2 > 0))
    np.testing.assert_array_equal(fast[5], (bi == 1) & (bj == 1))


@needs_kernels
def test_pairs_where_are_the_masked_pairs_in_order_on_both_paths(monkeypatch):
    pairs, bits, _, cases = _mask_inputs()
    fast = [neighbors.pairs_where(pairs, bits, **case) for case in cases]
    fast.append(neighbors.pairs_where(pairs, bits == 1, both=1))  # a bool mask is bit 1
    monkeypatch.setattr(_kernels, "_LIB", False)
    slow = [neighbors.pairs_where(pairs, bits, **case) for case in cases]
    for case, a, b in zip(cases, fast, slow):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, pairs[neighbors.pair_mask(pairs, bits, **case)])
        assert 0 < len(a) < len(pairs) and a.dtype == np.int32
        assert a[:, 0].flags["C_CONTIGUOUS"] and a[:, 1].flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(fast[4], pairs[(bits[pairs[:, 0]] == 1) & (bits[pairs[:, 1]] == 1)])


@needs_kernels
@pytest.mark.parametrize("radius", [0.02, 0.05, 0.3])
def test_label_contacts_are_the_radius_pairs_labels(radius):
    rng = np.random.default_rng(3)
    xyz = rng.uniform(0, 2, (4000, 3)) * [1, 1, 0.2]
    labels = rng.integers(0, 60, 4000).astype(np.int32)
    labels[xyz[:, 0] > 1.5] = 7  # one wide label: many of its pairs are with itself
    found = _kernels.label_contacts(xyz, labels, 60, radius)
    pairs = neighbors.radius_pairs(xyz, radius)
    a, b = labels[pairs[:, 0]], labels[pairs[:, 1]]
    cross = a != b
    want = {(min(x, y), max(x, y)) for x, y in zip(a[cross].tolist(), b[cross].tolist())}
    got = list(map(tuple, found.tolist()))
    assert len(got) == len(set(got)) == len(want) > 0 and set(got) == want
    assert all(x < y for x, y in got)
    assert _kernels.label_contacts(xyz, labels, 5, radius) is None  # a label beyond k: declined


def _tree_nearest_labels(targets, labels, query, bound):
    """What the segmenter asked before nearest_labels: cKDTree on the query points near_target_mask keeps."""
    keep = np.flatnonzero(neighbors.near_target_mask(query, targets, bound))
    dist, label = np.full(len(query), np.inf), np.full(len(query), -1)
    d, near = cKDTree(targets, balanced_tree=False, compact_nodes=False).query(query[keep], k=1,
                                                                             distance_upper_bound=bound)
    hit = np.isfinite(d)
    dist[keep], label[keep[hit]] = d, labels[near[hit]]
    return dist, label


@pytest.mark.parametrize("path", ["kernels", "numpy"])
@pytest.mark.parametrize("name", [*_clouds(), "quantised"])
def test_nearest_labels_are_the_trees(name, path, request):
    if path == "kernels" and not _kernels.available():
        pytest.skip("compiled kernels not built here")
    if path == "numpy":
        request.getfixturevalue("numpy_path")
    rng = np.random.default_rng(11)
    if name == "quantised":  # coordinates on a 5 cm lattice: many targets of different labels equally near
        xyz = np.round(rng.uniform(-1, 1, (3000, 3)) * 20) / 20
        r = 0.3
    else:
        xyz, r = _clouds()[name]
    pick = rng.random(len(xyz)) < 0.4
    targets, query = xyz[pick], xyz[~pick] + rng.normal(0, 0.3 * r, (int((~pick).sum()), 3))
    labels = rng.integers(0, 4, len(targets))
    hits = []
    for bound in (0.5 * r, 3.0 * r):
        expected = _tree_nearest_labels(targets, labels, query, bound)
        got = neighbors.nearest_labels(targets, labels, query, bound)
        np.testing.assert_array_equal(got[0], expected[0])
        np.testing.assert_array_equal(got[1], expected[1])
        hits.append(int((got[1] >= 0).sum()))
    assert 0 < hits[0] < hits[1]  # some beyond the bound, fewer beyond the wider one
    if name == "quantised" and path == "kernels":  # the ties the kernel hands to the tree occur here
        d2, lab = _kernels.nearest_label(np.ascontiguousarray(targets), labels.astype(np.int32), query, 3.0 * r)
        assert (lab == -2).sum() > 10
        np.testing.assert_array_equal(np.sqrt(d2), expected[0])
    assert neighbors.nearest_labels(targets[:0], labels[:0], query, r)[1].max() == -1  # no targets


@needs_kernels
def test_nearest_labels_are_the_same_bits_on_any_number_of_threads():
    xyz, r = _clouds()["scene"]
    targets, query = np.ascontiguousarray(xyz[::3]), np.ascontiguousarray(xyz[1::3])
    labels = (np.arange(len(targets)) % 7).astype(np.int32)
    out = []
    try:
        for threads in (1, 2, 3):
            assert _kernels.set_threads(threads, 0)
            out.append(_kernels.nearest_label(targets, labels, query, 2.0 * r))
    finally:
        _kernels.set_threads(_kernels.default_threads())
    for d2, lab in out[1:]:
        np.testing.assert_array_equal(d2, out[0][0])
        np.testing.assert_array_equal(lab, out[0][1])


@needs_kernels
def test_grouped_quantiles_are_the_decisions_percentiles():
    from rocksight.segmentation.decision import percentiles

    rng = np.random.default_rng(13)
    fallbacks = 0
    for trial in range(60):
        n, k = int(rng.integers(0, 12000)), int(rng.integers(1, 30))
        values = rng.normal(size=n)
        if trial % 3 == 0:
            values = np.round(values * 3) / 3  # many ties
        if trial % 5 == 0:  # zeros of one sign, and in every 10th both signs
            values[rng.random(n) < 0.1] = -0.0 if trial % 10 == 0 else 0.0
            values[rng.random(n) < 0.05 * (trial % 10 == 0)] = 0.0
        if trial % 7 == 0:
            values[rng.random(n) < 0.2] = np.nan  # NaN last
        labels = rng.integers(0, k, n).astype(np.int32 if trial % 2 else np.int64)
        if trial % 4 == 0:
            labels = np.minimum(labels, 1)  # labels of 4096 values or more: the selection path of percentiles
        qs = (0.0, 0.05, 0.5, 0.9, 1.0)[trial % 3:]
        got = _kernels.grouped_quantiles(values, labels, qs, k)
        if got is None:  # only where numpy's choice depends on its sort (np.round makes zeros of both signs)
            fallbacks += 1
            zero = values == 0
            assert np.isnan(values).any() or len(set(np.signbit(values[zero]))) == 2
            continue
        np.testing.assert_array_equal(got.view(np.uint64), percentiles(values, labels, qs, k).view(np.uint64))
    assert 0 < fallbacks < 40  # 60 trials: most with NaN or both zeros fall back, the others are compared
    assert _kernels.grouped_quantiles(np.ones(3), np.array([0, 1, 5]), (0.5,), 3) is None  # a label beyond k


@needs_kernels
def test_a_library_built_from_another_source_is_not_used(tmp_path):
    import shutil

    built = _kernels.library_path()
    shutil.copy(built, tmp_path / built.name)
    source = (built.parent / "kernels.c").read_bytes()
    (tmp_path / "kernels.c").write_bytes(source)
    assert _kernels._bind(tmp_path / built.name).rs_version() == 1  # its own source: loaded
    (tmp_path / "kernels.c").write_bytes(source + b"\n/* edited after the build */\n")
    with pytest.raises(AttributeError, match="another kernels.c"):
        _kernels._bind(tmp_path / built.name)


def test_the_install_built_the_kernels_where_there_is_a_compiler():
    """With a C compiler on the machine, ``pip install`` must have built (and this source must load) the kernels.

    The build is optional, so a failed one is silent at install time; this is where it shows (a stale
    editable build after a pull also lands here: ``pip install -e .`` rebuilds it)."""
    import os
    import shutil

    if os.environ.get("ROCKSIGHT_NO_KERNELS"):
        pytest.skip("ROCKSIGHT_NO_KERNELS is set")
    if not any(shutil.which(cc) for cc in ("cc", "gcc", "clang")):
        pytest.skip("no C compiler here: the numpy path is the install's")
    assert _kernels.library_path() is not None, "no compiled kernels beside rocksight/_kernels: pip install -e ."
    assert _kernels.available(), "the compiled kernels were built from another kernels.c: pip install -e ."


@needs_kernels
def test_ground_model_cell_quantiles_are_the_numpy_paths(monkeypatch):
    """segmentation.ground's per-cell low and median heights by the kernels' selection: the same surface."""
    from rocksight.segmentation.ground import ground_model

    rng = np.random.default_rng(21)
    xy = rng.uniform(0, 6, (20000, 2))
    z = 0.1 * np.sin(xy[:, 0]) + 0.01 * rng.standard_normal(len(xy))
    z[np.hypot(xy[:, 0] - 3, xy[:, 1] - 3) < 0.6] += 0.4  # a block on it
    z[:50] = 0.0  # equal heights (zeros) in some cells
    xyz = np.column_stack([xy, z])
    normals = np.tile([0.0, 0.0, 1.0], (len(xyz), 1))
    fast = ground_model(xyz, normals, cell=0.08, window=0.5, up=np.array([0.0, 0.0, 1.0]))
    monkeypatch.setattr(_kernels, "_LIB", False)
    slow = ground_model(xyz, normals, cell=0.08, window=0.5, up=np.array([0.0, 0.0, 1.0]))
    np.testing.assert_array_equal(fast.height, slow.height)
    np.testing.assert_array_equal(fast.rest_height, slow.rest_height)
    assert fast.noise == slow.noise
    assert fast.height[np.hypot(xy[:, 0] - 3, xy[:, 1] - 3) < 0.3].min() > 0.3  # the block stands out


@needs_kernels
def test_pair_cos_is_the_numpy_paths_bits(monkeypatch):
    """decision.pair_cos by the kernel and by numpy (|(a0 b0 + a1 b1) + a2 b2|, chunked): the same bits."""
    from rocksight.segmentation import decision

    rng = np.random.default_rng(11)
    normals = rng.normal(size=(30000, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    pairs = np.asfortranarray(rng.integers(0, len(normals), (200_000, 2)).astype(np.int32))  # as radius_pairs
    index = np.sort(rng.choice(len(pairs), 120_000, replace=False))
    fast = decision.pair_cos(normals, pairs, index)
    monkeypatch.setattr(decision._kernels, "pair_cos", lambda *a: None)
    slow = decision.pair_cos(normals, pairs, index, chunk=50_000)  # several chunks
    np.testing.assert_array_equal(fast, slow)
    a, b = normals[pairs[index, 0]], normals[pairs[index, 1]]
    np.testing.assert_allclose(fast, np.abs(np.sum(a * b, axis=1)), rtol=0, atol=1e-15)
    assert 0.0 <= fast.min() and fast.max() <= 1.0 + 1e-15


@needs_kernels
def test_circle_fit_sums_are_the_numpy_paths_bits(monkeypatch):
    """decision.trimmed_circle_fit by the kernels' sums and distances and by numpy's bincounts: the same bits,
    and on a noisy cylinder the radius it was drawn with."""
    from rocksight.segmentation import decision

    rng = np.random.default_rng(12)
    k, per = 6, 3000
    labels = np.repeat(np.arange(k), per)
    theta, z = rng.uniform(0, 2 * np.pi, k * per), rng.uniform(0, 0.5, k * per)
    radius = np.repeat(rng.uniform(0.1, 0.4, k), per)
    xyz = np.column_stack([radius * np.cos(theta), radius * np.sin(theta), z]) + rng.normal(0, 0.003, (k * per, 3))
    xyz[labels == 5, :2] *= [1.0, 0.4]  # an ellipse: far off any one circle
    vecs = np.tile(np.eye(3)[[2, 1, 0]][None], (k, 1, 1))  # each cluster's axis z first, across it y and x
    fast = decision.trimmed_circle_fit(xyz, labels, vecs, k)
    monkeypatch.setattr(decision._kernels, "circle_sums", lambda *a: None)
    monkeypatch.setattr(decision._kernels, "circle_dist", lambda *a: None)
    slow = decision.trimmed_circle_fit(xyz, labels, vecs, k)
    for a, b in zip(fast, slow):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(fast[0][:5], radius[::per][:5], rtol=0.02)
    assert np.all(fast[1][:5] < 0.05) and fast[1][5] > 0.1


@needs_kernels
def test_normal_moments_are_the_numpy_paths_bits(monkeypatch):
    """decision._normal_eigen by the kernel's one-pass sums and by numpy's six bincounts: the same bits."""
    from rocksight.segmentation import decision

    rng = np.random.default_rng(13)
    normals = rng.normal(size=(40000, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    labels = rng.integers(0, 17, len(normals))
    weights = (rng.random(len(normals)) < 0.75).astype(np.float64)
    fast = [decision._normal_eigen(normals, labels, 19, w) for w in (None, weights)]  # labels 17, 18 empty
    monkeypatch.setattr(decision._kernels, "normal_moments", lambda *a: None)
    slow = [decision._normal_eigen(normals, labels, 19, w) for w in (None, weights)]
    for f, s in zip(fast, slow):
        for a, b in zip(f, s):
            np.testing.assert_array_equal(a, b)
    assert np.allclose(fast[0][0][:17].sum(axis=1), 1.0)  # unit normals: the eigenvalues of mean(n n^T) sum to 1


@needs_kernels
def test_axis_sq_is_the_numpy_paths_bits(monkeypatch):
    """decision._axis_sq by the kernel and by numpy (((n0 a0 + n1 a1) + n2 a2)^2): the same bits."""
    from rocksight.segmentation import decision

    rng = np.random.default_rng(14)
    normals = rng.normal(size=(50000, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    axes = rng.normal(size=(9, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    labels = rng.integers(0, 9, len(normals))
    fast = decision._axis_sq(normals, labels, axes)
    monkeypatch.setattr(decision._kernels, "axis_sq", lambda *a: None)
    np.testing.assert_array_equal(fast, decision._axis_sq(normals, labels, axes))
    np.testing.assert_allclose(fast, np.sum(normals * axes[labels], axis=1) ** 2, rtol=0, atol=1e-15)


def test_order_stats_are_numpys_values():
    """median, percentile and unique: numpy's values bit for bit (ties, integers, tiny and large scales, NaN)."""
    from rocksight.geometry.order_stats import median, percentile, unique
    rng = np.random.default_rng(0)
    for trial in range(400):
        n = int(rng.integers(1, 200))
        a = rng.normal(size=n) * 10 ** rng.uniform(-6, 6)
        if trial % 3 == 1:
            a = np.round(a, 1)
        if trial % 3 == 2:
            a = rng.integers(-5, 5, n)
        assert median(a) == float(np.median(a))
        for q in (0.0, 5.0, 10.0, 12.5, 50.0, 90.0, 100.0, float(rng.uniform(0, 100))):
            assert percentile(a, q) == float(np.percentile(a, q))
        np.testing.assert_array_equal(unique(a), np.unique(a))
    with_nan = np.array([1.0, np.nan, 3.0])
    assert np.isnan(median(with_nan)) and np.isnan(percentile(with_nan, 50.0))
    assert np.isnan(median(np.zeros(0)))
