"""Second independent held-out scene generator for rock segmentation (holdout2).

A rocky field site is built as triangle meshes (heightfield terrain, rocks,
outcrops, gravel, vegetation, trees, logs), each face tagged with a semantic
class and an instance id. A legged robot walks a path through it carrying a
forward-looking Livox-Avia-like LiDAR (non-repetitive rosette, pitched down)
with a camera under it. Every LiDAR return is ray cast (embree through
trimesh), given range noise, mixed-pixel and drop-out effects, registered
with a drifting odometry pose and coloured by the camera frame taken with it
(sun + sky shading with ray-cast hard shadows, auto exposure and white balance
changing frame to frame, vignetting, glare, noise, saturation, slight
camera-LiDAR misregistration so colour bleeds across edges). The accumulated
map is voxel-downsampled like a FAST-LIVO2 coloured map and cropped to the
site. Ground truth is per point: rock label, semantic class, instance id.

Written from general knowledge of field data only, independently of
``rocksight.simulation`` and ``benchmarks/holdout`` (see README.md).

Rock definition (the ``label``): a point is rock (1) when it lies on a boulder
or stone whose longest dimension is at least ``ROCK_MIN_SIZE`` (0.15 m), or on
bedrock (outcrop faces, ledges, pavements). Gravel, pebbles and cobbles below
0.15 m, soil, vegetation, wood and air points are non-rock (0).

    from generator import generate_scene, save
    scene = generate_scene(3, condition="low_sun")
    save(scene, "out/scene3")      # cloud.ply, labels.npy, truth.npz, meta.json, trajectory.tum
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROCK_MIN_SIZE = 0.15  # m: longest dimension from which a stone counts as rock

CLASSES = (
    "soil",  # 0 loose soil (brown/red/grey/sandy, moist patches)
    "hard_soil",  # 1 hard-packed soil, tracks, ruts
    "leaf_litter",  # 2
    "gravel",  # 3 pebbles, gravel piles, scree and cobbles < ROCK_MIN_SIZE, and the ground between them
    "grass",  # 4 grass tufts (green or dry)
    "shrub",  # 5
    "trunk",  # 6 standing tree trunks
    "log",  # 7 fallen logs
    "canopy",  # 8 tree foliage
    "boulder",  # 9 ROCK: individual rocks >= ROCK_MIN_SIZE
    "outcrop",  # 10 ROCK: bedrock ledges, faces, pavements
    "outlier",  # 11 air points (dust, insects)
)
CLASS_ID = {name: i for i, name in enumerate(CLASSES)}
ROCK_CLASSES = (CLASS_ID["boulder"], CLASS_ID["outcrop"])
TERRAIN = -1  # internal: terrain faces, resolved per point to soil / hard_soil / leaf_litter / gravel

CONDITIONS = ("noon", "low_sun", "overcast", "grey_soil", "dense_vegetation", "scree", "noisy_drift", "sparse")
EXTRA_CONDITIONS = ("tilted", "default")


@dataclass
class Scene:
    """One generated map with its ground truth.

    Attributes
    ----------
    xyz : (N, 3) float64, metres, in the output frame (``frame``)
    rgb : (N, 3) uint8
    label : (N,) uint8, 1 rock, 0 non-rock
    semantic : (N,) uint8, index into ``CLASSES``
    instance : (N,) int32, object id (0 = terrain), see ``instances``
    instances : list of dict, one per object id: ``id``, ``class``, and for
        rocks ``kind``, ``lithology``, ``size`` (longest dimension, m),
        ``burial`` (buried share of its height), ``group`` (touching cluster)
    T_frame_world : (4, 4) float64, maps true world coordinates (gravity z up)
        into the output frame (the estimated map differs from it by the drift)
    trajectory : (M, 8) float64, true LiDAR poses as TUM rows (t x y z qx qy qz qw), world frame
    knobs : dict, every parameter actually used
    timings : dict, seconds per stage
    """

    xyz: np.ndarray
    rgb: np.ndarray
    label: np.ndarray
    semantic: np.ndarray
    instance: np.ndarray
    instances: list
    T_frame_world: np.ndarray
    trajectory: np.ndarray
    knobs: dict
    timings: dict = field(default_factory=dict)

    @property
    def rock_fraction(self) -> float:
        return float(np.mean(self.label)) if len(self.label) else 0.0


# --------------------------------------------------------------------------------------------
# procedural noise


def _hash(ix: np.ndarray, iy: np.ndarray, iz: np.ndarray, seed: int) -> np.ndarray:
    """Integer lattice hash -> [0, 1)."""
    h = (ix.astype(np.int64) * 73856093) ^ (iy.astype(np.int64) * 19349663) ^ (iz.astype(np.int64) * 83492791)
    h = (h ^ (seed * 2654435761)) & 0xFFFFFFFF
    h = h.astype(np.uint64)
    h ^= h >> np.uint64(16)
    h = (h * np.uint64(0x45D9F3B)) & np.uint64(0xFFFFFFFF)
    h ^= h >> np.uint64(16)
    h = (h * np.uint64(0x45D9F3B)) & np.uint64(0xFFFFFFFF)
    h ^= h >> np.uint64(16)
    return h.astype(np.float64) / 4294967296.0


def value_noise(p: np.ndarray, freq: float, seed: int) -> np.ndarray:
    """Smooth 3-D value noise in [-1, 1] at points ``p`` (N, 2 or 3), feature size ~1/freq."""
    p = np.asarray(p, dtype=np.float64) * freq
    if p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    i = np.floor(p)
    f = p - i
    f = f * f * (3.0 - 2.0 * f)
    i = i.astype(np.int64)
    out = np.zeros(len(p))
    for dx in (0, 1):
        wx = f[:, 0] if dx else 1.0 - f[:, 0]
        for dy in (0, 1):
            wy = f[:, 1] if dy else 1.0 - f[:, 1]
            for dz in (0, 1):
                wz = f[:, 2] if dz else 1.0 - f[:, 2]
                out += wx * wy * wz * _hash(i[:, 0] + dx, i[:, 1] + dy, i[:, 2] + dz, seed)
    return 2.0 * out - 1.0


def fbm(p: np.ndarray, freq: float, seed: int, octaves: int = 4, gain: float = 0.5) -> np.ndarray:
    """Fractal sum of ``value_noise``, roughly in [-1, 1]."""
    total = np.zeros(len(p))
    amp, norm = 1.0, 0.0
    for k in range(octaves):
        total += amp * value_noise(p, freq * 2.0**k, seed + 101 * k)
        norm += amp
        amp *= gain
    return total / norm


def cell_random(p: np.ndarray, cell: float, seed: int) -> np.ndarray:
    """A random value in [0, 1) constant over cubic cells of size ``cell`` (speckles, grains, leaves)."""
    p = np.asarray(p, dtype=np.float64)
    if p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    i = np.floor(p / cell).astype(np.int64)
    return _hash(i[:, 0], i[:, 1], i[:, 2], seed)


# --------------------------------------------------------------------------------------------
# small geometry helpers


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _random_rotation(rng: np.random.Generator, tilt: float) -> np.ndarray:
    """Random yaw and a random tilt of at most ``tilt`` radians."""
    return _rot_z(rng.uniform(0, 2 * np.pi)) @ _rot_x(rng.uniform(-tilt, tilt)) @ _rot_y(rng.uniform(-tilt, tilt))


def _rotvec(v: np.ndarray) -> np.ndarray:
    """Rotation matrices (K, 3, 3) from rotation vectors (K, 3) (Rodrigues)."""
    v = np.atleast_2d(v)
    theta = np.linalg.norm(v, axis=1)
    k = v / np.maximum(theta, 1e-12)[:, None]
    K = np.zeros((len(v), 3, 3))
    K[:, 0, 1], K[:, 0, 2] = -k[:, 2], k[:, 1]
    K[:, 1, 0], K[:, 1, 2] = k[:, 2], -k[:, 0]
    K[:, 2, 0], K[:, 2, 1] = -k[:, 1], k[:, 0]
    s, c = np.sin(theta)[:, None, None], np.cos(theta)[:, None, None]
    return np.eye(3)[None] + s * K + (1 - c) * (K @ K)


def _quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """(K, 4) quaternions x y z w from (K, 3, 3) rotations."""
    out = np.empty((len(R), 4))
    for i, m in enumerate(R):
        tr = np.trace(m)
        if tr > 0:
            s = math.sqrt(tr + 1.0) * 2
            out[i] = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
        else:
            j = int(np.argmax(np.diag(m)))
            a, b = (j + 1) % 3, (j + 2) % 3
            s = math.sqrt(1.0 + m[j, j] - m[a, a] - m[b, b]) * 2
            q = np.zeros(4)
            q[j] = 0.25 * s
            q[a] = (m[a, j] + m[j, a]) / s
            q[b] = (m[b, j] + m[j, b]) / s
            q[3] = (m[b, a] - m[a, b]) / s
            out[i] = q
    return out


_ICO_CACHE: dict = {}


def _icosphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    if subdivisions not in _ICO_CACHE:
        import trimesh

        m = trimesh.creation.icosphere(subdivisions=subdivisions)
        _ICO_CACHE[subdivisions] = (np.asarray(m.vertices, float), np.asarray(m.faces, np.int64))
    return _ICO_CACHE[subdivisions]


class _Parts:
    """Accumulates triangle soup parts with a semantic class and an instance id per face."""

    def __init__(self):
        self.vertices, self.faces, self.semantic, self.instance, self.thin, self.sub = [], [], [], [], [], []
        self.n = 0

    def add(self, vertices: np.ndarray, faces: np.ndarray, semantic, instance, thin: bool = False, sub=0) -> None:
        """``sub``: per-face sub-object index (a stone, a tuft, a leaf) for per-item colour."""
        faces = np.asarray(faces, np.int64)
        self.vertices.append(np.asarray(vertices, float))
        self.faces.append(faces + self.n)
        nf = len(faces)
        self.semantic.append(np.broadcast_to(np.asarray(semantic, np.int16), (nf,)).copy())
        self.instance.append(np.broadcast_to(np.asarray(instance, np.int32), (nf,)).copy())
        self.thin.append(np.full(nf, thin))
        self.sub.append(np.broadcast_to(np.asarray(sub, np.int64), (nf,)).copy())
        self.n += len(vertices)

    def build(self):
        import trimesh

        v = np.concatenate(self.vertices)
        f = np.concatenate(self.faces)
        mesh = trimesh.Trimesh(v, f, process=False)
        return (
            mesh,
            np.concatenate(self.semantic),
            np.concatenate(self.instance),
            np.concatenate(self.thin),
            np.concatenate(self.sub),
        )


# --------------------------------------------------------------------------------------------
# knobs


def _condition_knobs(condition: str, rng: np.random.Generator) -> dict:
    """Scene parameters for a named condition (random draws within its ranges)."""
    u = rng.uniform
    k = dict(
        area=u(8.0, 13.0),  # m, side of the cropped square
        slope_deg=u(0.0, 14.0),  # mean ground slope
        relief=u(0.15, 0.5),  # m, amplitude of rolling ground
        n_steps=int(rng.integers(0, 3)),  # small terrain steps
        ruts=bool(rng.random() < 0.5),
        hard_soil=u(0.05, 0.25),  # share of hard-packed soil patches
        soil_palette=str(rng.choice(["brown", "red", "sandy", "grey", "dark", "mixed"])),
        moist=u(0.0, 0.25),  # share of dark moist patches
        rock_density=u(8.0, 40.0),  # rocks per 100 m^2 (>= 0.15 m)
        rock_size_exponent=u(0.9, 1.4),  # power law of rock sizes (larger = more small rocks)
        cluster_prob=u(0.2, 0.5),  # chance a rock comes with touching neighbours
        n_outcrops=int(rng.integers(0, 2)),
        pavement=bool(rng.random() < 0.3),
        lithologies=None,  # None: drawn
        lichen=u(0.0, 0.3),
        moss=u(0.0, 0.3),
        dirt=u(0.2, 0.8),
        dust=u(0.0, 0.5) if rng.random() < 0.5 else 0.0,  # soil dust on top faces (dry sites)
        grass=u(40, 160),  # tufts per 100 m^2
        dry_grass=u(0.1, 0.9),
        shrubs=u(0.5, 4.0),  # per 100 m^2
        trees=int(rng.integers(1, 5)),
        logs=int(rng.integers(0, 3)),
        leaf_litter=u(0.0, 0.25),
        gravel_piles=int(rng.integers(0, 3)),
        scree=u(0.0, 0.12),  # share of area under scree
        pebbles=u(10, 40),  # embedded pebbles per m^2
        sun_elevation_deg=u(30, 60),
        sun_azimuth_deg=u(0, 360),
        overcast=0.0,  # 0 clear .. 1 fully overcast
        range_noise=u(0.01, 0.02),  # m, 1-sigma
        drift=u(0.01, 0.04),  # m, translation drift over the run
        drift_yaw_deg=u(0.05, 0.3),
        jitter=u(0.002, 0.006),  # m, per-frame pose noise
        misregistration_deg=u(0.15, 0.5),  # camera-LiDAR rotation error
        time_offset=u(0.0, 0.02),  # s, camera-LiDAR
        mixed_pixels=u(0.2, 0.5),  # chance a beam straddling an edge returns an in-between range
        outliers=u(0.0002, 0.001),  # share of returns that are air points (each keeps its own voxel)
        black_points=u(0.0, 0.004),  # share of points left uncoloured (black)
        rays_per_second=70_000.0,  # simulated returns per second (the real Avia has ~240k)
        speed=u(0.35, 0.6),  # m/s
        lidar=str(rng.choice(["avia", "mid360"], p=[0.7, 0.3])),  # forward rosette or 360 deg head
        lidar_pitch_deg=u(15, 30),  # mount pitched down (avia; mid360: u(15, 30) too)
        body_height=u(0.38, 0.55),  # m, body above the ground
        mount_height=u(0.1, 0.35),  # m, LiDAR above the body (sensor ~0.5-0.9 m up)
        voxel=u(0.03, 0.045),  # m, map downsampling
        voxel_mode=str(rng.choice(["centroid", "first"], p=[0.6, 0.4])),
        max_obs_per_voxel=4,
        max_points=150_000,                # coarser voxels when the map would be larger
        frame="gravity",
    )
    if k["lidar"] == "mid360":
        # most of a 360 deg head's returns are behind or beside the camera, or in the sky
        k.update(lidar_pitch_deg=u(15, 30), rays_per_second=k["rays_per_second"] * 3)
    if condition == "noon":
        k.update(sun_elevation_deg=u(62, 78), overcast=0.0)
    elif condition == "low_sun":
        k.update(sun_elevation_deg=u(7, 18), overcast=0.0)
    elif condition == "overcast":
        k.update(overcast=u(0.85, 1.0))
    elif condition == "grey_soil":
        k.update(
            soil_palette="grey",
            lithologies=[str(rng.choice(["granite", "limestone"]))],
            moist=u(0.1, 0.3),
            lichen=u(0.0, 0.1),
        )
    elif condition == "dense_vegetation":
        k.update(
            grass=u(250, 450),
            shrubs=u(8, 14),
            trees=int(rng.integers(4, 8)),
            logs=int(rng.integers(2, 5)),
            leaf_litter=u(0.2, 0.45),
            moss=u(0.3, 0.6),
            dry_grass=u(0.0, 0.5),
        )
    elif condition == "scree":
        k.update(
            scree=u(0.2, 0.4),
            gravel_piles=int(rng.integers(2, 5)),
            pebbles=u(40, 90),
            n_outcrops=1,
            slope_deg=u(10, 25),
        )
    elif condition == "noisy_drift":
        k.update(
            range_noise=u(0.025, 0.035),
            drift=u(0.06, 0.12),
            drift_yaw_deg=u(0.4, 1.0),
            jitter=u(0.01, 0.02),
            misregistration_deg=u(0.7, 1.2),
            time_offset=u(0.02, 0.05),
            mixed_pixels=u(0.5, 0.8),
            outliers=u(0.0015, 0.004),
        )
    elif condition == "sparse":
        k.update(
            rays_per_second=k["rays_per_second"] * 0.35, voxel=u(0.045, 0.055), speed=u(0.7, 0.9), area=u(12.0, 15.0)
        )
    elif condition == "tilted":
        k.update(frame=str(rng.choice(["body", "lidar"])), slope_deg=u(8, 18))
    elif condition != "default":
        raise ValueError(f"unknown condition {condition!r}; choose from {CONDITIONS + EXTRA_CONDITIONS}")
    return k


# --------------------------------------------------------------------------------------------
# terrain


class _Terrain:
    """Heightfield on a regular grid with masks for hard soil, leaf litter and gravel."""

    def __init__(self, half: float, res: float, k: dict, rng: np.random.Generator):
        self.half, self.res = half, res
        n = int(round(2 * half / res)) + 1
        self.x = np.linspace(-half, half, n)
        X, Y = np.meshgrid(self.x, self.x, indexing="ij")
        self.X, self.Y = X, Y
        xy = np.column_stack([X.ravel(), Y.ravel()])
        self.seed = int(rng.integers(1 << 30))
        s = self.seed
        slope = math.tan(math.radians(k["slope_deg"]))
        a = rng.uniform(0, 2 * np.pi)
        self.downhill = -np.array([math.cos(a), math.sin(a)])
        h = slope * (xy @ np.array([math.cos(a), math.sin(a)]))
        # rolling ground, then metre-scale undulations and soil clods
        h += k["relief"] * fbm(xy, 0.12, s + 1, octaves=3)
        h += 0.05 * fbm(xy, 0.8, s + 2, octaves=2)
        fine = 0.012 * fbm(xy, 4.0, s + 3, octaves=2)
        # small steps (terracettes, erosion risers) along wavy lines: sharp over a few metres, fading
        # into gentle ramps elsewhere (the riser width varies along the line, so the ground stays continuous)
        for j in range(k["n_steps"]):
            b = rng.uniform(0, 2 * np.pi)
            d = xy @ np.array([math.cos(b), math.sin(b)]) - rng.uniform(-half * 0.6, half * 0.6)
            d = d + 0.4 * fbm(xy, 0.3, s + 7 + j, octaves=2)
            sharp = np.clip((fbm(xy, 0.18, s + 20 + j, octaves=2) + 0.1) / 0.2, 0, 1)
            width = np.exp(np.log(rng.uniform(0.05, 0.2)) * sharp + np.log(1.5) * (1 - sharp))
            h += rng.uniform(0.06, 0.25) * 0.5 * (1 + np.tanh(d / width))
        self.hard = (fbm(xy, 0.25, s + 4, octaves=3) > _threshold_for_share(k["hard_soil"])).astype(float)
        if k["ruts"]:
            # a vehicle track: two ruts 1.5 m apart along a gently curving line, hard-packed between
            b = rng.uniform(0, np.pi)
            e = np.array([-math.sin(b), math.cos(b)])
            off = (
                xy @ e
                - rng.uniform(-half * 0.5, half * 0.5)
                + 0.6 * np.sin(xy @ np.array([math.cos(b), math.sin(b)]) * 0.3)
            )
            depth = rng.uniform(0.04, 0.1)
            for c in (-0.75, 0.75):
                h -= depth * np.exp(-0.5 * ((off - c) / 0.12) ** 2)
            self.hard = np.maximum(self.hard, (np.abs(off) < 1.1).astype(float))
        from scipy.ndimage import gaussian_filter

        hard = gaussian_filter(self.hard.reshape(n, n), 1.0).ravel()
        self.hard = hard
        fine = fine * (1 - 0.85 * hard)  # compacted soil is smooth
        self.h = (h + fine).reshape(n, n)
        self.leaf = np.zeros((n, n))
        self.gravel = np.zeros((n, n))

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear height at (x, y), metres."""
        return _bilinear(self.h, self.x, x, y)

    def mask(self, grid: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return _bilinear(grid, self.x, x, y)

    def gradient(self, x: np.ndarray, y: np.ndarray, eps: float = 0.2) -> np.ndarray:
        gx = (self.height(x + eps, y) - self.height(x - eps, y)) / (2 * eps)
        gy = (self.height(x, y + eps) - self.height(x, y - eps)) / (2 * eps)
        return np.column_stack([gx, gy])

    def add_bump(self, cx: float, cy: float, radius: float, height: float, grid: str = "h") -> None:
        r2 = (self.X - cx) ** 2 + (self.Y - cy) ** 2
        g = getattr(self, grid)
        g += height * np.exp(-0.5 * r2 / radius**2)

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        n = len(self.x)
        v = np.column_stack([self.X.ravel(), self.Y.ravel(), self.h.ravel()])
        i = np.arange(n - 1)
        a = (i[:, None] * n + i[None, :]).ravel()
        b, c, d = a + n, a + 1, a + n + 1
        f = np.concatenate([np.column_stack([a, b, c]), np.column_stack([c, b, d])])
        return v, f


def _bilinear(grid: np.ndarray, axis: np.ndarray, x, y) -> np.ndarray:
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    res = axis[1] - axis[0]
    n = len(axis)
    fx = np.clip((x - axis[0]) / res, 0, n - 1.000001)
    fy = np.clip((y - axis[0]) / res, 0, n - 1.000001)
    i, j = fx.astype(int), fy.astype(int)
    tx, ty = fx - i, fy - j
    return (
        (1 - tx) * (1 - ty) * grid[i, j]
        + tx * (1 - ty) * grid[i + 1, j]
        + (1 - tx) * ty * grid[i, j + 1]
        + tx * ty * grid[i + 1, j + 1]
    )


def _threshold_for_share(share: float) -> float:
    """fbm threshold giving roughly ``share`` of the area above it (fbm ~ N(0, 0.25))."""
    from statistics import NormalDist

    share = min(max(share, 1e-4), 1 - 1e-4)
    return float(0.25 * NormalDist().inv_cdf(1 - share))


# --------------------------------------------------------------------------------------------
# rocks


LITHOLOGIES = ("granite", "basalt", "sandstone", "limestone")


def _rock_shape(kind: str, size: float, rng: np.random.Generator, seed: int) -> np.ndarray:
    """Vertices (V, 3) of a rock of longest dimension ~``size`` centred at the origin, on an icosphere."""
    sub = 3 if size < 0.5 else 4
    u, faces = _icosphere(sub)
    if kind == "rounded":
        radii = np.array([1.0, rng.uniform(0.65, 1.0), rng.uniform(0.45, 0.8)])
        r = 1.0 + 0.12 * fbm(u, 1.2, seed, octaves=3) + 0.02 * value_noise(u, 6.0, seed + 9)
        v = u * r[:, None] * radii
    elif kind in ("angular", "slab", "elongated", "ledge"):
        if kind == "angular":
            radii = np.array([1.0, rng.uniform(0.6, 0.95), rng.uniform(0.45, 0.8)])
            n_planes = int(rng.integers(8, 16))
        elif kind == "slab":
            radii = np.array([1.0, rng.uniform(0.55, 0.95), rng.uniform(0.15, 0.3)])
            n_planes = int(rng.integers(7, 12))
        elif kind == "ledge":
            radii = np.array([1.0, rng.uniform(0.5, 0.8), rng.uniform(0.12, 0.25)])
            n_planes = int(rng.integers(8, 14))
        else:
            radii = np.array([1.0, rng.uniform(0.3, 0.5), rng.uniform(0.25, 0.45)])
            n_planes = int(rng.integers(8, 14))
        normals = rng.normal(size=(n_planes, 3))
        normals = np.vstack([normals, [[0, 0, 1], [0, 0, -1], [1, 0, 0], [-1, 0, 0]]])
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        dist = rng.uniform(0.75, 1.0, len(normals))
        # radial distance to the polytope: min over planes of d / (n . u) for planes facing u,
        # in the unit-sphere space, then stretched by the radii (an affine image of a polytope is one)
        dots = u @ normals.T
        with np.errstate(divide="ignore"):
            t = np.where(dots > 1e-6, dist[None, :] / dots, np.inf)
        r = np.minimum(t.min(axis=1), 1.6)
        # slight rounding of edges and surface roughness
        r = r * (1.0 + 0.015 * value_noise(u, 5.0, seed + 3) + 0.006 * value_noise(u, 20.0, seed + 4))
        v = u * r[:, None] * radii
    else:
        raise ValueError(kind)
    ext = v.max(axis=0) - v.min(axis=0)
    v = v * (size / ext.max())
    return v, faces


# --------------------------------------------------------------------------------------------
# scene assembly


@dataclass
class _World:
    mesh: object
    face_semantic: np.ndarray
    face_instance: np.ndarray
    face_thin: np.ndarray
    face_sub: np.ndarray
    vertex_normals: np.ndarray
    terrain: _Terrain
    instances: list
    inst_arrays: dict
    path_xy: np.ndarray
    half_area: float
    soil: dict
    tree_canopies: np.ndarray  # (T, 4): x, y, radius, base height


def _soil_palette(name: str, rng: np.random.Generator) -> np.ndarray:
    palettes = {
        "brown": [(0.30, 0.22, 0.15), (0.36, 0.27, 0.18), (0.26, 0.20, 0.14)],
        "red": [(0.40, 0.22, 0.14), (0.46, 0.27, 0.17), (0.34, 0.20, 0.14)],
        "sandy": [(0.50, 0.42, 0.30), (0.56, 0.47, 0.34), (0.45, 0.38, 0.28)],
        "grey": [(0.36, 0.35, 0.33), (0.42, 0.40, 0.37), (0.31, 0.30, 0.29)],
        "dark": [(0.19, 0.16, 0.13), (0.24, 0.20, 0.16), (0.16, 0.14, 0.12)],
    }
    if name == "mixed":
        keys = rng.choice(list(palettes), size=3, replace=False)
        cols = [palettes[k][int(rng.integers(3))] for k in keys]
    else:
        cols = palettes[name]
    cols = np.array(cols) * rng.uniform(0.9, 1.1, (3, 1)) * rng.uniform(0.95, 1.05, (3, 3))
    return cols


def _build_world(k: dict, rng: np.random.Generator) -> _World:
    half_area = k["area"] / 2
    margin = 3.0
    terrain = _Terrain(half_area + margin, 0.05, k, rng)
    seed = terrain.seed
    parts = _Parts()
    instances = [dict(id=0, **{"class": "terrain"})]

    def new_instance(cls: str, **meta) -> int:
        instances.append(dict(id=len(instances), **{"class": cls}, **meta))
        return len(instances) - 1

    # --- the robot's walk: waypoints inside the site, sometimes a loop (revisits show drift)
    n_wp = int(rng.integers(4, 7))
    a0 = rng.uniform(0, 2 * np.pi)
    if rng.random() < 0.25:  # a small loop (revisits show drift)
        ang = a0 + np.linspace(0, 2 * np.pi * rng.uniform(0.8, 1.1), n_wp)
        rad = rng.uniform(0.1, 0.25, n_wp) * k["area"]
        wp = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    else:  # meander across the site
        t = np.linspace(-0.42, 0.42, n_wp) * k["area"]
        lateral = rng.uniform(-0.3, 0.3, n_wp) * k["area"]
        d = np.array([math.cos(a0), math.sin(a0)])
        e = np.array([-d[1], d[0]])
        wp = t[:, None] * d + lateral[:, None] * e
    path_xy = _catmull_rom(wp, 40)

    def clear_of_path(xy: np.ndarray, r: float) -> bool:
        return bool(np.min(np.linalg.norm(path_xy - xy, axis=1)) > r)

    def random_xy(
        r: float, tries: int = 60, inside: float = 0.85, near_path: float = 0.0, extra=()
    ) -> np.ndarray | None:
        """A free spot: inside the site with probability ``inside`` (else in the margin around it),
        preferring spots within a few metres of the path when ``near_path`` > 0 (metres, e-folding)."""
        in_site = rng.random() < inside
        for _ in range(tries):
            if in_site:
                xy = rng.uniform(-1, 1, 2) * (half_area - 0.2)
            else:
                xy = rng.uniform(-1, 1, 2) * (half_area + margin * 0.7)
                if max(abs(xy[0]), abs(xy[1])) < half_area:
                    continue
            dp = float(np.min(np.linalg.norm(path_xy - xy, axis=1)))
            if near_path > 0 and rng.random() > math.exp(-max(dp - r - 0.5, 0) / near_path):
                continue
            if dp > r + 0.45 and all(np.hypot(*(xy - c[:2])) > r + c[2] for c in extra):
                return xy
        return None

    obstacles: list = []  # (x, y, radius) of trunks and big rocks

    # --- trees (trunks, canopy) and logs
    canopies = []
    for _ in range(k["trees"]):
        rt = rng.uniform(0.09, 0.28)
        xy = random_xy(rt + 0.3, inside=0.5, extra=obstacles)
        if xy is None:
            continue
        iid = new_instance("trunk")
        v, f = _trunk_mesh(xy, rt, rng.uniform(3.5, 6.0), terrain, rng)
        parts.add(v, f, CLASS_ID["trunk"], iid)
        obstacles.append((xy[0], xy[1], rt + 0.2))
        crad = rng.uniform(1.5, 3.0)
        base = rng.uniform(2.5, 3.5) + float(terrain.height(xy[0], xy[1]))
        cid = new_instance("canopy")
        v, f = _leaf_cloud(
            np.array([xy[0], xy[1], base + crad * 0.6]),
            np.array([crad, crad, crad * 0.55]),
            int(rng.integers(5000, 9000)),
            0.10,
            rng,
            shell=0.6,
        )
        parts.add(v, f, CLASS_ID["canopy"], cid, thin=True, sub=np.arange(len(f)))
        canopies.append((xy[0], xy[1], crad, base))
        terrain.add_bump(xy[0], xy[1], crad * 0.7, 1.0 * k["leaf_litter"] * 3 + 0.3, grid="leaf")
    for _ in range(k["logs"]):
        r = rng.uniform(0.08, 0.25)
        length = rng.uniform(1.2, 4.0)
        xy = random_xy(length / 2, extra=obstacles)
        if xy is None:
            continue
        iid = new_instance("log", weathered=bool(rng.random() < 0.5))
        v, f = _log_mesh(xy, r, length, rng.uniform(0, np.pi), terrain, rng)
        parts.add(v, f, CLASS_ID["log"], iid)

    # outcrops: stepped bedrock ledges pushed into the slope, and flat pavements
    outcrops = []
    for _ in range(k["n_outcrops"]):
        w = rng.uniform(2.0, 4.5)
        xy = random_xy(w * 0.35, inside=1.0, near_path=3.0, extra=obstacles)
        if xy is not None:
            outcrops.append((str(rng.choice(["ledge", "face"])), xy, w))
            obstacles.append((xy[0], xy[1], w * 0.5))
    if k["pavement"]:
        w = rng.uniform(1.5, 3.5)
        xy = random_xy(w * 0.3, inside=1.0, near_path=3.0, extra=obstacles)
        if xy is not None:
            outcrops.append(("pavement", xy, w))
            obstacles.append((xy[0], xy[1], w * 0.4))

    # --- rocks
    lith = k["lithologies"] or list(rng.choice(LITHOLOGIES, size=int(rng.integers(1, 3)), replace=False))
    k["lithologies"] = [str(x) for x in lith]
    area = (2 * half_area + 2 * margin * 0.6) ** 2
    n_rocks = int(rng.poisson(k["rock_density"] * area / 100.0))
    # sizes: truncated power law, many small and few large, plus a few sampling targets near the path
    ex = k["rock_size_exponent"]
    sizes = ROCK_MIN_SIZE * (1 - rng.random(n_rocks) * (1 - (2.0 / ROCK_MIN_SIZE) ** -ex)) ** (-1 / ex)
    n_target = int(rng.integers(2, 7))
    sizes = np.concatenate([rng.uniform(0.6, 2.0, n_target), sizes])
    kinds = rng.choice(["rounded", "angular", "slab", "elongated"], size=len(sizes), p=[0.3, 0.4, 0.15, 0.15])
    rock_records = []
    group = 0
    for j, (size, kind) in enumerate(zip(sizes, kinds)):
        xy = random_xy(
            size * 0.5, inside=1.0 if j < n_target else 0.85, near_path=1.5 if j < n_target else 5.0, extra=obstacles
        )
        if xy is None:
            continue
        group += 1
        members = [(xy, size, kind)]
        if rng.random() < k["cluster_prob"]:
            for _ in range(int(rng.integers(1, 4))):
                s2 = float(np.clip(size * rng.uniform(0.4, 1.0), ROCK_MIN_SIZE * 1.05, 2.0))
                ang = rng.uniform(0, 2 * np.pi)
                d = 0.5 * (size + s2) * rng.uniform(0.55, 0.8)
                xy2 = members[0][0] + d * np.array([math.cos(ang), math.sin(ang)])
                if clear_of_path(xy2, s2 * 0.5 + 0.3):
                    members.append((xy2, s2, str(rng.choice(["rounded", "angular", "slab"]))))
        for mxy, msize, mkind in members:
            rock_records.append((mxy, float(msize), str(mkind), group))
        obstacles.append((xy[0], xy[1], size * 0.5 + 0.1))
    # soil berms around buried rocks first, then place meshes on the final ground
    placed = []
    for xy, size, kind, grp in rock_records:
        seed_r = int(rng.integers(1 << 30))
        v, f = _rock_shape(kind, size, rng, seed_r)
        tilt = {"slab": 0.25, "rounded": 0.4, "angular": 0.5, "elongated": 0.3}[kind]
        R = _random_rotation(rng, tilt)
        v = v @ R.T
        burial = {"rounded": (0.05, 0.35), "angular": (0.05, 0.4), "slab": (0.25, 0.6), "elongated": (0.1, 0.45)}[kind]
        b = rng.uniform(*burial)
        height = v[:, 2].max() - v[:, 2].min()
        foot = 0.5 * np.ptp(v[:, :2], axis=0).mean()
        terrain.add_bump(xy[0], xy[1], foot * 0.9, rng.uniform(0.02, 0.12) * height)
        placed.append((xy, size, kind, grp, v, f, R, b, height, seed_r))
    uphill = {}
    for j, (kind, xy, w) in enumerate(outcrops):
        g = terrain.gradient(np.array([xy[0]]), np.array([xy[1]]))[0]
        up = g / np.linalg.norm(g) if np.linalg.norm(g) > 0.02 else rng.normal(size=2)
        uphill[j] = up / np.linalg.norm(up)
        if kind == "pavement":
            terrain.add_bump(xy[0], xy[1], w * 0.3, -0.05)
        elif kind == "face":
            # a rock face: the hillside rises behind a big block, burying its back
            c = xy + uphill[j] * 0.45 * w
            terrain.add_bump(c[0], c[1], 0.3 * w, float(rng.uniform(0.5, 0.8) * 0.45 * w))
    mesh_rocks = []
    for xy, size, kind, grp, v, f, R, b, height, seed_r in placed:
        ground = terrain.height(xy[0] + v[:, 0], xy[1] + v[:, 1])
        # sink until the buried share of the height is b (measured at the footprint's mean ground)
        z0 = np.median(ground) - v[:, 2].min() - b * height
        vv = v + np.array([xy[0], xy[1], z0])
        iid = new_instance(
            "boulder",
            kind=kind,
            size=round(size, 3),
            burial=round(float(b), 2),
            group=grp,
            lithology=str(rng.choice(lith)),
            center=[float(xy[0]), float(xy[1]), float(z0)],
            seed=seed_r,
        )
        instances[iid]["R"] = R
        parts.add(vv, f, CLASS_ID["boulder"], iid)
        mesh_rocks.append((xy, size))
    for j, (kind, xy, w) in enumerate(outcrops):
        seed_r = int(rng.integers(1 << 30))
        litho = str(rng.choice(lith))
        iid = new_instance(
            "outcrop",
            kind=kind,
            size=round(w, 3),
            burial=0.0,
            group=-1,
            lithology=litho,
            center=[float(xy[0]), float(xy[1]), float(terrain.height(xy[0], xy[1]))],
            seed=seed_r,
        )
        up = uphill[j]
        yaw = math.atan2(up[1], up[0])
        if kind == "ledge":
            n_layers = int(rng.integers(2, 5))
            thick = rng.uniform(0.25, 0.5)
            for jl in range(n_layers):
                v, f = _rock_shape("ledge", w * (1 - 0.18 * jl), rng, seed_r + jl)
                v[:, 2] *= thick / max(np.ptp(v[:, 2]), 1e-6)
                v = v @ (_rot_z(yaw + math.pi / 2) @ _rot_x(rng.uniform(-0.06, 0.06))).T
                c = np.array([xy[0], xy[1], 0.0]) + np.append(up * (0.35 * w * jl / n_layers), 0)
                gz = float(terrain.height(c[0], c[1]))
                c[2] = gz - thick * 0.45 + jl * thick * 0.9
                parts.add(v + c, f, CLASS_ID["outcrop"], iid)
            instances[iid]["burial"] = 0.45
        elif kind == "face":  # a big faceted block whose downhill face is exposed
            v, f = _rock_shape("angular", w, rng, seed_r)
            v[:, 1] *= 0.9 * rng.uniform(0.45, 0.7) * w / max(np.ptp(v[:, 1]), 1e-6)
            v[:, 2] *= rng.uniform(0.4, 0.6) * w / max(np.ptp(v[:, 2]), 1e-6)
            v = v @ _rot_z(yaw + math.pi / 2).T  # long axis across the slope
            ground = terrain.height(xy[0] + v[:, 0], xy[1] + v[:, 1])
            z0 = float(np.percentile(ground, 20)) - v[:, 2].min() - 0.2 * np.ptp(v[:, 2])
            parts.add(v + np.array([xy[0], xy[1], z0]), f, CLASS_ID["outcrop"], iid)
            instances[iid]["burial"] = 0.5
        else:  # pavement: a big flat slab nearly flush with the ground
            v, f = _rock_shape("slab", w, rng, seed_r)
            v = v @ _rot_z(yaw).T
            ground = terrain.height(xy[0] + v[:, 0], xy[1] + v[:, 1])
            z0 = np.median(ground) - v[:, 2].max() + rng.uniform(0.03, 0.08)
            parts.add(v + np.array([xy[0], xy[1], z0]), f, CLASS_ID["outcrop"], iid)
            instances[iid]["burial"] = 0.85
        instances[iid]["R"] = np.eye(3)
        obstacles.append((xy[0], xy[1], w * 0.5))

    # --- gravel piles and scree: a ground region (class gravel) covered with stones < ROCK_MIN_SIZE
    stones = []  # (x, y, size, on-ground embed share)
    for _ in range(k["gravel_piles"]):
        r = rng.uniform(0.6, 1.6)
        xy = random_xy(r * 0.6)
        if xy is None:
            continue
        terrain.add_bump(xy[0], xy[1], r * 0.5, rng.uniform(0.15, 0.45))
        terrain.add_bump(xy[0], xy[1], r * 0.6, 1.0, grid="gravel")
        n = int(r * r * rng.uniform(250, 450))
        rr = r * np.sqrt(rng.random(n)) * 1.2
        th = rng.uniform(0, 2 * np.pi, n)
        s = np.clip(rng.lognormal(math.log(0.035), 0.45, n), 0.012, 0.10)
        stones.append(np.column_stack([xy[0] + rr * np.cos(th), xy[1] + rr * np.sin(th), s, np.full(n, 0.35)]))
    if k["scree"] > 0:
        # scree lobes downhill of outcrops or on the slope
        n_lobes = max(1, int(round(k["scree"] * area / 12.0)))
        for j in range(n_lobes):
            if outcrops and j < len(outcrops):
                c = outcrops[j][1] + terrain.downhill * outcrops[j][2] * 0.5
            else:
                c = rng.uniform(-1, 1, 2) * half_area * 0.8
            L = math.sqrt(k["scree"] * area / n_lobes) * rng.uniform(0.8, 1.3)
            along = terrain.downhill
            across = np.array([-along[1], along[0]])
            n = int(L * L * 0.7 * rng.uniform(90, 160))
            a_ = rng.uniform(-0.5, 0.5, n) * L * 1.3
            b_ = rng.uniform(-0.5, 0.5, n) * L * 0.7 * (1.0 - 0.5 * np.abs(a_) / L)
            xy = c + a_[:, None] * along + b_[:, None] * across
            keep = np.array([clear_of_path(p, 0.25) for p in xy[:: max(1, n // 400)]])
            if not keep.all():
                d = np.min(np.linalg.norm(xy[:, None, :] - path_xy[None, ::4, :], axis=2), axis=1)
                xy = xy[d > 0.3]
            s = np.clip(rng.lognormal(math.log(0.06), 0.5, len(xy)), 0.02, ROCK_MIN_SIZE * 0.95)
            stones.append(np.column_stack([xy, s, np.full(len(xy), 0.25)]))
            for p in xy[:: max(1, len(xy) // 60)]:
                terrain.add_bump(p[0], p[1], L * 0.12, 1.0 / 8, grid="gravel")
    # embedded pebbles everywhere (few in hard-packed patches)
    n = int(k["pebbles"] * (2 * half_area + 2) ** 2)
    xy = rng.uniform(-half_area - 1, half_area + 1, (n, 2))
    hard = terrain.mask(terrain.hard.reshape(terrain.h.shape), xy[:, 0], xy[:, 1])
    xy = xy[rng.random(n) > 0.8 * hard]
    s = np.clip(rng.lognormal(math.log(0.025), 0.5, len(xy)), 0.01, 0.09)
    stones.append(np.column_stack([xy, s, np.full(len(xy), 0.5)]))
    terrain.gravel = np.clip(terrain.gravel, 0, 1)
    terrain.leaf = np.clip(terrain.leaf + 0.0, 0, None)
    leaf_noise = fbm(np.column_stack([terrain.X.ravel(), terrain.Y.ravel()]), 0.4, seed + 50, octaves=3).reshape(
        terrain.h.shape
    )
    terrain.leaf = ((terrain.leaf * 0.5 + leaf_noise) > _threshold_for_share(max(k["leaf_litter"], 1e-3))).astype(float)
    if k["leaf_litter"] < 0.01:
        terrain.leaf[:] = 0.0
    # leaf litter and gravel regions are a little rough
    terrain.h += (
        0.01
        * terrain.leaf
        * value_noise(np.column_stack([terrain.X.ravel(), terrain.Y.ravel()]), 12.0, seed + 60).reshape(terrain.h.shape)
    )

    stones = np.concatenate(stones) if stones else np.zeros((0, 4))
    gid = new_instance("gravel")
    if len(stones):
        v, f = _stone_meshes(stones, terrain, rng)
        parts.add(v, f, CLASS_ID["gravel"], gid, sub=np.repeat(np.arange(len(stones)), 20))

    # --- vegetation: grass tufts in clumps, shrubs
    n_tufts = int(rng.poisson(k["grass"] * area / 100.0))
    cand = rng.uniform(-half_area - margin * 0.6, half_area + margin * 0.6, (n_tufts * 3, 2))
    clump = fbm(cand, 0.35, seed + 70, octaves=2)
    hard_c = terrain.mask(terrain.hard.reshape(terrain.h.shape), cand[:, 0], cand[:, 1])
    w = np.exp(3.0 * clump) * (1 - 0.9 * hard_c)
    # grass also grows at rock feet
    sel = rng.choice(len(cand), size=min(n_tufts, len(cand)), replace=False, p=w / w.sum())
    tufts = cand[sel]
    if len(tufts):
        d = np.min(np.linalg.norm(tufts[:, None, :] - path_xy[None, ::4, :], axis=2), axis=1)
        tufts = tufts[d > 0.2]
        v, f, owner = _grass_tufts(tufts, terrain, rng)
        gid2 = new_instance("grass")
        parts.add(v, f, CLASS_ID["grass"], gid2, thin=True, sub=owner)
    n_shrubs = int(rng.poisson(k["shrubs"] * area / 100.0))
    for _ in range(n_shrubs):
        r = rng.uniform(0.25, 0.8)
        xy = random_xy(r, extra=obstacles)
        if xy is None:
            continue
        hgt = rng.uniform(0.3, 1.3)
        sid = new_instance("shrub", dry=float(rng.uniform(0, 0.4)))
        z = float(terrain.height(xy[0], xy[1]))
        v, f = _leaf_cloud(
            np.array([xy[0], xy[1], z + hgt * 0.55]),
            np.array([r, r * rng.uniform(0.7, 1.0), hgt * 0.55]),
            int(2200 * r * hgt / 0.3 + 600),
            rng.uniform(0.035, 0.06),
            rng,
            shell=0.55,
        )
        parts.add(v, f, CLASS_ID["shrub"], sid, thin=True, sub=np.arange(len(f)))

    # terrain last (its heights include every bump)
    v, f = terrain.mesh()
    parts.add(v, f, TERRAIN, 0)
    mesh, fsem, finst, fthin, fsub = parts.build()
    vn = np.asarray(mesh.vertex_normals, float)

    # per-instance arrays for colouring
    n_inst = len(instances)
    inst_lith = np.full(n_inst, -1)
    inst_R = np.tile(np.eye(3), (n_inst, 1, 1))
    inst_c = np.zeros((n_inst, 3))
    inst_seed = np.zeros(n_inst, np.int64)
    inst_tint = rng.uniform(0.85, 1.15, (n_inst, 3)) ** 0.5 * rng.uniform(0.8, 1.2, (n_inst, 1))
    for inst in instances:
        if "lithology" in inst:
            inst_lith[inst["id"]] = LITHOLOGIES.index(inst["lithology"])
            inst_R[inst["id"]] = inst.pop("R")
            inst_c[inst["id"]] = inst["center"]
            inst_seed[inst["id"]] = inst["seed"]
    soil = dict(
        palette=_soil_palette(k["soil_palette"], rng),
        seed=seed,
        moss_az=math.radians(k["sun_azimuth_deg"]) + math.pi + rng.uniform(-1.0, 1.0),
    )
    return _World(
        mesh,
        fsem,
        finst,
        fthin,
        fsub,
        vn,
        terrain,
        instances,
        dict(
            lith=inst_lith,
            R=inst_R,
            c=inst_c,
            seed=inst_seed,
            tint=inst_tint,
            weathered=np.array([bool(i.get("weathered", False)) for i in instances]),
            dry=np.array([float(i.get("dry", 0.0)) for i in instances]),
            sandstone_red=rng.random(n_inst) < 0.4,
        ),
        path_xy,
        half_area,
        soil,
        np.array(canopies).reshape(-1, 4),
    )


def _catmull_rom(p: np.ndarray, per_segment: int) -> np.ndarray:
    p = np.vstack([2 * p[0] - p[1], p, 2 * p[-1] - p[-2]])
    out = []
    t = np.linspace(0, 1, per_segment, endpoint=False)[:, None]
    for i in range(1, len(p) - 2):
        p0, p1, p2, p3 = p[i - 1], p[i], p[i + 1], p[i + 2]
        out.append(
            0.5
            * ((2 * p1) + (-p0 + p2) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t**2 + (-p0 + 3 * p1 - 3 * p2 + p3) * t**3)
        )
    out.append(p[-2][None])
    return np.vstack(out)


def _cylinder(radius_fn, length: float, n_seg: int, n_ring: int):
    """Vertices in a local frame (axis z from 0 to length) and faces of a tube with radius_fn(theta, z)."""
    th = np.linspace(0, 2 * np.pi, n_seg, endpoint=False)
    z = np.linspace(0, length, n_ring)
    T, Z = np.meshgrid(th, z, indexing="ij")
    R = radius_fn(T, Z)
    v = np.column_stack([(R * np.cos(T)).ravel(), (R * np.sin(T)).ravel(), Z.ravel()])
    i = np.arange(n_seg)[:, None]
    j = np.arange(n_ring - 1)[None, :]
    a = (i * n_ring + j).ravel()
    b = (((i + 1) % n_seg) * n_ring + j).ravel()
    f = np.concatenate([np.column_stack([a, b, a + 1]), np.column_stack([a + 1, b, b + 1])])
    # caps
    c0, c1 = len(v), len(v) + 1
    v = np.vstack([v, [0, 0, 0], [0, 0, length]])
    ii = np.arange(n_seg)
    f = np.concatenate(
        [
            f,
            np.column_stack([np.full(n_seg, c0), ((ii + 1) % n_seg) * n_ring, ii * n_ring]),
            np.column_stack([np.full(n_seg, c1), ii * n_ring + n_ring - 1, ((ii + 1) % n_seg) * n_ring + n_ring - 1]),
        ]
    )
    return v, f


def _trunk_mesh(xy, radius, height, terrain, rng):
    seed = int(rng.integers(1 << 30))

    def rad(T, Z):
        flare = 1.0 + 0.6 * np.exp(-Z / 0.25) * (1 + 0.3 * np.cos(4 * T + seed % 7))
        bark = 1.0 + 0.04 * value_noise(
            np.column_stack([np.cos(T).ravel() * 3, np.sin(T).ravel() * 3, Z.ravel() * 0.5]), 3.0, seed
        ).reshape(T.shape)
        return radius * flare * bark * (1 - 0.04 * Z / height)

    v, f = _cylinder(rad, height, 28, 48)
    lean = _rot_z(rng.uniform(0, 2 * np.pi)) @ _rot_x(rng.uniform(0, 0.08))
    z0 = float(terrain.height(xy[0], xy[1])) - 0.15
    return v @ lean.T + np.array([xy[0], xy[1], z0]), f


def _log_mesh(xy, radius, length, yaw, terrain, rng):
    seed = int(rng.integers(1 << 30))

    def rad(T, Z):
        return radius * (
            1
            + 0.05
            * value_noise(
                np.column_stack([np.cos(T).ravel() * 3, np.sin(T).ravel() * 3, Z.ravel()]), 2.0, seed
            ).reshape(T.shape)
        )

    v, f = _cylinder(rad, length, 24, max(8, int(length / 0.05)))
    v = v - np.array([0, 0, length / 2])
    R = _rot_z(yaw) @ _rot_y(np.pi / 2)
    v = v @ R.T
    ground = terrain.height(xy[0] + v[:, 0], xy[1] + v[:, 1])
    z0 = float(np.median(ground)) + radius * rng.uniform(0.5, 0.85)
    return v + np.array([xy[0], xy[1], z0]), f


def _leaf_cloud(center, radii, n, leaf, rng, shell=0.5):
    """Random small triangles filling an ellipsoid, denser near its surface (shrubs, canopy)."""
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = np.where(rng.random(n) < shell, rng.uniform(0.8, 1.0, n), rng.random(n) ** (1 / 3))
    c = center + d * r[:, None] * radii
    R = _rotvec(rng.normal(size=(n, 3)) * 2.0)
    s = leaf * rng.uniform(0.6, 1.4, n)
    local = np.array([[0.0, 0.0, 0.0], [1.0, 0.25, 0.0], [0.6, -0.45, 0.0]])
    v = c[:, None, :] + s[:, None, None] * np.einsum("nij,kj->nki", R, local)
    f = np.arange(3 * n).reshape(n, 3)
    return v.reshape(-1, 3), f


def _grass_tufts(xy, terrain, rng):
    """Tufts of tapered, bent blades: 5 vertices and 3 triangles per blade."""
    n_t = len(xy)
    blades = rng.integers(6, 16, n_t)
    owner = np.repeat(np.arange(n_t), blades)
    nb = len(owner)
    height = np.repeat(rng.uniform(0.08, 0.4, n_t), blades) * rng.uniform(0.6, 1.1, nb)
    ang = rng.uniform(0, 2 * np.pi, nb)
    lean = rng.uniform(0.1, 0.7, nb)
    base = xy[owner] + 0.03 * rng.normal(size=(nb, 2))
    z = terrain.height(base[:, 0], base[:, 1]) - 0.01
    out = np.column_stack([np.cos(ang), np.sin(ang), np.zeros(nb)])
    side = np.column_stack([-np.sin(ang), np.cos(ang), np.zeros(nb)])
    w = rng.uniform(0.004, 0.01, nb)[:, None]
    b0 = np.column_stack([base, z])
    mid = b0 + height[:, None] * (0.5 * np.array([0, 0, 1.0]) + 0.25 * lean[:, None] * out)
    tip = b0 + height[:, None] * (0.8 * np.array([0, 0, 1.0]) + 0.9 * lean[:, None] * out) * np.array([1, 1, 1.0])
    v = np.stack([b0 - w * side, b0 + w * side, mid - 0.7 * w * side, mid + 0.7 * w * side, tip], axis=1)
    f_local = np.array([[0, 1, 2], [2, 1, 3], [2, 3, 4]])
    f = (np.arange(nb)[:, None, None] * 5 + f_local[None]).reshape(-1, 3)
    return v.reshape(-1, 3), f, np.repeat(owner, 3)


def _stone_meshes(stones, terrain, rng):
    """Irregular 12-vertex stones (size = longest dimension) partly embedded in the ground."""
    u, faces = _icosphere(0)
    n = len(stones)
    radii = (
        np.column_stack([np.ones(n), rng.uniform(0.55, 0.95, n), rng.uniform(0.35, 0.75, n)])
        * (stones[:, 2] / 2)[:, None]
    )
    jitter = rng.uniform(0.8, 1.15, (n, len(u)))
    R = _rotvec(np.column_stack([rng.normal(0, 0.3, (n, 2)), rng.uniform(-np.pi, np.pi, n)]))
    local = u[None] * jitter[..., None] * radii[:, None, :]
    v = np.einsum("nij,nkj->nki", R, local)
    z = terrain.height(stones[:, 0], stones[:, 1])
    zc = z + radii[:, 2] * (1 - 2 * stones[:, 3])  # embed: 0 = resting on top, 0.5 = half buried
    v = v + np.column_stack([stones[:, :2], zc])[:, None, :]
    f = (np.arange(n)[:, None, None] * len(u) + faces[None]).reshape(-1, 3)
    return v.reshape(-1, 3), f


# --------------------------------------------------------------------------------------------
# the robot's walk and the sensor rig


@dataclass
class _Rig:
    t: np.ndarray  # (F,) s, frame times (10 Hz)
    R_lidar: np.ndarray  # (F, 3, 3) world <- lidar
    p_lidar: np.ndarray  # (F, 3)
    R_body: np.ndarray  # (F, 3, 3) world <- body
    p_body: np.ndarray  # (F, 3)
    R_cam: np.ndarray  # (F, 3, 3) world <- camera (x forward, y left, z up like the LiDAR)
    p_cam: np.ndarray
    R_cam_col: np.ndarray  # (F, 3, 3) the camera pose the colouring believes (time offset + calibration error)
    p_cam_col: np.ndarray


def _walk(world: _World, k: dict, rng: np.random.Generator) -> _Rig:
    """A quadruped walking the path at ``speed`` with gait sway, pauses to look at rocks, LiDAR pitched down."""
    path = world.path_xy
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s_path = np.concatenate([[0], np.cumsum(seg)])
    length = s_path[-1]
    v = k["speed"]
    # pauses: 1-2 stops of 3-6 s, where the robot stands and turns slowly
    n_stop = int(rng.integers(1, 3))
    stop_s = np.sort(rng.uniform(0.2, 0.8, n_stop)) * length
    stop_d = rng.uniform(3.0, 6.0, n_stop)
    dt = 0.1
    t_walk = length / v
    T = t_walk + stop_d.sum()
    t = np.arange(0.0, T, dt)
    s = np.empty_like(t)
    yaw_extra = np.zeros_like(t)
    # s(t): walk, stand, walk ...
    s_knots, t_knots = [0.0], [0.0]
    for ss, dd in zip(stop_s, stop_d):
        t_knots.append(t_knots[-1] + (ss - s_knots[-1]) / v)
        s_knots.append(ss)
        t_knots.append(t_knots[-1] + dd)
        s_knots.append(ss)
        mask = (t >= t_knots[-2]) & (t < t_knots[-1])
        phase = (t[mask] - t_knots[-2]) / dd
        yaw_extra[mask] = rng.uniform(0.3, 0.6) * np.sin(2 * np.pi * phase) * rng.choice([-1, 1])
    t_knots.append(t_knots[-1] + (length - s_knots[-1]) / v)
    s_knots.append(length)
    s = np.interp(t, t_knots, s_knots)
    s = np.convolve(np.pad(s, 5, mode="edge"), np.ones(11) / 11, mode="valid")  # smooth starts and stops
    xy = np.column_stack([np.interp(s, s_path, path[:, 0]), np.interp(s, s_path, path[:, 1])])
    ahead = np.column_stack([np.interp(s + 0.3, s_path, path[:, 0]), np.interp(s + 0.3, s_path, path[:, 1])])
    behind = np.column_stack([np.interp(s - 0.3, s_path, path[:, 0]), np.interp(s - 0.3, s_path, path[:, 1])])
    tan = ahead - behind
    yaw = np.unwrap(np.arctan2(tan[:, 1], tan[:, 0]))
    yaw += yaw_extra + rng.uniform(0.1, 0.3) * np.sin(2 * np.pi * t / rng.uniform(6, 12) + rng.uniform(0, 6))
    F = len(t)
    gait = 2.0 * np.pi * rng.uniform(1.6, 2.4) * t
    walking = np.gradient(s, dt) > 0.05
    # ground under the body (mean over the footprint), its slope along and across the heading
    fwd = np.column_stack([np.cos(yaw), np.sin(yaw)])
    lef = np.column_stack([-np.sin(yaw), np.cos(yaw)])
    h_f = world.terrain.height(*(xy + 0.3 * fwd).T)
    h_b = world.terrain.height(*(xy - 0.3 * fwd).T)
    h_l = world.terrain.height(*(xy + 0.18 * lef).T)
    h_r = world.terrain.height(*(xy - 0.18 * lef).T)
    pitch = (
        -np.arctan2(h_f - h_b, 0.6) + walking * np.radians(1.2) * np.sin(gait) + np.radians(0.4) * rng.normal(size=F)
    )
    roll = (
        np.arctan2(h_l - h_r, 0.36)
        + walking * np.radians(1.8) * np.sin(gait / 2 + 0.5)
        + np.radians(0.4) * rng.normal(size=F)
    )
    z = 0.25 * (h_f + h_b + h_l + h_r) + k["body_height"] + walking * 0.012 * np.sin(gait)
    R_body = np.stack([_rot_z(a) @ _rot_y(b) @ _rot_x(c) for a, b, c in zip(yaw, pitch, roll)])
    p_body = np.column_stack([xy, z])
    R_bl = _rot_y(math.radians(k["lidar_pitch_deg"]))
    t_bl = np.array([0.28, 0.0, k["mount_height"]])
    R_lidar = R_body @ R_bl
    p_lidar = p_body + R_body @ t_bl
    t_lc = np.array([0.02, 0.0, -0.07])  # camera below the LiDAR
    R_cam = R_lidar
    p_cam = p_lidar + R_lidar @ t_lc
    # what the colouring step believes: the camera pose at t + time_offset, with a calibration error
    dto = k["time_offset"]
    idx = np.clip(np.arange(F) + dto / dt, 0, F - 1)
    i0 = np.floor(idx).astype(int)
    i1 = np.minimum(i0 + 1, F - 1)
    w = (idx - i0)[:, None]
    p_col = p_cam[i0] * (1 - w) + p_cam[i1] * w
    rel = np.einsum("fji,fjk->fik", R_cam[i0], R_cam[i1])  # R0^T R1
    ang = np.column_stack([rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0], rel[:, 1, 0] - rel[:, 0, 1]]) * 0.5
    R_col = R_cam[i0] @ _rotvec(ang * w)
    mis = rng.normal(size=3)
    mis *= math.radians(k["misregistration_deg"]) / np.linalg.norm(mis)
    R_col = R_col @ _rotvec(mis[None])[0]
    p_col = p_col + R_cam @ (rng.normal(0, 0.008, 3))
    return _Rig(t, R_lidar, p_lidar, R_body, p_body, R_cam, p_cam, R_col, p_col)


def _rosette(t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Livox-Avia-like non-repetitive rosette: unit directions (N, 3) in the LiDAR frame (x forward)."""
    w1, w2 = 2 * np.pi * 61.3, -2 * np.pi * 43.7  # incommensurate prism rates
    a = np.radians(17.6)
    ch = rng.integers(0, 6, len(t))  # 6 emitters, slightly offset
    off = np.radians(np.array([[-1.2, 0.0], [-0.7, 0.3], [-0.2, -0.3], [0.2, 0.3], [0.7, -0.3], [1.2, 0.0]]))[ch]
    ph = 0.37 * ch
    ax = a * np.cos(w1 * t + ph) + a * np.cos(w2 * t) + off[:, 0]
    ay = a * np.sin(w1 * t + ph) + a * np.sin(w2 * t) + off[:, 1]
    th = np.hypot(ax, ay)
    d = np.column_stack([np.cos(th), np.sin(th) * ax / np.maximum(th, 1e-12), np.sin(th) * ay / np.maximum(th, 1e-12)])
    return d


def _mid360(t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Livox-Mid-360-like pattern: 360 deg azimuth, elevation -7..52 deg, non-repetitive, denser low."""
    az = 2 * np.pi * (t * 10.0 + 0.1 * np.sin(2 * np.pi * 3.3 * t)) + rng.uniform(0, 2 * np.pi, len(t)) * 0.02
    az = az + rng.integers(0, 4, len(t)) * (np.pi / 2)
    u = (np.sin(2 * np.pi * 37.1 * t + 3 * np.sin(2 * np.pi * 0.71 * t)) + 1) / 2
    el = np.radians(-7.0 + 59.0 * u**1.3)
    return np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


class _Caster:
    """First-hit ray casting with hit distance, via embree."""

    def __init__(self, mesh):
        from trimesh.ray.ray_pyembree import RayMeshIntersector

        self.mesh = mesh
        self.ray = RayMeshIntersector(mesh)
        tri = np.asarray(mesh.triangles, float)
        self.v0 = tri[:, 0]
        self.fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        self.fn /= np.maximum(np.linalg.norm(self.fn, axis=1, keepdims=True), 1e-15)
        self.tri = tri

    def first(self, o: np.ndarray, d: np.ndarray, chunk: int = 400_000) -> tuple[np.ndarray, np.ndarray]:
        """Triangle index (-1: miss) and distance along unit ``d`` of every ray."""
        tri = np.empty(len(o), np.int64)
        for a in range(0, len(o), chunk):
            tri[a : a + chunk] = self.ray.intersects_first(o[a : a + chunk], d[a : a + chunk])
        dist = np.full(len(o), np.inf)
        hit = tri >= 0
        n = self.fn[tri[hit]]
        dist[hit] = np.einsum("ij,ij->i", n, self.v0[tri[hit]] - o[hit]) / np.einsum("ij,ij->i", n, d[hit])
        return tri, dist

    def shading_normal(self, tri: np.ndarray, p: np.ndarray, vn: np.ndarray, thin: np.ndarray) -> np.ndarray:
        from trimesh.triangles import points_to_barycentric

        bary = points_to_barycentric(self.tri[tri], p)
        bary = np.clip(bary, 0, 1)
        n = np.einsum("ik,ikj->ij", bary, vn[self.mesh.faces[tri]])
        n = np.where(thin[tri][:, None], self.fn[tri], n)
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


# --------------------------------------------------------------------------------------------
# colour


def _soil_albedo(world: _World, p: np.ndarray, k: dict) -> np.ndarray:
    s = world.soil["seed"]
    pal = world.soil["palette"]
    xy = p[:, :2]
    w1 = np.clip(0.5 + 0.9 * fbm(xy, 0.15, s + 80, 3), 0, 1)[:, None]
    w2 = np.clip(0.5 + 0.9 * fbm(xy, 0.5, s + 81, 2), 0, 1)[:, None]
    base = (pal[0] * (1 - w1) + pal[1] * w1) * (1 - 0.6 * w2) + pal[2] * 0.6 * w2
    tex = 1 + 0.12 * fbm(p, 6.0, s + 82, 2) + 0.10 * (cell_random(p, 0.025, s + 83) - 0.5)
    base = base * tex[:, None]
    if k["moist"] > 0:
        wet = np.clip((fbm(xy, 0.35, s + 84, 3) - _threshold_for_share(k["moist"])) / 0.05, 0, 1)[:, None]
        base = base * (1 - 0.45 * wet) * (1 + 0.1 * wet * (base / base.mean(axis=1, keepdims=True) - 1))
    return base


def _stone_palette(lith: str) -> np.ndarray:
    return {
        "granite": (0.40, 0.37, 0.35),
        "basalt": (0.11, 0.11, 0.115),
        "sandstone": (0.55, 0.44, 0.31),
        "limestone": (0.56, 0.55, 0.51),
    }[lith]


def _albedo(world: _World, p, n, sem, inst, sub, k: dict) -> np.ndarray:
    """Linear reflectance (N, 3) of surface points by class, instance and position."""
    out = np.zeros((len(p), 3))
    s = world.soil["seed"]
    ia = world.inst_arrays
    lith_cols = np.array([_stone_palette(x) for x in k["lithologies"]])

    m = np.isin(sem, [CLASS_ID[c] for c in ("soil", "hard_soil", "leaf_litter")]) | (
        (sem == CLASS_ID["gravel"]) & (inst == 0)
    )
    if m.any():
        q = p[m]
        c = _soil_albedo(world, q, k)
        sm = sem[m]
        hard = sm == CLASS_ID["hard_soil"]
        c[hard] = (c[hard] * 1.15 + 0.03) * 0.8 + 0.2 * c[hard].mean(axis=1, keepdims=True)
        leaf = sm == CLASS_ID["leaf_litter"]
        if leaf.any():
            leaves = np.array(
                [(0.30, 0.18, 0.09), (0.45, 0.26, 0.10), (0.48, 0.40, 0.18), (0.13, 0.10, 0.07), (0.22, 0.16, 0.08)]
            )
            pick = (cell_random(q[leaf], 0.045, s + 90) * len(leaves)).astype(int)
            show = cell_random(q[leaf], 0.03, s + 91) < 0.25
            c[leaf] = np.where(
                show[:, None], c[leaf], leaves[pick] * (0.8 + 0.4 * cell_random(q[leaf], 0.02, s + 92))[:, None]
            )
        grav = sm == CLASS_ID["gravel"]
        if grav.any():
            pick = (cell_random(q[grav], 0.03, s + 93) * len(lith_cols)).astype(int)
            stone = cell_random(q[grav], 0.03, s + 94) < 0.5
            c[grav] = np.where(
                stone[:, None], lith_cols[pick] * (0.7 + 0.5 * cell_random(q[grav], 0.03, s + 95))[:, None], c[grav]
            )
        speck = cell_random(q, 0.02, s + 96) < 0.03
        c[speck] = c[speck] * 1.6 + 0.05
        out[m] = c

    m = (sem == CLASS_ID["gravel"]) & (inst != 0)
    if m.any():
        sid = sub[m]
        h = _hash(sid, sid * 7 + 3, sid * 13 + 5, s + 100)
        pick = (h * len(lith_cols)).astype(int) % len(lith_cols)
        c = lith_cols[pick] * (0.65 + 0.6 * _hash(sid, sid, sid, s + 101))[:, None]
        coated = _hash(sid, sid, sid + 1, s + 102) < 0.3
        soil_c = _soil_albedo(world, p[m], k)
        c = np.where(coated[:, None], 0.5 * c + 0.5 * soil_c, c)
        c = c * (1 + 0.08 * value_noise(p[m], 60.0, s + 103))[:, None]
        out[m] = c

    m = np.isin(sem, ROCK_CLASSES)
    if m.any():
        out[m] = _rock_albedo(world, p[m], n[m], inst[m], k)

    m = sem == CLASS_ID["grass"]
    if m.any():
        tid = sub[m]
        dry = _hash(tid, tid, tid, s + 110) < k["dry_grass"]
        green = np.array([0.07, 0.15, 0.04]) * (0.75 + 0.6 * _hash(tid, tid + 1, tid, s + 111))[:, None]
        tan_ = np.array([0.40, 0.34, 0.20]) * (0.75 + 0.5 * _hash(tid, tid + 2, tid, s + 112))[:, None]
        hag = np.clip(p[m, 2] - world.terrain.height(p[m, 0], p[m, 1]), 0, 0.5)
        out[m] = np.where(dry[:, None], tan_, green) * (0.8 + 0.8 * hag)[:, None]

    for cls, base in (("shrub", (0.06, 0.13, 0.04)), ("canopy", (0.05, 0.11, 0.035))):
        m = sem == CLASS_ID[cls]
        if m.any():
            lid = sub[m]
            var = (0.7 + 0.7 * _hash(lid, lid + 5, lid, s + 120))[:, None]
            dry = _hash(lid, lid + 9, lid, s + 121) < ia["dry"][inst[m]]
            out[m] = np.where(dry[:, None], np.array([0.26, 0.18, 0.09]) * var, np.array(base) * var)

    for cls in ("trunk", "log"):
        m = sem == CLASS_ID[cls]
        if m.any():
            q = p[m]
            ii = inst[m]
            grey = (ia["tint"][ii, 0] > 1.0) | ia["weathered"][ii]
            base = np.where(grey[:, None], np.array([0.36, 0.35, 0.32]), np.array([0.24, 0.20, 0.16]))
            base = np.where(ia["weathered"][ii][:, None], np.array([0.44, 0.42, 0.38]), base)
            furrow = value_noise(q * np.array([14.0, 14.0, 1.5 if cls == "trunk" else 14.0]), 1.0, s + 130)
            c = base * (1 + 0.35 * np.minimum(furrow, 0))[:, None] * (1 + 0.06 * value_noise(q, 25.0, s + 131))[:, None]
            hag = q[:, 2] - world.terrain.height(q[:, 0], q[:, 1])
            mossy = (
                (fbm(q, 3.0, s + 132, 2) > 0.1)
                & (hag < 0.5 if cls == "trunk" else True)
                & (_cell01(q, s + 133) < 0.6 + k["moss"])
            )
            c = np.where(
                (mossy & (fbm(q, 1.5, s + 134, 2) > 0.2 - k["moss"]))[:, None], np.array([0.12, 0.20, 0.05]), c
            )
            out[m] = c

    m = sem == CLASS_ID["outlier"]
    out[m] = 0.3
    return np.clip(out, 0.005, 0.95)


def _cell01(p: np.ndarray, seed: int) -> np.ndarray:
    """Deterministic per-position uniform values (cells of 1 cm)."""
    return cell_random(p, 0.01, seed)


def _rock_albedo(world: _World, p: np.ndarray, n: np.ndarray, inst: np.ndarray, k: dict) -> np.ndarray:
    ia = world.inst_arrays
    lith = ia["lith"][inst]
    R = ia["R"][inst]
    q = np.einsum("nji,nj->ni", R, p - ia["c"][inst])  # rock-local coordinates (bedding is local z)
    seeds = ia["seed"][inst]
    sd = int(seeds[0] % 100000) if len(seeds) else 0
    tint = ia["tint"][inst] ** 0.5
    out = np.zeros((len(p), 3))
    big = fbm(p, 1.6, sd + 1, 3)

    g = lith == LITHOLOGIES.index("granite")
    if g.any():
        c = np.array([0.40, 0.37, 0.35]) * (1 + 0.12 * big[g])[:, None]
        grain = cell_random(p[g], 0.012, sd + 2)
        c = np.where((grain < 0.13)[:, None], np.array([0.06, 0.06, 0.06]), c)
        c = np.where((grain > 0.87)[:, None], np.array([0.63, 0.61, 0.58]), c)
        pinkish = (grain > 0.68) & (grain <= 0.87)
        c = np.where(pinkish[:, None], np.array([0.55, 0.38, 0.32]), c)
        out[g] = c
    b = lith == LITHOLOGIES.index("basalt")
    if b.any():
        c = np.array([0.10, 0.10, 0.105]) * (1 + 0.15 * big[b])[:, None]
        ves = cell_random(p[b], 0.01, sd + 3) < 0.1
        c[ves] *= 0.5
        rind = np.clip((fbm(p[b], 1.5, sd + 4, 3) - 0.15) / 0.1, 0, 1)[:, None]
        out[b] = c * (1 - rind) + np.array([0.21, 0.16, 0.12]) * rind
    sa = lith == LITHOLOGIES.index("sandstone")
    if sa.any():
        red = ia["sandstone_red"][inst[sa]]
        c = np.where(red[:, None], np.array([0.48, 0.29, 0.20]), np.array([0.56, 0.45, 0.31]))
        lam = 0.03 + 0.09 * (seeds[sa] % 1000) / 1000.0
        bed = 1 + 0.13 * np.sin(2 * np.pi * q[sa, 2] / lam + 1.5 * fbm(p[sa], 1.0, sd + 5, 2))
        varnish = np.clip((fbm(p[sa], 1.2, sd + 6, 3) - 0.25) / 0.1, 0, 1)
        out[sa] = c * (bed * (1 - 0.45 * varnish) * (1 + 0.06 * big[sa]))[:, None]
    li = lith == LITHOLOGIES.index("limestone")
    if li.any():
        c = np.array([0.56, 0.55, 0.51]) * (1 + 0.12 * big[li])[:, None]
        streak = fbm(p[li] * np.array([4.0, 4.0, 0.5]), 1.0, sd + 7, 3) > 0.3
        c[streak] *= 0.6
        pits = cell_random(p[li], 0.015, sd + 8) < 0.06
        c[pits] *= 0.5
        out[li] = c
    out *= tint
    # joints and cracks: thin dark lines where a noise field crosses zero
    crack = np.abs(value_noise(p, 2.5, sd + 16) + 0.5 * value_noise(p, 5.0, sd + 17)) < 0.035
    out[crack] *= 0.45
    # iron staining
    iron = np.clip((fbm(p, 0.9, sd + 9, 3) - 0.3) / 0.1, 0, 1)[:, None] * 0.5
    out = out * (1 - iron) + np.array([0.42, 0.27, 0.15]) * iron
    # crustose lichen on upward / open faces
    if k["lichen"] > 0:
        patch = (fbm(p, 7.0, sd + 10, 3) > _threshold_for_share(k["lichen"])) & (n[:, 2] > -0.3)
        lichens = np.array(
            [(0.56, 0.60, 0.48), (0.72, 0.45, 0.13), (0.56, 0.58, 0.22), (0.07, 0.07, 0.06), (0.66, 0.66, 0.62)]
        )
        pick = (cell_random(p, 0.12, sd + 11) * len(lichens)).astype(int)
        out = np.where(patch[:, None], 0.15 * out + 0.85 * lichens[pick], out)
    # moss on the shaded side and low on the rock
    hag = p[:, 2] - world.terrain.height(p[:, 0], p[:, 1])
    if k["moss"] > 0:
        md = np.array([math.cos(world.soil["moss_az"]), math.sin(world.soil["moss_az"]), 0.0])
        shade = n @ md + 0.6 * np.exp(-np.maximum(hag, 0) / 0.15) - 0.3
        mossy = (fbm(p, 3.5, sd + 12, 3) + 0.5 * shade > _threshold_for_share(k["moss"]) + 0.1) & (shade > 0)
        mc = np.array([0.12, 0.20, 0.05]) + np.array([0.10, 0.08, 0.03]) * cell_random(p, 0.05, sd + 13)[:, None]
        out = np.where(mossy[:, None], mc, out)
    # dry-site dust settled on upward faces
    if k["dust"] > 0:
        wd = k["dust"] * np.clip(n[:, 2], 0, 1) ** 2 * (0.5 + 0.5 * value_noise(p, 3.0, sd + 15))
        wd = np.clip(wd, 0, 1)[:, None]
        out = out * (1 - wd) + _soil_albedo(world, p, k) * 1.15 * wd
    # dirt on the lower part (splash, soil contact)
    w = k["dirt"] * np.exp(-np.maximum(hag, 0) / 0.08) * (0.6 + 0.4 * value_noise(p, 8.0, sd + 14))
    w = np.clip(w, 0, 1)[:, None]
    out = out * (1 - w) + _soil_albedo(world, p, k) * w
    return out


def _shade_and_expose(
    world: _World, caster: _Caster, rig: _Rig, frame: np.ndarray, p_meas: np.ndarray, k: dict, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Camera colour (N, 3) uint8 of measured points (all inside their frame's image, see ``_project``)."""
    x_c, u, v, _ = _project(rig, frame, p_meas)
    dirs = np.einsum("nij,nj->ni", rig.R_cam[frame], x_c)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    o = rig.p_cam[frame]
    tri, dist = caster.first(o, dirs)
    hit = tri >= 0
    h = o + dirs * np.where(hit, dist, 0)[:, None]
    N = len(p_meas)
    L = np.zeros((N, 3))
    sun_az, sun_el = math.radians(k["sun_azimuth_deg"]), math.radians(k["sun_elevation_deg"])
    sun = np.array([math.cos(sun_el) * math.cos(sun_az), math.cos(sun_el) * math.sin(sun_az), math.sin(sun_el)])
    oc = k["overcast"]
    warm = np.clip((25.0 - k["sun_elevation_deg"]) / 20.0, 0, 1)
    sun_rgb = np.array([1.0, 0.97 - 0.2 * warm, 0.92 - 0.38 * warm])
    E_sun = 1.0 * (1 - oc) * (0.55 + 0.45 * min(1.0, math.sin(sun_el) / math.sin(math.radians(30))))
    sky_rgb = np.array([0.78, 0.86, 1.08]) * (1 - oc) + np.array([0.96, 0.98, 1.02]) * oc
    E_sky = 0.22 * (1 - oc) + 0.75 * oc
    ti = tri[hit]
    hp = h[hit]
    n = caster.shading_normal(ti, hp, world.vertex_normals, world.face_thin)
    view = -dirs[hit]
    thin = world.face_thin[ti]
    flip = np.einsum("ij,ij->i", n, view) < 0
    n[flip] *= -1
    sem = world.face_semantic[ti].astype(np.int64)
    inst = world.face_instance[ti]
    sub = world.face_sub[ti]
    sem = _resolve_terrain(world, sem, hp)
    alb = _albedo(world, hp, n, sem, inst, sub, k)
    ns = n @ sun
    # hard shadows: one shadow ray per lit point; foliage lets a little through
    vis = np.zeros(len(hp))
    lit = (ns > 0) | thin
    if E_sun > 0.01 and lit.any():
        so = hp[lit] + n[lit] * 0.006 * np.sign(ns[lit] + 1e-9)[:, None] + sun * 0.004
        st, _ = caster.first(so, np.broadcast_to(sun, so.shape).copy())
        vv = np.where(st < 0, 1.0, np.where(world.face_thin[np.maximum(st, 0)], 0.12, 0.0))
        # the robot's own shadow: its body (opaque) and legs (half) at the time of the image
        fl = frame[hit][lit]
        vv *= 1.0 - _box_hit(rig.R_body[fl], rig.p_body[fl], so, sun, (0.45, 0.2, 0.13), (0.0, 0.0, 0.0))
        vv *= 1.0 - 0.5 * _box_hit(rig.R_body[fl], rig.p_body[fl], so, sun, (0.38, 0.18, 0.2), (0.0, 0.0, -0.32))
        vis[lit] = vv
    direct = np.where(thin, np.abs(ns) * np.where(ns > 0, 0.8, 0.35), np.maximum(ns, 0)) * vis
    # sky light: less under the canopies
    open_ = np.ones(len(hp))
    for cx, cy, cr, cb in world.tree_canopies:
        d2 = (hp[:, 0] - cx) ** 2 + (hp[:, 1] - cy) ** 2
        open_ -= 0.55 * np.exp(-0.5 * d2 / (0.8 * cr) ** 2) * (hp[:, 2] < cb)
    open_ = np.clip(open_, 0.25, 1)
    sky = (0.55 + 0.45 * n[:, 2]) * open_
    bounce = (0.5 - 0.5 * n[:, 2]) * 0.25
    E = (
        E_sun * sun_rgb * direct[:, None]
        + E_sky * sky_rgb * sky[:, None]
        + (E_sun + E_sky) * 0.25 * bounce[:, None] * np.array([0.35, 0.3, 0.25])
    )
    Lh = alb * E
    # specular sheen of rock faces in the sun (glare on smooth, wet or micaceous rock)
    rock = np.isin(sem, ROCK_CLASSES)
    if rock.any() and E_sun > 0.01:
        half = sun + view[rock]
        half /= np.linalg.norm(half, axis=1, keepdims=True)
        ks = np.array([0.06, 0.10, 0.02, 0.04])[world.inst_arrays["lith"][inst[rock]]]
        spec = ks * np.maximum(np.einsum("ij,ij->i", n[rock], half), 0) ** 30 * vis[rock] * E_sun
        Lh[rock] += spec[:, None] * sun_rgb
    L[hit] = Lh
    # rays that miss everything see the sky (silhouettes bleed sky colour)
    L[~hit] = (E_sky * 2.5 + E_sun * 0.8) * sky_rgb
    # auto exposure and white balance per frame, lagging the scene (grey world, partial)
    F = len(rig.t)
    cnt = np.bincount(frame, minlength=F).astype(float)
    lum = L @ np.array([0.3, 0.59, 0.11])
    logm = np.bincount(frame, np.log(np.maximum(lum, 1e-4)), minlength=F) / np.maximum(cnt, 1)
    logm = _fill_and_lag(logm, cnt > 30, 0.35)
    expo = 0.16 / np.exp(logm) * np.exp(rng.normal(0, 0.05, F))
    means = np.stack([np.bincount(frame, L[:, c], minlength=F) for c in range(3)], axis=1) / np.maximum(cnt, 1)[:, None]
    gains = (means.mean(axis=1, keepdims=True) / np.maximum(means, 1e-6)) ** 0.6
    gains /= gains[:, 1:2]
    for c in range(3):
        gains[:, c] = np.exp(_fill_and_lag(np.log(gains[:, c]), cnt > 30, 0.15))
    gains *= np.exp(rng.normal(0, 0.015, (F, 3)))
    # veiling glare when the camera looks toward a low sun
    fwd = rig.R_cam[:, :, 0]
    glare = 0.25 * (1 - oc) * np.maximum(fwd @ sun, 0) ** 6
    vig = 1 - 0.35 * np.clip(u**2 + v**2, 0, 2) / 2
    raw = L * expo[frame, None] * vig[:, None] * gains[frame] + glare[frame, None] * 0.12
    raw = raw @ np.array([[1.12, -0.08, -0.04], [-0.06, 1.10, -0.04], [-0.03, -0.10, 1.13]]).T
    raw = raw + rng.normal(size=raw.shape) * np.sqrt(0.0008 * np.maximum(raw, 0) + 0.00004)
    tone = np.maximum(raw, 0) / (1 + 0.12 * np.maximum(raw, 0))
    rgb = np.clip(255.0 * 1.06 * tone ** (1 / 2.2), 0, 255)
    black = rng.random(N) < k["black_points"]
    rgb[black] = 0
    return np.rint(rgb).astype(np.uint8)


def _box_hit(R: np.ndarray, c: np.ndarray, o: np.ndarray, d: np.ndarray, half, offset) -> np.ndarray:
    """1.0 where the ray o + t d (t > 0) crosses the box of half sizes ``half`` at ``offset`` in the frame (R, c)."""
    lo = np.einsum("nji,nj->ni", R, o - c) - np.asarray(offset)
    ld = np.einsum("nji,j->ni", R, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-np.asarray(half) - lo) / ld
        t2 = (np.asarray(half) - lo) / ld
    tmin = np.nanmax(np.minimum(t1, t2), axis=1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=1)
    return ((tmax >= np.maximum(tmin, 0.0)) & (tmax > 0)).astype(float)


def _project(rig: _Rig, frame: np.ndarray, p: np.ndarray):
    """Points in the believed camera frame, normalised image coordinates u, v in [-1, 1], inside-image mask.

    The colouring projects with the camera pose it believes (time offset, calibration error); the pixel
    then shows what the true camera sees along that pixel's ray."""
    x_c = np.einsum("nji,nj->ni", rig.R_cam_col[frame], p - rig.p_cam_col[frame])
    fx = 1.0 / math.tan(math.radians(75.0 / 2))
    fy = 1.0 / math.tan(math.radians(60.0 / 2))
    u = -x_c[:, 1] / np.maximum(x_c[:, 0], 1e-6) * fx
    v = -x_c[:, 2] / np.maximum(x_c[:, 0], 1e-6) * fy
    return x_c, u, v, (x_c[:, 0] > 0.3) & (np.abs(u) < 1) & (np.abs(v) < 1)


def _fill_and_lag(x: np.ndarray, valid: np.ndarray, alpha: float) -> np.ndarray:
    """Fill invalid frames by interpolation, then a causal exponential filter (camera control lag)."""
    idx = np.arange(len(x))
    if valid.any():
        x = np.interp(idx, idx[valid], x[valid])
    out = np.empty_like(x)
    acc = x[0]
    for i, xi in enumerate(x):
        acc = acc + alpha * (xi - acc)
        out[i] = acc
    return out


def _resolve_terrain(world: _World, sem: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Terrain faces -> soil / hard_soil / leaf_litter / gravel by the ground masks at each point."""
    t = sem == TERRAIN
    if t.any():
        x, y = p[t, 0], p[t, 1]
        tr = world.terrain
        cls = np.full(t.sum(), CLASS_ID["soil"])
        cls[tr.mask(tr.hard.reshape(tr.h.shape), x, y) > 0.5] = CLASS_ID["hard_soil"]
        cls[tr.mask(tr.leaf, x, y) > 0.5] = CLASS_ID["leaf_litter"]
        cls[tr.mask(tr.gravel, x, y) > 0.5] = CLASS_ID["gravel"]
        sem = sem.copy()
        sem[t] = cls
    return sem


# --------------------------------------------------------------------------------------------
# LiDAR, odometry drift, map


def _scan(world: _World, caster: _Caster, rig: _Rig, k: dict, rng: np.random.Generator) -> dict:
    """Every LiDAR return of the walk: true point, measured point, frame, semantic, instance."""
    F = len(rig.t)
    per = max(1, int(k["rays_per_second"] * 0.1))
    frame = np.repeat(np.arange(F), per)
    t = rig.t[frame] + rng.uniform(0, 0.1, len(frame))
    if k["lidar"] == "avia":
        d_l = _rosette(t, rng)
    else:
        d_l = _mid360(t, rng)
        # returns far off the camera's axis are never coloured in their own frame: cast only a third of them
        # (they still shape voxels coloured from other frames); saves time, not realism
        side = (d_l[:, 0] < 0.3) & (rng.random(len(t)) < 0.67)
        d_l, frame, t = d_l[~side], frame[~side], t[~side]
    d = np.einsum("nij,nj->ni", rig.R_lidar[frame], d_l)
    o = rig.p_lidar[frame]
    tri, r = caster.first(o, d)
    ok = (tri >= 0) & (r > 0.8) & (r < 40.0)
    r = np.where(ok, r, 0.0)
    # grazing returns drop out
    n = caster.fn[np.maximum(tri, 0)]
    cosi = np.abs(np.einsum("ij,ij->i", n, d))
    ok &= rng.random(len(d)) > 0.7 * (1 - cosi) ** 4
    sem_face = world.face_semantic[np.maximum(tri, 0)].astype(np.int64)
    inst_face = world.face_instance[np.maximum(tri, 0)]
    # mixed pixels: the beam footprint straddles an edge and the return lies in between
    probe = np.flatnonzero(ok & (rng.random(len(d)) < 0.08))
    jit = _rotvec(rng.normal(size=(len(probe), 3)) * math.radians(0.12))
    d2 = np.einsum("nij,nj->ni", jit, d[probe])
    tri2, r2 = caster.first(o[probe], d2)
    edge = (tri2 >= 0) & (np.abs(r2 - r[probe]) > 0.12) & (rng.random(len(probe)) < k["mixed_pixels"])
    # a miss beyond the edge (sky) gives no in-between return
    pe = probe[edge]
    frac = rng.random(len(pe))
    r_mixed = r[pe] + frac * (r2[edge] - r[pe])
    nearer_second = frac > 0.5
    sem_face[pe[nearer_second]] = world.face_semantic[tri2[edge][nearer_second]]
    inst_face[pe[nearer_second]] = world.face_instance[tri2[edge][nearer_second]]
    r_true = r.copy()
    r_meas = r.copy()
    r_meas[pe] = r_mixed
    sigma = k["range_noise"] * (1 + r / 25.0)
    r_meas = r_meas + rng.normal(size=len(r)) * sigma
    idx = np.flatnonzero(ok)
    p_true = o[idx] + d[idx] * r_true[idx, None]
    p_meas = o[idx] + d[idx] * r_meas[idx, None]
    sem = _resolve_terrain(world, sem_face[idx], p_true)
    inst = inst_face[idx]
    fr = frame[idx]
    mixed = np.isin(idx, pe)
    # air points: dust, insects, the robot's own legs at the edge of the blind zone
    n_out = int(k["outliers"] * len(idx))
    if n_out:
        fo = rng.integers(0, F, n_out)
        do = np.einsum("nij,nj->ni", rig.R_lidar[fo], _rosette(rig.t[fo] + rng.uniform(0, 0.1, n_out), rng))
        po = rig.p_lidar[fo] + do * rng.uniform(0.8, 4.0, n_out)[:, None]
        p_true = np.vstack([p_true, po])
        p_meas = np.vstack([p_meas, po])
        sem = np.concatenate([sem, np.full(n_out, CLASS_ID["outlier"])])
        inst = np.concatenate([inst, np.zeros(n_out, np.int32)])
        fr = np.concatenate([fr, fo])
        mixed = np.concatenate([mixed, np.zeros(n_out, bool)])
    order = np.argsort(fr, kind="stable")
    return dict(
        p_true=p_true[order],
        p_meas=p_meas[order],
        frame=fr[order],
        sem=sem[order],
        inst=inst[order],
        mixed=mixed[order],
        rays=len(d),
    )


def _drift(rig: _Rig, k: dict, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Odometry error per frame: rotation (F, 3, 3) and translation (F, 3), map <- world."""
    F = len(rig.t)

    def walk(scale, n):
        w = np.cumsum(rng.normal(size=(F, n)), axis=0) / math.sqrt(F)
        w = w - w[0]
        return w * scale

    tr = walk(k["drift"] / math.sqrt(3), 3)
    tr[:, 2] *= 0.5
    rv = np.column_stack([walk(math.radians(k["drift_yaw_deg"]) * 0.15, 2), walk(math.radians(k["drift_yaw_deg"]), 1)])
    tr += rng.normal(size=(F, 3)) * k["jitter"] / math.sqrt(3)
    rv += rng.normal(size=(F, 3)) * math.radians(0.03)
    R = _rotvec(rv)
    # rotations act about the start position
    o = rig.p_lidar[0]
    t = o + tr - np.einsum("fij,j->fi", R, o)
    return R, t


def _group_min(out: np.ndarray, group: np.ndarray, values: np.ndarray) -> None:
    """out[g] = min(out[g], min of values in group g) (a fast np.minimum.at)."""
    order = np.lexsort((values, group))
    g = group[order]
    first = np.concatenate([[True], g[1:] != g[:-1]])
    out[g[first]] = np.minimum(out[g[first]], values[order][first])


def _count_in_site(vm: dict, half: float) -> int:
    """Voxels with colour inside the site square."""
    coloured = np.zeros(vm["V"], bool)
    coloured[vm["vox"][vm["colour_obs"]]] = True
    xyz = vm["xyz"]
    return int(np.count_nonzero(coloured & (np.abs(xyz[:, 0]) <= half) & (np.abs(xyz[:, 1]) <= half)))


def _voxel_map(obs: dict, R_e: np.ndarray, t_e: np.ndarray, k: dict, rng: np.random.Generator):
    """Registered points -> voxel map (PCL VoxelGrid centroid, or first point per voxel)."""
    f = obs["frame"]
    p_map = np.einsum("nij,nj->ni", R_e[f], obs["p_meas"]) + t_e[f]
    vs = k["voxel"]
    key = np.floor(p_map / vs).astype(np.int64)
    key -= key.min(axis=0)
    kk = (key[:, 0] * (key[:, 1].max() + 1) + key[:, 1]) * (key[:, 2].max() + 1) + key[:, 2]
    uniq, vox = np.unique(kk, return_inverse=True)
    V = len(uniq)
    cnt = np.bincount(vox, minlength=V)
    # colour comes only from observations inside their frame's image (a voxel never seen by the camera is
    # not in the coloured map)
    in_img = obs["in_img"]
    if k["voxel_mode"] == "first":
        first = np.full(V, len(vox))
        _group_min(first, vox, np.where(in_img, np.arange(len(vox)), len(vox)))
        has = first < len(vox)
        first_any = np.full(V, len(vox))
        _group_min(first_any, vox, np.arange(len(vox)))
        xyz = p_map[np.where(has, first, first_any)]
        colour_obs = [first[has]]
    else:
        xyz = np.stack([np.bincount(vox, p_map[:, c], minlength=V) for c in range(3)], axis=1) / cnt[:, None]
        # colour from at most max_obs_per_voxel in-image observations (random), averaged
        vin = np.where(in_img, vox, V)
        cin = np.bincount(vin, minlength=V + 1)
        rank = np.empty(len(vox), np.int64)
        order = np.lexsort((rng.random(len(vox)), vin))
        starts = np.concatenate([[0], np.cumsum(cin)[:-1]])
        rank[order] = np.arange(len(vox)) - np.repeat(starts, cin)
        colour_obs = [np.flatnonzero(in_img & (rank < k["max_obs_per_voxel"]))]
    # truth: the majority semantic class in the voxel, its majority instance
    sem = obs["sem"]
    n_cls = len(CLASSES)
    counts = np.bincount(vox.astype(np.int64) * n_cls + sem, minlength=V * n_cls).reshape(V, n_cls)
    vsem = counts.argmax(axis=1)
    match = sem == vsem[vox]
    inst = obs["inst"]
    pair = vox[match].astype(np.int64) * (int(inst.max()) + 1) + inst[match]
    pu, pc = np.unique(pair, return_counts=True)
    pv = pu // (int(inst.max()) + 1)
    best = np.zeros(V, np.int64)
    o = np.lexsort((-pc, pv))
    firsts = np.concatenate([[True], pv[o][1:] != pv[o][:-1]])
    best[pv[o][firsts]] = (pu % (int(inst.max()) + 1))[o][firsts]
    return dict(xyz=xyz, vox=vox, V=V, sem=vsem, inst=best, colour_obs=colour_obs[0], p_map=p_map)


# --------------------------------------------------------------------------------------------
# public API


def generate_scene(seed: int, condition: str = "default", **knobs) -> Scene:
    """One held-out scene: a coloured LVIO-style map of a rocky site with per-point truth.

    Parameters
    ----------
    seed : int
        Everything random comes from ``numpy.random.default_rng(seed)``.
    condition : str
        One of ``CONDITIONS`` (noon, low_sun, overcast, grey_soil, dense_vegetation, scree, noisy_drift,
        sparse) or ``EXTRA_CONDITIONS`` (tilted: output in the robot's first body or LiDAR frame;
        default: the generic ranges).
    **knobs
        Override any parameter of ``_condition_knobs`` (e.g. ``area=10.0``, ``frame="lidar"``,
        ``voxel=0.04``). ``frame``: "gravity" (z up, origin and heading at the robot's start),
        "body" (first body frame: tilted by the ground under the robot), "lidar" (first LiDAR frame,
        pitched down by the mount).
    """
    timings = {}
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    k = _condition_knobs(condition, rng)
    unknown = set(knobs) - set(k)
    if unknown:
        raise ValueError(f"unknown knobs: {sorted(unknown)}")
    k.update(knobs)
    k["condition"], k["seed"] = condition, seed
    world = _build_world(k, rng)
    caster = _Caster(world.mesh)
    timings["world"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    rig = _walk(world, k, rng)
    obs = _scan(world, caster, rig, k, rng)
    timings["lidar"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    R_e, t_e = _drift(rig, k, rng)
    obs["in_img"] = _project(rig, obs["frame"], obs["p_meas"])[3]
    vm = _voxel_map(obs, R_e, t_e, k, rng)
    # like a user picking the leaf size for a map of manageable size: coarser voxels past max_points
    for _ in range(3):
        n_map = _count_in_site(vm, world.half_area)
        if n_map <= k["max_points"]:
            break
        k["voxel"] = float(k["voxel"] * math.sqrt(n_map / (0.93 * k["max_points"])))
        vm = _voxel_map(obs, R_e, t_e, k, rng)
    co = vm["colour_obs"]
    rgb_obs = _shade_and_expose(world, caster, rig, obs["frame"][co], obs["p_meas"][co], k, rng)
    timings["colour"] = time.perf_counter() - t1
    V = vm["V"]
    vox = vm["vox"][co]
    good = np.ones(len(co), bool)
    n_col = np.bincount(vox[good], minlength=V)
    rgb = np.stack([np.bincount(vox[good], rgb_obs[good, c].astype(float), minlength=V) for c in range(3)], axis=1)
    rgb = rgb / np.maximum(n_col, 1)[:, None]
    keep = n_col > 0
    # crop the site square (in the map's own, world-aligned coordinates)
    half = world.half_area
    xyz = vm["xyz"]
    keep &= (np.abs(xyz[:, 0]) <= half) & (np.abs(xyz[:, 1]) <= half)
    xyz, rgb, sem, inst = xyz[keep], rgb[keep], vm["sem"][keep], vm["inst"][keep]
    # output frame
    T = np.eye(4)
    if k["frame"] == "gravity":
        R0 = rig.R_body[0]
        yaw0 = math.atan2(R0[1, 0], R0[0, 0])
        T[:3, :3] = _rot_z(-yaw0)
        T[:3, 3] = -T[:3, :3] @ rig.p_lidar[0]
    elif k["frame"] == "body":
        T[:3, :3] = rig.R_body[0].T
        T[:3, 3] = -rig.R_body[0].T @ rig.p_body[0]
    elif k["frame"] == "lidar":
        T[:3, :3] = rig.R_lidar[0].T
        T[:3, 3] = -rig.R_lidar[0].T @ rig.p_lidar[0]
    else:
        raise ValueError(f"frame must be gravity, body or lidar, got {k['frame']!r}")
    xyz = xyz @ T[:3, :3].T + T[:3, 3]
    perm = rng.permutation(len(xyz))  # map files are not ordered by class
    label = np.isin(sem, ROCK_CLASSES).astype(np.uint8)
    instances = world.instances
    counts = np.bincount(inst[perm], minlength=len(instances))
    for i in instances:
        i["points"] = int(counts[i["id"]])
    q = _quat_from_matrix(rig.R_lidar)
    traj = np.column_stack([rig.t, rig.p_lidar, q])
    k["rays"] = int(obs["rays"])
    k["returns"] = int(len(obs["frame"]))
    timings["total"] = time.perf_counter() - t0
    return Scene(
        xyz=xyz[perm],
        rgb=np.rint(rgb[perm]).astype(np.uint8),
        label=label[perm],
        semantic=sem[perm].astype(np.uint8),
        instance=inst[perm].astype(np.int32),
        instances=instances,
        T_frame_world=T,
        trajectory=traj,
        knobs=k,
        timings=timings,
    )


def save(scene: Scene, directory: str | Path) -> Path:
    """Write ``cloud.ply`` (x y z red green blue), ``labels.npy`` ((N,) uint8, what
    ``rocksight evaluate segmentation PRED --truth labels.npy`` reads), ``truth.npz`` (label, semantic,
    instance), ``meta.json`` (classes, instances, knobs, T_frame_world) and ``trajectory.tum``."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src"))
    from rocksight.cloud import ColoredCloud
    from rocksight.io.clouds import write_cloud

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    write_cloud(d / "cloud.ply", ColoredCloud(scene.xyz, scene.rgb))
    np.save(d / "labels.npy", scene.label)
    np.savez_compressed(d / "truth.npz", label=scene.label, semantic=scene.semantic, instance=scene.instance)
    meta = dict(
        classes=list(CLASSES),
        rock_classes=[CLASSES[c] for c in ROCK_CLASSES],
        rock_min_size=ROCK_MIN_SIZE,
        points=int(len(scene.xyz)),
        rock_fraction=scene.rock_fraction,
        instances=scene.instances,
        knobs=scene.knobs,
        T_frame_world=scene.T_frame_world.tolist(),
        timings=scene.timings,
    )
    (d / "meta.json").write_text(json.dumps(meta, indent=1, default=_json_default))
    np.savetxt(d / "trajectory.tum", scene.trajectory, fmt="%.6f")
    return d


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(type(o))


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--condition", default="default", choices=CONDITIONS + EXTRA_CONDITIONS)
    ap.add_argument("-o", "--output", default=None, help="folder to save the scene in")
    a = ap.parse_args()
    sc = generate_scene(a.seed, a.condition)
    print(
        f"{len(sc.xyz)} points, rock {sc.rock_fraction:.1%}, timings "
        + ", ".join(f"{n} {v:.1f}s" for n, v in sc.timings.items())
    )
    if a.output:
        save(sc, a.output)
