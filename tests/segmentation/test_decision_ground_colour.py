"""A heap has its ground's colour (``heap_max_color_overlap``): the table's ``ground_color_overlap`` on made-up
clusters, the criterion on the table, and a low rounded body on flat ground segmented whole: kept as rock where
its colour is not the ground's, dropped as a heap where it is (a soil mound, a heap of the bed's own gravel)."""

import numpy as np
import pytest

from rocksight.cloud import ColoredCloud
from rocksight.geometry.features import chromaticity
from rocksight.segmentation.decision import (DecisionThresholds, cluster_table, failing, ground_annulus,
                                             ground_color_overlap)
from rocksight.segmentation.multimodal import RockSegmenter

UP = np.array([0.0, 0.0, 1.0])
GREY, BROWN = (128.0, 122.0, 115.0), (150.0, 100.0, 60.0)


def _cone_scene(rng, body_rgb, ground_rgb, *, spacing=0.012, size=3.0, height=0.15, slope_deg=33.0):
    """Flat noisy ground of ``ground_rgb`` with a cone at its angle of repose (``height``, ``slope_deg``) of
    ``body_rgb`` at the origin, sampled uniformly in plan at ``spacing``; (xyz, rgb, is_body)."""
    n = int(size * size / spacing**2)
    xy = rng.uniform(-size / 2, size / 2, (n, 2))
    rho = np.linalg.norm(xy, axis=1)
    base = height / np.tan(np.radians(slope_deg))
    body = rho < base
    z = np.where(body, height - rho * np.tan(np.radians(slope_deg)), 0.0) + rng.normal(0, 0.002, len(xy))
    rgb = np.where(body[:, None], body_rgb, ground_rgb) + rng.normal(0, 3.0, (len(xy), 3))
    return np.column_stack([xy, z]), np.clip(rgb, 0, 255).astype(np.uint8), body


def test_the_ground_annulus_and_the_colour_overlap():
    rng = np.random.default_rng(5)
    for body_rgb, ground_rgb, expect in ((GREY, BROWN, "apart"), (GREY, GREY, "alike")):
        xyz, rgb, body = _cone_scene(rng, body_rgb, ground_rgb)
        clusters = np.where(body, 0, -1)
        support = ~body
        idx, owner = ground_annulus(xyz[:, :2], clusters, 1, support, 0.05)
        centre = xyz[body, :2].mean(axis=0)
        dist = np.linalg.norm(xyz[:, :2] - centre, axis=1)
        r90 = np.percentile(dist[body], 90, method="lower")
        expected = np.flatnonzero(support & (dist >= 1.5 * r90) & (dist <= 3.0 * r90))
        np.testing.assert_array_equal(idx, expected)  # the support points 1.5-3 footprint radii from its centre
        assert (owner == 0).all() and len(idx) > 1000
        bc = ground_color_overlap(clusters, 1, plane=xyz[:, :2], color=chromaticity(rgb.astype(float)),
                                  support=support, min_radius=0.05)[0]
        assert (bc < 0.1) if expect == "apart" else (bc > 0.9)
        # brightness alone is no other colour (chromaticity is shading-free): a dark grey body on light grey ground
        if expect == "alike":
            dark = np.where(body[:, None], 0.5 * rgb, rgb).astype(float)
            shade = ground_color_overlap(clusters, 1, plane=xyz[:, :2], color=chromaticity(dark), support=support,
                                         min_radius=0.05)[0]
            assert shade > 0.9
        # unknown without colour or without a support band
        assert np.isnan(ground_color_overlap(clusters, 1, plane=xyz[:, :2], color=None, support=support,
                                             min_radius=0.05)[0])
        assert np.isnan(ground_color_overlap(clusters, 1, plane=xyz[:, :2], color=chromaticity(rgb.astype(float)),
                                             support=None, min_radius=0.05)[0])


def test_the_heap_test_passes_a_body_of_another_colour_than_its_ground():
    t = DecisionThresholds(min_protrusion=0.03, max_base_height=0.5, turn_limit_deg=20.0, ground_turn_deg=3.0,
                           max_cylinder_axial=0.08, min_cylinder_roundness=0.3, max_trunk_axis_angle=25.0,
                           min_trunk_slenderness=2.0, min_log_slenderness=3.5, min_steep_fraction=0.12,
                           heap_min_slope=15.0, heap_max_base_ratio=0.5, heap_max_color_overlap=0.5)
    rng = np.random.default_rng(6)
    xyz, rgb, body = _cone_scene(rng, GREY, BROWN)
    clusters = np.where(body, 0, -1)
    normals = np.tile(UP, (len(xyz), 1))
    s = np.radians(33.0)
    phi = np.arctan2(xyz[:, 1], xyz[:, 0])
    normals[body] = np.column_stack([np.sin(s) * np.cos(phi[body]), np.sin(s) * np.sin(phi[body]),
                                     np.full(body.sum(), np.cos(s))])
    table = cluster_table(clusters, xyz=xyz, height=xyz[:, 2], normals=normals, up=UP, plane=xyz[:, :2],
                          pairs=np.zeros((0, 2), np.int64), color=chromaticity(rgb.astype(float)), weights=None,
                          spacing=0.012, steep_angle=np.radians(50.0), support=~body, min_radius=0.05)
    assert table["ground_color_overlap"][0] < 0.1
    assert not failing(table, t)["heap"][0]  # a cone of another colour than its ground: not that ground's heap
    off = DecisionThresholds(**{**t.as_dict(), "heap_max_color_overlap": 0.0})
    assert failing(table, off)["heap"][0]  # the shape alone says heap
    for value, heap in ((0.6, True), (np.nan, True), (0.45, False)):
        table["ground_color_overlap"][0] = value
        assert failing(table, t)["heap"][0] == heap


@pytest.mark.parametrize("ground_rgb, overlap, rock", [(BROWN, 0.5, True), (GREY, 0.5, False), (BROWN, 0.0, False)])
def test_a_low_rounded_body_is_rock_unless_it_has_its_grounds_colour(ground_rgb, overlap, rock):
    """The same grey cone, 0.15 m high at 33 deg (no flank steeper than loose material stands, straight flanks):
    on brown soil it is a rock; on ground of its own grey it is that ground's heap (and so it is on brown soil
    with the colour test off: the shape alone cannot tell)."""
    xyz, rgb, body = _cone_scene(np.random.default_rng(7), GREY, ground_rgb)
    seg = RockSegmenter(heap_max_color_overlap=overlap)
    r = seg.segment(ColoredCloud(xyz, rgb), up=UP)
    found = (r.label == 1) & body
    assert (r.label[~body] == 1).mean() < 0.01
    if rock:
        assert found.sum() > 0.8 * body.sum()
    else:
        assert found.sum() < 0.05 * body.sum()
        assert any(row["reason"] == "heap" for row in r.decisions)

