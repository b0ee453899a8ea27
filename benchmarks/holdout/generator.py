"""An independent field-scene generator: a held-out proxy for the scoring scenes.

It deliberately does *not* model a scene as triangle meshes seen by ray casts.
Every object is an analytic or implicit surface that points are drawn from
directly (area-weighted rejection sampling), and the artefacts of a map
accumulated by a LiDAR-visual-inertial odometry are then applied to the point
set itself:

- terrain: a spectral (random Fourier, power-law) heightfield on a tilted plane
  at an arbitrary odometry height, soils of several colours from a low-frequency
  partition field (one of them grey, close to rock), hard-soil crusts broken into
  raised polygonal plates by desiccation cracks (geometrically rock-like);
- rock: superquadric boulders (boxy to round) with multi-scale surface
  displacement, partly buried; tilted slabs; pavements barely above the soil
  (1-4 cm) with joints; a layered outcrop wall with dipping bedding planes and
  recessed / protruding beds; lithologies granite / basalt / sandstone /
  limestone, lichen and moss patches, wet (dark) rocks, dirt near the soil;
- not rock: gravel piles of different pebble sizes (many small ellipsoids) and
  scattered pebbles, grass as blades in clumps, shrubs as clouds of small leaf
  discs, trees as tapered trunks with root flare and branches (rock-like bark
  colour) and a canopy, fallen logs, stray points and insect / dust clusters;
- light: sun + sky irradiance with a height-raster (2.5-D) shadow march and
  dappled canopy transmittance, clouds covering the sun for some key frames;
- camera: the map is coloured from key frames along the robot path, each with
  its own auto-exposure and white balance, sRGB response with clipping, and a
  camera-LiDAR misregistration rendered with a per-frame z-buffer, so points at
  silhouettes take the colour of what lies next to them in the image;
- LiDAR map: density falling with distance from the robot path, fewer points on
  faces turned away from it, range noise along the line of sight growing with
  range, drift patches where a share of the points is offset by 1-2 cm (double
  walls).

``make_scene(seed, **knobs) -> (ColoredCloud, label)``; ``generate_scene`` also
returns per-point semantic classes, instance ids and the rocks' metadata.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from rocksight.cloud import ColoredCloud

SEMANTIC = ("soil", "grey_soil", "hard_soil", "gravel", "grass", "shrub", "trunk", "branch", "canopy", "log",
            "outlier", "boulder", "slab", "pavement", "outcrop")
ROCK_CLASSES = ("boulder", "slab", "pavement", "outcrop")
_ID = {name: i for i, name in enumerate(SEMANTIC)}
_ROCK_IDS = np.array([_ID[n] for n in ROCK_CLASSES])

DEFAULT_KNOBS = dict(
    sun_elevation=45.0,        # deg above the horizon
    sun_azimuth=None,          # deg, None = random
    shadow_strength=0.7,       # 0 = no shadow contrast, 1 = black shadows
    soil_rock_similarity=0.4,  # 0 = brown soils, 1 = soils nearly rock-grey
    vegetation=1.0,            # 0 = bare, 1 = normal, 2 = dense
    range_noise=0.01,          # m, 1-sigma at the far end of the map (<= 0.03)
    density=1.0,               # scales the point count (1 -> ~100k, clipped to 50k-150k)
    drift=0.5,                 # 0 = no double walls, 1 = many patches offset by ~2 cm
    extent=None,               # m, side of the square scene; None = random 5-8 m
    exposure_variation=1.0,    # scales per-key-frame exposure / white-balance spread
    cloud_cover=0.25,          # probability that the sun is covered in a key frame
    misregistration=1.0,       # scales the camera-LiDAR misregistration (pixels)
    rock_cover=1.0,            # scales the number of boulders (2 = a boulder field)
)

_GAMMA = 2.2


def _lin(srgb) -> np.ndarray:
    return (np.asarray(srgb, dtype=np.float64) / 255.0) ** _GAMMA


# ----------------------------------------------------------------------------------------------- noise fields
class _Fourier:
    """Sum of random cosines with a power-law spectrum: a smooth field of ~unit std."""

    def __init__(self, rng: np.random.Generator, dim: int, terms: int, f_min: float, f_max: float,
                 beta: float = 2.0):
        f = np.exp(rng.uniform(np.log(f_min), np.log(f_max), terms))  # cycles / m
        d = rng.normal(size=(terms, dim))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        self.w = (2 * np.pi * f)[:, None] * d  # (K, dim) rad / m
        a = f ** (-beta / 2.0)
        self.a = a / np.sqrt(0.5 * np.sum(a ** 2))
        self.phase = rng.uniform(0, 2 * np.pi, terms)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return np.cos(x @ self.w.T + self.phase) @ self.a

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return -(np.sin(x @ self.w.T + self.phase) * self.a) @ self.w


def _rotation(yaw: float, tilt: float, tilt_dir: float) -> np.ndarray:
    cz, sz = np.cos(yaw), np.sin(yaw)
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1.0]])
    axis = np.array([np.cos(tilt_dir), np.sin(tilt_dir), 0.0])
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    rt = np.eye(3) + np.sin(tilt) * k + (1 - np.cos(tilt)) * k @ k
    return rt @ rz


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


# ----------------------------------------------------------------------------------------------- point store
@dataclass
class _Parts:
    xyz: list = field(default_factory=list)
    normal: list = field(default_factory=list)
    albedo: list = field(default_factory=list)  # linear reflectance, (n, 3)
    semantic: list = field(default_factory=list)
    instance: list = field(default_factory=list)
    next_instance: int = 0

    def add(self, xyz, normal, albedo, semantic: str | np.ndarray, instance: int | np.ndarray | None = None) -> int:
        n = len(xyz)
        if instance is None:
            instance = self.next_instance
            self.next_instance += 1
        self.xyz.append(np.asarray(xyz, float))
        self.normal.append(_unit(np.asarray(normal, float)))
        self.albedo.append(np.broadcast_to(np.asarray(albedo, float), (n, 3)).copy())
        sem = np.full(n, _ID[semantic], np.uint8) if isinstance(semantic, str) else np.asarray(semantic, np.uint8)
        self.semantic.append(sem)
        self.instance.append(np.broadcast_to(np.asarray(instance, np.int32), (n,)).copy())
        return int(np.max(instance)) if n else -1

    def new_instances(self, count: int) -> np.ndarray:
        ids = np.arange(self.next_instance, self.next_instance + count, dtype=np.int32)
        self.next_instance += count
        return ids

    def stack(self):
        return (np.concatenate(self.xyz), np.concatenate(self.normal), np.concatenate(self.albedo),
                np.concatenate(self.semantic), np.concatenate(self.instance))


@dataclass
class HoldoutScene:
    """One generated scene with everything an evaluation needs."""

    cloud: ColoredCloud          # xyz + rgb only: what a segmenter sees
    label: np.ndarray            # (N,) uint8, 1 rock
    semantic: np.ndarray         # (N,) uint8, index into SEMANTIC
    instance: np.ndarray         # (N,) int32, object id
    rocks: dict                  # instance id -> dict(kind, size_m, wet, lichen, buried, lithology)
    knobs: dict
    path: np.ndarray             # (M, 3) robot path (camera centres), metres


# ----------------------------------------------------------------------------------------------- terrain
class _Terrain:
    def __init__(self, rng: np.random.Generator, extent: float, base_z: float):
        self.extent = extent
        self.base_z = base_z
        slope = np.radians(rng.uniform(0, 9))
        d = rng.uniform(0, 2 * np.pi)
        self.grad = np.tan(slope) * np.array([np.cos(d), np.sin(d)])
        self.field = _Fourier(rng, 2, 40, 0.08, 2.5, beta=rng.uniform(2.0, 2.8))
        self.amp = rng.uniform(0.05, 0.15)
        self.fine = _Fourier(rng, 2, 30, 3.0, 25.0, beta=1.5)
        self.fine_amp = rng.uniform(0.003, 0.008)
        self.mounds = [(rng.uniform(0, extent, 2), rng.uniform(0.5, 1.5), rng.uniform(-0.15, 0.25))
                       for _ in range(rng.integers(0, 3))]

    def _analytic(self, xy: np.ndarray) -> np.ndarray:
        z = self.base_z + xy @ self.grad + self.amp * self.field(xy)
        for c, r, a in self.mounds:
            z = z + a * np.exp(-np.sum((xy - c) ** 2, axis=1) / (2 * r * r))
        return z

    def _grid(self):
        if not hasattr(self, "_z"):
            self._cell = 0.02
            self._lo = -2.0
            n = int((self.extent + 4.0) / self._cell) + 2
            g = self._lo + self._cell * np.arange(n)
            gx, gy = np.meshgrid(g, g, indexing="ij")
            self._z = self._analytic(np.column_stack([gx.ravel(), gy.ravel()])).reshape(n, n)
        return self._z

    def height(self, xy: np.ndarray, fine: bool = False) -> np.ndarray:
        """Terrain height at (N, 2) points: bilinear on a 2 cm grid of the analytic field (+ fine roughness)."""
        zg = self._grid()
        n = zg.shape[0]
        f = (np.asarray(xy, float) - self._lo) / self._cell
        i = np.clip(np.floor(f).astype(int), 0, n - 2)
        t = np.clip(f - i, 0, 1)
        z00, z10 = zg[i[:, 0], i[:, 1]], zg[i[:, 0] + 1, i[:, 1]]
        z01, z11 = zg[i[:, 0], i[:, 1] + 1], zg[i[:, 0] + 1, i[:, 1] + 1]
        z = (z00 * (1 - t[:, 0]) + z10 * t[:, 0]) * (1 - t[:, 1]) + (z01 * (1 - t[:, 0]) + z11 * t[:, 0]) * t[:, 1]
        if fine:
            z = z + self.fine_amp * self.fine(xy)
        return z

    def normal(self, xy: np.ndarray, eps: float = 0.02) -> np.ndarray:
        dx = (self.height(xy + [eps, 0]) - self.height(xy - [eps, 0])) / (2 * eps)
        dy = (self.height(xy + [0, eps]) - self.height(xy - [0, eps])) / (2 * eps)
        return _unit(np.column_stack([-dx, -dy, np.ones_like(dx)]))


def _soil_palette(rng: np.random.Generator, similarity: float) -> tuple[np.ndarray, np.ndarray]:
    browns = np.array([(92, 72, 55), (120, 95, 70), (138, 90, 62), (160, 131, 92), (105, 88, 70)], float)
    grey = np.array([128, 125, 118], float)
    pick = rng.choice(len(browns), 3, replace=False)
    cols = browns[pick]
    cols = cols + similarity * 0.55 * (grey - cols)
    grey_soil = grey + rng.normal(0, 4, 3)
    return cols, grey_soil


def _ground(rng, parts: _Parts, terrain: _Terrain, spacing: float, knobs: dict) -> dict:
    e = terrain.extent
    n = int(e / spacing)
    g = (np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 2) + 0.5) * spacing
    xy = g + rng.uniform(-0.5, 0.5, g.shape) * spacing
    z = terrain.height(xy, fine=True)
    nrm = terrain.normal(xy)
    sim = float(knobs["soil_rock_similarity"])
    browns, grey = _soil_palette(rng, sim)
    part = _Fourier(rng, 2, 24, 0.15, 1.2, beta=2.0)(xy)
    # soil types by quantiles of the partition field: 3 browns + grey soil (share grows with similarity)
    grey_share = 0.05 + 0.45 * sim
    qs = np.quantile(part, [(1 - grey_share) / 3, 2 * (1 - grey_share) / 3, 1 - grey_share])
    kind = np.searchsorted(qs, part)  # 0..3
    palette = np.vstack([browns, grey[None]])
    # blend across the soil boundaries a little (soil types grade into each other)
    col = palette[kind].copy()
    speck = _Fourier(rng, 2, 30, 4.0, 40.0, beta=1.0)(xy)
    col *= (1 + 0.07 * speck)[:, None]
    col *= rng.lognormal(0, 0.08, (len(xy), 1))
    col += rng.normal(0, 4, col.shape)
    sem = np.where(kind == 3, _ID["grey_soil"], _ID["soil"]).astype(np.uint8)

    # hard-soil crusts: raised polygonal plates separated by cracks (look like flat rock geometrically)
    crust_field = _Fourier(rng, 2, 16, 0.15, 0.8, beta=2.0)(xy)
    crust = crust_field > np.quantile(crust_field, 1 - rng.uniform(0.10, 0.22))
    if crust.any():
        seeds = rng.uniform(0, e, (int(e * e * 8), 2))
        dist, _ = cKDTree(seeds).query(xy[crust], k=2)
        gap = dist[:, 1] - dist[:, 0]
        crack = gap < rng.uniform(0.012, 0.025)
        cz = np.where(crack, -0.012, rng.uniform(0.008, 0.025)) + 0.004 * rng.normal(size=crust.sum())
        z[crust] += cz
        crust_col = np.array([146, 130, 108], float)
        crust_col = crust_col + sim * 0.6 * (np.array([135, 132, 126.0]) - crust_col)
        cc = crust_col * rng.lognormal(0, 0.07, (crust.sum(), 1))
        cc[crack] *= 0.6
        col[crust] = cc
        sem[crust] = _ID["hard_soil"]
        nrm[crust] = _unit(nrm[crust] + rng.normal(0, 0.08, (crust.sum(), 3)))
    parts.add(np.column_stack([xy, z]), nrm, _lin(np.clip(col, 0, 255)), sem, 0)
    return {"browns": browns, "grey": grey}


# ----------------------------------------------------------------------------------------------- rocks
_LITHOLOGY = {  # sRGB base, speckle colours (share), texture strength
    "granite": ((152, 149, 143), [((62, 62, 64), 0.14), ((205, 203, 198), 0.10), ((172, 142, 130), 0.08)], 0.10),
    "basalt": ((86, 86, 90), [((60, 60, 62), 0.2)], 0.06),
    "sandstone": ((176, 150, 118), [((150, 120, 92), 0.2)], 0.08),
    "limestone": ((184, 181, 170), [((150, 148, 140), 0.15)], 0.07),
    "weathered": ((132, 123, 112), [((100, 94, 88), 0.2), ((160, 152, 140), 0.1)], 0.09),
}
_LITH_P = {"granite": 0.3, "basalt": 0.15, "sandstone": 0.12, "limestone": 0.18, "weathered": 0.25}


def _rock_albedo(rng, xyz: np.ndarray, normal: np.ndarray, terrain: _Terrain, soil_col: np.ndarray,
                 lithology: str, wet: bool, lichen: float) -> np.ndarray:
    base, specks, tex = _LITHOLOGY[lithology]
    base = np.asarray(base, float) * rng.lognormal(0, 0.06) + rng.normal(0, 4, 3)
    col = np.tile(base, (len(xyz), 1))
    u = rng.uniform(size=len(xyz))
    grain = _Fourier(rng, 3, 20, 30.0, 120.0, beta=0.5)(xyz)  # mineral grains a few mm
    acc = 0.0
    for c, share in specks:
        m = (u >= acc) & (u < acc + share) | ((grain > 1.6 - 3 * share) & (u < 0.5 * share + acc) & (u >= acc))
        col[m] = np.asarray(c, float)
        acc += share
    col *= (1 + tex * _Fourier(rng, 3, 20, 2.0, 20.0, beta=1.5)(xyz))[:, None]  # mottling / weathering stains
    col *= rng.lognormal(0, 0.05, (len(xyz), 1))
    if lichen > 0:
        lf = _Fourier(rng, 3, 24, 4.0, 25.0, beta=1.2)(xyz) + 0.8 * normal[:, 2]  # lichen prefers the upper faces
        patch = lf > np.quantile(lf, 1 - lichen)
        kinds = np.array([(196, 186, 92), (206, 126, 58), (214, 212, 200), (92, 104, 70)], float)
        k = rng.integers(0, len(kinds), 3)  # at most three lichen species per rock
        pick = kinds[k[rng.integers(0, 3, patch.sum())]]
        col[patch] = pick * rng.lognormal(0, 0.08, (patch.sum(), 1))
    # dirt splashed on the lower part near the soil
    hz = xyz[:, 2] - terrain.height(xyz[:, :2])
    dirt = np.clip(1 - hz / rng.uniform(0.04, 0.12), 0, 1) * rng.uniform(0.3, 0.8)
    col = col * (1 - dirt[:, None]) + soil_col * dirt[:, None]
    alb = _lin(np.clip(col, 0, 255))
    if wet:  # wet rock: darker and a little more saturated; often only the lower part
        wet_h = rng.uniform(0.1, 2.0)
        w = np.clip(1.2 - hz / wet_h, 0, 1)
        grey = alb.mean(axis=1, keepdims=True)
        wet_alb = 0.38 * (grey + 1.3 * (alb - grey))
        alb = alb * (1 - w[:, None]) + np.clip(wet_alb, 0, 1) * w[:, None]
    return alb


def _superquadric(rng, size: tuple, e1: float, e2: float, area_density: float):
    """Points, normals on a superquadric |x/a|^(2/e2)... = 1, area-uniform via rejection on directions."""
    a, b, c = size

    def radial(d):
        ax, ay, az = np.abs(d[:, 0]) / a + 1e-12, np.abs(d[:, 1]) / b + 1e-12, np.abs(d[:, 2]) / c + 1e-12
        A = ax ** (2 / e2) + ay ** (2 / e2)
        F = A ** (e2 / e1) + az ** (2 / e1)
        r = F ** (-e1 / 2)
        p = d * r[:, None]
        px, py, pz = np.abs(p[:, 0]) / a + 1e-12, np.abs(p[:, 1]) / b + 1e-12, np.abs(p[:, 2]) / c + 1e-12
        Ap = px ** (2 / e2) + py ** (2 / e2)
        gx = Ap ** (e2 / e1 - 1) * px ** (2 / e2 - 1) * np.sign(p[:, 0]) / a
        gy = Ap ** (e2 / e1 - 1) * py ** (2 / e2 - 1) * np.sign(p[:, 1]) / b
        gz = pz ** (2 / e1 - 1) * np.sign(p[:, 2]) / c
        n = _unit(np.column_stack([gx, gy, gz]))
        w = r ** 2 / np.maximum(np.abs(np.sum(d * n, axis=1)), 0.05)
        return p, n, w

    d = _unit(rng.normal(size=(20000, 3)))
    _, _, w = radial(d)
    area = 4 * np.pi * w.mean()
    wmax = np.quantile(w, 0.995)
    need = int(area * area_density)
    d = _unit(rng.normal(size=(int(need * wmax / w.mean() * 1.2) + 100, 3)))
    p, n, w = radial(d)
    keep = rng.uniform(size=len(w)) * wmax < w
    return p[keep][:need], n[keep][:need], area


def _sq_inside(local: np.ndarray, size, e1, e2, margin: float = 1.0) -> np.ndarray:
    a, b, c = (s * margin for s in size)
    A = (np.abs(local[:, 0]) / a) ** (2 / e2) + (np.abs(local[:, 1]) / b) ** (2 / e2)
    return A ** (e2 / e1) + (np.abs(local[:, 2]) / c) ** (2 / e1) < 1.0


@dataclass
class _Solid:  # an implicit volume that removes other points inside it
    centre: np.ndarray
    R: np.ndarray
    size: tuple
    e1: float
    e2: float
    instance: int

    def inside(self, xyz: np.ndarray, margin: float = 0.97) -> np.ndarray:
        r = max(self.size) * 1.2
        near = np.all(np.abs(xyz - self.centre) < r, axis=1)
        out = np.zeros(len(xyz), bool)
        if near.any():
            local = (xyz[near] - self.centre) @ self.R
            out[near] = _sq_inside(local, self.size, self.e1, self.e2, margin)
        return out


def _boulder(rng, parts: _Parts, terrain: _Terrain, soil: dict, kind: str, centre_xy, size_m: float,
             density: float, solids: list, rocks: dict, lichen_p: float, wet_p: float):
    if kind == "slab":
        a = size_m / 2
        size = (a, a * rng.uniform(0.5, 1.0), a * rng.uniform(0.12, 0.3))
        e1, e2 = rng.uniform(0.15, 0.45), rng.uniform(0.3, 1.0)
        tilt = np.radians(rng.uniform(3, 30))
        bury = rng.uniform(0.1, 0.6)
    else:
        a = size_m / 2
        size = (a, a * rng.uniform(0.55, 1.0), a * rng.uniform(0.35, 0.9))
        e1, e2 = rng.uniform(0.3, 1.1), rng.uniform(0.3, 1.1)
        tilt = np.radians(abs(rng.normal(0, 15)))
        bury = rng.choice([rng.uniform(0.05, 0.3), rng.uniform(0.4, 0.75)], p=[0.65, 0.35])
    p, n, _ = _superquadric(rng, size, e1, e2, density)
    # multi-scale displacement along the normal: lumps and weathering roughness
    low = _Fourier(rng, 3, 12, 0.8 / size_m, 3.0 / size_m, beta=2.0)
    high = _Fourier(rng, 3, 24, 15.0, 60.0, beta=1.0)
    la, ha = rng.uniform(0.02, 0.06) * size_m, rng.uniform(0.001, 0.004)
    disp = la * low(p) + ha * high(p)
    grad = la * low.gradient(p) + ha * high.gradient(p)
    p = p + disp[:, None] * n
    n = _unit(n - (grad - np.sum(grad * n, axis=1, keepdims=True) * n))
    R = _rotation(rng.uniform(0, 2 * np.pi), tilt, rng.uniform(0, 2 * np.pi))
    pw, nw = p @ R.T, n @ R.T
    ground = terrain.height(np.asarray(centre_xy, float)[None])[0]
    height = pw[:, 2].max() - pw[:, 2].min()
    cz = ground - pw[:, 2].min() - bury * height
    centre = np.array([centre_xy[0], centre_xy[1], cz])
    pw = pw + centre
    above = pw[:, 2] > terrain.height(pw[:, :2]) - 0.003
    pw, nw = pw[above], nw[above]
    lith = rng.choice(list(_LITH_P), p=list(_LITH_P.values()))
    wet = bool(rng.uniform() < wet_p)
    lichen = float(rng.uniform(0.05, 0.35)) if rng.uniform() < lichen_p else 0.0
    soil_col = soil["browns"][rng.integers(0, 3)]
    alb = _rock_albedo(rng, pw, nw, terrain, soil_col, lith, wet, lichen)
    inst = parts.add(pw, nw, alb, kind)
    solids.append(_Solid(centre, R, tuple(s * 1.0 for s in size), e1, e2, inst))
    visible_h = pw[:, 2].max() - terrain.height(centre[None, :2])[0] if len(pw) else 0.0
    rocks[inst] = dict(kind=kind, size_m=float(size_m), lithology=str(lith), wet=wet, lichen=lichen,
                       buried=float(bury), visible_height_m=float(visible_h))


def _pavement(rng, parts: _Parts, terrain: _Terrain, soil: dict, centre_xy, radius: float, spacing: float,
              rocks: dict, wet_p: float, lichen_p: float):
    """A flat rock pavement 1-4 cm above the soil, star-shaped outline, joints."""
    k = 9
    ang = np.linspace(0, 2 * np.pi, k, endpoint=False)
    rad = radius * rng.uniform(0.6, 1.0, k)
    n = int((2 * radius / spacing) ** 2)
    xy = centre_xy + rng.uniform(-radius, radius, (n, 2))
    rel = xy - centre_xy
    th = np.arctan2(rel[:, 1], rel[:, 0]) % (2 * np.pi)
    rmax = np.interp(th, np.r_[ang, 2 * np.pi], np.r_[rad, rad[0]])
    inside = np.hypot(rel[:, 0], rel[:, 1]) < rmax
    xy = xy[inside]
    t = rng.uniform(0.01, 0.04)
    tilt = rng.normal(0, 0.03, 2)
    z = terrain.height(xy) + t + (xy - centre_xy) @ tilt * 0.3 + 0.002 * rng.normal(size=len(xy))
    seeds = centre_xy + rng.uniform(-radius, radius, (int(8 * radius * radius) + 3, 2))
    dist, _ = cKDTree(seeds).query(xy, k=2)
    joint = dist[:, 1] - dist[:, 0] < 0.02
    z[joint] -= t * 0.8
    nrm = _unit(terrain.normal(xy) + rng.normal(0, 0.03, (len(xy), 3)))
    # rim: the vertical edge of thickness t
    m = int(2 * np.pi * radius * t / spacing ** 2 * 2) + 10
    a = rng.uniform(0, 2 * np.pi, m)
    rr = np.interp(a, np.r_[ang, 2 * np.pi], np.r_[rad, rad[0]])
    rim_xy = centre_xy + rr[:, None] * np.column_stack([np.cos(a), np.sin(a)])
    rim_z = terrain.height(rim_xy) + rng.uniform(0, t, m)
    rim_n = np.column_stack([np.cos(a), np.sin(a), np.zeros(m)])
    pts = np.vstack([np.column_stack([xy, z]), np.column_stack([rim_xy, rim_z])])
    nrm = np.vstack([nrm, rim_n])
    lith = rng.choice(["granite", "limestone", "weathered", "sandstone"], p=[0.3, 0.3, 0.3, 0.1])
    wet = bool(rng.uniform() < wet_p)
    lichen = float(rng.uniform(0.05, 0.3)) if rng.uniform() < lichen_p else 0.0
    alb = _rock_albedo(rng, pts, nrm, terrain, soil["browns"][0], lith, wet, lichen)
    alb[: len(xy)][joint] *= 0.5
    inst = parts.add(pts, nrm, alb, "pavement")
    rocks[inst] = dict(kind="pavement", size_m=float(2 * radius), lithology=str(lith), wet=wet, lichen=lichen,
                       buried=0.0, visible_height_m=float(t))
    return centre_xy, rad, ang


def _outcrop(rng, parts: _Parts, terrain: _Terrain, soil: dict, spacing: float, rocks: dict):
    """A layered outcrop wall along one side of the scene, facing into it, with dipping beds."""
    e = terrain.extent
    side = rng.integers(0, 4)
    length = e * rng.uniform(0.5, 0.9)
    s0 = rng.uniform(0, e - length)
    H = rng.uniform(0.6, 1.8)
    n = int(length * (H + 0.3) / spacing ** 2 * 2.2)
    s = s0 + rng.uniform(0, length, n)  # along the wall
    v = rng.uniform(-0.15, H, n)        # height above base
    dip = np.radians(rng.uniform(-20, 20))
    layer_coord = v + np.tan(dip) * (s - s0)
    thick = rng.uniform(0.08, 0.3, 40)
    edges = np.cumsum(np.r_[-0.8, thick])
    offsets = rng.normal(0, 0.07, 41)
    idx = np.clip(np.searchsorted(edges, layer_coord) - 1, 0, 40)
    # smooth step between beds over ~1.5 cm so the ledges exist as surfaces
    lo, hi = edges[idx], edges[np.minimum(idx + 1, 40)]
    frac = np.clip((layer_coord - lo) / np.maximum(hi - lo, 1e-3), 0, 1)
    nxt = offsets[np.minimum(idx + 1, 40)]
    step = 0.5 * (1 + np.tanh((frac - 1) * (hi - lo) / 0.008 + 2))
    w = offsets[idx] * (1 - step) + nxt * step
    bumps = _Fourier(rng, 2, 20, 1.0, 30.0, beta=1.6)
    sv = np.column_stack([s, v])
    w = w + 0.03 * bumps(sv) - 0.12 * v / H  # the wall leans back a little
    # area weighting: accept by the local stretch sqrt(1 + w_s^2 + w_v^2)
    eps = 0.004
    def wfun(ss, vv):
        lc = vv + np.tan(dip) * (ss - s0)
        ii = np.clip(np.searchsorted(edges, lc) - 1, 0, 40)
        l0, h0 = edges[ii], edges[np.minimum(ii + 1, 40)]
        fr = np.clip((lc - l0) / np.maximum(h0 - l0, 1e-3), 0, 1)
        st = 0.5 * (1 + np.tanh((fr - 1) * (h0 - l0) / 0.008 + 2))
        return offsets[ii] * (1 - st) + offsets[np.minimum(ii + 1, 40)] * st + 0.03 * bumps(
            np.column_stack([ss, vv])) - 0.12 * vv / H
    w_s = (wfun(s + eps, v) - wfun(s - eps, v)) / (2 * eps)
    w_v = (wfun(s, v + eps) - wfun(s, v - eps)) / (2 * eps)
    stretch = np.sqrt(1 + w_s ** 2 + w_v ** 2)
    keep = rng.uniform(size=n) * np.quantile(stretch, 0.99) < stretch
    s, v, w, w_s, w_v, idx = s[keep], v[keep], w[keep], w_s[keep], w_v[keep], idx[keep]
    # wall frame: u along the wall, inward normal pointing into the scene
    if side == 0:   # wall at y = e, facing -y
        base = np.column_stack([s, np.full_like(s, e)]); inward = np.array([0, -1.0]); along = np.array([1.0, 0])
    elif side == 1:
        base = np.column_stack([s, np.zeros_like(s)]); inward = np.array([0, 1.0]); along = np.array([1.0, 0])
    elif side == 2:
        base = np.column_stack([np.full_like(s, e), s]); inward = np.array([-1.0, 0]); along = np.array([0, 1.0])
    else:
        base = np.column_stack([np.zeros_like(s), s]); inward = np.array([1.0, 0]); along = np.array([0, 1.0])
    xy = base + w[:, None] * inward
    z0 = terrain.height(base)
    z = z0 + v
    ok = z > terrain.height(xy) - 0.002
    # face normal: -(d/ds, d/dv) of the displacement, towards the scene
    nx = np.column_stack([inward[0] - w_s * along[0], inward[1] - w_s * along[1], -w_v])
    pts = np.column_stack([xy, z])[ok]
    nrm = _unit(nx[ok])
    idx = idx[ok]
    # top surface going back 0.4 m
    m = int(length * 0.4 / spacing ** 2)
    ts = s0 + rng.uniform(0, length, m)
    tb = rng.uniform(0, 0.4, m)
    if side in (0, 1):
        tbase = np.column_stack([ts, np.full(m, base[0, 1])])
    else:
        tbase = np.column_stack([np.full(m, base[0, 0]), ts])
    txy = tbase - tb[:, None] * inward
    tz = terrain.height(tbase) + H + 0.02 * bumps(np.column_stack([ts, tb]))
    pts = np.vstack([pts, np.column_stack([txy, tz])])
    nrm = np.vstack([nrm, _unit(np.column_stack([np.zeros((m, 2)), np.ones(m)]) + rng.normal(0, 0.1, (m, 3)))])
    lith = rng.choice(["sandstone", "limestone", "weathered", "granite"], p=[0.3, 0.3, 0.3, 0.1])
    alb = _rock_albedo(rng, pts, nrm, terrain, soil["browns"][1], lith, bool(rng.uniform() < 0.2),
                       float(rng.uniform(0, 0.2)))
    layer_tint = rng.lognormal(0, 0.1, (41, 3)) * rng.lognormal(0, 0.12, (41, 1))
    alb[: len(idx)] *= layer_tint[idx]
    inst = parts.add(pts, nrm, np.clip(alb, 0, 1), "outcrop")
    rocks[inst] = dict(kind="outcrop", size_m=float(length), lithology=str(lith), wet=False, lichen=0.0,
                       buried=0.0, visible_height_m=float(H))
    return side, s0, length


# ----------------------------------------------------------------------------------------------- clutter
def _ellipsoids(rng, centres: np.ndarray, axes: np.ndarray, density: float):
    """Points on many ellipsoids at once (approximately area-uniform)."""
    area = 4 * np.pi * ((axes[:, 0] * axes[:, 1]) ** 1.6 + (axes[:, 0] * axes[:, 2]) ** 1.6
                        + (axes[:, 1] * axes[:, 2]) ** 1.6) ** (1 / 1.6) / 3 ** (1 / 1.6)
    counts = rng.poisson(area * density) + 1
    owner = np.repeat(np.arange(len(centres)), counts)
    d = _unit(rng.normal(size=(len(owner), 3)))
    R = np.stack([_rotation(y, t, td) for y, t, td in zip(rng.uniform(0, 2 * np.pi, len(centres)),
                                                           rng.uniform(0, 0.6, len(centres)),
                                                           rng.uniform(0, 2 * np.pi, len(centres)))])
    loc = d * axes[owner]
    nloc = _unit(d / axes[owner])
    p = np.einsum("nij,nj->ni", R[owner], loc) + centres[owner]
    n = np.einsum("nij,nj->ni", R[owner], nloc)
    return p, n, owner


def _gravel_pile(rng, parts: _Parts, terrain: _Terrain, centre_xy, radius: float, height: float, stone: float,
                 density: float):
    area = np.pi * radius * np.hypot(radius, height)
    k = int(area / (np.pi * stone ** 2) * 1.6) + 5
    r = radius * np.sqrt(rng.uniform(size=k))
    a = rng.uniform(0, 2 * np.pi, k)
    cxy = centre_xy + r[:, None] * np.column_stack([np.cos(a), np.sin(a)])
    cone = height * (1 - r / radius) ** rng.uniform(0.8, 1.3)
    sizes = stone * rng.lognormal(0, 0.35, k)
    cz = terrain.height(cxy) + cone + sizes * rng.uniform(-0.6, 0.1, k)
    axes = sizes[:, None] * np.column_stack([np.ones(k), rng.uniform(0.55, 1, k), rng.uniform(0.35, 0.8, k)])
    p, n, owner = _ellipsoids(rng, np.column_stack([cxy, cz]), axes, density)
    pr = np.hypot(*(p[:, :2] - centre_xy).T)
    surf = terrain.height(p[:, :2]) + height * np.clip(1 - pr / radius, 0, 1) ** 1.05
    ok = p[:, 2] > surf - 0.6 * sizes[owner]
    ok &= p[:, 2] > terrain.height(p[:, :2]) - 0.002
    p, n, owner = p[ok], n[ok], owner[ok]
    return p, n, owner, k


def _gravel_colours(rng, count: int, soil: dict) -> np.ndarray:
    pal = np.array([(140, 138, 132), (110, 108, 104), (160, 150, 134), (96, 90, 84), (170, 168, 160),
                    (130, 110, 88)], float)
    pick = pal[rng.integers(0, len(pal), count)] * rng.lognormal(0, 0.12, (count, 1))
    return pick


def _grass(rng, parts: _Parts, terrain: _Terrain, centres: np.ndarray, spacing: float, dry: float):
    blades_per = rng.integers(15, 70, len(centres))
    owner = np.repeat(np.arange(len(centres)), blades_per)
    nb = len(owner)
    base = centres[owner] + rng.normal(0, 0.05, (nb, 2))
    h = rng.uniform(0.04, 0.35, nb) * rng.uniform(0.6, 1.2, len(centres))[owner]
    lean = rng.normal(0, 0.35, (nb, 2))
    per = np.maximum((h / (spacing * 0.7)).astype(int), 2)
    bid = np.repeat(np.arange(nb), per)
    t = rng.uniform(0, 1, len(bid))
    hh = h[bid]
    xy = base[bid] + lean[bid] * (hh * t ** 1.5)[:, None] + rng.normal(0, 0.002, (len(bid), 2))
    z = terrain.height(base[bid]) + hh * t
    tangent = _unit(np.column_stack([lean[bid] * 1.5 * t[:, None] ** 0.5, np.ones(len(bid))]))
    nrm = _unit(np.cross(tangent, rng.normal(size=(len(bid), 3))))
    green = np.array([(70, 110, 45), (95, 125, 55), (120, 135, 70)], float)
    straw = np.array([(170, 155, 105), (150, 135, 95), (185, 170, 125)], float)
    g = green[rng.integers(0, 3, nb)]
    s = straw[rng.integers(0, 3, nb)]
    mix = np.clip(rng.normal(dry, 0.25, nb), 0, 1)[:, None]
    col = (g * (1 - mix) + s * mix)[bid] * (0.55 + 0.45 * t)[:, None] * rng.lognormal(0, 0.1, (len(bid), 1))
    parts.add(np.column_stack([xy, z]), nrm, _lin(np.clip(col, 0, 255)), "grass",
              parts.new_instances(len(centres))[owner[bid]])


def _shrub(rng, parts: _Parts, terrain: _Terrain, centre_xy, radius: float):
    height = radius * rng.uniform(0.7, 1.6)
    g = terrain.height(np.asarray(centre_xy)[None])[0]
    c = np.array([centre_xy[0], centre_xy[1], g + height * 0.55])
    nleaf = int(4000 * radius ** 2 * rng.uniform(0.6, 1.4))
    r = rng.uniform(0, 1, nleaf) ** (1 / 5)  # mostly in the outer shell
    d = _unit(rng.normal(size=(nleaf, 3)))
    lc = c + d * r[:, None] * np.array([radius, radius, height * 0.55])
    lc = lc[lc[:, 2] > terrain.height(lc[:, :2]) + 0.03]
    ln = _unit(rng.normal(size=(len(lc), 3)) + [0, 0, 0.7])
    per = 4
    lid = np.repeat(np.arange(len(lc)), per)
    tang = _unit(np.cross(ln[lid], rng.normal(size=(len(lid), 3))))
    p = lc[lid] + tang * rng.uniform(0, 0.015, (len(lid), 1))
    pal = np.array([(52, 82, 38), (70, 96, 46), (88, 104, 52), (120, 110, 70), (40, 62, 30)], float)
    col = pal[rng.integers(0, len(pal), len(lc))][lid] * rng.lognormal(0, 0.1, (len(lid), 1))
    inst = parts.add(p, ln[lid], _lin(np.clip(col, 0, 255)), "shrub")
    # stems
    ns = rng.integers(3, 8)
    top = c + _unit(rng.normal(size=(ns, 3)) + [0, 0, 1.5]) * radius * 0.7
    t = rng.uniform(0, 1, ns * 60)
    sid = np.repeat(np.arange(ns), 60)
    basep = np.array([centre_xy[0], centre_xy[1], g])
    sp = basep + t[:, None] * (top[sid] - basep) + rng.normal(0, 0.004, (len(t), 3))
    parts.add(sp, rng.normal(size=(len(t), 3)), _lin((85, 70, 55)), "shrub", inst)


def _cylinder(rng, a: np.ndarray, b: np.ndarray, r0: float, r1: float, density: float, bark: _Fourier | None):
    axis = b - a
    L = np.linalg.norm(axis)
    u = axis / L
    tmp = np.array([1.0, 0, 0]) if abs(u[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = _unit(np.cross(u, tmp))
    e2 = np.cross(u, e1)
    area = np.pi * (r0 + r1) * L
    n = int(area * density) + 5
    t = rng.uniform(0, 1, n)
    th = rng.uniform(0, 2 * np.pi, n)
    r = r0 + (r1 - r0) * t
    if bark is not None:  # vertical ridges and fissures of bark
        r = r * (1 + 0.06 * np.cos(th * rng.integers(9, 20) + 3 * bark(np.column_stack([t * L, th])[:, :1])))
    radial = np.cos(th)[:, None] * e1 + np.sin(th)[:, None] * e2
    p = a + t[:, None] * axis + r[:, None] * radial
    return p, radial, t


def _tree(rng, parts: _Parts, terrain: _Terrain, xy, density: float, canopy_pts: list):
    g = terrain.height(np.asarray(xy)[None])[0]
    r = rng.uniform(0.08, 0.25)
    top_h = rng.uniform(2.0, 3.5)
    lean = rng.normal(0, 0.05, 2)
    a = np.array([xy[0], xy[1], g - 0.05])
    b = np.array([xy[0] + lean[0] * top_h, xy[1] + lean[1] * top_h, g + top_h])
    bark = _Fourier(rng, 1, 8, 0.5, 4.0)
    p, nrm, t = _cylinder(rng, a, b, r, r * 0.7, density, bark)
    hz = p[:, 2] - g
    flare = 1 + 0.8 * np.exp(-hz / 0.12)  # root flare: the base spreads like a rock
    p[:, :2] = a[:2] + (p[:, :2] - a[:2]) * flare[:, None]
    keep = p[:, 2] > terrain.height(p[:, :2]) - 0.002
    bark_base = np.array(rng.choice([(118, 108, 98), (100, 96, 92), (135, 126, 115), (92, 80, 70)]), float)
    col = bark_base * rng.lognormal(0, 0.1, (len(p), 1))
    fiss = np.cos(np.arctan2(*(p[:, :2] - a[:2]).T[::-1]) * 14) > 0.7
    col[fiss] *= 0.6
    lichen = _Fourier(rng, 3, 12, 3, 15)(p) > 1.3
    col[lichen] = np.array([170, 175, 120.0])
    inst = parts.add(p[keep], nrm[keep], _lin(np.clip(col[keep], 0, 255)), "trunk")
    nb = rng.integers(2, 6)
    for _ in range(nb):
        hb = rng.uniform(0.9, top_h * 0.9)
        start = a + (b - a) * (hb / top_h)
        d = _unit(np.r_[rng.normal(size=2), rng.uniform(0.3, 1.2)])
        end = start + d * rng.uniform(0.5, 1.3)
        rb = rng.uniform(0.02, 0.06)
        bp, bn, _ = _cylinder(rng, start, end, rb, rb * 0.5, density, None)
        parts.add(bp, bn, _lin(bark_base * 0.9), "branch", inst)
    # canopy: sparse leaves well above the ground (shadow caster, few map points)
    cr = rng.uniform(1.0, 2.2)
    nl = int(800 * cr ** 2)
    cc = b + np.array([0, 0, cr * 0.3])
    lp = cc + _unit(rng.normal(size=(nl, 3))) * (rng.uniform(0.3, 1.0, nl) ** 0.5)[:, None] * [cr, cr, cr * 0.6]
    canopy_pts.append(lp)
    lcol = np.array([(50, 80, 36), (66, 94, 44)], float)[rng.integers(0, 2, nl)]
    parts.add(lp, rng.normal(size=(nl, 3)) + [0, 0, 1], _lin(lcol), "canopy", inst)


def _log(rng, parts: _Parts, terrain: _Terrain, xy, density: float):
    L = rng.uniform(0.8, 2.0)
    r = rng.uniform(0.06, 0.16)
    yaw = rng.uniform(0, 2 * np.pi)
    d = np.array([np.cos(yaw), np.sin(yaw)])
    a2, b2 = np.asarray(xy) - d * L / 2, np.asarray(xy) + d * L / 2
    a = np.r_[a2, terrain.height(a2[None])[0] + r * 0.8]
    b = np.r_[b2, terrain.height(b2[None])[0] + r * 0.8]
    p, n, _ = _cylinder(rng, a, b, r, r * 0.85, density, _Fourier(rng, 1, 6, 0.5, 3.0))
    keep = p[:, 2] > terrain.height(p[:, :2]) - 0.002
    base = np.array(rng.choice([(120, 112, 102), (98, 90, 82), (140, 132, 120)]), float)
    col = base * rng.lognormal(0, 0.1, (len(p), 1))
    parts.add(p[keep], n[keep], _lin(np.clip(col[keep], 0, 255)), "log")


# ----------------------------------------------------------------------------------------------- light & camera
def _height_raster(xyz: np.ndarray, origin: np.ndarray, cell: float, shape: tuple) -> np.ndarray:
    ij = np.floor((xyz[:, :2] - origin) / cell).astype(int)
    ok = (ij >= 0).all(1) & (ij[:, 0] < shape[0]) & (ij[:, 1] < shape[1])
    r = np.full(shape, -np.inf)
    np.maximum.at(r, (ij[ok, 0], ij[ok, 1]), xyz[ok, 2])
    return r


def _sun_visibility(xyz, normal, solid_xyz, foliage_xyz, sun: np.ndarray, cell: float = 0.025) -> np.ndarray:
    """Fraction of sunlight reaching each point: march towards the sun over 2.5-D height rasters."""
    lo = np.minimum(solid_xyz[:, :2].min(0), xyz[:, :2].min(0)) - 1.0
    hi = np.maximum(solid_xyz[:, :2].max(0), xyz[:, :2].max(0)) + 1.0
    shape = tuple(np.ceil((hi - lo) / cell).astype(int) + 1)
    solid = _height_raster(solid_xyz, lo, cell, shape)
    fol_hi = _height_raster(foliage_xyz, lo, cell * 2, tuple(s // 2 + 1 for s in shape)) if len(foliage_xyz) \
        else np.full((1, 1), -np.inf)
    fol_lo = -_height_raster(foliage_xyz * [1, 1, -1], lo, cell * 2, fol_hi.shape) if len(foliage_xyz) else fol_hi
    zmax = max(np.max(solid[np.isfinite(solid)]), np.max(fol_hi[np.isfinite(fol_hi)]) if np.isfinite(fol_hi).any()
               else -np.inf)
    start = xyz + 0.02 * normal + 0.01 * sun
    lit = np.ones(len(xyz), bool)
    trans = np.ones(len(xyz))
    t = 0.015
    active = np.arange(len(xyz))
    while len(active) and t < 40:
        q = start[active] + t * sun
        ij = np.floor((q[:, :2] - lo) / cell).astype(int)
        inside = (ij >= 0).all(1) & (ij[:, 0] < shape[0]) & (ij[:, 1] < shape[1])
        blocked = np.zeros(len(active), bool)
        blocked[inside] = solid[ij[inside, 0], ij[inside, 1]] > q[inside, 2] + 0.004
        ij2 = ij // 2
        in2 = inside & (ij2[:, 0] < fol_hi.shape[0]) & (ij2[:, 1] < fol_hi.shape[1])
        leafy = np.zeros(len(active), bool)
        leafy[in2] = (fol_hi[ij2[in2, 0], ij2[in2, 1]] > q[in2, 2]) & (fol_lo[ij2[in2, 0], ij2[in2, 1]] < q[in2, 2])
        trans[active[leafy]] *= 0.8
        lit[active[blocked]] = False
        done = blocked | ~inside | (q[:, 2] > zmax + 0.01)
        active = active[~done]
        t = t * 1.06 + 0.004
    return lit * trans


def _zbuffer_bleed(xyz, rgb, owner_frame, cams, shift_px, pixel_deg, rng):
    """Camera-LiDAR misregistration: each point takes the colour at a shifted pixel of its key frame."""
    out = rgb.copy()
    pix = np.radians(pixel_deg)
    for k, c in enumerate(cams):
        mine = np.flatnonzero(owner_frame == k)
        if not len(mine):
            continue
        rel = xyz - c
        dist = np.linalg.norm(rel, axis=1)
        near = dist < 6.0
        idx_all = np.flatnonzero(near)
        az = np.arctan2(rel[idx_all, 1], rel[idx_all, 0])
        el = np.arcsin(np.clip(rel[idx_all, 2] / dist[idx_all], -1, 1))
        u = np.floor(az / pix).astype(np.int64)
        v = np.floor(el / pix).astype(np.int64)
        key = (u + 100000) * 200000 + (v + 100000)
        order = np.lexsort((dist[idx_all], key))
        k_sorted = key[order]
        first = np.r_[True, k_sorted[1:] != k_sorted[:-1]]
        front_key = k_sorted[first]
        front_idx = idx_all[order[first]]
        front_dist = dist[front_idx]
        # which of my points are visible in this frame (front-most in their pixel, within 3 cm)
        my_local = np.searchsorted(idx_all, mine)
        valid = (my_local < len(idx_all))
        valid[valid] &= idx_all[my_local[valid]] == mine[valid]
        mine, my_local = mine[valid], my_local[valid]
        mk = key[my_local]
        slot = np.searchsorted(front_key, mk)
        vis = dist[mine] < front_dist[np.minimum(slot, len(front_key) - 1)] + 0.03
        mine, my_local = mine[vis], my_local[vis]
        du, dv = np.round(shift_px[k]).astype(int)
        sk = (u[my_local] + du + 100000) * 200000 + (v[my_local] + dv + 100000)
        s2 = np.searchsorted(front_key, sk)
        s2c = np.minimum(s2, len(front_key) - 1)
        hit = front_key[s2c] == sk
        out[mine[hit]] = rgb[front_idx[s2c[hit]]]
    return out


# ----------------------------------------------------------------------------------------------- scene
def _robot_path(rng, terrain: _Terrain, extent: float) -> np.ndarray:
    """A smooth path through the scene, camera ~0.55 m above the ground."""
    t = np.linspace(0, 1, 200)
    a = rng.uniform(0, 2 * np.pi)
    p0 = extent / 2 + 0.45 * extent * np.array([np.cos(a), np.sin(a)])
    p1 = extent / 2 - 0.45 * extent * np.array([np.cos(a + rng.normal(0, 0.5)), np.sin(a + rng.normal(0, 0.5))])
    mid = extent / 2 + rng.normal(0, 0.15 * extent, 2)
    xy = ((1 - t) ** 2)[:, None] * p0 + (2 * t * (1 - t))[:, None] * mid + (t ** 2)[:, None] * p1
    xy += 0.1 * np.column_stack([np.sin(7 * t), np.cos(5 * t)])
    return np.column_stack([xy, terrain.height(xy) + 0.55])


def generate_scene(seed: int, **knobs) -> HoldoutScene:
    """Generate one scene. See ``DEFAULT_KNOBS`` for the conditions one can set."""
    unknown = set(knobs) - set(DEFAULT_KNOBS)
    if unknown:
        raise ValueError(f"unknown knobs: {sorted(unknown)}; known: {sorted(DEFAULT_KNOBS)}")
    k = {**DEFAULT_KNOBS, **knobs}
    rng = np.random.default_rng(seed)
    extent = float(k["extent"] or rng.uniform(5.0, 8.0))
    veg = float(k["vegetation"])
    spacing = 0.011  # oversampling pitch of every surface before the map thinning, m
    area_density = 1.0 / spacing ** 2
    base_z = rng.uniform(-1.0, 1.0)
    terrain = _Terrain(rng, extent, base_z)
    parts = _Parts()
    soil = _ground(rng, parts, terrain, spacing, k)
    parts.next_instance = 1
    solids: list[_Solid] = []
    rocks: dict = {}
    wet_p, lichen_p = 0.2, 0.4

    path = _robot_path(rng, terrain, extent)

    # occupied discs to keep things from piling into each other too much
    occupied: list[tuple[np.ndarray, float]] = []

    def place(radius: float, tries: int = 60, margin: float = 0.3):
        for _ in range(tries):
            c = rng.uniform(margin, extent - margin, 2)
            dp = np.min(np.linalg.norm(path[:, :2] - c, axis=1))
            if dp < radius + 0.25:
                continue  # the robot walked there
            if rng.uniform() > np.exp(-max(dp - radius - 1.0, 0) / 1.5):
                continue  # the robot went to look at the rocks: objects cluster near the path
            if all(np.linalg.norm(c - o) > radius + r for o, r in occupied):
                occupied.append((c, radius))
                return c
        return None

    if rng.uniform() < 0.5:
        _outcrop(rng, parts, terrain, soil, spacing, rocks)
    pavements = []
    for _ in range(rng.integers(1, 3)):
        r = rng.uniform(0.4, 1.1)
        c = place(r)
        if c is not None:
            pavements.append(_pavement(rng, parts, terrain, soil, c, r, spacing, rocks, wet_p, lichen_p))

    for _ in range(rng.integers(1, 4)):
        s = rng.uniform(0.4, 1.2)
        c = place(s / 2)
        if c is not None:
            _boulder(rng, parts, terrain, soil, "slab", c, s, area_density, solids, rocks, lichen_p, wet_p)
    n_boulders = int(rng.integers(9, 22) * float(k["rock_cover"]))
    sizes = np.exp(rng.uniform(np.log(0.12), np.log(1.7), n_boulders))
    for s in np.sort(sizes)[::-1]:
        c = place(s / 2)
        if c is not None:
            _boulder(rng, parts, terrain, soil, "boulder", c, s, area_density, solids, rocks, lichen_p, wet_p)
    # gravel piles of different stone sizes, and scattered pebbles
    gravel_xyz, gravel_n, gravel_owner = [], [], []
    for _ in range(rng.integers(1, 4)):
        r = rng.uniform(0.3, 0.8)
        c = place(r)
        if c is None:
            continue
        p, n, owner, kcount = _gravel_pile(rng, parts, terrain, c, r, rng.uniform(0.08, 0.35),
                                           rng.choice([0.012, 0.025, 0.045]), area_density)
        gravel_xyz.append(p); gravel_n.append(n); gravel_owner.append(owner)
    n_peb = int(extent * extent * rng.uniform(5, 25))
    pc = rng.uniform(0, extent, (n_peb, 2))
    ps = rng.uniform(0.008, 0.035, n_peb)
    pz = terrain.height(pc) + ps * rng.uniform(-0.3, 0.3, n_peb)
    pax = ps[:, None] * np.column_stack([np.ones(n_peb), rng.uniform(0.6, 1, n_peb), rng.uniform(0.4, 0.8, n_peb)])
    p, n, owner = _ellipsoids(rng, np.column_stack([pc, pz]), pax, area_density)
    ok = p[:, 2] > terrain.height(p[:, :2])
    gravel_xyz.append(p[ok]); gravel_n.append(n[ok]); gravel_owner.append(owner[ok])
    for gx, gn, go in zip(gravel_xyz, gravel_n, gravel_owner):
        cols = _gravel_colours(rng, int(go.max()) + 1, soil)
        parts.add(gx, gn, _lin(np.clip(cols[go] * rng.lognormal(0, 0.05, (len(go), 1)), 0, 255)), "gravel")

    # vegetation
    veg_field = _Fourier(rng, 2, 16, 0.2, 1.0, beta=2.0)
    n_clumps = int(extent * extent * 3.0 * veg)
    if n_clumps:
        cand = rng.uniform(0, extent, (n_clumps * 3, 2))
        w = np.exp(1.2 * veg_field(cand))
        cand = cand[rng.uniform(size=len(cand)) * w.max() < w][:n_clumps]
        # grass grows around rocks too (against the rock foot): nothing removes it there except the rock itself
        _grass(rng, parts, terrain, cand, spacing, dry=rng.uniform(0.1, 0.8))
    for _ in range(int(rng.poisson(2.0 * veg))):
        r = rng.uniform(0.25, 0.7)
        c = place(r * 0.7)
        if c is not None:
            _shrub(rng, parts, terrain, c, r)
    canopy_pts: list = []
    for _ in range(int(rng.poisson(1.2 * max(veg, 0.3)))):
        c = place(0.3)
        if c is not None:
            _tree(rng, parts, terrain, c, area_density, canopy_pts)
    if rng.uniform() < 0.5:
        c = place(0.6)
        if c is not None:
            _log(rng, parts, terrain, c, area_density)

    xyz, nrm, alb, sem, inst = parts.stack()

    # remove what lies inside rocks (soil under boulders, grass through them) and soil under pavements
    drop = np.zeros(len(xyz), bool)
    for s in solids:
        drop |= s.inside(xyz) & (inst != s.instance)
    for c, rad, ang in pavements:
        rel = xyz[:, :2] - c
        th = np.arctan2(rel[:, 1], rel[:, 0]) % (2 * np.pi)
        rmax = np.interp(th, np.r_[ang, 2 * np.pi], np.r_[rad, rad[0]])
        under = (np.hypot(rel[:, 0], rel[:, 1]) < rmax) & np.isin(sem, [_ID["soil"], _ID["grey_soil"],
                                                                        _ID["hard_soil"]])
        drop |= under
    keep = ~drop
    # the wall: soil behind an outcrop face is hidden
    xyz, nrm, alb, sem, inst = xyz[keep], nrm[keep], alb[keep], sem[keep], inst[keep]
    full_solid = xyz[~np.isin(sem, [_ID["grass"], _ID["shrub"], _ID["canopy"]])]
    foliage = xyz[np.isin(sem, [_ID["shrub"], _ID["canopy"]])]

    # ---- map density: dense near the path, sparse far, fewer points on faces turned away
    tree = cKDTree(path)
    dpath, ipath = tree.query(xyz)
    los = _unit(xyz - path[ipath])
    facing = -np.sum(los * nrm, axis=1)
    # LiDAR density ~ cos(incidence) / range^2, flattened by the many views a map accumulates
    w = 1.0 / (1.0 + (dpath / 1.6) ** 2) * np.where(facing > 0, 0.55 + 0.45 * facing, 0.35)
    w *= np.where(sem == _ID["canopy"], 0.25, 1.0)
    target = int(np.clip(100_000 * float(k["density"]) * rng.uniform(0.85, 1.15), 50_000, 150_000))
    lo_s, hi_s = 0.0, 50.0
    for _ in range(40):
        mid = 0.5 * (lo_s + hi_s)
        if np.minimum(1, mid * w).sum() > target:
            hi_s = mid
        else:
            lo_s = mid
    keep = rng.uniform(size=len(w)) < np.minimum(1, hi_s * w)
    xyz, nrm, alb, sem, inst, dpath = xyz[keep], nrm[keep], alb[keep], sem[keep], inst[keep], dpath[keep]

    # ---- key frames along the path; each point is coloured from a nearby frame
    n_frames = int(rng.integers(8, 16))
    cams = path[np.linspace(0, len(path) - 1, n_frames).astype(int)] + rng.normal(0, 0.03, (n_frames, 3))
    jitter = rng.normal(0, 0.25, xyz.shape)
    _, frame = cKDTree(cams).query(xyz + jitter)

    # ---- light
    el = np.radians(float(k["sun_elevation"]))
    az = np.radians(float(k["sun_azimuth"]) if k["sun_azimuth"] is not None else rng.uniform(0, 360))
    sun = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    vis = _sun_visibility(xyz, nrm, full_solid, foliage, sun)
    covered = rng.uniform(size=n_frames) < float(k["cloud_cover"])
    sun_gain = np.where(covered, rng.uniform(0.1, 0.35, n_frames), 1.0)[frame]
    strength = float(np.clip(k["shadow_strength"], 0, 1))
    sky = 0.08 + 0.9 * (1 - strength)  # sky irradiance relative to a sun-lit horizontal surface
    cosi = np.clip(np.sum(nrm * sun, axis=1), 0, 1)
    # thin things (grass blades, leaves) are lit from both sides: use |n.s|
    thin = np.isin(sem, [_ID["grass"], _ID["shrub"], _ID["canopy"]])
    cosi[thin] = np.abs(np.sum(nrm[thin] * sun, axis=1)) * 0.7 + 0.15
    sun_rgb = np.array([1.0, 0.96, 0.88])
    sky_rgb = np.array([0.80, 0.88, 1.05])
    direct = (cosi * vis * sun_gain / max(np.sin(el), 0.2))[:, None] * sun_rgb
    ambient = (sky * (0.6 + 0.4 * np.clip(nrm[:, 2], -1, 1)))[:, None] * sky_rgb
    radiance = alb * (direct + ambient)

    # ---- camera: per-frame auto exposure + white balance + response curve
    ev = float(k["exposure_variation"])
    lum = radiance.mean(axis=1)
    gains = np.array([0.18 / max(np.median(lum[frame == f]) if np.any(frame == f) else 0.18, 1e-4)
                      for f in range(n_frames)])
    gains *= rng.lognormal(0, 0.18 * ev, n_frames)
    wb = rng.lognormal(0, 0.05 * ev, (n_frames, 3))
    wb /= wb.mean(axis=1, keepdims=True)
    # soft boundaries between frame regions: blend the gains of the two nearest frames
    d2, f2 = cKDTree(cams).query(xyz + jitter, k=2)
    blend = np.clip(0.5 + (d2[:, 1] - d2[:, 0]) / 0.3, 0.5, 1.0)[:, None]
    g = gains[f2[:, 0]][:, None] * wb[f2[:, 0]] * blend + gains[f2[:, 1]][:, None] * wb[f2[:, 1]] * (1 - blend)
    linear = radiance * g
    srgb = np.clip(linear, 0, 1) ** (1 / _GAMMA)
    srgb = srgb + rng.normal(0, 0.012, srgb.shape)  # sensor noise
    rgb = np.clip(np.rint(255 * srgb), 0, 255).astype(np.uint8)

    # ---- camera-LiDAR misregistration (colour bleeding at silhouettes)
    mis = float(k["misregistration"])
    if mis > 0:
        # ~0.25-0.5 deg of camera-LiDAR rotation error per frame: ~1-2 cm at 2 m, more further away
        shift = rng.normal(0, 1.0 * mis, (n_frames, 2)) + rng.choice([-1, 1], (n_frames, 2)) * 0.8 * mis
        rgb = _zbuffer_bleed(xyz, rgb, frame, cams, shift, 0.25, rng)

    # ---- LiDAR: range noise along the line of sight, growing with range
    rel = xyz - cams[frame]
    rng_d = np.linalg.norm(rel, axis=1)
    sigma = float(min(k["range_noise"], 0.03)) * (0.3 + 0.7 * np.clip(rng_d / 5.0, 0, 1))
    xyz = xyz + _unit(rel) * (sigma * rng.normal(size=len(xyz)))[:, None] + rng.normal(0, 0.0015, xyz.shape)

    # ---- drift: patches where part of the points (another pass) is offset by 1-2 cm (double walls)
    drift = float(k["drift"])
    n_patch = int(rng.poisson(6 * drift)) if drift > 0 else 0
    for _ in range(n_patch):
        c = xyz[rng.integers(len(xyz))]
        r = rng.uniform(0.4, 1.3)
        m = np.flatnonzero((np.linalg.norm(xyz - c, axis=1) < r) & (rng.uniform(size=len(xyz)) < 0.5))
        off = _unit(rng.normal(size=3) * [1, 1, 0.6]) * rng.uniform(0.01, 0.02) * min(1.0, 0.5 + drift)
        xyz[m] += off
        rgb[m] = np.clip(rgb[m] * rng.uniform(0.88, 1.12), 0, 255).astype(np.uint8)

    # ---- stray points: dust, insects, mixed returns
    n_out = int(len(xyz) * rng.uniform(0.001, 0.004))
    o_xy = rng.uniform(0, extent, (n_out, 2))
    o_z = terrain.height(o_xy) + rng.uniform(0.05, 2.0, n_out)
    n_cl = int(rng.integers(5, 20))
    cl = np.column_stack([rng.uniform(0, extent, (n_cl, 2)), np.zeros(n_cl)])
    cl[:, 2] = terrain.height(cl[:, :2]) + rng.uniform(0.2, 1.5, n_cl)
    cl_pts = np.repeat(cl, 12, axis=0) + rng.normal(0, 0.05, (n_cl * 12, 3))
    out_xyz = np.vstack([np.column_stack([o_xy, o_z]), cl_pts])
    out_rgb = rng.integers(60, 230, (len(out_xyz), 3)).astype(np.uint8)
    xyz = np.vstack([xyz, out_xyz])
    rgb = np.vstack([rgb, out_rgb])
    sem = np.r_[sem, np.full(len(out_xyz), _ID["outlier"], np.uint8)]
    inst = np.r_[inst, np.full(len(out_xyz), -1, np.int32)]

    # ---- odometry frame: origin at the robot's start, a yaw of the world
    yaw = rng.uniform(0, 2 * np.pi)
    Rz = _rotation(yaw, 0.0, 0.0)
    origin = path[0] - [0, 0, 0.55]
    xyz = (xyz - origin) @ Rz.T
    path_out = (path - origin) @ Rz.T
    order = rng.permutation(len(xyz))
    xyz, rgb, sem, inst = xyz[order], rgb[order], sem[order], inst[order]
    label = np.isin(sem, _ROCK_IDS).astype(np.uint8)
    present = set(np.unique(inst[label == 1]).tolist())
    rocks = {i: r for i, r in rocks.items() if i in present}
    return HoldoutScene(ColoredCloud(xyz=xyz, rgb=rgb), label, sem, inst, rocks, k, path_out)


def make_scene(seed: int, **knobs) -> tuple[ColoredCloud, np.ndarray]:
    """A held-out field scene: (cloud with xyz + rgb only, label (N,) uint8, 1 = rock)."""
    scene = generate_scene(seed, **knobs)
    return scene.cloud, scene.label
