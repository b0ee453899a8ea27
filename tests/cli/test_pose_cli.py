import json

import numpy as np
import pytest

from rocksight.cli import main
from rocksight.cloud import ColoredCloud
from rocksight.geometry.transforms import format_transform, invert, look_at, transform_points
from rocksight.io import write_cloud

CONTRACT = ("point_cam", "normal_cam", "approach_cam", "point_base", "normal_base", "T_target", "reachable",
            "joints", "cluster", "candidates_tried", "config")
T_BASE_CAM = look_at([0.0, 0.0, 0.6], [0.6, 0.0, 0.05])


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def view(tmp_path_factory):
    """One grey boulder on brown ground, camera frame, with its segmentation."""
    rng = np.random.default_rng(0)
    v = rng.normal(size=(60000, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    centre = np.array([0.55, 0.05, 0.02])
    eye = T_BASE_CAM[:3, 3]
    p = centre + 0.12 * (1 + 0.04 * np.sin(9 * v[:, 0]) * np.cos(7 * v[:, 1]))[:, None] * v
    p = p[(np.einsum("ij,ij->i", v, eye - p) > 0) & (p[:, 2] > -0.08)][:20000]
    g = np.column_stack([rng.uniform(0.2, 1.0, 15000), rng.uniform(-0.4, 0.4, 15000), np.full(15000, -0.08)])
    g = g[np.linalg.norm(g[:, :2] - centre[:2], axis=1) > 0.12]
    xyz = transform_points(invert(T_BASE_CAM), np.vstack([p, g])) + rng.normal(0, 0.001, (len(p) + len(g), 3))
    rgb = np.vstack([np.tile([125, 122, 118], (len(p), 1)), np.tile([150, 105, 65], (len(g), 1))])
    rgb = np.clip(rgb + rng.normal(0, 4, rgb.shape), 0, 255).astype(np.uint8)
    d = tmp_path_factory.mktemp("pose")
    cloud = ColoredCloud(xyz, rgb)
    write_cloud(d / "view.ply", cloud)
    label = np.r_[np.ones(len(p), np.uint8), np.zeros(len(g), np.uint8)]
    write_cloud(d / "seg.ply", cloud.with_attributes(label=label, cluster=np.where(label == 1, 0, -1).astype(np.int32)))
    (d / "T_base_cam.txt").write_text(format_transform(T_BASE_CAM))
    return d, len(xyz)


def test_pose_with_labels_writes_the_contract(view, capsys):
    d, n = view
    out = d / "pose.json"
    code, stdout, err = run(["pose", d / "view.ply", "-o", out, "--labels", d / "seg.ply",
                             "--hand-eye", d / "T_base_cam.txt"], capsys)
    assert code == 0, err
    pose = json.loads(out.read_text())
    for key in CONTRACT:
        assert key in pose, key
    assert pose["status"] == "ok" and pose["reachable"] is True and pose["cluster"] == 0
    assert len(pose["joints"]) == 7
    T = np.array(pose["T_target"])
    np.testing.assert_allclose(T[:3, 3], pose["point_base"], atol=1e-9)
    np.testing.assert_allclose(T[:3, 2], pose["approach_base"], atol=1e-9)
    np.testing.assert_allclose(pose["approach_cam"], -np.array(pose["normal_cam"]), atol=1e-12)
    assert np.dot(pose["normal_cam"], -np.array(pose["point_cam"])) > 0  # outward, towards the camera
    assert set(pose["config"]) == {"sampling", "arm"}
    assert pose["candidates_tried"][-1]["accepted"]
    assert "ok" in stdout


def test_pose_segments_the_cloud_itself(view, capsys):
    d, n = view
    out = d / "pose_seg.json"
    code, _, err = run(["pose", d / "view.ply", "-o", out, "--hand-eye", d / "T_base_cam.txt"], capsys)
    assert code == 0, err
    pose = json.loads(out.read_text())
    assert pose["input"]["clusters_from"].startswith("rocksight segmenter")
    # "up" is the arm base's +z seen from the camera, through the hand-eye (the run path's segmentation)
    assert pose["input"]["up_source"] == "hand_eye"
    np.testing.assert_allclose(pose["input"]["up"], T_BASE_CAM[:3, :3].T @ [0, 0, 1], atol=1e-9)
    assert pose["status"] == "ok" and pose["point_cam"] is not None
    p_base = np.array(pose["point_base"])  # the chosen point is on the boulder
    assert abs(np.linalg.norm(p_base - [0.55, 0.05, 0.02]) - 0.12) < 0.02


def test_pose_without_a_hand_eye_estimates_up_and_a_camera_pose_gives_world_z(view, capsys):
    d, n = view
    out = d / "pose_est.json"
    code, _, err = run(["pose", d / "view.ply", "-o", out], capsys)
    assert code == 0, err
    assert json.loads(out.read_text())["input"]["up_source"] == "estimated"
    (d / "T_world_cam.txt").write_text(format_transform(np.eye(4)))
    code, _, err = run(["pose", d / "view.ply", "-o", out, "--camera-pose", d / "T_world_cam.txt",
                        "--hand-eye", d / "T_base_cam.txt"], capsys)
    assert code == 0, err
    record = json.loads(out.read_text())["input"]
    assert record["up_source"] == "camera_pose" and record["up"] == [0.0, 0.0, 1.0]


def test_no_rock_is_a_normal_outcome(tmp_path, capsys):
    rng = np.random.default_rng(1)
    xyz = np.column_stack([rng.uniform(-0.3, 0.3, (5000, 2)), np.full(5000, 0.7)])
    src = tmp_path / "flat.ply"
    write_cloud(src, ColoredCloud(xyz, np.full((5000, 3), 128, np.uint8)))
    seg = tmp_path / "seg.ply"
    write_cloud(seg, ColoredCloud(xyz).with_attributes(label=np.zeros(5000, np.uint8),
                                                        cluster=-np.ones(5000, np.int32)))
    out = tmp_path / "pose.json"
    code, stdout, err = run(["pose", src, "-o", out, "--labels", seg], capsys)
    assert code == 0, err
    pose = json.loads(out.read_text())
    assert pose["status"] == "no_rock" and pose["reachable"] is False
    assert pose["joints"] is None and pose["T_target"] is None and pose["candidates_tried"] == []
    assert "no rock" in pose["message"]


@pytest.mark.parametrize("case", ["missing_cloud", "bad_hand_eye", "labels_mismatch", "missing_out_dir"])
def test_bad_input_exits_2_with_one_line(view, tmp_path, capsys, case):
    d, n = view
    out = tmp_path / "pose.json"
    args = ["pose", d / "view.ply", "-o", out, "--labels", d / "seg.ply"]
    if case == "missing_cloud":
        args[1] = tmp_path / "nope.ply"
    elif case == "bad_hand_eye":
        (tmp_path / "T.txt").write_text("1 0 0\n0 1 0\n")
        args += ["--hand-eye", tmp_path / "T.txt"]
    elif case == "labels_mismatch":
        write_cloud(tmp_path / "small.ply", ColoredCloud(np.zeros((10, 3))).with_attributes(
            label=np.ones(10, np.uint8), cluster=np.zeros(10, np.int32)))
        args[5] = tmp_path / "small.ply"
    else:
        args[3] = tmp_path / "no_such_dir" / "pose.json"
    code, stdout, err = run(args, capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and err.startswith("rocksight: error:")
    assert not out.exists()


def test_output_is_atomic_on_failure(view, tmp_path, capsys, monkeypatch):
    d, n = view
    out = tmp_path / "pose.json"
    out.write_text("previous")
    import rocksight.sampling.planner as planner

    def boom(*a, **k):
        raise RuntimeError("planner exploded")

    monkeypatch.setattr(planner.SamplingPlanner, "plan", boom)
    code, _, err = run(["pose", d / "view.ply", "-o", out, "--labels", d / "seg.ply"], capsys)
    assert code == 1 and "internal error" in err
    assert out.read_text() == "previous"
    assert [p.name for p in tmp_path.iterdir()] == ["pose.json"]
