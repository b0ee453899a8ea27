"""``rocksight map`` and ``rocksight evaluate map`` on the simulator's short sequence (5 s)."""

import json

import numpy as np
import pytest

from rocksight.cli import main
from rocksight.evaluation.trajectory import absolute_trajectory_error
from rocksight.io import read_cloud
from rocksight.io.trajectory import read_tum


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    """The short preset's folder and an auto-mode (LiDAR+IMU+camera) run's outputs (map, trajectory, summary)."""
    root = tmp_path_factory.mktemp("map")
    seq = root / "short"
    assert main(["simulate", "sequence", "--preset", "short", "--seed", "0", "-o", str(seq)]) == 0
    out = {"seq": seq, "map": root / "map.ply", "traj": root / "traj.tum", "summary": root / "map.json"}
    code = main(["map", str(seq), "-o", str(out["map"]), "--trajectory", str(out["traj"]),
                 "--summary", str(out["summary"])])
    assert code == 0
    return out


def test_map_writes_trajectory_map_and_summary(short):
    truth = read_tum(short["seq"] / "groundtruth.tum")
    est = read_tum(short["traj"])
    ate = absolute_trajectory_error(est, truth, max_diff=0.02)
    assert ate.pairs >= 40
    assert ate.rmse < 0.005, ate           # measured 0.13 cm (LiDAR+IMU alone: 0.40 cm)
    summary = json.loads(short["summary"].read_text())
    assert summary["status"] == "ok" and summary["mode"] == "lvio"
    assert summary["frames"] == 50 and summary["statuses"]["tracking"] >= 40 and summary["images"] == 50
    assert summary["map"]["colour"] is True and "photometric" in summary["stage_seconds"]
    assert summary["config"]["mapping"]["output_voxel"] == pytest.approx(0.015)
    assert summary["real_time_factor"] > 0 and "update" in summary["stage_seconds"]
    cloud = read_cloud(short["map"])
    assert len(cloud) == summary["map"]["points"] > 50_000
    assert cloud.normals is not None and cloud.rgb is not None
    assert (cloud.rgb.astype(int).sum(axis=1) > 0).mean() > 0.9        # nearly every point got a colour
    assert np.allclose(np.linalg.norm(cloud.normals, axis=1), 1.0, atol=1e-3)
    # one point per 1.5 cm voxel
    keys = np.floor(cloud.xyz / 0.015).astype(np.int64)
    assert len(np.unique(keys, axis=0)) > 0.9 * len(cloud)


def test_map_normals_face_the_sensor_and_the_surface_is_near(short, tmp_path, capsys):
    cloud = read_cloud(short["map"])
    traj = read_tum(short["traj"])
    # every point was seen from above the ground: normals of the ground (most points) point up
    # towards the sensor (z of the world is up in the LIO's gravity-aligned frame)
    up = cloud.normals[:, 2] > 0.0
    assert up.mean() > 0.9, up.mean()
    # points to their nearest pose: the view direction and the normal agree in sign
    nearest = traj.positions[np.argmin(np.linalg.norm(cloud.xyz[::50, None] - traj.positions[None], axis=2), axis=1)]
    facing = np.einsum("ij,ij->i", nearest - cloud.xyz[::50], cloud.normals[::50]) > 0
    assert facing.mean() > 0.95, facing.mean()
    report = tmp_path / "acc.json"
    code = main(["evaluate", "map", str(short["map"]), "--scene", str(short["seq"] / "scene.ply"),
                 "--trajectory", str(short["traj"]), "--json", str(report)])
    assert code == 0
    acc = json.loads(report.read_text())
    # the target: median within 2 cm of the true surface (measured 1.03 cm, 90 % 2.6 cm)
    assert acc["median"] < 0.02 and acc["p90"] < 0.04, acc
    assert "alignment" in acc["aligned_by"] and acc["within_2cm"] > 0.7


def test_map_lidar_only_and_pcd(short, tmp_path):
    out, traj, summary = tmp_path / "lo.pcd", tmp_path / "lo.tum", tmp_path / "lo.json"
    code = main(["map", str(short["seq"]), "-o", str(out), "--trajectory", str(traj), "--no-imu", "--voxel", "0.03",
                 "--summary", str(summary)])
    assert code == 0
    s = json.loads(summary.read_text())
    assert s["mode"] == "lo" and s["map"]["colour"] is False and "no camera" in s["map"]["colour_note"]
    ate = absolute_trajectory_error(read_tum(traj), read_tum(short["seq"] / "groundtruth.tum"), max_diff=0.02)
    # constant-velocity prior with twice-repeated deskew: measured 2.2 cm (the GICP baseline: 4.2 cm)
    assert ate.rmse < 0.035, ate
    cloud = read_cloud(out)
    assert cloud.normals is not None and len(cloud) > 10_000
    keys = np.floor(cloud.xyz / 0.03).astype(np.int64)
    assert len(np.unique(keys, axis=0)) > 0.9 * len(cloud)


def test_bad_input_is_one_line_exit_2(short, tmp_path, capsys):
    out = tmp_path / "m.ply"
    assert main(["map", str(tmp_path / "missing"), "-o", str(out)]) == 2
    assert main(["map", str(short["seq"]), "-o", str(tmp_path / "m.xyzq")]) == 2
    assert main(["map", str(short["seq"]), "-o", str(tmp_path / "nofolder" / "m.ply")]) == 2
    assert main(["map", str(short["seq"]), "-o", str(out), "--mode", "bogus"]) == 2
    assert main(["map", str(short["seq"]), "-o", str(out), "--mode", "lio", "--no-imu"]) == 2
    assert main(["map", str(short["seq"]), "-o", str(out), "--lidar-topic", "/nope"]) == 2
    bad = tmp_path / "bad.toml"  # well typed, but no voxel size: the output map's own check names the file
    bad.write_text("[mapping]\noutput_voxel = -1.0\n")
    assert main(["map", str(short["seq"]), "-o", str(out), "--config", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 7 and all(line.startswith("rocksight: error:") for line in err), err
    assert "bad.toml" in err[-1] and "voxel must be positive" in err[-1]
    assert not out.exists()


def test_mapped_demo_chain(short, tmp_path):
    from rocksight.pipeline import MappedDemoPipeline

    out = tmp_path / "demo"
    summary = MappedDemoPipeline(out, sequence_dir=short["seq"], crop_radius=2.0).run()
    for name in ("map.ply", "trajectory.tum", "map.json", "segmented.ply", "summary.json"):
        assert (out / name).is_file(), name
    m = summary["mapping"]
    assert m["ate"]["rmse"] < 0.005 and m["map_accuracy"]["median"] < 0.02 and m["colour"] is True
    cloud = read_cloud(out / "segmented.ply")
    traj = read_tum(out / "trajectory.tum")
    # the crop (2.7): every point within the radius of the final pose, and the truth came from the mesh
    assert np.linalg.norm(cloud.xyz - traj.positions[-1], axis=1).max() <= 2.0
    assert cloud.attributes["truth"].any() and summary["scores"]["points"] == len(cloud)
    # measured 91.4 %, rock IoU 0.27 (recall 0.77, precision 0.29); geometry alone (lio): 93.3 %, IoU 0.15
    assert summary["scores"]["accuracy"] > 0.85


def test_bag_without_calibration_is_exit_2(short, tmp_path, capsys):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "bag").symlink_to(short["seq"] / "bag")        # a bag with no calibration.yaml beside it
    assert main(["map", str(tmp_path / "x" / "bag"), "-o", str(tmp_path / "m.ply")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no calibration" in err[0]


def test_a_lost_track_exits_1_and_writes_only_the_summary(tmp_path, capsys):
    from rocksight.cloud import ColoredCloud
    from rocksight.io import write_cloud

    rng = np.random.default_rng(4)
    scans = tmp_path / "scans"
    scans.mkdir()
    for k in range(15):                                   # returns scattered in a box: no surface to match
        write_cloud(scans / f"{k:06d}.ply", ColoredCloud(rng.uniform(-5, 5, (3000, 3))))
    out, summary = tmp_path / "m.ply", tmp_path / "s.json"
    assert main(["map", str(scans), "-o", str(out), "--trajectory", str(tmp_path / "t.tum"),
                 "--summary", str(summary)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "track lost" in err[0] and "nothing written" in err[0]
    assert not out.exists() and not (tmp_path / "t.tum").exists()
    s = json.loads(summary.read_text())
    assert s["status"] == "lost" and s["mode"] == "lo" and s["statuses"]["prediction-only"] == 10
