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

With ``hold_matches`` the matching follows the iterate only while it moves: once an iterate
moves no point by more than the points' own noise (the median point sigma; a rotation moves the
farthest point most), the matches of that linearisation (points, planes, gate) are held for the
remaining iterates, so Gauss-Newton converges on a fixed, smooth cost instead of cycling as points
near a voxel face switch planes.

:func:`estimate_point_noise` measures the range and bearing noise from a scan itself: the
residual scatter of its points about well-fitted local planes, as a function of range and
incidence (for a scanner whose calibration does not state it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rocksight.mapping.esikf import PoseLinearisation
from rocksight.mapping.so3 import log as so3_log
from rocksight.mapping.state import NavState
from rocksight.mapping.voxel_map import PlaneMatches, VoxelMap, voxel_keys

__all__ = ["PointNoise", "PointToPlane", "estimate_point_noise"]


@dataclass(frozen=True)
class PointNoise:
    """A LiDAR's point noise measured from its scans (:func:`estimate_point_noise`).

    range_noise : m, 1-sigma along the ray; bearing_noise : rad, 1-sigma across it
    n_planes : the local planes the estimate rests on
    """

    range_noise: float
    bearing_noise: float
    n_planes: int


def estimate_point_noise(xyz_sensor: np.ndarray, *, voxel: float = 0.5, min_points: int = 12,
                         max_flatness: float = 0.3, min_planes: int = 100, outlier_ratio: float = 2.5,
                         iterations: int = 4) -> PointNoise | None:
    """The range and bearing noise of a scan from its points' scatter about well-fitted local planes.

    The points of each ``voxel`` (sensor frame) with at least ``min_points`` get a plane fit
    (principal axes); it is kept when it is flat (smallest axis within ``max_flatness`` of the
    middle one, the middle one at least 15 % of the voxel). A point at range r whose ray meets
    the plane's normal at ``cos a`` lies off the plane by a variance of (the covariance of
    :func:`~rocksight.mapping.voxel_map.point_covariances` projected on the normal)::

        e^2 ~ s_r^2 cos^2 a + s_b^2 r^2 sin^2 a

    so the planes' mean squared residuals (corrected for the fit's 3 degrees of freedom) are
    linear in ``(s_r^2, s_b^2)``, the range-independent along-ray part and the across-ray part
    growing with range: a non-negative least-squares fit, each plane weighted by its estimate's
    relative precision, separates them. Surfaces that are not flat on the voxel's scale (rock,
    vegetation) scatter more than the noise: planes beyond ``outlier_ratio`` times the fit's
    prediction are dropped and the fit repeated (``iterations`` times). A plane near a voxel
    face parallel to it would have its noise band cut by the face (too small a scatter): two
    grids half a voxel apart are fitted, and a plane counts only from the grid where its centre
    is in the middle half of the voxel along every axis its normal is near (``|n_j| > 0.5``).

    Parameters
    ----------
    xyz_sensor : (N, 3) float64, m, one scan in the LiDAR frame (range-filtered, not downsampled)

    Returns
    -------
    The estimate, or None when fewer than ``min_planes`` flat planes support it: with fewer the two
    parts are not separated (measured on the simulator's 16-20k point sweeps, 19-60 planes: range
    noise 2.3-2.8 cm for the true 2, bearing 0.08-0.48 deg for the true 0).
    """
    from scipy.optimize import nnls

    xyz = np.asarray(xyz_sensor, dtype=np.float64)
    xyz = xyz[np.linalg.norm(xyz, axis=1) > 0]
    fits = [_plane_scatter(xyz, voxel, offset, min_points, max_flatness) for offset in (0.0, 0.5 * voxel)]
    y = np.concatenate([f[0] for f in fits])
    X = np.concatenate([f[1] for f in fits])
    k = np.concatenate([f[2] for f in fits])
    if len(y) < min_planes:
        return None
    use, predicted = np.ones(len(y), dtype=bool), np.full(len(y), np.median(y))
    for _ in range(iterations):
        # weighted by 1 / the standard error the model predicts (not the observed one: that favours the low)
        w = np.sqrt(k[use] - 3.0) / np.maximum(predicted[use], 1e-18)
        coef, _ = nnls(X[use] * w[:, None], y[use] * w)
        predicted = X @ coef
        use = y <= outlier_ratio * predicted
        if np.count_nonzero(use) < min_planes:
            return None
    return PointNoise(float(np.sqrt(coef[0])), float(np.sqrt(coef[1])), int(np.count_nonzero(use)))


def _plane_scatter(xyz: np.ndarray, voxel: float, offset: float, min_points: int,
                   max_flatness: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The flat planes of one grid: (P,) mean squared residual, (P, 2) its regressors, (P,) points."""
    cell = np.floor((xyz + offset) / voxel)
    _, inverse, counts = np.unique(voxel_keys(xyz + offset, voxel), return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    dense = counts[inverse] >= min_points
    empty = np.zeros(0), np.zeros((0, 2)), np.zeros(0)
    if not dense.any():
        return empty
    _, group, k = np.unique(inverse[dense], return_inverse=True, return_counts=True)
    order = np.argsort(group.ravel(), kind="stable")
    xyz, cell, group = xyz[dense][order], cell[dense][order], group.ravel()[order]
    starts = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
    centre = np.add.reduceat(xyz, starts, axis=0) / k[:, None]
    d = xyz - centre[group]
    scatter = np.add.reduceat(d[:, :, None] * d[:, None, :], starts, axis=0) / k[:, None, None]
    lam, U = np.linalg.eigh(scatter)
    normal = U[:, :, 0]
    inside = (centre + offset) / voxel - cell[starts]                  # the centre within its voxel, 0..1
    middle = (np.abs(inside - 0.5) <= 0.25) | (np.abs(normal) <= 0.5)
    flat = (lam[:, 0] < max_flatness**2 * lam[:, 1]) & (lam[:, 1] > (0.15 * voxel) ** 2) & middle.all(axis=1)
    n = normal[group]
    r = np.linalg.norm(xyz, axis=1)
    e2 = np.einsum("ki,ki->k", d, n) ** 2
    cos2 = (np.einsum("ki,ki->k", xyz, n) / r) ** 2
    y = np.add.reduceat(e2, starts) / (k - 3.0)                                  # unbiased mean square
    X = np.c_[np.add.reduceat(cos2, starts), np.add.reduceat(r**2 * (1.0 - cos2), starts)] / k[:, None]
    return y[flat], X[flat], k[flat].astype(np.float64)


class PointToPlane:
    """Point-to-plane residuals of one scan against a voxel map.

    Parameters
    ----------
    voxel_map : the map's planes (world frame)
    points_body : (N, 3) float64, m, the scan in the body (IMU) frame at the state's time
    cov_body : (N, 3, 3) float64, m^2, each point's covariance in the body frame
    gate_sigmas : matches with |r| beyond this many innovation sigmas are dropped
    shared_plane_errors : weight the matches of one plane as sharing its error (see the module)
    hold_matches : hold the matches once the iterates settle within the points' noise (see the module)
    """

    def __init__(self, voxel_map: VoxelMap, points_body: np.ndarray, cov_body: np.ndarray, *,
                 gate_sigmas: float = 3.0, shared_plane_errors: bool = False, hold_matches: bool = False):
        self.shared_plane_errors = bool(shared_plane_errors)
        self.hold_matches = bool(hold_matches)
        self._last: NavState | None = None
        self._frozen: PlaneMatches | None = None

        self.voxel_map = voxel_map
        self.points_body = np.asarray(points_body, dtype=np.float64)
        self.cov_body = np.asarray(cov_body, dtype=np.float64)
        self.gate_sigmas = float(gate_sigmas)
        self.matched = np.zeros(0, np.int64)   # indices of the points used at the last linearisation
        if self.hold_matches:
            # m: the farthest point (how far a rotation moves a point) and the median point noise
            squared = np.einsum("ki,ki->k", self.points_body, self.points_body)
            self._reach = float(np.sqrt(np.max(squared, initial=0.0)))
            traces = np.trace(self.cov_body, axis1=1, axis2=2)
            self._noise = float(np.sqrt(np.median(traces))) if len(traces) else 0.0

    def linearise(self, state: NavState, P_pose: np.ndarray) -> PoseLinearisation:
        R, p = state.R, state.p
        p_world = self.points_body @ R.T + p                               # scan into the world
        settled = False
        if self.hold_matches and self._frozen is None and self._last is not None:
            # the iterate moved no point by more than the points' own noise: the matching can change
            # only for points within their noise of a voxel face, so hold the matches from here on
            move = np.linalg.norm(so3_log(self._last.R.T @ R)) * self._reach + np.linalg.norm(p - self._last.p)
            settled = move < self._noise
        self._last = state
        frozen = self._frozen is not None
        if frozen:
            m = self._frozen                                                # the last re-matching's planes
        else:
            m = self.voxel_map.match(p_world)                               # the plane of each point's voxel
        pb, pw, n, q = self.points_body[m.index], p_world[m.index], m.normal, m.centre
        r = np.einsum("ki,ki->k", n, pw - q)                                # (2.1) point-to-plane distance
        J_nq = np.concatenate([pw - q, -n], axis=1)                         # dr / d(n, q)
        Rt_n = n @ R                                                        # R^T n, per row
        var_plane = np.einsum("ki,kij,kj->k", J_nq, m.cov, J_nq)           # plane uncertainty
        var = var_plane + np.einsum("ki,kij,kj->k", Rt_n, self.cov_body[m.index], Rt_n)   # + point's
        H = np.concatenate([np.cross(pb, Rt_n), n], axis=1)                 # dr / d(dtheta, dp)
        if frozen:
            keep = slice(None)                                              # held: gated when they were matched
        else:
            innovation = var + np.einsum("ki,ij,kj->k", H, P_pose, H)
            keep = np.abs(r) <= self.gate_sigmas * np.sqrt(innovation)      # association gate
            if settled:                                                     # hold these matches from now on
                self._frozen = PlaneMatches(m.index[keep], m.normal[keep], m.centre[keep], m.cov[keep],
                                            None if m.row is None else m.row[keep])
        self.matched = m.index[keep]
        if self.shared_plane_errors:                                        # a plane's k matches share its error
            _, inverse, counts = np.unique(m.row[keep], return_inverse=True, return_counts=True)
            var = var[keep] + (counts[inverse] - 1) * var_plane[keep]
        else:
            var = var[keep]
        return PoseLinearisation(r[keep], H[keep], np.maximum(var, 1e-12))
