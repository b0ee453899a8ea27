"""Per-point PCA features over radius neighbourhoods (paper 2.8-2.10) and chromaticity.

``covariance_features`` is shared by the segmenter (density, normals,
roughness sigma^2) and the sampling-pose planner (its curvature kappa of
2.15-2.16 is the same ratio lambda3 / (lambda1 + lambda2 + lambda3)); keep its
name and signature stable.

Everything is vectorised: the neighbourhood sums of x and x x^T are sparse
matrix products with the radius graph (``neighbors.neighbourhood_sums``), and
the 3x3 eigenproblems are solved in closed form on the arrays of their 6
distinct entries (``numpy.linalg.eigh`` only for the few ill-conditioned ones).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rocksight import _kernels
from rocksight.geometry.neighbors import (
    RadiusGraph,
    check_points,
    neighbourhood_sums,
    radius_graph,
)

# Points per chunk of the closed-form eigen solver.
_CHUNK = 8192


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
    centred = xyz - [xyz[:, d].mean() for d in range(3)]  # per column: mean(axis=0) of (N, 3) is slow
    sums = _compiled_sums(centred, graph)
    if sums is None:
        sums = _moment_sums(centred, graph)
    count = sums[:, 9]  # exact: a sum of ones
    density = count.astype(np.int64)
    solved = _compiled_eigen(sums)
    if solved is not None:
        values, normals = solved
    else:
        values = np.empty((n, 3))
        normals = np.empty((n, 3))
        # In chunks that keep the eigen solver's ~40 temporaries in cache (2x faster, and no 40 x N floats)
        for s in range(0, n, _CHUNK):
            mean = sums[s:s + _CHUNK, :9] / count[s:s + _CHUNK, None]
            mx, my, mz = mean[:, 0], mean[:, 1], mean[:, 2]
            values[s:s + _CHUNK], normals[s:s + _CHUNK] = _eigen3(
                mean[:, 3] - mx * mx, mean[:, 4] - my * my, mean[:, 5] - mz * mz,
                mean[:, 6] - mx * my, mean[:, 7] - mx * mz, mean[:, 8] - my * mz)
    np.clip(values, 0.0, None, out=values)  # lambda1 >= lambda2 >= lambda3 >= 0, v3
    normals[normals[:, 2] < 0] *= -1.0
    degenerate = density < 3
    normals[degenerate] = (0.0, 0.0, 1.0)
    total = values[:, 0] + values[:, 1] + values[:, 2]  # sum(axis=1)'s order and bits, ~7x faster on (N, 3)
    roughness = np.divide(values[:, 2], total, out=np.zeros(n), where=total > 0)
    return PointFeatures(float(radius), density, normals, values, roughness)


def _moment_sums(centred: np.ndarray, graph: RadiusGraph) -> np.ndarray:
    """(N, 10) sums of [x, y, z, xx, yy, zz, xy, xz, yz, 1] over each point's neighbourhood, itself included."""
    n = len(centred)
    x, y, z = centred.T
    # x, y, z, the 6 distinct products, and 1 (its neighbourhood sum is the density)
    moments = np.empty((n, 10))
    moments[:, :3] = centred
    np.multiply(x, x, out=moments[:, 3])
    np.multiply(y, y, out=moments[:, 4])
    np.multiply(z, z, out=moments[:, 5])
    np.multiply(x, y, out=moments[:, 6])
    np.multiply(x, z, out=moments[:, 7])
    np.multiply(y, z, out=moments[:, 8])
    moments[:, 9] = 1.0
    # Sums over N_i including p_i itself (A + I) @ moments, A = U + U^T.
    return neighbourhood_sums(graph.pairs, n, moments, row_starts=graph.row_starts)


def _compiled_sums(centred: np.ndarray, graph: RadiusGraph) -> np.ndarray | None:
    """:func:`_moment_sums` by the compiled kernel (the same sums in the same order), or None."""
    pairs, starts = graph.pairs, graph.row_starts
    if (not _kernels.available() or starts is None or len(starts) != graph.n_points + 1 or pairs.dtype != np.int32
            or starts[-1] != len(pairs)):
        return None
    return _kernels.moment_sums(np.ascontiguousarray(centred), starts, pairs[:, 1])


def _compiled_eigen(sums: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`_eigen3` of the covariances of the moment sums by the compiled kernels, the same bits, or None.

    The kernels do its arithmetic (the same expressions in the same order); the
    power, arccos and cos stay numpy's, whose results differ from C's libm on
    some CPUs (numpy's own SIMD routines).
    """
    prep = _kernels.eigen_prep(sums)
    if prep is None:
        return None
    work, safe, det = prep
    r = np.clip(det / (2.0 * safe**3), -1.0, 1.0)
    phi = np.arccos(r) / 3.0
    values, v3, ill = _kernels.eigen_finish(work, np.cos(phi), np.cos(phi + 2.0 * np.pi / 3.0))
    if ill.any():
        _eigh_rows(*(work[:, j] for j in range(6)), ill, values, v3)
    return values, v3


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
    cov = np.asarray(cov, dtype=np.float64)
    return _eigen3(cov[:, 0, 0], cov[:, 1, 1], cov[:, 2, 2], cov[:, 0, 1], cov[:, 0, 2], cov[:, 1, 2])


def _eigen3(a00, a11, a22, a01, a02, a12) -> tuple[np.ndarray, np.ndarray]:
    """:func:`symmetric_eigen3` of the matrices given by their 6 distinct entries, each (N,) float64.

    Works on the entry arrays directly (no (N, 3, 3) temporaries): the cross
    products of the rows of ``B = M - lambda3 I`` are, up to sign, the columns
    of its adjugate, whose 6 distinct entries are 2x2 minors of ``B``.
    """
    n = len(a00)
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
    values = np.empty((n, 3))
    values[:, 0], values[:, 1], values[:, 2] = l1, l2, l3
    # v3 is orthogonal to the rows r0, r1, r2 of B = M - l3 I: their largest cross product.
    c0, c1, c2 = a00 - l3, a11 - l3, a22 - l3
    # r0 x r1, r0 x r2, r1 x r2 (the order ties are broken in), written out
    x01, y01, z01 = a01 * a12 - a02 * c1, a02 * a01 - c0 * a12, c0 * c1 - a01 * a01
    x02, y02, z02 = a01 * c2 - a02 * a12, a02 * a02 - c0 * c2, -y01
    x12, y12, z12 = c1 * c2 - a12 * a12, -x02, x01
    n01 = x01 * x01 + y01 * y01 + z01 * z01
    n02 = x02 * x02 + y02 * y02 + z02 * z02
    n12 = x12 * x12 + y12 * y12 + z12 * z12
    first = (n01 >= n02) & (n01 >= n12)
    second = ~first & (n02 >= n12)
    v3 = np.empty((n, 3))
    v3[:, 0] = np.where(first, x01, np.where(second, x02, x12))
    v3[:, 1] = np.where(first, y01, np.where(second, y02, y12))
    v3[:, 2] = np.where(first, z01, np.where(second, z02, z12))
    n2 = np.where(first, n01, np.where(second, n02, n12))
    gap = (l2 - l3) * (l1 - l3)  # |cross| ~ (l1 - l3)(l2 - l3) when well conditioned
    ill = ~(n2 > (1e-6 * np.maximum(gap, 0.0)) ** 2) | ~(gap > 1e-12 * np.maximum(l1, 1e-300) ** 2)
    v3 /= np.sqrt(np.where(n2 > 0, n2, 1.0))[:, None]
    if ill.any():
        _eigh_rows(a00, a11, a22, a01, a02, a12, ill, values, v3)
    return values, v3


def _eigh_rows(a00, a11, a22, a01, a02, a12, ill, values, v3) -> None:
    """``values[ill]``, ``v3[ill]`` solved again by ``numpy.linalg.eigh`` (the ill-conditioned rows)."""
    cov = np.empty((int(ill.sum()), 3, 3))
    cov[:, 0, 0], cov[:, 1, 1], cov[:, 2, 2] = a00[ill], a11[ill], a22[ill]
    cov[:, 0, 1] = cov[:, 1, 0] = a01[ill]
    cov[:, 0, 2] = cov[:, 2, 0] = a02[ill]
    cov[:, 1, 2] = cov[:, 2, 1] = a12[ill]
    w, v = np.linalg.eigh(cov)
    values[ill] = w[:, ::-1]
    v3[ill] = v[:, :, 0]


def chromaticity(rgb: np.ndarray) -> np.ndarray:
    """(N, 3) float64 chromaticity c = rgb / (r + g + b), invariant to shading intensity.

    Black pixels (r + g + b = 0) carry no hue: they get the neutral grey
    (1/3, 1/3, 1/3).

    Parameters
    ----------
    rgb : (N, 3) uint8 or float (any scale; only ratios matter)
    """
    rgb = np.asarray(rgb)
    if rgb.ndim != 2 or rgb.shape[1] != 3:
        raise ValueError(f"rgb must have shape (N, 3), got {rgb.shape}")
    if rgb.dtype == np.uint8:  # (a cloud's colour) integer sums: exact in any order, the same bits as below
        f = rgb.astype(np.float64)
        total = f[:, 0] + f[:, 1]
        total += f[:, 2]
        with np.errstate(invalid="ignore"):
            out = f / total[:, None]  # 0 / 0 (black) -> NaN, replaced by the neutral grey
        out[total == 0] = 1.0 / 3.0
        return out
    rgb = rgb.astype(np.float64)
    total = rgb.sum(axis=1, keepdims=True)
    out = np.full(rgb.shape, 1.0 / 3.0)
    np.divide(rgb, total, out=out, where=total > 0)
    return out
