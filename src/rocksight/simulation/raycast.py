"""Ray casting against a triangle mesh with Embree (embreex), first hit only.

A thin wrapper that keeps the BVH for all queries of one scene (LiDAR rays,
shadow rays, sky-visibility rays) and returns what the simulator needs:
hit distance, face index and barycentric coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Hits", "RayCaster"]


@dataclass(frozen=True, eq=False)
class Hits:
    """First hits of a batch of rays.

    Attributes
    ----------
    hit : (N,) bool
    distance : (N,) float64, metres along the (unit) ray; inf where no hit
    face : (N,) int64, face index; -1 where no hit
    uv : (N, 2) float64, barycentric (u, v) of the hit: p = (1-u-v) a + u b + v c
    """

    hit: np.ndarray
    distance: np.ndarray
    face: np.ndarray
    uv: np.ndarray


class RayCaster:
    """First-hit ray queries against one triangle mesh.

    Parameters
    ----------
    vertices : (V, 3) float64, metres
    faces : (F, 3) int
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        try:
            from embreex import rtcore_scene
            from embreex.mesh_construction import TriangleMesh
        except ImportError as exc:  # pragma: no cover - embreex is a dependency
            raise ImportError("the simulator needs embreex: pip install embreex") from exc
        self._scene = rtcore_scene.EmbreeScene()
        # keep the arrays alive as long as the scene
        self._vertices = np.ascontiguousarray(vertices, dtype=np.float32)
        self._faces = np.ascontiguousarray(faces, dtype=np.int32)
        self._mesh = TriangleMesh(self._scene, self._vertices, self._faces)
        self.n_faces = len(self._faces)

    @staticmethod
    def _prepare(origins, directions, max_distance):
        o = np.ascontiguousarray(origins, dtype=np.float32)
        d = np.ascontiguousarray(directions, dtype=np.float32)
        if o.shape != d.shape or o.ndim != 2 or o.shape[1] != 3:
            raise ValueError(f"origins and directions must both be (N, 3), got {o.shape} and {d.shape}")
        dists = None
        if max_distance is not None:
            dists = np.ascontiguousarray(np.broadcast_to(max_distance, (len(o),)), dtype=np.float32)
        return o, d, dists

    def first_hits(
        self, origins: np.ndarray, directions: np.ndarray, max_distance: float | np.ndarray | None = None
    ) -> Hits:
        """First hit of each ray (directions must be unit vectors for metric distances)."""
        o, d, dists = self._prepare(origins, directions, max_distance)
        if len(o) == 0:
            return Hits(np.zeros(0, bool), np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 2)))
        res = self._scene.run(o, d, dists=dists, output=1)
        face = res["primID"].astype(np.int64)
        hit = face >= 0
        distance = np.where(hit, res["tfar"].astype(np.float64), np.inf)
        uv = np.stack([res["u"], res["v"]], axis=1).astype(np.float64)
        return Hits(hit, distance, face, uv)

    def occluded(
        self, origins: np.ndarray, directions: np.ndarray, max_distance: float | np.ndarray | None = None
    ) -> np.ndarray:
        """(N,) bool: does the ray hit anything within ``max_distance``."""
        o, d, dists = self._prepare(origins, directions, max_distance)
        if len(o) == 0:
            return np.zeros(0, bool)
        return self._scene.run(o, d, dists=dists, query="OCCLUDED") != -1
