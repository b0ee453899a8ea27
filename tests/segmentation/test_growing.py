"""Vectorised growth (edge filter + connected components) against the plain BFS reference."""

import math

import numpy as np

from rocksight.geometry.features import chromaticity, covariance_features
from rocksight.geometry.neighbors import kth_neighbor_distance, radius_pairs
from rocksight.segmentation.growing import grow_regions, grow_regions_bfs, regions_from_seeds
from rocksight.segmentation.seeds import in_color_range

from .synthetic import field_scene


def _crop(cloud, label, half=1.2):
    keep = np.all(np.abs(cloud.xyz[:, :2]) < half, axis=1)
    return cloud.subset(keep), label[keep]


def _setup(cloud):
    xyz = cloud.xyz
    r = kth_neighbor_distance(xyz, 20)
    feats = covariance_features(xyz, r)
    return xyz, r, feats, chromaticity(cloud.rgb), radius_pairs(xyz, r)


def test_components_equal_bfs_on_a_field_scene():
    cloud, label = field_scene(np.random.default_rng(4), size=2.0, spacing=0.03, n_rocks=2, grass_tufts=3)[:2]
    xyz, r, feats, color, pairs = _setup(cloud)
    rng = np.random.default_rng(0)
    seeds = rng.choice(len(xyz), 40, replace=False)
    active = rng.uniform(size=len(xyz)) > 0.1
    in_range = rng.uniform(size=len(xyz)) > 0.3
    for kw in (dict(max_distance=np.inf, max_color_difference=0.06, max_normal_angle=math.radians(20)),
               dict(max_distance=np.inf, max_color_difference=0.02, max_normal_angle=math.radians(20),
                    in_range=in_range, max_color_difference_in_range=np.inf),
               dict(max_distance=0.8 * r, max_color_difference=0.02, max_normal_angle=math.radians(12),
                    in_range=in_range, max_color_difference_in_range=0.05, active=active),
               dict(max_distance=0.8 * r, max_color_difference=0.03, max_normal_angle=math.radians(8)),
               dict(max_distance=np.inf, max_color_difference=np.inf, max_normal_angle=math.radians(5),
                    active=active)):
        fast = grow_regions(pairs, xyz, color, feats.normals, seeds, **kw)
        slow = grow_regions_bfs(xyz, color, feats.normals, seeds, radius=r, **kw)
        np.testing.assert_array_equal(fast, slow)
        assert (fast >= 0).sum() > len(seeds)  # regions actually grew


def test_components_equal_bfs_on_a_simulated_scene(simulated):
    scene = simulated("S1", 0)
    cloud, _ = _crop(scene.cloud, scene.label, half=0.6)
    xyz, r, feats, color, pairs = _setup(cloud)
    seeds = np.random.default_rng(1).choice(len(xyz), 25, replace=False)
    kw = dict(max_distance=np.inf, max_color_difference=0.06, max_normal_angle=math.radians(20))
    fast = grow_regions(pairs, xyz, color, feats.normals, seeds, **kw)
    slow = grow_regions_bfs(xyz, color, feats.normals, seeds, radius=r, **kw)
    np.testing.assert_array_equal(fast, slow)


def test_colour_and_normal_criteria_cut_between_two_touching_patches():
    # two coplanar strips of different colour, then two strips at 90 degrees of the same colour
    h = 0.01
    u = np.arange(0, 0.4, h)
    x, y = np.meshgrid(u, u)
    flat = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    normals = np.tile([0.0, 0.0, 1.0], (len(flat), 1))
    color = np.where(flat[:, :1] < 0.2, [[0.4, 0.3, 0.3]], [[0.3, 0.4, 0.3]])
    pairs = radius_pairs(flat, 1.5 * h)
    region = grow_regions(pairs, flat, color, normals, [0], max_distance=np.inf, max_color_difference=0.05,
                          max_normal_angle=0.3)
    np.testing.assert_array_equal(region >= 0, flat[:, 0] < 0.2)
    tilted = normals.copy()
    tilted[flat[:, 0] >= 0.2] = [1.0, 0.0, 0.0]
    region = grow_regions(pairs, flat, None, tilted, [0], max_distance=np.inf, max_color_difference=0.05,
                          max_normal_angle=math.radians(20))
    np.testing.assert_array_equal(region >= 0, flat[:, 0] < 0.2)
    # PCA normals have no sign: a flipped normal is the same surface
    flipped = normals.copy()
    flipped[::2] *= -1
    region = grow_regions(pairs, flat, None, flipped, [0], max_distance=np.inf, max_color_difference=0.05,
                          max_normal_angle=math.radians(5))
    assert np.all(region == 0)


def test_regions_are_numbered_by_seed_order():
    components = np.array([0, 0, 1, 1, 2, 2])
    np.testing.assert_array_equal(regions_from_seeds(components, [4, 5, 0]), [1, 1, -1, -1, 0, 0])


def test_within_the_rock_colour_range_colour_does_not_cut_but_its_boundary_does():
    # three coplanar strips: grey-red rock, a lichen-grey patch of it (L1 0.14 away: beyond eps_c, both in the rock
    # colour range), then vegetation green outside the range, as far from the lichen as the lichen from the rock
    h = 0.01
    u = np.arange(0, 0.6, h)
    x, y = np.meshgrid(u, u[:20])
    flat = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    normals = np.tile([0.0, 0.0, 1.0], (len(flat), 1))
    strip = np.digitize(flat[:, 0], [0.2 - 1e-9, 0.4 - 1e-9])
    color = np.array([[0.40, 0.30, 0.30], [0.33, 0.37, 0.30], [0.28, 0.46, 0.26]])[strip]
    in_range = in_color_range(color, (0.0, 0.0, 0.0), (0.6, 0.38, 0.45))
    np.testing.assert_array_equal(in_range, strip < 2)
    pairs = radius_pairs(flat, 1.5 * h)
    kw = dict(max_distance=np.inf, max_color_difference=0.06, max_normal_angle=0.3)
    paper = grow_regions(pairs, flat, color, normals, [0], **kw)
    np.testing.assert_array_equal(paper >= 0, strip == 0)  # the paper's eps_c cuts at the lichen
    ours = grow_regions(pairs, flat, color, normals, [0], in_range=in_range, max_color_difference_in_range=np.inf, **kw)
    np.testing.assert_array_equal(ours >= 0, strip < 2)  # the lichen is the rock's; the green is not
    slow = grow_regions_bfs(flat, color, normals, [0], radius=1.5 * h, in_range=in_range,
                            max_color_difference_in_range=np.inf, **kw)
    np.testing.assert_array_equal(ours, slow)
