"""The river_bed preset: wide low boulders whose rims are buried in a rough cobble bed (issue 9's real river bar).

Seed 0 (measured): 10 rocks, four domes 1.0-1.8 m long showing 0.06-0.19 m, 17153 cobbles. The cobble bed is drawn
only where ``bed_cobbles`` is set: every other preset is byte-identical to before it existed (S1 and S2 are pinned
by test_confusers; S3, the presets and the confusers were compared array by array when it was added).
"""

import numpy as np

from rocksight.simulation import PRESETS, preset_spec, simulate_scene


def test_wide_low_domes_with_their_rims_in_the_cobbles():
    scene = simulate_scene("river_bed", seed=0)
    meta = scene.meta["scene"]
    assert meta["bed_cobbles"] > 10_000
    wide = [r for r in meta["rocks"] if r["kind"] == "dome" and r["size"][0] >= 1.0]
    assert len(wide) >= 3
    assert all(0.04 <= r["height_above_ground"] <= 0.3 for r in wide)  # low: 0.04-0.3 m showing
    xy = scene.cloud.xyz[:, :2]
    gravel = scene.semantic == 5
    assert gravel.mean() >= 0.3  # the bed is paved
    seen = [r for r in wide if np.count_nonzero((scene.instance == r["id"]) & (scene.label != 0)) >= 200]
    assert len(seen) >= 3
    for r in seen:
        # cobbles lap onto the footprint: gravel seen within the boulder's mean radius of its centre (20-130 points)
        radius = 0.25 * (r["size"][0] + r["size"][1])
        d = np.hypot(xy[:, 0] - r["center"][0], xy[:, 1] - r["center"][1])
        assert np.count_nonzero(gravel & (d < radius)) >= 15


def test_no_other_preset_draws_a_cobble_bed():
    assert [n for n in PRESETS if preset_spec(n).bed_cobbles != (0.0, 0.0)] == ["river_bed"]
    assert "bed_cobbles" not in simulate_scene("S1", seed=0).meta["scene"]
