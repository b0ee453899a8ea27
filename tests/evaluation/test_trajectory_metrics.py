"""ATE / RPE against known answers and against evo, the field's standard tool."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rocksight.evaluation.trajectory import (
    absolute_trajectory_error,
    align_umeyama,
    associate,
    relative_pose_error,
)
from rocksight.io.sequences import Trajectory


def _poses(positions: np.ndarray, rotvecs: np.ndarray) -> np.ndarray:
    T = np.tile(np.eye(4), (len(positions), 1, 1))
    T[:, :3, :3] = Rotation.from_rotvec(rotvecs).as_matrix()
    T[:, :3, 3] = positions
    return T


def _truth(n: int = 400) -> Trajectory:
    t = np.linspace(0.0, 20.0, n)
    pos = np.column_stack([3 * np.cos(0.3 * t), 2 * np.sin(0.3 * t), 0.1 * np.sin(2 * t)])
    rv = np.column_stack([0.05 * np.sin(3 * t), 0.04 * np.cos(2 * t), 0.3 * t])
    return Trajectory(t, _poses(pos, rv))


def _estimate(ref: Trajectory, rng: np.random.Generator, noise: float = 0.01, stamp_shift: float = 0.002,
              rot_noise_deg: float = 0.2):
    T_off = np.eye(4)
    T_off[:3, :3] = Rotation.from_rotvec([0.1, -0.2, 0.7]).as_matrix()
    T_off[:3, 3] = [5.0, -2.0, 1.0]
    noisy = ref.T.copy()
    noisy[:, :3, 3] += rng.normal(0, noise, (len(ref), 3))
    noisy[:, :3, :3] = Rotation.from_rotvec(rng.normal(0, np.deg2rad(rot_noise_deg), (len(ref), 3))).as_matrix() @ noisy[:, :3, :3]
    return Trajectory(ref.stamps + stamp_shift, T_off @ noisy), T_off


def test_umeyama_recovers_a_similarity():
    rng = np.random.default_rng(0)
    src = rng.normal(size=(50, 3))
    R = Rotation.from_rotvec([0.3, -0.5, 1.1]).as_matrix()
    dst = 2.5 * src @ R.T + [1.0, 2.0, 3.0]
    T, s = align_umeyama(src, dst, with_scale=True)
    assert s == pytest.approx(2.5, rel=1e-9)
    np.testing.assert_allclose(T[:3, :3], R, atol=1e-9)
    np.testing.assert_allclose(T[:3, 3], [1.0, 2.0, 3.0], atol=1e-9)


def test_ate_of_a_shifted_copy_is_zero_and_noise_is_measured():
    ref = _truth()
    rng = np.random.default_rng(1)
    exact, _ = _estimate(ref, rng, noise=0.0, stamp_shift=0.0, rot_noise_deg=0.0)
    assert absolute_trajectory_error(exact, ref).rmse < 1e-9
    # without alignment the global offset is the whole error
    assert absolute_trajectory_error(exact, ref, alignment="none").rmse > 1.0
    noisy, _ = _estimate(ref, rng, noise=0.01)
    ate = absolute_trajectory_error(noisy, ref)
    # isotropic 1 cm per axis: the 3-D RMSE is sqrt(3) cm (alignment absorbs a little)
    assert ate.rmse == pytest.approx(0.01 * np.sqrt(3), rel=0.1)
    assert ate.pairs == len(ref)


def test_association_drops_far_stamps_and_uses_each_reference_once():
    i, j = associate(np.array([0.0, 0.004, 1.0, 5.0]), np.array([0.0, 1.005, 2.0]), max_diff=0.01)
    assert i.tolist() == [0, 2] and j.tolist() == [0, 1]


def test_rpe_is_zero_for_a_rigidly_moved_copy_and_counts_pairs():
    ref = _truth()
    exact, _ = _estimate(ref, np.random.default_rng(2), noise=0.0, stamp_shift=0.0, rot_noise_deg=0.0)
    rpe = relative_pose_error(exact, ref, delta=10, unit="frames", all_pairs=True)
    assert rpe.trans_rmse < 1e-9 and rpe.rot_rmse_deg < 1e-6 and rpe.pairs == len(ref) - 10
    assert relative_pose_error(exact, ref, delta=10, unit="frames").pairs == len(ref) // 10 - 1
    seconds = relative_pose_error(exact, ref, delta=1.0, unit="s")
    assert seconds.pairs > 0 and seconds.trans_rmse < 1e-9


def test_unassociated_trajectories_are_an_error():
    ref = _truth()
    far = Trajectory(ref.stamps + 100.0, ref.T)
    with pytest.raises(ValueError, match="same clock"):
        absolute_trajectory_error(far, ref)


def test_ate_and_rpe_match_evo():
    evo_traj = pytest.importorskip("evo.core.trajectory")
    from evo.core import metrics, sync

    ref = _truth()
    est, _ = _estimate(ref, np.random.default_rng(3), noise=0.02, stamp_shift=0.003)

    def to_evo(tr: Trajectory):
        q = Rotation.from_matrix(tr.rotations).as_quat()  # x y z w
        return evo_traj.PoseTrajectory3D(positions_xyz=tr.positions, orientations_quat_wxyz=q[:, [3, 0, 1, 2]],
                                         timestamps=tr.stamps)

    r, e = sync.associate_trajectories(to_evo(ref), to_evo(est), max_diff=0.01)
    e.align(r, correct_scale=False)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((r, e))
    ours = absolute_trajectory_error(est, ref, max_diff=0.01)
    assert ours.rmse == pytest.approx(ape.get_statistic(metrics.StatisticsType.rmse), rel=1e-6)
    assert ours.max == pytest.approx(ape.get_statistic(metrics.StatisticsType.max), rel=1e-6)

    r, e = sync.associate_trajectories(to_evo(ref), to_evo(est), max_diff=0.01)
    for relation, attr in ((metrics.PoseRelation.translation_part, "trans_rmse"),
                           (metrics.PoseRelation.rotation_angle_deg, "rot_rmse_deg")):
        for all_pairs in (False, True):
            rpe = metrics.RPE(relation, delta=5, delta_unit=metrics.Unit.frames, all_pairs=all_pairs)
            rpe.process_data((r, e))
            ours_rpe = relative_pose_error(est, ref, delta=5, unit="frames", all_pairs=all_pairs)
            assert getattr(ours_rpe, attr) == pytest.approx(rpe.get_statistic(metrics.StatisticsType.rmse), rel=1e-6)
