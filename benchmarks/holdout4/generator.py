"""holdout4: independent held-out FIELD scenes for rock segmentation (issue 9).

Written from general knowledge of field geology and of LiDAR / camera sensing, without reading
rocksight's segmentation code, its simulator or any other benchmark's generator. Every scene is a
pure function of ``(seed, VERSION)``: a terrain patch (10-30 m) built as triangle meshes, scanned by
ray casting (trimesh + embreex), with ground truth per point taken from the triangle each ray hit.

Scene = terrain heightfield (slope up to 20 deg, fBm relief, ditch, track ruts, soil mounds, surface
materials soil / track / litter / gravel ground) + rock bodies (Voronoi-cell angular blocks,
exfoliation domes, sedimentary ledges and cliff bands, half-buried river boulders, talus, tors,
glacial erratics, tabular slabs) + non-rock objects (grass blades, shrubs, trunks, fallen logs,
stumps, gravel / scree stones, water-worn pebbles, leaf litter). Sensors: spinning multi-beam
(16/32/64/128 beams with their vertical angle tables), a Livox-like non-repetitive rosette, and a
mapped multi-pose aggregate (several stations merged and voxelised with small registration error).
Range noise, beam divergence (mixed returns on depth edges), reflectance/range dropouts, colour
from a camera (albedo x sun / sky / cast shadow, colour cast, exposure per station, noise).

All coordinates are in a gravity-aligned world frame, z up, metres.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import trimesh
from scipy.spatial import HalfspaceIntersection
from trimesh.ray.ray_pyembree import RayMeshIntersector

VERSION = 1

# ---------------------------------------------------------------------------------------------
# classes and kinds

CLASSES = ("rock", "soil", "gravel", "grass", "shrub", "trunk", "log", "stump", "mound", "litter",
           "pebble", "track")
C = {name: i for i, name in enumerate(CLASSES)}
ROCK_KINDS = ("block", "slab", "boulder", "dome", "ledge", "tor", "erratic", "talus")
K = {name: i for i, name in enumerate(ROCK_KINDS)}
SCENE_TYPES = ("boulder_field", "talus_slope", "granite_dome", "sedimentary_ledges", "river_bar",
               "tors", "erratics_meadow", "forest_edge")
SENSORS = ("spin16", "spin32", "spin64", "spin128", "rosette", "mapped")

# vertical angle tables [deg]
BEAMS = {
    "spin16": np.arange(-15.0, 15.01, 2.0),                                     # VLP-16
    "spin32": np.linspace(-30.67, 10.67, 32),                                   # HDL-32E
    "spin64": np.concatenate([np.linspace(2.0, -8.33, 32),
                              np.linspace(-8.83, -24.33, 32)]),                # HDL-64E S2
    "spin128": np.linspace(-22.5, 22.5, 128),                                   # OS1-128
}
AZ_STEP = {"spin16": 0.2, "spin32": 0.16, "spin64": 0.17, "spin128": 0.35}     # [deg]

# lithologies: linear albedo RGB, NIR reflectance, speckle
LITHO = {
    "basalt": ((0.085, 0.085, 0.095), 0.07, 0.10),
    "granite": ((0.52, 0.49, 0.47), 0.35, 0.35),
    "pink_granite": ((0.58, 0.45, 0.41), 0.38, 0.35),
    "red_sandstone": ((0.50, 0.25, 0.15), 0.38, 0.12),
    "quartzite": ((0.78, 0.76, 0.72), 0.55, 0.08),
    "limestone": ((0.62, 0.59, 0.52), 0.45, 0.10),
    "greywacke": ((0.30, 0.31, 0.30), 0.20, 0.12),
    "gneiss": ((0.42, 0.40, 0.38), 0.28, 0.30),
}
LICHENS = ((0.62, 0.62, 0.30), (0.78, 0.48, 0.14), (0.55, 0.60, 0.52), (0.14, 0.26, 0.08))


@dataclasses.dataclass
class Scene:
    """One generated scene. ``xyz`` (N, 3) float64 m, world frame z up; ``rgb`` (N, 3) uint8 or None;
    ``cls`` (N,) uint8 index into CLASSES; ``inst`` (N,) int32 rock instance (-1 non-rock);
    ``kinds`` (n_inst,) int index into ROCK_KINDS; ``true_xyz`` (N, 3) the noise-free surface
    point of the primary hit; ``mixed`` (N,) bool a mixed (edge) return between two surfaces;
    ``meta`` description."""

    xyz: np.ndarray
    rgb: np.ndarray | None
    cls: np.ndarray
    inst: np.ndarray
    kinds: np.ndarray
    true_xyz: np.ndarray
    mixed: np.ndarray
    meta: dict
    mesh: trimesh.Trimesh | None = None
    face_cls: np.ndarray | None = None

    @property
    def is_rock(self) -> np.ndarray:
        return self.cls == C["rock"]


# ---------------------------------------------------------------------------------------------
# smooth noise (random Fourier features)

class Noise:
    """Smooth random field f(p) = sum a_k cos(w_k . p + phi_k), unit-ish amplitude, in 2 or 3-D."""

    def __init__(self, rng, dim, fmin, fmax, n=24, beta=1.5):
        f = np.exp(rng.uniform(np.log(fmin), np.log(fmax), n))
        d = rng.normal(size=(n, dim))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        self.w = (2 * np.pi * f)[:, None] * d
        self.phi = rng.uniform(0, 2 * np.pi, n)
        a = f ** (-beta)
        self.a = a / np.sqrt(0.5 * np.sum(a ** 2))

    def __call__(self, p):
        return np.cos(p @ self.w.T + self.phi) @ self.a


# ---------------------------------------------------------------------------------------------
# mesh assembly

class Builder:
    """Collects triangle meshes with per-face class, rock instance and material."""

    def __init__(self):
        self.V, self.F, self.cls, self.inst, self.mat = [], [], [], [], []
        self.nv = 0
        self.materials = []   # (albedo rgb, nir, speckle, wet)
        self.kinds = []

    def material(self, albedo, nir, speckle=0.1, wet=False):
        self.materials.append((np.asarray(albedo, float), float(nir), float(speckle), bool(wet)))
        return len(self.materials) - 1

    def rock_instance(self, kind):
        self.kinds.append(K[kind])
        return len(self.kinds) - 1

    def add(self, V, F, cls, mat, inst=-1):
        F = np.asarray(F, np.int64)
        if len(F) == 0:
            return
        self.V.append(np.asarray(V, float))
        self.F.append(F + self.nv)
        self.nv += len(V)
        n = len(F)
        self.cls.append(np.broadcast_to(np.asarray(cls, np.uint8), (n,)).copy())
        self.inst.append(np.broadcast_to(np.asarray(inst, np.int32), (n,)).copy())
        self.mat.append(np.broadcast_to(np.asarray(mat, np.int32), (n,)).copy())

    def build(self):
        mesh = trimesh.Trimesh(np.concatenate(self.V), np.concatenate(self.F), process=False)
        return (mesh, np.concatenate(self.cls), np.concatenate(self.inst), np.concatenate(self.mat))


def grid_faces(nx, ny):
    i = np.arange(nx - 1)[:, None]
    j = np.arange(ny - 1)[None, :]
    a = (i * ny + j).ravel()
    b = a + ny
    return np.concatenate([np.stack([a, b, a + 1], 1), np.stack([a + 1, b, b + 1], 1)])


def rotation_matrices(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], 1)


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def subdivide_to(V, F, max_edge):
    for _ in range(8):
        e = np.linalg.norm(V[F[:, [1, 2, 0]]] - V[F], axis=2).max()
        if e <= max_edge:
            break
        V, F = trimesh.remesh.subdivide(V, F)
    return V, F


def displace(V, F, rng, amp_low, amp_fine, scale):
    m = trimesh.Trimesh(V, F, process=False)
    n = m.vertex_normals
    low = Noise(rng, 3, 0.5 / scale, 3.0 / scale, n=16)
    fine = Noise(rng, 3, 4.0 / scale, 25.0 / scale, n=24, beta=1.0)
    return V + n * (amp_low * low(V) + amp_fine * fine(V))[:, None]


# ---------------------------------------------------------------------------------------------
# terrain

class Terrain:
    def __init__(self, rng, half, slope_deg, relief, ditch, track, n_mounds):
        self.half = half
        az = rng.uniform(0, 2 * np.pi)
        self.down = np.array([np.cos(az), np.sin(az)])
        self.g = np.tan(np.radians(slope_deg)) * -self.down    # height gradient (rises uphill)
        self.fbm = Noise(rng, 2, 0.03, 0.6, n=32, beta=1.6)
        self.micro = Noise(rng, 2, 1.0, 4.0, n=24, beta=1.0)
        self.relief = relief
        self.ditch = None
        if ditch:
            p0 = rng.uniform(-0.3, 0.3, 2) * half
            a = rng.uniform(0, np.pi)
            self.ditch = (p0, np.array([-np.sin(a), np.cos(a)]), rng.uniform(0.25, 0.6),
                          rng.uniform(0.5, 1.1), Noise(rng, 1, 0.05, 0.3, n=8))
        self.track = None
        if track:
            p0 = rng.uniform(-0.4, 0.4, 2) * half
            a = rng.uniform(0, np.pi)
            self.track = (p0, np.array([-np.sin(a), np.cos(a)]), rng.uniform(1.4, 1.8),
                          rng.uniform(0.05, 0.12), Noise(rng, 1, 0.03, 0.2, n=8))
        self.mounds = []
        for _ in range(n_mounds):
            c = rng.uniform(-0.85, 0.85, 2) * half
            # loose soil stands at its angle of repose at most: the profile's steepest slope is
            # 1.25 h / r, so h <= 0.45 r keeps it near 30 deg, the lumps add up to ~10 deg
            r = rng.uniform(0.5, 1.6)
            h = min(rng.uniform(0.2, 0.7), 0.45 * r)
            self.mounds.append((c, r, h, Noise(rng, 2, 0.8, 2.5, n=12)))
        self.litter = Noise(rng, 2, 0.05, 0.4, n=16)
        self.gravelf = Noise(rng, 2, 0.05, 0.4, n=16)

    def _line(self, line, xy):
        p0, nrm, *_ = line
        return (xy - p0) @ nrm

    def mound_height(self, xy):
        h = np.zeros(len(xy))
        for c, r, hh, lump in self.mounds:
            d2 = np.sum((xy - c) ** 2, axis=1) / r ** 2
            bump = hh * np.exp(-1.6 * d2 ** 1.3) * (1 + 0.08 * lump(xy))
            h = np.maximum(h, np.where(d2 < 4, bump, 0.0))
        return h

    def base(self, xy):
        z = xy @ self.g + self.relief * self.fbm(xy) + 0.012 * self.micro(xy)
        if self.ditch is not None:
            _, nrm, depth, width, wig = self.ditch
            d = self._line(self.ditch, xy) + 0.6 * wig(xy @ np.array([nrm[1], -nrm[0]])[:, None])
            z = z - depth * np.exp(-(d / width) ** 2)
        if self.track is not None:
            _, nrm, gauge, depth, wig = self.track
            d = self._line(self.track, xy) + 0.3 * wig(xy @ np.array([nrm[1], -nrm[0]])[:, None])
            rut = np.exp(-((np.abs(d) - gauge / 2) / 0.14) ** 2)
            z = z - depth * rut - 0.03 * (np.abs(d) < gauge / 2 + 0.3)
        return z

    def height(self, xy):
        xy = np.atleast_2d(xy)
        return self.base(xy) + self.mound_height(xy)

    def material_class(self, xy):
        cls = np.full(len(xy), C["soil"], np.uint8)
        cls[self.gravelf(xy) > self.gravel_thr] = C["gravel"]
        cls[self.litter(xy) > self.litter_thr] = C["litter"]
        if self.track is not None:
            d = np.abs(self._line(self.track, xy))
            cls[d < self.track[2] / 2 + 0.35] = C["track"]
        cls[self.mound_height(xy) > 0.03] = C["mound"]
        return cls

    def mesh(self, b, mats, spacing=0.1, margin=1.5):
        n = int(np.ceil(2 * (self.half + margin) / spacing)) + 1
        x = np.linspace(-self.half - margin, self.half + margin, n)
        X, Y = np.meshgrid(x, x, indexing="ij")
        xy = np.stack([X.ravel(), Y.ravel()], 1)
        V = np.column_stack([xy, self.height(xy)])
        F = grid_faces(n, n)
        cen = V[F].mean(axis=1)[:, :2]
        cls = self.material_class(cen)
        mat = np.array([mats[c] for c in range(len(CLASSES))], np.int32)[cls]
        b.add(V, F, 0, 0)
        b.cls[-1][:] = cls
        b.mat[-1][:] = mat


# ---------------------------------------------------------------------------------------------
# rock shapes (local frame, base near z=0)

def voronoi_block(rng, dims, max_edge):
    """A convex polyhedral cell (a joint-bounded / Voronoi-fractured block): the intersection of
    random half-spaces around an ellipsoid of semi-axes dims/2."""
    n = rng.integers(9, 17)
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.vstack([nrm, np.eye(3), -np.eye(3)])
    semi = np.asarray(dims) / 2
    d = np.sqrt(np.sum((nrm * semi) ** 2, axis=1)) * rng.uniform(0.72, 1.0, len(nrm))
    d[-6:] = np.concatenate([semi, semi]) * 1.0
    hs = HalfspaceIntersection(np.column_stack([nrm, -d]), np.zeros(3))
    hull = trimesh.convex.convex_hull(hs.intersections)
    V, F = subdivide_to(np.asarray(hull.vertices), np.asarray(hull.faces), max_edge)
    return V, F


def rounded_boulder(rng, semi, roughness, subdiv=4):
    ico = trimesh.creation.icosphere(subdivisions=subdiv)
    d = np.asarray(ico.vertices)
    low = Noise(rng, 3, 0.4, 1.5, n=12)
    fine = Noise(rng, 3, 3.0, 10.0, n=16, beta=1.0)
    r = 1 + roughness * low(d) + 0.15 * roughness * fine(d)
    return d * r[:, None] * np.asarray(semi), np.asarray(ico.faces)


def superellipsoid(rng, semi, eps, subdiv=4):
    ico = trimesh.creation.icosphere(subdivisions=subdiv)
    d = np.asarray(ico.vertices)
    v = np.sign(d) * np.abs(d) ** eps
    fine = Noise(rng, 3, 2.0, 8.0, n=16, beta=1.0)
    v = v * (1 + 0.02 * fine(d))[:, None]
    return v * np.asarray(semi), np.asarray(ico.faces)


# ---------------------------------------------------------------------------------------------
# scene builder

class SceneBuilder:
    def __init__(self, seed):
        self.rng = np.random.default_rng([VERSION, 20261217, seed])
        self.seed = seed
        self.b = Builder()
        self.occupied = []   # (xy, radius)

    # -- placement
    def free_spot(self, radius, region=None, tries=60, allow_overlap=False):
        rng = self.rng
        half = self.half
        for _ in range(tries):
            if region is None and rng.random() < 0.6:   # most rocks where the robot stands and looks
                a, r = rng.uniform(0, 2 * np.pi), rng.uniform(radius + 1.5, radius + 8.0)
                xy = self.sensor_xy + r * np.array([np.cos(a), np.sin(a)])
            elif region is None:
                xy = rng.uniform(-half * 0.92, half * 0.92, 2)
            else:
                xy = region()
            if np.any(np.abs(xy) > half * 0.97):
                continue
            if np.linalg.norm(xy - self.sensor_xy) < radius + 1.2:
                continue
            if not allow_overlap and any(np.linalg.norm(xy - o) < radius + r for o, r in self.occupied):
                continue
            self.occupied.append((xy, radius))
            return xy
        return None

    # -- rocks
    def add_rock(self, V_local, F, kind, litho, xy, bury, yaw=None, wet=False, bottom_z=None):
        """V_local is centred at its bounding box; set the bottom at ground - bury * height."""
        rng = self.rng
        R = rot_z(rng.uniform(0, 2 * np.pi) if yaw is None else yaw)
        V = V_local @ R.T
        zmin, zmax = V[:, 2].min(), V[:, 2].max()
        foot = V[:, :2] + xy
        g = self.terrain.height(foot)
        gz = np.percentile(g, 30)
        zb = gz - bury * (zmax - zmin) if bottom_z is None else bottom_z
        V = V + np.array([xy[0], xy[1], zb - zmin])
        inst = self.b.rock_instance(kind)
        self.b.add(V, F, C["rock"], self.rock_mat(litho, wet), inst)
        return inst, V

    def rock_mat(self, litho, wet=False):
        key = (litho, wet)
        if key not in self.litho_mats:
            alb, nir, sp = LITHO[litho]
            alb = np.asarray(alb) * self.rng.uniform(0.85, 1.15)
            if wet:
                alb = alb ** 1.25 * 0.65
                nir = nir * 0.45
            self.litho_mats[key] = self.b.material(alb, nir, sp, wet)
        return self.litho_mats[key]

    def block(self, size, litho, kind="block", xy=None, bury=None, flat=1.0, wet=False):
        rng = self.rng
        dims = size * np.array([1.0, rng.uniform(0.6, 1.0), rng.uniform(0.45, 0.95) * flat])
        V, F = voronoi_block(rng, dims, max_edge=max(0.035, size / 14))
        V = displace(V, F, rng, 0.012 * size, 0.004, size)
        V -= (V.max(0) + V.min(0)) / 2
        if xy is None:
            xy = self.free_spot(size * 0.55)
            if xy is None:
                return None
        return self.add_rock(V, F, kind, litho, xy, rng.uniform(0.05, 0.25) if bury is None else bury,
                             wet=wet)

    def boulder(self, size, litho, kind="boulder", xy=None, bury=None, roughness=0.08, wet=False,
                flat=None):
        rng = self.rng
        flat = rng.uniform(0.5, 0.85) if flat is None else flat
        semi = size / 2 * np.array([1.0, rng.uniform(0.65, 1.0), flat])
        V, F = rounded_boulder(rng, semi, roughness, subdiv=4 if size < 1.5 else 5)
        if xy is None:
            xy = self.free_spot(size * 0.5)
            if xy is None:
                return None
        return self.add_rock(V, F, kind, litho, xy, rng.uniform(0.3, 0.6) if bury is None else bury,
                             wet=wet)

    def relief_rock(self, rel_fn, x0, x1, y0, y1, spacing, kind, litho, soil_fn=None):
        """A rock body as a heightfield above the terrain: z = ground + rel; rel < 0 is buried."""
        nx = int((x1 - x0) / spacing) + 1
        ny = int((y1 - y0) / spacing) + 1
        X, Y = np.meshgrid(np.linspace(x0, x1, nx), np.linspace(y0, y1, ny), indexing="ij")
        xy = np.stack([X.ravel(), Y.ravel()], 1)
        rel = rel_fn(xy)
        V = np.column_stack([xy, self.terrain.height(xy) + rel])
        F = grid_faces(nx, ny)
        keep = rel[F].max(axis=1) > -0.03
        F = F[keep]
        inst = self.b.rock_instance(kind)
        mat = self.rock_mat(litho)
        self.b.add(V, F, C["rock"], mat, inst)
        if soil_fn is not None:   # faces of the body covered by soil (plateau tops)
            cen = V[F].mean(axis=1)[:, :2]
            soil = soil_fn(cen)
            self.b.cls[-1][soil] = C["soil"]
            self.b.inst[-1][soil] = -1
            self.b.mat[-1][soil] = self.mats[C["soil"]]
        return inst

    def dome(self, litho):
        rng = self.rng
        R = rng.uniform(2.5, min(6.0, self.half * 0.45))
        H = rng.uniform(0.5, 1.6)
        xy0 = self.free_spot(R * 0.9, tries=200, allow_overlap=False)
        if xy0 is None:
            return None
        sheet_t = rng.uniform(0.12, 0.3)
        sect = Noise(rng, 2, 0.1, 0.5, n=8)
        rough = Noise(rng, 2, 1.0, 6.0, n=16, beta=1.0)
        ell = np.array([1.0, rng.uniform(0.6, 1.0)])
        a = rng.uniform(0, np.pi)
        Rz = rot_z(a)[:2, :2]

        def rel(xy):
            q = ((xy - xy0) @ Rz) / ell
            r = np.linalg.norm(q, axis=1) / R
            z = H * np.clip(1 - r ** 2, 0, None) ** 0.8
            s = z / sheet_t                     # exfoliation sheets: terraces where peeled
            peeled = sect(xy / R) > 0.2
            zs = sheet_t * (np.floor(s) + np.clip((s - np.floor(s)) * 4 - 3, 0, 1))
            z = np.where(peeled, 0.35 * z + 0.65 * zs, z)
            z = z + 0.008 * rough(xy)
            return np.where(r < 1, z, -0.3 * (r - 1) * R - 0.02) - 0.04
        return self.relief_rock(rel, xy0[0] - R * 1.1, xy0[0] + R * 1.1, xy0[1] - R * 1.1,
                                xy0[1] + R * 1.1, 0.06, "dome", litho)

    def ledges(self, litho, cliff=False):
        """Layered sedimentary ledges / a small cliff band rising uphill across part of the patch."""
        rng = self.rng
        half = self.half
        up = -self.terrain.down
        side = np.array([-up[1], up[0]])
        u0 = rng.uniform(0.0, 0.35) * half
        n_beds = rng.integers(2, 5) if not cliff else rng.integers(3, 7)
        thick = rng.uniform(0.15, 0.55, n_beds) * (1.6 if cliff else 1.0)
        tread = rng.uniform(0.3, 1.4, n_beds) * (0.5 if cliff else 1.0)
        steps = u0 + np.concatenate([[0], np.cumsum(tread[:-1])])
        length = rng.uniform(0.5, 0.9) * 2 * half
        vc = rng.uniform(-0.2, 0.2) * half
        edge_w = Noise(rng, 1, 0.1, 0.8, n=10)
        rough = Noise(rng, 2, 1.0, 6.0, n=16, beta=1.0)
        width_top = rng.uniform(0.4, 1.5)
        top_u = steps[-1] + width_top
        self.occupied.append((up * (u0 + 1.5), 2.0))

        def rel(xy):
            u = xy @ up
            v = xy @ side - vc
            wig = 0.25 * edge_w(v[:, None])
            z = np.zeros(len(xy))
            for k in range(n_beds):
                z += thick[k] * np.clip((u - steps[k] + wig * (1 + 0.3 * k)) / 0.05 + 0.5, 0, 1)
            env = np.clip((length / 2 - np.abs(v)) / 1.0, 0, 1)
            z = z * env + 0.01 * rough(xy) - 0.05
            return z

        def soil(xy):
            return (xy @ up) > top_u + 0.25 * edge_w((xy @ side - vc)[:, None])
        corners = np.array([[a, c] for a in (-half - 1, half + 1) for c in (-half - 1, half + 1)])
        x0, y0 = corners.min(0)
        x1, y1 = corners.max(0)
        return self.relief_rock(rel, x0, x1, y0, y1, 0.05, "ledge", litho, soil_fn=soil)

    def tor(self, litho):
        rng = self.rng
        base = rng.uniform(1.2, 2.4)
        xy = self.free_spot(base * 0.8, tries=100)
        if xy is None:
            return
        top = None
        yaw = rng.uniform(0, np.pi)
        for k in range(rng.integers(2, 5)):
            w = base * rng.uniform(0.6, 1.0) * (0.85 ** k)
            semi = np.array([w / 2, w / 2 * rng.uniform(0.6, 1.0), w / 2 * rng.uniform(0.35, 0.6)])
            V, F = superellipsoid(rng, semi, rng.uniform(0.25, 0.45))
            off = rng.normal(0, 0.08 * w, 2) if k else np.zeros(2)
            bottom = None if top is None else top - 0.04 * semi[2]
            _, Vw = self.add_rock(V, F, "tor", litho, xy + off, bury=0.15, yaw=yaw + rng.normal(0, 0.3),
                                  bottom_z=bottom)
            top = Vw[:, 2].max()

    # -- non-rock objects
    def stones(self, n, size_lo, size_hi, region, cls, flat=(0.5, 0.9), litho_cols=None):
        """n small stones (gravel / scree / pebbles), instanced low-poly ellipsoids, vectorised."""
        rng = self.rng
        if n <= 0:
            return
        ico = trimesh.creation.icosphere(subdivisions=1)
        d = np.asarray(ico.vertices)
        f = np.asarray(ico.faces)
        xy = region(n)
        size = np.exp(rng.uniform(np.log(size_lo), np.log(size_hi), n))
        semi = size[:, None] / 2 * np.column_stack([np.ones(n), rng.uniform(0.6, 1.0, n),
                                                     rng.uniform(*flat, n)])
        jag = 1 + 0.18 * rng.uniform(-1, 1, (n, len(d))) * (cls != C["pebble"])
        Vl = d[None] * semi[:, None, :] * jag[..., None]
        R = rotation_matrices(rng, n) if cls != C["pebble"] else np.stack(
            [rot_z(a) for a in rng.uniform(0, 2 * np.pi, n)])
        Vw = np.einsum("nij,nvj->nvi", R, Vl)
        g = self.terrain.height(xy)
        Vw = Vw + np.column_stack([xy, g - 0.35 * semi[:, 2] * 2 * 0.5])[:, None, :]
        F = (f[None] + (np.arange(n) * len(d))[:, None, None]).reshape(-1, 3)
        if litho_cols is None:
            litho_cols = [LITHO[k] for k in LITHO]
        mats = [self.b.material(np.asarray(a) * 0.95, nir, sp) for a, nir, sp in litho_cols]
        which = rng.integers(0, len(mats), n)
        self.b.add(Vw.reshape(-1, 3), F, cls, 0)
        self.b.mat[-1][:] = np.repeat(np.asarray(mats)[which], len(f))

    def grass(self, centre, radius, density, dry):
        rng = self.rng
        area = np.pi * radius ** 2
        n = int(min(density * area, 60000))
        r = radius * np.sqrt(rng.uniform(0, 1, n)) * (1 + 0.25 * rng.normal(size=n))
        a = rng.uniform(0, 2 * np.pi, n)
        xy = centre + np.column_stack([r * np.cos(a), r * np.sin(a)])
        xy = xy[np.all(np.abs(xy) < self.half + 0.5, axis=1)]
        n = len(xy)
        g = self.terrain.height(xy)
        h = rng.uniform(0.04, 0.35 if not dry else 0.5, n)
        yaw = rng.uniform(0, 2 * np.pi, n)
        w = rng.uniform(0.004, 0.01, n)
        lean = rng.uniform(0, 0.5, n) * h
        bdir = np.column_stack([np.cos(yaw), np.sin(yaw)])
        ldir = np.column_stack([-np.sin(yaw), np.cos(yaw)])
        p0 = np.column_stack([xy - bdir * w[:, None], g - 0.01])
        p1 = np.column_stack([xy + bdir * w[:, None], g - 0.01])
        p2 = np.column_stack([xy + ldir * lean[:, None], g + h])
        V = np.stack([p0, p1, p2], 1).reshape(-1, 3)
        F = np.arange(3 * n).reshape(-1, 3)
        col = (0.50, 0.45, 0.26) if dry else (0.14, 0.30, 0.07)
        m = self.b.material(np.asarray(col) * self.rng.uniform(0.85, 1.15), 0.5, 0.3)
        self.b.add(V, F, C["grass"], m)

    def shrub(self, xy=None):
        rng = self.rng
        semi = np.array([rng.uniform(0.3, 0.9), rng.uniform(0.3, 0.9), rng.uniform(0.3, 0.9)])
        if xy is None:
            xy = self.free_spot(semi[:2].max())
            if xy is None:
                return
        g = self.terrain.height(xy[None])[0]
        n = int(rng.uniform(1500, 4000) * semi.prod() / 0.1 + 800)
        n = min(n, 9000)
        d = rng.normal(size=(n, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        rad = rng.uniform(0.55, 1.0, n) ** 0.5
        c = d * rad[:, None] * semi + np.array([xy[0], xy[1], g + semi[2] * 0.95])
        s = rng.uniform(0.015, 0.045, n)
        R = rotation_matrices(rng, n)
        tri = np.array([[0, 0, 0], [1, 0, 0], [0.5, 0.9, 0]])
        V = c[:, None, :] + np.einsum("nij,vj->nvi", R, tri) * s[:, None, None]
        F = np.arange(3 * n).reshape(-1, 3)
        col = [(0.07, 0.17, 0.05), (0.16, 0.20, 0.08), (0.30, 0.22, 0.12)][rng.integers(3)]
        m = self.b.material(col, 0.45, 0.35)
        self.b.add(V.reshape(-1, 3), F, C["shrub"], m)
        for _ in range(rng.integers(2, 6)):   # stems
            top = c[rng.integers(n)]
            self.cylinder(np.array([xy[0], xy[1], g - 0.05]), top, 0.01, C["shrub"], m, sections=6,
                          n_len=4)

    def cylinder(self, p0, p1, radius, cls, mat, sections=20, n_len=None, bark=0.0, flare=0.0,
                 caps=True):
        rng = self.rng
        axis = p1 - p0
        L = np.linalg.norm(axis)
        a = axis / L
        tmp = np.array([1.0, 0, 0]) if abs(a[0]) < 0.9 else np.array([0, 1.0, 0])
        e1 = np.cross(a, tmp)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(a, e1)
        n_len = n_len or max(2, int(L / 0.05))
        th = np.linspace(0, 2 * np.pi, sections, endpoint=False)
        s = np.linspace(0, 1, n_len)
        S, TH = np.meshgrid(s, th, indexing="ij")
        r = radius * np.ones_like(S)
        if bark > 0:
            r = r * (1 + bark * rng.uniform(-1, 1, r.shape) + bark * np.cos(TH * 17 + rng.uniform(0, 6)))
        if flare > 0:
            r = r * (1 + flare * np.exp(-S * L / 0.25))
        P = (p0 + S[..., None] * axis + r[..., None] * (np.cos(TH)[..., None] * e1
                                                         + np.sin(TH)[..., None] * e2))
        V = P.reshape(-1, 3)
        i = np.arange(n_len - 1)[:, None]
        j = np.arange(sections)[None, :]
        a0 = (i * sections + j).ravel()
        a1 = (i * sections + (j + 1) % sections).ravel()
        b0 = a0 + sections
        b1 = a1 + sections
        F = np.concatenate([np.stack([a0, b0, a1], 1), np.stack([a1, b0, b1], 1)])
        if caps:
            c0 = len(V)
            V = np.vstack([V, p0, p1])
            last = (n_len - 1) * sections
            F = np.concatenate([F, np.stack([np.full(sections, c0), (j[0] + 1) % sections, j[0]], 1),
                                np.stack([np.full(sections, c0 + 1), last + j[0],
                                          last + (j[0] + 1) % sections], 1)])
        self.b.add(V, F, cls, mat)

    def trunk(self):
        rng = self.rng
        r = rng.uniform(0.1, 0.4)
        xy = self.free_spot(r + 0.3)
        if xy is None:
            return
        g = self.terrain.height(xy[None])[0]
        H = rng.uniform(4, 9)
        tilt = rng.normal(0, 0.04, 2)
        m = self.b.material([(0.22, 0.18, 0.14), (0.42, 0.41, 0.38), (0.30, 0.26, 0.22)][rng.integers(3)],
                            0.4, 0.3)
        self.cylinder(np.array([xy[0], xy[1], g - 0.2]), np.array([xy[0] + tilt[0] * H,
                                                                    xy[1] + tilt[1] * H, g + H]),
                      r, C["trunk"], m, sections=28, bark=0.04, flare=0.4)

    def stump(self):
        rng = self.rng
        r = rng.uniform(0.15, 0.4)
        xy = self.free_spot(r + 0.2)
        if xy is None:
            return
        g = self.terrain.height(xy[None])[0]
        H = rng.uniform(0.2, 0.7)
        m = self.b.material((0.33, 0.26, 0.18), 0.4, 0.3)
        self.cylinder(np.array([xy[0], xy[1], g - 0.2]), np.array([xy[0], xy[1], g + H]), r,
                      C["stump"], m, sections=28, bark=0.05, flare=0.3)

    def log(self):
        rng = self.rng
        r = rng.uniform(0.08, 0.35)
        L = rng.uniform(1.2, 5.0)
        xy = self.free_spot(L / 2)
        if xy is None:
            return
        a = rng.uniform(0, np.pi)
        d = np.array([np.cos(a), np.sin(a)]) * L / 2
        e = np.array([xy - d, xy + d])
        g = self.terrain.height(e)
        p0 = np.array([e[0, 0], e[0, 1], g[0] + r * 0.75])
        p1 = np.array([e[1, 0], e[1, 1], g[1] + r * 0.75])
        col = [(0.45, 0.43, 0.39), (0.28, 0.21, 0.15), (0.36, 0.30, 0.24)][rng.integers(3)]
        m = self.b.material(col, 0.45, 0.25)
        self.cylinder(p0, p1, r, C["log"], m, sections=24, bark=0.03)

    def litter(self, n):
        """Leaves lying on the ground (a few mm above it), in the litter areas."""
        rng = self.rng
        xy = rng.uniform(-self.half, self.half, (n * 3, 2))
        xy = xy[self.terrain.litter(xy) > self.terrain.litter_thr - 0.2][:n]
        n = len(xy)
        g = self.terrain.height(xy) + 0.008
        s = rng.uniform(0.02, 0.06, n)
        a = rng.uniform(0, 2 * np.pi, n)
        tri = np.array([[0, 0], [1, 0.3], [0.4, 1.0]])
        ca, sa = np.cos(a), np.sin(a)
        Rl = np.stack([np.stack([ca, -sa], -1), np.stack([sa, ca], -1)], 1)
        V2 = xy[:, None, :] + np.einsum("nij,vj->nvi", Rl, tri) * s[:, None, None]
        V = np.concatenate([V2, np.repeat(g[:, None, None], 3, 1)], axis=2).reshape(-1, 3)
        F = np.arange(3 * n).reshape(-1, 3)
        m = self.b.material((0.38, 0.22, 0.09), 0.45, 0.4)
        self.b.add(V, F, C["litter"], m)

    # -- whole scene
    def build(self):
        rng = self.rng
        stype = SCENE_TYPES[self.seed % len(SCENE_TYPES)]
        sensor = SENSORS[(self.seed * 5 + self.seed // len(SCENE_TYPES)) % len(SENSORS)]
        self.stype, self.sensor = stype, sensor
        self.half = rng.uniform(5.0, 14.0) if sensor != "mapped" else rng.uniform(9.0, 15.0)
        slope = {"talus_slope": rng.uniform(12, 20), "river_bar": rng.uniform(0, 3),
                 "sedimentary_ledges": rng.uniform(3, 12)}.get(stype, rng.uniform(0, 14))
        self.terrain = Terrain(rng, self.half, slope, relief=rng.uniform(0.05, 0.35),
                               ditch=stype in ("river_bar", "erratics_meadow") or rng.random() < 0.25,
                               track=rng.random() < 0.4,
                               n_mounds=rng.integers(0, 4) if stype != "river_bar" else 0)
        t = self.terrain
        t.gravel_thr = {"talus_slope": 0.0, "river_bar": -0.3}.get(stype, 1.2)
        t.litter_thr = {"forest_edge": -0.2, "river_bar": 9.0}.get(stype, 1.0 if rng.random() < 0.5 else 9)
        self.litho_mats = {}
        soil_col = np.array([(0.30, 0.22, 0.15), (0.17, 0.13, 0.10), (0.42, 0.33, 0.24),
                             (0.45, 0.28, 0.18)][rng.integers(4)])
        self.mats = {
            C["soil"]: self.b.material(soil_col, 0.28, 0.25),
            C["gravel"]: self.b.material((0.40, 0.37, 0.33), 0.3, 0.6),
            C["mound"]: self.b.material(soil_col * 1.2, 0.3, 0.3),
            C["litter"]: self.b.material((0.36, 0.23, 0.11), 0.45, 0.5),
            C["track"]: self.b.material(soil_col * 1.25 + 0.04, 0.32, 0.2),
        }
        for c in range(len(CLASSES)):
            self.mats.setdefault(c, self.mats[C["soil"]])
        t.mesh(self.b, self.mats)

        # sensor station(s) first, so objects keep off the robot
        self.sensor_xy = rng.uniform(-0.3, 0.3, 2) * self.half
        lith = list(LITHO)
        main_litho = {"granite_dome": rng.choice(["granite", "pink_granite"]),
                      "sedimentary_ledges": rng.choice(["red_sandstone", "limestone"]),
                      "tors": rng.choice(["granite", "pink_granite", "gneiss"]),
                      "talus_slope": rng.choice(["basalt", "quartzite", "greywacke", "limestone"]),
                      }.get(stype, rng.choice(lith))
        other = lambda: rng.choice(lith)
        area = (2 * self.half) ** 2
        H = self.half

        def uniform_region(n=None):
            return rng.uniform(-H, H, (n, 2)) if n is not None else rng.uniform(-H, H, 2)

        if stype == "boulder_field":
            for _ in range(int(rng.uniform(0.04, 0.09) * area)):
                s = np.exp(rng.uniform(np.log(0.3), np.log(1.6)))
                (self.block if rng.random() < 0.6 else self.boulder)(s, main_litho if rng.random() < 0.7
                                                                     else other())
            for _ in range(rng.integers(1, 4)):
                self.block(rng.uniform(0.8, 1.6), main_litho, kind="slab", flat=0.25)
            for _ in range(rng.integers(2, 5)):
                self.grass(uniform_region(), rng.uniform(1, 3), rng.uniform(300, 900), rng.random() < 0.5)
            for _ in range(rng.integers(1, 5)):
                self.shrub()
            self.stones(int(area * 3), 0.02, 0.14, uniform_region, C["gravel"])
        elif stype == "talus_slope":
            self.ledges(main_litho, cliff=True)
            up = -t.down
            for _ in range(int(rng.uniform(0.1, 0.2) * area)):
                s = np.exp(rng.uniform(np.log(0.28), np.log(1.5)))
                self.block(s, main_litho, kind="talus", bury=rng.uniform(0.0, 0.2))
            self.stones(int(area * rng.uniform(20, 40)), 0.03, 0.16,
                        lambda n: rng.uniform(-H, H, (n, 2)), C["gravel"],
                        litho_cols=[LITHO[main_litho]] * 3 + [LITHO[other()]])
            for _ in range(rng.integers(0, 3)):
                self.shrub()
            self.grass(up * rng.uniform(-H, 0), rng.uniform(1, 2.5), 500, True)
        elif stype == "granite_dome":
            self.dome(main_litho)
            for _ in range(rng.integers(3, 9)):   # spalled slabs and corestones
                if rng.random() < 0.5:
                    self.block(rng.uniform(0.5, 1.6), main_litho, kind="slab", flat=0.3)
                else:
                    self.boulder(rng.uniform(0.4, 1.4), main_litho, roughness=0.05, bury=rng.uniform(0.1, 0.4))
            for _ in range(rng.integers(3, 7)):
                self.grass(uniform_region(), rng.uniform(1, 3), rng.uniform(300, 1000), rng.random() < 0.6)
            for _ in range(rng.integers(2, 6)):
                self.shrub()
            self.stones(int(area * 4), 0.02, 0.1, uniform_region, C["gravel"],
                        litho_cols=[LITHO[main_litho]])
        elif stype == "sedimentary_ledges":
            self.ledges(main_litho, cliff=rng.random() < 0.5)
            for _ in range(rng.integers(3, 9)):
                self.block(rng.uniform(0.4, 1.5), main_litho, kind="slab", flat=rng.uniform(0.2, 0.4))
            for _ in range(rng.integers(2, 6)):
                self.shrub()
            for _ in range(rng.integers(2, 5)):
                self.grass(uniform_region(), rng.uniform(1, 3), rng.uniform(300, 800), True)
            self.stones(int(area * 4), 0.02, 0.12, uniform_region, C["gravel"],
                        litho_cols=[LITHO[main_litho]])
        elif stype == "river_bar":
            wet_line = np.percentile(t.height(uniform_region(400)), 30)
            for _ in range(int(rng.uniform(0.05, 0.1) * area)):
                s = np.exp(rng.uniform(np.log(0.3), np.log(1.4)))
                xy = self.free_spot(s * 0.5)
                if xy is None:
                    continue
                wet = t.height(xy[None])[0] < wet_line
                self.boulder(s, rng.choice(lith), xy=xy, bury=rng.uniform(0.35, 0.65),
                             roughness=0.04, wet=wet)
            self.stones(int(area * rng.uniform(25, 45)), 0.025, 0.15, uniform_region, C["pebble"],
                        flat=(0.35, 0.6))
            for _ in range(rng.integers(1, 4)):
                self.log()
            for _ in range(rng.integers(1, 3)):
                self.grass(uniform_region(), rng.uniform(1, 2.5), 600, False)
            for _ in range(rng.integers(0, 3)):
                self.shrub()
        elif stype == "tors":
            for _ in range(rng.integers(2, 5)):
                self.tor(main_litho)
            for _ in range(int(rng.uniform(0.02, 0.05) * area)):
                self.boulder(rng.uniform(0.3, 1.2), main_litho, roughness=0.06)
            for _ in range(rng.integers(4, 9)):
                self.shrub()
            for _ in range(rng.integers(3, 7)):
                self.grass(uniform_region(), rng.uniform(1, 3), rng.uniform(400, 1000), rng.random() < 0.5)
            self.stones(int(area * 3), 0.02, 0.12, uniform_region, C["gravel"], litho_cols=[LITHO[main_litho]])
        elif stype == "erratics_meadow":
            self.grass(np.zeros(2), H * 1.5, rng.uniform(500, 900) / max(1.0, H / 7) ** 2,
                       rng.random() < 0.4)
            for _ in range(rng.integers(2, 6)):
                s = rng.uniform(1.2, 3.2)
                if rng.random() < 0.5:
                    self.boulder(s, other(), kind="erratic", bury=rng.uniform(0.1, 0.3), roughness=0.07,
                                 flat=rng.uniform(0.55, 0.9))
                else:
                    self.block(s, other(), kind="erratic", bury=rng.uniform(0.05, 0.2))
            for _ in range(rng.integers(1, 4)):
                self.stump()
            for _ in range(rng.integers(1, 4)):
                self.shrub()
            for _ in range(int(rng.uniform(0.005, 0.02) * area)):
                self.boulder(rng.uniform(0.3, 0.8), other(), roughness=0.06)
        else:   # forest_edge
            for _ in range(rng.integers(4, 12)):
                self.trunk()
            for _ in range(rng.integers(2, 6)):
                self.log()
            for _ in range(rng.integers(1, 5)):
                self.stump()
            for _ in range(rng.integers(3, 8)):
                self.shrub()
            for _ in range(int(rng.uniform(0.01, 0.04) * area) + 2):
                s = np.exp(rng.uniform(np.log(0.35), np.log(1.8)))
                (self.block if rng.random() < 0.5 else self.boulder)(s, rng.choice(["basalt", "greywacke",
                                                                                    "granite", "gneiss"]))
            self.litter(int(area * 25))
            for _ in range(rng.integers(1, 4)):
                self.grass(uniform_region(), rng.uniform(0.8, 2), 500, False)
        if t.gravel_thr < 2 and stype not in ("talus_slope",):
            def gravel_region(n):
                xy = rng.uniform(-H, H, (n * 4, 2))
                xy = xy[t.gravelf(xy) > t.gravel_thr]
                return np.vstack([xy, rng.uniform(-H, H, (max(0, n - len(xy)), 2))])[:n]
            self.stones(int(area * 8), 0.02, 0.12, gravel_region, C["gravel"])
        return self.b.build()


# ---------------------------------------------------------------------------------------------
# sensors

def spinning_dirs(rng, beams, az_step, pitch, yaw, phase):
    el = np.radians(beams)
    az = np.radians(np.arange(0, 360, az_step) + phase)
    E, A = np.meshgrid(el, az, indexing="ij")
    E = E + np.radians(rng.normal(0, 0.02, E.shape))
    d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
    cp, sp = np.cos(pitch), np.sin(pitch)
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    return d @ (rot_z(yaw) @ Ry).T


def align_z(n):
    """Rotation taking +z onto the unit vector n (the body standing on a slope follows it)."""
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, n)
    c = float(z @ n)
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def ground_normal(terrain, xy, reach=0.8):
    """The terrain's mean normal under a body of about 2 x reach, from central differences."""
    e = np.array([[reach, 0], [-reach, 0], [0, reach], [0, -reach]]) + xy
    h = terrain.base(e)
    g = np.array([(h[0] - h[1]) / (2 * reach), (h[2] - h[3]) / (2 * reach)])
    n = np.array([-g[0], -g[1], 1.0])
    return n / np.linalg.norm(n)


def rosette_dirs(rng, n, fov_deg, pitch, yaw, t0):
    """Livox-like non-repetitive pattern: two counter-rotating Risley prisms."""
    t = t0 + np.arange(n) / 100000.0
    w1, w2 = 2 * np.pi * 123.4567, -2 * np.pi * 76.5432
    half = np.radians(fov_deg) / 2
    zx = half / 2 * (np.cos(w1 * t) + np.cos(w2 * t))
    zy = half / 2 * (np.sin(w1 * t) + np.sin(w2 * t))
    d = np.stack([np.ones(n), np.tan(zx), np.tan(zy)], 1)
    d[:, 1] *= -1
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    cp, sp = np.cos(pitch), np.sin(pitch)
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    return d @ (rot_z(yaw) @ Ry).T


class Scanner:
    def __init__(self, mesh, face_cls, face_inst, face_mat, materials, rng, half, sigma, diverg,
                 p_mix):
        self.mesh = mesh
        self.rt = RayMeshIntersector(mesh)
        self.fn = np.asarray(mesh.face_normals)
        self.fcls, self.finst, self.fmat = face_cls, face_inst, face_mat
        self.nir = np.array([m[1] for m in materials])
        self.wet = np.array([m[3] for m in materials])
        self.rng, self.half, self.sigma, self.diverg, self.p_mix = rng, half, sigma, diverg, p_mix

    def first_hit(self, o, d):
        tri, ray, loc = self.rt.intersects_id(np.broadcast_to(o, d.shape), d, multiple_hits=False,
                                              return_locations=True)
        r = np.full(len(d), np.inf)
        t = np.full(len(d), -1, np.int64)
        r[ray] = np.einsum("ij,ij->i", loc - o, d[ray])
        t[ray] = tri
        return r, t

    def scan(self, o, d):
        """Cast rays from o along d: returns dict of per-return arrays (after dropouts, mixing)."""
        rng = self.rng
        r1, t1 = self.first_hit(o, d)
        ok = (t1 >= 0) & (r1 > 0.4) & (r1 < 80)
        d, r1, t1 = d[ok], r1[ok], t1[ok]
        p1 = o + d * r1[:, None]
        inside = np.all(np.abs(p1[:, :2]) <= self.half, axis=1)
        d, r1, t1, p1 = d[inside], r1[inside], t1[inside], p1[inside]
        # divergence: a second ray at the footprint's edge
        perp = np.cross(d, rng.normal(size=d.shape))
        perp /= np.linalg.norm(perp, axis=1, keepdims=True)
        d2 = d + perp * self.diverg
        d2 /= np.linalg.norm(d2, axis=1, keepdims=True)
        r2, t2 = self.first_hit(o, d2)
        # a mixed return needs two surfaces in the footprint: another object, or a depth step of the
        # same one (a continuous surface seen at grazing incidence only smears the range slightly)
        other = (self.fcls[t1] != self.fcls[np.maximum(t2, 0)]) | (
            self.finst[t1] != self.finst[np.maximum(t2, 0)])
        jump = np.abs(r2 - r1)
        edge = ((t2 >= 0) & (jump > 0.03) & (other | (jump > 0.25))
                & (rng.random(len(d)) < self.p_mix))
        u = rng.uniform(0, 1, len(d))
        r = np.where(edge, r1 + u * (r2 - r1), r1)
        second = edge & (u > 0.5)
        tri = np.where(second, t2, t1)
        true = np.where(second[:, None], o + d2 * r2[:, None], p1)
        # dropouts: weak returns from dark / wet / grazing surfaces at range
        n = self.fn[t1]
        cosi = np.abs(np.einsum("ij,ij->i", n, d))
        refl = self.nir[self.fmat[t1]]
        s = refl * np.sqrt(np.maximum(cosi, 0.02)) * (25.0 / np.maximum(r1, 1.0)) ** 2 * 4
        p_ret = (1 - np.exp(-s)) * np.where(self.wet[self.fmat[t1]], 0.7, 1.0)
        keep = rng.random(len(d)) < p_ret
        noise = rng.normal(0, 1, len(d)) * self.sigma * (1 + 0.5 * (1 - cosi))
        xyz = o + d * (r + noise)[:, None]
        return dict(xyz=xyz[keep], tri=tri[keep], true=true[keep], mixed=edge[keep], d=d[keep])


# ---------------------------------------------------------------------------------------------
# colour

class Camera:
    def __init__(self, rng, mesh, materials, face_mat, face_cls):
        self.rng = rng
        el = np.radians(rng.uniform(15, 60))
        az = rng.uniform(0, 2 * np.pi)
        self.sun = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        self.sun_int = rng.uniform(1.6, 3.2) * (1 if rng.random() > 0.2 else 0.25)   # overcast
        self.amb = rng.uniform(0.25, 0.5)
        self.cast = np.array([[1.08, 1.0, 0.85], [0.93, 0.98, 1.08], [1.0, 1.0, 1.0],
                              [1.05, 1.0, 0.95]][rng.integers(4)])
        self.sky = np.array([0.85, 0.95, 1.15])
        self.mesh = mesh
        self.rt = RayMeshIntersector(mesh)
        self.fn = np.asarray(mesh.face_normals)
        self.alb = np.array([m[0] for m in materials])
        self.speckle = np.array([m[2] for m in materials])
        self.fmat = face_mat
        self.fcls = face_cls
        self.tex = Noise(rng, 3, 0.5, 8.0, n=24, beta=1.0)
        self.lichen = Noise(rng, 3, 0.8, 4.0, n=16)
        self.lichen_col = np.asarray(LICHENS[rng.integers(len(LICHENS))])
        self.lichen_thr = rng.uniform(0.6, 2.5)

    def colour(self, xyz_true, tri, view_dir, exposure):
        rng = self.rng
        n = self.fn[tri]
        flip = np.einsum("ij,ij->i", n, view_dir) > 0
        n = np.where(flip[:, None], -n, n)
        mat = self.fmat[tri]
        alb = self.alb[mat] * (1 + 0.25 * self.speckle[mat][:, None] * self.tex(xyz_true)[:, None])
        alb = alb * (1 + self.speckle[mat][:, None] * rng.normal(0, 0.25, (len(tri), 1)))
        rock = self.fcls[tri] == C["rock"]
        lich = rock & (self.lichen(xyz_true) > self.lichen_thr) & (n[:, 2] > 0.2)
        alb[lich] = 0.3 * alb[lich] + 0.7 * self.lichen_col
        # direct sun where the point sees it, sky light by how much sky the normal faces
        cos_s = np.einsum("ij,j->i", n, self.sun)
        lit = cos_s > 0
        idx = np.flatnonzero(lit)
        if len(idx):
            o = xyz_true[idx] + n[idx] * 0.01
            blocked = self.rt.intersects_any(o, np.broadcast_to(self.sun, o.shape).copy())
            lit[idx[blocked]] = False
        direct = self.sun_int * np.clip(cos_s, 0, None) * lit
        sky = self.amb * (0.55 + 0.45 * n[:, 2])
        L = alb * (direct[:, None] * self.cast + sky[:, None] * self.sky)
        # auto-exposure: the frame's median luminance to mid-grey, times this station's error
        lum = L @ np.array([0.2126, 0.7152, 0.0722])
        gain = 0.18 * exposure / max(float(np.median(lum)), 1e-6)
        v = np.clip(gain * L, 0, 1) ** (1 / 2.2)
        v = v * 255 + rng.normal(0, 2.5, v.shape)
        return np.clip(np.round(v), 0, 255).astype(np.uint8)


# ---------------------------------------------------------------------------------------------

def _stations(rng, sensor, sb, n_target):
    half = sb.half
    if sensor == "mapped":
        n = rng.integers(3, 7)
        a = rng.uniform(0, 2 * np.pi)
        start = sb.sensor_xy - 0.5 * half * np.array([np.cos(a), np.sin(a)])
        path = start + np.linspace(0, 1, n)[:, None] * half * np.array([np.cos(a), np.sin(a)])
        path += rng.normal(0, 0.3 * half / n, path.shape)
        path = np.clip(path, -half * 0.85, half * 0.85)
        kind = rng.choice(["spin16", "spin32", "spin64", "spin128"])
    else:
        path = sb.sensor_xy[None]
        kind = sensor
    return path, kind


def generate(seed: int, with_mesh: bool = False) -> Scene:
    """Build scene ``seed``: meshes, scan(s), colour, ground truth (see the module docstring)."""
    sb = SceneBuilder(seed)
    mesh, fcls, finst, fmat = sb.build()
    rng = sb.rng
    sensor = sb.sensor
    n_target = int(rng.integers(80000, 150001))
    sigma = rng.uniform(0.01, 0.03)
    height = rng.uniform(0.4, 1.5)
    coloured = seed % 4 != 3            # every fourth scene has no camera colour (geometry only)
    rng.random()
    diverg = rng.uniform(0.0015, 0.004)
    p_mix = rng.uniform(0.3, 0.7)
    sc = Scanner(mesh, fcls, finst, fmat, sb.b.materials, rng, sb.half, sigma, diverg, p_mix)
    cam = Camera(rng, mesh, sb.b.materials, fmat, fcls)
    path, kind = _stations(rng, sensor, sb, n_target)
    origins = np.column_stack([path, sb.terrain.height(path) + height])
    exposures = rng.uniform(0.6, 1.6, len(path))
    mapped = sensor == "mapped"
    parts, total, rev = [], 0, 0
    voxel = rng.uniform(0.015, 0.03)
    yaw0 = rng.uniform(0, 2 * np.pi)
    pitch0 = np.radians(rng.uniform(-8, 8)) if kind != "rosette" else np.radians(rng.uniform(8, 25))
    if kind == "rosette":   # a forward-looking sensor is pointed at the rocks, as a user would
        rock_v = mesh.triangles_center[finst >= 0]
        near = np.linalg.norm(rock_v[:, :2] - origins[0, :2], axis=1)
        rock_v = rock_v[np.all(np.abs(rock_v[:, :2]) < sb.half, axis=1) & (near < 9)]
        if len(rock_v):
            aim = rock_v.mean(axis=0)[:2] - origins[0, :2]
            yaw0 = np.arctan2(aim[1], aim[0]) + np.radians(rng.normal(0, 15))
    tilts = [align_z(ground_normal(sb.terrain, p)) for p in path]
    drift = [(rot_z(np.radians(rng.normal(0, 0.08))), rng.normal(0, 0.01, 3)) for _ in path]
    while total < n_target and rev < 60:
        k = rev % len(path)
        o = origins[k] + rng.normal(0, 0.005, 3)
        if kind == "rosette":
            d = rosette_dirs(rng, 60000, 70.4, pitch0, yaw0, t0=rev * 0.6)
        else:
            d = spinning_dirs(rng, BEAMS[kind], AZ_STEP[kind], pitch0 + rng.normal(0, 0.002),
                              yaw0 + rng.uniform(0, 2 * np.pi), phase=rng.uniform(0, AZ_STEP[kind]))
        d = d @ tilts[k].T
        hit = sc.scan(o, d)
        if coloured:
            hit["rgb"] = cam.colour(hit["true"], hit["tri"], hit["d"], exposures[k])
        if mapped:   # the station's registration error, as a LIO map has
            Rk, tk = drift[k]
            hit["xyz"] = (hit["xyz"] - o) @ Rk.T + o + tk
        parts.append(hit)
        rev += 1
        allp = {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
        if mapped:
            key = np.floor(allp["xyz"] / voxel).astype(np.int64)
            _, first = np.unique(key, axis=0, return_index=True)
            total = len(first)
        else:
            total = len(allp["xyz"])
    if mapped:
        sel = np.sort(first)
    else:
        sel = np.arange(total)
    if len(sel) > n_target:
        sel = np.sort(rng.choice(sel, n_target, replace=False))
    order = rng.permutation(len(sel)) if mapped else np.arange(len(sel))
    sel = sel[order]
    tri = allp["tri"][sel]
    meta = dict(seed=seed, version=VERSION, scene_type=sb.stype, sensor=sensor, beams=str(kind),
                half_size_m=round(float(sb.half), 2), range_noise_m=round(float(sigma), 4),
                sensor_height_m=round(float(height), 2), stations=int(len(path)),
                coloured=bool(coloured), divergence_rad=round(float(diverg), 4),
                voxel_m=round(float(voxel), 4) if mapped else None, sweeps=rev)
    scene = Scene(xyz=allp["xyz"][sel], rgb=allp["rgb"][sel] if coloured else None, cls=fcls[tri],
                  inst=finst[tri], kinds=np.asarray(sb.b.kinds, np.int64), true_xyz=allp["true"][sel],
                  mixed=allp["mixed"][sel], meta=meta)
    if with_mesh:
        scene.mesh, scene.face_cls = mesh, fcls
    return scene


def write_ply(path, xyz, rgb=None):
    """Binary little-endian PLY: x y z float32 [red green blue uchar]."""
    n = len(xyz)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if rgb is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    arr = np.empty(n, dtype=fields)
    arr["x"], arr["y"], arr["z"] = xyz.T.astype(np.float32)
    if rgb is not None:
        arr["red"], arr["green"], arr["blue"] = rgb.T
    props = "".join(f"property {'float' if t == '<f4' else 'uchar'} {name}\n" for name, t in fields)
    header = f"ply\nformat binary_little_endian 1.0\nelement vertex {n}\n{props}end_header\n"
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(arr.tobytes())


if __name__ == "__main__":
    import sys
    import time
    for s in [int(a) for a in sys.argv[1:]] or [0]:
        t0 = time.process_time()
        sc = generate(s)
        share = {CLASSES[c]: round(float(np.mean(sc.cls == c)), 3) for c in np.unique(sc.cls)}
        print(s, sc.meta, len(sc.xyz), f"{time.process_time() - t0:.1f}s cpu", share)
