"""Map accuracy: how far a map's points are from the true surface (``rocksight evaluate map``).

The map (in the odometry's world frame) is brought into the scene's frame by
the SE(3) alignment of its trajectory to the ground truth (the ATE's), and
each point's distance to the true mesh is the distance to the closest of the
``candidates`` triangles whose centroids are nearest to it (a KD-tree on the
centroids, then the exact point-triangle distance, vectorised). The scene's
triangles are small (centimetres to decimetres) next to their spacing, so
the true closest triangle is among a handful of nearest centroids; what would
fool it is a mesh of a few huge triangles (raise ``candidates``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["MapAccuracy", "point_mesh_distances", "closest_points_on_triangles", "map_accuracy", "read_scene_mesh"]


def read_scene_mesh(path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """A scene mesh PLY: vertices (V, 3) m, triangles (F, 3) int64, per-face ``semantic`` (F,) uint8 or None.

    Raises :class:`~rocksight.errors.InputError` for a missing file or one that is not a triangle mesh.
    """
    from pathlib import Path

    import plyfile

    from rocksight.errors import InputError

    path = Path(path)
    if not path.is_file():
        raise InputError("no such file", path)
    try:
        mesh = plyfile.PlyData.read(str(path))
        v = mesh["vertex"]
        vertices = np.column_stack([v["x"], v["y"], v["z"]]).astype(np.float64)
        face = mesh["face"]
        faces = np.vstack(face["vertex_indices"]).astype(np.int64)
        names = [prop.name for prop in face.properties]
        semantic = np.asarray(face["semantic"], dtype=np.uint8) if "semantic" in names else None
    except Exception as exc:  # noqa: BLE001 - any parse failure is a bad input file
        raise InputError(f"not a triangle mesh PLY: {exc}", path) from None
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise InputError("the mesh's faces are not triangles", path)
    return vertices, faces, semantic


def closest_points_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(N, 3) the closest point to each ``p`` (N, 3) on the triangle ``(a, b, c)`` (N, 3 each).

    Ericson, Real-Time Collision Detection 5.1.5, region by region, vectorised.
    """
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = va + vb + vc
    with np.errstate(divide="ignore", invalid="ignore"):
        v = vb / denom
        w = vc / denom
        out = a + ab * v[:, None] + ac * w[:, None]                 # inside the face
        # edges
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    on_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
    out[on_bc] = (b + (c - b) * t_bc[:, None])[on_bc]
    on_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    out[on_ac] = (a + ac * t_ac[:, None])[on_ac]
    on_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    out[on_ab] = (a + ab * t_ab[:, None])[on_ab]
    # vertices
    at_c = (d6 >= 0) & (d5 <= d6)
    out[at_c] = c[at_c]
    at_b = (d3 >= 0) & (d4 <= d3)
    out[at_b] = b[at_b]
    at_a = (d1 <= 0) & (d2 <= 0)
    out[at_a] = a[at_a]
    bad = ~np.isfinite(out).all(axis=1)                             # degenerate triangles: the nearest vertex
    if np.any(bad):
        verts = np.stack([a[bad], b[bad], c[bad]], axis=1)
        k = np.argmin(np.linalg.norm(verts - p[bad, None], axis=2), axis=1)
        out[bad] = verts[np.arange(len(k)), k]
    return out


def point_mesh_distances(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, *,
                         candidates: int = 8, chunk: int = 200_000) -> tuple[np.ndarray, np.ndarray]:
    """Distance (N,) m of each point (N, 3) to a triangle mesh, and the face (N,) it is closest to."""
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=np.float64)
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]   # (F, 3, 3)
    tree = cKDTree(tri.mean(axis=1))
    k = min(int(candidates), len(tri))
    dist = np.empty(len(points))
    face = np.empty(len(points), np.int64)
    for s in range(0, len(points), chunk):
        p = points[s:s + chunk]
        _, cand = tree.query(p, k=k, workers=2)
        cand = cand.reshape(len(p), k)
        pr = np.repeat(p, k, axis=0)
        t = tri[cand.reshape(-1)]
        q = closest_points_on_triangles(pr, t[:, 0], t[:, 1], t[:, 2])
        d = np.linalg.norm(q - pr, axis=1).reshape(len(p), k)
        j = np.argmin(d, axis=1)
        dist[s:s + chunk] = d[np.arange(len(p)), j]
        face[s:s + chunk] = cand[np.arange(len(p)), j]
    return dist, face


@dataclass(frozen=True)
class MapAccuracy:
    """Distances (m) of a map's points to the true surface."""

    points: int
    median: float
    p90: float
    mean: float
    rmse: float
    within_2cm: float          # fraction of points within 2 cm of the surface
    aligned_by: str            # how the map was brought into the scene's frame
    T_scene_map: list          # 4x4

    def as_dict(self) -> dict:
        return asdict(self)


def map_accuracy(points_map: np.ndarray, vertices: np.ndarray, faces: np.ndarray, *,
                 T_scene_map: np.ndarray | None = None, aligned_by: str = "none") -> tuple[MapAccuracy, np.ndarray]:
    """The accuracy of a map (points (N, 3) in the map's frame) against the true mesh; and the distances (N,)."""
    T = np.eye(4) if T_scene_map is None else np.asarray(T_scene_map, dtype=np.float64)
    pts = np.asarray(points_map, dtype=np.float64)
    pts = pts[np.isfinite(pts).all(axis=1)] @ T[:3, :3].T + T[:3, 3]
    if len(pts) == 0:
        raise ValueError("the map has no finite points")
    d, _ = point_mesh_distances(pts, vertices, faces)
    return MapAccuracy(len(d), float(np.median(d)), float(np.percentile(d, 90)), float(d.mean()),
                       float(np.sqrt(np.mean(d**2))), float(np.mean(d <= 0.02)), aligned_by, T.tolist()), d
