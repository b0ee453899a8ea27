"""RANSAC plane fit (paper 2.18-2.19), refined by least squares on its inliers.

All hypotheses are scored at once: ``iterations`` random triples give
``iterations`` planes, and one (iterations, M) matrix of point-to-plane
distances counts their inliers. For an ROI of a few thousand points and a few
hundred hypotheses that is a single vectorised pass.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PlaneFit", "fit_plane_ransac", "fit_plane_lsq"]


@dataclass(frozen=True, eq=False)
class PlaneFit:
    """A plane n . x + d = 0 and how well the points support it.

    Attributes
    ----------
    normal : (3,) float64, unit (sign arbitrary: orient it afterwards)
    offset : float, metres
        d of n . x + d = 0.
    centroid : (3,) float64, metres
        Mean of the inliers (a point on the plane).
    inliers : (M,) bool
        Points within ``threshold`` of the refined plane.
    inlier_ratio : float
        Share of the M points that are inliers.
    rms : float, metres
        RMS distance of the inliers to the plane.
    """

    normal: np.ndarray
    offset: float
    centroid: np.ndarray
    inliers: np.ndarray
    inlier_ratio: float
    rms: float

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(M,) signed distance of points (M, 3) to the plane, metres."""
        return np.asarray(points, dtype=np.float64) @ self.normal + self.offset


def fit_plane_lsq(points: np.ndarray, weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Total-least-squares plane of (M, 3) points, M >= 3: (unit normal, centroid).

    The normal is the eigenvector of the smallest eigenvalue of the (weighted)
    covariance, so it minimises the sum of squared orthogonal distances.
    """
    p = np.asarray(points, dtype=np.float64)
    w = np.ones(len(p)) if weights is None else np.asarray(weights, dtype=np.float64)
    c = (w[:, None] * p).sum(axis=0) / w.sum()
    q = p - c
    cov = (w[:, None] * q).T @ q
    _, vectors = np.linalg.eigh(cov)
    return vectors[:, 0].copy(), c


def fit_plane_ransac(
    points: np.ndarray,
    threshold: float,
    *,
    iterations: int = 200,
    rng: np.random.Generator,
    refine_rounds: int = 2,
) -> PlaneFit:
    """Fit a plane to (M, 3) points robustly.

    1. ``iterations`` random triples give candidate planes (2.19); the one with
       the most points within ``threshold`` (2.18) wins (ties: lower sum of
       truncated squared distances, MSAC).
    2. The plane is re-fitted by total least squares on its inliers, and the
       inliers re-selected, ``refine_rounds`` times.

    Parameters
    ----------
    points : (M, 3) float64, metres, M >= 3
    threshold : float, metres
        Inlier distance tau.
    iterations : int
        Number of random hypotheses.
    rng : numpy.random.Generator
    refine_rounds : int

    Returns
    -------
    PlaneFit
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must be (M, 3), got {p.shape}")
    m = len(p)
    if m < 3:
        raise ValueError(f"a plane needs at least 3 points, got {m}")
    if threshold <= 0:
        raise ValueError(f"threshold must be > 0, got {threshold}")
    # Work relative to the centroid: better conditioned distances.
    origin = p.mean(axis=0)
    q = p - origin

    k = max(1, int(iterations))
    # Three distinct indices per hypothesis (vectorised, no rejection loop).
    i0 = rng.integers(0, m, size=k)
    i1 = (i0 + rng.integers(1, m, size=k)) % m
    i2 = rng.integers(0, m - 2, size=k) if m > 3 else np.zeros(k, dtype=np.int64)
    lo, hi = np.minimum(i0, i1), np.maximum(i0, i1)
    i2 = i2 + (i2 >= lo) + ((i2 + (i2 >= lo)) >= hi)
    if m == 3:
        i2 = 3 - i0 - i1
    normals = np.cross(q[i1] - q[i0], q[i2] - q[i0])
    norm = np.linalg.norm(normals, axis=1)
    ok = norm > 1e-12
    if not np.any(ok):
        normals = fit_plane_lsq(q)[0][None, :]
        d = np.zeros(1)
    else:
        normals = normals[ok] / norm[ok, None]
        d = -np.einsum("ij,ij->i", normals, q[i0[ok]])
    dist = np.abs(q @ normals.T + d)  # (M, K)
    inside = dist < threshold
    counts = inside.sum(axis=0)
    cost = np.minimum(dist, threshold) ** 2
    best_count = counts.max()
    tied = np.flatnonzero(counts == best_count)
    best = tied[np.argmin(cost[:, tied].sum(axis=0))]
    inliers = inside[:, best]
    n = normals[best]
    c = np.zeros(3)
    for _ in range(max(0, int(refine_rounds))):
        if inliers.sum() < 3:
            break
        n, c = fit_plane_lsq(q[inliers])
        inliers = np.abs((q - c) @ n) < threshold
    if refine_rounds <= 0:
        c = q[inliers].mean(axis=0) if inliers.any() else np.zeros(3)
        c = c - ((c @ n) + d[best]) * n
    resid = (q[inliers] - c) @ n
    centroid = c + origin
    return PlaneFit(
        normal=n,
        offset=float(-n @ centroid),
        centroid=centroid,
        inliers=inliers,
        inlier_ratio=float(inliers.mean()),
        rms=float(np.sqrt(np.mean(resid**2))) if resid.size else float("nan"),
    )
