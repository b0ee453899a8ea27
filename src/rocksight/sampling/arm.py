"""The arm: a URDF loaded through pinocchio, forward and inverse kinematics with joint limits.

Kinematics are pinocchio's (``buildModelFromUrdf``, frame placements and frame
Jacobians); only the IK iteration is written here: damped least squares on the
SE(3) log error in the tool frame, a null-space pull towards the middle of the
joint range (the arm has 7 joints for a 6-D task), joint positions projected
onto their limits after every step, and seeded random restarts. Everything is
deterministic: the same target, seed configuration and ``ik_seed`` give the
same joints.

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
        Random restarts after the first attempt.
    ik_seed : int
        Seed of the restarts' generator (a fresh generator per solve, so a
        solve does not depend on earlier ones).
    ik_tolerance : float, metres
        Position tolerance; rotation tolerance is ``ik_tolerance / 0.1`` rad.
    ik_max_iterations : int
        Iterations per attempt.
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

        The first attempt starts from ``q_seed`` (default ``q_home``), then up to
        ``restarts`` (default ``ik_restarts``) attempts start from configurations
        drawn uniformly within the limits by a generator seeded with
        ``ik_seed``. When every attempt fails, one more set of attempts without
        the limits tells "joint_limit" (solvable, but only outside the limits)
        from "no_ik_solution".

        Parameters
        ----------
        T_base_tool : (4, 4) rigid transform, target tool pose in the base frame
        q_seed : (nq,) rad, optional
        respect_limits : bool
            Project every iterate onto the joint limits (the default).
        restarts : int, optional
        """
        target = check_transform(T_base_tool, "IK target")
        n_restarts = self.ik_restarts if restarts is None else int(restarts)
        rng = np.random.default_rng(self.ik_seed)
        seeds = [self.q_home if q_seed is None else np.asarray(q_seed, dtype=np.float64).reshape(self.nq)]
        seeds += list(rng.uniform(self._sample_lo, self._sample_hi, size=(n_restarts, self.nq)))
        total = 0
        best = None
        for k, q0 in enumerate(seeds):
            q, dp, dr, it = self._solve(target, q0, respect_limits)
            total += it
            if best is None or dp + 0.1 * dr < best[1] + 0.1 * best[2]:
                best = (q, dp, dr)
            if dp <= self.ik_tolerance and dr <= self.ik_tolerance / 0.1:
                if not respect_limits or self.within_limits(q):
                    return IKResult(True, q, dp, dr, total, k)
        reason = "no_ik_solution"
        if respect_limits:
            free = self.ik(target, q_seed, respect_limits=False, restarts=min(n_restarts, 3))
            if free.success:
                reason = "joint_limit"
        q, dp, dr = best
        return IKResult(False, q, dp, dr, total, len(seeds) - 1, reason)

    def _solve(self, target: np.ndarray, q0: np.ndarray, respect_limits: bool):
        """One damped-least-squares attempt from ``q0``: (q, position error, rotation error, iterations)."""
        pin = self._pin
        model, data, fid = self.model, self.data, self._tool_id
        oMdes = pin.SE3(target[:3, :3], target[:3, 3])
        q = np.clip(q0, self.lower, self.upper) if respect_limits else np.array(q0, dtype=np.float64)
        tol_p, tol_r = self.ik_tolerance, self.ik_tolerance / 0.1
        eye6 = np.eye(6)
        span = np.maximum(self._sample_hi - self._sample_lo, 1e-6)
        dp = dr = np.inf
        it = 0
        best, since = np.inf, 0
        for it in range(1, self.ik_max_iterations + 1):
            pin.computeJointJacobians(model, data, q)  # forward kinematics + joint Jacobians
            oMf = pin.updateFramePlacement(model, data, fid)
            iMd = oMf.actInv(oMdes)
            err = pin.log6(iMd).vector  # twist taking the tool to the target, tool (LOCAL) frame
            dt = oMf.translation - oMdes.translation
            dp = math.sqrt(float(dt @ dt))
            dr = math.sqrt(float(err[3:] @ err[3:]))
            if dp <= tol_p and dr <= tol_r:
                break
            # Give up on an attempt that has stopped improving (a limit or a singularity).
            score = dp + 0.1 * dr
            if score < 0.9 * best:
                best, since = score, 0
            else:
                since += 1
                if since >= 15:
                    break
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL)
            J = pin.Jlog6(iMd.inverse()) @ J
            # Damping grows with the error: fast far away, Gauss-Newton close in.
            size = min(1.0, dp + 0.1 * dr)
            lam = 1e-8 + 1e-2 * size
            posture = (self._mid - q) / span
            gain = min(0.2, 20.0 * size)
            v = self._dls_step(J, err, posture, gain, lam, eye6)
            if respect_limits:
                # Active set: a joint at a limit that the step pushes further out is
                # frozen for this step (its column removed) and the step re-solved.
                blocked = ((q <= self.lower + 1e-9) & (v < 0)) | ((q >= self.upper - 1e-9) & (v > 0))
                if blocked.any():
                    Jb = J.copy()
                    Jb[:, blocked] = 0.0
                    posture = np.where(blocked, 0.0, posture)
                    v = self._dls_step(Jb, err, posture, gain, lam, eye6)
                    v[blocked] = 0.0
            step = np.max(np.abs(v))
            if step > 0.5:  # bounded steps keep the linearisation honest
                v *= 0.5 / step
            q = q + v
            if respect_limits:
                q = np.clip(q, self.lower, self.upper)
        return q, dp, dr, it

    @staticmethod
    def _dls_step(J, err, posture, gain, lam, eye6):
        # Damped least squares for the task; the posture pull goes in the task's
        # (damped) null space. Near convergence the pull fades out, where the
        # damped projector would leak into the task.
        JJt = J @ J.T + lam * eye6
        # JJ^T + lambda I is symmetric positive definite: one LAPACK Cholesky solve
        # (dposv) for both right-hand sides, far less overhead than numpy.linalg.solve.
        _, x, info = _dposv(JJt, np.column_stack([err, J @ posture]))
        if info != 0:
            x = np.linalg.lstsq(JJt, np.column_stack([err, J @ posture]), rcond=None)[0]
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
