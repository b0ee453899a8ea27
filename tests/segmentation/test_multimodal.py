"""RockSegmenter: contract (every point, input order, edge cases) and accuracy on simulated scenes."""

import math

import numpy as np
import pytest

from rocksight.cloud import ColoredCloud
from rocksight.config import SegmentationConfig
from rocksight.evaluation.metrics import segmentation_scores
from rocksight.segmentation import RockSegmenter, SegmentationResult

from .synthetic import field_scene


@pytest.fixture(scope="module")
def scene():
    return field_scene(np.random.default_rng(7), size=4.0, spacing=0.02, n_rocks=4, grass_tufts=8)


def _check_contract(result: SegmentationResult, n: int):
    assert result.label.shape == (n,) and result.label.dtype == np.uint8
    assert result.cluster.shape == (n,) and result.cluster.dtype == np.int32
    np.testing.assert_array_equal(result.label == 1, result.cluster >= 0)
    ids = np.unique(result.cluster[result.cluster >= 0])
    np.testing.assert_array_equal(ids, np.arange(len(ids)))  # compact 0..K-1
    assert len(result.clusters) == len(ids)
    for c in result.clusters:
        assert c["points"] == int(np.sum(result.cluster == c["id"]))


def test_synthetic_field_scene_is_segmented(scene):
    cloud, label, semantic = scene
    result = RockSegmenter().segment(cloud)
    _check_contract(result, len(cloud))
    s = segmentation_scores(result.label, label)
    assert s.accuracy >= 0.95 and s.rock_iou >= 0.80  # measured 0.98 / 0.92 (seed 7)
    # vegetation (green) and the trunk (no top) are not rock
    assert np.mean(result.label[semantic == 2]) < 0.05
    assert np.mean(result.label[semantic == 3]) < 0.10
    for key in ("radius", "T_rho", "T_sigma", "color_min", "color_max", "eps_d", "eps_c", "eps_theta",
                "min_protrusion", "merge_distance"):
        assert key in result.thresholds
    assert set(result.timings) >= {"features", "seeds", "growth", "refinement"}


def test_nan_points_are_kept_in_order(scene):
    cloud, label, _ = scene
    base = RockSegmenter().segment(cloud)
    xyz = cloud.xyz.copy()
    bad = np.random.default_rng(0).choice(len(xyz), 500, replace=False)
    xyz[bad] = np.nan
    xyz[bad[:10], 1] = np.inf
    result = RockSegmenter().segment(ColoredCloud(xyz, cloud.rgb))
    _check_contract(result, len(cloud))
    assert np.all(result.label[bad] == 0) and np.all(result.cluster[bad] == -1)
    keep = np.setdiff1d(np.arange(len(xyz)), bad)
    agree = np.mean(result.label[keep] == base.label[keep])
    assert agree > 0.98


def test_permutation_gives_the_same_labels(scene):
    cloud, _, _ = scene
    base = RockSegmenter().segment(cloud)
    order = np.random.default_rng(1).permutation(len(cloud))
    perm = RockSegmenter().segment(cloud.subset(order))
    assert np.mean(perm.label == base.label[order]) > 0.98


def test_colourless_cloud_uses_geometry_with_a_warning(scene):
    cloud, label, _ = scene
    result = RockSegmenter().segment(ColoredCloud(cloud.xyz))
    _check_contract(result, len(cloud))
    assert any("no colour" in w for w in result.warnings)
    assert result.thresholds["eps_c"] is None
    s = segmentation_scores(result.label, label)
    assert s.rock_iou >= 0.6  # geometry alone: measured 0.85


def test_empty_tiny_and_rockless_clouds():
    seg = RockSegmenter()
    for n in (0, 1, 3):
        xyz = np.random.default_rng(n).uniform(0, 1, (n, 3))
        result = seg.segment(ColoredCloud(xyz, np.full((n, 3), 120, np.uint8)))
        _check_contract(result, n)
        assert result.label.sum() == 0 and result.warnings
    # all non-finite
    result = seg.segment(ColoredCloud(np.full((5, 3), np.nan)))
    _check_contract(result, 5)
    # a flat noisy plain with no rock on it
    rng = np.random.default_rng(3)
    xyz = np.column_stack([rng.uniform(0, 5, (40000, 2)), 0.003 * rng.normal(size=40000)])
    rgb = np.clip(rng.normal([140, 100, 60], 6, (40000, 3)), 0, 255).astype(np.uint8)
    result = seg.segment(ColoredCloud(xyz, rgb))
    _check_contract(result, len(xyz))
    assert result.label.mean() < 0.01
    # all points at one spot
    result = seg.segment(ColoredCloud(np.zeros((50, 3)), np.full((50, 3), 100, np.uint8)))
    _check_contract(result, 50)


def test_crop_to_work_radius(scene):
    cloud, _, _ = scene
    center, radius = np.array([0.5, -0.5, 0.0]), 1.2
    result = RockSegmenter().segment(cloud, center=center, radius=radius)
    _check_contract(result, len(cloud))
    outside = np.linalg.norm(cloud.xyz - center, axis=1) > radius
    assert outside.any() and np.all(result.label[outside] == 0)
    with pytest.raises(ValueError):
        RockSegmenter().segment(cloud, center=center)


def test_units_millimetres_warn_and_do_not_break(scene):
    cloud, label, _ = scene
    result = RockSegmenter().segment(ColoredCloud(cloud.xyz * 1000.0, cloud.rgb))
    _check_contract(result, len(cloud))
    assert any("not in metres" in w for w in result.warnings)


def test_from_config_and_paper_mode(scene):
    cloud, label, _ = scene
    cfg = SegmentationConfig()
    seg = RockSegmenter.from_config(cfg)
    assert seg.max_normal_angle == pytest.approx(math.radians(cfg.max_normal_angle))
    assert seg.min_steep_fraction == cfg.min_steep_fraction and seg.min_cluster_area == cfg.min_cluster_area
    # the plain paper method: one round of K = 5 seeds, fixed thresholds, no support surface
    paper = RockSegmenter(rounds=1, support_surface=False, density_threshold=5, roughness_threshold=1e-4)
    result = paper.segment(cloud)
    _check_contract(result, len(cloud))
    assert len(result.seeds) <= 5 and result.thresholds["rounds_run"] == 1
    assert result.thresholds["T_rho"] == 5 and result.thresholds["T_sigma"] == 1e-4


# --- simulated scenes: bounds are the measured values minus a margin -----------------------------

@pytest.mark.parametrize("preset, seed, min_acc, min_iou", [
    ("S1", 0, 0.94, 0.86),  # measured 0.966 / 0.891
    ("S2", 0, 0.93, 0.83),  # measured 0.954 / 0.864
    ("S3", 0, 0.91, 0.78),  # measured 0.933 / 0.806
])
def test_simulated_scene_bounds(simulated, preset, seed, min_acc, min_iou):
    scene = simulated(preset, seed)
    result = RockSegmenter().segment(scene.cloud)
    _check_contract(result, len(scene.cloud))
    s = segmentation_scores(result.label, scene.label)
    assert s.accuracy >= min_acc and s.rock_iou >= min_iou


def test_close_range_camera_frame_view_gets_its_rock():
    closerange = pytest.importorskip("rocksight.simulation.closerange")
    view = closerange.simulate_closerange_view(np.random.default_rng(0))
    truth = view.cloud.attributes["label"]
    result = RockSegmenter().segment(ColoredCloud(view.cloud.xyz, view.cloud.rgb))
    s = segmentation_scores(result.label, truth)
    assert s.accuracy >= 0.95 and s.rock_iou >= 0.92  # measured 0.982 / 0.964 (seed 0)


def test_relative_density_finds_rocks_in_a_sparsely_sampled_half(scene):
    # the far half of the field keeps 30 % of its points, as an accumulated map thins with range
    cloud, label, _ = scene
    far = cloud.xyz[:, 0] > 0
    keep = ~far | (np.random.default_rng(0).random(len(cloud)) < 0.3)
    sparse_cloud, truth, far = cloud.subset(keep), label[keep], far[keep]
    rel = RockSegmenter().segment(sparse_cloud)
    raw = RockSegmenter(relative_density=False).segment(sparse_cloud)
    far_rock = far & (truth == 1)
    assert rel.label[far_rock].mean() >= 0.78  # measured 0.84 (raw global T_rho: 0.60)
    assert rel.label[far_rock].mean() > raw.label[far_rock].mean() + 0.15
    assert rel.label[far & (truth == 0)].mean() < 0.02  # no false rock bought with it (measured 0.000)
    assert rel.thresholds["T_rho_relative"] and not raw.thresholds["T_rho_relative"]


@pytest.mark.parametrize("soil_albedo, reclaims", [((140, 100, 60), True), ((125, 120, 112), False)])
def test_colour_reclaim_takes_back_rock_feet_only_when_colour_separates(soil_albedo, reclaims):
    # range noise 2 cm: a ~5 cm ground band swallows the lower flanks of the rocks
    cloud, truth, _ = field_scene(np.random.default_rng(7), size=4.0, spacing=0.02, n_rocks=4, grass_tufts=8,
                                  soil_albedo=soil_albedo, range_noise=0.02)
    # the reclaim alone (the shedding takes points away; the surface fill works from the clusters either leaves)
    off = RockSegmenter(max_color_overlap=0.0, surface_fill_sigmas=0.0).segment(cloud)
    on = RockSegmenter(shed_soil=False, surface_fill_sigmas=0.0).segment(cloud)
    _check_contract(on, len(cloud))
    assert off.thresholds["reclaimed_points"] == 0 and off.thresholds["reclaim_distance"] is None
    s_off, s_on = segmentation_scores(off.label, truth), segmentation_scores(on.label, truth)
    gained = (on.label == 1) & (off.label == 0)
    assert np.all(on.label >= off.label)  # the reclaim only adds
    if reclaims:  # brown soil, grey rock: measured recall 0.944 -> 0.962, 130 points, all rock
        assert on.thresholds["reclaimed_points"] == gained.sum() >= 100
        assert truth[gained].mean() >= 0.95
        assert s_on.recall >= s_off.recall + 0.012 and s_on.precision >= s_off.precision - 0.005
    else:  # soil the colour of the rock: the two colour models overlap, every rock is left as it is
        assert on.thresholds["reclaim_clusters"] == 0 and not gained.any()


def _gravel_heap(rng, center, radius=0.6, height=0.2, spacing=0.012, albedo=(125, 120, 112)):
    """A heap of pebbles (dome at ~34 deg at its rim, 1 cm pebble relief), rock-coloured: (xyz, rgb)."""
    m = int(np.pi * radius**2 / spacing**2)
    r = radius * np.sqrt(rng.uniform(0, 1, m))
    a = rng.uniform(0, 2 * np.pi, m)
    x, y = center[0] + r * np.cos(a), center[1] + r * np.sin(a)
    pebbles = 0.01 * np.sin(x / 0.015) * np.sin(y / 0.015)
    z = 0.05 * np.sin(0.8 * x) * np.cos(0.6 * y) + height * (1 - (r / radius) ** 2) + pebbles
    rgb = np.clip(np.asarray(albedo) * rng.uniform(0.7, 1.1, (m, 1)) + rng.normal(0, 4, (m, 3)), 0, 255)
    return np.column_stack([x, y, z]), rgb.astype(np.uint8)


@pytest.mark.parametrize("albedo, colour_test", [((140, 100, 60), 0.5), ((125, 120, 112), 0.0)])
def test_heaps_below_the_angle_of_repose_are_not_rock(albedo, colour_test):
    """A heap of the ground's own colour (soil, with the pebble relief) is dropped by the heap test; so is a
    rock-coloured one with the colour test off (the shape alone). With it on (the default), a heap of rock
    colour on brown soil is kept: a body of another colour than its ground is not taken for that ground's
    loose material (``heap_max_color_overlap``; loose material brought from elsewhere is what fools it)."""
    rng = np.random.default_rng(3)
    cloud, truth, _ = field_scene(rng, size=4.0, n_rocks=3, grass_tufts=0, trunk=False)
    # a heap where no rock stands (the rocks sit > 1.1 m apart inside the field; pick the emptiest corner)
    corners = np.array([[-1.3, -1.3], [-1.3, 1.3], [1.3, -1.3], [1.3, 1.3]])
    rock_xy = cloud.xyz[truth == 1, :2]
    far = corners[np.argmax([np.min(np.linalg.norm(rock_xy - c, axis=1)) for c in corners])]
    heap_xyz, heap_rgb = _gravel_heap(rng, far, albedo=albedo)
    keep = np.linalg.norm(cloud.xyz[:, :2] - far, axis=1) > 0.6  # the heap replaces the ground under it
    xyz = np.vstack([cloud.xyz[keep], heap_xyz])
    rgb = np.vstack([cloud.rgb[keep], heap_rgb])
    truth = np.r_[truth[keep], np.zeros(len(heap_xyz), np.uint8)]
    heap = np.r_[np.zeros(keep.sum(), bool), np.ones(len(heap_xyz), bool)]
    scene = ColoredCloud(xyz, rgb)
    on = RockSegmenter(heap_max_color_overlap=colour_test).segment(scene)
    off = RockSegmenter(min_steep_fraction=0.0, color_min=(0.0, 0.0, 0.0),
                        color_max=(1.0, 1.0, 1.0)).segment(scene)  # any colour may seed: the soil heap too
    _check_contract(on, len(scene))
    s = segmentation_scores(on.label, truth)
    assert off.label[heap].mean() > 0.5  # without the test the heap is taken for a rock (measured 0.99)
    assert on.label[heap].mean() < 0.05 and on.thresholds["rejected_by"]["heap"] >= 1  # measured 0.0
    assert s.recall >= 0.95 and s.precision >= 0.98  # the rocks themselves stay (measured 0.993 / 1.0)


def test_rock_coloured_canopy_floating_above_the_ground_is_not_rock():
    rng = np.random.default_rng(5)
    cloud, truth, _ = field_scene(rng, size=4.0, n_rocks=3, grass_tufts=0, trunk=False)
    # a ball of foliage 2-2.8 m up, rock-grey (what a grey-green crown looks like in shade): a lumpy sphere
    m = 6000
    d = rng.normal(size=(m, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    canopy = np.array([1.2, 1.2, 2.4]) + d * (0.4 + 0.02 * np.sin(5 * d[:, :1]))
    rgb = np.clip(np.asarray((125, 120, 112)) * rng.uniform(0.7, 1.1, (m, 1)), 0, 255).astype(np.uint8)
    scene = ColoredCloud(np.vstack([cloud.xyz, canopy]), np.vstack([cloud.rgb, rgb]))
    floating = np.r_[np.zeros(len(cloud), bool), np.ones(m, bool)]
    on = RockSegmenter().segment(scene)
    off = RockSegmenter(max_base_height=100.0).segment(scene)
    assert off.label[floating].mean() > 0.5  # without the test the canopy is taken for a rock
    assert on.label[floating].mean() < 0.02
    assert segmentation_scores(on.label[~floating], truth).recall >= 0.95  # the rocks stay


def test_the_cluster_size_floor_is_an_area_at_the_point_spacing():
    # 4 cm spacing (a voxel-filtered map): 100 points would be 0.16 m^2 of surface (a 0.45 m rock), 100 points
    # at 1.2 cm only 0.014 m^2; the floor follows the area: min(100, 0.012 m^2 / spacing^2), at least 20 points
    rng = np.random.default_rng(2)
    sparse, truth, _ = field_scene(rng, size=6.0, spacing=0.04, n_rocks=10, grass_tufts=0, trunk=False,
                                   rock_axes=(0.17, 0.3))
    dense, _, _ = field_scene(np.random.default_rng(2), size=3.0, n_rocks=2, grass_tufts=0, trunk=False)
    s_th = RockSegmenter().segment(sparse).thresholds
    d_th = RockSegmenter().segment(dense).thresholds
    assert s_th["min_cluster_size"] == pytest.approx(max(20.0, 0.012 / s_th["spacing"] ** 2))
    assert 20 <= s_th["min_cluster_size"] < 50 and d_th["min_cluster_size"] == 100
    assert RockSegmenter(min_cluster_area=0.0).segment(sparse).thresholds["min_cluster_size"] == 100
    result = RockSegmenter().segment(sparse)
    assert segmentation_scores(result.label, truth).precision >= 0.95  # measured 1.0 (recall 0.91)


def _flank_chain(n: int = 10):
    """A chain of ``n`` grey points 5 cm apart, 0.3 m up, each paired with the next; the first two are cluster 0,
    none is in the ground band: (n, xyz, pairs, grey colours, clusters, support)."""
    xyz = np.c_[0.05 * np.arange(n), np.zeros(n), np.full(n, 0.3)]
    pairs = np.c_[np.arange(n - 1), np.arange(1, n)]
    grey = np.full((n, 3), 1.0 / 3.0)
    clusters = np.full(n, -1, dtype=np.int32)
    clusters[:2] = 0
    return n, xyz, pairs, grey, clusters, np.zeros(n, dtype=bool)


def test_flank_extension_takes_rock_coloured_points_above_the_band_within_its_hops():
    """_extend_flanks: colour pairs only (no normal test), seed colour, above the band, at most flank_hops."""
    n, xyz, pairs, grey, clusters, support = _flank_chain()
    th = {"radius": 0.06, "resolution": 0.015}  # a field map's sampling: the edges are blurred
    normals = np.tile([0.0, 0.0, 1.0], (n, 1))

    def grown(hops, color=grey, support=support, normals=normals, angle=90.0, strict=False):
        seg = RockSegmenter(flank_hops=hops, flank_normal_angle=math.radians(angle), color_test_in_range=strict)
        return np.flatnonzero(seg._extend_flanks(xyz, clusters, pairs, color, normals, support, dict(th)) == 0)

    assert grown(3).tolist() == [0, 1, 2, 3, 4]  # three hops
    assert grown(20).tolist() == list(range(n))
    assert grown(0).tolist() == [0, 1]
    green = grey.copy()
    green[6] = (0.30, 0.45, 0.25)  # vegetation: outside the seed colour range (and far in colour)
    assert grown(20, green).tolist() == [0, 1, 2, 3, 4, 5]
    shade = grey.copy()
    shade[4:] = (0.37, 0.33, 0.30)  # another colour: 0.08 L1 from grey > eps_c 0.06, both in the rock colour range
    assert grown(20, shade).tolist() == list(range(n))  # as in growth: within the range colour does not cut
    assert grown(20, shade, strict=True).tolist() == [0, 1, 2, 3]  # the paper's eps_c on every pair
    band = support.copy()
    band[3] = True  # the ground band is the foot recovery's, not the flank's
    assert grown(20, grey, band).tolist() == [0, 1, 2]
    turned = normals.copy()
    turned[5:] = (np.sin(math.radians(60.0)), 0.0, np.cos(math.radians(60.0)))  # 60 deg from its neighbour
    assert grown(20, normals=turned).tolist() == list(range(n))  # 90 deg: no normal test
    assert grown(20, normals=turned, angle=45.0).tolist() == [0, 1, 2, 3, 4]
    seg = RockSegmenter(flank_hops=20)  # the default turns at most 40 deg: the 60 deg turn stops it
    assert np.flatnonzero(seg._extend_flanks(xyz, clusters, pairs, grey, turned, support, dict(th)) == 0).tolist() \
        == [0, 1, 2, 3, 4]
    assert RockSegmenter()._extend_flanks(xyz, clusters, pairs, None, normals, support, dict(th)) is clusters


def test_flank_extension_runs_only_where_the_sampling_blurs_the_edges():
    """flank_min_resolution: at a depth camera's 3 mm the edges are resolved (no extension), at a field map's
    15 mm they are blurred over the neighbourhood (extended); 0 = always; an unknown resolution: never."""
    n, xyz, pairs, grey, clusters, support = _flank_chain()
    normals = np.tile([0.0, 0.0, 1.0], (n, 1))

    def grown(resolution, gate=0.007):
        seg = RockSegmenter(flank_hops=2, flank_min_resolution=gate)
        th = {"radius": 0.06, "resolution": resolution}
        return np.flatnonzero(seg._extend_flanks(xyz, clusters, pairs, grey, normals, support, th) == 0).tolist()

    assert grown(0.015) == [0, 1, 2, 3]  # two hops
    assert grown(0.003) == [0, 1]
    assert grown(float("nan")) == [0, 1]
    assert grown(0.003, gate=0.0) == [0, 1, 2, 3]
    assert grown(0.0071) == [0, 1, 2, 3] and grown(0.0069) == [0, 1]


def _wide_slab(rng, centre=(1.0, 1.0), half=0.9, height=0.25, run=0.35, spacing=0.012, noise=0.003):
    """A flat-topped tabular rock, 1.8 m square on top (12 ground windows wide) and 0.25 m tall, its flanks
    sloping down to the ground over ``run`` metres (35 deg): (N, 3) points of its top and flanks."""
    out = half + run
    g = np.arange(-out, out, spacing)
    u, v = np.meshgrid(g, g)
    u, v = u.ravel(), v.ravel()
    edge = np.maximum(np.abs(u), np.abs(v))  # square footprint: distance out from the centre (Chebyshev)
    z = height * np.clip((out - edge) / run, 0.0, 1.0)
    keep = edge < out
    xyz = np.column_stack([u[keep] + centre[0], v[keep] + centre[1], z[keep]])
    return xyz + rng.normal(0, noise, xyz.shape)


def test_a_wide_flat_rock_top_is_rock_not_ground():
    # A flat top many ground windows wide held a weighted-mean support surface up (the whole top "ground", only
    # the sides rock) until the raised-island test took such tops out. Beyond the mean's reach the surface is now
    # the local plane through the ground round the slab (ground._smooth), which passes under the top as well:
    # with the island test and without it, the top is rock.
    rng = np.random.default_rng(11)
    cloud, truth, _ = field_scene(rng, size=4.0, n_rocks=2, grass_tufts=0, trunk=False)
    slab = _wide_slab(rng)
    under = np.all(np.abs(cloud.xyz[:, :2] - [1.0, 1.0]) < 1.25, axis=1)  # no ground under the slab
    rgb = np.clip(np.asarray((120, 118, 112)) * rng.uniform(0.8, 1.1, (len(slab), 1)), 0, 255).astype(np.uint8)
    scene = ColoredCloud(np.vstack([cloud.xyz[~under], slab]), np.vstack([cloud.rgb[~under], rgb]))
    is_slab = np.r_[np.zeros(int((~under).sum()), bool), np.ones(len(slab), bool)]
    top = is_slab & (scene.xyz[:, 2] > 0.24) & np.all(np.abs(scene.xyz[:, :2] - [1.0, 1.0]) < 0.8, axis=1)
    on = RockSegmenter().segment(scene, up=(0, 0, 1))
    off = RockSegmenter(raised_islands=False).segment(scene, up=(0, 0, 1))
    assert on.label[top].mean() > 0.9
    assert off.label[top].mean() > 0.9
    assert segmentation_scores(on.label[~is_slab], truth[~under]).recall >= 0.9  # the other rocks stay


def test_flank_extension_enters_only_fragments_with_rock_round_them():
    """flank_fragments_only: a surface touching the rock (a growth component of >= min_cluster_points) is not
    taken, a fragment (an edge point, its own tiny component) is; flank_min_share: only once that share of its
    radius neighbours are rock already (a grass blade touching the rock has mostly grass round it)."""
    n, xyz, pairs, grey, clusters, support = _flank_chain()
    normals = np.tile([0.0, 0.0, 1.0], (n, 1))
    # points 2, 3, 4 are fragments (one point each), 5..9 one surface of 5 points
    components = np.array([0, 0, 1, 2, 3, 4, 4, 4, 4, 4])

    def grown(share, hops=20, min_points=3, fragments=True, pairs=pairs):
        seg = RockSegmenter(flank_hops=hops, flank_fragments_only=fragments, flank_min_share=share,
                            min_cluster_points=min_points)
        out = seg._extend_flanks(xyz, clusters, pairs, grey, normals, support, {"radius": 0.06, "resolution": 0.015},
                                 components=components)
        return np.flatnonzero(out == 0).tolist()

    assert grown(0.0) == [0, 1, 2, 3, 4]  # the fragments, not the surface beyond them
    assert grown(0.0, fragments=False) == list(range(n))
    assert grown(0.0, min_points=6) == list(range(n))  # a 5-point component is a fragment at a 6-point floor
    assert grown(0.5) == [0, 1, 2, 3, 4]  # on a chain each point has half its neighbours behind it
    # point 2 touches the rock through one of four neighbours (three of them grass, points 7-9)
    grass = np.r_[pairs, [[2, 7], [2, 8], [2, 9]]]
    assert grown(0.2, pairs=grass) == [0, 1, 2, 3, 4]  # a quarter of its neighbours are rock
    assert grown(0.3, pairs=grass) == [0, 1]  # not a third: it stays, and nothing beyond it is reached


def test_sampling_resolution_is_the_nominal_step_on_a_grid_and_a_random_sampling():
    """The heap's grain gate reads the resolution (sqrt of the area per point), not the nearest-neighbour distance:
    a random sampling at a nominal 12 mm has its nearest neighbours ~6 mm apart, a grid at 12 mm 12 mm; both
    must read ~12 mm (a field map), so neither passes for a close-range view's 3 mm."""
    rng = np.random.default_rng(0)
    g = np.arange(0.0, 1.2, 0.012)
    gx, gy = np.meshgrid(g, g)
    grid = np.column_stack([gx.ravel(), gy.ravel(), 0.001 * rng.normal(size=gx.size)])
    rand = np.column_stack([rng.uniform(0, 1.2, gx.size), rng.uniform(0, 1.2, gx.size), np.zeros(gx.size)])
    for xyz in (grid, rand):
        th = RockSegmenter().segment(ColoredCloud(xyz, np.full((len(xyz), 3), 120, np.uint8))).thresholds
        assert 0.010 <= th["resolution"] <= 0.014, th["resolution"]
    assert th["spacing"] < 0.008  # the random sampling's nearest neighbour: what the gate must not read


@pytest.fixture(scope="module")
def stereo_view_7():
    closerange = pytest.importorskip("rocksight.simulation.closerange")
    view = closerange.simulate_camera_view(np.random.default_rng(7), kind="stereo")
    up = view.T_world_cam[:3, :3].T @ np.array([0.0, 0.0, 1.0])  # world up in the camera frame
    return view, up


def test_soil_sheet_grown_off_a_close_range_rocks_foot_is_shed(stereo_view_7):  # shed_soil set both ways
    """At ~3 mm spacing growth follows the smooth soil that rises beside the rock (no neighbour pair fails the colour
    or normal test at the contact); the rock sheds its low points of its soil's colour, not its own."""
    view, up = stereo_view_7
    cloud, truth = ColoredCloud(view.cloud.xyz, view.cloud.rgb), view.cloud.attributes["label"]
    off = RockSegmenter(shed_soil=False, surface_fill_sigmas=0.0).segment(cloud, up=up)
    on = RockSegmenter(shed_soil=True, surface_fill_sigmas=0.0).segment(cloud, up=up)
    s_off, s_on = segmentation_scores(off.label, truth), segmentation_scores(on.label, truth)
    assert off.thresholds["shed_points"] == 0
    assert s_off.precision < 0.3  # measured 0.221: 52k soil points grown with the rock
    assert s_on.precision >= 0.9 and s_on.rock_iou >= 0.9  # measured 0.922 / 0.920
    assert s_on.recall >= s_off.recall - 0.002  # the rock keeps its points (0.998 both)
    assert np.all(on.label <= off.label)  # shedding only removes
    shed = (off.label == 1) & (on.label == 0)
    assert on.thresholds["shed_points"] == shed.sum() and truth[shed].mean() <= 0.01
    # no colour: nothing to tell the soil from the rock by
    grey = RockSegmenter(shed_soil=True).segment(ColoredCloud(view.cloud.xyz, None), up=up)
    assert grey.thresholds["shed_points"] == 0


def test_soil_of_the_rocks_colour_sheds_nothing(stereo_view_7):
    view, up = stereo_view_7
    truth = view.cloud.attributes["label"]
    rgb = view.cloud.rgb.copy()
    rock = np.flatnonzero(truth == 1)
    soil = np.flatnonzero(truth != 1)
    rgb[soil] = rgb[np.random.default_rng(0).choice(rock, soil.size)]  # the soil painted with the rock's colours
    cloud = ColoredCloud(view.cloud.xyz, rgb)
    on = RockSegmenter(shed_soil=True, surface_fill_sigmas=0.0).segment(cloud, up=up)
    off = RockSegmenter(shed_soil=False, surface_fill_sigmas=0.0).segment(cloud, up=up)
    assert on.thresholds["shed_points"] == 0 and np.array_equal(on.label, off.label)


def test_a_seeded_scale_sample_is_a_draw_of_the_same_method():
    """``scale_sample_seed`` N measures the radius on a random sample seeded N (for measuring luck); -1, the
    default, on the points whose coordinates hash lowest. Both are deterministic and give nearly one radius."""
    cloud, truth, _ = field_scene(np.random.default_rng(9), size=4.0, n_rocks=3, grass_tufts=0, trunk=False)
    assert len(cloud) > 5000  # more points than the sample
    radii = {seed: RockSegmenter(scale_sample_seed=seed).segment(cloud).thresholds["radius"] for seed in (-1, 1, 2)}
    assert RockSegmenter(scale_sample_seed=1).segment(cloud).thresholds["radius"] == radii[1]
    assert len(set(radii.values())) == 3  # three samples, three radii
    assert max(radii.values()) / min(radii.values()) < 1.03  # within a few per cent of each other
