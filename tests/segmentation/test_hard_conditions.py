"""Sweeps of the hard simulated conditions: bounds are the measured value minus a margin.

Measured with the default RockSegmenter on seed 0 of each preset (accuracy / rock IoU):
low_sun 0.966 / 0.889, soil_like_rock 0.941 / 0.884, heavy_vegetation 0.947 / 0.832,
noisy (3 cm range noise) 0.893 / 0.645. The classic region-growing baseline scores
0.46-0.72 / 0.06-0.22 on the same scenes.
"""

import numpy as np
import pytest

from rocksight.evaluation.metrics import segmentation_scores
from rocksight.segmentation import RegionGrowingBaseline, RockSegmenter


@pytest.mark.parametrize("preset, min_acc, min_iou", [
    ("low_sun", 0.94, 0.85),
    ("soil_like_rock", 0.92, 0.85),
    ("heavy_vegetation", 0.92, 0.79),
    ("noisy", 0.87, 0.63),
])
def test_hard_condition_bounds(simulated, preset, min_acc, min_iou):
    scene = simulated(preset, 0)
    result = RockSegmenter().segment(scene.cloud)
    s = segmentation_scores(result.label, scene.label)
    assert s.accuracy >= min_acc and s.rock_iou >= min_iou
    # green vegetation is excluded by the colour prior, whatever the light
    veg = scene.semantic == 3
    if veg.sum() > 1000:
        assert np.mean(result.label[veg]) < 0.35


def test_ours_beats_the_baseline_under_low_sun(simulated):
    scene = simulated("low_sun", 0)
    ours = segmentation_scores(RockSegmenter().segment(scene.cloud).label, scene.label)
    base = segmentation_scores(RegionGrowingBaseline().segment(scene.cloud).label, scene.label)
    assert ours.rock_iou > base.rock_iou + 0.3 and ours.accuracy > base.accuracy
