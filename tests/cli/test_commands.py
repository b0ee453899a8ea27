import json

import numpy as np
import pytest

from rocksight.cli import main
from rocksight.config import RocksightConfig, load_config, to_toml
from rocksight.io import read_cloud, read_labels, write_cloud


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_config_prints_the_resolved_configuration(tmp_path, capsys):
    code, out, _ = run(["config"], capsys)
    assert code == 0 and out == to_toml(RocksightConfig())
    user = tmp_path / "u.toml"
    user.write_text("[segmentation]\nrounds = 1\n")
    code, out, _ = run(["config", "--config", user], capsys)
    printed = tmp_path / "printed.toml"
    printed.write_text(out)
    assert load_config(printed).segmentation.rounds == 1


def test_bad_config_is_exit_2(tmp_path, capsys):
    user = tmp_path / "u.toml"
    user.write_text("[segmentation]\nnot_a_key = 1\n")
    code, _, err = run(["config", "--config", user], capsys)
    assert code == 2 and "not_a_key" in err and "u.toml" in err


@pytest.mark.parametrize("text, problem", [
    ("[segmentation]\nradius = -1.0\n", "radius must be >= 0"),
    ("[segmentation]\ncolor_min = [0.0, 0.0]\n", "color_min and color_max must have 3 values"),
    ('[gravity]\ncloud_frame = "camera"\n', "cloud_frame must be one of"),
    ("[gravity]\nbase_up = [0.0, 0.0, 0.0]\n", "base_up must be 3 finite numbers"),
    ("[segmentation]\nswell_max_flank_slope = -5.0\n", "swell_max_flank_slope in 0..90 deg"),
    ("[segmentation]\nswell_min_color_overlap = -1.0\n", "swell_min_color_overlap must be >= 0"),
    ("[segmentation]\nloose_sheet_color_overlap = -0.1\n", "loose_sheet_color_overlap must be >= 0"),
])
def test_a_config_value_a_component_rejects_is_the_config_files_error(tmp_path, boulders, capsys, text, problem):
    """Well-typed but invalid: the component's own check names the config file (exit 2), no output is written."""
    cloud, _ = boulders
    write_cloud(tmp_path / "in.ply", cloud)
    user = tmp_path / "u.toml"
    user.write_text(text)
    code, _, err = run(["segment", tmp_path / "in.ply", "-o", tmp_path / "out.ply", "--config", user], capsys)
    assert code == 2 and problem in err and "u.toml" in err and "internal error" not in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "out.ply").exists()


def test_evaluate_segmentation_scores_a_prediction(tmp_path, boulders, capsys):
    cloud, truth = boulders
    pred = truth.copy()
    pred[: len(pred) // 10] = 1 - pred[: len(pred) // 10]  # 10 % of the points flipped
    write_cloud(tmp_path / "pred.ply", cloud.with_attributes(label=pred))
    np.savez(tmp_path / "truth.npz", label=truth)
    code, out, err = run(["evaluate", "segmentation", tmp_path / "pred.ply", "--truth", tmp_path / "truth.npz",
                          "--json", tmp_path / "s.json"], capsys)
    assert code == 0, err
    s = json.loads((tmp_path / "s.json").read_text())
    expected = 1 - (len(pred) // 10) / len(pred)
    assert abs(s["accuracy"] - expected) < 1e-12
    assert f"accuracy {100 * expected:.2f} %" in out


def test_evaluate_segmentation_count_mismatch(tmp_path, boulders, capsys):
    cloud, truth = boulders
    write_cloud(tmp_path / "pred.ply", cloud.with_attributes(label=truth))
    np.savez(tmp_path / "truth.npz", label=truth[:-5])
    code, _, err = run(["evaluate", "segmentation", tmp_path / "pred.ply", "--truth", tmp_path / "truth.npz"], capsys)
    assert code == 2 and "truth.npz" in err


def test_simulate_scene_writes_cloud_and_truth(tmp_path, capsys):
    out = tmp_path / "scene"
    code, stdout, err = run(["simulate", "scene", "--preset", "S1", "--seed", "1", "--points", "20000", "-o", out], capsys)
    assert code == 0, err
    cloud = read_cloud(out / "cloud.ply")
    label = read_labels(out / "truth.npz", n_points=len(cloud))
    assert abs(len(cloud) - 20000) <= 200 and cloud.has_color
    assert 0.05 < label.mean() < 0.8
    assert json.loads((out / "scene.json").read_text())["seed"] == 1


def test_simulate_closerange_view_on_cluttered_ground(tmp_path, capsys):
    plain, cluttered = tmp_path / "plain", tmp_path / "cluttered"
    for out, ground in ((plain, "plain"), (cluttered, "cluttered")):
        code, _, err = run(["simulate", "scene", "--preset", "closerange_rgbd", "--seed", "2", "--ground", ground,
                            "-o", out], capsys)
        assert code == 0, err
    semantic = {k: np.load(d / "truth.npz")["semantic"] for k, d in (("plain", plain), ("cluttered", cluttered))}
    # the cluttered ground adds a bed of gravel grains (class 5) round the same rock seen from the same pose
    assert (semantic["cluttered"] == 5).sum() > (semantic["plain"] == 5).sum() + 100
    # the same camera orientation (its height above the arm base follows the sunk rock and the slope)
    np.testing.assert_array_equal(np.loadtxt(plain / "T_base_cam.txt")[:3, :3],
                                  np.loadtxt(cluttered / "T_base_cam.txt")[:3, :3])


@pytest.mark.parametrize("option, good, bad, allowed", [("--ground", "cluttered", "mud", "plain or cluttered"),
                                                         ("--ranges", "wide", "far", "default or wide")])
def test_simulate_view_option_errors_are_exit_2(tmp_path, capsys, option, good, bad, allowed):
    # a close-range view's option on a field preset, and a value it does not take
    code, _, err = run(["simulate", "scene", "--preset", "S1", option, good, "-o", tmp_path / "a"], capsys)
    assert code == 2 and "close-range view only" in err and not (tmp_path / "a").exists()
    code, _, err = run(["simulate", "scene", "--preset", "closerange_rgbd", option, bad, "-o", tmp_path / "b"], capsys)
    assert code == 2 and allowed in err and not (tmp_path / "b").exists()


def test_simulate_closerange_view_in_wide_ranges(tmp_path, capsys):
    code, out, err = run(["simulate", "scene", "--preset", "closerange_stereo", "--seed", "1", "--ranges", "wide",
                          "-o", tmp_path / "w"], capsys)
    assert code == 0 and "wide ranges" in out, err
    info = json.loads((tmp_path / "w" / "view.json").read_text())
    assert info["ranges"] == "wide" and 0.15 <= info["rock_size_m"] <= 0.6


def test_simulate_unknown_preset(tmp_path, capsys):
    code, _, err = run(["simulate", "scene", "--preset", "S9", "-o", tmp_path / "x"], capsys)
    assert code == 2 and "S9" in err and not (tmp_path / "x").exists()
