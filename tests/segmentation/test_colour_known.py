"""Per-point "colour known" mask (the ``colour_seen`` attribute): unknown colour gives no colour evidence."""

import numpy as np
import pytest

from rocksight.cloud import COLOUR_SEEN, ColoredCloud
from rocksight.evaluation.metrics import segmentation_scores
from rocksight.segmentation import RockSegmenter

from .synthetic import field_scene


@pytest.fixture(scope="module")
def scene():
    cloud, label, _ = field_scene(np.random.default_rng(3), size=3.0, spacing=0.02, n_rocks=3, grass_tufts=4,
                                  trunk=False)
    # a disc of the scene round one rock, its +x half unseen by every camera: grey 128, colour_seen 0
    rock_xy = cloud.xyz[label == 1, :2]
    centre = rock_xy[np.argmin(np.linalg.norm(rock_xy - rock_xy.mean(axis=0), axis=1))]
    near = np.linalg.norm(cloud.xyz[:, :2] - centre, axis=1) < 0.8
    unknown = near & (cloud.xyz[:, 0] > centre[0])
    grey = cloud.rgb.copy()
    grey[unknown] = 128
    return cloud, label, unknown, grey


def test_colour_known_property():
    rgb = np.full((4, 3), 100, np.uint8)
    xyz = np.zeros((4, 3))
    assert ColoredCloud(xyz).colour_known is None
    np.testing.assert_array_equal(ColoredCloud(xyz, rgb).colour_known, [True] * 4)
    seen = np.array([1, 0, 2, 0], np.uint8)
    c = ColoredCloud(xyz, rgb, attributes={COLOUR_SEEN: seen})
    np.testing.assert_array_equal(c.colour_known, [True, False, True, False])
    np.testing.assert_array_equal(c.subset(np.array([1, 2])).colour_known, [False, True])


def test_unknown_half_is_segmented_as_geometry_not_as_grey(scene):
    cloud, label, unknown, grey = scene
    full = RockSegmenter().segment(cloud)
    without = RockSegmenter().segment(ColoredCloud(cloud.xyz, grey, cloud.normals))
    masked = RockSegmenter().segment(ColoredCloud(cloud.xyz, grey, cloud.normals,
                                                  attributes={COLOUR_SEEN: (~unknown).astype(np.uint8)}))
    iou = {name: segmentation_scores(r.label, label).rock_iou
           for name, r in (("full", full), ("without", without), ("masked", masked))}
    fp = {name: int(np.sum((r.label == 1) & (label == 0) & unknown))
          for name, r in (("without", without), ("masked", masked))}
    # the grey half, read as colour, is soil of rock colour: much of it is taken as rock
    assert iou["full"] > 0.95
    assert iou["masked"] > iou["without"] + 0.04, iou  # measured 0.605 -> 0.672 (full colour 0.992)
    assert fp["masked"] < 0.7 * fp["without"], fp
    # the rock points of the unknown half are kept
    assert masked.label[unknown & (label == 1)].mean() > 0.95
    assert any("unknown colour" in w for w in masked.warnings)


def test_all_seen_mask_changes_nothing_and_none_seen_is_the_colourless_path(scene):
    cloud, _, _, grey = scene
    n = len(cloud)
    base = RockSegmenter().segment(cloud)
    seen = RockSegmenter().segment(ColoredCloud(cloud.xyz, cloud.rgb, cloud.normals,
                                                attributes={COLOUR_SEEN: np.ones(n, np.uint8)}))
    np.testing.assert_array_equal(base.cluster, seen.cluster)
    colourless = RockSegmenter().segment(ColoredCloud(cloud.xyz, None, cloud.normals))
    unseen = RockSegmenter().segment(ColoredCloud(cloud.xyz, grey, cloud.normals,
                                                  attributes={COLOUR_SEEN: np.zeros(n, np.uint8)}))
    np.testing.assert_array_equal(colourless.cluster, unseen.cluster)
