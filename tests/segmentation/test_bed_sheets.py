"""A bed of gravel or soil grown together with the rock resting in it leaves the rock's cluster (issue 9's last
close-range misses: ``split_loose_sheets``'s sheet lying on the ground), while a rock's own surface stays."""

import dataclasses

import numpy as np
import pytest

from rocksight.config import RocksightConfig
from rocksight.geometry.features import covariance_features
from rocksight.geometry.neighbors import radius_graph
from rocksight.segmentation.decision import split_loose_sheets
from rocksight.segmentation.factory import make_segmenter
from rocksight.simulation.closerange import SOIL, simulate_camera_view

UP = np.array([0.0, 0.0, 1.0])


def _split(xyz, clusters, *, ratio=0.5, radius=0.03):
    graph = radius_graph(xyz, radius)
    normals = covariance_features(xyz, radius, graph=graph).normals
    return split_loose_sheets(clusters, xyz=xyz, up=UP, plane=xyz[:, :2], slope_band=(25.0, 42.0), min_width=1.0,
                              min_body_points=100.0, height=xyz[:, 2], low_sheet_ratio=ratio, normals=normals,
                              pairs=graph.pairs)


def _bed_with_rock(seed, spacing=0.01):
    """(xyz, is_rock): a 0.8 m square bed of 1-3 cm grains 1.5 cm above the ground (height = z) and a rounded rock
    0.4 m across standing 0.15 m out of it, both one cluster."""
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.arange(-0.4, 0.4, spacing), np.arange(-0.4, 0.4, spacing))
    x, y = x.ravel() + rng.uniform(-0.3, 0.3, x.size) * spacing, y.ravel() + rng.uniform(-0.3, 0.3, x.size) * spacing
    grains = 0.008 * np.sin(2 * np.pi * x / 0.05) * np.cos(2 * np.pi * y / 0.06)
    bed = np.column_stack([x, y, 0.015 + grains + 0.001 * rng.standard_normal(x.size)])
    r = np.hypot(x, y)
    cap = r < 0.2
    top = 0.015 + 0.135 * np.sqrt(np.clip(1.0 - (r / 0.2) ** 2, 0.0, 1.0))  # an ellipsoid's top, 0.15 m high
    rock = np.column_stack([x, y, top])[cap]
    xyz = np.vstack([bed[~cap], rock])
    return xyz, np.r_[np.zeros(int((~cap).sum()), bool), np.ones(len(rock), bool)]


@pytest.mark.parametrize("seed", [0, 1])
def test_a_flat_bed_leaves_the_rock_resting_in_it(seed):
    xyz, is_rock = _bed_with_rock(seed)
    out, n = _split(xyz, np.zeros(len(xyz), np.int64))
    assert n == 1
    assert np.mean(out[is_rock] == 0) > 0.9  # the rock stays, but for its foot within the bed's scatter
    assert np.mean(out[~is_rock] == -1) > 0.95  # the bed has left
    # without the sheet lying on the ground the slope band (an angle of repose) takes no flat bed
    old, n_old = _split(xyz, np.zeros(len(xyz), np.int64), ratio=0.0)
    assert n_old == 0 and (old == 0).all()


def test_a_rounded_rock_with_something_on_it_is_no_bed():
    # a dome 2 m across and 0.3 m high (its own surface curves away from its inside: convex) with a pole 0.6 m tall
    # standing on it: the dome is low against the pole, yet no loose sheet
    rng = np.random.default_rng(3)
    x, y = np.meshgrid(np.arange(-1.0, 1.0, 0.02), np.arange(-1.0, 1.0, 0.02))
    x, y = x.ravel(), y.ravel()
    r = np.hypot(x, y)
    dome = np.column_stack([x, y, 0.3 * np.clip(1.0 - (r / 1.0) ** 2, 0.0, None) + 0.001 * rng.standard_normal(x.size)])
    dome = dome[r < 1.0]
    t = rng.uniform(0, 2 * np.pi, 3000)
    h = rng.uniform(0.3, 0.9, 3000)
    pole = np.column_stack([0.03 * np.cos(t), 0.03 * np.sin(t), h])
    xyz = np.vstack([dome, pole])
    clusters = np.zeros(len(xyz), np.int64)
    out, n = _split(xyz, clusters, radius=0.06)
    assert n == 0 and (out == 0).all()


@pytest.mark.parametrize("seed", [11, 12])
def test_a_rock_in_a_stereo_gravel_bed_is_found_without_its_bed(seed):
    # two of our close-range stereo views of a rock in a gravel bed on sloping ground: block matching smooths the
    # bed into one coherent surface standing 1-3 cm above the ground band, and growth joined it to the rock (one
    # cluster of 64-73k points, 4.4k of them rock, planned on as a flat slab)
    view = simulate_camera_view(np.random.default_rng(seed), kind="stereo", ground="cluttered")
    up = np.linalg.inv(view.T_base_cam)[:3, :3] @ UP  # the arm base's +z, in the camera
    rock = view.semantic == 1
    results = {}
    for ratio in (0.5, 0.0):
        config = RocksightConfig()
        # (without the split, the ground_swell test is off too: the merged cluster, 94 % bed of the ground's
        # colour, would go as a swell of the ground, and the rock with it)
        config = dataclasses.replace(config, segmentation=dataclasses.replace(
            config.segmentation, loose_sheet_low_ratio=ratio, swell_min_color_overlap=0.9 if ratio else 1.0))
        results[ratio] = make_segmenter(config).segment(view.cloud, up=up, up_source="hand_eye").label == 1
    found = results[0.5]
    assert np.mean(found[rock]) > 0.95
    precision = np.mean(rock[found])
    assert precision > 0.4  # 0.43 and 0.85 on these two views
    assert np.mean(rock[results[0.0]]) < 0.1  # the bed kept with the rock: 6 % of the cluster is rock


@pytest.mark.parametrize("seed, ground, ranges", [(11, "plain", "wide"), (34, "cluttered", "default")])
def test_a_soil_bed_of_clods_leaves_the_rock_in_a_stereo_view(seed, ground, ranges):
    # a stereo view whose soil stands above the ground band as clods: the bed grown together with the rock is
    # convex at the pair scale (all of it above the band is clod tops), so the curvature part of the low-sheet
    # test kept it (two thirds of the soil labelled rock); it has its ground's colour, and leaves
    view = simulate_camera_view(np.random.default_rng(seed), kind="stereo", ground=ground, ranges=ranges)
    up = np.linalg.inv(view.T_base_cam)[:3, :3] @ UP
    rock, soil = view.semantic == 1, view.semantic == SOIL
    config = RocksightConfig()
    off = dataclasses.replace(config, segmentation=dataclasses.replace(config.segmentation,
                                                                       loose_sheet_color_overlap=1.0))
    found = make_segmenter(config).segment(view.cloud, up=up, up_source="hand_eye").label == 1
    before = make_segmenter(off).segment(view.cloud, up=up, up_source="hand_eye").label == 1
    assert np.mean(found[rock]) > 0.99
    assert np.mean(found[soil]) < 0.05  # 2.9 and 1.6 %
    assert np.mean(before[soil]) > 0.5  # 66 and 69 % with the curvature alone
