import json

import numpy as np

from rocksight.cli import main
from rocksight.io import read_cloud


def test_demo_writes_its_results_and_they_agree(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "-o", str(out)]) == 0
    stdout = capsys.readouterr().out
    names = sorted(p.name for p in out.iterdir())
    assert names == ["figure.png", "pose.json", "segmented.ply", "summary.json"]
    seg = read_cloud(out / "segmented.ply")
    summary = json.loads((out / "summary.json").read_text())
    scores = summary["scores"]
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
