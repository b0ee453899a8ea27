"""The arm: a URDF loaded through pinocchio, forward and inverse kinematics with joint limits.

Kinematics are pinocchio's (``buildModelFromUrdf``, frame placements and frame
Jacobians); only the IK iteration is written here: damped least squares on the
SE(3) log error in the tool frame with Levenberg-Marquardt control of the
damping (a step that does not lower the error is undone and retried with more
damping), a null-space pull towards the middle of the joint range (the arm has
7 joints for a 6-D task), joint positions projected onto their limits after
every step, and restarts from a seed bank: forward kinematics of a
Latin-hypercube set of in-limit configurations, the ones whose tool pose is
nearest the target first. The work of one solve is bounded by an iteration
budget (``ik_budget``), the joint-limit diagnosis included, and a target beyond
the work radius fails at once. Everything is deterministic: the same target,
seed configuration and ``ik_seed`` give the same joints.

No collision or visual geometry is loaded (the bundled URDF has none), so no
``GeometryModel`` / ``GeometryData`` is ever created.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.linalg.lapack import dposv as _dposv

from rocksight.errors import InputError
from rocksight.geometry.transforms import check_transform

__all__ = ["Arm", "IKResult", "bundled_urdf", "PANDA_READY"]

#: Configurations in the IK seed bank (``Arm.seed_bank``).
SEED_BANK_SIZE = 1024
#: Least joint-space distance (max over joints, rad) between two bank seeds of one solve.
SEED_SEPARATION = 0.3
#: Iterations of an attempt from a bank seed (its tool starts near the target).
RESTART_ITERATIONS = 40
#: A solution closer than this (rad) to a joint limit is kept only if no later attempt within the budget
#: finds one with more room: at a limit the arm has none for the final move along the normal.
LIMIT_MARGIN = 0.05

#: The Panda's customary "ready" configuration (rad): elbow up, flange pointing down.
PANDA_READY = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])


def bundled_urdf(name: str = "panda") -> Path:
    """Path of a URDF shipped with rocksight (``rocksight/data/arms/<name>.urdf``)."""
    path = resources.files("rocksight") / "data" / "arms" / f"{name}.urdf"
    return Path(str(path))


@dataclass(frozen=True, eq=False)
class IKResult:
    """Outcome of one inverse-kinematics solve.

    Attributes
    ----------
    success : bool
        Converged within tolerance with every joint inside its limits.
    q : (nq,) float64, rad
        Best configuration found (the converged one on success).
    position_error : float, metres
    rotation_error : float, rad
    iterations : int
        Iterations over all restarts.
    restarts : int
        Restarts used (0 = the first attempt converged).
    reason : str
        "" on success, else "no_ik_solution" or "joint_limit" (a solution exists
        only outside the joint limits).
    """

    success: bool
    q: np.ndarray
    position_error: float
    rotation_error: float
    iterations: int
    restarts: int
    reason: str = ""


class Arm:
    """A serial arm for the sampler: URDF kinematics, tool offset, IK with limits.

    Parameters
    ----------
    urdf : path or None
        Arm description; None = the bundled Franka Panda (``data/arms/panda.urdf``).
    ee_frame : str or None
        End-effector frame of the URDF the sampler is bolted to; None = the last
        frame of the model (``panda_link8``, the flange, for the bundled arm).
    tool_offset : (3,) metres or (4, 4)
        The sampler tip in the end-effector frame; a 3-vector is a pure
        translation (the tool axis is the flange z). The tool frame ``T`` of
        T_target is this tip frame.
    T_robot_base : (4, 4)
        Mounting of the arm base on the robot body (informational for
        ``plan``: the planner works in the arm base frame).
    ik_restarts : int
        Restarts after the first attempt, from the seed bank.
    ik_seed : int
        Seed of the seed bank (drawn once; a solve does not depend on earlier ones).
    ik_tolerance : float, metres
        Position tolerance; rotation tolerance is ``ik_tolerance / 0.1`` rad.
    ik_max_iterations : int
        Iterations of the first attempt (restarts: at most ``RESTART_ITERATIONS``).
    ik_budget : int
        Iterations of one whole solve, every attempt and the joint-limit
        diagnosis included: the bound on its worst-case time (an iteration of
        the bundled Panda costs 60-90 us, so the default 220 keeps a solve
        under 20 ms).
    q_home : (nq,) rad or None
        First seed and null-space posture; None = the Panda's ready pose when the
        arm has 7 joints and it is within limits, else the middle of the limits.
    """

    def __init__(
        self,
        urdf: str | Path | None = None,
        *,
        ee_frame: str | None = None,
        tool_offset=(0.0, 0.0, 0.20),
        T_robot_base=None,
        ik_restarts: int = 12,
        ik_seed: int = 0,
        ik_tolerance: float = 1e-4,
        ik_max_iterations: int = 150,
        ik_budget: int = 220,
        q_home=None,
    ):
        import pinocchio as pin

        self._pin = pin
        self.urdf = Path(urdf) if urdf else bundled_urdf()
        if not self.urdf.is_file():
            raise InputError("arm URDF not found", self.urdf)
        try:
            model = pin.buildModelFromUrdf(str(self.urdf))
        except Exception as exc:  # pinocchio raises plain RuntimeError / ValueError
            raise InputError(f"cannot load URDF: {exc}", self.urdf) from None
        if model.nq != model.nv:
            raise InputError("only revolute/prismatic joints are supported (nq != nv)", self.urdf)
        if model.nq < 6:
            raise InputError(f"the arm has {model.nq} joints; a 6-D sampling pose needs at least 6", self.urdf)
        if ee_frame:
            if not model.existFrame(ee_frame):
                names = ", ".join(f.name for f in model.frames[1:])
                raise InputError(f"end-effector frame {ee_frame!r} not in the URDF (frames: {names})", self.urdf)
            ee_id = model.getFrameId(ee_frame)
        else:
            ee_id = len(model.frames) - 1
        self.ee_frame = model.frames[ee_id].name

        offset = np.asarray(tool_offset, dtype=np.float64)
        T_ee_tool = np.eye(4)
        if offset.shape == (3,):
            T_ee_tool[:3, 3] = offset
        elif offset.shape == (4, 4):
            T_ee_tool = check_transform(offset, "tool_offset")
        else:
            raise InputError(f"tool_offset must be 3 numbers or a 4x4 transform, got shape {offset.shape}")
        self.T_ee_tool = T_ee_tool
        ee = model.frames[ee_id]
        placement = ee.placement * pin.SE3(T_ee_tool[:3, :3], T_ee_tool[:3, 3])
        frame_type = pin.FrameType.OP_FRAME
        try:
            tool = pin.Frame("rocksight_tool", ee.parentJoint, ee_id, placement, frame_type)
        except TypeError:  # older signature: (name, joint, frame, placement, type)
            tool = pin.Frame("rocksight_tool", ee.parent, ee_id, placement, frame_type)
        self._tool_id = model.addFrame(tool)
        self._ee_id = ee_id
        self.model = model
        self.data = model.createData()
        self.T_robot_base = np.eye(4) if T_robot_base is None else check_transform(T_robot_base, "T_robot_base")

        self.lower = np.array(model.lowerPositionLimit, dtype=np.float64)
        self.upper = np.array(model.upperPositionLimit, dtype=np.float64)
        unbounded = ~np.isfinite(self.lower) | ~np.isfinite(self.upper) | (self.upper - self.lower > 1e6)
        # Continuous / unlimited joints: sample restarts in [-pi, pi].
        self._sample_lo = np.where(unbounded, -np.pi, self.lower)
        self._sample_hi = np.where(unbounded, np.pi, self.upper)
        self._mid = 0.5 * (self._sample_lo + self._sample_hi)
        if q_home is not None:
            home = np.asarray(q_home, dtype=np.float64).reshape(self.nq)
        elif self.nq == 7 and self.within_limits(PANDA_READY):
            home = PANDA_READY.copy()
        else:
            home = self._mid.copy()
        self.q_home = np.clip(home, self.lower, self.upper)

        self.ik_restarts = int(ik_restarts)
        self.ik_seed = int(ik_seed)
        self.ik_tolerance = float(ik_tolerance)
        self.ik_max_iterations = int(ik_max_iterations)
        self.ik_budget = max(1, int(ik_budget))
        self._bank = None
        self._reach_centre, self._reach_radius = self._reach_bound()

    @classmethod
    def from_config(cls, cfg) -> Arm:
        """Build from an ``ArmConfig``."""
        return cls(
            cfg.urdf or None,
            ee_frame=cfg.ee_frame or None,
            tool_offset=cfg.tool_offset,
            T_robot_base=transform_from_config(cfg.T_robot_base, "arm.T_robot_base"),
            ik_restarts=cfg.ik_restarts,
            ik_seed=cfg.ik_seed,
            ik_tolerance=cfg.ik_tolerance,
            ik_max_iterations=cfg.ik_max_iterations,
            # Not a config key yet: the default bound until ArmConfig has one.
            ik_budget=cfg.ik_budget,
        )

    # -- properties -----------------------------------------------------------------

    @property
    def nq(self) -> int:
        return int(self.model.nq)

    @property
    def joint_names(self) -> list[str]:
        return [self.model.names[i] for i in range(1, self.model.njoints)]

    @property
    def work_radius(self) -> tuple[np.ndarray, float]:
        """(centre (3,), radius) of a ball in the base frame that holds every reachable tool position.

        An upper bound from the URDF: the first joint's origin plus the sum of
        the link offsets after it and the tool offset (a necessary condition,
        used to reject far targets before IK).
        """
        return self._reach_centre.copy(), self._reach_radius

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        q = np.asarray(q, dtype=np.float64)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    # -- kinematics -----------------------------------------------------------------

    def fk(self, q: np.ndarray, frame: str = "tool") -> np.ndarray:
        """Pose (4, 4) of the tool tip (``frame="tool"``) or the end-effector frame (``"ee"``) in the base frame."""
        pin = self._pin
        q = np.asarray(q, dtype=np.float64).reshape(self.nq)
        pin.forwardKinematics(self.model, self.data, q)
        fid = self._tool_id if frame == "tool" else self._ee_id
        return np.array(pin.updateFramePlacement(self.model, self.data, fid).homogeneous)

    def pose_error(self, q: np.ndarray, T_base_tool: np.ndarray) -> tuple[float, float]:
        """(position error m, rotation error rad) of the tool at ``q`` against a target."""
        T = self.fk(q)
        dp = float(np.linalg.norm(T[:3, 3] - T_base_tool[:3, 3]))
        c = 0.5 * (np.trace(T[:3, :3].T @ T_base_tool[:3, :3]) - 1.0)
        return dp, float(np.arccos(np.clip(c, -1.0, 1.0)))

    def in_work_radius(self, p_base: np.ndarray) -> bool:
        return bool(np.linalg.norm(np.asarray(p_base) - self._reach_centre) <= self._reach_radius)

    def ik(self, T_base_tool: np.ndarray, q_seed: np.ndarray | None = None, *, respect_limits: bool = True,
           restarts: int | None = None) -> IKResult:
        """Joints that put the tool frame at ``T_base_tool``.

        The first attempt starts from ``q_seed`` (default ``q_home``); then up to
        ``restarts`` (default ``ik_restarts``) attempts start from the seed bank
        (``seed_bank``: FK of a Latin-hypercube set of in-limit configurations,
        drawn once with ``ik_seed``): the configurations whose tool pose is
        nearest the target, mutually at least ``SEED_SEPARATION`` rad apart in
        joint space. A start whose tool is already near the target converges in a
        few Gauss-Newton steps on a branch known to lie inside the limits, which
        is what bounds the worst case; uniform random starts converge slowly or
        not at all from far away.

        A solution within ``LIMIT_MARGIN`` of a joint limit is kept only if
        the remaining attempts find none with more room.

        The work is bounded: an attempt gives up after ``ik_max_iterations``
        (restarts after ``RESTART_ITERATIONS``) or when it stops improving, and
        the whole solve after ``ik_budget`` iterations, the "joint_limit"
        diagnosis included (when every attempt fails, attempts without the
        limits, from the best constrained iterate and the nearest seeds, tell
        "joint_limit" - solvable, but only outside the limits - from
        "no_ik_solution"). A target beyond the work radius fails at once. The
        same target, seed and settings always give the same joints.

        Parameters
        ----------
        T_base_tool : (4, 4) rigid transform, target tool pose in the base frame
        q_seed : (nq,) rad, optional
        respect_limits : bool
            Project every iterate onto the joint limits (the default).
        restarts : int, optional
        """
        target = check_transform(T_base_tool, "IK target")
        n_restarts = self.ik_restarts if restarts is None else max(0, int(restarts))
        q_first = self.q_home if q_seed is None else np.asarray(q_seed, dtype=np.float64).reshape(self.nq)
        if not self.in_work_radius(target[:3, 3]):
            # Unreachable by distance alone: no iteration can help.
            q = np.clip(q_first, self.lower, self.upper)
            dp, dr = self.pose_error(q, target)
            return IKResult(False, q, dp, dr, 0, 0, "no_ik_solution")
        seeds = [q_first]  # the bank seeds are looked up only if the first attempt fails
        budget = self.ik_budget
        # Iterations kept for the joint-limit diagnosis when every constrained attempt fails.
        reserve = min(budget // 10, RESTART_ITERATIONS) if respect_limits else 0
        total = 0
        best = None
        attempts = 0
        found = None  # the best solution so far: (q, dp, dr, attempt, joint-limit margin)
        k = 0
        while k < len(seeds):
            q0 = seeds[k]
            # The first attempt may use a third of the budget, a restart RESTART_ITERATIONS.
            cap = (budget - reserve) // 3 if k == 0 else RESTART_ITERATIONS
            cap = min(cap, self.ik_max_iterations, budget - reserve - total)
            if cap <= 0:
                break
            q, dp, dr, it = self._solve(target, q0, respect_limits, cap)
            total += it
            attempts = k
            if best is None or dp + 0.1 * dr < best[1] + 0.1 * best[2]:
                best = (q, dp, dr)
            converged = dp <= self.ik_tolerance and dr <= self.ik_tolerance / 0.1
            if converged and (not respect_limits or self.within_limits(q)):
                margin = self._margin(q)
                if found is None or margin > found[4]:
                    found = (q, dp, dr, k, margin)
                if margin >= LIMIT_MARGIN or not respect_limits:
                    break
            if k == 0:
                seeds += list(self._nearest_seeds(target, n_restarts))
            k += 1
        if found is not None:
            q, dp, dr, k, _ = found
            return IKResult(True, q, dp, dr, total, k)
        reason = "no_ik_solution"
        q, dp, dr = best
        if respect_limits:
            # Without the limits, from the best constrained iterate (it usually waits at a
            # limit next to the solution) and the nearest seeds, within what is left.
            for q0 in [q] + seeds[1:3]:
                cap = min(self.ik_max_iterations, budget - total)
                if cap <= 0:
                    break
                _, dpf, drf, it = self._solve(target, q0, False, cap)
                total += it
                if dpf <= self.ik_tolerance and drf <= self.ik_tolerance / 0.1:
                    reason = "joint_limit"
                    break
        return IKResult(False, q, dp, dr, total, attempts, reason)

    def _margin(self, q: np.ndarray) -> float:
        """Least distance (rad) of ``q`` to a joint limit."""
        return float(np.min(np.minimum(q - self.lower, self.upper - q)))

    @property
    def seed_bank(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """IK starts: (configurations (S, nq) rad, tool positions (S, 3) m, tool rotations (S, 9) row-major).

        ``SEED_BANK_SIZE`` in-limit configurations from a Latin hypercube
        seeded with ``ik_seed`` (even coverage of every joint's range) and
        their forward kinematics, built on first use and kept.
        """
        if self._bank is None:
            # Latin hypercube: every joint's range cut into SEED_BANK_SIZE strata, one sample in each.
            rng = np.random.default_rng(self.ik_seed)
            n = SEED_BANK_SIZE
            u = (np.argsort(rng.random((self.nq, n)), axis=1).T + rng.random((n, self.nq))) / n
            qs = self._sample_lo + u * (self._sample_hi - self._sample_lo)
            qs = np.clip(qs, self.lower, self.upper)
            poses = np.array([self.fk(q) for q in qs])
            self._bank = (qs, poses[:, :3, 3].copy(), poses[:, :3, :3].reshape(len(qs), 9).copy())
        return self._bank

    def _nearest_seeds(self, target: np.ndarray, count: int) -> np.ndarray:
        """Up to ``count`` bank configurations nearest ``target`` in tool pose, at least SEED_SEPARATION apart.

        Pose distance: squared position error plus (0.1 m x rotation angle)^2,
        the same 0.1 m per radian that weighs the solver's own errors.
        """
        if count <= 0:
            return np.empty((0, self.nq))
        qs, pos, rot = self.seed_bank
        dpos = pos - target[:3, 3]
        cos = 0.5 * (rot @ target[:3, :3].ravel() - 1.0)  # trace(R_s^T R_t) = sum of elementwise products
        ang = np.arccos(np.clip(cos, -1.0, 1.0))
        cost = np.einsum("ij,ij->i", dpos, dpos) + (0.1 * ang) ** 2
        m = min(len(cost), max(8 * count, 32))
        shortlist = np.argpartition(cost, m - 1)[:m] if m < len(cost) else np.arange(len(cost))
        shortlist = shortlist[np.lexsort((shortlist, cost[shortlist]))]  # by cost, ties by index
        chosen: list[int] = []
        for i in shortlist:
            if len(chosen) >= count:
                break
            if chosen and np.min(np.max(np.abs(qs[chosen] - qs[i]), axis=1)) < SEED_SEPARATION:
                continue
            chosen.append(int(i))
        return qs[chosen]

    def _solve(self, target: np.ndarray, q0: np.ndarray, respect_limits: bool, max_iterations: int | None = None):
        """One damped-least-squares attempt from ``q0``, at most ``max_iterations`` (default ``ik_max_iterations``)
        iterations: (q, position error, rotation error, iterations).

        Levenberg-Marquardt control of the damping: a step that does not lower
        the error (``dp + 0.1 m x dr``) is undone and retried with ten times the
        damping and without the posture pull; an accepted step lets the damping
        relax by a factor of three towards the error-scaled base value. The error
        therefore never grows from one accepted iterate to the next (no
        oscillation about a limit or a singularity), and the attempt gives up
        when it has stopped improving.
        """
        pin = self._pin
        model, data, fid = self.model, self.data, self._tool_id
        oMdes = pin.SE3(target[:3, :3], target[:3, 3])
        lower, upper = self.lower, self.upper
        q = np.minimum(np.maximum(q0, lower), upper) if respect_limits else np.array(q0, dtype=np.float64)
        tol_p, tol_r = self.ik_tolerance, self.ik_tolerance / 0.1
        eye6 = np.eye(6)
        span = np.maximum(self._sample_hi - self._sample_lo, 1e-6)
        dp = dr = np.inf
        it = 0
        best, since = np.inf, 0
        mu = 1.0  # adaptive damping factor
        kept = None  # the last accepted iterate: (q, dp, dr, score, err, J)
        n_it = self.ik_max_iterations if max_iterations is None else int(max_iterations)
        for it in range(1, n_it + 1):
            pin.computeJointJacobians(model, data, q)  # forward kinematics + joint Jacobians
            oMf = pin.updateFramePlacement(model, data, fid)
            iMd = oMf.actInv(oMdes)
            err = pin.log6(iMd).vector  # twist taking the tool to the target, tool (LOCAL) frame
            dt = oMf.translation - oMdes.translation
            dp = math.sqrt(float(dt @ dt))
            dr = math.sqrt(float(err[3:] @ err[3:]))
            if dp <= tol_p and dr <= tol_r:
                break
            score = dp + 0.1 * dr
            retry = kept is not None and score >= kept[3]
            if retry:
                # The step made things worse: back to the accepted iterate, more damping.
                q, dp, dr, score, err, J = kept
                mu *= 10.0
                if mu > 1e6:
                    break
            else:
                J = pin.Jlog6(iMd.inverse()) @ pin.getFrameJacobian(model, data, fid, pin.LOCAL)
                kept = (q, dp, dr, score, err, J)
                mu = max(1.0, mu / 3.0)
            # Give up on an attempt that has stopped improving (a limit or a singularity).
            if score < 0.9 * best:
                best, since = score, 0
            else:
                since += 1
                if since >= 15:
                    break
            # Damping grows with the error: fast far away, Gauss-Newton close in.
            size = min(1.0, score)
            lam = mu * (1e-8 + 1e-3 * size)
            posture = (self._mid - q) / span
            gain = 0.0 if retry else min(0.2, 20.0 * size)
            v = self._dls_step(J, err, posture, gain, lam, eye6)
            if respect_limits:
                # Active set: a joint at a limit that the step pushes further out is
                # frozen for this step (its column removed) and the step re-solved.
                blocked = ((q <= lower + 1e-9) & (v < 0)) | ((q >= upper - 1e-9) & (v > 0))
                if blocked.any():
                    Jb = J.copy()
                    Jb[:, blocked] = 0.0
                    posture = np.where(blocked, 0.0, posture)
                    v = self._dls_step(Jb, err, posture, gain, lam, eye6)
                    v[blocked] = 0.0
            step = float(abs(v).max())
            if step > 0.5:  # bounded steps keep the linearisation honest
                v *= 0.5 / step
            q = q + v
            if respect_limits:
                q = np.minimum(np.maximum(q, lower), upper)
        if kept is not None and not (dp <= tol_p and dr <= tol_r) and kept[3] < dp + 0.1 * dr:
            q, dp, dr = kept[0], kept[1], kept[2]
        return q, dp, dr, it

    @staticmethod
    def _dls_step(J, err, posture, gain, lam, eye6):
        # Damped least squares for the task; the posture pull goes in the task's
        # (damped) null space. Near convergence the pull fades out, where the
        # damped projector would leak into the task.
        JJt = J @ J.T + lam * eye6
        # JJ^T + lambda I is symmetric positive definite: one LAPACK Cholesky solve
        # (dposv) for both right-hand sides, far less overhead than numpy.linalg.solve.
        if gain > 0:
            rhs = np.empty((6, 2))
            rhs[:, 0] = err
            rhs[:, 1] = J @ posture
        else:
            rhs = err.reshape(6, 1)
        _, x, info = _dposv(JJt, rhs)
        if info != 0:
            x = np.linalg.lstsq(JJt, rhs, rcond=None)[0]
        v = J.T @ x[:, 0]
        if gain > 0:
            v += gain * (posture - J.T @ x[:, 1])
        return v

    def _reach_bound(self) -> tuple[np.ndarray, float]:
        pin = self._pin
        model = self.model
        q = self.q_home
        pin.forwardKinematics(model, self.data, q)
        # Origin of the first moving joint, then every joint placement and the tool after it.
        centre = np.array(self.data.oMi[1].translation)
        radius = sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in range(2, model.njoints))
        # Fixed frames from the last joint to the tool (flange offset + sampler).
        tool = model.frames[self._tool_id].placement
        radius += float(np.linalg.norm(tool.translation))
        return centre, radius


def transform_from_config(value, name: str) -> np.ndarray:
    try:
        return check_transform(np.asarray(value, dtype=np.float64), name)
    except ValueError as exc:
        raise InputError(f"config {name}: {exc}") from None
