"""Close-range RGB-D / LiDAR-like views of single rocks, for the sampling-pose experiment (paper §3.2).

A scene is one procedural rock (``rocksight.simulation.rocks.rock_mesh``)
resting on, and slightly sunk into, a gently undulating soil patch. The rock
gets an extra fine-scale weathering relief on top of the generator's own
bumps: pits and ridges of 0.4 mm rms and 1.5-3 cm wavelength (the
"微观起伏" of §3.2), so the surface under the sampler is never a plane.

The sensor is a pinhole depth camera (848 x 480, 65 deg horizontal field of
view: a RealSense-D4xx-like close-range sensor) placed so the rock's surface is
about ``distance`` (0.7 m, the paper's working distance) in front of it, and
looking down at it from 20-50 deg of elevation. Each pixel's ray is cast
against the meshes (trimesh + embree). Depth-noise model, along the ray:

    sigma(r, theta) = sigma0 * (r / r0)**2 / max(cos(theta), 0.3)

with sigma0 = 1.5 mm at r0 = 0.7 m (structured-light / active-stereo error
grows with the square of range) and theta the incidence angle (grazing
returns are noisier); returns with cos(theta) < 0.1 are dropped. Ground truth
keeps, per returned point, the surface point the ray hit and the hit face's
class, so a predicted point can be scored against the true surface along its
own view ray and the true normal averaged over the sampler's footprint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from rocksight.cloud import ColoredCloud
from rocksight.geometry.transforms import invert, look_at, transform_points
from rocksight.simulation.rocks import rock_mesh, spherical_noise

__all__ = ["DepthSensor", "CloseRangeView", "simulate_closerange_view", "rig_T_base_cam"]

ROCK, SOIL = 1, 0


@dataclass(frozen=True)
class DepthSensor:
    """Pinhole depth sensor with the range- and incidence-dependent noise of the module docstring."""

    width: int = 848
    height: int = 480
    hfov_deg: float = 65.0
    sigma0: float = 0.0015  # m at range r0
    r0: float = 0.7  # m
    min_cos_incidence: float = 0.1
    max_range: float = 3.0  # m

    @property
    def fx(self) -> float:
        return 0.5 * self.width / np.tan(np.radians(self.hfov_deg) / 2)

    def sigma(self, r: np.ndarray, cos_incidence: np.ndarray) -> np.ndarray:
        """Depth noise 1-sigma (m) at range r (m) and incidence cosine."""
        return self.sigma0 * (np.asarray(r) / self.r0) ** 2 / np.maximum(cos_incidence, 0.3)

    def ray_directions(self) -> np.ndarray:
        """(H*W, 3) unit ray directions in the optical camera frame (x right, y down, z forward)."""
        f = self.fx
        u, v = np.meshgrid(np.arange(self.width) + 0.5, np.arange(self.height) + 0.5)
        d = np.column_stack([(u.ravel() - 0.5 * self.width) / f, (v.ravel() - 0.5 * self.height) / f,
                             np.ones(u.size)])
        return d / np.linalg.norm(d, axis=1, keepdims=True)


@dataclass(frozen=True, eq=False)
class CloseRangeView:
    """One simulated view with its ground truth. Coordinates: the camera frame unless named.

    Attributes
    ----------
    cloud : ColoredCloud
        Measured points (camera frame) with attributes ``label`` (uint8, 1 rock)
        and ``cluster`` (int32, 0 rock, -1 soil): the ground-truth segmentation.
    true_points : (N, 3) float64
        The surface point each measured point's ray actually hit.
    rock : trimesh.Trimesh
        The rock mesh in the camera frame (outward normals).
    scene : trimesh.Trimesh
        Rock and soil in one mesh (camera frame); ``face_class`` gives each face's class.
    face_class : (F,) uint8
        1 rock, 0 soil, per face of ``scene``.
    T_world_cam : (4, 4)
        Camera pose in the scene's world frame (z up, rock on the ground at the origin).
    sensor : DepthSensor
    """

    cloud: ColoredCloud
    true_points: np.ndarray
    rock: trimesh.Trimesh
    scene: trimesh.Trimesh
    face_class: np.ndarray
    T_world_cam: np.ndarray
    sensor: DepthSensor

    def cast(self, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First hits of rays from the camera centre: (points (M, 3) NaN where missed, face index (M,) -1 where missed)."""
        return _cast(self.scene, np.zeros(3), directions)

    def truth_along_ray(self, point: np.ndarray) -> tuple[np.ndarray, bool]:
        """Ground-truth surface point on the view ray through ``point`` (camera frame), and whether it is rock."""
        d = np.asarray(point, dtype=np.float64)
        hit, face = self.cast((d / np.linalg.norm(d))[None, :])
        return hit[0], bool(face[0] >= 0 and self.face_class[face[0]] == ROCK)

    def truth_normal(self, point: np.ndarray, radius: float, subdivisions: int = 8) -> np.ndarray:
        """Area-weighted mean of the rock's surface normal inside the ball B(point, radius) (unit, outward).

        Faces near the ball's surface are split into ``subdivisions**2``
        sub-triangles and only the parts inside the ball count, so the mean is
        that of the surface actually inside the footprint (to ~0.05 deg), not
        of whole faces whose centres happen to fall inside.
        """
        point = np.asarray(point, dtype=np.float64)
        tri = self.rock.triangles
        edge = float(np.max(np.linalg.norm(tri[:, 1] - tri[:, 0], axis=1)))
        near = np.flatnonzero(np.linalg.norm(self.rock.triangles_center - point, axis=1) <= radius + edge)
        if len(near) == 0:
            near = np.array([np.argmin(np.linalg.norm(self.rock.triangles_center - point, axis=1))])
        k = int(subdivisions)
        # Barycentric centroids of the k*k sub-triangles of a triangle (upward and downward ones).
        i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
        up = (i + j) <= k - 1
        down = (i + j) <= k - 2
        bc = np.vstack([np.column_stack([(i[up] + 1 / 3), (j[up] + 1 / 3)]),
                        np.column_stack([(i[down] + 2 / 3), (j[down] + 2 / 3)])]) / k
        w = np.column_stack([1 - bc.sum(axis=1), bc])  # (k*k, 3)
        t = tri[near]
        centres = np.einsum("sk,fkd->fsd", w, t)  # (F, k*k, 3)
        inside = np.linalg.norm(centres - point, axis=2) <= radius  # (F, k*k)
        weight = self.rock.area_faces[near] * inside.sum(axis=1) / (k * k)
        if weight.sum() <= 0:
            weight = self.rock.area_faces[near]
        n = (self.rock.face_normals[near] * weight[:, None]).sum(axis=0)
        return n / np.linalg.norm(n)


def _cast(mesh: trimesh.Trimesh, origin: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    origins = np.broadcast_to(origin, directions.shape)
    locations, index_ray, index_tri = mesh.ray.intersects_location(origins, directions, multiple_hits=False)
    hits = np.full(directions.shape, np.nan)
    faces = np.full(len(directions), -1, dtype=np.int64)
    hits[index_ray] = locations
    faces[index_ray] = index_tri
    return hits, faces


def _weathered_rock(rng: np.random.Generator, size: float, roughness: float) -> trimesh.Trimesh:
    rock = rock_mesh(rng, size, roughness=roughness, subdivisions=6)
    v = np.asarray(rock.vertices, dtype=np.float64)
    # Fine weathering relief along the vertex normals: 0.4 mm rms, 1.5-3 cm wavelengths
    # (slopes of about 7 deg rms on top of the generator's own bumps).
    relief = spherical_noise(rng, v, octaves=2, base_frequency=2 * np.pi / 0.03, gain=0.5, waves_per_octave=10)
    v = v + 0.0004 * relief[:, None] * rock.vertex_normals
    return trimesh.Trimesh(vertices=v, faces=rock.faces, process=False)


def _soil(rng: np.random.Generator, half: float, step: float) -> trimesh.Trimesh:
    n = int(np.ceil(2 * half / step)) + 1
    x, y = np.meshgrid(np.linspace(-half, half, n), np.linspace(-half, half, n))
    xy = np.column_stack([x.ravel(), y.ravel()])
    z = 0.01 * spherical_noise(rng, np.column_stack([xy, np.zeros(len(xy))]), octaves=3, base_frequency=6.0)
    i = np.arange(n - 1)
    a = (i[:, None] * n + i[None, :]).ravel()
    faces = np.vstack([np.column_stack([a, a + 1, a + n + 1]), np.column_stack([a, a + n + 1, a + n])])
    return trimesh.Trimesh(vertices=np.column_stack([xy, z]), faces=faces, process=False)


def simulate_closerange_view(
    rng: np.random.Generator,
    *,
    distance: float = 0.7,
    size: float | None = None,
    roughness: float | None = None,
    sensor: DepthSensor | None = None,
    crop_to_rock: bool = True,
) -> CloseRangeView:
    """One rock on soil seen by the depth sensor from about ``distance`` metres.

    Parameters
    ----------
    rng : numpy.random.Generator
        Every random draw (rock, soil, view, noise).
    distance : float, metres
        Camera to the rock's near surface along the optical axis.
    size : float, metres, optional
        Rock diameter (default: uniform 0.25-0.45 m).
    roughness : float, optional
        ``rock_mesh`` weathering roughness (default: uniform 0.015-0.03).
    sensor : DepthSensor, optional
    crop_to_rock : bool
        Cast only the pixels of the rock's image window (with a soil margin),
        not the whole frame.
    """
    sensor = sensor or DepthSensor()
    size = float(rng.uniform(0.25, 0.45)) if size is None else float(size)
    roughness = float(rng.uniform(0.015, 0.03)) if roughness is None else float(roughness)
    rock = _weathered_rock(rng, size, roughness)
    lo, hi = rock.bounds
    # Resting on the ground, sunk by 15 % of its height.
    rock.apply_translation([0.0, 0.0, -lo[2] - 0.15 * (hi[2] - lo[2])])
    soil = _soil(rng, 1.2, 0.01)

    # View: from 20-50 deg of elevation, any azimuth, aimed at the rock's centre.
    centre = rock.bounds.mean(axis=0)
    elevation = np.radians(rng.uniform(20.0, 50.0))
    azimuth = rng.uniform(0.0, 2 * np.pi)
    back = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    # Distance to the near surface along the axis: cast from far away first.
    hit, _ = _cast(rock, centre + 3.0 * back, -back[None, :])
    near = hit[0] if np.all(np.isfinite(hit[0])) else centre + 0.5 * size * back
    eye = near + distance * back
    T_world_cam = look_at(eye, centre)

    T_cam_world = invert(T_world_cam)
    rock_c = rock.copy()
    rock_c.apply_transform(T_cam_world)
    soil_c = soil.copy()
    soil_c.apply_transform(T_cam_world)
    scene = trimesh.util.concatenate([soil_c, rock_c])
    face_class = np.concatenate([np.full(len(soil_c.faces), SOIL, np.uint8), np.full(len(rock_c.faces), ROCK, np.uint8)])

    directions = sensor.ray_directions()
    if crop_to_rock:
        # Only the pixels around the rock's image (plus a 15 % margin of soil): 3-4x fewer rays.
        v = rock_c.vertices
        uv = v[:, :2] / v[:, 2:3] * sensor.fx
        lo, hi = uv.min(axis=0), uv.max(axis=0)
        margin = 0.15 * (hi - lo)
        duv = directions[:, :2] / directions[:, 2:3] * sensor.fx
        window = np.all((duv >= lo - margin) & (duv <= hi + margin), axis=1)
        directions = directions[window]
    hits, faces = _cast(scene, np.zeros(3), directions)
    ok = faces >= 0
    r = np.linalg.norm(hits, axis=1)
    normals = np.zeros_like(hits)
    normals[ok] = scene.face_normals[faces[ok]]
    cos_inc = np.abs(np.einsum("ij,ij->i", normals, directions))
    ok &= (cos_inc >= sensor.min_cos_incidence) & (r <= sensor.max_range)
    hits, faces, r, cos_inc, d = hits[ok], faces[ok], r[ok], cos_inc[ok], directions[ok]
    measured = d * (r + rng.normal(size=len(r)) * sensor.sigma(r, cos_inc))[:, None]

    cls = face_class[faces]
    # Colour: grey-brown weathered rock, darker brown soil, Lambertian shading from the sun, sensor noise.
    sun = np.array([0.3, 0.2, 0.93])
    sun_c = T_cam_world[:3, :3] @ (sun / np.linalg.norm(sun))
    shade = 0.35 + 0.65 * np.clip(scene.face_normals[faces] @ sun_c, 0.0, 1.0)
    base = np.where(cls[:, None] == ROCK, np.array([150.0, 145.0, 138.0]), np.array([120.0, 90.0, 60.0]))
    texture = 1.0 + 0.08 * rng.normal(size=(len(cls), 1))
    rgb = np.clip(base * shade[:, None] * texture + rng.normal(scale=3.0, size=base.shape), 0, 255)
    cloud = ColoredCloud(measured, rgb.astype(np.uint8), attributes={
        "label": cls.astype(np.uint8), "cluster": np.where(cls == ROCK, 0, -1).astype(np.int32)})
    return CloseRangeView(cloud, hits, rock_c, scene, face_class, T_world_cam, sensor)


def rig_T_base_cam(view: CloseRangeView, *, base_distance: float = 0.6) -> np.ndarray:
    """A hand-eye transform for the view: the arm base on the ground, ``base_distance`` m from the rock's centre
    (horizontally, on the camera's side), its x axis pointing at the rock. Returns T_base_cam."""
    rock_world = transform_points(view.T_world_cam, view.rock.vertices)
    centre = rock_world.mean(axis=0)
    cam = view.T_world_cam[:3, 3]
    toward = cam[:2] - centre[:2]
    toward /= np.linalg.norm(toward)
    origin = np.array([centre[0] + base_distance * toward[0], centre[1] + base_distance * toward[1], 0.0])
    x = np.array([-toward[0], -toward[1], 0.0])
    z = np.array([0.0, 0.0, 1.0])
    T_world_base = np.eye(4)
    T_world_base[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T_world_base[:3, 3] = origin
    return invert(T_world_base) @ view.T_world_cam
