"""Sampling-point candidates of one rock cluster (paper 2.15-2.16).

High-curvature spots (edges, ridges, bumps) break more easily under an
impact, so the candidates are the top ``top_fraction`` of the cluster by PCA
curvature kappa = lambda_min / (lambda1 + lambda2 + lambda3); the initial
sampling point is the candidate nearest the cluster centroid (a central spot,
away from the silhouette where depth is least reliable), and the others follow
by distance to the centroid, thinned so two tried candidates are never closer
than ``spacing`` (ten neighbours of one failed spot would all fail alike).

Curvature is evaluated on a voxel grid of the cluster (voxel = radius / 3):
kappa over a 3 cm neighbourhood barely changes at a 1 cm scale, and a
100k-point close-range cluster becomes a few thousand voxel centroids. Each
candidate is then the measured point nearest its voxel centroid.

Seatable candidates (:func:`rank_seatable`, beyond the paper: the planner's
default ``candidate_policy``). A field sampler strikes where it can seat: a
locally flat patch on the rock, away from its edges and silhouette, that the
sensor sees well. The high-curvature spots above are exactly where it cannot
(a footprint there straddles a crease or the silhouette, and the mean normal
changes by degrees per millimetre, so even a good estimate is far from the
truth a millimetre away). The seatable candidates are the spots with a
complete neighbourhood (interior, not the silhouette: at least the cluster's
median voxel count within the curvature radius), seen within 60 deg of their
normal, in the upper half of the cluster's height span along gravity's up (the
rock stands out of the ground, so its upper half is rock even when growth has
let some soil into the cluster); of those, the flatter half (kappa at or below
their median), the most frontal first (the depth is best measured where the
surface faces the sensor), thinned by ``spacing``. The planner then fits the footprint of each and
strikes the one whose mean normal is best determined (lowest standard error,
measured from the fit's residuals), so the final choice rests on the
measurement, not on the curvature proxy. What fools it: a cluster that is
mostly soil with a raised soil mound, or a rock whose upper half has no flat
spot the size of the footprint (then the curvature candidates follow).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rocksight.geometry.features import covariance_features
from rocksight.geometry.neighbors import radius_graph
from rocksight.sampling.surface import tangent_frame

__all__ = ["Candidates", "SupportPlane", "curvature", "voxel_centroids", "rank_candidates", "rank_seatable",
           "support_envelope", "support_floor", "support_plane", "upper_floor"]


@dataclass(frozen=True, eq=False)
class Candidates:
    """Ranked candidates of one cluster.

    Attributes
    ----------
    index : (K,) int64
        Indices into the cluster's points, best first.
    kappa : (K,) float64
        Their curvature (2.16).
    centroid : (3,) float64
        Cluster centroid, metres.
    threshold : float
        kappa at the top-fraction cut.
    """

    index: np.ndarray
    kappa: np.ndarray
    centroid: np.ndarray
    threshold: float


def voxel_centroids(xyz: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """Centroids of the occupied voxels and each point's voxel.

    Returns
    -------
    centroids : (V, 3) float64
    inverse : (N,) int64, voxel of each point
    """
    ijk = np.floor((xyz - xyz.min(axis=0)) / voxel).astype(np.int64)
    dims = ijk.max(axis=0) + 1
    key = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    _, inverse = np.unique(key, return_inverse=True)
    inverse = inverse.ravel()
    counts = np.bincount(inverse).astype(np.float64)
    centroids = np.column_stack([np.bincount(inverse, weights=xyz[:, k]) for k in range(3)]) / counts[:, None]
    return centroids, inverse


def curvature(xyz: np.ndarray, radius: float, viewpoint: np.ndarray | None = None, *, return_density: bool = False):
    """PCA curvature kappa (2.16) and convexity at voxel centroids of ``xyz``.

    Parameters
    ----------
    xyz : (N, 3) float64, metres
    radius : float, metres
        Neighbourhood radius of the covariance (2.15).
    viewpoint : (3,) float64, optional
        Sensor position; orients the PCA normals outward (towards it) for the
        convexity sign. Default: the origin (a camera-frame cloud).

    Returns
    -------
    centroids : (V, 3) float64
    kappa : (V,) float64, in [0, 1/3]; 0 where a neighbourhood has fewer than 3 centroids
    convexity : (V,) float64, metres
        Height of each centroid above the mean of its neighbourhood along the
        outward normal: > 0 on a protrusion, < 0 in a groove or hollow.
    inverse : (N,) int64, voxel of each point

    With ``return_density``: (centroids, kappa, density (V,) neighbour counts incl. itself,
    valid (V,) bool, normals (V, 3) unsigned PCA normals, inverse) instead, without the convexity.
    """
    centroids, inverse = voxel_centroids(xyz, radius / 3.0)
    graph = radius_graph(centroids, radius)
    features = covariance_features(centroids, radius, graph=graph)
    kappa = np.where(features.valid, features.roughness, 0.0)
    if return_density:
        return centroids, kappa, features.density, features.valid, features.normals, inverse
    view = np.zeros(3) if viewpoint is None else np.asarray(viewpoint, dtype=np.float64)
    normals = features.normals * np.sign(np.einsum("ij,ij->i", features.normals, view - centroids))[:, None]
    # Neighbourhood means from the same pairs (bincount: no second sparse matrix).
    i, j = graph.pairs[:, 0], graph.pairs[:, 1]
    n = len(centroids)
    local = centroids - centroids.mean(axis=0)
    sums = local + np.column_stack([np.bincount(i, local[j, k], n) + np.bincount(j, local[i, k], n) for k in range(3)])
    mean = sums / features.density[:, None]
    convexity = np.einsum("ij,ij->i", local - mean, normals)
    return centroids, kappa, convexity, inverse


def rank_candidates(
    xyz: np.ndarray,
    *,
    radius: float,
    top_fraction: float,
    spacing: float,
    max_candidates: int,
    viewpoint: np.ndarray | None = None,
    convex_only: bool = True,
) -> Candidates:
    """The cluster's candidates, best first (see the module docstring).

    Parameters
    ----------
    xyz : (N, 3) float64, the cluster's points, metres
    radius : float, curvature radius, metres
    top_fraction : float in (0, 1]
    spacing : float, metres, least distance between two returned candidates
    max_candidates : int
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    centroid = xyz.mean(axis=0)
    centres, kappa, convexity, inverse = curvature(xyz, radius, viewpoint)
    k_top = max(1, int(np.ceil(top_fraction * len(centres))))
    order = np.argsort(-kappa, kind="stable")[:k_top]
    if convex_only and np.any(convexity[order] > 0):
        # Protrusions, not grooves: the paper's "棱角与凸起" (edges and bumps).
        order = order[convexity[order] > 0]
    threshold = float(kappa[order[-1]])
    # The candidate nearest the centroid first, the rest by distance to it.
    dist = np.linalg.norm(centres[order] - centroid, axis=1)
    order = order[np.argsort(dist, kind="stable")]
    kept_arr = _thin(centres, order, spacing, max_candidates)
    index = _snap(xyz, centres, inverse, kept_arr)
    return Candidates(index=index, kappa=kappa[kept_arr], centroid=centroid, threshold=threshold)


def _thin(centres: np.ndarray, order: np.ndarray, spacing: float, max_candidates: int) -> np.ndarray:
    """The voxels of ``order``, in order, skipping any closer than ``spacing`` to one already kept."""
    kept: list[int] = []
    for j in order:
        if len(kept) >= max_candidates:
            break
        if kept and np.min(np.linalg.norm(centres[kept] - centres[j], axis=1)) < spacing:
            continue
        kept.append(int(j))
    return np.asarray(kept, dtype=np.int64)


def _snap(xyz: np.ndarray, centres: np.ndarray, inverse: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """(K,) int64: for each kept voxel, the measured point of that voxel nearest its centroid."""
    index = np.empty(len(kept), dtype=np.int64)
    pool = np.flatnonzero(np.isin(inverse, kept))  # one pass over the cloud for all candidates
    for k, j in enumerate(kept):
        members = pool[inverse[pool] == j]
        index[k] = members[np.argmin(((xyz[members] - centres[j]) ** 2).sum(axis=1))]
    return index


def upper_floor(xyz: np.ndarray, up: np.ndarray, upper_share: float = 0.5) -> float:
    """Height along ``up`` (m, unit vector) above which a point is in the cluster's upper part: ``upper_share`` of
    the way from the 10th to the 95th percentile of the heights of ``xyz`` (N, 3). A rock stands out of the
    ground, so its cluster's upper part is rock even when growth has let soil round its foot into the
    cluster; fooled by a cluster that is mostly soil with a raised soil mound or a pebble on top."""
    lo, hi = np.percentile(np.asarray(xyz, dtype=np.float64) @ np.asarray(up, dtype=np.float64), [10.0, 95.0])
    return float(lo + upper_share * (hi - lo))


TOP_PERCENTILE = 99.0  # the cluster's top above its support: a rock may be a few per cent of a cluster grown into the soil


STANDING_SHARE = 0.5  # the part of a cluster standing out of the ground: above this share of its top


def support_floor(heights: np.ndarray, upper_share: float = STANDING_SHARE) -> float:
    """Height above the support surface (m) above which a point is on the part of its cluster standing out of
    the ground: ``upper_share`` of the cluster's top (``TOP_PERCENTILE`` of its heights) ``heights`` (N,) above the support.

    Physical property: a rock rests on the ground and rises above it, so the upper part of its cluster,
    measured from the ground, is rock; a soil sheet or a gravel spread grown together with it lies on the
    ground (within the ground's own undulation of the support plane) whatever the ground's slope, where a
    height span along gravity alone counts the uphill soil as the cluster's upper part. Fooled by a soil
    mound or a pebble heap higher than half the rock (it passes), and by a rock buried flush with the ground
    (its top is then near zero and only its upper half counts, as before)."""
    return float(upper_share * max(0.0, float(np.percentile(np.asarray(heights, dtype=np.float64), TOP_PERCENTILE))))


def upper_part(upper: np.ndarray, standing: np.ndarray, among: np.ndarray | None = None) -> np.ndarray:
    """(N,) bool: a cluster's upper part, from ``upper`` (its upper share along gravity) and ``standing`` (its
    part standing out of the ground, ``support_floor``): the points that are both, where any of them is (any
    ``among`` the given points, e.g. those the sensor sees well enough), else those standing out of the ground
    (on sloping ground the upper part along gravity can be all uphill soil)."""
    both = standing & upper
    return both if np.any(both if among is None else both & among) else standing


SUPPORT_MARGIN = 0.25  # m: the support surface is fitted to the ground within this of the cluster's horizontal extent
SUPPORT_MIN_POINTS = 50  # ground points needed to fit it


@dataclass(frozen=True)
class SupportPlane:
    """The ground a cluster rests on, as a plane ``h = c0 + c1 x + c2 y`` over the horizontal frame (``a``, ``b``)
    through ``origin`` (heights along gravity's ``up``); ``height`` gives points' heights above it (m)."""

    origin: np.ndarray
    up: np.ndarray
    a: np.ndarray
    b: np.ndarray
    coef: np.ndarray

    def height(self, xyz: np.ndarray) -> np.ndarray:
        """Height (N,) in metres of ``xyz`` (N, 3) above the support surface, along ``up``."""
        q = np.asarray(xyz, dtype=np.float64) - self.origin
        return q @ self.up - (self.coef[0] + self.coef[1] * (q @ self.a) + self.coef[2] * (q @ self.b))


def _around(pts, points, up, margin: float, min_count: int):
    """The ``points`` (P, 3) within ``margin`` (m) of the horizontal extent of a cluster ``pts`` (N, 3) (its 95th
    percentile radius about its centroid): (unit ``up``; origin (3,), the cluster's centroid; the horizontal frame
    ``a``, ``b`` (3,) about ``up``; their coordinates x, y along it and heights h along ``up`` from origin, (K,)
    each), or None when the cluster is empty or fewer than ``min_count`` points are given or within the margin."""
    pts = np.asarray(pts, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    up = np.asarray(up, dtype=np.float64)
    up = up / np.linalg.norm(up)
    if len(pts) == 0 or len(points) < min_count:
        return None
    a, b = tangent_frame(up)
    origin = pts.mean(axis=0)
    q = pts - origin
    reach = float(np.percentile(np.hypot(q @ a, q @ b), 95.0)) + float(margin)
    g = points - origin
    gx, gy = g @ a, g @ b
    near = gx * gx + gy * gy <= reach * reach
    if np.count_nonzero(near) < min_count:
        return None
    return up, origin, a, b, gx[near], gy[near], g[near] @ up


def support_plane(pts: np.ndarray, ground: np.ndarray, up: np.ndarray, *, margin: float = SUPPORT_MARGIN,
                  min_points: int = SUPPORT_MIN_POINTS, rounds: int = 3) -> SupportPlane | None:
    """The support surface under a cluster: a plane fitted to the ground points round it, or None.

    ``pts`` (N, 3) are the cluster's points, ``ground`` (G, 3) the cloud's points in no cluster, ``up`` gravity's
    up (unit, same frame). The ground points within ``margin`` of the cluster's horizontal extent (its 95th
    percentile radius about its centroid) are fitted by a plane in height over the horizontal frame, refitted
    ``rounds`` times without the points beyond 2.5 robust sigmas (pebbles, grass, the odd point of another rock).
    The plane follows the ground's slope, so heights above it are what stands out of the ground, not what lies
    uphill. None when fewer than ``min_points`` ground points are near (a cluster that fills the view).
    Fooled by ground that bends by more than the cluster's relief within the margin (a rock on a hump or
    in a gully), and by a cluster standing on other clusters' points only (a rock pile).
    """
    near = _around(pts, ground, up, margin, min_points)
    if near is None:
        return None
    up, origin, a, b, gx, gy, gh = near
    coef = _trimmed_height_plane(gx, gy, gh, min_points=min_points, rounds=rounds, above=2.5, below=2.5,
                                 floor_above=1e-4, floor_below=1e-4)
    if coef is None:
        return None
    return SupportPlane(origin=origin, up=up, a=a, b=b, coef=coef)


def _trimmed_height_plane(x, y, h, *, min_points: int, rounds: int, above: float, below: float,
                          floor_above: float, floor_below: float) -> np.ndarray | None:
    """(3,) coefficients of h = c0 + c1 x + c2 y by least squares, refitted ``rounds`` times on the points
    whose residual lies within ``above`` robust sigmas above the plane and ``below`` under it (each limit
    at least its floor, m); None when fewer than ``min_points`` are left to fit."""
    A = np.column_stack([np.ones_like(x), x, y])
    keep = np.ones(len(h), dtype=bool)
    coef = None
    for _ in range(rounds + 1):
        if keep.sum() < min_points:
            break
        coef = np.linalg.lstsq(A[keep], h[keep], rcond=None)[0]
        r = h - A @ coef
        sigma = 1.4826 * float(np.median(np.abs(r[keep] - np.median(r[keep]))))
        new = (r <= max(above * sigma, floor_above)) & (r >= -max(below * sigma, floor_below))
        if np.array_equal(new, keep):
            break
        keep = new
    return coef


ENVELOPE_CELL = 0.04  # m: the horizontal cells of the support envelope (a few grains of gravel, under a rock's face)
ENVELOPE_MIN_CELLS = 12


def support_envelope(pts: np.ndarray, scene: np.ndarray, up: np.ndarray, *, margin: float = SUPPORT_MARGIN,
                     cell: float = ENVELOPE_CELL, min_cells: int = ENVELOPE_MIN_CELLS,
                     rounds: int = 4) -> SupportPlane | None:
    """The support surface under a cluster from the lower envelope of the whole scene round it, or None.

    ``pts`` (N, 3) are the cluster's points, ``scene`` (S, 3) every finite point of the cloud (the cluster's
    included), ``up`` gravity's up. The scene within ``margin`` of the cluster's horizontal extent is cut into
    ``cell``-wide horizontal cells; each cell's lowest point is the ground there or the foot of what stands
    on it, and a plane in height over the horizontal frame is fitted to the cells' lowest points, refitted
    ``rounds`` times without the cells more than 2.5 robust sigmas above it or 4 below (the cells on a
    rock's top, the odd hole). Unlike ``support_plane`` it needs no points outside the cluster: when growth
    has taken the soil and gravel round the rock into its cluster (most of the view), the ground is still
    the lower envelope, and the rock is what stands out of it.

    Physical property: a rock rests on the ground and covers a minority of the ground's area round it; the
    ground is the lowest surface over most cells. Fooled by a rock that covers most of the cells within the
    margin (a view filled by one rock: the plane then follows the rock's lower flanks, and heights above it
    count from there), by ground that bends by more than the rock's height within the margin (a hump, a
    gully), and by steps in the ground (a ledge: the lower level is taken for the ground).
    """
    near = _around(pts, scene, up, margin, min_cells)
    if near is None:
        return None
    up, origin, a, b, gx, gy, gh = near
    ij = np.floor(np.column_stack([gx, gy]) / cell).astype(np.int64)
    ij -= ij.min(axis=0)
    key = ij[:, 0] * (int(ij[:, 1].max()) + 1) + ij[:, 1]
    order = np.argsort(key, kind="stable")  # by cell
    sk, sh = key[order], gh[order]
    new_cell = np.r_[True, sk[1:] != sk[:-1]]
    low = np.minimum.reduceat(sh, np.flatnonzero(new_cell))
    cell_of = np.cumsum(new_cell) - 1
    is_low = sh == low[cell_of]
    pick = np.flatnonzero(is_low)
    first = order[pick[np.r_[True, cell_of[pick][1:] != cell_of[pick][:-1]]]]  # each cell's lowest point
    if len(first) < min_cells:
        return None
    # the sigma floored at 0.1 mm: the limits at least 2.5 and 4 times that
    coef = _trimmed_height_plane(gx[first], gy[first], gh[first], min_points=min_cells, rounds=rounds, above=2.5,
                                 below=4.0, floor_above=2.5 * 1e-4, floor_below=4.0 * 1e-4)
    if coef is None:
        return None
    return SupportPlane(origin=origin, up=up, a=a, b=b, coef=coef)


def rank_seatable(
    xyz: np.ndarray,
    *,
    radius: float,
    spacing: float,
    max_candidates: int,
    up: np.ndarray,
    viewpoint: np.ndarray | None = None,
    max_view_angle: float = np.radians(60.0),
    upper_share: float = 0.5,
    support: SupportPlane | None = None,
) -> Candidates:
    """The cluster's seatable candidates (see the module docstring).

    Parameters
    ----------
    xyz : (N, 3) float64, the cluster's points, metres
    radius : float, metres: neighbourhood radius of the curvature (flatness) measure
    spacing : float, metres: least distance between two returned candidates
    max_candidates : int
    up : (3,) float64, unit: gravity's up in the frame of ``xyz``
    viewpoint : (3,) float64, optional: the sensor position (default the origin: a camera-frame cloud)
    max_view_angle : float, radians: spots whose PCA normal is further than this from the view ray are
        left out (seen too obliquely: the depth, and so the normal, is least reliable there)
    upper_share : float in [0, 1): candidates lie above this share of the cluster's height span
        (10th to 95th percentile of the heights along ``up``)
    support : SupportPlane, optional
        The ground the cluster rests on (``support_envelope``): the heights are then measured above it and
        candidates lie above ``upper_share`` of the cluster's top above it (``support_floor``), so on sloping
        ground the uphill soil grown into a cluster is not its "upper half"

    Returns
    -------
    Candidates, most frontal first; ``threshold`` the largest kappa among them (NaN when there are none)
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    up = np.asarray(up, dtype=np.float64)
    up = up / np.linalg.norm(up)
    centroid = xyz.mean(axis=0)
    centres, kappa, density, valid, normals, inverse = curvature(xyz, radius, return_density=True)
    upper = centres @ up >= upper_floor(xyz, up, upper_share)
    interior = valid & (density >= np.median(density))
    view = (np.zeros(3) if viewpoint is None else np.asarray(viewpoint, dtype=np.float64)) - centres
    cos_view = np.abs(np.einsum("ij,ij->i", normals, view)) / np.maximum(np.linalg.norm(view, axis=1), 1e-12)
    seen = interior & (cos_view >= np.cos(max_view_angle))
    if support is not None:
        # above half the cluster's top over the ground; the upper half along gravity too where any spot is both
        standing = support.height(centres) >= support_floor(support.height(xyz), upper_share)
        upper = upper_part(upper, standing, among=seen)
    ok = np.flatnonzero(seen & upper)
    # the flatter half of them, most frontal first (the least depth noise and incidence bias)
    ok = ok[kappa[ok] <= np.median(kappa[ok])] if len(ok) else ok
    order = ok[np.argsort(-cos_view[ok], kind="stable")]
    kept = _thin(centres, order, spacing, max_candidates)
    index = _snap(xyz, centres, inverse, kept)
    threshold = float(kappa[kept].max()) if len(kept) else float("nan")
    return Candidates(index=index, kappa=kappa[kept], centroid=centroid, threshold=threshold)
