"""The support surface of a close-range view of sloping, gravelly ground (issue 9's close-range misses).

A weighted-mean surface sat under sloping ground at the view's edges and beside the rock: on these views most
of the soil stood above the ground band and grew into the rock's cluster, which the planner then struck. The
surface is now a local plane plus the smoothed departures from it (``segmentation.ground._smooth``).
"""

import numpy as np
import pytest

from rocksight.config import RocksightConfig
from rocksight.segmentation.factory import make_segmenter
from rocksight.simulation.closerange import SOIL, simulate_camera_view


@pytest.mark.parametrize("kind, seed", [("stereo", 3), ("stereo", 4), ("rgbd", 3), ("rgbd", 4)])
def test_sloping_gravelly_ground_stays_out_of_the_rock(kind, seed):
    view = simulate_camera_view(np.random.default_rng(seed), kind=kind, ground="cluttered")
    assert view.info["clutter"]["slope_deg"] > 5.0  # the ground slopes under the rock
    up = np.linalg.inv(view.T_base_cam)[:3, :3] @ np.array([0.0, 0.0, 1.0])  # the arm base's +z, in the camera
    result = make_segmenter(RocksightConfig()).segment(view.cloud, up=up, up_source="hand_eye")
    rock = view.semantic == 1
    soil = view.semantic == SOIL
    labelled = result.label == 1
    assert np.mean(labelled[rock]) > 0.95  # the rock is found whole
    # and the soil round it stays soil: 0.3-16 % of it labelled rock on these views (7.6 and 11.8 deg slopes),
    # against 39-100 % with the weighted-mean surface
    assert np.mean(labelled[soil]) < 0.2


def test_swells_of_soil_under_a_stereo_view_are_not_rock():
    # A block-matching stereo view: its noise is correlated over a ground cell, so the in-cell noise is a tenth of
    # the soil's relief, the ground fit runs under the soil and two of its swells (1-3 cm high, the soil's colour,
    # no steep part) grew into clusters no other criterion rejects. The ground_swell criterion drops them and
    # keeps the rock whole.
    import dataclasses

    view = simulate_camera_view(np.random.default_rng(24), kind="stereo", ground="plain")
    up = np.linalg.inv(view.T_base_cam)[:3, :3] @ np.array([0.0, 0.0, 1.0])
    config = RocksightConfig()
    off = dataclasses.replace(config, segmentation=dataclasses.replace(config.segmentation,
                                                                       swell_min_color_overlap=1.0))
    rock, soil = view.semantic == 1, view.semantic == SOIL
    result = make_segmenter(config).segment(view.cloud, up=up, up_source="hand_eye")
    without = make_segmenter(off).segment(view.cloud, up=up, up_source="hand_eye")
    labelled, before = result.label == 1, without.label == 1
    assert np.mean(labelled[rock]) > 0.99
    assert np.mean(labelled[soil]) < 0.01  # 0.3 % (against 13.7 % without the criterion)
    assert np.mean(before[soil]) > 0.1
    assert [d["reason"] for d in result.decisions].count("ground_swell") >= 1
