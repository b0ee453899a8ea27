"""The support surface passes under a wide low smooth top on a rough bed (ground._pass_under_smooth_tops).

Made-up surfaces: a cobble bed (caps 3 cm high, 6 cm across, on a jittered 10 cm grid) with a water-worn dome
1.6 m across rising 0.15 m out of it, its rim buried in the cobbles; and a smooth swell of the same size on a
smooth bed. Then the river_bed preset (wide low boulders on a cobble bed), seed 1, with ground truth.
"""

import numpy as np
from scipy.spatial import cKDTree

from rocksight.evaluation.metrics import segmentation_scores
from rocksight.segmentation import RockSegmenter
from rocksight.segmentation.ground import ground_model

UP = np.array([0.0, 0.0, 1.0])


def _scene(rough_bed: bool, seed: int = 0):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-3.0, 3.0, size=(90_000, 2))  # 2500 points per m^2, 25 per 10 cm cell
    bed = np.zeros(len(xy))
    if rough_bed:
        g = np.arange(-3.0, 3.01, 0.1)
        centres = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2) + rng.uniform(-0.03, 0.03, (len(g) ** 2, 2))
        d, _ = cKDTree(centres).query(xy)
        bed = 0.03 * np.sqrt(np.clip(1.0 - (d / 0.06) ** 2, 0.0, None))
    r = np.hypot(xy[:, 0], xy[:, 1])
    top = 0.15 * (1.0 - (r / 0.8) ** 2)  # a paraboloid cap: 1.6 m across, 0.15 m high, rising gently
    z = np.maximum(bed, top) + rng.normal(0.0, 0.002, len(xy))
    xyz = np.column_stack([xy, z])
    return xyz, np.tile(UP, (len(xyz), 1)), r


def test_a_wide_low_smooth_top_on_a_cobble_bed_is_not_ground():
    xyz, normals, r = _scene(rough_bed=True)
    top, far = r < 0.5, r > 1.5
    before = ground_model(xyz, normals, cell=0.1, window=0.1, up=UP, smooth_top_ratio=0.0).height
    model = ground_model(xyz, normals, cell=0.1, window=0.1, up=UP)
    after = model.height
    assert model.smooth_top[top].mean() > 0.9 and not model.smooth_top[far].any()
    assert np.median(before[top]) < 0.04  # the surface rides over the gently rising top (0.09-0.15 m high)
    assert np.median(after[top]) > 0.08  # it passes under it: the top stands out of the band
    assert abs(np.median(after[far])) < 0.01  # the cobble bed stays on the surface
    assert abs(np.median(after[far]) - np.median(before[far])) < 0.003


def test_a_smooth_swell_on_a_smooth_bed_stays_ground():
    xyz, normals, _ = _scene(rough_bed=False)
    before = ground_model(xyz, normals, cell=0.1, window=0.1, up=UP, smooth_top_ratio=0.0).height
    model = ground_model(xyz, normals, cell=0.1, window=0.1, up=UP)
    assert model.smooth_top is None
    np.testing.assert_array_equal(model.height, before)  # nothing on it twice as smooth as the bed: no change


def test_wide_low_boulders_on_a_cobble_bed_are_found(simulated):
    """river_bed seed 1 (measured: rock IoU 0.634 without the criterion, 0.793 with it; of its four boulders
    1.2-1.8 m across, one lost whole without it, three of four kept with it at >= 93 % of their points)."""
    scene = simulated("river_bed", 1)
    label = np.asarray(RockSegmenter().segment(scene.cloud, up=UP, up_source="cloud_frame").label) != 0
    assert segmentation_scores(label.astype(np.uint8), scene.label).rock_iou >= 0.75
    kept = 0
    for rock in scene.meta["scene"]["rocks"]:
        on = (scene.instance == rock["id"]) & (scene.label != 0)
        if on.sum() >= 60 and np.ptp(scene.cloud.xyz[on, :2], axis=0).max() >= 1.0:
            kept += label[on].mean() >= 0.8
    assert kept >= 3
    assert label[scene.semantic == 5].mean() <= 0.01  # the cobbles and cobble bars
