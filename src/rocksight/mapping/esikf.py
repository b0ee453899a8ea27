"""The error-state iterated Kalman filter's update (FAST-LIO / FAST-LIVO2, DESIGN §6.1).

An update is the maximum a posteriori state given the IMU prior ``(x_prior, P)``
and a set of scalar measurements ``r_i(x)`` with variances ``s_i^2``, found by
Gauss-Newton on the manifold: at each iterate ``x_j`` the measurement model is
re-matched and re-linearised (``r ~= r_j + H dx``) and the step solves::

    min_dx  |(x_j [+] dx) [-] x_prior|^2_{P^-1}  +  sum_i (r_i + h_i dx)^2 / s_i^2

The measurements observe the pose block only (rotation, position: 6 of the 19
dimensions), so with ``A = H^T W H`` and ``b = H^T W r`` (6x6, 6) the step and
the posterior covariance come from the Woodbury identity without inverting P::

    S = (I + P_pp A)^-1
    dx = -P_:p (b - A S P_pp b) - dx0 + P_:p A S dx0_p,     dx0 = x_j [-] x_prior
    P+ = P - P_:p A S P_p:

Degeneracy (DESIGN §6.1): directions of the pose in which the measurements'
information ``A`` is below ``min_information`` are removed from ``A`` and
``b`` before the step, so they keep their prior (IMU) estimate and covariance
instead of following a weak, possibly biased constraint. The eigen-analysis
mixes units (rad and m): a rotation counts like a displacement at 1 m.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from rocksight.mapping.state import DIM, POS, POSE, ROT, NavState

__all__ = ["PoseMeasurement", "PoseLinearisation", "IteratedUpdate", "UpdateResult"]


@dataclass(frozen=True, eq=False)
class PoseLinearisation:
    """Scalar measurements linearised at a state.

    residuals : (M,) r_i at the state
    H : (M, 6) dr_i / d(dtheta, dp)
    variances : (M,) s_i^2, the measurement noise of each residual
    """

    residuals: np.ndarray
    H: np.ndarray
    variances: np.ndarray

    def __len__(self) -> int:
        return len(self.residuals)


class PoseMeasurement(Protocol):
    """A measurement model that observes the pose: re-matched and linearised at each iterate.

    ``P_pose`` (6, 6) is the prior pose covariance, for gating associations on the
    innovation covariance ``h P h^T + s^2``.
    """

    def linearise(self, state: NavState, P_pose: np.ndarray) -> PoseLinearisation: ...


@dataclass(frozen=True, eq=False)
class UpdateResult:
    """The posterior and how it was reached.

    state, P : the posterior state and its (19, 19) covariance
    iterations : Gauss-Newton iterations run
    converged : the last step was below the tolerances
    n_measurements : residuals used in the last iteration
    information : (6,) eigenvalues of the measurements' pose information A (last iteration, scaled)
    degenerate : (K, 6) the pose directions (unit rows, rotation then position) that kept their prior
    nis : mean normalised squared residual r^2 / s^2 at the last linearisation (about 1 when the
        noise model holds; far above it, the filter is not explaining its measurements)
    """

    state: NavState
    P: np.ndarray
    iterations: int
    converged: bool
    n_measurements: int
    information: np.ndarray
    degenerate: np.ndarray
    nis: float = float("nan")


class IteratedUpdate:
    """The ESIKF measurement update on the pose block.

    Parameters
    ----------
    max_iterations : re-matching Gauss-Newton iterations at most
    rotation_tolerance : rad, converged when a step rotates less than this ...
    position_tolerance : m, ... and moves less than this
    min_information : 1/m^2, information below which a pose direction is degenerate and
        keeps its prior (rotations counted as displacements at the scan's lever arm);
        1e3 is one residual of 3 cm sigma
    min_information_ratio : a direction with less than this times the strongest
        direction's information is degenerate too
    """

    def __init__(self, *, max_iterations: int = 5, rotation_tolerance: float = 1.7e-4,
                 position_tolerance: float = 1.5e-4, min_information: float = 1e3,
                 min_information_ratio: float = 1e-5):
        self.max_iterations = int(max_iterations)
        self.rotation_tolerance = float(rotation_tolerance)
        self.position_tolerance = float(position_tolerance)
        self.min_information = float(min_information)
        self.min_information_ratio = float(min_information_ratio)

    def update(self, prior: NavState, P: np.ndarray, model: PoseMeasurement) -> UpdateResult:
        """The posterior of ``prior`` with covariance ``P`` (19, 19) given ``model``'s measurements."""
        P = np.asarray(P, dtype=np.float64)
        if P.shape != (DIM, DIM):
            raise ValueError(f"P must be ({DIM}, {DIM}), got {P.shape}")
        P_pose = P[POSE, POSE]
        P_cols = P[:, POSE]
        x = prior
        A = np.zeros((6, 6))
        S = np.eye(6)
        eig = np.zeros(6)
        degenerate = np.zeros((0, 6))
        converged, n, iterations, nis = False, 0, 0, float("nan")
        for iterations in range(1, self.max_iterations + 1):
            lin = model.linearise(x, P_pose)                     # re-match and linearise at the iterate
            n = len(lin)
            W = 1.0 / lin.variances
            nis = float(np.mean(lin.residuals**2 * W)) if n else float("nan")
            A = lin.H.T @ (W[:, None] * lin.H)                   # information of the measurements
            b = lin.H.T @ (W * lin.residuals)
            A, b, eig, degenerate = self._keep_observed(A, b)    # weak directions keep their prior
            dx0 = x.boxminus(prior)                              # the iterate relative to the prior
            S = np.linalg.inv(np.eye(6) + P_pose @ A)
            AS = A @ S
            step = -P_cols @ (b - AS @ (P_pose @ b)) - dx0 + P_cols @ (AS @ dx0[POSE])
            x = x.boxplus(step)
            if (np.linalg.norm(step[ROT]) < self.rotation_tolerance
                    and np.linalg.norm(step[POS]) < self.position_tolerance):
                converged = True
                break
        P_post = P - P_cols @ (A @ S) @ P_cols.T                 # (P^-1 + A)^-1 by Woodbury
        return UpdateResult(x, 0.5 * (P_post + P_post.T), iterations, converged, n, eig, degenerate, nis)

    def _keep_observed(self, A: np.ndarray, b: np.ndarray):
        """A and b restricted to the well-observed pose directions.

        Rotations are first scaled to displacements at the scan's own lever arm
        ``L = sqrt(tr A_rot / tr A_pos)`` (about the RMS range), so that rotation and
        translation information compare; a direction is weak when its information is
        below ``min_information`` or below ``min_information_ratio`` times the strongest.
        The ratio is what catches a single plane: its normals' noise gives the in-plane
        directions a small but nonzero information that only follows the noise.
        """
        A = 0.5 * (A + A.T)
        tr_pos = np.trace(A[3:, 3:])
        L = np.sqrt(np.trace(A[:3, :3]) / tr_pos) if tr_pos > 0 else 1.0
        D = np.r_[np.full(3, 1.0 / max(L, 1e-3)), np.ones(3)]        # rotation -> displacement at L
        eig, V = np.linalg.eigh(D[:, None] * A * D[None, :])
        weak = eig < max(self.min_information, self.min_information_ratio * eig.max())
        if not np.any(weak):
            return A, b, eig, np.zeros((0, 6))
        # with x = D u (u scaled), keep Pi = Vk Vk^T in u: A' = Q^T A Q, b' = Q^T b, Q = D Pi D^-1
        Vk = V[:, ~weak]
        Q = D[:, None] * (Vk @ Vk.T) / D[None, :]
        A_kept = Q.T @ A @ Q
        b_kept = Q.T @ b
        weak_dirs = (D[:, None] * V[:, weak]).T
        return A_kept, b_kept, eig, weak_dirs / np.linalg.norm(weak_dirs, axis=1, keepdims=True)
