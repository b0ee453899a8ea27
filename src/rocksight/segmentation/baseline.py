"""Classic region growing, the baseline of the paper's table 1 (DESIGN §6.2.7).

PCL ``pcl::RegionGrowing`` semantics: K-nearest-neighbour PCA normals and
curvature (lambda3 / sum lambda); points are visited as seeds by ascending
curvature; a neighbour joins the region when the angle between its normal and
the current point's is below the smoothness threshold, and it continues the
growth only if its curvature is below the curvature threshold; segments
smaller than the minimum size stay unsegmented. Then, as the paper's
comparison needs a rock / non-rock answer: the largest segment is the ground
and every other segment of at least the minimum size is rock.

Vectorised, the growth is a connected-components pass: points below the
curvature threshold are linked through neighbour pairs passing the
smoothness test (in either K-NN direction); a point at or above it joins
the region of its lowest-curvature passing neighbour but links nothing
further. This equals PCL's sequential growth up to the visiting order
where two regions compete for such a boundary point.
"""

from __future__ import annotations

import math
import time

import numpy as np

from rocksight.cloud import ColoredCloud
from rocksight.geometry.neighbors import cKDTree, connected_components, knn
from rocksight.segmentation.crop import work_mask
from rocksight.segmentation.result import SegmentationResult, empty_result, result_from_clusters


def knn_normals(xyz: np.ndarray, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """PCA normals and curvature lambda3 / (lambda1 + lambda2 + lambda3) over K-NN sets.

    Parameters
    ----------
    xyz : (N, 3) float64
    indices : (N, K) int, each point's K nearest neighbours (itself included)

    Returns
    -------
    normals : (N, 3) float64, unit, n_z >= 0
    curvature : (N,) float64
    """
    centred = xyz - xyz.mean(axis=0)
    normals = np.empty((len(xyz), 3))
    curvature = np.empty(len(xyz))
    for start in range(0, len(xyz), 200_000):  # bounds the (n, K, 3) temporary
        nb = centred[indices[start:start + 200_000]]
        d = nb - nb.mean(axis=1, keepdims=True)
        cov = np.einsum("nki,nkj->nij", d, d) / indices.shape[1]
        values, vectors = np.linalg.eigh(cov)
        n = vectors[:, :, 0]
        n[n[:, 2] < 0] *= -1.0
        normals[start:start + 200_000] = n
        total = values.sum(axis=1)
        curvature[start:start + 200_000] = np.divide(values[:, 0], total, out=np.zeros(len(total)), where=total > 0)
    return normals, curvature


class RegionGrowingBaseline:
    """PCL-style region growing + "largest segment is ground" (table 1's baseline).

    Parameters
    ----------
    neighbours : int, K of the K-NN normals and growth
    smoothness_angle : float, radians
    curvature_threshold : float
        A point with curvature below this continues the growth.
    min_cluster_size : int, points
    """

    def __init__(self, *, neighbours: int = 30, smoothness_angle: float = math.radians(3.0),
                 curvature_threshold: float = 1.0, min_cluster_size: int = 50) -> None:
        if neighbours < 3:
            raise ValueError("neighbours must be >= 3")
        self.neighbours = int(neighbours)
        self.smoothness_angle = float(smoothness_angle)
        self.curvature_threshold = float(curvature_threshold)
        self.min_cluster_size = int(min_cluster_size)

    @classmethod
    def from_config(cls, cfg) -> RegionGrowingBaseline:
        """From a :class:`rocksight.config.BaselineConfig` (angle there in degrees)."""
        from rocksight.segmentation.factory import kwargs_from_config

        return cls(**kwargs_from_config(cfg, degrees=("smoothness_angle",)))

    def segment(self, cloud: ColoredCloud, *, center=None, radius: float | None = None, up=None,
                up_source: str | None = None) -> SegmentationResult:
        """Rock labels (every segment but the largest) for every input point, in input order.

        ``up`` and ``up_source`` are accepted so every segmenter is called alike; the baseline uses no "up"."""
        timings: dict[str, float] = {}
        th = {"neighbours": self.neighbours, "smoothness_angle": self.smoothness_angle,
              "curvature_threshold": self.curvature_threshold, "min_cluster_size": self.min_cluster_size}
        t0 = time.perf_counter()
        keep = work_mask(cloud, center, radius)
        index = np.flatnonzero(keep)
        if index.size < 3:
            return empty_result(len(cloud), thresholds=th, warnings=[f"only {index.size} usable points"])
        xyz = cloud.xyz[index]
        _, nb = knn(xyz, self.neighbours, tree=cKDTree(xyz))  # K-NN, self included
        normals, curvature = knn_normals(xyz, nb)  # PCA normal + curvature per point
        timings["features"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        segment = self._grow(nb, normals, curvature)  # smoothness + curvature growth
        counts = np.bincount(segment, minlength=int(segment.max()) + 1)
        big = counts >= self.min_cluster_size  # segments below the minimum stay unsegmented
        rock = np.where(big[segment], segment, -1)
        if big.any():
            ground = int(np.argmax(counts))  # the largest segment is the ground
            rock[segment == ground] = -1
            th["ground_points"] = int(counts[ground])
        timings["growth"] = time.perf_counter() - t0
        warnings = [] if (rock >= 0).any() else ["no rock found"]
        return result_from_clusters(len(cloud), index, xyz, rock, thresholds=th, timings=timings, warnings=warnings)

    def _grow(self, nb: np.ndarray, normals: np.ndarray, curvature: np.ndarray) -> np.ndarray:
        n, k = nb.shape
        src = np.repeat(np.arange(n), k - 1)
        dst = nb[:, 1:].ravel()
        cos_min = math.cos(self.smoothness_angle)
        smooth = np.abs(np.einsum("ij,ij->i", normals[src], normals[dst])) >= cos_min
        grows = curvature < self.curvature_threshold
        link = smooth & grows[src] & grows[dst]
        comp = connected_components(n, np.stack([src[link], dst[link]], axis=1))
        # Points that stop the growth join the region of their lowest-curvature passing growing neighbour.
        stop = ~grows
        if stop.any():
            attach = smooth & stop[dst] & grows[src]
            s, d = src[attach], dst[attach]
            order = np.lexsort((curvature[s], d))
            d_sorted, first = np.unique(d[order], return_index=True)
            comp = comp.copy()
            comp[d_sorted] = comp[s[order][first]]
        return comp.astype(np.int64)
