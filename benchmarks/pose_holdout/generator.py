"""Held-out close-range generator for the sampling-pose planner (paper §3.2 proxy).

Independent of ``rocksight.simulation`` (no ``rock_mesh``, no ``DepthSensor``,
its own camera model, noise and truth): a single rock on soil, seen from
0.5-0.9 m at an oblique angle by one of several sensors.

Rock shapes (world frame, z up, resting on and sunk into the soil):

- ``faceted``: convex hull of 10-18 random points on an ellipsoid - flat
  facets, sharp edges;
- ``slab``: a jittered box, long and thin (flat faces, sharp edges), tilted;
- ``cobble``: a smooth ellipsoid with a low-frequency radial wobble (river
  cobble, no edges);
- ``layered``: a faceted block whose faces carry bedding grooves: the surface
  is pushed in by a smooth periodic profile of the coordinate along a random
  bedding direction (ridges of 1.5-3 mm height, 1.5-3 cm period).

Sensors (optical frame x right, y down, z forward):

- ``rgbd640``: 640x480, 69 deg HFOV, sigma = 0.8 mm + 2 mm (r / 0.8)^2, flying
  pixels at depth edges;
- ``rgbd424``: 424x240, 87 deg HFOV, sigma = 2 mm (r / 0.7)^2, flying pixels;
- ``lidar``: a jittered angular raster (0.25 x 0.3 deg steps: ~3-4 mm at
  0.7 m), 2.5 mm range noise independent of range, a few dropouts;
- ``stereo``: 640x400, 75 deg HFOV, disparity noise 0.12 px with f*B = 21 px*m
  (sigma_z = z^2 * 0.12 / 21: 2.8 mm at 0.7 m, 4.6 mm at 0.9 m), spatially
  correlated over 5x5 px (block matching), foreground fattening (2-3 px of the
  nearer depth bleed over depth edges) and flying pixels.

Ground truth per point: the class of the surface whose depth the pixel
carries (fattened pixels: the foreground's; flying pixels: the nearer of the
two), as a segmentation would label them. For scoring, ``truth_along_ray``
casts the ray through a predicted point against the clean scene, and
``truth_normal`` is the area-weighted mean rock normal inside the footprint
ball, from the mesh subdivided to <= 4 mm edges and sub-sampled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy import ndimage

SHAPES = ("faceted", "slab", "cobble", "layered")
SENSORS = ("rgbd640", "rgbd424", "lidar", "stereo")
ROCK, SOIL = 1, 0


# -- rocks -----------------------------------------------------------------------------------------

def _rotation(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _hull(points):
    return trimesh.convex.convex_hull(points)


def _fine(mesh, max_edge=0.004):
    v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=max_edge, max_iter=12)
    return trimesh.Trimesh(v, f, process=False)


def make_rock(shape: str, rng: np.random.Generator) -> trimesh.Trimesh:
    """A rock mesh of the named shape, about 0.2-0.4 m across, centred, not yet on the ground."""
    if shape == "faceted":
        axes = rng.uniform([0.12, 0.09, 0.07], [0.2, 0.15, 0.12])
        p = rng.normal(size=(int(rng.integers(10, 19)), 3))
        p = p / np.linalg.norm(p, axis=1, keepdims=True) * axes
        return _fine(_hull(p @ _rotation(rng).T))
    if shape == "slab":
        half = rng.uniform([0.14, 0.09, 0.03], [0.2, 0.14, 0.05])
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        corners = corners + rng.normal(scale=0.006, size=corners.shape)
        tilt = np.radians(rng.uniform(5, 25))
        c, s = np.cos(tilt), np.sin(tilt)
        R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        yaw = rng.uniform(0, 2 * np.pi)
        Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        return _fine(_hull(corners @ (Rz @ R).T))
    if shape == "cobble":
        axes = rng.uniform([0.1, 0.08, 0.05], [0.17, 0.13, 0.09])
        sphere = trimesh.creation.icosphere(subdivisions=6)
        v = np.asarray(sphere.vertices)
        k = rng.normal(size=(4, 3))
        ph = rng.uniform(0, 2 * np.pi, 4)
        wobble = 1 + 0.04 * np.sum(np.sin(v @ k.T * 1.5 + ph), axis=1) / 2
        v = v * wobble[:, None] * axes
        return trimesh.Trimesh(v @ _rotation(rng).T, sphere.faces, process=False)
    if shape == "layered":
        axes = rng.uniform([0.13, 0.1, 0.08], [0.2, 0.15, 0.12])
        p = rng.normal(size=(int(rng.integers(12, 19)), 3))
        p = p / np.linalg.norm(p, axis=1, keepdims=True) * axes
        mesh = _fine(_hull(p @ _rotation(rng).T), max_edge=0.002)
        v = np.asarray(mesh.vertices).copy()
        bed = rng.normal(size=3)
        bed /= np.linalg.norm(bed)
        period = rng.uniform(0.015, 0.03)
        depth = rng.uniform(0.0015, 0.003)
        phase = (v @ bed) / period * 2 * np.pi
        groove = depth * (0.5 - 0.5 * np.cos(phase)) ** 3  # narrow grooves between flat-ish beds
        v = v - groove[:, None] * mesh.vertex_normals
        return trimesh.Trimesh(v, mesh.faces, process=False)
    raise ValueError(f"unknown shape {shape!r}")


def make_soil(rng, half=0.9, step=0.01):
    n = int(2 * half / step) + 1
    x, y = np.meshgrid(np.linspace(-half, half, n), np.linspace(-half, half, n))
    k = rng.normal(scale=4.0, size=(5, 2))
    ph = rng.uniform(0, 2 * np.pi, 5)
    z = 0.006 * np.sum(np.sin(x[..., None] * k[:, 0] + y[..., None] * k[:, 1] + ph), axis=-1) / 2
    z = z + 0.0015 * rng.normal(size=z.shape)  # clods
    i = np.arange(n - 1)
    a = (i[:, None] * n + i[None, :]).ravel()
    faces = np.vstack([np.column_stack([a, a + 1, a + n + 1]), np.column_stack([a, a + n + 1, a + n])])
    return trimesh.Trimesh(np.column_stack([x.ravel(), y.ravel(), z.ravel()]), faces, process=False)


# -- sensors ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Sensor:
    name: str
    kind: str  # "image" or "scan"
    width: int = 0
    height: int = 0
    hfov_deg: float = 0.0
    step_deg: tuple = (0.0, 0.0)

    @property
    def f(self):
        return 0.5 * self.width / np.tan(np.radians(self.hfov_deg) / 2)


SENSOR_SPECS = {
    "rgbd640": Sensor("rgbd640", "image", 640, 480, 69.0),
    "rgbd424": Sensor("rgbd424", "image", 424, 240, 87.0),
    "lidar": Sensor("lidar", "scan", step_deg=(0.25, 0.3)),
    "stereo": Sensor("stereo", "image", 640, 400, 75.0),
}


def _look_at(eye, target):
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye
    return T


def _inv(T):
    R, t = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def _cast(mesh, dirs):
    loc, ir, it = mesh.ray.intersects_location(np.zeros_like(dirs), dirs, multiple_hits=False)
    hits = np.full(dirs.shape, np.nan)
    faces = np.full(len(dirs), -1, dtype=np.int64)
    hits[ir] = loc
    faces[ir] = it
    return hits, faces


@dataclass(eq=False)
class HoldoutView:
    xyz: np.ndarray  # (N, 3) measured, camera frame
    rgb: np.ndarray  # (N, 3) uint8
    label: np.ndarray  # (N,) 1 rock 0 soil
    rock: trimesh.Trimesh  # camera frame, fine
    scene: trimesh.Trimesh
    face_class: np.ndarray
    T_world_cam: np.ndarray
    shape: str
    sensor: str
    distance: float
    elevation_deg: float

    def truth_along_ray(self, point):
        d = np.asarray(point, float)
        hit, face = _cast(self.scene, (d / np.linalg.norm(d))[None])
        return hit[0], bool(face[0] >= 0 and self.face_class[face[0]] == ROCK)

    def truth_normal(self, point, radius, k=6):
        tri = self.rock.triangles
        near = np.flatnonzero(np.linalg.norm(self.rock.triangles_center - point, axis=1) <= radius + 0.006)
        if len(near) == 0:
            return np.full(3, np.nan)
        i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
        up, down = (i + j) <= k - 1, (i + j) <= k - 2
        bc = np.vstack([np.column_stack([i[up] + 1 / 3, j[up] + 1 / 3]),
                        np.column_stack([i[down] + 2 / 3, j[down] + 2 / 3])]) / k
        w = np.column_stack([1 - bc.sum(axis=1), bc])
        centres = np.einsum("sk,fkd->fsd", w, tri[near])
        inside = np.linalg.norm(centres - point, axis=2) <= radius
        weight = self.rock.area_faces[near] * inside.mean(axis=1)
        n = (self.rock.face_normals[near] * weight[:, None]).sum(axis=0)
        return n / np.linalg.norm(n)


def _image_rays(sensor, rock_c):
    f = sensor.f
    uv = rock_c.vertices[:, :2] / rock_c.vertices[:, 2:3] * f + [sensor.width / 2, sensor.height / 2]
    lo = np.floor(uv.min(axis=0) - 0.25 * np.ptp(uv, axis=0)).astype(int)
    hi = np.ceil(uv.max(axis=0) + 0.25 * np.ptp(uv, axis=0)).astype(int)
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, [sensor.width, sensor.height])
    u, v = np.meshgrid(np.arange(lo[0], hi[0]) + 0.5, np.arange(lo[1], hi[1]) + 0.5)
    d = np.stack([(u - sensor.width / 2) / f, (v - sensor.height / 2) / f, np.ones_like(u)], axis=-1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _scan_rays(sensor, rock_c, rng):
    dirs = rock_c.vertices / np.linalg.norm(rock_c.vertices, axis=1, keepdims=True)
    az, el = np.arctan2(dirs[:, 0], dirs[:, 2]), np.arcsin(dirs[:, 1])
    sa, se = np.radians(sensor.step_deg)
    pad_a, pad_e = 0.3 * np.ptp(az), 0.3 * np.ptp(el)
    A, E = np.meshgrid(np.arange(az.min() - pad_a, az.max() + pad_a, sa),
                       np.arange(el.min() - pad_e, el.max() + pad_e, se))
    A = A + rng.uniform(-0.3, 0.3, A.shape) * sa  # an irregular pattern
    E = E + rng.uniform(-0.3, 0.3, E.shape) * se
    return np.stack([np.cos(E) * np.sin(A), np.sin(E), np.cos(E) * np.cos(A)], axis=-1)


def generate(shape: str, sensor: str, seed: int) -> HoldoutView:
    """One held-out view: ``shape`` in SHAPES, ``sensor`` in SENSORS, everything else drawn from ``seed``."""
    rng = np.random.default_rng([seed, SHAPES.index(shape), SENSORS.index(sensor), 7])
    spec = SENSOR_SPECS[sensor]
    rock = make_rock(shape, rng)
    lo, hi = rock.bounds
    rock.apply_translation([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2] - rng.uniform(0.08, 0.2) * (hi[2] - lo[2])])
    soil = make_soil(rng)
    distance = float(rng.uniform(0.5, 0.9))
    elevation = float(rng.uniform(15.0, 60.0))
    azimuth = rng.uniform(0, 2 * np.pi)
    e = np.radians(elevation)
    back = np.array([np.cos(e) * np.cos(azimuth), np.cos(e) * np.sin(azimuth), np.sin(e)])
    centre = rock.bounds.mean(axis=0)
    loc, _, _ = rock.ray.intersects_location([centre + 2 * back], [-back], multiple_hits=False)
    near = loc[0] if len(loc) else centre
    aim = centre + rng.normal(scale=0.02, size=3)
    T_world_cam = _look_at(near + distance * back, aim)
    T_cam_world = _inv(T_world_cam)
    rock_c, soil_c = rock.copy(), soil.copy()
    rock_c.apply_transform(T_cam_world)
    soil_c.apply_transform(T_cam_world)
    scene = trimesh.util.concatenate([soil_c, rock_c])
    face_class = np.concatenate([np.full(len(soil_c.faces), SOIL, np.uint8), np.full(len(rock_c.faces), ROCK, np.uint8)])

    rays = _image_rays(spec, rock_c) if spec.kind == "image" else _scan_rays(spec, rock_c, rng)
    H, W = rays.shape[:2]
    hits, faces = _cast(scene, rays.reshape(-1, 3))
    hit = faces >= 0
    r = np.where(hit, np.linalg.norm(np.nan_to_num(hits), axis=1), np.nan).reshape(H, W)
    cls = np.where(hit, face_class[np.maximum(faces, 0)], 255).reshape(H, W).astype(np.uint8)
    nrm = np.zeros((H * W, 3))
    nrm[hit] = scene.face_normals[faces[hit]]
    cos_inc = np.abs(np.einsum("ij,ij->i", nrm, rays.reshape(-1, 3))).reshape(H, W)
    valid = hit.reshape(H, W) & (cos_inc > 0.08)

    if sensor == "rgbd640":
        sigma = 0.0008 + 0.002 * (r / 0.8) ** 2
        noise = rng.normal(size=r.shape) * sigma / np.maximum(cos_inc, 0.4) ** 0.5
    elif sensor == "rgbd424":
        sigma = 0.002 * (r / 0.7) ** 2
        noise = rng.normal(size=r.shape) * sigma / np.maximum(cos_inc, 0.3)
    elif sensor == "lidar":
        noise = rng.normal(size=r.shape) * 0.0025
        valid &= rng.random(r.shape) > 0.03
    else:  # stereo: correlated disparity noise
        white = ndimage.uniform_filter(rng.normal(size=r.shape), size=5) * 5.0  # unit variance, 5x5 correlated
        z = r * rays[..., 2]
        noise = white * (z ** 2) * 0.12 / 21.0 / rays[..., 2] + 0.3 * rng.normal(size=r.shape) * (z ** 2) * 0.12 / 21.0

    meas = r + noise
    label = cls.copy()
    if spec.kind == "image":
        rr = np.where(valid, r, np.inf)
        # Depth edges: the local min / max over 3x3 differ by more than 2 cm.
        rmin = ndimage.minimum_filter(rr, size=3)
        rmax = ndimage.maximum_filter(np.where(valid, r, -np.inf), size=3)
        edge = valid & (rmax - rmin > 0.02)
        if sensor == "stereo":
            # Foreground fattening: the nearer depth bleeds 2-3 px over the edge.
            fat = ndimage.minimum_filter(rr, size=5)
            bleed = valid & (r - fat > 0.02)
            rock_min = ndimage.minimum_filter(np.where(valid & (cls == ROCK), r, np.inf), size=5)
            near_cls = np.where(rock_min <= fat + 1e-9, ROCK, SOIL)
            meas = np.where(bleed, fat + noise, meas)
            label = np.where(bleed, near_cls, label).astype(np.uint8)
            edge &= ~bleed
        # Flying pixels: a mix of the near and far depths on about half the edge pixels.
        fly = edge & (rng.random(r.shape) < 0.5)
        t = rng.uniform(0.1, 0.9, r.shape)
        far = np.where(np.isfinite(rmax), rmax, r)
        near_r = np.where(np.isfinite(rmin), rmin, r)
        mixed = np.where(fly, near_r + t * (np.nan_to_num(far) - near_r), 0.0)
        meas = np.where(fly, mixed + noise, meas)
        # Labelled by the class of the nearer surface (as a mask drawn on the image would).
        near_label = ndimage.maximum_filter(np.where(cls == ROCK, 1, 0).astype(np.uint8), size=3)
        label = np.where(fly, np.where((near_label == 1) & (t < 0.5), ROCK, cls), label).astype(np.uint8)

    keep = valid.ravel()
    xyz = rays.reshape(-1, 3)[keep] * meas.ravel()[keep, None]
    lab = label.ravel()[keep]
    keep2 = lab != 255
    xyz, lab = xyz[keep2], lab[keep2]
    base = np.where(lab[:, None] == ROCK, [140.0, 138.0, 132.0], [110.0, 86.0, 60.0])
    rgb = np.clip(base * (1 + 0.1 * rng.normal(size=(len(lab), 1))) + rng.normal(scale=4, size=base.shape), 0, 255)
    return HoldoutView(xyz, rgb.astype(np.uint8), lab.astype(np.uint8), rock_c, scene, face_class, T_world_cam,
                       shape, sensor, distance, elevation)


def base_transform(view: HoldoutView, base_distance: float = 0.55) -> np.ndarray:
    """T_base_cam: an arm base on the ground between the camera and the rock, x towards the rock."""
    T = view.T_world_cam
    verts = (T[:3, :3] @ view.rock.vertices.T).T + T[:3, 3]
    c = verts.mean(axis=0)
    cam = T[:3, 3]
    toward = (cam[:2] - c[:2]) / np.linalg.norm(cam[:2] - c[:2])
    T_world_base = np.eye(4)
    x = np.array([-toward[0], -toward[1], 0.0])
    T_world_base[:3, :3] = np.column_stack([x, np.cross([0, 0, 1.0], x), [0, 0, 1.0]])
    T_world_base[:3, 3] = [c[0] + base_distance * toward[0], c[1] + base_distance * toward[1], 0.0]
    return _inv(T_world_base) @ T
