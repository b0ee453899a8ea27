"""Foot recovery (the accepted rocks' lowest part, inside the support band), with and without colour."""

import numpy as np

from rocksight.cloud import ColoredCloud
from rocksight.segmentation.multimodal import RockSegmenter


def test_feet_grow_through_passing_pairs_within_the_hop_limit_with_or_without_colour():
    # a chain: 2 rock points, 3 tilted foot points and 24 flat ground points in the support band above the
    # ground's median, then one below it
    n = 30
    pairs = np.c_[np.arange(n - 1), np.arange(1, n)]
    clusters = np.full(n, -1, dtype=np.int32)
    clusters[:2] = 0
    support = np.r_[False, False, np.ones(n - 2, dtype=bool)]
    height = np.r_[0.3, 0.2, np.full(n - 3, 0.01), -0.01]
    passing = np.ones(n - 1, dtype=bool)
    grey = np.full((n, 3), 1.0 / 3.0)
    th = {"up": [0.0, 0.0, 1.0]}
    tilt = np.radians(np.r_[60.0, 50.0, 45.0, 35.0, 30.0, np.linspace(0.0, 5.0, n - 5)])
    normals = np.c_[np.sin(tilt), np.zeros(n), np.cos(tilt)]

    def feet(hops, color, keep=passing, nrm=normals):
        seg = RockSegmenter(foot_hops=hops)
        out = seg._recover_feet(clusters, pairs, keep, color, height, support, dict(th), normals=nrm)
        return np.flatnonzero(out == 0).tolist()

    assert feet(3, grey) == [0, 1, 2, 3, 4]  # three hops, colour and (2.12-2.14)
    assert feet(40, grey) == list(range(n - 1))  # ... into flat ground of rock colour too, not below its median
    # no colour: only band points tilted beyond 90 % of the band's normals, so the foot stops at the ground
    assert feet(40, None) == [0, 1, 2, 3, 4]
    cut = passing.copy()
    cut[2] = False  # the normals turn faster than eps_theta between points 2 and 3: the foot ends there
    assert feet(40, None, keep=cut) == [0, 1, 2]
    assert feet(40, None, nrm=None) == [0, 1]  # no normals, no colour: nothing to tell a foot by


def _boulder_on_rough_ground(rng):
    """A 0.8 m boulder on ground with 1.5 cm of relief and 1.5 cm of noise (a support band ~4 cm thick); no colour."""
    xy = rng.uniform(-1.5, 1.5, (60000, 2))
    z = 0.015 * np.sin(7 * xy[:, 0]) * np.cos(5 * xy[:, 1]) + rng.normal(0, 0.015, len(xy))
    r = np.linalg.norm(xy, axis=1)
    rock = r < 0.4
    z[rock] += 0.35 * np.sqrt(1 - (r[rock] / 0.4) ** 2)
    return np.column_stack([xy, z]), rock


def test_a_colourless_boulder_keeps_its_foot():
    rng = np.random.default_rng(5)
    xyz, rock = _boulder_on_rough_ground(rng)
    cloud = ColoredCloud(xyz=xyz)
    with_feet = np.asarray(RockSegmenter().segment(cloud, up=(0, 0, 1)).label) != 0
    without = np.asarray(RockSegmenter(foot_hops=0).segment(cloud, up=(0, 0, 1)).label) != 0
    low = rock & (xyz[:, 2] < 0.08)  # the boulder's lowest 8 cm, where the support band holds it
    assert np.mean(with_feet[low]) > np.mean(without[low]) + 0.15  # 0.64 -> 0.88
    # the leak into the ground is bounded by the hops: a few points next to the rim, none 0.3 m from it
    far = np.linalg.norm(xyz[:, :2], axis=1) > 0.7
    assert not with_feet[far].any()
    assert np.sum(with_feet & ~rock) < 0.05 * rock.sum()
    assert np.mean(with_feet[rock]) > 0.95


def test_the_foot_goes_on_below_the_ground_median_only_where_it_is_steeper_than_the_ground():
    # a chain: a rock point, then band points below the ground's median tilted 60 and 50 deg (the flank under
    # the burial line), one tilted 30 deg (ground blurred by the rock's face: beyond the band's 90th percentile
    # but under foot_min_tilt), then level ground below the median
    n = 30
    pairs = np.c_[np.arange(n - 1), np.arange(1, n)]
    clusters = np.full(n, -1, dtype=np.int32)
    clusters[0] = 0
    support = np.r_[False, np.ones(n - 1, dtype=bool)]
    height = np.r_[0.2, -0.01, -0.02, np.full(n - 3, -0.01)]
    height[-1] = -0.2  # far under the band's lower edge
    grey = np.full((n, 3), 1.0 / 3.0)
    th = {"up": [0.0, 0.0, 1.0], "ground_noise": 0.015}
    tilt = np.radians(np.r_[70.0, 60.0, 50.0, 30.0, np.linspace(0.0, 5.0, n - 4)])
    normals = np.c_[np.sin(tilt), np.zeros(n), np.cos(tilt)]

    def feet(hops, chain_tilt=normals, heights=height, color=grey, **kw):
        seg = RockSegmenter(foot_hops=hops, **kw)
        out = seg._recover_feet(clusters, pairs, np.ones(n - 1, bool), color, heights, support, dict(th),
                                normals=chain_tilt)
        return np.flatnonzero(out == 0).tolist()

    assert feet(3) == [0, 1, 2]  # the two steep points; the 30 deg one is under foot_min_tilt (40 deg)
    assert feet(3, foot_min_tilt=0.0) == [0]  # off: nothing below the ground's median, as before
    assert feet(3, foot_min_tilt=np.radians(25.0)) == [0, 1, 2, 3]
    assert feet(3, color=None) == [0, 1, 2]  # colourless: the same flank points (tilted beyond the band's too)
    assert feet(3, color=None, foot_min_tilt=0.0) == [0]
    steep = np.c_[np.ones(n), np.zeros(n), np.zeros(n)]  # every normal horizontal: none beyond the band's own
    assert feet(40, chain_tilt=steep) == [0]
    deep = height.copy()
    deep[2] = -0.05  # under the band's lower edge (2.5 x 1.5 cm): the foot stops above it
    assert feet(3, heights=deep) == [0, 1]


def test_a_buried_boulder_of_its_soils_colour_keeps_its_foot_under_the_burial_line():
    # a sphere of 0.45 m sunk 0.15 m past its equator into rough ground (1.5 cm relief, 1.5 cm noise): its flank
    # meets the ground at 70 deg and goes on under it; rock and soil of one colour, so only the geometry tells
    rng = np.random.default_rng(5)
    xy = rng.uniform(-1.5, 1.5, (60000, 2))
    ground = 0.015 * np.sin(7 * xy[:, 0]) * np.cos(5 * xy[:, 1])
    top = -0.15 + np.sqrt(np.clip(0.45**2 - np.sum(xy**2, axis=1), 0, None))
    rock = top > ground
    xyz = np.column_stack([xy, np.where(rock, top, ground) + rng.normal(0, 0.015, len(xy))])
    rgb = np.clip(120.0 + rng.normal(0, 3, (len(xy), 3)), 0, 255)
    cloud = ColoredCloud(xyz=xyz, rgb=rgb)
    new = np.asarray(RockSegmenter().segment(cloud, up=(0, 0, 1)).label) != 0
    old = np.asarray(RockSegmenter(foot_min_tilt=0.0).segment(cloud, up=(0, 0, 1)).label) != 0
    low = rock & (xyz[:, 2] < 0.03)  # the flank's lowest 3 cm, about the ground band's upper half and below
    assert np.mean(new[low]) > np.mean(old[low]) + 0.1  # 0.74 -> 0.87
    # the ground at the contact: a few dozen points more (1.1 % of the rock), none far from it
    assert np.sum(new & ~rock) <= np.sum(old & ~rock) + 0.02 * rock.sum()
    assert not new[np.linalg.norm(xy, axis=1) > 0.7].any()
