import numpy as np
import pytest

from rocksight.errors import InputError
from rocksight.sampling.arm import Arm, bundled_urdf

# The Franka Panda's published modified-DH parameters (Craig convention) and limits.
A = [0, 0, 0, 0.0825, -0.0825, 0, 0.088]
D = [0.333, 0, 0.316, 0, 0.384, 0, 0]
ALPHA = [0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2]
LOWER = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
UPPER = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]


def _mdh(a, d, alpha, theta):
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -d * sa], [st * sa, ct * sa, ca, d * ca], [0, 0, 0, 1]])


def _dh_flange(q):
    T = np.eye(4)
    for i in range(7):
        T = T @ _mdh(A[i], D[i], ALPHA[i], q[i])
    F = np.eye(4)
    F[2, 3] = 0.107
    return T @ F


@pytest.fixture(scope="module")
def arm():
    return Arm(tool_offset=(0.0, 0.0, 0.2))


def test_bundled_urdf_matches_the_published_dh_and_limits(arm):
    assert bundled_urdf().is_file()
    assert arm.nq == 7 and arm.ee_frame == "panda_link8"
    np.testing.assert_allclose(arm.lower, LOWER)
    np.testing.assert_allclose(arm.upper, UPPER)
    rng = np.random.default_rng(0)
    for q in rng.uniform(LOWER, UPPER, (20, 7)):
        np.testing.assert_allclose(arm.fk(q, frame="ee"), _dh_flange(q), atol=1e-12)
        # The sampler tip is 0.2 m along the flange z.
        tip = _dh_flange(q) @ np.array([0, 0, 0.2, 1.0])
        np.testing.assert_allclose(arm.fk(q)[:3, 3], tip[:3], atol=1e-12)


def test_ik_round_trip_within_limits(arm):
    rng = np.random.default_rng(1)
    solved = 0
    for q in rng.uniform(arm.lower, arm.upper, (40, 7)):
        target = arm.fk(q)
        res = arm.ik(target)
        if not res.success:
            continue
        solved += 1
        assert arm.within_limits(res.q)
        np.testing.assert_array_less(arm.lower - 1e-12, res.q)
        np.testing.assert_array_less(res.q, arm.upper + 1e-12)
        T = arm.fk(res.q)
        assert np.linalg.norm(T[:3, 3] - target[:3, 3]) <= 1e-4
        np.testing.assert_allclose(T[:3, :3], target[:3, :3], atol=2e-3)
    assert solved >= 38  # random in-limit configurations: reachable by construction


def test_ik_is_deterministic(arm):
    target = arm.fk(np.array([0.3, 0.2, -0.4, -1.8, 0.5, 1.9, 0.1]))
    a, b = arm.ik(target), arm.ik(target)
    np.testing.assert_array_equal(a.q, b.q)


def test_unreachable_target_reports_a_reason(arm):
    far = np.eye(4)
    far[:3, 3] = [1.5, 0.0, 0.3]
    assert not arm.in_work_radius(far[:3, 3])
    res = arm.ik(far, restarts=2)
    assert not res.success and res.reason == "no_ik_solution"
    assert arm.within_limits(res.q)


def test_joint_limit_reason():
    # Joints 1 and 3 pinned to [0, 0.01] keep the wrist centre in the x-z plane; a target with
    # q1 = 1 rad puts it well off that plane, so it is only solvable outside the limits.
    arm = Arm()
    arm.lower = arm.lower.copy()
    arm.upper = arm.upper.copy()
    arm.lower[[0, 2]], arm.upper[[0, 2]] = 0.0, 0.01
    q = np.array([1.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.7])
    res = arm.ik(arm.fk(q), restarts=3)
    assert not res.success and res.reason == "joint_limit"
    assert np.all((0.0 <= res.q[[0, 2]]) & (res.q[[0, 2]] <= 0.01))


def test_bad_urdf_and_frame(tmp_path):
    with pytest.raises(InputError, match="not found"):
        Arm(tmp_path / "nope.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/>")
    with pytest.raises(InputError):
        Arm(bad)
    with pytest.raises(InputError, match="end-effector frame"):
        Arm(ee_frame="no_such_frame")
