"""The domes preset (low rounded boulders sunk past their equator among gravel piles and soil mounds): the
bounds are today's measured values minus a margin, so a heap criterion that drops more domes, or a change that
keeps domes by keeping the mounds, fails here.

Measured with the default RockSegmenter on seed 0: dome point recall 0.800, rock IoU 0.785, soil labelled rock
1.3 %; seed 3: 0.936 / 0.919 / 1.8 %. Of 42 domes (>= 60 points) on seeds 0-3, 8 are dropped whole by the heap
criterion and 11 are never grown into a cluster.
"""

import numpy as np

from rocksight.evaluation.metrics import segmentation_scores
from rocksight.segmentation import RockSegmenter


def test_sunk_domes_are_found_and_the_mounds_round_them_are_not(simulated):
    scene = simulated("domes", 0)
    label = np.asarray(RockSegmenter().segment(scene.cloud).label) != 0
    domes = [r["id"] for r in scene.meta["scene"]["rocks"] if r["kind"] == "dome"]
    on_dome = np.isin(scene.instance, domes)
    assert on_dome.sum() > 5000
    assert label[on_dome].mean() >= 0.75
    assert segmentation_scores(label.astype(np.uint8), scene.label).rock_iou >= 0.75
    assert label[scene.semantic == 0].mean() <= 0.03  # soil, the mounds included
