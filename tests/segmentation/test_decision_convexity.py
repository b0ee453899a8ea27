"""The heap seen whole has straight flanks (``heap_max_steepening``): the table's lower-flank and crown slopes on
made-up clusters (a rounded cap, a cone at its angle of repose), the criterion on them, and a close-range LiDAR view
whose rounded rock the heap test dropped whole before (no_rock) now struck."""

import numpy as np
import pytest

from rocksight.segmentation.decision import DecisionThresholds, cluster_table, failing

UP = np.array([0.0, 0.0, 1.0])
T = DecisionThresholds(min_protrusion=0.03, max_base_height=0.5, turn_limit_deg=20.0, ground_turn_deg=3.0,
                       max_cylinder_axial=0.08, min_cylinder_roundness=0.3, max_trunk_axis_angle=25.0,
                       min_trunk_slenderness=2.0, min_log_slenderness=3.5, min_steep_fraction=0.12,
                       heap_min_slope=15.0, heap_max_base_ratio=0.5)


def cap_and_cone(rng, n=6000):
    """A sphere of radius 0.3 m cut where its slope reaches 48 deg (uniform by area: uniform in z), and a cone
    0.15 m high at 33 deg (a gravel heap at its angle of repose), with their exact normals."""
    z = rng.uniform(0.3 * np.cos(np.radians(48.0)), 0.3, n)
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    r = np.sqrt(0.09 - z**2)
    cap_n = np.column_stack([r * np.cos(phi), r * np.sin(phi), z]) / 0.3
    cap = 0.3 * cap_n - [0.0, 0.0, 0.3 * np.cos(np.radians(48.0))]
    slope = np.radians(33.0)
    base = 0.15 / np.tan(slope)
    rho = base * np.sqrt(rng.uniform(0.0, 1.0, n))  # uniform by area over the cone's footprint
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    cone = np.column_stack([rho * np.cos(phi) + 2.0, rho * np.sin(phi), 0.15 - rho * np.tan(slope)])
    cone_n = np.column_stack([np.sin(slope) * np.cos(phi), np.sin(slope) * np.sin(phi), np.full(n, np.cos(slope))])
    return np.vstack([cap, cone]), np.vstack([cap_n, cone_n]), np.r_[np.zeros(n, int), np.ones(n, int)]


def test_a_rounded_cap_steepens_down_its_flank_and_a_cone_does_not():
    xyz, normals, clusters = cap_and_cone(np.random.default_rng(3))
    t = cluster_table(clusters, xyz=xyz, height=xyz[:, 2], normals=normals, up=UP, plane=xyz[:, :2],
                      pairs=np.zeros((0, 2), np.int64), color=None, weights=None, spacing=0.01,
                      steep_angle=np.radians(50.0))
    # the cap: uniform in z between 0.2 and 0.3 m; 20-40 % of its height span at z/R 0.74-0.80 (slopes 37-42 deg),
    # its top 40 % at 0.87-0.99 (0-30 deg, median ~22); the cone's slope is 33 deg at every height
    assert t["slope_flank_deg"][0] == pytest.approx(39.5, abs=1.0)
    assert t["slope_crown_deg"][0] == pytest.approx(22.5, abs=1.5)
    assert t["slope_flank_deg"][1] == pytest.approx(33.0, abs=1e-6)
    assert t["slope_crown_deg"][1] == pytest.approx(33.0, abs=1e-6)
    # neither has a normal beyond 50 deg and both are mostly flank: the heap test without the convexity drops both
    assert t["steep_share"].tolist() == [0.0, 0.0] and (t["slope_median_deg"] >= 15.0).all()
    off = DecisionThresholds(**{**T.as_dict(), "heap_max_steepening": 0.0})
    assert failing(t, off)["heap"].tolist() == [True, True]
    # at a limit under the cap's 17 deg of steepening it is a convex body, not loose material; the cone still is
    on = DecisionThresholds(**{**T.as_dict(), "heap_max_steepening": 12.0})
    assert failing(t, on)["heap"].tolist() == [False, True]


def test_unmeasured_bands_never_keep_a_heap():
    """A cluster with no points in a band (NaN slope there) is judged as before: the convexity cannot rescue it."""
    xyz, normals, clusters = cap_and_cone(np.random.default_rng(4), n=400)
    t = cluster_table(clusters, xyz=xyz, height=xyz[:, 2], normals=normals, up=UP, plane=xyz[:, :2],
                      pairs=np.zeros((0, 2), np.int64), color=None, weights=None, spacing=0.01,
                      steep_angle=np.radians(50.0))
    t["slope_flank_deg"][:] = np.nan
    on = DecisionThresholds(**{**T.as_dict(), "heap_max_steepening": 12.0})
    assert failing(t, on)["heap"].tolist() == [True, True]


@pytest.mark.parametrize("kind,seed", [("lidar", 2), ("lidar_rings", 7)])
def test_a_rounded_rock_seen_by_a_sparse_lidar_is_struck(tmp_path, kind, seed):
    """Close-range views whose rounded rock the heap test dropped whole (``no_rock``; steep share 0.09 / 0.04,
    median slope 22 / 26 deg, ~1 cm between returns): its flank steepens by 39 / 20 deg below its crown, so it is
    kept, and the chosen point's view ray meets the true rock."""
    import contextlib
    import io
    import json

    from rocksight.pipeline import PosePipeline
    from rocksight.simulation.closerange import simulate_camera_view, write_camera_view

    view = simulate_camera_view(np.random.default_rng(seed), kind=kind)
    d = tmp_path / "view"
    write_camera_view(view, d)
    with contextlib.redirect_stdout(io.StringIO()):
        PosePipeline(cloud_path=d / "cloud.ply", output_path=d / "pose.json", config_path=None,
                     hand_eye_path=d / "T_base_cam.txt").run()
    pose = json.loads((d / "pose.json").read_text())
    assert pose["status"] == "ok" and pose["input"]["up_source"] == "hand_eye"
    truth, on_rock = view.truth_along_ray(np.asarray(pose["point_cam"]))
    assert on_rock and np.linalg.norm(np.asarray(pose["point_cam"]) - truth) < 0.02
