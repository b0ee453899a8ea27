"""The LiDAR-only mode, its deskew, the lost-track monitor, and the pipeline's outputs on a lost track."""

import json

import numpy as np
import pytest

from rocksight.config import MappingConfig, RocksightConfig
from rocksight.io.sequences.base import LidarScan
from rocksight.mapping import so3
from rocksight.mapping.odometry import (FrameResult, LOdometry, TrackLost, TrackMonitor,
                                        constant_velocity_deskew, run_odometry)
from rocksight.mapping.pipeline import MappingPipeline, OutputMap

from .synthetic import make_run, pose


class _Sequence:
    def __init__(self, calibration, messages, has_imu=True):
        self.name, self.calibration, self.groundtruth, self.has_imu = "synthetic", calibration, None, has_imu
        self._messages = messages

    def __iter__(self):
        return iter(self._messages)


def test_constant_velocity_deskew_undoes_a_constant_twist():
    rng = np.random.default_rng(3)
    T_il = np.eye(4)
    T_il[:3, :3] = so3.exp(np.array([0.1, -0.2, 0.3]))
    T_il[:3, 3] = [0.1, 0.0, 0.05]
    omega, v = np.array([0.2, -0.1, 0.8]), np.array([0.5, 0.1, -0.05])   # rad/s, m/s in the body
    world = rng.uniform(-5, 5, (2000, 3))                                  # the body's end pose is the world
    t = rng.uniform(0.0, 0.1, 2000)
    s = 0.1 - t
    # body at time t relative to the end: R = exp(-s omega) exactly, p = -s v to first order (as assumed)
    R_t = so3.exp(-s[:, None] * omega)
    p_t = -s[:, None] * v
    body_t = np.einsum("nji,nj->ni", R_t, world - p_t)                     # the point seen at its own time
    lidar_t = (body_t - T_il[:3, 3]) @ T_il[:3, :3]
    out = constant_velocity_deskew(lidar_t, t, 0.1, omega, v, T_il)
    expected = (world - T_il[:3, 3]) @ T_il[:3, :3]
    moved = np.abs(lidar_t - expected).max()
    assert moved > 0.05                                                    # the sweep really was skewed
    # first order in the translation: the residual is (s^2 omega x v)-sized, < 0.2 mm here
    assert np.abs(out - expected).max() < 2e-4, np.abs(out - expected).max()


def _result(status, nis=1.0, degenerate=0):
    return FrameResult(0.1, np.eye(4), status, 1000, 10 if status != "tracking" else 900, 3,
                       np.zeros((degenerate, 6)), nis)


def test_track_monitor_counts_runs_of_unexplained_scans_only():
    monitor = TrackMonitor(max_frames=3, max_nis=25.0)
    for r in [_result("initialising"), _result("initialised"), _result("imu-only"), _result("imu-only"),
              _result("tracking", degenerate=2), _result("tracking", nis=80.0), _result("prediction-only")]:
        monitor.check(r)    # a good (even degenerate) scan resets the run: never 3 in a row
    with pytest.raises(TrackLost, match="3 scans in a row") as lost:
        monitor.check(_result("tracking", nis=40.0))
    assert lost.value.frame == 8 and "NIS" in lost.value.reason


def test_lidar_only_tracks_the_synthetic_run_without_the_imu():
    calib, messages, truth = make_run(seed=0, duration=4.0)
    scans = [m for m in messages if isinstance(m, LidarScan)]
    odo = LOdometry.from_config(MappingConfig(lo_downsample=0.25, map_downsample=0.1, bearing_noise=0.05), calib)
    results = []
    traj = run_odometry(_Sequence(calib, scans, has_imu=False), odo, on_frame=results.append)
    assert [r.status for r in results].count("tracking") == len(scans) - 1
    # LO's world is the first scan's body frame: compare motions relative to it
    R0, p0 = truth(np.array([traj.stamps[0]]))
    R, p = truth(traj.stamps)
    p_rel = np.einsum("ji,nj->ni", R0[0], p - p0[0])
    R_rel = np.swapaxes(R0, 1, 2) @ R
    pos_err = np.linalg.norm(traj.positions - p_rel, axis=1)
    rot_err = np.degrees(np.linalg.norm(so3.log(np.swapaxes(R_rel, 1, 2) @ traj.rotations), axis=1))
    assert np.linalg.norm(p_rel[-1]) > 2.0
    # the run accelerates from still and turns: constant velocity is a poor prior, the LiDAR corrects it
    # (measured: max 4 mm, 0.1 deg)
    assert pos_err.max() < 0.02 and rot_err.max() < 0.3, (pos_err.max(), rot_err.max())


def test_a_lost_track_stops_the_run_and_writes_only_the_summary(tmp_path):
    calib, messages, _ = make_run(seed=2, duration=4.0, points_per_scan=3000)
    # after 2.5 s the LiDAR sees almost nothing (a covered sensor): 5 returns per scan
    broken = [LidarScan(m.stamp, m.xyz[:5], m.offsets[:5]) if isinstance(m, LidarScan) and m.stamp > 2.5 else m
              for m in messages]
    config = RocksightConfig()
    config.mapping.downsample, config.mapping.map_downsample, config.mapping.lost_frames = 0.25, 0.1, 5
    out = {"map_path": tmp_path / "m.ply", "trajectory_path": tmp_path / "t.tum", "summary_path": tmp_path / "s.json"}
    summary = MappingPipeline(_Sequence(calib, broken), config, **out).run()
    assert summary["status"] == "lost" and "track lost" in summary["message"]
    assert summary["statuses"]["imu-only"] >= 5 and summary["frames"] < 40
    assert not out["map_path"].exists() and not out["trajectory_path"].exists()
    assert json.loads(out["summary_path"].read_text())["status"] == "lost"


def test_output_map_averages_voxels_and_stays_within_its_radius():
    rng = np.random.default_rng(1)
    out = OutputMap(voxel=0.1, radius=3.0, normal_radius=0.3, tail_ratio=0.0)   # every voxel (tails: test_output_map_tails)
    # a plane mid-voxel (z = 0.05): its noise stays in one layer of voxels
    plane = np.column_stack([rng.uniform(0, 5, 20000), rng.uniform(0, 5, 20000), np.full(20000, 0.05)])
    for k in range(4):                              # the same ground seen four times, noisy
        noisy = plane + rng.normal(0, 0.01, plane.shape) * [0, 0, 1]
        out.insert(noisy, np.array([2.5, 2.5, 1.5]), np.tile([0.0, 0.0, -1.0], (len(plane), 1)))
    xyz, normals, from_plane = out.points()
    assert len(xyz) == len(np.unique(np.floor(plane / 0.1).astype(int), axis=0)) == 2500
    assert np.sqrt(np.mean((xyz[:, 2] - 0.05) ** 2)) < 0.003   # ~32 returns per voxel averaged: 1 cm / 5.7
    assert from_plane.all() and np.allclose(normals, [0, 0, 1])   # flipped towards the sensor above
    out.remove_far(np.array([0.0, 0.0, 0.0]))
    xyz, _, _ = out.points()
    assert len(xyz) and np.linalg.norm(xyz, axis=1).max() <= 3.0
