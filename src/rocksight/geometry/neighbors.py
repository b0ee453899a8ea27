"""Neighbourhoods on a KD-tree: radius graphs as symmetric sparse matrices, k-NN helpers.

The radius graph is the backbone of the segmenter: features (2.8-2.10) are sums
over it and region growth (2.12-2.14) is a connected-components pass over a
filtered copy of its edges. It is built once per cloud, each unordered pair once
and no self pairs, in one canonical order (``i`` ascending, then ``j``): by the
compiled kernels (``rocksight._kernels``, a voxel-grid search) when the install
built them, else from ``cKDTree.query_pairs`` sorted by two counting sorts. Both
give the same pairs in the same order, so every sum over them is the same bits.
The k-NN distances of the scale estimates, the neighbourhood sums of the
covariances and the connected components likewise have a compiled kernel and a
numpy / scipy path with the same results (``ROCKSIGHT_NO_KERNELS=1`` forces the
latter; ``tests/geometry/test_kernels.py`` compares them).

No scipy package ``__init__`` runs on the segmenter's path: the KD-tree, the
sparse kernels (``_sparsetools``) and the image filters
(``geometry.image_filters``) are scipy's compiled modules loaded alone
(:func:`scipy_submodule`), because ``scipy._lib._util``, which every scipy
package imports, pulls in numpy.testing, numpy.f2py, unittest and more:
about 0.2 s of CPU in every ``rocksight segment`` process. Functions that
return scipy.sparse matrices import it when called.

That fast path calls scipy's private compiled kernels with their private
signatures, so it is taken only on the scipy minor versions it was checked
against (:data:`CHECKED_SCIPY`; ``tests/geometry`` compares it with scipy's
public functions bit for bit). Any other scipy, or ``ROCKSIGHT_SCIPY_PUBLIC=1``
in the environment, takes scipy's public imports and functions: the same
results, a few tenths of a second slower per process.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import re
import sys
import types
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from rocksight import _kernels
from rocksight.geometry.order_stats import median, unique

if TYPE_CHECKING:
    from scipy import sparse


class _DeferredModule(types.ModuleType):
    """Stands in for a module (with some of its values given) until another of its attributes is used.

    Then it imports the real module and hands over; while it is itself
    ``sys.modules[name]`` (during the import it stands in for) that is an
    AttributeError, so a ``from name import other`` fails and the import is
    made the ordinary way.
    """

    def __init__(self, name: str, values: dict | None = None) -> None:
        super().__init__(name)
        self.__dict__.update(values or {})

    def __getattr__(self, name: str):
        if name.startswith("__") or sys.modules.get(self.__name__) is self:
            raise AttributeError(name)
        return getattr(importlib.import_module(self.__name__), name)


def scipy_submodule(package: str, name: str, *, deferred: tuple[str, ...] = (),
                    provided: dict[str, dict] | None = None) -> types.ModuleType:
    """The compiled scipy module ``package.name`` without running ``package``'s ``__init__``.

    ``import scipy.spatial`` (for ``cKDTree`` alone) and ``import
    scipy.sparse.csgraph`` (for ``connected_components``) also import
    scipy.linalg, scipy.special and their array-API docstring rewriting: a few
    hundred milliseconds of every ``rocksight segment`` process, more than
    reading and writing the cloud. The extension modules themselves need none
    of it. If ``package`` is already imported, or this fails for any reason
    (a scipy whose layout differs), it is an ordinary import. A later
    ``import package`` runs the real ``__init__``, which finds ``package.name``
    loaded and uses it (the same classes). For the few microseconds of the
    import a bare stand-in is ``sys.modules[package]``: another thread
    importing that very package at that moment would get it (rocksight
    imports this at module import time, from one thread).

    Parameters
    ----------
    package : str, e.g. ``"scipy.spatial"``
    name : str, e.g. ``"_ckdtree"``
    deferred : tuple of str
        Modules that ``name`` imports at its own import but uses only in
        functions rocksight does not call (``_ckdtree`` imports
        ``scipy.sparse`` for ``sparse_distance_matrix``): during the import
        each is a stand-in that imports the real module when an attribute of
        it is first used, so those functions still work. Ignored when the
        module is already imported.
    provided : dict, module name -> {attribute: value}
        Like ``deferred``, for modules that ``name`` takes values from at
        import (``from m import v``): the stand-in holds these values, which
        must be the real module's (``_ckdtree`` takes ``copy_if_needed`` from
        ``scipy._lib._util``, whose import is the costly one; a test checks
        the value).
    """
    full = f"{package}.{name}"
    if full in sys.modules or package in sys.modules:
        return importlib.import_module(full)
    provided = provided or {}
    placed: dict[str, types.ModuleType] = {}
    try:
        # bare packages (their paths, not their __init__) for the package and every parent not yet imported:
        # find_spec of "a.b" would import "a" (scipy's own __init__: its test runner, subprocess, ...)
        parts = package.split(".")
        for depth in range(1, len(parts) + 1):
            name_here = ".".join(parts[:depth])
            if name_here in sys.modules:
                continue
            if depth == 1:
                locations = list(importlib.util.find_spec(name_here).submodule_search_locations)
            else:
                locations = [os.path.join(where, parts[depth - 1]) for where in
                             sys.modules[".".join(parts[:depth - 1])].__path__]
                if not any(os.path.isdir(where) for where in locations):
                    raise ImportError(name_here)
            stub = types.ModuleType(name_here)
            stub.__path__ = locations
            placed[name_here] = stub
            sys.modules[name_here] = stub
        for other in (*deferred, *provided):
            if other not in sys.modules:
                placed[other] = _DeferredModule(other, provided.get(other))
        sys.modules.update(placed)
        # `import a.b` binds `a` and reads `a.b` from it. (Only the modules' own __dict__ is looked at: getattr
        # on scipy runs its lazy __getattr__, which imports the very package.)
        for other in (*deferred, *provided):
            parent, _, leaf = other.rpartition(".")
            if other in placed and parent in sys.modules and leaf not in vars(sys.modules[parent]):
                setattr(sys.modules[parent], leaf, placed[other])
        try:
            return importlib.import_module(full)
        finally:
            # the real package replaces the stub when someone imports it; it finds `full` done
            for key, module in placed.items():
                if sys.modules.get(key) is module:
                    del sys.modules[key]
                parent, _, leaf = key.rpartition(".")
                if parent in sys.modules and vars(sys.modules[parent]).get(leaf) is module:
                    delattr(sys.modules[parent], leaf)
    except Exception:  # noqa: BLE001 - any failure: the ordinary (slower) import
        sys.modules.pop(full, None)
        for key, module in placed.items():
            if sys.modules.get(key) is module:
                del sys.modules[key]
        return importlib.import_module(full)


# scipy minor versions whose private kernels and import layout the fast path was checked against
CHECKED_SCIPY = ("1.17",)


def installed_scipy_minor() -> str | None:
    """The installed scipy's "major.minor", read from its version file without importing scipy (None: unknown)."""
    try:
        spec = importlib.util.find_spec("scipy")
        with open(os.path.join(os.path.dirname(spec.origin), "version.py"), encoding="utf-8") as f:
            found = re.search(r"^version\s*=\s*[\"'](\d+)\.(\d+)", f.read(), re.M)
        return f"{found[1]}.{found[2]}" if found else None
    except Exception:  # noqa: BLE001 - no scipy, or a layout we do not know: not a checked version
        return None


# True: scipy's compiled modules are loaded alone and called directly (see the module docstring)
PRIVATE_KERNELS = not os.environ.get("ROCKSIGHT_SCIPY_PUBLIC") and installed_scipy_minor() in CHECKED_SCIPY

# scipy._lib._util.copy_if_needed, as scipy defines it (None: numpy >= 2's "copy only if needed")
_COPY_IF_NEEDED = None if np.lib.NumpyVersion(np.__version__) >= "2.0.0" else False
if PRIVATE_KERNELS:
    cKDTree = scipy_submodule("scipy.spatial", "_ckdtree", deferred=("scipy.sparse",),
                              provided={"scipy._lib._util": {"copy_if_needed": _COPY_IF_NEEDED}}).cKDTree
    # scipy's compiled sparse kernels (the very functions scipy.sparse's products and conversions call)
    _sparsetools = scipy_submodule("scipy.sparse", "_sparsetools")
else:
    from scipy.spatial import cKDTree

    _sparsetools = None


@dataclass(frozen=True, eq=False)
class RadiusGraph:
    """All point pairs closer than ``radius``.

    Attributes
    ----------
    radius : float, metres (the cloud's units)
    pairs : (M, 2) int32
        Each unordered pair ``i < j`` once; no self pairs; sorted by ``i``,
        then ``j`` (ascending), so a CSR matrix of the pairs needs no sort
        (:func:`half_adjacency`) and gathers along ``i`` read memory in order.
    n_points : int
    row_starts : (N+1,) int, optional
        Where each ``i``'s pairs start in ``pairs`` (the CSR row pointer; the
        grouping makes it), kept so the neighbourhood sums need not count it again.
    """

    radius: float
    pairs: np.ndarray
    n_points: int
    row_starts: np.ndarray | None = field(default=None, repr=False)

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


def search_tree(xyz: np.ndarray) -> cKDTree | None:
    """A KD-tree of ``xyz`` for :func:`radius_graph` and :func:`spacing_and_kth_distance`, or None.

    None when the compiled kernels are loaded: they search a voxel grid of
    their own and need no tree (building one would cost more than their search).
    """
    return None if _kernels.available() else kd_tree(xyz)


def kd_tree(xyz: np.ndarray) -> cKDTree:
    """A ``cKDTree`` of ``xyz`` (N, 3) built for the queries of this module.

    ``balanced_tree=False`` (split at the midpoint of the spread, not the
    median) builds about 1.5x faster and answers these queries as fast; the
    answers do not depend on the tree's shape.
    """
    return cKDTree(xyz, balanced_tree=False)


def radius_pairs(xyz: np.ndarray, radius: float, *, tree: cKDTree | None = None) -> np.ndarray:
    """(M, 2) int32: every unordered pair ``i < j`` with ``|p_i - p_j| <= radius``, sorted by ``i`` then ``j``.

    ``|p_i - p_j|^2`` is summed x, y, z in that order and compared with
    ``radius**2``, as scipy's cKDTree does; the order does not depend on the
    path (compiled kernels or ``query_pairs``).

    Parameters
    ----------
    xyz : (N, 3) float64, finite
    radius : float, > 0, same units as ``xyz``
    tree : cKDTree of ``xyz``, optional (built if absent and needed; the compiled kernels need none)
    """
    return _radius_pairs(xyz, radius, tree)[0]


def _radius_pairs(xyz: np.ndarray, radius: float, tree) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`radius_pairs` and their CSR row pointer (N+1,) (None when there are no pairs)."""
    xyz = check_points(xyz)
    if not radius > 0:
        raise ValueError(f"radius must be > 0, got {radius}")
    if len(xyz) < 2:
        return np.empty((0, 2), dtype=np.int32), None
    found = _kernels.radius_csr(xyz, float(radius))
    if found is not None:
        indptr, pairs = found
        return pairs, (indptr if len(pairs) else None)
    tree = kd_tree(xyz) if tree is None else tree
    pairs = tree.query_pairs(float(radius), output_type="ndarray")
    # int32 halves the memory of the largest array of the pipeline (1.6 M points: ~25 M pairs).
    dtype = np.int32 if len(xyz) < 2**31 else np.int64
    if len(pairs) == 0:
        return pairs.astype(dtype).reshape(0, 2), None
    # one pass for both columns: (2, M), each row contiguous (two column copies read the (M, 2) array twice)
    ij = pairs.T.astype(dtype)
    del pairs  # (M, 2) int64: 400 MB at 1.6 M points, freed before the grouping allocates
    # the canonical order, by two stable counting sorts: by j, then by i (the tree's own order is its shape's)
    by_j, i = _group_by_row(ij[1], ij[0], len(xyz), dtype)
    del ij
    j = np.repeat(np.arange(len(xyz), dtype=dtype), np.diff(by_j))
    indptr, j = _group_by_row(i, j, len(xyz), dtype)
    del i
    out = np.empty((2, len(j)), dtype=dtype).T  # column-major: each column contiguous, as every user reads it
    out[:, 0] = np.repeat(np.arange(len(xyz), dtype=dtype), np.diff(indptr))
    out[:, 1] = j
    return out, indptr


def _group_by_row(i: np.ndarray, j: np.ndarray, n_points: int, dtype) -> tuple[np.ndarray, np.ndarray]:
    """CSR ``indptr`` (N+1,) and the ``j`` (M,) reordered so that their ``i`` ascend (a stable counting sort).

    A counting sort in O(M) (scipy's COO -> CSR conversion), several times
    faster than ``argsort`` on millions of pairs. Within a row the order stays
    the input's.
    ``has_canonical_format`` is set only to skip the duplicate-summing pass:
    each pair is there once, so there is nothing to sum.
    """
    i = np.ascontiguousarray(i, dtype=dtype)
    j = np.ascontiguousarray(j, dtype=dtype)
    # scipy's coo_matrix.tocsr() is this kernel call (its index dtype: int32 while N and M fit)
    index = np.int32 if max(n_points, len(i)) <= np.iinfo(np.int32).max else np.int64
    i, j = i.astype(index, copy=False), j.astype(index, copy=False)
    if _sparsetools is None:  # the same stable counting order through public numpy
        indptr = np.zeros(n_points + 1, dtype=index)
        np.cumsum(np.bincount(i, minlength=n_points), out=indptr[1:])
        return indptr, j[np.argsort(i, kind="stable")].astype(dtype, copy=False)
    indptr = np.empty(n_points + 1, dtype=index)
    indices = np.empty(len(i), dtype=index)
    _sparsetools.coo_tocsr(n_points, n_points, len(i), i, j, np.ones(len(i), dtype=np.int8), indptr, indices,
                           np.empty(len(i), dtype=np.int8))
    return indptr, indices.astype(dtype, copy=False)


def radius_graph(xyz: np.ndarray, radius: float, *, tree: cKDTree | None = None) -> RadiusGraph:
    """The radius graph of ``xyz``: see :class:`RadiusGraph`."""
    xyz = check_points(xyz)
    pairs, row_starts = _radius_pairs(xyz, radius, tree)
    return RadiusGraph(radius=float(radius), pairs=pairs, n_points=len(xyz), row_starts=row_starts)


def select_pairs(pairs: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """``pairs[keep]`` as a column-major (K, 2) array, several times faster than boolean row indexing.

    Boolean indexing of the rows of an (M, 2) array costs about as much as
    the gathers that built the mask; one ``flatnonzero`` and a gather per
    column cost a fraction of it. The order (and so the grouping by ``i``) is
    kept.

    Parameters
    ----------
    pairs : (M, 2) int
    keep : (M,) bool
    """
    pairs = np.asarray(pairs)
    idx = np.flatnonzero(keep)
    out = np.empty((2, len(idx)), dtype=pairs.dtype).T
    np.take(pairs[:, 0], idx, out=out[:, 0])
    np.take(pairs[:, 1], idx, out=out[:, 1])
    return out


def near_target_mask(query: np.ndarray, targets: np.ndarray, distance: float) -> np.ndarray:
    """(Q,) bool: False only where no target can be within ``distance`` of the query point (a grid test).

    A cheap pre-filter for nearest-target queries bounded by ``distance``
    (``cKDTree.query(..., distance_upper_bound=distance)`` costs about a
    microsecond per query point even when nothing is in reach): a query point
    is kept when a target lies in its grid cell of size ``distance`` or in one
    of the 26 around it, so every point with a target within ``distance`` is
    kept (and some a little farther, up to ``2 sqrt(3) distance``).

    Parameters
    ----------
    query : (Q, D) float64
    targets : (T, D) float64, same units
    distance : float, > 0
    """
    query = np.asarray(query, dtype=np.float64)
    targets = np.asarray(targets, dtype=np.float64)
    if len(query) == 0 or len(targets) == 0:
        return np.zeros(len(query), dtype=bool)
    if not distance > 0 or not np.isfinite(distance):
        return np.ones(len(query), dtype=bool)
    # (column by column: numpy's min / max along axis 0 of an (N, 3) array is ~10x slower)
    lo = np.array([min(query[:, d].min(), targets[:, d].min()) for d in range(query.shape[1])])
    cq = np.floor((query - lo) / distance).astype(np.int64) + 1  # >= 1: the dilation stays >= 0
    ct = np.floor((targets - lo) / distance).astype(np.int64) + 1
    dims = np.array([max(cq[:, d].max(), ct[:, d].max()) for d in range(query.shape[1])]) + 2
    if np.prod(dims.astype(np.float64)) >= 2**62:  # keys would overflow: keep everything
        return np.ones(len(query), dtype=bool)
    strides = np.cumprod(np.r_[1, dims[:-1]])
    occupied = unique(ct @ strides)
    offsets = np.stack(np.meshgrid(*[[-1, 0, 1]] * query.shape[1], indexing="ij"), -1).reshape(-1, query.shape[1])
    near = (occupied[:, None] + (offsets @ strides)[None, :]).ravel()
    cells = int(np.prod(dims))
    if cells <= max(10_000_000, 4 * (len(query) + len(near))):  # a dense grid of cells: no sort
        grid = np.zeros(cells, dtype=bool)
        grid[near] = True
        return grid[cq @ strides]
    return np.isin(cq @ strides, unique(near))


def nearest_labels(targets: np.ndarray, labels: np.ndarray, query: np.ndarray,
                   bound: float) -> tuple[np.ndarray, np.ndarray]:
    """(Q,) distance to each query point's nearest target closer than ``bound`` and (Q,) int that target's label.

    inf and -1 where no target is closer than ``bound``. The answer of
    ``cKDTree(targets, balanced_tree=False, compact_nodes=False).query(query,
    k=1, distance_upper_bound=bound)`` (``labels[index]`` of the target it
    returns), asked only for the query points :func:`near_target_mask` keeps.
    With the compiled kernels a kd-tree of their own finds it (about 3x
    faster on field scans); where targets of different labels are at exactly
    the same smallest distance, which of them cKDTree returns depends on its
    tree, so those few points are asked of that cKDTree: the same labels
    either way.

    Parameters
    ----------
    targets : (T, 3) float64, finite
    labels : (T,) int, >= 0
    query : (Q, 3) float64, finite
    bound : float, > 0, finite, same units
    """
    targets = np.ascontiguousarray(targets, dtype=np.float64)
    query = np.ascontiguousarray(query, dtype=np.float64)
    labels = np.asarray(labels)
    dist = np.full(len(query), np.inf)
    label = np.full(len(query), -1, dtype=np.int64)
    if len(query) == 0 or len(targets) == 0:
        return dist, label
    found = None
    if np.isfinite(bound) and bound > 0 and labels.size and labels.min() >= 0 and labels.max() < 2**31 - 1:
        found = _kernels.nearest_label(targets, labels, query, bound)
    if found is not None:
        d2, lab = found
        np.sqrt(d2, out=dist)
        label[:] = lab
        ask = np.flatnonzero(lab == -2)  # a tie between labels: cKDTree's own choice
    else:
        ask = np.flatnonzero(near_target_mask(query, targets, bound))  # the others have none in reach
    if ask.size:
        tree = cKDTree(targets, balanced_tree=False, compact_nodes=False)
        d, near = tree.query(query[ask], k=1, distance_upper_bound=bound)
        hit = np.isfinite(d)
        dist[ask] = d
        label[ask] = -1
        label[ask[hit]] = labels[near[hit]]
    return dist, label


def adjacency_from_pairs(pairs: np.ndarray, n_points: int, weights: np.ndarray | None = None) -> sparse.csr_matrix:
    """(N, N) symmetric CSR matrix with ``weights`` (default 1.0) on both ``(i, j)`` and ``(j, i)``.

    Parameters
    ----------
    pairs : (M, 2) int, unordered pairs, each once, no self pairs
    n_points : int
    weights : (M,) float, optional
    """
    from scipy import sparse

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
    them), with no sort and no duplicate check; other orders are grouped by a
    counting sort first.

    Parameters
    ----------
    pairs : (M, 2) int, each pair once, no self pairs
    n_points : int
    """
    from scipy import sparse

    indptr, indices = _half_csr(pairs, n_points)
    return sparse.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(n_points, n_points))


def _half_csr(pairs: np.ndarray, n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR ``indptr`` (N+1,) and ``indices`` (M,) (one dtype) of the pairs' upper triangle: see :func:`half_adjacency`."""
    pairs = np.asarray(pairs)
    if len(pairs) and not np.all(pairs[1:, 0] >= pairs[:-1, 0]):
        dtype = np.int32 if max(n_points, len(pairs)) < 2**31 - 1 else np.int64
        return _group_by_row(pairs[:, 0], pairs[:, 1], n_points, dtype)
    indptr = np.zeros(n_points + 1, dtype=np.int64)
    np.cumsum(np.bincount(pairs[:, 0], minlength=n_points), out=indptr[1:])
    if indptr[-1] < 2**31 - 1:
        indptr = indptr.astype(np.int32)
    return indptr, np.ascontiguousarray(pairs[:, 1], dtype=indptr.dtype)


def neighbourhood_sums(pairs: np.ndarray, n_points: int, values: np.ndarray, *,
                       row_starts: np.ndarray | None = None) -> np.ndarray:
    """(N, C) float64: for each point, the sum of ``values`` over itself and its neighbours, ``(A + I) @ values``.

    ``A = U + U^T`` is the symmetric adjacency of ``pairs`` (:func:`half_adjacency`
    is ``U``). Computed as scipy computes ``U @ values + U.T @ values +
    values`` (the same compiled kernels in the same order, so the same bits)
    without building scipy.sparse matrices.

    Parameters
    ----------
    pairs : (M, 2) int, each unordered pair once, no self pairs
    n_points : int
    values : (N, C) float64
    row_starts : (N+1,) int, optional
        The CSR row pointer of ``pairs`` grouped by ascending ``i``
        (``RadiusGraph.row_starts``): given, it is not counted again.
    """
    values = np.ascontiguousarray(values, dtype=np.float64)
    if values.ndim != 2 or len(values) != n_points:
        raise ValueError(f"values must have shape ({n_points}, C), got {values.shape}")
    pairs = np.asarray(pairs)
    if (row_starts is not None and len(row_starts) == n_points + 1 and row_starts.dtype == pairs.dtype
            and row_starts[-1] == len(pairs)):
        indptr, indices = row_starts, np.ascontiguousarray(pairs[:, 1])
    else:
        indptr, indices = _half_csr(pairs, n_points)
    data = np.ones(len(indices))
    if _sparsetools is None:  # scipy's public products: the same kernels
        from scipy import sparse

        upper = sparse.csr_matrix((data, indices, indptr), shape=(n_points, n_points))
        out = upper @ values
        out += upper.T @ values
        out += values
        return out
    c = values.shape[1]
    out = np.zeros((n_points, c))
    _sparsetools.csr_matvecs(n_points, n_points, c, indptr, indices, data, values.ravel(), out.ravel())  # U @ v
    down = np.zeros((n_points, c))
    _sparsetools.csc_matvecs(n_points, n_points, c, indptr, indices, data, values.ravel(), down.ravel())  # U^T @ v
    out += down
    out += values
    return out


def pair_sums(pairs: np.ndarray, n_points: int, values: np.ndarray) -> np.ndarray:
    """(N,) float64: for each point, the sum of ``values`` over its neighbours in ``pairs`` (itself excluded).

    ``np.bincount(i, values[j]) + np.bincount(j, values[i])``, each bincount
    summed in pair order; the compiled kernel (when built) sums in the same
    order, so the same bits.

    Parameters
    ----------
    pairs : (M, 2) int, each unordered pair once
    n_points : int
    values : (N,) float64
    """
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (n_points,):
        raise ValueError(f"values must have shape ({n_points},), got {values.shape}")
    pairs = np.asarray(pairs)
    if len(pairs) and pairs.dtype == np.int32:
        found = _kernels.pair_sums(pairs[:, 0], pairs[:, 1], values)
        if found is not None:
            return found
    a, b = pairs[:, 0], pairs[:, 1]
    return (np.bincount(a, weights=np.take(values, b), minlength=n_points)
            + np.bincount(b, weights=np.take(values, a), minlength=n_points))


def pair_mask(pairs: np.ndarray, bits: np.ndarray, *, both: int = 0, either: int = 0,
              where: np.ndarray | None = None) -> np.ndarray:
    """(M,) bool: the pairs whose ends carry every bit of ``both`` at both ends and of ``either`` at one at least.

    One gather per end of a per-point bit field (several boolean point masks
    packed in one uint8) instead of one per mask, fused with the logic in the
    compiled kernel when it is built (the same booleans).

    Parameters
    ----------
    pairs : (M, 2) int
    bits : (N,) uint8 (a bool array is one bit, 1)
    both, either : int, bit masks in 0..255
    where : (M,) bool, optional, and-ed in (e.g. the pairs passing the growth criteria)
    """
    bits = _bit_table(bits)
    found = _kernels.pair_mask(pairs, bits, both, either, where)
    if found is not None:
        return found
    bi, bj = np.take(bits, pairs[:, 0]), np.take(bits, pairs[:, 1])
    keep = ((bi & bj & both) == both) & (((bi | bj) & either) == either)
    return keep & where if where is not None else keep


def _bit_table(bits: np.ndarray) -> np.ndarray:
    """(N,) uint8: the per-point bit field of :func:`pair_mask` (a bool mask is bit 1)."""
    bits = np.asarray(bits)
    return bits.view(np.uint8) if bits.dtype == bool else bits


def pairs_where(pairs: np.ndarray, bits: np.ndarray, *, both: int = 0, either: int = 0,
                where: np.ndarray | None = None) -> np.ndarray:
    """(K, 2): ``select_pairs(pairs, pair_mask(pairs, bits, both=both, either=either, where=where))``.

    The same pairs in the same order, each column contiguous; compiled, one pass with no mask, when the
    kernels are built. Parameters as :func:`pair_mask`.
    """
    bits = _bit_table(bits)
    found = _kernels.pair_select(pairs, bits, both, either, where)
    if found is not None:
        return found
    return select_pairs(pairs, pair_mask(pairs, bits, both=both, either=either, where=where))


def label_pairs(pairs: np.ndarray, labels: np.ndarray, flag: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pairs whose two ends share a label, and those whose two ends are both flagged, in one gather per end.

    Parameters
    ----------
    pairs : (M, 2) int
    labels : (N,) int, a label per point (e.g. a cluster id), -1 for none
    flag : (N,) bool

    Returns
    -------
    same : (K,) int64, ascending: the indices of the pairs whose two ends hold the same label >= 0
    label : (K,) int, that label (int32 by the compiled kernel, the narrowest type that holds it otherwise)
    both : (G,) int64, ascending: the indices of the pairs whose two ends are both flagged
    """
    found = _kernels.label_pairs(pairs, labels, flag)
    if found is not None:
        return found
    labels = np.asarray(labels)
    k = int(labels.max()) + 1 if labels.size else 0
    # code = 2 (label + 1) + flag, in the narrowest type: one gather per pair end for both questions
    dtype = np.uint8 if k <= 126 else np.int16 if k < 2**14 - 1 else np.int64
    code = (labels + 1).astype(dtype) * dtype(2) + np.asarray(flag).astype(dtype)
    ga, gb = np.take(code, pairs[:, 0]), np.take(code, pairs[:, 1])
    same = np.flatnonzero(((ga | 1) == (gb | 1)) & (ga >= 2))
    return same, (np.take(ga, same) >> 1) - 1, np.flatnonzero(ga & gb & 1)


def connected_components(n_points: int, pairs: np.ndarray) -> np.ndarray:
    """(N,) int32 (int64 beyond 2^31 points): the connected component of each point in the graph of ``pairs``.

    Components are numbered 0, 1, ... in the order of their smallest point
    index (``scipy.sparse.csgraph.connected_components(directed=False)``'s
    numbering); a point in no pair is a component of its own. Vectorised
    union-find: every root is hooked to the smallest root across its edges,
    then the trees are flattened by pointer jumping, until every edge joins
    two points of one root (a handful of rounds on point-cloud graphs); edges
    already inside one tree are dropped as the rounds go.

    Parameters
    ----------
    n_points : int
    pairs : (M, 2) int, edges in either direction, repeats allowed
    """
    pairs = np.asarray(pairs)
    if len(pairs) and pairs.dtype.kind in "iu":
        found = _kernels.components(n_points, pairs[:, 0], pairs[:, 1])  # union-find, the same numbering
        if found is not None:
            return found
    dtype = np.int32 if n_points < 2**31 - 1 else np.int64
    root = np.arange(n_points, dtype=dtype)
    u = np.ascontiguousarray(pairs[:, 0], dtype=dtype) if len(pairs) else np.empty(0, dtype)
    v = np.ascontiguousarray(pairs[:, 1], dtype=dtype) if len(pairs) else np.empty(0, dtype)
    while len(u):
        ru, rv = np.take(root, u), np.take(root, v)
        split = ru != rv
        if not split.any():
            break
        u, v, ru, rv = u[split], v[split], ru[split], rv[split]
        np.minimum.at(root, np.maximum(ru, rv), np.minimum(ru, rv))  # hook: each root under the smallest across
        while True:  # flatten: every point straight to its root
            up = np.take(root, root)
            if np.array_equal(up, root):
                break
            root = up
    is_root = root == np.arange(n_points, dtype=dtype)
    ids = np.cumsum(is_root, dtype=dtype) - 1  # roots are their components' smallest points: numbered in order
    return np.take(ids, root)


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
    tree = kd_tree(xyz) if tree is None else tree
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
        Draws the ``sample`` query points when N is larger (default: the points
        whose coordinates hash lowest, the same whatever the cloud's order; see ``_sample``).
    """
    return spacing_and_kth_distance(xyz, 1, rng=rng, sample=sample, tree=tree)[0]


def _sample(xyz: np.ndarray, rng: np.random.Generator | None, sample: int) -> np.ndarray:
    """The query points of the scale estimates: all of ``xyz``, or ``sample`` of them.

    Without ``rng``, the ``sample`` points whose coordinates hash lowest (:func:`spatial_sample`): a
    choice made by where the points are, not by their place in the file, so the same cloud stored in any
    order (another tool's export, a re-saved map, a crop) gives the same scale, and with it the same
    labels; spread at random over the cloud, deterministic, and with no ``numpy.random`` to import (a
    tenth of a ``rocksight segment`` process's import time). With ``rng``, ``sample`` drawn by it.
    The points are taken in index order (the estimates are medians, which the order does not change):
    scan-ordered clouds then query along their memory, about 1.5x faster than in random order.
    """
    n = len(xyz)
    if n <= sample:
        return xyz
    if rng is None:
        return xyz[spatial_sample(xyz, sample)]
    return xyz[np.sort(rng.choice(n, sample, replace=False))]


def _mix64(h: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser on (N,) uint64, in place (numpy's uint64 arithmetic wraps)."""
    h ^= h >> np.uint64(30)
    h *= np.uint64(0xBF58476D1CE4E5B9)
    h ^= h >> np.uint64(27)
    h *= np.uint64(0x94D049BB133111EB)
    h ^= h >> np.uint64(31)
    return h


def spatial_sample(xyz: np.ndarray, sample: int) -> np.ndarray:
    """(min(N, sample),) int64 ascending: the indices of the points whose coordinates hash lowest.

    The hash mixes the bits of each point's three float64 coordinates (-0.0 taken as 0.0), so it is a
    function of the point alone: reordering the cloud moves the indices but picks the same points
    (coincident points hash alike: which of them is picked may change, not what is measured). A
    pseudo-random sample in space, of any units and coordinates (no quantisation to overflow).
    """
    n = len(xyz)
    if n <= sample:
        return np.arange(n, dtype=np.int64)
    bits = (np.asarray(xyz, dtype=np.float64) + 0.0).view(np.uint64)  # + 0.0: -0.0 -> 0.0
    h = _mix64(bits[:, 0] ^ np.uint64(0x9E3779B97F4A7C15))
    h = _mix64(h ^ bits[:, 1])
    h = _mix64(h ^ bits[:, 2])
    return np.sort(np.argpartition(h, sample - 1)[:sample])


def _spacing_from(dist: np.ndarray) -> float:
    """Median spacing from (Q, >= 2) sorted k-NN distances whose first column is the point itself."""
    dist = dist[:, 1:4]
    # First neighbour at a non-zero distance (duplicates skipped, up to 3 deep).
    positive = np.where(dist > 0, dist, np.inf).min(axis=1)
    positive = positive[np.isfinite(positive)]
    return median(positive) if len(positive) else 0.0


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
    rng : numpy.random.Generator, optional (default: a sample by the points' coordinates, see ``_sample``)
    sample : int, query points used when N is larger
    """
    return spacing_and_kth_distance(xyz, k, rng=rng, sample=sample, tree=tree)[1]


def spacing_and_kth_distance(xyz: np.ndarray, k: int, *, rng: np.random.Generator | None = None,
                             sample: int = 5000, tree: cKDTree | None = None) -> tuple[float, float]:
    """``(median_spacing(xyz), kth_neighbor_distance(xyz, k))`` from one k-NN query (those two are its halves).

    Parameters
    ----------
    xyz : (N, 3) float64, finite
    k : int, >= 1 (clipped to N - 1)
    rng : numpy.random.Generator, optional (default: a sample by the points' coordinates, see ``_sample``)
    sample : int, query points used when N is larger
    tree : cKDTree of ``xyz``, optional

    Returns
    -------
    spacing, kth_distance : float, the units of ``xyz``
    """
    xyz = check_points(xyz)
    if len(xyz) < 2:
        return 0.0, 0.0
    k = int(min(max(k, 1), len(xyz) - 1))
    query = _sample(xyz, rng, sample)
    kq = max(k + 1, min(4, len(xyz)))
    head = 4 if kq > 4 else 0  # the kernel then answers the 4 nearest (_spacing_from's columns) and the kq-th
    d2 = _kernels.knn_sq_distances(xyz, np.ascontiguousarray(query), kq, _knn_cell(xyz, kq), head=head)
    if d2 is not None:  # the same distances as the tree's (its squared sum, then sqrt)
        dist = np.sqrt(d2)
        return _spacing_from(dist), median(dist[:, -1] if head else dist[:, k])
    tree = kd_tree(xyz) if tree is None else tree
    dist, _ = tree.query(query, k=kq)
    dist = np.asarray(dist).reshape(len(query), -1)
    return _spacing_from(dist), median(dist[:, k])


def _knn_cell(xyz: np.ndarray, k: int) -> float:
    """A voxel size for a grid k-NN search of ``xyz``: about the k-th neighbour distance of a surface sample.

    Only the speed depends on it. The cloud is taken as a surface filling its
    two widest bounding-box sides (a field scan): a cell then holds about ``k``
    / 3 points and a query looks at one or two shells of cells.
    """
    extent = np.sort([float(np.ptp(xyz[:, d])) for d in range(3)])[::-1]
    area = max(extent[0], 1e-12) * max(extent[1], 1e-6 * extent[0], 1e-12)
    return float(max(np.sqrt(area * k / (3.0 * len(xyz))), 1e-9 * max(extent[0], 1e-300)))
