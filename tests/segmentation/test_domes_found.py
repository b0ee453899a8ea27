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


def test_leaning_split_stumps_grown_into_litter_are_not_kept():
    """The forest with its stumps as a field team meets them (leaning, split, flared, litter round the foot),
    seed 5: the three stumps it sees well (0.38-0.82 m across, one broken with 0.15 m of litter round it) are told
    as wood by the standing-round test on the circle most of their side lies on (0 % of the stumps' points labelled
    rock, rock IoU 0.777); with the circle through all of the side the broken one was kept (25.9 %, IoU 0.729)."""
    from rocksight.simulation import preset_spec, simulate_scene

    spec = preset_spec("forest").replace(name="forest_field_stumps", stump_tilt_deg=(0.0, 20.0),
                                         stump_collar=(0.0, 0.2), stump_split=0.3, stump_flare_gain=(1.0, 1.6))
    scene = simulate_scene(spec, seed=5)
    label = np.asarray(RockSegmenter().segment(scene.cloud).label) != 0
    stumps = scene.meta["scene"]["stumps"]
    assert len(stumps) == 5  # two of them seen by a few dozen points or none
    xy = scene.cloud.xyz[:, :2]
    on_stump = np.zeros(len(label), bool)
    for s in stumps:
        near = np.hypot(xy[:, 0] - s["x"], xy[:, 1] - s["y"]) < s["radius"] * (1 + s["flare"]) + 0.15
        on_stump |= near & (scene.semantic == 4)
    assert on_stump.sum() > 1500
    assert label[on_stump].mean() <= 0.1
