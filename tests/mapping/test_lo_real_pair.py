"""LiDAR-only odometry on real scans: small_gicp's consecutive pair (tests/data/real_pair, MIT).

The folder is read as a user's scan folder (``open_sequence``), registered by ``LOdometry`` with the
default config, and the relative pose of the second scan is compared with a reference registration
(small_gicp's GICP, run here) and with the transform small_gicp's repository states.
"""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rocksight.config import MappingConfig
from rocksight.io.sequences import open_sequence
from rocksight.mapping.odometry import LOdometry, run_odometry

DATA = Path(__file__).resolve().parents[1] / "data" / "real_pair"


def _error(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """(m, deg) between two poses."""
    D = np.linalg.inv(T_a) @ T_b
    return float(np.linalg.norm(D[:3, 3])), float(np.degrees(np.linalg.norm(Rotation.from_matrix(D[:3, :3]).as_rotvec())))


@pytest.fixture(scope="module")
def lo_pose() -> np.ndarray:
    """T_scan0_scan1 (body frames) from LiDAR-only odometry over the folder."""
    sequence = open_sequence(DATA)
    odometry = LOdometry.from_config(MappingConfig(), sequence.calibration)
    trajectory = run_odometry(sequence, odometry)
    assert len(trajectory.stamps) == 2
    T_body_lidar = np.linalg.inv(sequence.calibration.lidar.T_imu_lidar)
    # the files are LiDAR-frame scans: the reference is T_lidar0_lidar1
    return T_body_lidar @ np.linalg.inv(trajectory.T[0]) @ trajectory.T[1] @ np.linalg.inv(T_body_lidar)


def _points(name: str) -> np.ndarray:
    from plyfile import PlyData

    v = PlyData.read(DATA / name)["vertex"]
    return np.c_[v["x"], v["y"], v["z"]].astype(np.float64)


def test_lo_matches_small_gicp_on_the_real_pair(lo_pose):
    small_gicp = pytest.importorskip("small_gicp")
    reference = small_gicp.align(_points("000000.ply"), _points("000001.ply"), registration_type="GICP",
                                 downsampling_resolution=0.1, num_threads=1)
    assert reference.converged
    metres, degrees = _error(reference.T_target_source, lo_pose)
    assert metres < 0.02 and degrees < 0.2, (metres, degrees)


def test_lo_matches_the_stated_transform_of_the_real_pair(lo_pose):
    stated = np.loadtxt(DATA / "T_000000_000001.txt")
    metres, degrees = _error(stated, lo_pose)
    assert metres < 0.02 and degrees < 0.2, (metres, degrees)
