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
from rocksight.geometry.ransac import fit_plane_lsq
from rocksight.geometry.transforms import invert, look_at, transform_points
from rocksight.simulation.rocks import rock_mesh, spherical_noise

__all__ = ["CLOSERANGE_PRESETS", "CameraView", "CloseRangeView", "DepthSensor", "RingLidarModel", "SparseLidarModel", "StereoModel", "VIEW_RANGES", "ViewRanges",
           "rig_T_base_cam", "simulate_camera_view", "simulate_closerange_view", "write_camera_view"]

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
        near = self._faces_near(point, radius)
        if len(near) == 0:
            near = np.array([np.argmin(np.linalg.norm(self.rock.triangles_center - point, axis=1))])
        k = int(subdivisions)
        centres = np.einsum("sk,fkd->fsd", _sub_triangles(k), self.rock.triangles[near])  # (F, k*k, 3)
        inside = np.linalg.norm(centres - point, axis=2) <= radius  # (F, k*k)
        weight = self.rock.area_faces[near] * inside.sum(axis=1) / (k * k)
        if weight.sum() <= 0:
            weight = self.rock.area_faces[near]
        n = (self.rock.face_normals[near] * weight[:, None]).sum(axis=0)
        return n / np.linalg.norm(n)

    def _faces_near(self, point: np.ndarray, reach: float) -> np.ndarray:
        """Indices of the rock faces whose centres lie within ``reach`` (m) plus one edge of ``point``."""
        tri = self.rock.triangles
        edge = float(np.max(np.linalg.norm(tri[:, 1] - tri[:, 0], axis=1)))
        return np.flatnonzero(np.linalg.norm(self.rock.triangles_center - point, axis=1) <= reach + edge)

    def _surface_samples(self, point: np.ndarray, reach: float, subdivisions: int = 10):
        """Sub-triangle centroids (S, 3) and their areas (S,) of the rock faces within ``reach`` (plus one edge)
        of ``point``: the true surface, densely sampled."""
        near = self._faces_near(point, reach)
        k = int(subdivisions)
        w = _sub_triangles(k)
        centres = np.einsum("sk,fkd->fsd", w, self.rock.triangles[near]).reshape(-1, 3)
        return centres, np.repeat(self.rock.area_faces[near] / (k * k), len(w))

    def truth_plane_normal(self, point: np.ndarray, radius: float) -> np.ndarray:
        """Normal (unit, outward) of the area-weighted least-squares plane of the rock's surface inside the ball
        B(point, radius): the footprint's mean *plane*, where ``truth_normal`` is its mean *normal*. The two
        agree on a smooth patch and differ on grain relief (the plane weighs the interior by the lever arm)."""
        point = np.asarray(point, dtype=np.float64)
        c, a = self._surface_samples(point, radius)
        inside = np.linalg.norm(c - point, axis=1) <= radius
        n = fit_plane_lsq(c[inside], a[inside])[0]
        return n * np.sign(n @ self.truth_normal(point, radius))

    def truth_seat_normal(self, point: np.ndarray, radius: float) -> np.ndarray:
        """Axis (unit, outward) of a rigid flat disc of ``radius`` pressed onto the rock along its mean normal
        (``truth_normal``) at ``point``: the facet of the surface's upper convex hull, within the disc's
        cylinder, that lies over the disc's centre (the three asperities it rests on). NaN when none is found.
        On grain relief it differs from the mean normal and plane by degrees: a rigid tool's seat is set by
        a few asperities, not by the surface's average."""
        from scipy.spatial import ConvexHull, QhullError

        point = np.asarray(point, dtype=np.float64)
        mean = self.truth_normal(point, radius)
        c, _ = self._surface_samples(point, 1.5 * radius)
        ref = np.array([1.0, 0.0, 0.0]) if abs(mean[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = ref - (ref @ mean) * mean
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(mean, e1)
        q = c - point
        P = np.column_stack([q @ e1, q @ e2, q @ mean])
        P = P[P[:, 0] ** 2 + P[:, 1] ** 2 <= radius * radius]
        try:
            hull = ConvexHull(P)
        except (QhullError, ValueError):
            return np.full(3, np.nan)
        for simplex, eq in zip(hull.simplices, hull.equations):
            if eq[2] <= 0:
                continue  # a lower facet
            v0, v1, v2 = P[simplex, :2]
            det = _cross2(v1 - v0, v2 - v0)
            if abs(det) < 1e-14:
                continue
            l1, l2 = _cross2(-v0, v2 - v0) / det, _cross2(v1 - v0, -v0) / det
            if l1 >= -1e-9 and l2 >= -1e-9 and l1 + l2 <= 1 + 1e-9:
                n = eq[0] * e1 + eq[1] * e2 + eq[2] * mean
                return n / np.linalg.norm(n)
        return np.full(3, np.nan)


def _cross2(u: np.ndarray, v: np.ndarray) -> float:
    """The z component of the cross product of two vectors (2,) of the plane (``np.cross`` of 2-vectors is
    deprecated in numpy 2)."""
    return float(u[0] * v[1] - u[1] * v[0])


def _sub_triangles(k: int) -> np.ndarray:
    """Barycentric weights (k*k, 3) of the centroids of the k*k sub-triangles of a triangle (upward and downward
    ones), each of 1 / k**2 of its area."""
    i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    up = (i + j) <= k - 1
    down = (i + j) <= k - 2
    bc = np.vstack([np.column_stack([(i[up] + 1 / 3), (j[up] + 1 / 3)]),
                    np.column_stack([(i[down] + 2 / 3), (j[down] + 2 / 3)])]) / k
    return np.column_stack([1 - bc.sum(axis=1), bc])


def _cast(mesh: trimesh.Trimesh, origin: np.ndarray, directions: np.ndarray,
          origins: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """First hits (M, 3) (NaN: none) and hit faces (M,) (-1: none) of rays from ``origin`` (or per-ray ``origins``)."""
    origins = np.broadcast_to(origin, directions.shape) if origins is None else origins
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


# --------------------------------------------------------------------------- camera-frame views (issue 9)

#: ``rocksight simulate scene --preset NAME`` for a camera-frame close-range view: NAME -> sensor kind
CLOSERANGE_PRESETS = {"closerange_rgbd": "rgbd", "closerange_stereo": "stereo", "closerange_lidar": "lidar",
                      "closerange_lidar_rings": "lidar_rings"}
SENSOR_KINDS = ("rgbd", "stereo", "lidar", "lidar_rings")
GRAVEL = 5  # scenes.Semantic.GRAVEL: pebbles and small stones (< 0.15 m) are not rock


@dataclass(frozen=True)
class StereoModel:
    """Disparity noise of a stereo pair; depth ``z = f B / d``.

    The disparity is measured at the full resolution (``f_full`` px) and the
    depth image decimated: noise is Gaussian in disparity (``sigma_disparity``
    px) and spatially correlated over ``correlation_px`` output pixels, then
    quantised to ``1 / subpixel`` px, so the depth error grows with z**2 and
    comes in steps. At depth edges the matcher smears the foreground over the
    background (``fattening`` of the edge pixels take the nearer depth) and
    leaves mixed, "flying" depths between the two (``flying``).
    """

    baseline: float = 0.05  # m
    f_full: float = 1005.0  # px, focal length at the matching resolution (1280 px wide, 65 deg)
    sigma_disparity: float = 0.12  # px
    correlation_px: float = 1.5  # output pixels, Gaussian filter sigma of the noise
    subpixel: int = 8  # disparity steps per pixel
    edge_jump: float = 0.02  # m, a depth step larger than this is an edge
    fattening: float = 0.5  # share of edge pixels given the foreground depth
    flying: float = 0.2  # share of edge pixels given a depth between the two


@dataclass(frozen=True)
class SparseLidarModel:
    """A solid-state LiDAR co-located with the camera: rosette pattern, few points.

    ``rays`` rays over a 70 x 77 deg field (Livox-like), first returns only,
    Gaussian range noise ``sigma`` m; returns are kept down to grazing
    incidence (``min_cos_incidence``), so facets seen edge-on still return.
    """

    rays: tuple[int, int] = (6000, 20000)
    sigma: float = 0.002  # m
    min_cos_incidence: float = 0.03
    max_range: float = 5.0  # m


@dataclass(frozen=True)
class RingLidarModel:
    """A spinning multi-beam LiDAR beside the camera: a few rings across the view (Velodyne/Ouster-like).

    ``rings`` beams (16 or 32, drawn per view) ``ring_step`` apart in elevation
    (about 2 and 1 deg, +-10 %), the spin axis along the camera's vertical so
    the rings cross the image; ``columns`` (1024 or 2048) per turn. The sensor
    sits ``offset`` (4-10 cm) above the camera. Range noise ``sigma`` (3-10 mm,
    drawn per view) plus a per-ring bias (``ring_bias``, 1-sigma); 1 mm range
    units. Each beam is ``beam_rays`` rays across an aperture of ``aperture``
    (3-8 mm): the return is their mean range when they agree within
    ``blend_gap``, else the nearest (a beam straddling an edge). Returns below
    ``min_cos_incidence`` are dropped; points outside the camera's view are
    dropped. At 0.6-0.8 m the rings are 1-2.8 cm apart: a 1.5 cm footprint
    holds one or two of them.
    """

    ring_choices: tuple[int, ...] = (16, 32)
    column_choices: tuple[int, ...] = (1024, 2048)
    sigma: tuple[float, float] = (0.003, 0.010)  # m
    ring_bias: float = 0.002  # m
    offset: tuple[float, float] = (0.04, 0.10)  # m above the camera
    aperture: tuple[float, float] = (0.003, 0.008)  # m
    beam_rays: int = 3
    blend_gap: float = 0.02  # m
    min_cos_incidence: float = 0.05
    max_range: float = 5.0  # m


@dataclass(frozen=True, eq=False)
class CameraView(CloseRangeView):
    """A close-range view in the camera OPTICAL frame (x right, y down, z forward) with the hand-eye.

    Everything of :class:`CloseRangeView` (``face_class`` holds semantic ids:
    0 soil, 1 rock, 5 gravel), plus:

    Attributes
    ----------
    semantic : (N,) uint8, class of the surface each point's ray hit
    T_base_cam : (4, 4), the arm base (level: base +z is up) <- camera
    kind : "rgbd", "stereo" or "lidar"
    info : dict, JSON-ready: tilt, distance, rock size and shape, view share of the rock, counts
    """

    semantic: np.ndarray = None
    T_base_cam: np.ndarray = None
    kind: str = "rgbd"
    info: dict = None

    @property
    def up_cam(self) -> np.ndarray:
        """The world's up direction in the camera frame (unit)."""
        return self.T_world_cam[:3, :3].T @ np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class ViewRanges:
    """The ranges :func:`simulate_camera_view` draws a view's parameters from (lengths m, angles deg)."""

    size: tuple[float, float] = (0.2, 0.6)  # rock's longest axis, log-uniform
    distance: tuple[float, float] = (0.6, 0.8)  # camera to the rock's near surface
    tilt_deg: tuple[float, float] = (35.0, 65.0)  # optical axis below the horizon
    aim_off_deg: float = 8.0  # camera turned up to this far sideways off the rock
    sun_rise: tuple[float, float] = (0.8, 2.5)  # sun's height over its horizontal distance (39-68 deg elevation)
    ambient: float = 0.3  # sky light, share of the shade of a fully lit face (1.2)
    shadows: bool = False  # cast shadows
    stones: tuple[int, int] = (0, 0)  # rock-coloured stones round the rock
    stone_sizes: tuple[float, float] = (0.03, 0.15)  # m, log-uniform
    rings: int | None = None  # ring LiDAR beams (None: RingLidarModel.ring_choices)


#: ``simulate_camera_view(ranges=...)``: "default" the pose experiment's ranges (paper §3.2), "wide" the harder
#: views a field team meets (a smaller or larger rock partly out of the frame, nearer or farther, steeper or
#: shallower, low sun with shadows, rock-coloured stones beside it, a 16-beam ring LiDAR)
VIEW_RANGES = {"default": ViewRanges(),
               "wide": ViewRanges(size=(0.15, 0.6), distance=(0.5, 1.0), tilt_deg=(30.0, 70.0), aim_off_deg=20.0,
                                  sun_rise=(0.1, 2.5), ambient=0.12, shadows=True, stones=(4, 16), rings=16)}


def _block_rock(rng: np.random.Generator, size: tuple[float, float, float], roughness: float) -> trimesh.Trimesh:
    from rocksight.simulation.rocks import jointed_block_mesh

    rock = jointed_block_mesh(rng, size, roughness=roughness, subdivisions=6, rounding=rng.uniform(0.01, 0.04),
                              taper_deg=rng.uniform(0, 10))
    v = np.asarray(rock.vertices, dtype=np.float64)
    relief = spherical_noise(rng, v, octaves=2, base_frequency=2 * np.pi / 0.03, gain=0.5, waves_per_octave=10)
    v = v + 0.0004 * relief[:, None] * rock.vertex_normals
    return trimesh.Trimesh(vertices=v, faces=rock.faces, process=False)


def _grained(rng: np.random.Generator, rock: trimesh.Trimesh, amplitude: float) -> trimesh.Trimesh:
    """The rock with grain-scale relief along its vertex normals: ``amplitude`` (m) x unit-rms noise of
    4-8 mm wavelengths (coarse grains, pits), on top of its weathering. The true footprint normal holds it."""
    v = np.asarray(rock.vertices, dtype=np.float64)
    relief = spherical_noise(rng, v, octaves=2, base_frequency=2 * np.pi / 0.008, gain=0.7, waves_per_octave=12)
    relief = relief / max(float(relief.std()), 1e-12)
    return trimesh.Trimesh(vertices=v + amplitude * relief[:, None] * rock.vertex_normals, faces=rock.faces,
                           process=False)


def _pebbles(rng: np.random.Generator, rock: trimesh.Trimesh, soil: trimesh.Trimesh, n: int, *,
             sizes: tuple[float, float] = (0.01, 0.12), near_share: float = 0.6,
             near_span: tuple[float, float] = (0.7, 1.3)) -> tuple[trimesh.Trimesh, np.ndarray]:
    """Pebbles and small stones (``sizes``, m, log-uniform) on the soil, ``near_share`` of them crowded round the
    rock's foot (``near_span`` of its horizontal radius from its centre); mesh and colours."""
    from scipy.spatial import cKDTree

    from rocksight.simulation.scenes import _stones

    lo, hi = rock.bounds
    centre = 0.5 * (lo[:2] + hi[:2])
    radius = 0.5 * float(np.max(hi[:2] - lo[:2]))
    near = rng.uniform(size=n) < near_share
    a = rng.uniform(0, 2 * np.pi, n)
    d = np.where(near, radius * rng.uniform(*near_span, n), radius + rng.uniform(0.0, 0.6, n))
    xy = centre + np.column_stack([np.cos(a), np.sin(a)]) * d[:, None]
    sizes = np.exp(rng.uniform(np.log(sizes[0]), np.log(sizes[1]), n))
    tree = cKDTree(soil.vertices[:, :2])
    z = soil.vertices[tree.query(xy)[1], 2] - rng.uniform(0.1, 0.4, n) * sizes
    tone = np.array([0.30, 0.27, 0.24]) * np.exp(rng.normal(0, 0.25, (n, 1)) + rng.normal(0, 0.05, (n, 3)))
    v, f, albedo = _stones(rng, np.column_stack([xy, z]), sizes, tone)
    return trimesh.Trimesh(vertices=v, faces=f, process=False), albedo


def _soil_collar(rng: np.random.Generator, soil: trimesh.Trimesh, rock: trimesh.Trimesh) -> None:
    """Raise the soil round the rock's foot (1-4 cm, 3-8 cm wide): the rock grows out of the ground."""
    from scipy.spatial import cKDTree

    v = rock.vertices
    foot = v[v[:, 2] < 0.02][:, :2]
    if len(foot) == 0:
        return
    d = cKDTree(foot).query(soil.vertices[:, :2])[0]
    h, w = rng.uniform(0.01, 0.04), rng.uniform(0.03, 0.08)
    soil.vertices[:, 2] += h * np.exp(-d / w)


def _srgb(linear: np.ndarray) -> np.ndarray:
    return np.clip(255.0 * np.clip(linear, 0, 1) ** (1 / 2.2), 0, 255).astype(np.uint8)


def simulate_camera_view(
    rng: np.random.Generator,
    *,
    kind: str = "rgbd",
    size: float | None = None,
    distance: float | None = None,
    tilt_deg: float | None = None,
    shape: str | None = None,
    n_pebbles: int | None = None,
    base_distance: float | None = None,
    grain_roughness: float | None = None,
    ground: str = "plain",
    ranges: str = "default",
) -> CameraView:
    """One rock among soil and pebbles, seen close up by an arm camera; the cloud in the optical frame.

    The camera's optical axis points ``tilt_deg`` (35-65 deg) below the
    horizon, a few degrees of roll, turned up to 8 deg sideways off the rock
    (which fills up to about a third of the image); the rock's near surface is
    ``distance`` (0.6-0.8 m) away along the ray to its centre. The soil is raised in a collar round the rock's foot and
    strewn with pebbles, some touching the rock. ``T_base_cam`` is the hand-eye
    of an arm whose base is level (base +z = up), ``base_distance`` from the
    rock on the camera's side, its x axis pointing roughly at the rock.

    Sensors (``kind``): "rgbd" is :class:`DepthSensor` at 424 x 240 with a
    65 deg field (independent noise growing with range squared and at grazing
    incidence); "stereo" the same image with :class:`StereoModel` noise
    (correlated, disparity-quantised, smeared edges; the disparity noise,
    0.08-0.2 px, and the span it is correlated over, 1.5-3.5 px, drawn per
    view); "lidar" a
    :class:`SparseLidarModel` scan (a few hundred to a few thousand points on
    the rock). Each point keeps its ray's true hit and class.

    Parameters
    ----------
    rng : numpy.random.Generator
        Every draw (rock, soil, pebbles, view, noise).
    kind : "rgbd", "stereo", "lidar" or "lidar_rings" (:class:`RingLidarModel`; its draws come after the
        scene's, so the rock, soil and pose are the ones "lidar" gives for the same seed)
    size : metres, rock's longest axis (default 0.2-0.6, log-uniform)
    distance : metres, camera to the rock's near surface along the axis (default 0.6-0.8)
    tilt_deg : degrees below horizontal (default 35-65)
    shape : "weathered", "block" or "slab" (default drawn 0.55 / 0.25 / 0.2)
    n_pebbles : default 40-200
    base_distance : metres (default 0.45-0.6)
    grain_roughness : metres, amplitude of the rock's grain-scale relief (4-8 mm wavelengths, the
        mesh's own resolution: a coarse-grained or pitted surface), default 0-1.2 mm; 0 gives the
        smooth weathered surface alone
    ground : "plain" (the default) or "cluttered": the rock in a gravel bed on sloping ground, as a field
        team meets it (judged close-range misses struck soil and gravel grown into the rock's cluster): the
        ground slopes 0-12 deg under the rock, the rock is sunk 10-50 % of its height (not 10-30 %), and
        150-600 gravel grains of 0.4-3 cm lie on the soil, 80 % of them 0.8-1.5 rock radii from its centre
        (touching it), on top of the plain ground's pebbles. Its draws come from a second child of the seed,
        so the rock, pose and noise are the plain view's of the same seed; ``info["clutter"]`` has them
    ranges : "default" or "wide": the views a field team meets beyond the default ranges (:data:`WIDE_RANGES`):
        rock 0.15-0.6 m, camera 0.5-1.0 m from it, tilt 30-70 deg, the camera turned up to 20 deg off the rock
        (a rock partly out of the frame), the sun down to 6 deg above the horizon with cast shadows and little
        sky light, 4-16 rock-coloured stones of 3-15 cm (class gravel: not the rock) round it, and the ring
        LiDAR at 16 beams only. The same draws as "default" with wider bounds (so a seed's default view is
        unchanged); the shadows and stones draw from a child of the seed; ``info["ranges"]`` names the ranges

    Returns
    -------
    CameraView
    """
    from scipy import ndimage

    from rocksight.geometry.transforms import make_transform, rotation_about
    from rocksight.simulation.lidar import scan_directions
    from rocksight.simulation.materials import LITHOLOGIES, draw_soil_color, lithology_color

    if kind not in SENSOR_KINDS:
        raise ValueError(f"kind must be one of {SENSOR_KINDS}, got {kind!r}")
    if ranges not in VIEW_RANGES:
        raise ValueError(f"ranges must be one of {tuple(VIEW_RANGES)}, got {ranges!r}")
    R = VIEW_RANGES[ranges]
    size = float(np.exp(rng.uniform(*np.log(R.size)))) if size is None else float(size)
    distance = float(rng.uniform(*R.distance)) if distance is None else float(distance)
    tilt = np.radians(rng.uniform(*R.tilt_deg) if tilt_deg is None else float(tilt_deg))
    shape = shape or str(rng.choice(["weathered", "block", "slab"], p=[0.55, 0.25, 0.2]))
    roughness = float(rng.uniform(0.01, 0.03))
    if shape == "weathered":
        rock = _weathered_rock(rng, (size, size * rng.uniform(0.6, 1.0), size * rng.uniform(0.4, 0.8)), roughness)
    elif shape == "block":
        rock = _block_rock(rng, (size, size * rng.uniform(0.6, 1.0), size * rng.uniform(0.5, 0.9)), roughness)
    elif shape == "slab":
        rock = _block_rock(rng, (size, size * rng.uniform(0.6, 1.0), size * rng.uniform(0.15, 0.3)), roughness)
    else:
        raise ValueError(f"shape must be weathered, block or slab, got {shape!r}")
    # The grain relief draws from a child of the view's seed, so the rest of the view (rock, soil, pebbles,
    # pose, noise) is the one the same seed gave without it.
    seq = getattr(rng.bit_generator, "seed_seq", None)
    sub = np.random.default_rng(seq.spawn(1)[0] if seq is not None else int(rng.integers(2**63)))
    grain_amp = float(sub.uniform(0.0, 0.0012)) if grain_roughness is None else float(grain_roughness)
    if grain_amp > 0:
        rock = _grained(sub, rock, grain_amp)
    rock.apply_transform(make_transform(rotation_about(np.array([0.0, 0.0, 1.0]), rng.uniform(0, 2 * np.pi))))
    lo, hi = rock.bounds
    sink = rng.uniform(0.1, 0.3)
    clutter = None
    if ground == "cluttered":
        # The cluttered ground's draws come from a second child of the view's seed: the rock, the pose and the
        # noise are those the plain ground gives for the same seed.
        crng = np.random.default_rng(seq.spawn(1)[0] if seq is not None else int(sub.integers(2**63)))
        clutter = {"sink": float(crng.uniform(0.1, 0.5)), "slope_deg": float(crng.uniform(0.0, 12.0)),
                   "slope_azimuth": float(crng.uniform(0.0, 2 * np.pi)), "n_gravel": int(crng.integers(150, 601))}
        sink = clutter["sink"]
    elif ground != "plain":
        raise ValueError(f"ground must be plain or cluttered, got {ground!r}")
    rock.apply_translation([0.0, 0.0, -lo[2] - sink * (hi[2] - lo[2])])
    soil = _soil(rng, 1.6, 0.012)
    if clutter is not None:  # the ground slopes under the rock (its uphill side buried deeper)
        dip = np.array([np.cos(clutter["slope_azimuth"]), np.sin(clutter["slope_azimuth"])])
        soil.vertices[:, 2] += np.tan(np.radians(clutter["slope_deg"])) * (soil.vertices[:, :2] @ dip)
    _soil_collar(rng, soil, rock)
    pebbles, pebble_albedo = _pebbles(rng, rock, soil, int(rng.integers(40, 201)) if n_pebbles is None else n_pebbles)
    if clutter is not None:  # a gravel bed of 0.4-3 cm grains crowded round the rock's foot, touching it
        gravel, gravel_albedo = _pebbles(crng, rock, soil, clutter["n_gravel"], sizes=(0.004, 0.03), near_share=0.8,
                                         near_span=(0.8, 1.5))
        pebble_albedo = np.vstack([pebble_albedo, gravel_albedo])
        pebbles = trimesh.Trimesh(vertices=np.vstack([pebbles.vertices, gravel.vertices]),
                                  faces=np.vstack([pebbles.faces, gravel.faces + len(pebbles.vertices)]), process=False)

    # view: tilt below the horizon, any azimuth, aimed near the rock's centre, a little roll
    centre = rock.bounds.mean(axis=0)
    azimuth = rng.uniform(0.0, 2 * np.pi)
    back = np.array([np.cos(tilt) * np.cos(azimuth), np.cos(tilt) * np.sin(azimuth), np.sin(tilt)])
    hit, _ = _cast(rock, centre + 3.0 * back, -back[None, :])
    near = hit[0] if np.all(np.isfinite(hit[0])) else centre + 0.5 * size * back
    eye = near + distance * back
    # the rock off the image centre by a turn about the vertical through the eye (keeps the tilt), a little roll
    T_world_cam = look_at(eye, centre)
    T_world_cam[:3, :3] = (rotation_about(np.array([0.0, 0.0, 1.0]), np.radians(rng.uniform(-R.aim_off_deg,
                                                                                            R.aim_off_deg)))
                           @ T_world_cam[:3, :3] @ rotation_about(np.array([0.0, 0.0, 1.0]), np.radians(rng.normal(0, 5))))
    T_cam_world = invert(T_world_cam)
    # hand-eye: a level arm base on the ground on the camera's side, x roughly at the rock
    base_distance = float(rng.uniform(0.45, 0.6)) if base_distance is None else float(base_distance)
    toward = eye[:2] - centre[:2]
    toward /= np.linalg.norm(toward)
    origin = np.array([centre[0] + base_distance * toward[0], centre[1] + base_distance * toward[1], 0.0])
    yaw = np.arctan2(-toward[1], -toward[0]) + np.radians(rng.uniform(-15, 15))
    T_world_base = make_transform(rotation_about(np.array([0.0, 0.0, 1.0]), yaw), origin)
    T_base_cam = invert(T_world_base) @ T_world_cam

    wrng = None
    n_stones = 0
    if R.stones[1] > 0:  # rock-coloured stones round the rock: a child of the seed (the view's other draws kept)
        wrng = np.random.default_rng(seq.spawn(1)[0] if seq is not None else int(sub.integers(2**63)))
        n_stones = int(wrng.integers(R.stones[0], R.stones[1] + 1))
        stones, _ = _pebbles(wrng, rock, soil, n_stones, sizes=R.stone_sizes, near_share=0.7, near_span=(1.0, 2.0))
        pebble_albedo = np.vstack([pebble_albedo, np.full((len(stones.vertices), 3), np.nan)])  # set below
        pebbles = trimesh.Trimesh(vertices=np.vstack([pebbles.vertices, stones.vertices]),
                                  faces=np.vstack([pebbles.faces, stones.faces + len(pebbles.vertices)]), process=False)
    meshes = [soil, rock, pebbles]
    classes = [SOIL, ROCK, GRAVEL]
    cam_meshes = []
    for m in meshes:
        c = m.copy()
        c.apply_transform(T_cam_world)
        cam_meshes.append(c)
    scene = trimesh.util.concatenate(cam_meshes)
    face_class = np.concatenate([np.full(len(m.faces), k, np.uint8) for m, k in zip(cam_meshes, classes)])
    # per-face albedo: rock from a lithology, soil from the palette, pebbles their own
    lith = str(rng.choice(list(LITHOLOGIES)))
    rock_base = lithology_color(rng, lith)
    soil_base = draw_soil_color(rng, rock_base, rng.uniform(0.0, 0.5))
    f_rock = len(rock.faces)
    rock_tone = rock_base * np.exp(0.1 * spherical_noise(rng, rock.triangles_center / max(size, 0.05), octaves=3,
                                                          base_frequency=3.0))[:, None]
    soil_tone = soil_base * np.exp(0.12 * spherical_noise(rng, soil.triangles_center, octaves=3,
                                                          base_frequency=12.0))[:, None]
    pebble_tone = pebble_albedo[pebbles.faces[:, 0]]
    if n_stones:  # the stones take the rock's lithology colour, each with its own brightness and hue
        mine = np.isnan(pebble_tone[:, 0])
        per = rock_base * np.exp(wrng.normal(0, 0.15, (n_stones, 1)) + wrng.normal(0, 0.04, (n_stones, 3)))
        pebble_tone[mine] = np.repeat(per, 20, axis=0)  # 20 faces per stone
    face_albedo = np.vstack([soil_tone, rock_tone, pebble_tone])

    sensor = DepthSensor(width=424, height=240, hfov_deg=65.0)
    ring_info = None
    if kind == "lidar_rings":
        hits, faces, directions, measured_r, ring_info = _ring_scan(rng, scene, sensor, RingLidarModel(), R.rings)
        min_cos, max_range = RingLidarModel.min_cos_incidence, RingLidarModel.max_range
    elif kind == "lidar":
        model = SparseLidarModel()
        n_rays = int(rng.integers(model.rays[0], model.rays[1] + 1))
        d = scan_directions(rng, "rosette", n_rays)  # sensor frame: x forward, y left, z up
        directions = np.column_stack([-d[:, 1], -d[:, 2], d[:, 0]])
        min_cos, max_range = model.min_cos_incidence, model.max_range
    else:
        directions = sensor.ray_directions()
        min_cos, max_range = sensor.min_cos_incidence, sensor.max_range
    if kind != "lidar_rings":
        hits, faces = _cast(scene, np.zeros(3), directions)
    ok = faces >= 0
    r = np.where(ok, np.linalg.norm(np.nan_to_num(hits), axis=1), np.inf)
    normals = np.zeros_like(directions)
    normals[ok] = scene.face_normals[faces[ok]]
    cos_inc = np.abs(np.einsum("ij,ij->i", normals, directions))
    ok &= (cos_inc >= min_cos) & (r <= max_range)
    rock_share = float(np.mean(ok & (face_class[np.maximum(faces, 0)] == ROCK)))  # of all rays (pixels)

    stereo_noise = None
    if kind == "lidar_rings":
        pass  # measured_r from _ring_scan
    elif kind == "rgbd":
        measured_r = r + rng.normal(size=len(r)) * sensor.sigma(np.where(ok, r, 1.0), cos_inc)
    elif kind == "lidar":
        measured_r = r + rng.normal(size=len(r)) * model.sigma
    else:
        # Matchers differ (window size, texture, cost aggregation): the disparity noise and the span it is
        # correlated over are drawn per view, from the child generator (the rest of the view is unchanged).
        st = StereoModel(sigma_disparity=float(sub.uniform(0.08, 0.2)), correlation_px=float(sub.uniform(1.5, 3.5)))
        stereo_noise = {"sigma_disparity_px": st.sigma_disparity, "correlation_px": st.correlation_px}
        h, w = sensor.height, sensor.width
        zt = np.where(ok, r * directions[:, 2], np.nan).reshape(h, w)  # depth along the axis
        fb = st.f_full * st.baseline
        disp = fb / np.where(np.isfinite(zt), zt, 1e6)
        noise = ndimage.gaussian_filter(rng.normal(size=(h, w)), st.correlation_px)
        noise *= st.sigma_disparity / max(noise.std(), 1e-12)
        disp = np.round((disp + noise) * st.subpixel) / st.subpixel
        z = fb / np.maximum(disp, 1e-6)
        # smeared edges: the nearer side of a depth step spills over onto the farther one
        zf = np.where(np.isfinite(zt), z, 1e6)
        zmin = ndimage.minimum_filter(zf, size=3)
        edge = np.isfinite(zt) & (zmin < 1e5) & (zf - zmin > st.edge_jump)
        u = rng.uniform(size=(h, w))
        z = np.where(edge & (u < st.fattening), zmin, z)
        mix = edge & (u >= st.fattening) & (u < st.fattening + st.flying)
        z = np.where(mix, zmin + rng.uniform(size=(h, w)) * (zf - zmin), z)
        measured_r = (z / np.maximum(directions[:, 2].reshape(h, w), 1e-6)).ravel()
    keep = ok & np.isfinite(measured_r)
    hits, faces, d, cos_inc = hits[keep], faces[keep], directions[keep], cos_inc[keep]
    measured = d * measured_r[keep][:, None]
    if kind == "lidar_rings":  # rays from the LiDAR's origin; expressed in the camera frame
        measured = measured + ring_info["origin"]
        in_view = _in_camera_view(measured, sensor)
        hits, faces, measured, cos_inc = hits[in_view], faces[in_view], measured[in_view], cos_inc[in_view]
        d = d[in_view]
    cls = face_class[faces]

    # colour: Lambertian sun + sky on the face albedo, texture grain, sensor noise
    sun_world = np.array([np.cos(a := rng.uniform(0, 2 * np.pi)), np.sin(a), rng.uniform(*R.sun_rise)])
    sun_c = T_cam_world[:3, :3] @ (sun_world / np.linalg.norm(sun_world))
    lit = np.clip(scene.face_normals[faces] @ sun_c, 0.0, 1.0)
    if R.shadows and len(faces):  # cast shadows: a hit that sees another surface towards the sun is in shade
        start = hits + 1e-4 * scene.face_normals[faces]
        lit = np.where(_cast(scene, np.zeros(3), np.broadcast_to(sun_c, hits.shape), origins=start)[1] >= 0, 0.0, lit)
    shade = R.ambient + (1.2 - R.ambient) * lit
    grain = np.exp(rng.normal(0, 0.08, (len(faces), 1)))
    rgb = _srgb(face_albedo[faces] * shade[:, None] * grain * 1.3 + rng.normal(0, 0.004, (len(faces), 3)))

    label = (cls == ROCK).astype(np.uint8)
    cloud = ColoredCloud(measured, rgb, attributes={"label": label,
                                                    "cluster": np.where(label == 1, 0, -1).astype(np.int32)})

    rock_c = cam_meshes[1]
    info = {
        "sensor": kind, "shape": shape, "rock_size_m": size, "rock_extents_m": rock.extents.tolist(),
        "lithology": lith, "grain_roughness_m": grain_amp, "stereo_noise": stereo_noise,
        "ring_lidar": None if ring_info is None else {k: v for k, v in ring_info.items() if k != "origin"},
        "distance_m": distance, "tilt_deg": float(np.degrees(tilt)),
        "camera_range_to_rock_centre_m": float(np.linalg.norm(rock_c.bounds.mean(axis=0))),
        "rock_share_of_rays": rock_share,
        "n_points": int(len(cloud)), "n_rock_points": int(label.sum()),
        "n_pebbles": int(len(pebbles.faces) // 20), "base_distance_m": base_distance, "ground": ground,
        "clutter": clutter, "ranges": ranges, "n_rock_coloured_stones": n_stones,
        "up_cam": (T_world_cam[:3, :3].T @ np.array([0.0, 0.0, 1.0])).tolist(),
    }
    return CameraView(cloud=cloud, true_points=hits, rock=rock_c, scene=scene, face_class=face_class,
                      T_world_cam=T_world_cam, sensor=sensor, semantic=cls.astype(np.uint8), T_base_cam=T_base_cam,
                      kind=kind, info=info)


def _in_camera_view(points: np.ndarray, sensor: DepthSensor) -> np.ndarray:
    """Mask (N,) of camera-frame points inside the camera's image (pinhole ``sensor``)."""
    z = points[:, 2]
    fx = sensor.fx
    with np.errstate(divide="ignore", invalid="ignore"):
        u = fx * points[:, 0] / z
        v = fx * points[:, 1] / z
    return (z > 0) & (np.abs(u) <= 0.5 * sensor.width) & (np.abs(v) <= 0.5 * sensor.height)


def _ring_scan(rng: np.random.Generator, scene: trimesh.Trimesh, sensor: DepthSensor, model: RingLidarModel,
               rings: int | None = None):
    """One sweep of a spinning ring LiDAR over the camera's view (camera frame, ``model``'s docstring).

    Returns (true hits (B, 3) in the camera frame, hit faces (B,) (-1: none), beam directions (B, 3),
    measured ranges from the LiDAR's origin (B,), info dict with the draws and ``origin``)."""
    n_rings = int(rng.choice(model.ring_choices)) if rings is None else int(rings)
    columns = int(rng.choice(model.column_choices))
    step = np.radians((2.0 if n_rings == 16 else 1.0) * rng.uniform(0.9, 1.1))
    sigma = float(rng.uniform(*model.sigma))
    offset = float(rng.uniform(*model.offset))
    aperture = float(rng.uniform(*model.aperture))
    origin = np.array([0.0, -offset, 0.0])  # camera y is down
    elev = (np.arange(n_rings) - 0.5 * (n_rings - 1)) * step + np.radians(rng.uniform(-2.0, 2.0))
    half_az = np.arctan(0.5 * sensor.width / sensor.fx) + np.radians(3.0)
    az_step = 2 * np.pi / columns
    az = (np.arange(-int(half_az / az_step), int(half_az / az_step) + 1) + rng.uniform(-0.5, 0.5)) * az_step
    E, A = np.meshgrid(elev, az, indexing="ij")
    ring = np.repeat(np.arange(n_rings), len(az))
    E, A = E.ravel(), A.ravel()
    directions = np.column_stack([np.cos(E) * np.sin(A), -np.sin(E), np.cos(E) * np.cos(A)])
    # the beam's aperture: parallel rays offset across it (random orientation per beam)
    ref = np.where(np.abs(directions[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    e1 = np.cross(directions, ref)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(directions, e1)
    phi = rng.uniform(0, 2 * np.pi, len(directions))
    spread = 0.5 * aperture * np.linspace(-1.0, 1.0, model.beam_rays)
    side = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
    origins = origin[None, None, :] + spread[None, :, None] * side[:, None, :]  # (B, K, 3)
    B, K = len(directions), model.beam_rays
    cast = [_cast(scene, origins[:, k], directions) for k in range(K)]  # a few casts of all beams (K = 3)
    sub_hits = np.stack([c[0] for c in cast], axis=1)  # (B, K, 3), NaN: no hit
    sub_faces = np.stack([c[1] for c in cast], axis=1)  # (B, K), -1: no hit
    t = np.einsum("bkj,bj->bk", sub_hits - origins, directions)  # range along each sub-ray
    valid = sub_faces >= 0
    centre = K // 2
    tmin = np.where(valid, t, np.inf).min(axis=1)
    tmax = np.where(valid, t, -np.inf).max(axis=1)
    all_hit = valid.all(axis=1)
    blend = all_hit & (tmax - tmin <= model.blend_gap)
    r_true = np.where(blend, np.where(valid, t, 0.0).sum(axis=1) / K, tmin)
    # the surface the return is attributed to: the centre ray's for a blend, else the nearest sub-ray's
    pick = np.where(blend, centre, np.argmin(np.where(valid, t, np.inf), axis=1))
    faces = np.where(valid.any(axis=1), sub_faces[np.arange(B), pick], -1)
    hits = sub_hits[np.arange(B), pick]
    bias = rng.normal(0.0, model.ring_bias, n_rings)[ring]
    measured = r_true + bias + rng.normal(0.0, sigma, B)
    measured = np.round(measured * 1000.0) / 1000.0  # 1 mm units
    measured = np.where(valid.any(axis=1), measured, np.nan)
    info = {"rings": n_rings, "columns": columns, "ring_step_deg": float(np.degrees(step)), "sigma_m": sigma,
            "offset_m": offset, "aperture_m": aperture, "origin": origin}
    return hits, faces, directions, measured, info


def write_camera_view(view: CameraView, out_dir) -> dict:
    """Write ``cloud.ply`` (x y z red green blue, camera optical frame), ``truth.npz`` (label,
    semantic, true_points), ``T_base_cam.txt`` (4 x 4 text, for ``rocksight pose --hand-eye``) and
    ``view.json`` (the view's parameters and ``T_world_cam``) into ``out_dir``, each atomically.
    Returns the paths written."""
    from pathlib import Path

    from rocksight.errors import InputError
    from rocksight.geometry.transforms import format_transform
    from rocksight.io import write_cloud
    from rocksight.io.atomic import atomic_path, write_json_atomic, write_text_atomic

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputError(f"cannot create output folder: {error.strerror}", out) from None
    paths = {"cloud": out / "cloud.ply", "truth": out / "truth.npz", "hand_eye": out / "T_base_cam.txt",
             "meta": out / "view.json"}
    write_cloud(paths["cloud"], ColoredCloud(xyz=view.cloud.xyz, rgb=view.cloud.rgb))
    with atomic_path(paths["truth"]) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, label=view.cloud.attributes["label"], semantic=view.semantic, true_points=view.true_points)
    write_text_atomic(paths["hand_eye"], format_transform(view.T_base_cam))
    write_json_atomic(paths["meta"], {**view.info, "frame": "camera optical (x right, y down, z forward)",
                                      "T_world_cam": view.T_world_cam.tolist(), "T_base_cam": view.T_base_cam.tolist(),
                                      "classes": {"0": "soil", "1": "rock", "5": "gravel"}})
    return paths
