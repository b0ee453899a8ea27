"""`rocksight pose` on seeded close-range views (issue 9): the chosen point's view ray meets the true rock.

The chain a user runs (segment with "up" from the hand-eye, then plan), on the simulator's camera-frame views
(``simulation.closerange.simulate_camera_view``), scored as ``benchmarks/bench_sim_presets.py`` scores them.
"""

import contextlib
import io
import json

import numpy as np
import pytest

from rocksight.simulation.closerange import simulate_camera_view, write_camera_view


def _pose(tmp_path, view, config_text=None):
    from rocksight.pipeline import PosePipeline

    d = tmp_path / "view"
    write_camera_view(view, d)
    config = None
    if config_text is not None:
        config = tmp_path / "config.toml"
        config.write_text(config_text)
    with contextlib.redirect_stdout(io.StringIO()):
        PosePipeline(cloud_path=d / "cloud.ply", output_path=d / "pose.json", config_path=config,
                     hand_eye_path=d / "T_base_cam.txt").run()
    return json.loads((d / "pose.json").read_text())


def _hit(view, pose) -> bool:
    if pose["point_cam"] is None:
        return False
    truth, on_rock = view.truth_along_ray(np.asarray(pose["point_cam"]))
    return bool(on_rock and np.all(np.isfinite(truth)))


@pytest.mark.parametrize("kind,seed,ranges", [("rgbd", 0, "default"), ("stereo", 0, "default"), ("lidar", 0, "default"),
                                              ("lidar_rings", 0, "default"), ("rgbd", 1, "wide"), ("stereo", 5, "wide")])
def test_pose_strikes_the_rock(tmp_path, kind, seed, ranges):
    view = simulate_camera_view(np.random.default_rng(seed), kind=kind, ranges=ranges)
    pose = _pose(tmp_path, view)
    assert pose["status"] == "ok" and pose["input"]["up_source"] == "hand_eye"
    assert _hit(view, pose)
    # on the rock's surface: the chosen point within a centimetre of the true surface along its ray
    truth, _ = view.truth_along_ray(np.asarray(pose["point_cam"]))
    assert np.linalg.norm(np.asarray(pose["point_cam"]) - truth) < 0.01


def test_upper_from_ground_strikes_the_rock_grown_into_the_soil(tmp_path):
    # cluttered ground, stereo seed 2: growth takes the soil and gravel round the rock into its cluster (about 10 %
    # of the cluster is rock); along gravity the sloping soil's uphill side is the cluster's "upper half" and the
    # default planner struck soil (measured at 2883568); measured from the view's lower envelope (upper_from_ground)
    # it strikes the rock (not asserting the default's miss: a better segmenter may fix it from its side)
    view = simulate_camera_view(np.random.default_rng(2), kind="stereo", ground="cluttered")
    ground = _pose(tmp_path, view, "[sampling]\nupper_from_ground = true\n")
    assert ground["status"] == "ok" and _hit(view, ground)
