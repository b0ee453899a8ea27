"""Compiled kernels (``kernels.c``), loaded with ctypes when the install built them.

``pip install`` builds ``kernels.c`` into ``_native*.so`` beside this file as an
optional extension (``setup.py``): plain C, no Python or numpy headers, so a C
compiler alone is enough. Where it was not built (no compiler), or with
``ROCKSIGHT_NO_KERNELS=1`` in the environment, or when the library was built
from another ``kernels.c`` than the one beside it (an editable install after a
pull: ``pip install -e .`` builds it again), :func:`available` is False and
every caller takes its numpy / scipy path, which gives the same results
(``tests/geometry/test_kernels.py`` runs both).

Each function here returns None when the kernels are not available or the
kernel declined (out of memory, a grid too large for its keys): the caller then
takes its own path. Inputs are checked by the callers (``geometry.neighbors``).

The radius pairs, the k-NN distances, the nearest labels, the moment sums, the
growth criteria and the pair masks can run on several threads on inputs of
20 000 or more (``ROCKSIGHT_THREADS=N``, or :func:`set_threads`); the results
are the same bits on any number
(tests/geometry/test_kernels.py compares 1, 2, 3 and 8). The default is one: on
this project's shared 2-core machine two gave no reliable gain in a whole
``rocksight segment`` (S1 113k points, paired runs: wall -33 ms at load 1, +35 ms at load 2; later
-3 ms median at load 1.1, 9 of 14 rounds faster, +20 ms CPU; -18 ms at load 2.7, 10 of 12; never on an
idle machine, where the threaded kernels' ~0.1 s could halve).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

_LIB = None  # the loaded library, False once looked for and not found
_INT32_MAX = np.iinfo(np.int32).max
_MAX_THREADS = 8  # kernels.c's RS_MAX_THREADS
_THREAD_MIN_POINTS = 20_000  # smaller inputs: one thread (a thread's start costs more than it saves)


def library_path() -> Path | None:
    """The built library beside this file (``_native`` + an extension-module suffix), or None."""
    from importlib.machinery import EXTENSION_SUFFIXES

    here = Path(__file__).resolve().parent
    for suffix in EXTENSION_SUFFIXES:
        found = here / f"_native{suffix}"
        if found.exists():
            return found
    return None


def _load():
    global _LIB
    if _LIB is None:
        _LIB = False
        path = None if os.environ.get("ROCKSIGHT_NO_KERNELS") else library_path()
        if path is not None:
            try:
                _LIB = _bind(path)
            except (OSError, AttributeError):  # a library from another build: the numpy path
                _LIB = False
    return _LIB or None


def _bind(path: Path):
    import ctypes

    lib = ctypes.CDLL(str(path))
    p, i64, f64 = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double
    if lib.rs_version() != 1:
        raise AttributeError("kernel version")
    lib.rs_source_hash.restype = ctypes.c_char_p
    source = path.parent / "kernels.c"
    if source.exists():  # a library built from another kernels.c (an editable install after a pull): not used
        import zlib

        if lib.rs_source_hash().decode() != f"{zlib.crc32(source.read_bytes()):08x}":
            raise AttributeError("the library was built from another kernels.c: pip install -e . rebuilds it")
    lib.rs_radius_csr.argtypes = [p, i64, f64, p, ctypes.POINTER(ctypes.c_void_p)]
    lib.rs_radius_csr.restype = i64
    lib.rs_free.argtypes = [p]
    lib.rs_free.restype = None
    lib.rs_csr_rows.argtypes = [p, i64, p, p, p]
    lib.rs_csr_rows.restype = None
    lib.rs_knn_d2.argtypes = [p, i64, p, i64, i64, f64, i64, p]
    lib.rs_knn_d2.restype = ctypes.c_int
    lib.rs_moment_sums.argtypes = [p, i64, p, p, p]
    lib.rs_moment_sums.restype = None
    lib.rs_pair_sums.argtypes = [p, p, i64, p, i64, i64, p, p]
    lib.rs_pair_sums.restype = None
    lib.rs_components.argtypes = [i64, p, p, i64, p]
    lib.rs_components.restype = i64
    f32 = ctypes.c_float
    lib.rs_growth_edges.argtypes = [p, p, i64, p, i64, f32, ctypes.c_int, f32, p, f32, p, p, f64, p]
    lib.rs_growth_edges.restype = None
    lib.rs_hop.argtypes = [i64, p, p, i64, p, i64, p, p, f64, p, p, p]
    lib.rs_hop.restype = None
    lib.rs_pair_mask.argtypes = [p, p, i64, p, ctypes.c_int, ctypes.c_int, p, p]
    lib.rs_seed_rounds.argtypes = [p, p, p, i64, i64, i64, f64, i64, p, p]
    lib.rs_seed_rounds.restype = i64
    lib.rs_label_contacts.argtypes = [p, i64, p, i64, f64, p, i64]
    lib.rs_label_contacts.restype = i64
    lib.rs_pair_select.argtypes = [p, p, i64, p, ctypes.c_int, ctypes.c_int, p, p, p]
    lib.rs_pair_select.restype = i64
    lib.rs_pair_cos.argtypes = [p, p, p, p, i64, p]
    lib.rs_pair_cos.restype = None
    lib.rs_normal_moments.argtypes = [p, p, p, i64, i64, p, p]
    lib.rs_normal_moments.restype = None
    lib.rs_axis_sq.argtypes = [p, p, p, i64, p]
    lib.rs_axis_sq.restype = None
    lib.rs_circle_sums.argtypes = [p, p, p, p, i64, i64, p, p, p, p]
    lib.rs_circle_sums.restype = None
    lib.rs_circle_dist.argtypes = [p, p, p, p, i64, i64, p, p, p, p, p]
    lib.rs_circle_dist.restype = None
    lib.rs_pair_mask.restype = None
    lib.rs_label_pairs.argtypes = [p, p, i64, p, p, i64, p, p, p, p, p]
    lib.rs_label_pairs.restype = None
    lib.rs_nearest_label.argtypes = [p, i64, p, p, i64, f64, p, p]
    lib.rs_nearest_label.restype = ctypes.c_int
    lib.rs_eigen_prep.argtypes = [p, i64, p, p, p]
    lib.rs_eigen_prep.restype = None
    lib.rs_eigen_finish.argtypes = [p, i64, p, p, p, p, p]
    lib.rs_eigen_finish.restype = None
    lib.rs_grouped_quantiles.argtypes = [p, p, ctypes.c_int, i64, i64, p, i64, p]
    lib.rs_grouped_quantiles.restype = ctypes.c_int
    lib.rs_set_threads.argtypes = [ctypes.c_int, i64]
    lib.rs_set_threads.restype = None
    lib.rs_set_threads(default_threads(), _THREAD_MIN_POINTS)
    lib.ctypes = ctypes
    return lib


def default_threads() -> int:
    """The threads the kernels use: ``ROCKSIGHT_THREADS`` if set (at most 8), else 1."""
    stated = os.environ.get("ROCKSIGHT_THREADS", "").strip()
    if stated.isdigit() and int(stated) > 0:
        return min(int(stated), _MAX_THREADS)
    return 1


def set_threads(threads: int, min_points: int = _THREAD_MIN_POINTS) -> bool:
    """Let the kernels use ``threads`` threads on inputs of ``min_points`` points or more (fewer: one).

    The results are the same bits whatever the number (each pair's and each query's arithmetic is one
    thread's, in the same order). Returns False when the kernels are not loaded.
    """
    lib = _load()
    if lib is None:
        return False
    lib.rs_set_threads(max(1, min(int(threads), _MAX_THREADS)), max(0, int(min_points)))
    return True


def available() -> bool:
    """True when the compiled kernels are loaded (built, and not switched off by ``ROCKSIGHT_NO_KERNELS``)."""
    return _load() is not None


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


def radius_csr(xyz: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Every pair ``i < j`` within ``radius``, rows ascending and each row's ``j`` ascending.

    Parameters
    ----------
    xyz : (N, 3) float64, C-contiguous, finite
    radius : float, > 0

    Returns
    -------
    indptr : (N+1,) int32 (int64 beyond 2^31 - 1 pairs), the CSR row pointer
    pairs : (M, 2) int32, column-major (each column contiguous)
    or None (no kernels, N >= 2^31 - 1, or the kernel declined)
    """
    lib = _load()
    n = len(xyz)
    if lib is None or n >= _INT32_MAX:
        return None
    indptr = np.empty(n + 1, dtype=np.int64)
    out = lib.ctypes.c_void_p()
    m = lib.rs_radius_csr(_ptr(xyz), n, float(radius), _ptr(indptr), lib.ctypes.byref(out))
    if m < 0:
        return None
    try:
        ij = np.empty((2, m), dtype=np.int32)
        if m:
            lib.rs_csr_rows(_ptr(indptr), n, out.value, _ptr(ij[0]), _ptr(ij[1]))
    finally:
        lib.rs_free(out.value)
    return (indptr.astype(np.int32) if m <= _INT32_MAX else indptr), ij.T


def knn_sq_distances(xyz: np.ndarray, query: np.ndarray, k: int, cell: float, *, head: int = 0) -> np.ndarray | None:
    """(Q, k) float64: the ``k`` smallest squared distances from each query point to ``xyz``, ascending.

    The squared distance is summed x, y, z in that order, as scipy's cKDTree
    sums it, so ``sqrt`` of it is the distance ``cKDTree.query`` returns.

    Parameters
    ----------
    xyz : (N, 3) float64, C-contiguous, finite
    query : (Q, 3) float64, C-contiguous, finite
    k : int, 1 <= k <= N
    cell : float, > 0, the search grid's cell (any gives the same answer; about the k-th distance is fastest)
    head : int
        0 < head < k: only the ``head`` smallest, ascending, then the ``k``-th smallest, (Q, head + 1) -- the
        same values as those columns of the full answer, without sorting the others.
    """
    lib = _load()
    if lib is None:
        return None
    head = int(head) if 0 < head < k else 0
    d2 = np.empty((len(query), head + 1 if head else k))
    if lib.rs_knn_d2(_ptr(xyz), len(xyz), _ptr(query), len(query), int(k), float(cell), head, _ptr(d2)) != 0:
        return None
    return d2


def moment_sums(centred: np.ndarray, indptr: np.ndarray, indices: np.ndarray) -> np.ndarray | None:
    """(N, 10) float64: ``(A + I) @ [x, y, z, xx, yy, zz, xy, xz, yz, 1]`` of the centred points.

    ``A = U + U^T``, ``U`` the CSR upper triangle ``indptr`` / ``indices``;
    summed as ``neighbors.neighbourhood_sums`` sums it (``U @ v``, then
    ``U^T @ v``, then ``+ v``), so the same bits.
    """
    lib = _load()
    if lib is None or indices.dtype != np.int32:
        return None
    n = len(centred)
    indptr = np.ascontiguousarray(indptr, dtype=np.int64)
    indices = np.ascontiguousarray(indices)
    out = np.empty((n, 10))
    lib.rs_moment_sums(_ptr(centred), n, _ptr(indptr), _ptr(indices), _ptr(out))
    return out


def pair_sums(i: np.ndarray, j: np.ndarray, values: np.ndarray) -> np.ndarray | None:
    """(N,) or (N, C) float64: ``bincount(i, values[j]) + bincount(j, values[i])``, each in pair order.

    Parameters
    ----------
    i, j : (M,) int, the pairs' ends
    values : (N,) or (N, C) float64
    """
    lib = _load()
    if lib is None or len(values) >= _INT32_MAX:
        return None
    v = np.ascontiguousarray(values, dtype=np.float64)
    n = len(v)
    ncol = 1 if v.ndim == 1 else v.shape[1]
    i = np.ascontiguousarray(i, dtype=np.int32)
    j = np.ascontiguousarray(j, dtype=np.int32)
    out = np.empty(v.shape)
    scratch = np.empty(v.shape)
    lib.rs_pair_sums(_ptr(i), _ptr(j), len(i), _ptr(v), n, ncol, _ptr(out), _ptr(scratch))
    return out


def components(n_points: int, u: np.ndarray, v: np.ndarray) -> np.ndarray | None:
    """(N,) int32: connected components numbered in the order of their smallest point, or None."""
    lib = _load()
    if lib is None or n_points >= _INT32_MAX:
        return None
    u = np.ascontiguousarray(u, dtype=np.int32)
    v = np.ascontiguousarray(v, dtype=np.int32)
    labels = np.empty(n_points, dtype=np.int32)
    if lib.rs_components(n_points, _ptr(u), _ptr(v), len(u), _ptr(labels)) < 0:
        return None
    return labels


def growth_edges(pairs: np.ndarray, table: np.ndarray, cos_min: np.float32, eps_c: np.float32 | None,
                 active: np.ndarray | None, xyz: np.ndarray | None, d2_max: float,
                 in_range: np.ndarray | None = None, eps_in: np.float32 | None = None) -> np.ndarray | None:
    """(M,) bool: ``segmentation.growing.growth_edges``' three criteria, the same float32 / float64 expressions.

    Parameters
    ----------
    pairs : (M, 2) int
    table : (N, 3) or (N, 6) float32, the unit normals, then the chromaticities when ``eps_c`` is given
    cos_min : float32, cos(eps_theta)
    eps_c : float32 or None (no colour test)
    in_range : (N,) bool or None; with ``eps_in`` (float32), the colour tolerance of a pair whose two ends are in it
    active : (N,) bool or None
    xyz : (N, 3) float64 or None (no distance test)
    d2_max : float, eps_d^2
    """
    lib = _load()
    if lib is None or len(table) >= _INT32_MAX or table.dtype != np.float32 or table.shape[1] != (3 if eps_c is None else 6):
        return None
    pairs = np.asarray(pairs)
    i = np.ascontiguousarray(pairs[:, 0], dtype=np.int32)
    j = np.ascontiguousarray(pairs[:, 1], dtype=np.int32)
    table = np.ascontiguousarray(table)
    act = None if active is None else np.ascontiguousarray(active, dtype=bool)
    inr = None if in_range is None or eps_in is None else np.ascontiguousarray(in_range, dtype=bool)
    pts = None if xyz is None else np.ascontiguousarray(xyz, dtype=np.float64)
    keep = np.empty(len(i), dtype=bool)
    lib.rs_growth_edges(_ptr(i), _ptr(j), len(i), _ptr(table), table.shape[1], float(cos_min), eps_c is not None,
                        float(eps_c if eps_c is not None else 0.0), None if inr is None else _ptr(inr),
                        float(eps_in if inr is not None else 0.0), None if act is None else _ptr(act),
                        None if pts is None else _ptr(pts), float(d2_max), _ptr(keep))
    return keep


def hop(clusters: np.ndarray, edges: np.ndarray, allowed: np.ndarray, hops: int, degree: np.ndarray | None = None,
        min_share: float = 0.0) -> np.ndarray | None:
    """(N,) int32: ``clusters`` grown ``hops`` neighbour hops along ``edges`` into ``allowed`` unlabelled points.

    ``segmentation.multimodal.RockSegmenter._hop``'s rule (a point reached from
    several clusters in one hop joins the largest id; with ``degree``, only once
    ``min_share`` of its neighbours reach it): integers, and the share's float64
    product as numpy forms it, so the same result.

    Parameters
    ----------
    clusters : (N,) int32, -1 for none
    edges : (K, 2) int, each edge once (followed both ways)
    allowed : (N,) bool
    hops : int
    degree : (N,) int, optional: each point's neighbour count in the radius graph
    min_share : float, with ``degree``
    """
    lib = _load()
    n = len(clusters)
    if lib is None or n >= _INT32_MAX or np.asarray(clusters).dtype != np.int32:
        return None
    edges = np.asarray(edges)
    u = np.ascontiguousarray(edges[:, 0], dtype=np.int32)
    v = np.ascontiguousarray(edges[:, 1], dtype=np.int32)
    ok = np.ascontiguousarray(allowed, dtype=bool)
    src = np.ascontiguousarray(clusters)
    out = np.empty(n, dtype=np.int32)
    scratch = np.empty(n, dtype=np.int32)  # (held by a name: a temporary's memory would be freed before the call)
    reached = None if degree is None else np.empty(n, dtype=np.int32)
    deg = None if degree is None else np.ascontiguousarray(degree, dtype=np.int64)
    lib.rs_hop(n, _ptr(u), _ptr(v), len(u), _ptr(ok), max(int(hops), 0), _ptr(src), None if deg is None else _ptr(deg),
               float(min_share), _ptr(out), _ptr(scratch), None if reached is None else _ptr(reached))
    return out


def pair_cos(normals: np.ndarray, pairs: np.ndarray, index: np.ndarray) -> np.ndarray | None:
    """(K,) float64: ``segmentation.decision.pair_cos`` (|cos| between the normals of the pairs ``pairs[index]``,
    the same products and sums in the same order), or None.

    Parameters
    ----------
    normals : (N, 3) float64
    pairs : (M, 2) int32
    index : (K,) int, into ``pairs``
    """
    lib = _load()
    pairs = np.asarray(pairs)
    if lib is None or pairs.dtype != np.int32 or len(normals) >= _INT32_MAX:
        return None
    nrm = np.ascontiguousarray(normals, dtype=np.float64)
    i, j = np.ascontiguousarray(pairs[:, 0]), np.ascontiguousarray(pairs[:, 1])
    idx = np.ascontiguousarray(index, dtype=np.int64)
    out = np.empty(len(idx))
    lib.rs_pair_cos(_ptr(nrm), _ptr(i), _ptr(j), _ptr(idx), len(idx), _ptr(out))
    return out


def normal_moments(normals: np.ndarray, labels: np.ndarray, k: int,
                   weights: np.ndarray | None) -> tuple[np.ndarray, np.ndarray] | None:
    """(k, 6) per-label sums of n_i n_j ((0,0) (0,1) (0,2) (1,1) (1,2) (2,2), times ``weights`` when given) and
    (k,) the labels' counts (summed weights), as ``segmentation.decision._normal_eigen``'s bincounts form them
    (the same bits); or None.

    Parameters
    ----------
    normals : (M, 3) float64
    labels : (M,) int in [0, k)
    weights : (M,) float64 or None
    """
    lib = _load()
    if lib is None:
        return None
    nrm = np.ascontiguousarray(normals, dtype=np.float64)
    lab = np.ascontiguousarray(labels, dtype=np.int64)
    w = None if weights is None else np.ascontiguousarray(weights, dtype=np.float64)
    out, count = np.empty((k, 6)), np.empty(k)
    lib.rs_normal_moments(_ptr(nrm), _ptr(lab), None if w is None else _ptr(w), len(nrm), k, _ptr(out), _ptr(count))
    return out, count


def axis_sq(normals: np.ndarray, labels: np.ndarray, axes: np.ndarray) -> np.ndarray | None:
    """(M,) ((n0 a0 + n1 a1) + n2 a2)^2 of each normal (M, 3) against its label's axis ``axes`` (k, 3), as
    ``segmentation.decision._trim_rounds`` forms it in numpy (the same bits); or None."""
    lib = _load()
    if lib is None:
        return None
    nrm = np.ascontiguousarray(normals, dtype=np.float64)
    lab = np.ascontiguousarray(labels, dtype=np.int64)
    ax = np.ascontiguousarray(axes, dtype=np.float64)
    out = np.empty(len(nrm))
    lib.rs_axis_sq(_ptr(nrm), _ptr(lab), _ptr(ax), len(nrm), _ptr(out))
    return out


def circle_sums(x: np.ndarray, y: np.ndarray, labels: np.ndarray, wt: np.ndarray,
                k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``segmentation.decision._circle``'s per-cluster sums, the same bits: (9, k) n, sxx, sxy, syy, sx, sy,
    s(x r2), s(y r2), s(r2) of the coordinates centred on each cluster's weighted mean, and those (M,), (M,)
    centred coordinates; or None.

    Parameters
    ----------
    x, y : (M,) float64, the points' coordinates across their cluster's axis
    labels : (M,) int in [0, k)
    wt : (M,) float64, 0 or 1
    """
    lib = _load()
    if lib is None:
        return None
    xs, ys, w = (np.ascontiguousarray(v, dtype=np.float64) for v in (x, y, wt))
    lab = np.ascontiguousarray(labels, dtype=np.int64)
    sums, mean = np.empty((9, k)), np.empty((2, k))
    xc, yc = np.empty(len(xs)), np.empty(len(xs))
    lib.rs_circle_sums(_ptr(xs), _ptr(ys), _ptr(lab), _ptr(w), len(xs), k, _ptr(sums), _ptr(mean), _ptr(xc),
                       _ptr(yc))
    return sums, xc, yc


def circle_dist(xc: np.ndarray, yc: np.ndarray, labels: np.ndarray, wt: np.ndarray, k: int, cx: np.ndarray,
                cy: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(M,) hypot(xc - cx[label], yc - cy[label]) - radius[label] and (k,) the sums of its weighted squares per
    label, as ``segmentation.decision._circle`` forms them (the same bits); or None."""
    lib = _load()
    if lib is None:
        return None
    xs, ys, w = (np.ascontiguousarray(v, dtype=np.float64) for v in (xc, yc, wt))
    lab = np.ascontiguousarray(labels, dtype=np.int64)
    c0, c1, r = (np.ascontiguousarray(v, dtype=np.float64) for v in (cx, cy, radius))
    d, ss = np.empty(len(xs)), np.empty(k)
    lib.rs_circle_dist(_ptr(xs), _ptr(ys), _ptr(lab), _ptr(w), len(xs), k, _ptr(c0), _ptr(c1), _ptr(r), _ptr(d),
                       _ptr(ss))
    return d, ss


def _mask_args(pairs: np.ndarray, bits: np.ndarray, both: int, either: int, where: np.ndarray | None):
    """(the arrays the pair-mask kernels read, their leading arguments: the pairs' two columns, their count, the
    bit table, both, either, the where mask) -- the arrays kept by the caller while the kernel runs -- or None
    where the kernels decline (none built, pairs not int32, bits not uint8, masks outside 0..255)."""
    pairs = np.asarray(pairs)
    if _load() is None or pairs.dtype != np.int32 or bits.dtype != np.uint8 or not (0 <= both < 256 and
                                                                                     0 <= either < 256):
        return None
    i, j = np.ascontiguousarray(pairs[:, 0]), np.ascontiguousarray(pairs[:, 1])
    table = np.ascontiguousarray(bits)
    mask = None if where is None else np.ascontiguousarray(where, dtype=bool)
    return (i, j, table, mask), (_ptr(i), _ptr(j), len(i), _ptr(table), int(both), int(either),
                                 None if mask is None else _ptr(mask))


def pair_mask(pairs: np.ndarray, bits: np.ndarray, both: int, either: int,
              where: np.ndarray | None) -> np.ndarray | None:
    """(M,) bool: ``neighbors.pair_mask`` (the bits of ``both`` at both ends, of ``either`` at one end at least)."""
    found = _mask_args(pairs, bits, both, either, where)
    if found is None:
        return None
    arrays, args = found
    keep = np.empty(len(arrays[0]), dtype=bool)
    _load().rs_pair_mask(*args, _ptr(keep))
    return keep


def pair_select(pairs: np.ndarray, bits: np.ndarray, both: int, either: int,
                where: np.ndarray | None) -> np.ndarray | None:
    """(K, 2) int32, each column contiguous: the pairs :func:`pair_mask` keeps, in their order (one pass), or None."""
    found = _mask_args(pairs, bits, both, either, where)
    if found is None:
        return None
    arrays, args = found
    out = np.empty((2, len(arrays[0])), dtype=np.int32)  # pages never written cost nothing
    k = _load().rs_pair_select(*args, _ptr(out[0]), _ptr(out[1]))
    return out[:, :k].T


def label_contacts(xyz: np.ndarray, labels: np.ndarray, k: int, radius: float) -> np.ndarray | None:
    """(P, 2) int32: the distinct label pairs ``a < b`` with a point of ``a`` within ``radius`` of one of ``b``.

    The label pairs of ``radius_csr``'s point pairs (the same squared distances and bound), in no particular
    order, without listing the point pairs. None without the kernels, or where it declines (labels not in
    ``[0, k)``, ``k`` over 4096: its k x k bit table, the grid would overflow).
    """
    lib = _load()
    labels = np.asarray(labels)
    if lib is None or not 0 <= k <= 4096 or len(xyz) >= _INT32_MAX or not radius > 0:
        return None
    if len(labels) and (labels.min() < 0 or labels.max() >= k):
        return None
    xyz = np.ascontiguousarray(xyz, dtype=np.float64)
    lab = np.ascontiguousarray(labels, dtype=np.int32)
    cap = max(k * (k - 1) // 2, 1)  # every pair of labels at most (pages never written cost nothing)
    out = np.empty((cap, 2), dtype=np.int32)
    found = lib.rs_label_contacts(_ptr(xyz), len(xyz), _ptr(lab), int(k), float(radius), _ptr(out), cap)
    return out[:found] if found >= 0 else None


def seed_rounds(xyz: np.ndarray, cand: np.ndarray, comp: np.ndarray, k: int, sep2: float,
                rounds: int) -> tuple[np.ndarray, int] | None:
    """``segmentation.seeds.seed_rounds``' rounds over the ordered candidates ``cand`` and their components
    ``comp`` (>= 0): (seeds, rounds run), the same seeds in the same order, or None without the kernels."""
    lib = _load()
    if lib is None:
        return None
    xyz = np.ascontiguousarray(xyz, dtype=np.float64)
    cand = np.ascontiguousarray(cand, dtype=np.int64)
    comp = np.ascontiguousarray(comp, dtype=np.int64)
    seeds = np.empty(len(cand), dtype=np.int64)
    done = np.zeros(1, dtype=np.int64)
    n_comp = int(comp.max()) + 1 if len(comp) else 0
    found = lib.rs_seed_rounds(_ptr(xyz), _ptr(cand), _ptr(comp), len(cand), n_comp, int(k), float(sep2),
                               int(rounds), _ptr(seeds), _ptr(done))
    return None if found < 0 else (seeds[:found].copy(), int(done[0]))


def label_pairs(pairs: np.ndarray, labels: np.ndarray,
                flag: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``neighbors.label_pairs`` by one pass over the pairs (the same indices), or None.

    Parameters
    ----------
    pairs : (M, 2) int32
    labels : (N,) int, -1 for none (below 2^31 - 1)
    flag : (N,) bool
    """
    lib = _load()
    pairs = np.asarray(pairs)
    n = len(labels)
    if lib is None or pairs.dtype != np.int32 or n >= _INT32_MAX:
        return None
    i, j = np.ascontiguousarray(pairs[:, 0]), np.ascontiguousarray(pairs[:, 1])
    lab = np.ascontiguousarray(labels, dtype=np.int32)
    ok = np.ascontiguousarray(flag, dtype=bool)
    code = np.empty(n, dtype=np.int64)
    counts = np.zeros(2, dtype=np.int64)
    # room for every pair in each output (pages never written cost nothing), filled while counting
    same, same_label = np.empty(len(i), dtype=np.int64), np.empty(len(i), dtype=np.int32)
    both = np.empty(len(i), dtype=np.int64)
    lib.rs_label_pairs(_ptr(i), _ptr(j), len(i), _ptr(lab), _ptr(ok), n, _ptr(code), _ptr(counts), _ptr(same),
                       _ptr(same_label), _ptr(both))
    return same[:counts[0]], same_label[:counts[0]], both[:counts[1]]


def nearest_label(xyz: np.ndarray, labels: np.ndarray, query: np.ndarray,
                  bound: float) -> tuple[np.ndarray, np.ndarray] | None:
    """(Q,) squared distance to each query's nearest point closer than ``bound``, (Q,) int32 that point's label.

    inf and -1 where no point is closer than ``bound``; -2 where points of different labels are at the
    same smallest squared distance (the caller settles those). The squared distance is summed x, y, z,
    and ``bound`` squared, as scipy's cKDTree does, so ``sqrt`` of it is what ``cKDTree.query(query, k=1,
    distance_upper_bound=bound)`` returns and the label is that of the point it returns.

    Parameters
    ----------
    xyz : (N, 3) float64, C-contiguous, finite
    labels : (N,) int32, >= 0
    query : (Q, 3) float64, C-contiguous, finite
    bound : float, > 0, finite
    """
    lib = _load()
    if lib is None or len(xyz) >= _INT32_MAX:
        return None
    lab = np.ascontiguousarray(labels, dtype=np.int32)
    d2 = np.empty(len(query))
    out = np.empty(len(query), dtype=np.int32)
    if lib.rs_nearest_label(_ptr(xyz), len(xyz), _ptr(lab), _ptr(query), len(query), float(bound), _ptr(d2),
                            _ptr(out)) != 0:
        return None
    return d2, out


def eigen_prep(sums: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The first part of ``geometry.features._eigen3`` on the (N, 10) moment sums, the same bits.

    Returns (N, 8) [a00, a11, a22, a01, a02, a12, q, p] (the covariance's distinct entries, its mean
    eigenvalue q and p), (N,) p where p > 0 else 1, and (N,) det(M - q I).
    """
    lib = _load()
    if lib is None:
        return None
    sums = np.ascontiguousarray(sums, dtype=np.float64)
    n = len(sums)
    work, safe, det = np.empty((n, 8)), np.empty(n), np.empty(n)
    lib.rs_eigen_prep(_ptr(sums), n, _ptr(work), _ptr(safe), _ptr(det))
    return work, safe, det


def eigen_finish(work: np.ndarray, cos1: np.ndarray, cos3: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rest of ``_eigen3`` from :func:`eigen_prep`'s work and numpy's cos(phi), cos(phi + 2 pi / 3).

    Returns (N, 3) l1, l2, l3, (N, 3) the unit v3, (N,) bool the rows numpy's eigh solves again.
    """
    lib = _load()
    n = len(work)
    cos1, cos3 = np.ascontiguousarray(cos1, dtype=np.float64), np.ascontiguousarray(cos3, dtype=np.float64)
    values, v3, ill = np.empty((n, 3)), np.empty((n, 3)), np.empty(n, dtype=bool)
    lib.rs_eigen_finish(_ptr(work), n, _ptr(cos1), _ptr(cos3), _ptr(values), _ptr(v3), _ptr(ill))
    return values, v3, ill


def grouped_quantiles(values: np.ndarray, labels: np.ndarray, qs, k: int) -> np.ndarray | None:
    """``segmentation.decision.percentiles`` by selection in C: the same elements, or None.

    (len(qs), k) float64: per label 0..k-1 the element of rank floor(q (n - 1)) of its ``n`` values in
    ascending order (NaN last), NaN where a label has none. None (the caller's numpy path) without the
    kernels, for anything but 1-D values with as many labels in [0, k) and qs in [0, 1], and where numpy's
    answer depends on its sort: the element is a NaN, or a zero where the label holds zeros of both signs.
    """
    lib = _load()
    if lib is None:
        return None
    values = np.ascontiguousarray(values, dtype=np.float64)
    labels = np.asarray(labels)
    if labels.dtype != np.int32:
        labels = labels.astype(np.int64, copy=False)
    labels = np.ascontiguousarray(labels)
    q = np.ascontiguousarray(qs, dtype=np.float64).reshape(-1)
    if values.ndim != 1 or labels.shape != values.shape or not ((q >= 0.0) & (q <= 1.0)).all() or k < 0:
        return None
    out = np.full((len(q), int(k)), np.nan)
    if lib.rs_grouped_quantiles(_ptr(values), _ptr(labels), labels.dtype == np.int64, len(values), int(k), _ptr(q),
                                len(q), _ptr(out)):
        return None
    return out
