"""Classic region growing baseline (PCL semantics + largest segment = ground)."""

import math

import numpy as np

from rocksight.cloud import ColoredCloud
from rocksight.config import BaselineConfig
from rocksight.evaluation.metrics import segmentation_scores
from rocksight.segmentation import RegionGrowingBaseline


def _plane_and_boxes(rng, h=0.02):
    u = np.arange(-2, 2, h)
    x, y = np.meshgrid(u, u)
    ground = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    boxes, keep = [], np.ones(len(ground), bool)
    for cx, cy, s in ((-1.0, -1.0, 0.5), (1.0, 0.5, 0.6), (-0.5, 1.2, 0.4)):
        keep &= ~((np.abs(ground[:, 0] - cx) < s / 2) & (np.abs(ground[:, 1] - cy) < s / 2))
        g = np.arange(-s / 2, s / 2, h) + h / 2
        a, b = np.meshgrid(g, g)
        a, b = a.ravel(), b.ravel()
        top = np.column_stack([cx + a, cy + b, np.full(a.size, s)])
        sides = [np.column_stack([cx + a, np.full(a.size, cy + sgn * s / 2), b + s / 2]) for sgn in (-1, 1)]
        sides += [np.column_stack([np.full(a.size, cx + sgn * s / 2), cy + a, b + s / 2]) for sgn in (-1, 1)]
        boxes.append(np.concatenate([top] + sides))
    xyz = np.concatenate([ground[keep]] + boxes)
    label = np.r_[np.zeros(keep.sum(), np.uint8), np.ones(sum(len(b) for b in boxes), np.uint8)]
    xyz = xyz + rng.normal(0, 0.0005, xyz.shape)
    return ColoredCloud(xyz, np.full((len(xyz), 3), 128, np.uint8)), label


def test_baseline_separates_boxes_from_the_ground():
    cloud, label = _plane_and_boxes(np.random.default_rng(0))
    result = RegionGrowingBaseline(neighbours=15, smoothness_angle=math.radians(10)).segment(cloud)
    s = segmentation_scores(result.label, label)
    assert s.accuracy > 0.95 and s.rock_iou > 0.8  # measured 0.969 / 0.848 (box edges stay unsegmented)
    assert result.thresholds["ground_points"] >= 0.9 * np.sum(label == 0)
    ids = np.unique(result.cluster[result.cluster >= 0])
    np.testing.assert_array_equal(ids, np.arange(len(ids)))
    assert len(ids) >= 3  # box faces are segments of their own


def test_baseline_from_config_edge_cases_and_nan():
    base = RegionGrowingBaseline.from_config(BaselineConfig())
    assert base.smoothness_angle == math.radians(BaselineConfig().smoothness_angle)
    for n in (0, 2):
        r = base.segment(ColoredCloud(np.zeros((n, 3))))
        assert r.label.shape == (n,) and r.label.sum() == 0
    cloud, _ = _plane_and_boxes(np.random.default_rng(1), h=0.04)
    xyz = cloud.xyz.copy()
    xyz[::7] = np.nan
    r = base.segment(ColoredCloud(xyz))
    assert r.label.shape == (len(xyz),) and np.all(r.label[::7] == 0) and np.all(r.cluster[::7] == -1)


def test_curvature_threshold_stops_growth():
    cloud, _ = _plane_and_boxes(np.random.default_rng(2), h=0.04)
    loose = RegionGrowingBaseline(neighbours=15, smoothness_angle=math.radians(10), curvature_threshold=1.0)
    strict = RegionGrowingBaseline(neighbours=15, smoothness_angle=math.radians(10), curvature_threshold=1e-9)
    a, b = loose.segment(cloud), strict.segment(cloud)
    # with no point allowed to continue the growth every segment is a seed plus its neighbours
    assert b.thresholds.get("ground_points", 0) < a.thresholds["ground_points"]
