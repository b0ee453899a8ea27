import json

import numpy as np

from rocksight.cli import main
from rocksight.geometry.transforms import format_transform, invert
from rocksight.io import read_cloud, write_cloud
from rocksight.pipeline import demo_rig


def test_run_segments_and_plans_a_pose_on_a_true_rock(tmp_path, boulders, capsys):
    cloud, truth = boulders
    write_cloud(tmp_path / "field.ply", cloud)
    T_world_cam, T_world_base = demo_rig(cloud.xyz, np.where(truth == 1, 0, -1), robot=np.array([0.0, -3.0, 0.5]))
    (tmp_path / "cam.txt").write_text(format_transform(T_world_cam))
    (tmp_path / "hand_eye.txt").write_text(format_transform(invert(T_world_base) @ T_world_cam))
    out = tmp_path / "out"
    code = main(["run", str(tmp_path / "field.ply"), "-o", str(out), "--camera-pose", str(tmp_path / "cam.txt"),
                 "--hand-eye", str(tmp_path / "hand_eye.txt")])
    stdout, err = capsys.readouterr()
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["figure.png", "pose.json", "segmented.ply", "summary.json"]
    assert len(read_cloud(out / "segmented.ply")) == len(cloud)
    pose = json.loads((out / "pose.json").read_text())
    assert pose["status"] == "ok" and pose["reachable"]
    assert truth[pose["point_index"]] == 1
    # The chosen point, mapped back through the camera pose, is the cloud point it names (within the ROI).
    p_world = T_world_cam[:3, :3] @ np.array(pose["point_cam"]) + T_world_cam[:3, 3]
    assert np.linalg.norm(p_world - cloud.xyz[pose["point_index"]]) < 0.05


def test_run_bad_hand_eye_is_exit_2_before_any_output(tmp_path, boulders, capsys):
    write_cloud(tmp_path / "field.ply", boulders[0])
    (tmp_path / "bad.txt").write_text("1 0 0\n0 1 0\n")
    code = main(["run", str(tmp_path / "field.ply"), "-o", str(tmp_path / "out"), "--hand-eye", str(tmp_path / "bad.txt")])
    err = capsys.readouterr().err
    assert code == 2 and "bad.txt" in err and not (tmp_path / "out").exists()
