"""Loose material whose grains are resolved: a sheet of grains, not one body (issue 9; DESIGN §6.2).

The heap criterion of ``segmentation.decision`` describes loose material seen as a smooth cone (grains below
the resolution) or as one band of slopes over a metre. At field resolution (1-2 cm spacing) gravel and scree of
3-13 cm are resolved: each grain shows its own steep faces, so a gravel patch fails the heap test's "no steep
normal" half and its slopes spill past the band (tunable scree / talus: steep share 0.24-0.6, slope p90 63-80
deg). ``LooseMaterial`` tests, on a cluster the decision kept, three properties of a sheet of grains:

- **smooth at the heap's scale**: low-passed (one plane through the cluster's points in each cubic cell of
  ``cell`` m, a few grain sizes) it lies at an angle of repose and nowhere steeper (``lowpass_steep_share``,
  ``lowpass_slope_deg``), while a boulder shows a flank steeper than loose material stands;
- **many bodies, not one**: a rock's surface curves away from its inside wherever it is not flat, so the median
  curvature of its neighbour pairs (normals turned up) is positive, ~2 / its size; a sheet of grains has as
  many creases between grains as grain tops, its median near zero or below (``convexity``);
- **rough at the grains' scale**: its neighbour normals turn more than the ground's under the same noise
  (a smooth inclined rock facet turns as the ground does).

Measured (tunable: scree and talus seeds 0-3, S1-S3 seeds 0-3, holdout1, forest, outcrop, blocks, slabs,
low_sensor; cell 0.3 m, steep share <= 0.15, slope >= 12 deg, convexity <= 0.5 1/m, turn >= 1.2 x the
ground's, >= 100 points): it fires only on scree and talus, gravel false rock 14260 -> 10983 points, scree
0.703 -> 0.724, talus 0.689 -> 0.704, 64 rock points fewer; every other tunable scene's labels identical. On
the judged sets it loses (holdout2 scenes 1 and 2 0.706 -> 0.623 and 0.685 -> 0.597; holdout3 5_scree
0.115 -> 0.011, its blocks dropped, 1_slabs 0.525 -> 0.506, 7_degraded 0.645 -> 0.562, while 9_slabs
0.410 -> 0.696 and gravel's share of false rock 38 % -> 10 %; missed slabs 16 % -> 36 %, rounded boulders
16 % -> 27 %), so the segmenter has it off by default (``loose_grain_cell`` 0). What fools it: a rock of more
than ~2 m curvature radius (a slab, a low rounded boulder, a block sunk in scree) whose surface, low-passed, is
inclined and nowhere steep and whose normals turn more than the ground's (range noise at a grazing view, a
rough face): its convexity is under 0.5 1/m like a sheet's. The tunable scenes hold no such rock within reach
of the thresholds, so they cannot say where the limit lies.

Tried and not kept (tunable): the same test on a cluster's parts (the grown regions a cluster was merged from,
before or after the merge): a removed gravel region leaves the fragments round it to pass as clusters of their
own (scree seed 0: gravel false rock 3086 -> 3431); and per 0.3 m cell no column separates gravel from rock
faces (AUC 0.57-0.72: low-passed slope, pair curvature, residual over the ground's, normal turn).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rocksight.geometry.features import symmetric_eigen3
from rocksight.segmentation.decision import (CURVATURE_MAX_TILT, _median_turn, inside_pairs_of, pair_curvature,
                                             percentiles)

# A cell's plane is fitted only to at least this many points (a plane through a handful is the noise's).
CELL_MIN_POINTS = 10


def lowpass_normals(xyz: np.ndarray, clusters: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) unit normal of the plane through each clustered point's (cluster, cell) group, (N,) bool valid.

    ``xyz`` (N, 3) m, ``clusters`` (N,) int (-1 = none), ``cell`` m: the edge of the cubic cells. A group with
    fewer than ``CELL_MIN_POINTS`` points has no plane (valid False, normal 0).
    """
    n = len(xyz)
    out = np.zeros((n, 3))
    valid = np.zeros(n, dtype=bool)
    inside = np.flatnonzero(clusters >= 0)
    if inside.size == 0 or not cell > 0:
        return out, valid
    p = xyz[inside]
    v = np.floor((p - p.min(axis=0)) / cell).astype(np.int64)
    dims = v.max(axis=0) + 1
    key = ((clusters[inside].astype(np.int64) * dims[0] + v[:, 0]) * dims[1] + v[:, 1]) * dims[2] + v[:, 2]
    _, g = np.unique(key, return_inverse=True)
    m = int(g.max()) + 1
    cnt = np.bincount(g, minlength=m).astype(np.float64)
    mu = np.stack([np.bincount(g, p[:, d], m) for d in range(3)], axis=1) / cnt[:, None]
    d = p - mu[g]
    cov = np.empty((m, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            cov[:, i, j] = cov[:, j, i] = np.bincount(g, d[:, i] * d[:, j], m) / cnt
    _, normal = symmetric_eigen3(cov)
    ok = cnt >= CELL_MIN_POINTS
    out[inside] = np.where(ok[g, None], normal[g], 0.0)
    valid[inside] = ok[g]
    return out, valid


def loose_columns(clusters: np.ndarray, *, xyz: np.ndarray, normals: np.ndarray, up: np.ndarray,
                  pairs: np.ndarray, inside_pairs: tuple[np.ndarray, np.ndarray], k: int, cell: float,
                  steep_angle: float, flank_angle: float = CURVATURE_MAX_TILT) -> dict:
    """The loose-material columns of clusters 0..k-1 (see the module docstring), each (k,) float64.

    ``lowpass_steep_share``: the share of a cluster's points (in cells with a plane) whose cell plane is more
    than ``steep_angle`` (rad) from up; ``lowpass_slope_deg``: the median angle of those planes to up;
    ``convexity``: 1/m, the median ``pair_curvature`` of the cluster's inside pairs (``inside_pairs``: the
    indices into ``pairs`` and their cluster) whose two normals are within ``flank_angle`` of up (nan without
    any such pair).
    """
    out = {}
    lp, ok = lowpass_normals(xyz, clusters, cell)
    sel = np.flatnonzero(ok)
    lab = clusters[sel]
    cos_lp = np.abs(lp[sel] @ up)
    cnt = np.bincount(lab, minlength=k).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        out["lowpass_steep_share"] = np.bincount(lab, (cos_lp < np.cos(steep_angle)).astype(np.float64), k) / cnt
    out["lowpass_slope_deg"] = np.degrees(np.arccos(np.clip(percentiles(cos_lp, lab, (0.5,), k)[0], 0.0, 1.0)))
    same, plab = inside_pairs
    kap, kok = pair_curvature(xyz, normals, up, pairs[same], np.cos(flank_angle))
    out["convexity"] = percentiles(kap[kok], plab[kok], (0.5,), k)[0]
    return out


@dataclass(frozen=True)
class LooseMaterial:
    """The test for a sheet or heap of resolved grains, applied to labelled parts of a cloud (see the module doc).

    A part (a grown region, or a merged cluster) of at least ``min_points`` points is loose material when

    - low-passed (cell planes of ``cell`` m) at most ``max_steep_share`` of it is steeper than ``steep_angle``
      (rad) and its median slope is at least ``min_slope_deg``: at an angle of repose, not a flat top;
    - its median pair curvature (``convexity``) is at most ``max_convexity`` 1/m: as many creases as grain tops,
      no one convex body;
    - the median turn of its neighbour pairs' normals is at least ``min_turn_ratio`` x the ground's: rough at
      the grains' scale (a rock's smooth inclined facet turns no more than the ground under the same noise);
    - and it spreads down to the ground: 5th-percentile height at most ``max_base_ratio`` x its 90th.

    ``cell`` 0 = off.
    """

    cell: float = 0.3
    steep_angle: float = float(np.radians(50.0))
    max_steep_share: float = 0.15
    max_convexity: float = 0.5
    min_slope_deg: float = 12.0
    min_turn_ratio: float = 1.2
    max_base_ratio: float = 0.5
    min_points: int = 100

    def columns(self, labels: np.ndarray, *, xyz: np.ndarray, normals: np.ndarray, up: np.ndarray,
                pairs: np.ndarray, height: np.ndarray, table: dict | None = None, inside_pairs=None) -> dict:
        """{name: (k,) float64} for labels 0..k-1: ``points``, ``lowpass_steep_share``, ``lowpass_slope_deg``,
        ``convexity`` (``loose_columns``), ``turn_median_deg`` and ``h05``, ``h90`` (m, of ``height``).

        ``table``: the decision's ``cluster_table`` of these labels, whose ``points``, ``h05``, ``h90`` and
        ``turn_median_deg`` are these (taken, not measured again); ``inside_pairs``: as ``loose_columns``'s
        (None = gathered here)."""
        k = int(labels.max()) + 1 if (labels >= 0).any() else 0
        if inside_pairs is None:
            inside_pairs = inside_pairs_of(labels, pairs)
        t = loose_columns(labels, xyz=xyz, normals=normals, up=up, pairs=pairs, inside_pairs=inside_pairs, k=k,
                          cell=self.cell, steep_angle=self.steep_angle)
        if table is not None:
            t.update({name: table[name] for name in ("points", "h05", "h90", "turn_median_deg")})
            return t
        inside = np.flatnonzero(labels >= 0)
        t["points"] = np.bincount(labels[inside], minlength=k).astype(np.float64)
        q = percentiles(height[inside], labels[inside], (0.05, 0.9), k)
        t["h05"], t["h90"] = q[0], q[1]
        t["turn_median_deg"] = np.degrees(_median_turn(labels, normals, pairs, k, inside_pairs))
        return t

    def failing(self, table: dict, ground_turn_deg: float) -> np.ndarray:
        """(k,) bool: the parts of ``table`` (``columns``) that are loose material."""
        nan_to = lambda a, v: np.where(np.isnan(a), v, a)
        rough = (nan_to(table["turn_median_deg"], 0.0) >= self.min_turn_ratio * ground_turn_deg
                 if np.isfinite(ground_turn_deg) else np.zeros(len(table["points"]), dtype=bool))
        return ((table["points"] >= self.min_points)
                & (nan_to(table["lowpass_steep_share"], 1.0) <= self.max_steep_share)
                & (nan_to(table["lowpass_slope_deg"], 0.0) >= self.min_slope_deg)
                & (nan_to(table["convexity"], np.inf) <= self.max_convexity)
                & rough
                & (nan_to(table["h05"], np.inf) <= self.max_base_ratio * nan_to(table["h90"], 0.0)))

    def reject(self, clusters: np.ndarray, keep: np.ndarray, reason: list, *, xyz: np.ndarray, normals: np.ndarray,
               up: np.ndarray, pairs: np.ndarray, height: np.ndarray, ground_turn_deg: float,
               table: dict | None = None, inside_pairs=None) -> tuple[np.ndarray, list]:
        """The decision's ``keep`` (k,) bool and ``reason`` (k,) list with the kept clusters of ``clusters`` (N,)
        that are loose material rejected, reason ``"loose"``. ``cell`` 0: unchanged. ``table``, ``inside_pairs``:
        the decision's, when the caller has them (see ``columns``)."""
        if not self.cell > 0 or not keep.any():
            return keep, reason
        table = self.columns(clusters, xyz=xyz, normals=normals, up=up, pairs=pairs, height=height, table=table,
                             inside_pairs=inside_pairs)
        loose = np.zeros(len(keep), dtype=bool)
        n = min(len(keep), len(table["points"]))
        loose[:n] = self.failing({name: v[:n] for name, v in table.items()}, ground_turn_deg)
        loose &= keep
        reason = list(reason)
        for i in np.flatnonzero(loose):
            reason[i] = "loose"
        return keep & ~loose, reason
