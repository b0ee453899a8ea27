import json

import numpy as np
import pytest

from rocksight.cli import main
from rocksight.io import read_cloud


def test_scene_only_demo_writes_its_results_and_they_agree(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--scene-only", "-o", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert "scene only" in stdout.splitlines()[0]
    names = sorted(p.name for p in out.iterdir())
    assert names == ["figure.png", "pose.json", "segmented.ply", "summary.json"]
    seg = read_cloud(out / "segmented.ply")
    summary = json.loads((out / "summary.json").read_text())
    scores = summary["scores"]
    assert summary["path"].startswith("scene only")
    # The PLY, the summary and the printed line tell the same story.
    assert int(seg.attributes["label"].sum()) == summary["rock_points"]
    assert abs(np.mean(seg.attributes["label"] == seg.attributes["truth"]) - scores["accuracy"]) < 1e-12
    assert f"accuracy {100 * scores['accuracy']:.2f} %" in stdout
    assert scores["accuracy"] > 0.92 and scores["rock_iou"] > 0.8
    pose = json.loads((out / "pose.json").read_text())
    for key in ("point_cam", "normal_cam", "approach_cam", "point_base", "normal_base", "T_target",
                "reachable", "joints", "cluster", "candidates_tried", "config"):
        assert key in pose
    assert pose["reachable"] and len(pose["joints"]) == 7
    assert summary["pose"]["on_true_rock"]
    T = np.array(pose["T_target"])
    np.testing.assert_allclose(T[:3, 2], -np.array(pose["normal_base"]), atol=1e-9)
    np.testing.assert_allclose(T[:3, 3], pose["point_base"], atol=1e-9)
    assert (out / "figure.png").read_bytes()[:4] == b"\x89PNG"


@pytest.fixture(scope="module")
def full_chain(tmp_path_factory):
    """``rocksight demo`` (the default: the full chain on the short traverse), run once."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("demo") / "full"
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = main(["demo", "-o", str(out)])
    return {"code": code, "out": out, "stdout": stdout.getvalue()}


def test_full_chain_is_the_default_and_reports_both_paths(full_chain):
    from rocksight.io.trajectory import read_tum

    assert full_chain["code"] == 0
    out, stdout = full_chain["out"], full_chain["stdout"]
    for name in ("map.ply", "trajectory.tum", "map.json", "segmented.ply", "summary.json", "figure.png"):
        assert (out / name).is_file(), name
    assert (out / "sequence" / "scene.ply").is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["path"].startswith("full chain") and "full chain" in stdout.splitlines()[0]
    scores, direct, mapping = summary["scores"], summary["direct"], summary["mapping"]
    # the summary, the PLY and the printed lines agree
    seg = read_cloud(out / "segmented.ply")
    assert abs(np.mean(seg.attributes["label"] == seg.attributes["truth"]) - scores["accuracy"]) < 1e-12
    assert f"accuracy {100 * scores['accuracy']:.2f} %" in stdout
    assert f"accuracy {100 * direct['accuracy']:.2f} %" in stdout
    assert direct["accuracy_gap_points"] == pytest.approx(100 * (direct["accuracy"] - scores["accuracy"]))
    # the crop (2.7) is within the radius of the final pose; the map is close to the true surface, coloured
    traj = read_tum(out / "trajectory.tum")
    assert np.linalg.norm(seg.xyz - traj.positions[-1], axis=1).max() <= 2.0
    assert mapping["mode"] == "lvio" and mapping["colour"] and mapping["ate"]["rmse"] < 0.005
    assert mapping["map_accuracy"]["median"] < 0.02 and mapping["map_accuracy"]["points"] == mapping_points(out)
    # issue 8: the mapped crop's accuracy within 3 points of the same crop simulated directly
    # (measured 92.75 % mapped, 86.9-93.7 % direct while the segmenter's decision was being reworked)
    assert direct["accuracy_gap_points"] < 3.0 and scores["accuracy"] > 0.88
    # the pose lands on a true rock of the scene (with the planner's opt-in upper_from_ground it did not)
    assert summary["pose"]["status"] == "ok" and summary["pose"]["on_true_rock"]


def mapping_points(out):
    return json.loads((out / "map.json").read_text())["map"]["points"]


@pytest.mark.parametrize("args, words", [
    (["--preset", "S1"], "unknown sequence preset"),
    (["--scene-only", "--preset", "short"], "unknown scene preset"),
    (["--scene-only", "--mapped"], "exclude each other"),
    (["--crop-radius", "0"], "--crop-radius must be positive"),
])
def test_demo_bad_options_are_one_line_exit_2(tmp_path, capsys, args, words):
    assert main(["demo", "-o", str(tmp_path / "d"), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert not (tmp_path / "d").exists()
