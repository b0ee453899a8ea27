"""An accepted rock takes the unlabelled points that lie on its own surface (RockSegmenter._fill_surface)."""

import numpy as np

from rocksight.cloud import ColoredCloud
from rocksight.evaluation.metrics import segmentation_scores
from rocksight.geometry.neighbors import radius_graph
from rocksight.segmentation import RockSegmenter

from .synthetic import field_scene


def _dome(step=0.01, reach=0.3, radius=0.5):
    """A rock's cap: points on a sphere of ``radius`` over a disc of ``reach`` (grid ``step``), outward normals."""
    g = np.arange(-reach, reach + step / 2, step)
    x, y = (a.ravel() for a in np.meshgrid(g, g))
    keep = x**2 + y**2 <= reach**2
    x, y = x[keep], y[keep]
    z = np.sqrt(radius**2 - x**2 - y**2) - radius + 0.3  # its top 0.3 m above the ground
    xyz = np.column_stack([x, y, z])
    normals = (xyz - [0.0, 0.0, 0.3 - radius]) / radius
    return xyz, normals


def test_the_holes_of_a_rocks_surface_are_filled_and_nothing_beyond_its_rim():
    xyz, normals = _dome()
    rho = np.hypot(xyz[:, 0], xyz[:, 1])
    hole = np.linalg.norm(xyz[:, :2] - [0.1, 0.05], axis=1) < 0.012  # growth left a hole here (0.4 x the radius)
    rim = rho > 0.25  # and stopped short of the cap's edge
    moss = np.linalg.norm(xyz[:, :2] - [-0.1, -0.1], axis=1) < 0.012  # a hole of another colour: moss on the rock
    band = np.linalg.norm(xyz[:, :2] - [0.0, -0.15], axis=1) < 0.02  # a hole in the support band (for the test)
    noise = 0.004
    shrub = xyz[hole][::3] + normals[hole][::3] * 0.02  # twigs 2 cm above the hole (5 x the noise)
    xyz = np.vstack([xyz, shrub])
    normals = np.vstack([normals, np.tile([0.0, 0.0, 1.0], (len(shrub), 1))])
    m, n = len(rho), len(xyz)
    pad = np.zeros(n - m, bool)
    hole, rim, moss, band = (np.concatenate([a, pad]) for a in (hole, rim, moss, band))
    clusters = np.where(hole | rim | moss | band, -1, 0).astype(np.int32)
    clusters[m:] = -1
    support = band.copy()
    pairs = radius_graph(xyz, 0.03).pairs
    th = {"ground_noise": noise}
    # the enclosed holes alone (the loose fragments' fill off: here nothing round the cap is ground, so its rim,
    # of rock colour on its tangent planes, would be one: test_a_rock_takes_the_loose_fragments_...)
    out = RockSegmenter(fragment_fill_passes=0)._fill_surface(xyz, clusters, normals, support, pairs, th)
    assert np.all(out[hole] == 0) and np.all(out[moss] == 0)  # the holes fill, whatever their colour
    assert np.all(out[m:] == -1)  # the twigs above it do not (off the tangent planes)
    assert np.all(out[rim] == -1)  # nothing beyond the rim (rock on one side only)
    assert np.all(out[band] == -1)  # (the support band is the ground's)
    assert th["filled_points"] == int(hole.sum() + moss.sum())
    np.testing.assert_array_equal(out[clusters == 0], 0)
    # off: nothing joins
    th = {"ground_noise": noise}
    off = RockSegmenter(surface_fill_sigmas=0.0)._fill_surface(xyz, clusters, normals, support, pairs, th)
    assert th["filled_points"] == 0 and np.array_equal(off, clusters)


def test_speckled_patches_that_growth_leaves_holes_in_are_filled():
    """Weathering speckle on the rocks (each point's colour jittered by ~30 %: most neighbour pairs fail the paper's
    colour criterion on every pair, ``color_test_in_range``, so growth leaves the patches riddled with holes), 4 mm
    range noise. The holes lie on the rocks' surfaces with rock all round them: the fill takes them, the speckle
    pushed out of the seed colour range too; the soil, grass and trunk stay out. By default growth does not test
    colour inside the rock colour range and crosses the speckle itself."""
    rng = np.random.default_rng(11)
    cloud, truth, semantic = field_scene(rng, size=4.0, spacing=0.015, n_rocks=4, grass_tufts=10, range_noise=0.004)
    xyz, rgb = cloud.xyz, cloud.rgb.astype(np.float64)
    rock = np.flatnonzero(truth == 1)
    top = rock[xyz[rock, 2] > np.percentile(xyz[rock, 2], 40)]
    patched = np.zeros(len(xyz), bool)
    for c in rng.choice(top, 6, replace=False):  # patches of 15-25 cm radius
        patched[rock[np.linalg.norm(xyz[rock] - xyz[c], axis=1) < rng.uniform(0.15, 0.25)]] = True
    rgb[patched] *= rng.lognormal(0.0, 0.3, (patched.sum(), 3))
    cloud = ColoredCloud(xyz, np.clip(rgb, 0, 255).astype(np.uint8))
    # growth with the paper's colour test on every pair: the speckle cuts it
    off = RockSegmenter(surface_fill_sigmas=0.0, color_test_in_range=True).segment(cloud)
    on = RockSegmenter(color_test_in_range=True).segment(cloud)
    s_off, s_on = segmentation_scores(off.label, truth), segmentation_scores(on.label, truth)
    assert off.thresholds["filled_points"] == 0
    assert np.all(on.label >= off.label)  # the fill only adds
    gained = (on.label == 1) & (off.label == 0)
    assert on.thresholds["filled_points"] == gained.sum() >= 300  # measured 465
    assert truth[gained].mean() >= 0.97  # what it adds is rock (measured: all of it)
    assert patched[gained].mean() >= 0.9  # in the speckled patches
    assert s_off.recall < 0.9 and s_on.recall >= s_off.recall + 0.025  # measured 0.882 -> 0.922
    assert s_on.precision >= s_off.precision - 0.002
    assert np.mean(on.label[semantic == 2]) < 0.05 and np.mean(on.label[semantic == 3]) < 0.10
    # the sampler is seated only where growth found the surface coherent: the planner's clusters are the unfilled ones
    np.testing.assert_array_equal(on.filled, gained)
    np.testing.assert_array_equal(on.strike_cluster, off.cluster)
    assert off.filled.size == 0 and off.strike_cluster is off.cluster
    # by default growth does not test colour between two points of rock colour: it crosses the speckle itself
    default = RockSegmenter().segment(cloud)
    s_default = segmentation_scores(default.label, truth)
    assert s_default.recall >= s_on.recall + 0.02  # measured 0.922 -> 0.951
    assert s_default.precision >= 0.98  # measured 0.987: 148 soil points of rock colour grew on
    assert np.mean(default.label[semantic == 2]) < 0.05 and np.mean(default.label[semantic == 3]) < 0.10


def _half_dome(step=0.01, radius=0.3):
    """The seen half of a boulder: a hemisphere of ``radius`` on the ground (z = 0), azimuth 0-180 deg, from 2 cm up,
    sampled about every ``step`` over its surface, and the ground round it (z = 0, out to 0.5 m, a ``step`` grid).
    Returns the points, their normals and the ground mask."""
    rock = []
    for elevation in np.arange(np.arcsin(0.02 / radius), np.pi / 2, step / radius):
        ring = radius * np.cos(elevation)
        azimuth = np.arange(0.0, np.pi, step / max(ring, step)) + 0.5 * step / max(ring, step)
        rock.append(np.column_stack([ring * np.cos(azimuth), ring * np.sin(azimuth),
                                     np.full(len(azimuth), radius * np.sin(elevation))]))
    rock = np.vstack(rock)
    g = np.arange(-0.5, 0.5 + step / 2, step)
    x, y = (a.ravel() for a in np.meshgrid(g, g))
    rho = np.hypot(x, y)
    keep = (rho > radius) & (rho <= 0.5)
    ground = np.column_stack([x[keep], y[keep], np.zeros(keep.sum())])
    xyz = np.vstack([rock, ground])
    normals = np.vstack([rock / radius, np.tile([0.0, 0.0, 1.0], (len(ground), 1))])
    return xyz, normals, np.r_[np.zeros(len(rock), bool), np.ones(len(ground), bool)]


def test_a_rock_takes_the_loose_fragments_of_its_surface_and_nothing_that_reaches_the_ground():
    xyz, normals, ground = _half_dome()
    azimuth = np.degrees(np.arctan2(xyz[:, 1], xyz[:, 0]))
    edge = ~ground & (azimuth > 160)  # a strip at the edge of the seen half: rock on one side only, never enclosed
    loose = edge & (xyz[:, 2] > 0.17) & (xyz[:, 2] < 0.27)  # growth's fragment on its upper flank: rock above and below
    foot = edge & (xyz[:, 2] >= 0.04) & (xyz[:, 2] < 0.1)  # its lower part: reaches the band, as soil at a foot does
    green = loose & (xyz[:, 2] < 0.21)  # part of the fragment of vegetation green (outside the seed colours)
    noise = 0.004
    shrub = xyz[loose & ~green][::4] + normals[loose & ~green][::4] * 0.02  # twigs 5 noise sigmas off its surface
    xyz = np.vstack([xyz, shrub])
    normals = np.vstack([normals, np.tile([0.0, 0.0, 1.0], (len(shrub), 1))])
    m, n = len(edge), len(xyz)
    pad = np.zeros(n - m, bool)
    edge, loose, foot, green, ground = (np.concatenate([a, pad]) for a in (edge, loose, foot, green, ground))
    color = np.tile([0.36, 0.33, 0.31], (n, 1))  # grey-brown rock and soil
    color[green] = [0.30, 0.46, 0.24]
    support = ground | (xyz[:, 2] < 0.04)  # the support band: the ground, and the rock's base within its height
    clusters = np.where(loose | foot | support, -1, 0).astype(np.int32)  # growth took the strip's middle
    clusters[m:] = -1
    pairs = radius_graph(xyz, 0.03).pairs
    kw = dict(color=color)
    off = RockSegmenter(fragment_fill_passes=0)._fill_surface(xyz, clusters, normals, support, pairs,
                                                              {"ground_noise": noise}, **kw)  # the enclosed holes
    th = {"ground_noise": noise}
    out = RockSegmenter()._fill_surface(xyz, clusters, normals, support, pairs, th, **kw)
    added = out != off
    assert np.all(out[loose & ~green] == 0)  # the fragment joins, over its width (passes)
    assert not added[green].any()  # not what is not of rock colour (a corner of it enclosed by rock: any colour)
    assert np.all(out[foot] == -1)  # nor what reaches the band (not enclosed either)
    assert np.all(out[m:] == -1)  # nor what stands off the surface
    assert np.all(out[support] == -1)
    assert th["filled_points"] == int(((out == 0) & (clusters < 0)).sum()) and added.sum() >= 30
    assert th["fragment_points"] == added.sum()
    assert not np.any(added & ~(loose & ~green))
    # one pass reaches only the points next to the rock
    one = RockSegmenter(fragment_fill_passes=1)._fill_surface(xyz, clusters, normals, support, pairs,
                                                              {"ground_noise": noise}, **kw)
    assert (off[loose] == 0).sum() < (one[loose] == 0).sum() < (out[loose] == 0).sum()
    # the same fragment reaching the band (growth left the whole strip, down to its foot): the fragment fill takes
    # none of it below the top (where rock surrounds the strip's end, the enclosed fill takes points and leaves a
    # few cut off from the rest: a loose fragment)
    strip = np.where(edge, -1, clusters)
    alone = RockSegmenter(fragment_fill_passes=0)._fill_surface(xyz, strip, normals, support, pairs,
                                                                {"ground_noise": noise}, **kw)
    grounded = RockSegmenter()._fill_surface(xyz, strip, normals, support, pairs, {"ground_noise": noise}, **kw)
    assert not np.any((grounded != alone) & edge & (xyz[:, 2] < 0.27))
    assert (grounded[loose] == -1).sum() > 0.8 * loose.sum()
