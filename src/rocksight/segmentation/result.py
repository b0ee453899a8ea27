"""SegmentationResult: what every segmenter returns, for every input point in input order."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class SegmentationResult:
    """Rock / non-rock labels and rock clusters of a cloud.

    Attributes
    ----------
    label : (N,) uint8
        1 rock, 0 non-rock, for every input point in input order (non-finite
        points and points outside the work radius are 0).
    cluster : (N,) int32
        Rock cluster id ``0..K-1`` (compact) for rock points, -1 otherwise.
    thresholds : dict
        Every threshold actually used (after auto radius, statistical
        thresholds and unit scaling), in the cloud's units and radians.
    clusters : list of dict
        Per cluster: ``id``, ``points`` (count), ``centroid`` [x, y, z],
        ``extent`` [dx, dy, dz] (axis-aligned size).
    timings : dict of str -> float
        Seconds per stage.
    warnings : list of str
        Anything the user should know (no colour, no rock found, suspicious units...).
    seeds : (S,) int64
        Input indices of the seeds that grew (in the order they were taken).
    up : (3,) float64 or None
        Gravity's up in the cloud's frame, as used (None: the method uses none).
    up_source : str or None
        Where ``up`` came from: "cloud_frame" | "hand_eye" | "camera_pose" |
        "estimated" (or "given" by a caller that did not say).
    filled : (N,) bool, or (0,) for none
        The rock points only the surface fill took (``RockSegmenter._fill_surface``:
        holes where growth found the surface's normals or colours incoherent).
        They are rock, but no sampler should be seated on them:
        :attr:`strike_cluster` leaves them out.
    decisions : list of dict
        The per-cluster feature table of the grown clusters
        (``segmentation.decision``): one row per cluster with its features,
        ``keep``, the ``reason`` it was rejected (None if kept) and the
        ``cluster`` id it has in this result (None if rejected).
    """

    label: np.ndarray
    cluster: np.ndarray
    thresholds: dict = field(default_factory=dict)
    clusters: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    seeds: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    up: np.ndarray | None = None
    up_source: str | None = None
    decisions: list = field(default_factory=list)
    filled: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))

    @property
    def strike_cluster(self) -> np.ndarray:
        """(N,) int32: ``cluster`` without the points the surface fill alone took (-1 there): what the sampling
        planner is given, so a footprint is seated only where growth found the surface coherent."""
        if not self.filled.any():
            return self.cluster
        out = self.cluster.copy()
        out[self.filled] = -1
        return out

    @property
    def n_clusters(self) -> int:
        return len(self.clusters)

    def summary(self) -> dict:
        """JSON-ready summary (no per-point arrays)."""
        return {
            "points": int(self.label.size),
            "rock_points": int(np.count_nonzero(self.label)),
            "clusters": self.clusters,
            "thresholds": self.thresholds,
            "timings": self.timings,
            "warnings": list(self.warnings),
            "seeds": [int(s) for s in self.seeds],
            "up": None if self.up is None else [float(v) for v in self.up],
            "up_source": self.up_source,
            "decisions": list(self.decisions),
        }


def compact_cluster_ids(cluster: np.ndarray) -> np.ndarray:
    """(N,) int32: ids renumbered 0..K-1 by decreasing size (ties: first point), -1 kept.

    Parameters
    ----------
    cluster : (N,) int, any non-negative ids for clustered points, negative for none
    """
    cluster = np.asarray(cluster)
    out = np.full(cluster.shape, -1, dtype=np.int32)
    inside = cluster >= 0
    if not inside.any():
        return out
    ids, first, inverse, counts = np.unique(cluster[inside], return_index=True, return_inverse=True,
                                            return_counts=True)
    order = np.lexsort((first, -counts))  # biggest first, then by first occurrence
    rank = np.empty(len(ids), dtype=np.int32)
    rank[order] = np.arange(len(ids), dtype=np.int32)
    out[inside] = rank[inverse]
    return out


def cluster_summaries(xyz: np.ndarray, cluster: np.ndarray) -> list[dict]:
    """Per compact cluster id: id, point count, centroid and axis-aligned extent (metres).

    Parameters
    ----------
    xyz : (N, 3) float64
    cluster : (N,) int32, compact ids 0..K-1, -1 for none
    """
    inside = cluster >= 0
    if not inside.any():
        return []
    k = int(cluster.max()) + 1
    c = cluster[inside]
    p = xyz[inside]
    counts = np.bincount(c, minlength=k)
    centroid = np.column_stack([np.bincount(c, weights=p[:, a], minlength=k) for a in range(3)]) / counts[:, None]
    # the extremes per id from one stable sort by id (reduceat over each id's run; ufunc.at was ~5x slower)
    order = np.argsort(c, kind="stable")
    present = np.flatnonzero(counts)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])[present]
    lo = np.full((k, 3), np.inf)
    hi = np.full((k, 3), -np.inf)
    ps = p[order]
    lo[present] = np.minimum.reduceat(ps, starts, axis=0)
    hi[present] = np.maximum.reduceat(ps, starts, axis=0)
    return [
        {"id": i, "points": int(counts[i]), "centroid": [float(v) for v in centroid[i]],
         "extent": [float(v) for v in hi[i] - lo[i]]}
        for i in range(k)
    ]


def empty_result(n: int, *, thresholds: dict | None = None, timings: dict | None = None,
                 warnings: list | None = None, up=None, up_source: str | None = None) -> SegmentationResult:
    """All points non-rock."""
    return SegmentationResult(
        label=np.zeros(n, dtype=np.uint8),
        cluster=np.full(n, -1, dtype=np.int32),
        thresholds=dict(thresholds or {}),
        clusters=[],
        timings=dict(timings or {}),
        warnings=list(warnings or []),
        up=None if up is None else np.asarray(up, dtype=np.float64),
        up_source=up_source,
    )


def result_from_clusters(n_input: int, index: np.ndarray, xyz_work: np.ndarray, cluster_work: np.ndarray, *,
                         thresholds: dict, timings: dict, warnings: list,
                         seeds_work: np.ndarray | None = None, up=None, up_source: str | None = None,
                         decisions: list | None = None, filled_work: np.ndarray | None = None) -> SegmentationResult:
    """Scatter per-work-point clusters back to every input point, in input order.

    Parameters
    ----------
    n_input : int, points in the input cloud
    index : (W,) int64, input index of each work point (finite, inside the crop)
    xyz_work : (W, 3) float64
    cluster_work : (W,) int, cluster id per work point, -1 for none (any ids)
    seeds_work : (S,) int, seeds as work-point indices
    filled_work : (W,) bool, the work points only the surface fill took (None: none)
    """
    compact = compact_cluster_ids(cluster_work)
    cluster = np.full(n_input, -1, dtype=np.int32)
    cluster[index] = compact
    label = (cluster >= 0).astype(np.uint8)
    seeds = np.zeros(0, np.int64) if seeds_work is None else np.asarray(index)[np.asarray(seeds_work, dtype=np.int64)]
    filled = np.zeros(0, bool)
    if filled_work is not None and np.any(filled_work):
        filled = np.zeros(n_input, bool)
        filled[index] = filled_work
    return SegmentationResult(
        label=label,
        cluster=cluster,
        thresholds=dict(thresholds),
        clusters=cluster_summaries(xyz_work, compact),
        timings=dict(timings),
        warnings=list(warnings),
        seeds=seeds.astype(np.int64),
        up=None if up is None else np.asarray(up, dtype=np.float64),
        up_source=up_source,
        decisions=list(decisions or []),
        filled=filled,
    )
