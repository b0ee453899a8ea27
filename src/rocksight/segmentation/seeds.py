"""Adaptive seed selection from physical priors (paper 2.11, DESIGN §6.2.3).

A seed candidate is dense (rho >= T_rho: filters vegetation and stray
returns), rough (sigma^2 >= T_sigma: filters flat hard ground) and has a colour
in the rock range [C_min, C_max]; the K densest candidates, spread apart, are
the seeds of a round.
"""

from __future__ import annotations

import numpy as np

from rocksight import _kernels
from rocksight.geometry.order_stats import percentile as percentile_of


def statistical_threshold(values: np.ndarray, percentile: float, fixed: float = 0.0) -> float:
    """``fixed`` if > 0, else the ``percentile`` of the finite ``values`` (0.0 for no values)."""
    if fixed > 0:
        return float(fixed)
    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return 0.0
    return percentile_of(values, percentile)


def local_reference_density(xyz: np.ndarray, density: np.ndarray, window: float) -> np.ndarray:
    """(N,) float64: the mean density rho of the points around each point, over a ~``window`` scale.

    Beyond the paper: the sampling density of an accumulated LiDAR map falls
    with range (and rises where several viewpoints overlap), so one global
    T_rho keeps the near field and drops every far rock. Dividing rho by this
    reference gives a relative density (1 = as dense as its surroundings)
    whose threshold means the same near and far: vegetation and stray
    returns are sparse *relative to their neighbourhood*.

    The reference is the mean rho over a 3-D grid of cells of size ``window``,
    averaged over two grids shifted by half a cell (so a point near a cell
    boundary is not judged by one side only).

    Parameters
    ----------
    xyz : (N, 3) float64, metres
    density : (N,) int or float, rho of each point
    window : float, metres, > 0
    """
    n = len(xyz)
    if n == 0:
        return np.zeros(0)
    rho = np.asarray(density, dtype=np.float64)
    # column by column: numpy's min / max along axis 0 of an (N, 3) array is several times slower
    columns = [np.ascontiguousarray(xyz[:, d]) for d in range(3)]
    lo = [c.min() for c in columns]
    out = np.zeros(n)
    for shift in (0.0, 0.5):
        cells = [np.floor((c - c_lo) / window + shift).astype(np.int64) for c, c_lo in zip(columns, lo)]
        for c in cells:
            c -= c.min()
        dims = np.array([c.max() for c in cells]) + 1
        key = (cells[0] * dims[1] + cells[1]) * dims[2] + cells[2]
        if np.prod(dims.astype(np.float64)) <= 4 * n + 1_000_000:
            # few cells (a window of ~1 m): sum and count on the dense grid, no sort; the very sums and
            # counts np.unique's inverse gives (bincount adds each cell's values in point order either way)
            sums, counts = np.bincount(key, weights=rho), np.bincount(key)
            out += sums[key] / counts[key]
        else:
            _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
            out += np.bincount(inverse, weights=rho)[inverse] / counts[inverse]
    return np.maximum(out / 2.0, 1.0)


def in_color_range(color: np.ndarray | None, color_min, color_max) -> np.ndarray:
    """(N,) bool: chromaticity inside the box [C_min, C_max] (False for a NaN row, unknown colour).

    Parameters
    ----------
    color : (N, 3) float64 chromaticity or None
    color_min, color_max : 3 floats, chromaticity
    """
    if color is None:
        raise ValueError("in_color_range needs colours; test `color is None` before calling")
    lo = np.asarray(color_min, dtype=np.float64)
    hi = np.asarray(color_max, dtype=np.float64)
    inside = np.ones(len(color), dtype=bool)
    for d in range(color.shape[1]):  # column by column: ~4x faster than all(axis=1) over (N, 3) booleans
        c = color[:, d]
        inside &= (c >= lo[d]) & (c <= hi[d])
    return inside


def spread_seeds(candidates: np.ndarray, xyz: np.ndarray, score: np.ndarray, k: int, separation: float) -> np.ndarray:
    """Up to ``k`` candidates with the highest ``score``, each at least ``separation`` from the others.

    Greedy: take the best remaining candidate, discard every candidate within
    ``separation`` of it, repeat. Ties in ``score`` go to the lower index, so
    the choice is deterministic.

    Parameters
    ----------
    candidates : (C,) int64, point indices
    xyz : (N, 3) float64, metres
    score : (N,) float, higher is better (the density rho in the paper)
    k : int
    separation : float, metres

    Returns
    -------
    (<=k,) int64 point indices, best first.
    """
    candidates = np.asarray(candidates, dtype=np.int64)
    if candidates.size == 0 or k <= 0:
        return np.zeros(0, dtype=np.int64)
    order = candidates[np.lexsort((candidates, -np.asarray(score)[candidates]))]
    pts = xyz[order]
    alive = np.ones(len(order), dtype=bool)
    chosen: list[int] = []
    sep2 = float(separation) ** 2
    pos = 0
    while len(chosen) < k:
        remaining = np.flatnonzero(alive[pos:])
        if remaining.size == 0:
            break
        pos += int(remaining[0])
        chosen.append(int(order[pos]))
        d = pts - pts[pos]
        alive &= np.einsum("ij,ij->i", d, d) >= sep2
        alive[pos] = False
    return np.asarray(chosen, dtype=np.int64)


def seed_rounds(xyz: np.ndarray, score: np.ndarray, candidate: np.ndarray, components: np.ndarray, *, k: int,
                separation: float, rounds: int) -> tuple[np.ndarray, int]:
    """Seeds of successive rounds: each round takes up to ``k`` spread seeds among the candidates left.

    A round is :func:`spread_seeds` on the candidates not yet reached (also
    skipping candidates in a region a seed of the round already grows); every
    candidate in the grown region of a seed (its component in the growth
    graph) is then used up. ``rounds = 1`` is the paper; ``rounds = 0`` runs
    until no candidate is left, which grows every component holding a
    candidate.

    Parameters
    ----------
    xyz : (N, 3) float64
    score : (N,) float, seed priority (density rho)
    candidate : (N,) bool, S_rock within the colour range
    components : (N,) int, growth component of each point
    k, separation, rounds : see RockSegmenter

    Returns
    -------
    seeds : (S,) int64, point indices in the order taken
    rounds_run : int
    """
    cand = np.flatnonzero(candidate)
    if cand.size == 0:
        return np.zeros(0, dtype=np.int64), 0
    cand = cand[np.lexsort((cand, -np.asarray(score)[cand]))]  # best first, ties by index
    comp = np.asarray(components)[cand]
    sep2 = float(separation) ** 2
    if k <= 0:
        return np.zeros(0, dtype=np.int64), 0
    found = _kernels.seed_rounds(xyz, cand, comp, k, sep2, rounds)  # compiled when built: the same seeds
    if found is not None:
        return found
    # Candidates grouped by component, so a grown region is used up in O(its size).
    by_comp = np.argsort(comp, kind="stable")
    comp_sorted = comp[by_comp]
    alive = np.ones(cand.size, dtype=bool)
    seeds: list[int] = []
    done = 0
    head = 0  # every candidate before head is used up
    block = 256
    while rounds == 0 or done < rounds:
        while head < cand.size and not alive[head]:
            head += 1
        if head >= cand.size:
            break
        chosen: list[int] = []  # positions in cand
        pos = head
        while len(chosen) < k and pos < cand.size:
            window = np.flatnonzero(alive[pos:pos + block]) + pos
            if window.size == 0:
                pos += block
                continue
            if chosen:
                # spread: far from this round's seeds, and not in a region one of them already grows
                d = xyz[cand[window]][:, None, :] - xyz[cand[chosen]][None, :, :]
                d2 = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]  # ((dx^2 + dy^2) + dz^2), as the kernel sums
                d2 += d[..., 2] * d[..., 2]
                far = (d2 >= sep2).all(axis=1)
                far &= ~np.isin(comp[window], comp[chosen])
                window = window[far]
                if window.size == 0:
                    pos += block
                    continue
            chosen.append(int(window[0]))
            pos = int(window[0]) + 1
        for c in chosen:
            seeds.append(int(cand[c]))
        for c in {int(comp[c]) for c in chosen}:
            lo, hi = np.searchsorted(comp_sorted, [c, c + 1])
            alive[by_comp[lo:hi]] = False
        done += 1
    return np.asarray(seeds, dtype=np.int64), done
