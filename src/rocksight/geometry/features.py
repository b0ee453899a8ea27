"""Per-point PCA features over radius neighbourhoods (paper 2.8-2.10) and chromaticity.

``covariance_features`` is shared by the segmenter (density, normals,
roughness sigma^2) and the sampling-pose planner (its curvature kappa of
2.15-2.16 is the same ratio lambda3 / (lambda1 + lambda2 + lambda3)); keep its
name and signature stable.

Everything is vectorised: the neighbourhood sums of x and x x^T are sparse
matrix products with the radius graph, and the 3x3 eigenproblems are one
batched ``numpy.linalg.eigh``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rocksight.geometry.neighbors import RadiusGraph, check_points, half_adjacency, radius_graph


@dataclass(frozen=True, eq=False)
class PointFeatures:
    """PCA features of each point's radius-r neighbourhood.

    Attributes
    ----------
    radius : float, metres (the cloud's units)
    density : (N,) int64
        rho (2.8): points within ``radius``, the point itself included.
    normals : (N, 3) float64
        n = v3 (2.9), the unit eigenvector of the smallest eigenvalue, signed
        so that n_z >= 0 (PCA normals have no sign; this makes them
        deterministic, not "outward"). (0, 0, 1) where fewer than 3 points.
    eigenvalues : (N, 3) float64, metres^2
        lambda1 >= lambda2 >= lambda3 >= 0 of the covariance (2.9), 1/k-normalised.
    roughness : (N,) float64
        sigma^2 = lambda3 / (lambda1 + lambda2 + lambda3) (2.10), in [0, 1/3];
        0 where the neighbourhood has no spread.
    """

    radius: float
    density: np.ndarray
    normals: np.ndarray
    eigenvalues: np.ndarray
    roughness: np.ndarray

    @property
    def valid(self) -> np.ndarray:
        """(N,) bool: neighbourhoods with at least 3 points, where a normal is defined."""
        return self.density >= 3

    @property
    def linearity(self) -> np.ndarray:
        """(N,) float64: (lambda1 - lambda2) / lambda1, 1 on a line, 0 on a plane or blob."""
        l1 = self.eigenvalues[:, 0]
        return np.divide(l1 - self.eigenvalues[:, 1], l1, out=np.zeros_like(l1), where=l1 > 0)


def covariance_features(xyz: np.ndarray, radius: float, *, graph: RadiusGraph | None = None) -> PointFeatures:
    """Density, PCA normal, eigenvalues and roughness of every point's radius neighbourhood.

    Parameters
    ----------
    xyz : (N, 3) float64, finite, metres (any unit works; outputs follow it)
    radius : float, > 0
        Neighbourhood radius r of (2.8).
    graph : RadiusGraph, optional
        A radius graph of ``xyz`` at ``radius`` already built (reused, not rebuilt).

    Returns
    -------
    PointFeatures
    """
    xyz = check_points(xyz)
    n = len(xyz)
    if graph is None:
        graph = radius_graph(xyz, radius)
    elif graph.n_points != n:
        raise ValueError(f"graph has {graph.n_points} points, cloud has {n}")
    if n == 0:
        return PointFeatures(float(radius), np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))

    # Centre on the cloud's centroid first: x x^T of coordinates like 6e5 m
    # would otherwise leave no significant digits for a 1e-4 m^2 covariance.
    centred = xyz - xyz.mean(axis=0)
    x, y, z = centred.T
    moments = np.column_stack([x, y, z, x * x, y * y, z * z, x * y, x * z, y * z])
    upper = half_adjacency(graph.pairs, n)  # A = U + U^T
    # Sums over N_i including p_i itself (A + I) @ moments.
    sums = upper @ moments + upper.T @ moments + moments
    density = graph.degree() + 1
    mean = sums / density[:, None]
    mx, my, mz = mean[:, 0], mean[:, 1], mean[:, 2]
    cov = np.empty((n, 3, 3))
    cov[:, 0, 0] = mean[:, 3] - mx * mx
    cov[:, 1, 1] = mean[:, 4] - my * my
    cov[:, 2, 2] = mean[:, 5] - mz * mz
    cov[:, 0, 1] = cov[:, 1, 0] = mean[:, 6] - mx * my
    cov[:, 0, 2] = cov[:, 2, 0] = mean[:, 7] - mx * mz
    cov[:, 1, 2] = cov[:, 2, 1] = mean[:, 8] - my * mz
    values, normals = symmetric_eigen3(cov)  # lambda1 >= lambda2 >= lambda3, v3
    values = np.clip(values, 0.0, None)
    normals[normals[:, 2] < 0] *= -1.0
    degenerate = density < 3
    normals[degenerate] = (0.0, 0.0, 1.0)
    total = values.sum(axis=1)
    roughness = np.divide(values[:, 2], total, out=np.zeros(n), where=total > 0)
    return PointFeatures(float(radius), density.astype(np.int64), normals, values, roughness)


def symmetric_eigen3(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (descending) and the smallest eigenvalue's unit eigenvector of 3x3 symmetric matrices.

    Closed form (trigonometric solution of the characteristic cubic; the
    eigenvector is the largest cross product of two rows of ``M - lambda3 I``),
    about 5x faster than ``numpy.linalg.eigh`` on millions of matrices. Rows
    where that cross product is ill-conditioned (lambda3 close to lambda2, e.g.
    points on a line) are solved again with ``eigh``.

    Parameters
    ----------
    cov : (N, 3, 3) float64, symmetric

    Returns
    -------
    values : (N, 3) float64, lambda1 >= lambda2 >= lambda3
    v3 : (N, 3) float64, unit
    """
    a00, a11, a22 = cov[:, 0, 0], cov[:, 1, 1], cov[:, 2, 2]
    a01, a02, a12 = cov[:, 0, 1], cov[:, 0, 2], cov[:, 1, 2]
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * (a01 * a01 + a02 * a02 + a12 * a12)
    p = np.sqrt(p2 / 6.0)
    safe = np.where(p > 0, p, 1.0)
    det = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02))
    r = np.clip(det / (2.0 * safe**3), -1.0, 1.0)
    phi = np.arccos(r) / 3.0
    l1 = q + 2.0 * p * np.cos(phi)
    l3 = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    l2 = 3.0 * q - l1 - l3
    values = np.column_stack([l1, l2, l3])
    # v3 is orthogonal to the rows of M - l3 I: their largest cross product.
    rows = cov - l3[:, None, None] * np.eye(3)
    crosses = np.stack([np.cross(rows[:, 0], rows[:, 1]), np.cross(rows[:, 0], rows[:, 2]),
                        np.cross(rows[:, 1], rows[:, 2])], axis=1)
    norms2 = np.einsum("nij,nij->ni", crosses, crosses)
    best = np.argmax(norms2, axis=1)
    v3 = crosses[np.arange(len(cov)), best]
    n2 = norms2[np.arange(len(cov)), best]
    gap = (l2 - l3) * (l1 - l3)  # |cross| ~ (l1 - l3)(l2 - l3) when well conditioned
    ill = ~(n2 > (1e-6 * np.maximum(gap, 0.0)) ** 2) | ~(gap > 1e-12 * np.maximum(l1, 1e-300) ** 2)
    v3 = v3 / np.sqrt(np.where(n2 > 0, n2, 1.0))[:, None]
    if ill.any():
        w, v = np.linalg.eigh(cov[ill])
        values[ill] = w[:, ::-1]
        v3[ill] = v[:, :, 0]
    return values, v3


def chromaticity(rgb: np.ndarray) -> np.ndarray:
    """(N, 3) float64 chromaticity c = rgb / (r + g + b), invariant to shading intensity.

    Black pixels (r + g + b = 0) carry no hue: they get the neutral grey
    (1/3, 1/3, 1/3).

    Parameters
    ----------
    rgb : (N, 3) uint8 or float (any scale; only ratios matter)
    """
    rgb = np.asarray(rgb, dtype=np.float64)
    if rgb.ndim != 2 or rgb.shape[1] != 3:
        raise ValueError(f"rgb must have shape (N, 3), got {rgb.shape}")
    total = rgb.sum(axis=1, keepdims=True)
    out = np.full(rgb.shape, 1.0 / 3.0)
    np.divide(rgb, total, out=out, where=total > 0)
    return out
