"""TUM trajectories: round trip, comments, normalisation, errors naming file and line."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rocksight.errors import InputError
from rocksight.io.sequences import Trajectory
from rocksight.io.trajectory import read_tum, write_tum


def _trajectory(n: int = 200, seed: int = 0) -> Trajectory:
    rng = np.random.default_rng(seed)
    stamps = 1692000000.0 + np.cumsum(rng.uniform(0.004, 0.006, n))
    T = np.zeros((n, 4, 4))
    T[:, :3, :3] = Rotation.from_rotvec(rng.normal(scale=1.0, size=(n, 3))).as_matrix()
    T[:, :3, 3] = rng.normal(scale=20.0, size=(n, 3))
    T[:, 3, 3] = 1.0
    return Trajectory(stamps=stamps, T=T)


def test_round_trip(tmp_path):
    traj = _trajectory()
    write_tum(tmp_path / "t.tum", traj, header="simulated\nseed 0")
    back = read_tum(tmp_path / "t.tum")
    # 9 decimals on stamps: ns, limited here by float64 at epoch times (~0.2 us).
    assert np.abs(back.stamps - traj.stamps).max() < 5e-7
    assert np.abs(back.positions - traj.positions).max() < 1e-7  # 10 significant digits of ~20 m
    assert np.abs(back.rotations - traj.rotations).max() < 1e-9
    assert (tmp_path / "t.tum").read_text().startswith("# simulated\n# seed 0\n")


def test_comments_and_normalisation(tmp_path):
    path = tmp_path / "t.tum"
    path.write_text("# header\n\n0.0 1 2 3 0 0 0 1.0005  # trailing\n0.1 1 2 3 0 0 0.70710678 0.70710678\n")
    traj = read_tum(path)
    assert len(traj) == 2
    np.testing.assert_allclose(traj.T[0], np.array([[1, 0, 0, 1], [0, 1, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1.0]]),
                               atol=1e-12)
    np.testing.assert_allclose(traj.T[1][:3, :3], Rotation.from_euler("z", 90, degrees=True).as_matrix(), atol=1e-8)


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ("0 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n0.5 0 0 0 0 0 0 1\n", "line 3: unsorted stamp"),
        ("# c\n0 0 0 0 0 0 0 1\n0 0 0 0 0 0 0 1\n", "line 3: duplicate stamp"),
        ("0 0 0 0 0 0 0 1.1\n", "line 1: quaternion norm 1.1"),
        ("0 0 0 0 0 0 1\n", "line 1: expected 8 numbers"),
        ("0 0 0 x 0 0 0 1\n", "line 1: not a number"),
        ("0 0 0 nan 0 0 0 1\n", "line 1: non-finite"),
        ("# only comments\n", "no pose"),
    ],
)
def test_errors(tmp_path, body, needle):
    path = tmp_path / "t.tum"
    path.write_text(body)
    with pytest.raises(InputError) as info:
        read_tum(path)
    assert needle in str(info.value) and str(path) in str(info.value)


def test_missing(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_tum(tmp_path / "none.tum")
