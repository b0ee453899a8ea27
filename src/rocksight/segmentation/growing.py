"""Region growth under the geometry-texture-space criteria (paper 2.12-2.14, DESIGN §6.2.4).

A neighbour p_t joins the region of the point p_s it is reached from when

- ``|p_s - p_t| <= eps_d``                      (2.12, spatial continuity),
- ``|C_s - C_t|_1 <= eps_c``                    (2.13, lithological consistency),
- ``angle(n_s, n_t) <= eps_theta``              (2.14, structural continuity),

and every joined point becomes a growth front. The test only involves the two
adjacent points and is symmetric, so the grown region of a seed is exactly its
connected component in the graph of neighbour pairs passing all three tests:
``grow_regions`` computes that with one vectorised edge filter and
``scipy.sparse.csgraph.connected_components``; ``grow_regions_bfs`` is the
plain breadth-first reference the tests compare it against.

PCA normals have no sign, so the angle of (2.14) is taken between the
unoriented directions: ``|n_s . n_t| >= cos(eps_theta)``.

Beyond the paper, ``growth_edges`` can hold a pair whose two ends are both
in a given set (``in_range``: the rock colour range) to a tolerance of its
own; ``RockSegmenter`` gives those pairs no colour test at all (see its
``_components``).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from rocksight import _kernels
from rocksight.geometry.neighbors import (
    cKDTree,
    connected_components,
    select_pairs,
)


def growth_edges(pairs: np.ndarray, xyz: np.ndarray, color: np.ndarray | None, normals: np.ndarray, *,
                 max_distance: float, max_color_difference: float, max_normal_angle: float,
                 active: np.ndarray | None = None, in_range: np.ndarray | None = None,
                 max_color_difference_in_range: float | None = None, chunk: int = 32_768) -> np.ndarray:
    """(M,) bool: which neighbour pairs pass the three growth criteria (2.12-2.14).

    Parameters
    ----------
    pairs : (M, 2) int, candidate neighbour pairs (e.g. the radius graph)
    xyz : (N, 3) float64, metres
    color : (N, 3) float64 chromaticity, or None to skip the colour test (2.13); a NaN row is a point of
        unknown colour, whose pairs pass (2.13) on geometry alone
    normals : (N, 3) float64, unit
    max_distance : float, metres (eps_d); ``inf`` skips (2.12)
    max_color_difference : float, L1 chromaticity (eps_c)
    max_normal_angle : float, radians (eps_theta)
    active : (N,) bool, optional
        Only points marked True take part in the growth (e.g. everything but
        the support surface); pairs touching another point never pass.
    in_range : (N,) bool, optional
        With ``max_color_difference_in_range``: the points whose colour is in
        the rock colour range; a pair with both ends in it is held to that
        tolerance (``inf``: no colour test) instead of eps_c.
    max_color_difference_in_range : float, optional, L1 chromaticity
    chunk : int
        Pairs processed at a time (bounds the temporary memory; a chunk's
        gathered rows fit in the CPU cache).
    """
    m = len(pairs)
    keep = np.zeros(m, dtype=bool)
    cos_min, eps_c = _thresholds32(max_normal_angle, max_color_difference)
    d2_max = float(max_distance) ** 2
    use_color = color is not None and np.isfinite(max_color_difference)
    if not use_color or in_range is None or max_color_difference_in_range is None:
        in_range = None
    else:
        eps_in = _eps32(max_color_difference_in_range)
        in_range = np.asarray(in_range, dtype=bool)
    # One gather per endpoint instead of one per quantity, in float32 (the cost is memory traffic; unit
    # normals and chromaticities need no more than float32's 7 digits, and the BFS reference uses the same)
    per_point = [np.asarray(normals, dtype=np.float32)]
    if use_color:
        per_point.append(np.asarray(color, dtype=np.float32))
    table = np.ascontiguousarray(np.hstack(per_point))
    if np.isfinite(d2_max):
        xyz = np.ascontiguousarray(xyz, dtype=np.float64)
    found = _kernels.growth_edges(pairs, table, cos_min, eps_c if use_color else None, active,
                                  xyz if np.isfinite(d2_max) else None, d2_max,
                                  in_range, eps_in if in_range is not None else None)  # compiled: the same expressions
    if found is not None:
        return found
    # Chunks small enough for the gathered rows to stay in cache; np.take, several times faster than
    # fancy indexing for row gathers.
    for start in range(0, m, chunk):
        i = pairs[start:start + chunk, 0]
        j = pairs[start:start + chunk, 1]
        a, b = np.take(table, i, axis=0), np.take(table, j, axis=0)
        # explicit sums (not einsum) so the BFS reference evaluates the very same float expression
        ok = np.abs(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]) >= cos_min  # (2.14)
        if use_color:
            eps = eps_c
            if in_range is not None:
                eps = np.where(np.take(in_range, i) & np.take(in_range, j), eps_in, eps_c)
            ok &= ~((np.abs(a[:, 3] - b[:, 3]) + np.abs(a[:, 4] - b[:, 4])
                     + np.abs(a[:, 5] - b[:, 5])) > eps)  # (2.13); an unknown (NaN) end passes
        if active is not None:
            ok &= np.take(active, i) & np.take(active, j)
        if np.isfinite(d2_max):
            diff = np.take(xyz, i, axis=0) - np.take(xyz, j, axis=0)
            ok &= (diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1] + diff[:, 2] * diff[:, 2]) <= d2_max  # (2.12)
        keep[start:start + chunk] = ok
    return keep


def _thresholds32(max_normal_angle: float, max_color_difference: float) -> tuple[np.float32, np.float32]:
    """cos(eps_theta) and eps_c as float32, the precision both growth implementations compare in."""
    return np.float32(np.cos(max_normal_angle)), _eps32(max_color_difference)


def _eps32(max_color_difference: float) -> np.float32:
    """A colour tolerance as float32 (``inf`` kept: no colour test)."""
    return np.float32(max_color_difference) if np.isfinite(max_color_difference) else np.float32(np.inf)


def connected_regions(n_points: int, pairs: np.ndarray, keep: np.ndarray | None = None) -> np.ndarray:
    """(N,) int32: connected-component id of each point in the graph of the kept pairs."""
    edges = pairs if keep is None else select_pairs(pairs, keep)
    return connected_components(n_points, edges).astype(np.int32)  # numbered as scipy.sparse.csgraph numbers them


def regions_from_seeds(components: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """(N,) int32: region of each point grown from ``seeds`` in order, -1 where none reached.

    A region is numbered by the first seed that reaches it (a later seed that
    falls in an already grown region adds nothing), exactly as a sequential
    breadth-first growth would number it.
    """
    seeds = np.asarray(seeds, dtype=np.int64)
    region_of_component = np.full(int(components.max()) + 1 if len(components) else 0, -1, dtype=np.int32)
    next_id = 0
    for s in seeds:  # K seeds, not N points
        c = components[s]
        if region_of_component[c] < 0:
            region_of_component[c] = next_id
            next_id += 1
    return region_of_component[components] if len(components) else np.zeros(0, np.int32)


def grow_regions(pairs: np.ndarray, xyz: np.ndarray, color: np.ndarray | None, normals: np.ndarray,
                 seeds: np.ndarray, *, max_distance: float, max_color_difference: float,
                 max_normal_angle: float, active: np.ndarray | None = None, in_range: np.ndarray | None = None,
                 max_color_difference_in_range: float | None = None) -> np.ndarray:
    """(N,) int32: the regions grown from ``seeds`` (see module doc), -1 where not reached.

    Parameters
    ----------
    pairs : (M, 2) int, neighbour pairs (the radius graph)
    xyz, color, normals, max_* : as in :func:`growth_edges`
    seeds : (S,) int, point indices, in the order they grow
    """
    keep = growth_edges(pairs, xyz, color, normals, max_distance=max_distance,
                        max_color_difference=max_color_difference, max_normal_angle=max_normal_angle,
                        active=active, in_range=in_range, max_color_difference_in_range=max_color_difference_in_range)
    seeds = np.asarray(seeds, dtype=np.int64)
    if active is not None:
        seeds = seeds[active[seeds]]
    return regions_from_seeds(connected_regions(len(xyz), pairs, keep), seeds)


def grow_regions_bfs(xyz: np.ndarray, color: np.ndarray | None, normals: np.ndarray, seeds: np.ndarray, *,
                     radius: float, max_distance: float, max_color_difference: float,
                     max_normal_angle: float, active: np.ndarray | None = None, in_range: np.ndarray | None = None,
                     max_color_difference_in_range: float | None = None) -> np.ndarray:
    """Reference: the paper's seeded region growth as a plain breadth-first search.

    Slow (a Python loop over points); for tests only. Neighbours are all
    points within ``radius`` (a KD-tree ball query per point); a neighbour
    joins when it passes (2.12-2.14) against the point it is reached from.

    Returns
    -------
    (N,) int32 region per point, numbered by seed order, -1 where not reached.
    """
    n = len(xyz)
    tree = cKDTree(xyz)
    region = np.full(n, -1, dtype=np.int32)
    cos_min, eps_c = _thresholds32(max_normal_angle, max_color_difference)
    eps_in = None
    if in_range is not None and max_color_difference_in_range is not None:
        eps_in = _eps32(max_color_difference_in_range)
    normals = np.asarray(normals, dtype=np.float32)  # the precision of growth_edges
    color = None if color is None else np.asarray(color, dtype=np.float32)
    next_id = 0
    for s in np.asarray(seeds, dtype=np.int64):
        if region[s] >= 0 or (active is not None and not active[s]):
            continue
        region[s] = next_id
        front = deque([int(s)])
        while front:
            p = front.popleft()
            for q in tree.query_ball_point(xyz[p], radius):
                if region[q] >= 0 or (active is not None and not active[q]):
                    continue
                if np.isfinite(max_distance):
                    dx, dy, dz = (float(v) for v in xyz[p] - xyz[q])
                    if dx * dx + dy * dy + dz * dz > float(max_distance) ** 2:  # (2.12)
                        continue
                if color is not None and np.isfinite(max_color_difference):
                    cp, cq = color[p], color[q]
                    eps = eps_in if eps_in is not None and in_range[p] and in_range[q] else eps_c
                    if (abs(cp[0] - cq[0]) + abs(cp[1] - cq[1]) + abs(cp[2] - cq[2])) > eps:  # (2.13)
                        continue
                n_p, n_q = normals[p], normals[q]
                if abs(n_p[0] * n_q[0] + n_p[1] * n_q[1] + n_p[2] * n_q[2]) < cos_min:  # (2.14)
                    continue
                region[q] = next_id
                front.append(q)
        next_id += 1
    return region
