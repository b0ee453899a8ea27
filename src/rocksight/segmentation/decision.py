"""Which grown clusters are rock: one per-cluster feature table, one decision over it (DESIGN §6.2).

``cluster_table`` measures every grown cluster once (size, heights above the
support surface, the tilt of its normals against "up", the eigen-structure of
its normals, its neighbour normal turn, its colour, its horizontal extent
against its height); ``decide`` applies the criteria below to the table and
returns keep / reject and the reason per cluster. Both are pure numpy, so a
test can hand ``decide`` a made-up table, and ``--summary`` carries the table
and every rejected cluster's reason (a user can ask *why is this rock not
rock?*).

The criteria (``CRITERIA``), each a physical property, and what would fool it:

``not_protruding``
    A rock stands out of the ground: its 90th-percentile height above the
    support surface reaches ``min_protrusion``. Fooled by a rock buried flush
    with the ground (labelled ground), and by a soil mound (kept unless
    ``heap`` catches it).
``floating``
    A rock rests on the ground: its 5th-percentile height is at most
    ``max_base_height``. Fooled by a rock on a ledge the ground model did not
    follow (dropped), or by a canopy that reaches down to the ground (kept
    unless ``incoherent`` or ``trunk``).
``incoherent``
    A rock's surface is a surface: the median angle between the normals of its
    neighbour pairs is within ``turn_limit`` (the growth's eps_theta, or a
    multiple of the ground's own median turn under range noise). Grass, twigs
    and foliage hold together through a few chance pairs while most turn far
    more. Fooled by a dense shrub with large flat leaves (kept) and by a rock
    so rough at the neighbourhood scale that it is as noisy as foliage
    (dropped, e.g. heavy range noise on a small rock).
``trunk``
    A trunk is a narrow vertical cylinder that continues upward: its normals
    are horizontal (mean (n . up)^2 at most ``max_trunk_tilt``), its axis
    (the direction its normals are perpendicular to) is within
    ``max_trunk_axis_angle`` of up, its horizontal extent is at most
    ``max_trunk_width`` (0 = no cap, the default: old trunks with their root
    flare are 0.7 m wide and more) and its height is at least
    ``min_trunk_slenderness`` times that extent. A boulder seen only from the
    side (all normals near horizontal too) is wider than it is tall; an
    outcrop face is wide. Fooled
    by a narrow upright rock pillar (dropped) and by a stump shorter than it
    is wide (kept). Bark colour is not used: bark, soil and many rocks share
    the same browns and greys.
``heap``
    Loose material (gravel heaps, scree, soil mounds) stands AT its angle of
    repose (25-40 deg) and never steeper: fewer than ``min_steep_fraction`` of
    its normals are more than ``steep_angle`` from up (a rock shows a steeper
    flank somewhere), while its median slope is at least ``heap_min_slope``
    (its surface is mostly flank, not a flat top), and it spreads down to the
    ground: its 5th-percentile height is at most ``heap_max_base_ratio`` x
    its 90th (a rock's top seen above flanks that growth or occlusion cut off
    sits clear of the ground; loose material cannot). A tabular slab or a
    pavement has a flat top (median slope near 0 plus noise) and is kept.
    The grains' own roughness is not used: at 1-3 cm range noise and a
    5-7 cm neighbourhood, a gravel heap's normals turn no more than the
    ground's. Fooled by a low dome-shaped rock with no flank steeper than
    ``steep_angle`` (dropped) and by a heap with a steep cut face (kept).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# The decision's criteria in the order a reason is reported (the first failing one is the reason).
CRITERIA = ("not_protruding", "floating", "incoherent", "trunk", "heap")

# The table's columns (all (k,) float64 arrays), with their units.
COLUMNS = {
    "points": "points",
    "area": "m^2 (points x median spacing^2, at the local sampling density)",
    "h05": "m above the support surface (5th percentile)",
    "h50": "m (median)",
    "h90": "m (90th percentile)",
    "height_extent": "m (h95 - h05)",
    "width": "m: horizontal extent along the cluster's major horizontal axis (p95 - p05)",
    "depth": "m: horizontal extent along its minor horizontal axis (p95 - p05)",
    "tilt2_mean": "mean (n . up)^2: 1 = every normal vertical (a flat top), 0 = every normal horizontal",
    "top_share": "share of normals within 45 deg of up",
    "steep_share": "share of normals more than steep_angle from up",
    "slope_median_deg": "median angle between the normals and up (0 = flat, 90 = vertical)",
    "normal_eig1": "largest eigenvalue of mean(n n^T) (1 = a plane)",
    "normal_eig2": "middle eigenvalue (~1/2 with eig1 on a cylinder)",
    "normal_eig3": "smallest eigenvalue (~0 on a cylinder or a plane)",
    "normal_axis_up_deg": "deg between the dominant normal direction and up (0 = a flat top, 90 = a wall)",
    "cylinder_axis_up_deg": "deg between the least normal direction (a cylinder's axis) and up",
    "turn_median_deg": "median angle between the normals of neighbour pairs inside the cluster",
    "chroma_r": "mean chromaticity r/(r+g+b) (nan without colour)",
    "chroma_g": "mean chromaticity g/(r+g+b)",
    "chroma_spread": "RMS chromaticity distance to the cluster mean",
}


@dataclass(frozen=True)
class DecisionThresholds:
    """The thresholds the decision compares the table with (metres, degrees, shares)."""

    min_protrusion: float
    max_base_height: float
    turn_limit_deg: float
    ground_turn_deg: float
    max_trunk_tilt: float
    max_trunk_axis_angle: float
    max_trunk_width: float
    min_trunk_slenderness: float
    min_steep_fraction: float
    heap_min_slope: float
    heap_max_base_ratio: float

    def as_dict(self) -> dict:
        return {k: float(v) for k, v in self.__dict__.items()}


def failing(table: dict, t: DecisionThresholds) -> dict:
    """{criterion: (k,) bool}: which clusters fail each criterion (see the module docstring)."""
    nan_false = lambda a: np.nan_to_num(a, nan=0.0)  # noqa: E731  (empty statistics never fail a test)
    trunk = ((table["tilt2_mean"] <= t.max_trunk_tilt)
             & (table["cylinder_axis_up_deg"] <= t.max_trunk_axis_angle)
             & ((table["width"] <= t.max_trunk_width) | (t.max_trunk_width <= 0))
             & (table["height_extent"] >= t.min_trunk_slenderness * table["width"]))
    heap = ((table["steep_share"] < t.min_steep_fraction) & (table["slope_median_deg"] >= t.heap_min_slope)
            & (table["h05"] <= t.heap_max_base_ratio * table["h90"]))
    return {
        "not_protruding": ~(table["h90"] >= t.min_protrusion),
        "floating": nan_false(table["h05"]) > t.max_base_height,
        "incoherent": nan_false(table["turn_median_deg"]) > t.turn_limit_deg,
        "trunk": trunk,
        "heap": heap if t.min_steep_fraction > 0 else np.zeros(len(heap), bool),
    }


def decide(table: dict, thresholds: DecisionThresholds) -> tuple[np.ndarray, list]:
    """(k,) bool keep, and per cluster the reason it is rejected (the first failing criterion) or None."""
    fails = failing(table, thresholds)
    k = len(table["points"])
    keep = np.ones(k, dtype=bool)
    reason: list = [None] * k
    for name in CRITERIA:
        newly = fails[name] & keep
        for i in np.flatnonzero(newly):
            reason[i] = name
        keep &= ~fails[name]
    return keep, reason


def table_rows(table: dict, keep: np.ndarray, reason: list, ids: np.ndarray | None = None) -> list[dict]:
    """The table as JSON-ready rows (one dict per cluster: its columns, ``keep`` and ``reason``)."""
    rows = []
    for i in range(len(keep)):
        row = {"id": int(i if ids is None else ids[i])}
        for name in COLUMNS:
            v = float(table[name][i])
            row[name] = round(v, 5) if np.isfinite(v) else None
        row["keep"] = bool(keep[i])
        row["reason"] = reason[i]
        rows.append(row)
    return rows


# ---------------------------------------------------------------------------------------------- the table
def cluster_table(clusters: np.ndarray, *, height: np.ndarray, normals: np.ndarray, up: np.ndarray,
                  plane: np.ndarray, pairs: np.ndarray, color: np.ndarray | None, weights: np.ndarray | None,
                  spacing: float, steep_angle: float) -> dict:
    """The per-cluster feature table of ``COLUMNS``, for cluster ids 0..k-1 (k = clusters.max() + 1).

    Parameters
    ----------
    clusters : (N,) int, cluster id per point, -1 for none
    height : (N,) float64, metres above the support surface
    normals : (N, 3) float64, unit (unoriented)
    up : (3,) float64, unit
    plane : (N, 2) float64, metres: horizontal coordinates (orthogonal to ``up``)
    pairs : (M, 2) int, neighbour pairs of the radius graph
    color : (N, 3) float64 chromaticity, or None
    weights : (N,) float64 or None: points a point stands for at the median sampling density
    spacing : float, metres, median point spacing
    steep_angle : float, radians
    """
    k = int(clusters.max()) + 1 if (clusters >= 0).any() else 0
    inside = clusters >= 0
    c = clusters[inside]
    n = np.bincount(c, minlength=k).astype(np.float64)
    w = np.maximum(n, 1.0)
    mean = lambda v: np.bincount(c, weights=v, minlength=k) / w  # noqa: E731
    h = height[inside]
    nrm = normals[inside]
    cos_up = nrm @ up
    t = {"points": n}
    pw = np.ones(c.size) if weights is None else weights[inside]
    t["area"] = np.bincount(c, weights=pw, minlength=k) * spacing**2
    q = percentiles(h, c, (0.05, 0.5, 0.9, 0.95), k)
    t["h05"], t["h50"], t["h90"] = q[0], q[1], q[2]
    t["height_extent"] = q[3] - q[0]
    t["width"], t["depth"] = _horizontal_extents(plane[inside], c, k)
    t["tilt2_mean"] = mean(cos_up**2)
    t["top_share"] = mean((np.abs(cos_up) >= np.cos(np.radians(45.0))).astype(np.float64))
    t["steep_share"] = mean((np.abs(cos_up) < np.cos(steep_angle)).astype(np.float64))
    # the median slope without arccos of every point: the median |cos| (cos is monotonic on [0, pi/2])
    t["slope_median_deg"] = np.degrees(np.arccos(np.clip(percentiles(np.abs(cos_up), c, (0.5,), k)[0], 0.0, 1.0)))
    vals, vecs = _normal_eigen(nrm, c, k)
    t["normal_eig1"], t["normal_eig2"], t["normal_eig3"] = vals[:, 2], vals[:, 1], vals[:, 0]
    t["normal_axis_up_deg"] = np.degrees(np.arccos(np.clip(np.abs(vecs[:, 2, :] @ up), 0.0, 1.0)))
    t["cylinder_axis_up_deg"] = np.degrees(np.arccos(np.clip(np.abs(vecs[:, 0, :] @ up), 0.0, 1.0)))
    t["turn_median_deg"] = np.degrees(_median_turn(clusters, normals, pairs, k))
    if color is None:
        for name in ("chroma_r", "chroma_g", "chroma_spread"):
            t[name] = np.full(k, np.nan)
    else:
        col = color[inside]
        r, g, b = mean(col[:, 0]), mean(col[:, 1]), mean(col[:, 2])
        t["chroma_r"], t["chroma_g"] = r, g
        d2 = (col[:, 0] - r[c]) ** 2 + (col[:, 1] - g[c]) ** 2 + (col[:, 2] - b[c]) ** 2
        t["chroma_spread"] = np.sqrt(mean(d2))
    empty = n == 0
    for name in t:
        if name not in ("points", "area"):
            t[name] = np.where(empty, np.nan, t[name])
    return t


def pair_cos(normals: np.ndarray, pairs: np.ndarray, index: np.ndarray, chunk: int = 1 << 20) -> np.ndarray:
    """(K,) |cos| of the angle between the (unoriented) normals of the pairs ``pairs[index]``.

    In chunks: the gathered (K, 3) normals of 20 M pairs (1.6 M points) would take 1 GB."""
    out = np.empty(len(index))
    for start in range(0, len(index), chunk):
        sel = index[start:start + chunk]
        a = np.take(normals, np.take(pairs[:, 0], sel), axis=0)  # np.take: ~3x faster than fancy row indexing
        b = np.take(normals, np.take(pairs[:, 1], sel), axis=0)
        out[start:start + chunk] = np.abs(np.einsum("ij,ij->i", a, b))
    return out


def _median_turn(clusters, normals, pairs, k: int) -> np.ndarray:
    """(k,) radians: the (lower) median angle between the normals of the neighbour pairs inside each cluster."""
    if k == 0 or len(pairs) == 0:
        return np.full(k, np.nan)
    ca, cb = np.take(clusters, pairs[:, 0]), np.take(clusters, pairs[:, 1])
    same = np.flatnonzero((ca == cb) & (ca >= 0))
    if same.size == 0:
        return np.full(k, np.nan)
    turn = np.arccos(np.clip(pair_cos(normals, pairs, same), 0.0, 1.0))
    return percentiles(turn, ca[same], (0.5,), k)[0]


def _normal_eigen(normals: np.ndarray, labels: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(k, 3) ascending eigenvalues and (k, 3, 3) eigenvectors (columns) of mean(n n^T) per label."""
    outer = np.einsum("ni,nj->nij", normals, normals).reshape(-1, 9)
    sums = np.stack([np.bincount(labels, weights=outer[:, j], minlength=k) for j in range(9)], axis=1)
    m = sums.reshape(k, 3, 3) / np.maximum(np.bincount(labels, minlength=k), 1)[:, None, None]
    vals, vecs = np.linalg.eigh(m)
    return vals, np.transpose(vecs, (0, 2, 1))  # vecs[:, j] = eigenvector j (as a row)


def _horizontal_extents(plane: np.ndarray, labels: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(k,), (k,) metres: p95 - p05 of the horizontal coordinates along each cluster's major and minor axes."""
    n = np.maximum(np.bincount(labels, minlength=k), 1)
    mu = np.stack([np.bincount(labels, weights=plane[:, d], minlength=k) for d in range(2)], 1) / n[:, None]
    d = plane - mu[labels]
    sxx = np.bincount(labels, weights=d[:, 0] ** 2, minlength=k) / n
    syy = np.bincount(labels, weights=d[:, 1] ** 2, minlength=k) / n
    sxy = np.bincount(labels, weights=d[:, 0] * d[:, 1], minlength=k) / n
    angle = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)  # major axis direction
    ca, sa = np.cos(angle)[labels], np.sin(angle)[labels]
    major = d[:, 0] * ca + d[:, 1] * sa
    minor = -d[:, 0] * sa + d[:, 1] * ca
    qa = percentiles(major, labels, (0.05, 0.95), k)
    qb = percentiles(minor, labels, (0.05, 0.95), k)
    return qa[1] - qa[0], qb[1] - qb[0]


def percentiles(values: np.ndarray, labels: np.ndarray, qs, k: int) -> np.ndarray:
    """(len(qs), k): the ``q`` quantiles (0..1, lower) of ``values`` within each label 0..k-1 (nan where empty)."""
    counts = np.bincount(labels, minlength=k)
    by_value = np.argsort(values)
    # stable by label: a radix sort for 16-bit keys, several times faster than lexsort
    order = by_value[np.argsort(labels[by_value].astype(np.int16 if k < 2**15 else np.int32), kind="stable")]
    vs = values[order]
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    out = np.full((len(qs), k), np.nan)
    has = counts > 0
    for j, q in enumerate(qs):
        out[j, has] = vs[starts[has] + np.floor(q * (counts[has] - 1)).astype(np.int64)]
    return out
