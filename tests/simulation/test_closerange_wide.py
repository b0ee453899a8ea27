"""Close-range views at the wide ranges (issue 9: views harder than the pose experiment's)."""

import numpy as np
import pytest

from rocksight.simulation.closerange import VIEW_RANGES, simulate_camera_view

UP = np.array([0.0, 0.0, 1.0])
GRAVEL = 5


@pytest.mark.parametrize("kind", ["rgbd", "lidar_rings"])
def test_default_ranges_are_the_unchanged_view(kind):
    # "default" is what a seed gave before the wide ranges existed: the same draws with the same bounds
    a = simulate_camera_view(np.random.default_rng(1), kind=kind)
    b = simulate_camera_view(np.random.default_rng(1), kind=kind, ranges="default")
    np.testing.assert_array_equal(a.cloud.xyz, b.cloud.xyz)
    np.testing.assert_array_equal(a.cloud.rgb, b.cloud.rgb)
    assert a.info["ranges"] == "default" and a.info["n_rock_coloured_stones"] == 0


def test_wide_views_span_their_ranges():
    R = VIEW_RANGES["wide"]
    tilts, sizes, near = [], [], []
    for seed in range(12):
        v = simulate_camera_view(np.random.default_rng(seed), kind="lidar", ranges="wide")
        tilts.append(v.info["tilt_deg"])
        sizes.append(v.info["rock_size_m"])
        centre = v.rock.bounds.mean(axis=0)
        hit = v.rock.ray.intersects_location(np.zeros((1, 3)), (centre / np.linalg.norm(centre))[None, :],
                                             multiple_hits=False)[0]
        near.append(v.info["distance_m"])
        assert np.linalg.norm(hit[0]) == pytest.approx(v.info["distance_m"], abs=0.015)  # the rock's near surface
        # the optical axis's tilt below the horizon, from the pose itself
        assert np.degrees(np.arcsin(-v.T_world_cam[2, 2])) == pytest.approx(v.info["tilt_deg"], abs=1e-6)
    assert R.tilt_deg[0] <= min(tilts) and max(tilts) <= R.tilt_deg[1]
    assert min(tilts) < 35 or max(tilts) > 65  # beyond the default 35-65 deg
    assert R.size[0] <= min(sizes) and max(sizes) <= R.size[1]
    assert R.distance[0] <= min(near) and max(near) <= R.distance[1]
    assert min(near) < 0.6 or max(near) > 0.8


def test_wide_view_has_rock_coloured_stones_that_are_not_rock():
    v = simulate_camera_view(np.random.default_rng(3), kind="rgbd", ranges="wide")
    n = v.info["n_rock_coloured_stones"]
    assert 4 <= n <= 16
    rgb = v.cloud.rgb.astype(float)
    rock = rgb[v.semantic == 1].mean(axis=0)
    soil = rgb[v.semantic == 0].mean(axis=0)
    # the last n * 20 faces of the scene are the stones (class gravel): measured points on them look like the rock
    stone_faces = np.zeros(len(v.face_class), bool)
    stone_faces[-20 * n:] = True
    assert np.all(v.face_class[stone_faces] == GRAVEL)
    hit_face = v.scene.ray.intersects_first(np.zeros((len(v.true_points), 3)),
                                            v.true_points / np.linalg.norm(v.true_points, axis=1, keepdims=True))
    on_stone = stone_faces[hit_face]
    assert on_stone.sum() > 50
    chroma = lambda c: c / c.sum()
    stone = rgb[on_stone].mean(axis=0)
    assert np.linalg.norm(chroma(stone) - chroma(rock)) < np.linalg.norm(chroma(soil) - chroma(rock)) + 0.01


def test_wide_view_casts_shadows_and_rings_are_sixteen():
    v = simulate_camera_view(np.random.default_rng(2), kind="lidar_rings", ranges="wide")
    assert v.info["ring_lidar"]["rings"] == 16
    # low sun, cast shadows and little sky light: far more of the view is darker than the default view's
    # darkest 5 % (the same seed: the same rock and soil colours)
    w = simulate_camera_view(np.random.default_rng(2), kind="rgbd", ranges="wide")
    d = simulate_camera_view(np.random.default_rng(2), kind="rgbd")
    grey = lambda view: view.cloud.rgb.astype(float).mean(axis=1)
    assert np.mean(grey(w) < np.percentile(grey(d), 5)) > 0.15
