"""The ground under a cluster from the view's lower envelope, and the seatable spots measured from it (issue 9).

A judged close-range failure: growth takes the soil and gravel round the rock into its cluster (most of the
view) and the planner strikes the soil. On sloping ground the uphill soil is in the cluster's upper half
along gravity; measured from the ground it is not.
"""

import numpy as np
import pytest

from rocksight.config import RocksightConfig
from rocksight.sampling import SamplingPlanner
from rocksight.sampling.candidates import rank_seatable, support_envelope
from rocksight.simulation.closerange import simulate_camera_view

SLOPE = np.radians(12.0)


def _slope_with_dome(rng, n_soil=40000, n_rock=12000, noise=0.001):
    """World frame (z up): soil on a 12 deg slope rising along +x, a 0.1 m-radius dome (8 cm proud) on it at
    x = -0.2 (downhill), gravel-like bumps of 1 cm. Returns (xyz (N, 3), is_rock (N,), dome top (3,))."""
    soil = np.column_stack([rng.uniform(-0.6, 0.6, n_soil), rng.uniform(-0.6, 0.6, n_soil)])
    z = np.tan(SLOPE) * soil[:, 0] + 0.01 * np.sin(40 * soil[:, 0]) * np.cos(33 * soil[:, 1])
    centre = np.array([-0.2, 0.0])
    soil_ok = np.linalg.norm(soil - centre, axis=1) > 0.1
    soil_xyz = np.column_stack([soil, z])[soil_ok]
    r = 0.1 * np.sqrt(rng.uniform(0, 1, n_rock))
    a = rng.uniform(0, 2 * np.pi, n_rock)
    xy = centre + np.column_stack([r * np.cos(a), r * np.sin(a)])
    base = np.tan(SLOPE) * xy[:, 0]
    rock = np.column_stack([xy, base + 0.08 * np.sqrt(np.clip(1 - (r / 0.1) ** 2, 0, 1))])
    xyz = np.vstack([soil_xyz, rock]) + rng.normal(0, noise, (len(soil_xyz) + n_rock, 3))
    is_rock = np.r_[np.zeros(len(soil_xyz), bool), np.ones(n_rock, bool)]
    return xyz, is_rock, np.array([centre[0], centre[1], np.tan(SLOPE) * centre[0] + 0.08])


def test_envelope_recovers_the_slope_from_a_cluster_that_holds_the_ground():
    xyz, is_rock, top = _slope_with_dome(np.random.default_rng(0))
    up = np.array([0.0, 0.0, 1.0])
    near = np.linalg.norm(xyz[:, :2] - top[:2], axis=1) < 0.35  # the "cluster": the dome and the soil round it
    support = support_envelope(xyz[near], xyz, up)
    assert support is not None
    # the soil's heights above it: within its own 1 cm relief (a lower envelope: the cells' lowest points,
    # under the soil's median by part of that relief); the dome's top 8 cm above it
    h_soil = support.height(xyz[~is_rock])
    assert 0.0 <= np.median(h_soil) < 0.008
    assert np.percentile(np.abs(h_soil), 90) < 0.02
    assert support.height(top[None])[0] == pytest.approx(0.085, abs=0.01)
    # its slope: 12 deg, from the plane's coefficients
    assert np.degrees(np.arctan(np.hypot(*support.coef[1:]))) == pytest.approx(12.0, abs=1.0)


def test_seatable_spots_from_the_ground_lie_on_the_rock_not_the_uphill_soil():
    xyz, is_rock, top = _slope_with_dome(np.random.default_rng(1))
    up = np.array([0.0, 0.0, 1.0])
    # a cluster grown over the soil: the dome and 45 cm of soil round it, uphill soil higher than the dome's top
    member = np.linalg.norm(xyz[:, :2] - top[:2], axis=1) < 0.55
    pts = xyz[member]
    assert (pts @ up).max() > top[2] + 0.02
    viewpoint = np.array([-0.9, 0.0, 0.6])  # a camera downhill, looking at the slope
    kw = dict(radius=0.03, spacing=0.03, max_candidates=10, up=up, viewpoint=viewpoint)
    on_rock = is_rock[member]
    gravity = rank_seatable(pts, **kw)
    ground = rank_seatable(pts, **kw, support=support_envelope(pts, xyz, up))
    assert len(ground.index) > 0
    assert np.mean(on_rock[ground.index]) == 1.0
    assert np.mean(on_rock[gravity.index]) < 1.0  # along gravity, uphill soil is in the "upper half" too


@pytest.fixture(scope="module")
def cluttered_view():
    return simulate_camera_view(np.random.default_rng(2), kind="rgbd", ground="cluttered")


def test_cluttered_ground_keeps_the_plain_views_rock_and_pose():
    plain = simulate_camera_view(np.random.default_rng(5), kind="rgbd", size=0.25)
    clut = simulate_camera_view(np.random.default_rng(5), kind="rgbd", size=0.25, ground="cluttered")
    # the same rock seen from the same pose relative to it (the deeper sink moves rock and camera together)
    assert np.allclose(plain.T_world_cam[:3, :3], clut.T_world_cam[:3, :3], atol=1e-12)
    assert np.allclose(plain.rock.vertices, clut.rock.vertices, atol=1e-9)
    c = clut.info["clutter"]
    assert plain.info["clutter"] is None and 0 <= c["slope_deg"] <= 12 and 0.1 <= c["sink"] <= 0.5
    assert clut.info["n_pebbles"] - plain.info["n_pebbles"] == c["n_gravel"]
    # more gravel in view
    assert np.mean(clut.semantic == 5) > np.mean(plain.semantic == 5)


def test_planner_strikes_the_rock_when_the_whole_view_is_one_cluster(cluttered_view):
    """The worst segmentation: every point in one cluster (soil, gravel, rock). Measured from the ground
    the planner strikes the rock; along gravity (the old rule) it strikes the uphill soil."""
    view = cluttered_view
    ids = np.zeros(len(view.cloud), dtype=int)
    landed = {}
    for flag in (True, False):
        cfg = RocksightConfig()
        cfg.sampling.upper_from_ground = flag
        plan = SamplingPlanner.from_config(cfg).plan(view.cloud, ids, T_base_cam=view.T_base_cam)
        assert plan.status == "ok"
        truth, on_rock = view.truth_along_ray(plan.point_cam)
        landed[flag] = on_rock
        if flag:
            assert np.linalg.norm(plan.point_cam - truth) < 0.005
    assert landed == {True: True, False: False}
