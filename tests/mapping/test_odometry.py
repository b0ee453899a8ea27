import numpy as np

from rocksight.config import MappingConfig
from rocksight.io.sequences.base import Trajectory
from rocksight.mapping import so3
from rocksight.mapping.odometry import LIOdometry, run_odometry, voxel_downsample

from .synthetic import make_run


class _Sequence:
    """The sequence protocol over a list of messages."""

    def __init__(self, calibration, messages):
        self.name, self.calibration, self.groundtruth = "synthetic", calibration, None
        self._messages = messages

    def __iter__(self):
        return iter(self._messages)


def test_voxel_downsample_keeps_one_point_per_voxel():
    rng = np.random.default_rng(0)
    xyz = rng.uniform(0, 2, size=(5000, 3))
    keep = voxel_downsample(xyz, 0.5)
    cells = np.floor(xyz / 0.5).astype(int)
    assert len(keep) == len(np.unique(cells, axis=0)) == 64
    assert len(np.unique(cells[keep], axis=0)) == len(keep)


def test_lio_tracks_a_synthetic_run():
    calib, messages, truth = make_run(seed=0, duration=4.0)
    # the synthetic room is large and sparse: a coarser grid keeps the test quick; the noise is the run's
    odo = LIOdometry.from_config(MappingConfig(downsample=0.25, map_downsample=0.1, bearing_noise=0.05), calib)
    results = []
    trajectory = run_odometry(_Sequence(calib, messages), odo, on_frame=results.append)
    tracked = [r for r in results if r.status == "tracking"]
    assert len(trajectory) == len([r for r in results if r.status != "initialising"])
    assert results[0].status == "initialising" and any(r.status == "initialised" for r in results)
    assert len(tracked) >= 25
    stamps = np.array([r.stamp for r in tracked])
    T = np.array([r.T_world_body for r in tracked])
    R_true, p_true = truth(stamps)
    pos_err = np.linalg.norm(T[:, :3, 3] - p_true, axis=1)
    rot_err = np.degrees(np.linalg.norm(so3.log(np.swapaxes(R_true, 1, 2) @ T[:, :3, :3]), axis=1))
    # the body travels ~2.4 m and turns ~55 deg; no alignment: the filter's world is the truth's
    # (measured: RMSE ~1 mm, max ~2 mm, < 0.05 deg)
    assert np.linalg.norm(p_true[-1] - p_true[0]) > 2.0
    assert np.sqrt(np.mean(pos_err**2)) < 0.003, pos_err
    assert pos_err.max() < 0.006 and rot_err.max() < 0.1, (pos_err.max(), rot_err.max())
    # the map grows from the first scan: soon most points find a plane
    assert all(r.n_matched > 0.8 * r.n_points for r in tracked[-20:])
    assert isinstance(trajectory, Trajectory) and np.allclose(trajectory.T[-1], tracked[-1].T_world_body)
    # and the residuals are as large as the noise model says
    nis = np.median([r.nis for r in tracked])
    assert 0.5 < nis < 2.0, nis


def test_a_start_that_is_not_still_is_an_input_error():
    import pytest

    from rocksight.errors import InputError
    from rocksight.io.sequences.base import ImuSample, LidarScan

    calib, messages, _ = make_run(seed=1, duration=1.0, points_per_scan=500)
    imus = [m for m in messages if isinstance(m, ImuSample)]
    shaken = [ImuSample(m.stamp, m.gyro + 0.3 * np.sin(2 * np.pi * m.stamp), m.accel + np.sin(2 * np.pi * m.stamp))
              for m in imus]
    scan = next(m for m in messages if isinstance(m, LidarScan) and m.end > 0.6)
    odo = LIOdometry.from_config(MappingConfig(), calib)
    with pytest.raises(InputError, match="does not start still"):
        odo.register_frame(scan, [m for m in shaken if m.stamp <= scan.end])
