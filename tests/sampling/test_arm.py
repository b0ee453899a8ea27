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


def test_ik_work_is_bounded_by_the_budget(arm):
    # Every solve, successful or not (joint-limit diagnosis included), stays within ik_budget iterations:
    # the deterministic bound on a single solve's time.
    rng = np.random.default_rng(3)
    targets = [arm.fk(q) for q in rng.uniform(arm.lower, arm.upper, (30, 7))]
    hard = arm.fk(np.array([2.36, -1.72, 0.6, -2.78, 2.16, 3.6, -2.7]))  # joints 2 and 6 near their limits
    for target in targets + [hard]:
        res = arm.ik(target)
        assert res.iterations <= arm.ik_budget
        assert arm.within_limits(res.q)
    far = np.eye(4)
    far[:3, 3] = [1.5, 0.0, 0.3]
    res = arm.ik(far)
    assert res.iterations == 0 and res.reason == "no_ik_solution"
    small = Arm(ik_budget=25)
    res = small.ik(hard)
    assert res.iterations <= 25


def test_seed_bank_is_deterministic_and_in_limits(arm):
    qs, pos, rot = arm.seed_bank
    assert qs.shape == (len(pos), 7) and rot.shape == (len(pos), 9)
    assert np.all(qs >= arm.lower) and np.all(qs <= arm.upper)
    np.testing.assert_allclose(arm.fk(qs[5])[:3, 3], pos[5], atol=1e-12)
    other = Arm()
    np.testing.assert_array_equal(other.seed_bank[0], qs)
    # The nearest seeds are sorted by pose distance and mutually separated in joint space.
    target = arm.fk(qs[17])
    near = arm._nearest_seeds(target, 5)
    np.testing.assert_array_equal(near[0], qs[17])
    gaps = [np.max(np.abs(a - b)) for i, a in enumerate(near) for b in near[i + 1:]]
    assert min(gaps) >= 0.3


def test_restarts_from_the_seed_bank_solve_what_the_home_seed_does_not(arm):
    # A target far from home on another branch: the first attempt alone fails, the bank restarts solve it.
    q = np.array([2.04, 1.11, -2.11, -0.47, 0.11, 2.79, -1.34])
    target = arm.fk(q)
    assert not arm.ik(target, restarts=0).success
    res = arm.ik(target)
    assert res.success and res.restarts >= 1 and arm.within_limits(res.q)
    dp, dr = arm.pose_error(res.q, target)
    assert dp <= arm.ik_tolerance and dr <= arm.ik_tolerance / 0.1


def test_solutions_keep_room_from_the_joint_limits_when_there_is_some(arm):
    # Random in-limit targets are solvable with margin; a solution at a limit is kept only as a last resort.
    from rocksight.sampling.arm import LIMIT_MARGIN

    rng = np.random.default_rng(3)
    for q in rng.uniform(arm.lower, arm.upper, (30, 7)):
        res = arm.ik(arm.fk(q))
        assert res.success
        assert np.min(np.minimum(res.q - arm.lower, arm.upper - res.q)) >= LIMIT_MARGIN
