"""Morphological refinement of grown clusters (paper §2.2.2, last paragraph).

Small patches made by sensor noise are dropped; clusters broken apart by
occlusion (closer than 10 cm) are merged.
"""

from __future__ import annotations

import numpy as np

from rocksight.geometry.neighbors import cKDTree, connected_components


def drop_small_clusters(cluster: np.ndarray, min_size: float, weights: np.ndarray | None = None) -> np.ndarray:
    """(N,) int32: ``cluster`` with every cluster of fewer than ``min_size`` points set to -1.

    With ``weights`` (N,) the size of a cluster is the sum of its points'
    weights instead of their count (e.g. ``median density / local density``:
    the number of points the cluster would have at the cloud's median
    sampling density, so a far, sparsely sampled rock is judged by its area).
    """
    cluster = np.asarray(cluster, dtype=np.int32).copy()
    inside = cluster >= 0
    if not inside.any():
        return cluster
    counts = np.bincount(cluster[inside], weights=None if weights is None else np.asarray(weights)[inside])
    small = counts < min_size
    cluster[inside & small[np.where(inside, cluster, 0)]] = -1
    return cluster


def merge_close_clusters(xyz: np.ndarray, cluster: np.ndarray, distance: float, *, spacing: float) -> np.ndarray:
    """(N,) int32: clusters whose closest points are within ``distance`` share one id.

    Exact point-to-point distances over all rock points would need every pair
    within ``distance`` (hundreds per point at 1 cm spacing). Instead each
    cluster is thinned to one real point per cell of size ``h = max(spacing,
    distance / 4)`` and two clusters merge when two of their representatives
    are within ``distance + h``. Every point is within ``h sqrt(3)`` of its
    cell's representative, so this is approximate: a few centimetres either
    way at the paper's 10 cm, which is itself a rule of thumb.

    Parameters
    ----------
    xyz : (N, 3) float64, metres
    cluster : (N,) int, ids >= 0, -1 for none
    distance : float, metres; <= 0 disables merging
    spacing : float, metres, the cloud's typical point spacing
    """
    cluster = np.asarray(cluster, dtype=np.int32)
    inside = np.flatnonzero(cluster >= 0)
    if distance <= 0 or inside.size == 0:
        return cluster.copy()
    k = int(cluster[inside].max()) + 1
    if k < 2:
        return cluster.copy()
    h = max(float(spacing), distance / 4.0, 1e-12)
    cells = np.floor((xyz[inside] - xyz[inside].min(axis=0)) / h).astype(np.int64)
    dims = cells.max(axis=0) + 1
    # one int64 key per (cell, cluster): a 1-D unique is several times faster than unique(axis=0)
    key = ((cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]) * k + cluster[inside]
    _, first = np.unique(key, return_index=True)
    reps = inside[first]
    pairs = cKDTree(xyz[reps]).query_pairs(distance + h, output_type="ndarray")
    a = cluster[reps[pairs[:, 0]]]
    b = cluster[reps[pairs[:, 1]]]
    cross = a != b
    group = connected_components(k, np.stack([a[cross], b[cross]], axis=1))
    out = cluster.copy()
    out[inside] = group[cluster[inside]]
    return out
