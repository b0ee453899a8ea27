"""Morphological refinement of grown clusters (paper §2.2.2, last paragraph).

Small patches made by sensor noise are dropped; clusters broken apart by
occlusion (closer than 10 cm) are merged.
"""

from __future__ import annotations

import numpy as np

from rocksight import _kernels
from rocksight.geometry.neighbors import connected_components, radius_pairs


def drop_small_clusters(cluster: np.ndarray, min_size: float, weights: np.ndarray | None = None,
                        min_points: int = 0) -> np.ndarray:
    """(N,) int32: ``cluster`` with every cluster of fewer than ``min_size`` points set to -1.

    With ``weights`` (N,) the size of a cluster is the sum of its points'
    weights instead of their count (e.g. ``median density / local density``:
    the number of points the cluster would have at the cloud's median
    sampling density, so a far, sparsely sampled rock is judged by its area),
    and with ``min_points`` a cluster also needs that many points whatever
    their weights (below it its statistics are noise).
    """
    cluster = np.asarray(cluster, dtype=np.int32).copy()
    inside = cluster >= 0
    if not inside.any():
        return cluster
    counts = np.bincount(cluster[inside], weights=None if weights is None else np.asarray(weights)[inside])
    small = counts < min_size
    if min_points > 0 and weights is not None:  # and at least min_points real points whatever their weights
        small |= np.bincount(cluster[inside], minlength=len(counts)) < min_points
    cluster[inside & small[np.where(inside, cluster, 0)]] = -1
    return cluster


def merge_close_clusters(xyz: np.ndarray, cluster: np.ndarray, distance: float, *, spacing: float,
                         texture: np.ndarray | None = None, max_texture_ratio: float = 0.0) -> np.ndarray:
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
    texture : (k,) float, optional
        Per cluster id its surface texture (the median plane residual of its
        points' neighbourhoods, metres); NaN for an empty id.
    max_texture_ratio : float
        With ``texture``: two close clusters merge only when the rougher one's
        texture is at most this x the smoother one's (0 = off). The physical
        property: one rock is one body with one surface texture, while a
        gravel bed or heap beside it is rough at the grain scale (its
        neighbourhoods' residual 2-4 x a rock face's at 1 cm noise: holdout1
        seed 1006, a heap at 1.75 cm against rocks at 0.47-0.85 cm). Merges
        chain: two clusters of different texture still join through a third
        that agrees with both. What fools it: range noise larger than the
        grain (both read as noise, and merge as before); a rock with a rough
        patch (moss, a fractured face) split from its smooth part (each is
        then judged alone); gravel as smooth as the rock at this scale.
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
    # only which clusters touch matters: the compiled kernel lists the distinct cluster pairs in contact (the
    # same as the point pairs' clusters), the numpy path the point pairs
    touching = _kernels.label_contacts(xyz[reps], cluster[reps], k, distance + h)
    if touching is not None:
        a, b = touching[:, 0], touching[:, 1]
    else:
        pairs = radius_pairs(xyz[reps], distance + h)
        a = cluster[reps[pairs[:, 0]]]
        b = cluster[reps[pairs[:, 1]]]
    cross = a != b
    if texture is not None and max_texture_ratio > 0:
        ta, tb = texture[a], texture[b]
        cross &= ~(np.maximum(ta, tb) > max_texture_ratio * np.minimum(ta, tb))  # NaN (an empty id) passes
    group = connected_components(k, np.stack([a[cross], b[cross]], axis=1))
    out = cluster.copy()
    out[inside] = group[cluster[inside]]
    return out
