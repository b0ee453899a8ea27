"""The LiDAR point-to-plane measurement of the ESIKF (paper (2.1)-(2.2)).

Each (deskewed, downsampled) scan point ``p_b`` in the body frame goes to the
world with the iterate's pose, ``p_w = R p_b + p``, finds the plane ``(n, q)``
of its voxel, and contributes the residual ``r = n^T (p_w - q)`` with variance
(VoxelMap)::

    s^2 = J_nq Sigma_nq J_nq^T + n^T R Sigma_b R^T n,    J_nq = [ (p_w - q)^T, -n^T ]

from the plane's and the point's own uncertainty, and the Jacobian
``dr/d(dtheta, dp) = [ (p_b x R^T n)^T, n^T ]`` (rotation perturbed on the right).
A match is kept when ``|r|`` is within ``gate_sigmas`` of the innovation's
standard deviation ``sqrt(s^2 + h P_pose h^T)``: the prior pose uncertainty
widens the gate, so a large initial error still finds its planes.

With ``shared_plane_errors`` the k matches of one plane are weighted as sharing its
error: each residual's variance is ``s_pt^2 + k s_plane^2`` (for a common error of
variance ``c`` under independent noise ``d``, k points then carry ``k / (d + k c)``, the
exact information of their common mode), so a plane counts once, not k times: a
weak direction that only the planes' own tilts observe is not over-trusted.
"""

from __future__ import annotations

import numpy as np

from rocksight.mapping.esikf import PoseLinearisation
from rocksight.mapping.state import NavState
from rocksight.mapping.voxel_map import VoxelMap

__all__ = ["PointToPlane"]


class PointToPlane:
    """Point-to-plane residuals of one scan against a voxel map.

    Parameters
    ----------
    voxel_map : the map's planes (world frame)
    points_body : (N, 3) float64, m, the scan in the body (IMU) frame at the state's time
    cov_body : (N, 3, 3) float64, m^2, each point's covariance in the body frame
    gate_sigmas : matches with |r| beyond this many innovation sigmas are dropped
    shared_plane_errors : weight the matches of one plane as sharing its error (see the module)
    """

    def __init__(self, voxel_map: VoxelMap, points_body: np.ndarray, cov_body: np.ndarray, *,
                 gate_sigmas: float = 3.0, shared_plane_errors: bool = False):
        self.shared_plane_errors = bool(shared_plane_errors)
        self.voxel_map = voxel_map
        self.points_body = np.asarray(points_body, dtype=np.float64)
        self.cov_body = np.asarray(cov_body, dtype=np.float64)
        self.gate_sigmas = float(gate_sigmas)
        self.matched = np.zeros(0, np.int64)   # indices of the points used at the last linearisation

    def linearise(self, state: NavState, P_pose: np.ndarray) -> PoseLinearisation:
        R, p = state.R, state.p
        p_world = self.points_body @ R.T + p                               # scan into the world
        m = self.voxel_map.match(p_world)                                   # the plane of each point's voxel
        pb, pw, n, q = self.points_body[m.index], p_world[m.index], m.normal, m.centre
        r = np.einsum("ki,ki->k", n, pw - q)                                # (2.1) point-to-plane distance
        J_nq = np.concatenate([pw - q, -n], axis=1)                         # dr / d(n, q)
        Rt_n = n @ R                                                        # R^T n, per row
        var_plane = np.einsum("ki,kij,kj->k", J_nq, m.cov, J_nq)           # plane uncertainty
        var = var_plane + np.einsum("ki,kij,kj->k", Rt_n, self.cov_body[m.index], Rt_n)   # + point's
        H = np.concatenate([np.cross(pb, Rt_n), n], axis=1)                 # dr / d(dtheta, dp)
        innovation = var + np.einsum("ki,ij,kj->k", H, P_pose, H)
        keep = np.abs(r) <= self.gate_sigmas * np.sqrt(innovation)          # association gate
        self.matched = m.index[keep]
        if self.shared_plane_errors:                                        # a plane's k matches share its error
            _, inverse, counts = np.unique(m.row[keep], return_inverse=True, return_counts=True)
            var = var[keep] + (counts[inverse] - 1) * var_plane[keep]
        else:
            var = var[keep]
        return PoseLinearisation(r[keep], H[keep], np.maximum(var, 1e-12))
