"""Neighbourhoods on a KD-tree: radius graphs as symmetric sparse matrices, k-NN helpers.

The radius graph is the backbone of the segmenter: features (2.8-2.10) are sums
over it and region growth (2.12-2.14) is a connected-components pass over a
filtered copy of its edges. It is built once per cloud from
``cKDTree.query_pairs`` (each unordered pair once, no self pairs), which is the
fastest way scipy offers to enumerate all pairs within a radius.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree


@dataclass(frozen=True, eq=False)
class RadiusGraph:
    """All point pairs closer than ``radius``.

    Attributes
    ----------
    radius : float, metres (the cloud's units)
    pairs : (M, 2) int32
        Each unordered pair ``i < j`` once; no self pairs; grouped by ``i``
        (ascending), so a CSR matrix of the pairs needs no sort
        (:func:`half_adjacency`) and gathers along ``i`` read memory in order.
    n_points : int
    """

    radius: float
    pairs: np.ndarray
    n_points: int

    @property
    def adjacency(self) -> sparse.csr_matrix:
        """(N, N) symmetric CSR matrix, 1.0 on every neighbour pair, 0 on the diagonal."""
        return adjacency_from_pairs(self.pairs, self.n_points)

    def degree(self) -> np.ndarray:
        """(N,) int64: neighbours of each point within the radius, itself excluded."""
        n = self.n_points
        return np.bincount(self.pairs[:, 0], minlength=n) + np.bincount(self.pairs[:, 1], minlength=n)


def check_points(xyz: np.ndarray) -> np.ndarray:
    """``xyz`` as a C-contiguous (N, 3) float64 array with finite values, or ValueError."""
    xyz = np.ascontiguousarray(xyz, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {xyz.shape}")
    if not np.isfinite(xyz).all():
        raise ValueError("points contain non-finite coordinates; drop them first (ColoredCloud.finite)")
    return xyz


def radius_pairs(xyz: np.ndarray, radius: float, *, tree: cKDTree | None = None) -> np.ndarray:
    """(M, 2) int32: every unordered pair ``i < j`` with ``|p_i - p_j| <= radius``, grouped by ascending ``i``.

    Parameters
    ----------
    xyz : (N, 3) float64, finite
    radius : float, > 0, same units as ``xyz``
    tree : cKDTree of ``xyz``, optional (built if absent)
    """
    xyz = check_points(xyz)
    if not radius > 0:
        raise ValueError(f"radius must be > 0, got {radius}")
    if len(xyz) < 2:
        return np.empty((0, 2), dtype=np.int32)
    tree = cKDTree(xyz) if tree is None else tree
    pairs = tree.query_pairs(float(radius), output_type="ndarray")
    # int32 halves the memory of the largest array of the pipeline (1.6 M points: ~25 M pairs).
    dtype = np.int32 if len(xyz) < 2**31 else np.int64
    if len(pairs) == 0:
        return pairs.astype(dtype).reshape(0, 2)
    # grouped by i (one unstable sort, cheaper than the sorts every later CSR construction would do);
    # within a group the order is the tree's, which no result depends on. Column by column: a 1-D
    # gather is several times faster than a row gather of an (M, 2) array.
    i = np.ascontiguousarray(pairs[:, 0], dtype=dtype)
    j = np.ascontiguousarray(pairs[:, 1], dtype=dtype)
    order = np.argsort(i, kind="quicksort")
    out = np.empty((2, len(i)), dtype=dtype).T  # column-major: each column contiguous, as every user reads it
    np.take(i, order, out=out[:, 0])
    np.take(j, order, out=out[:, 1])
    return out


def radius_graph(xyz: np.ndarray, radius: float, *, tree: cKDTree | None = None) -> RadiusGraph:
    """The radius graph of ``xyz``: see :class:`RadiusGraph`."""
    xyz = check_points(xyz)
    return RadiusGraph(radius=float(radius), pairs=radius_pairs(xyz, radius, tree=tree), n_points=len(xyz))


def adjacency_from_pairs(pairs: np.ndarray, n_points: int, weights: np.ndarray | None = None) -> sparse.csr_matrix:
    """(N, N) symmetric CSR matrix with ``weights`` (default 1.0) on both ``(i, j)`` and ``(j, i)``.

    Parameters
    ----------
    pairs : (M, 2) int, unordered pairs, each once, no self pairs
    n_points : int
    weights : (M,) float, optional
    """
    pairs = np.asarray(pairs)
    m = len(pairs)
    data = np.ones(2 * m, dtype=np.float64) if weights is None else np.concatenate([weights, weights]).astype(np.float64)
    rows = np.concatenate([pairs[:, 0], pairs[:, 1]]) if m else np.empty(0, dtype=np.int32)
    cols = np.concatenate([pairs[:, 1], pairs[:, 0]]) if m else np.empty(0, dtype=np.int32)
    return sparse.csr_matrix((data, (rows, cols)), shape=(n_points, n_points))


def half_adjacency(pairs: np.ndarray, n_points: int) -> sparse.csr_matrix:
    """(N, N) CSR matrix with 1.0 at each ``(i, j)`` of ``pairs`` (one triangle; add ``.T`` for both).

    Built directly from the row counts when ``pairs`` are grouped by ascending
    ``i`` (as :func:`radius_pairs` returns them, and any boolean subset of
    them), with no sort and no duplicate check; other orders are sorted first.

    Parameters
    ----------
    pairs : (M, 2) int, each pair once, no self pairs
    n_points : int
    """
    pairs = np.asarray(pairs)
    if len(pairs) and not np.all(pairs[1:, 0] >= pairs[:-1, 0]):
        pairs = pairs[np.argsort(pairs[:, 0], kind="stable")]
    indptr = np.zeros(n_points + 1, dtype=np.int64)
    np.cumsum(np.bincount(pairs[:, 0], minlength=n_points), out=indptr[1:])
    if indptr[-1] < 2**31 - 1:
        indptr = indptr.astype(np.int32)
    indices = np.ascontiguousarray(pairs[:, 1], dtype=indptr.dtype)
    data = np.ones(len(pairs), dtype=np.float64)
    return sparse.csr_matrix((data, indices, indptr), shape=(n_points, n_points))


def knn(xyz: np.ndarray, k: int, *, tree: cKDTree | None = None, query: np.ndarray | None = None,
        include_self: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` nearest neighbours of each query point.

    Parameters
    ----------
    xyz : (N, 3) float64, finite
    k : int, >= 1 (clipped to the number of available points)
    query : (Q, 3) float64, optional; default ``xyz`` itself
    include_self : bool
        When querying ``xyz`` itself, whether each point counts as its own
        first neighbour (PCL's convention is yes).

    Returns
    -------
    distances : (Q, k') float64
    indices : (Q, k') int64, with ``k' = min(k, available)``
    """
    xyz = check_points(xyz)
    tree = cKDTree(xyz) if tree is None else tree
    self_query = query is None
    query = xyz if query is None else check_points(query)
    extra = 0 if (include_self or not self_query) else 1
    kk = int(min(max(k, 1) + extra, len(xyz)))
    if kk == 0 or len(query) == 0:
        return np.empty((len(query), 0)), np.empty((len(query), 0), dtype=np.int64)
    dist, idx = tree.query(query, k=kk)
    dist = np.asarray(dist, dtype=np.float64).reshape(len(query), kk)
    idx = np.asarray(idx, dtype=np.int64).reshape(len(query), kk)
    if extra:
        dist, idx = dist[:, 1:], idx[:, 1:]
    return dist, idx


def median_spacing(xyz: np.ndarray, *, rng: np.random.Generator | None = None, sample: int = 5000,
                   tree: cKDTree | None = None) -> float:
    """Median distance from a point to its nearest other point (the cloud's typical spacing).

    Duplicated points (distance 0) are ignored, so a map that stores points
    twice does not report a zero spacing. Returns 0.0 for fewer than two
    distinct points.

    Parameters
    ----------
    xyz : (N, 3) float64, finite
    rng : numpy.random.Generator, optional
        Picks the ``sample`` query points when N is larger (default seed 0, so
        the result is deterministic).
    """
    xyz = check_points(xyz)
    if len(xyz) < 2:
        return 0.0
    tree = cKDTree(xyz) if tree is None else tree
    rng = np.random.default_rng(0) if rng is None else rng
    query = xyz if len(xyz) <= sample else xyz[rng.choice(len(xyz), sample, replace=False)]
    dist, _ = tree.query(query, k=min(4, len(xyz)))
    dist = np.asarray(dist).reshape(len(query), -1)[:, 1:]
    # First neighbour at a non-zero distance (duplicates skipped, up to 3 deep).
    positive = np.where(dist > 0, dist, np.inf).min(axis=1)
    positive = positive[np.isfinite(positive)]
    return float(np.median(positive)) if len(positive) else 0.0


def kth_neighbor_distance(xyz: np.ndarray, k: int, *, rng: np.random.Generator | None = None, sample: int = 5000,
                          tree: cKDTree | None = None) -> float:
    """Median distance from a point to its ``k``-th nearest other point.

    The radius at which a typical point has ``k`` neighbours: a scale that
    follows the cloud's sampling whatever its units, pattern (grid, random,
    scan lines) or density. Duplicated points count as neighbours. 0.0 for
    fewer than two points.

    Parameters
    ----------
    xyz : (N, 3) float64, finite
    k : int, >= 1 (clipped to N - 1)
    rng : numpy.random.Generator, optional (default seed 0: deterministic)
    sample : int, query points used when N is larger
    """
    xyz = check_points(xyz)
    if len(xyz) < 2:
        return 0.0
    k = int(min(max(k, 1), len(xyz) - 1))
    tree = cKDTree(xyz) if tree is None else tree
    rng = np.random.default_rng(0) if rng is None else rng
    query = xyz if len(xyz) <= sample else xyz[rng.choice(len(xyz), sample, replace=False)]
    dist, _ = tree.query(query, k=[k + 1])
    return float(np.median(np.asarray(dist).ravel()))
