"""holdout3: an independent held-out generator of LiDAR field maps for rock segmentation.

Written without reading rocksight's simulator, segmenter or planner, nor the earlier held-out generators,
from general knowledge of field geology and of legged-robot LiDAR-camera mapping. Do not tune on it.

A scene is a set of triangle meshes (terrain heightfield, rocks, outcrop face, vegetation, trunks, ...)
with a part per object; a legged robot walks a path (out and back, so drift doubles surfaces), its LiDAR
(spinning 32/64-beam or Livox-like rosette, 0.4-0.7 m above the ground) is ray cast against the meshes with
embree, the returns are registered with a drifting pose, coloured from cameras whose extrinsics are slightly
wrong (colour bleeds across depth edges) under sun and sky light with ray-cast shadows, per-frame exposure
and white balance, and voxel-downsampled into a map of 80-150 k points with per-point truth.

    .venv/bin/python benchmarks/holdout3/generator.py --seed 0 --condition tall_blocks -o /tmp/h3/s0

Output (``save``): ``cloud.ply`` (x y z float32, red green blue uchar), ``labels.npy`` (uint8, 1 rock),
``semantic.npy`` (uint8 index into ``classes.json``), ``instance.npy`` (int32 object id, 0 terrain),
``scene.json`` (every knob, the object table, timings).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

CLASSES = (
    "soil", "hard_soil", "leaf_litter", "grass", "shrub", "trunk", "log", "gravel", "soil_mound", "canopy",
    "outlier", "boulder", "block", "slab", "outcrop", "wall", "talus", "rock_moss",
)
C = {name: i for i, name in enumerate(CLASSES)}
ROCK_CLASSES = frozenset(C[n] for n in ("boulder", "block", "slab", "outcrop", "wall", "talus", "rock_moss"))
ROCK_MIN_SIZE = 0.15  # m, longest dimension: smaller stones are gravel (not rock)
CONDITIONS = ("tall_blocks", "slabs", "outcrop_wall", "outcrop_talus", "boulder_field", "scree", "forest", "degraded")

# material types
M_TERRAIN, M_ROCK, M_BARK, M_LEAF, M_GRASS, M_STONE = range(6)

LITHOLOGY = {  # linear albedo (approx.), per-grain contrast
    "granite": np.array([0.34, 0.31, 0.29]),
    "sandstone": np.array([0.42, 0.30, 0.19]),
    "limestone": np.array([0.46, 0.45, 0.42]),
    "basalt": np.array([0.10, 0.10, 0.10]),
    "gneiss": np.array([0.26, 0.25, 0.24]),
}
LITH_NAMES = tuple(LITHOLOGY)
SOILS = {
    "brown": np.array([0.20, 0.13, 0.08]),
    "dark": np.array([0.11, 0.08, 0.06]),
    "sandy": np.array([0.36, 0.28, 0.18]),
    "reddish": np.array([0.28, 0.14, 0.08]),
    "grey": np.array([0.24, 0.22, 0.20]),
}


# -- noise -------------------------------------------------------------------------------------------------

_TABLES: dict = {}


def _table(seed):
    """A permutation table (doubled, Perlin style) and lattice values for this seed."""
    t = _TABLES.get(seed)
    if t is None:
        r = np.random.default_rng(seed & 0xFFFFFFFF)
        perm = r.permutation(256).astype(np.intp)
        t = (np.concatenate([perm, perm]), r.random(256))
        _TABLES[seed] = t
    return t


def vnoise(p, scale, seed):
    """Smooth value noise in [0, 1] at ``scale`` metres, p (N, 3) or (N, 2) (lattice period 256 cells)."""
    p = np.asarray(p, float)
    if p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    q = p / scale
    i = np.floor(q)
    f = q - i
    f = f * f * (3 - 2 * f)
    i = i.astype(np.intp) & 255
    P, val = _table(seed)
    out = np.zeros(len(p))
    for dx in (0, 1):
        wx = f[:, 0] if dx else 1 - f[:, 0]
        a = P[i[:, 0] + dx]
        for dy in (0, 1):
            wy = wx * (f[:, 1] if dy else 1 - f[:, 1])
            bb = P[a + i[:, 1] + dy]
            for dz in (0, 1):
                wz = f[:, 2] if dz else 1 - f[:, 2]
                out += wy * wz * val[P[bb + i[:, 2] + dz] & 255]
    return out


def fbm(p, scale, seed, octaves=4, gain=0.5):
    """Fractal noise, zero mean, about unit amplitude at the coarsest octave."""
    out = np.zeros(len(p))
    a, s = 1.0, scale
    for o in range(octaves):
        out += a * (vnoise(p, s, seed + 101 * o) - 0.5) * 2
        a *= gain
        s /= 2.0
    return out


# -- mesh parts ----------------------------------------------------------------------------------------------

@dataclass
class Part:
    v: np.ndarray
    f: np.ndarray
    sem: int
    inst: int
    mat: int
    colour: np.ndarray  # linear albedo (3,)
    lith: int = 0
    moss: float = 0.0  # share of the surface under moss (rock)
    seed: int = 0


@dataclass
class Scene:
    xyz: np.ndarray
    rgb: np.ndarray
    label: np.ndarray
    semantic: np.ndarray
    instance: np.ndarray
    params: dict
    instances: list = field(default_factory=list)

    @property
    def rock_fraction(self) -> float:
        return float(np.mean(self.label))


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _grid_faces(nr, nc):
    i, j = np.meshgrid(np.arange(nr - 1), np.arange(nc - 1), indexing="ij")
    a = (i * nc + j).ravel()
    return np.vstack([np.column_stack([a, a + nc, a + 1]), np.column_stack([a + 1, a + nc, a + nc + 1])])


def _subdivided_hull(points, edge, rough, rng, seed):
    hull = trimesh.convex.convex_hull(points)
    v, f = trimesh.remesh.subdivide_to_size(hull.vertices, hull.faces, max_edge=edge, max_iter=8)
    m = trimesh.Trimesh(v, f, process=True)
    n = m.vertex_normals
    d = rough * fbm(m.vertices, 0.12, seed, octaves=3)
    return np.asarray(m.vertices) + n * d[:, None], np.asarray(m.faces)


def angular_block(rng, size, seed, steep=True):
    """A jointed block: a jittered box (steep sides) with chipped corners, subdivided, rough at 1 cm."""
    sx, sy, sz = size
    corners = np.array([[x, y, z] for x in (-.5, .5) for y in (-.5, .5) for z in (0, 1.0)]) * [sx, sy, sz]
    top = corners[:, 2] > 0
    taper = rng.uniform(0.85, 1.0) if steep else rng.uniform(0.5, 0.8)
    corners[top, :2] *= taper
    corners += rng.normal(scale=0.04 * min(sx, sy, sz) + 0.01, size=corners.shape)
    # chips: points slightly inside the corners and on the faces make extra facets
    extra = rng.uniform(-0.5, 0.5, size=(int(rng.integers(6, 14)), 3)) * [sx, sy, sz * 2]
    extra[:, 2] = np.abs(extra[:, 2])
    pts = np.vstack([corners * rng.uniform(0.9, 1.0, size=(8, 1)), extra * 0.95])
    v, f = _subdivided_hull(pts, 0.06, 0.012, rng, seed)
    v[:, 2] -= v[:, 2].min()
    return v, f


def rounded_boulder(rng, size, seed):
    s = trimesh.creation.icosphere(subdivisions=4)
    v = np.asarray(s.vertices).copy()
    v *= (1 + 0.18 * fbm(v, 0.9, seed, octaves=3))[:, None]
    v = v * (np.asarray(size) / 2)
    v = v @ _rot_z(rng.uniform(0, 2 * np.pi)).T
    v += np.asarray(s.vertex_normals) * (0.01 * fbm(v, 0.08, seed + 3, octaves=2))[:, None]
    return v, np.asarray(s.faces)


def small_stone(rng, size):
    s = trimesh.creation.icosphere(subdivisions=1)
    v = np.asarray(s.vertices) * (1 + rng.uniform(-0.25, 0.25, size=(len(s.vertices), 1)))
    v = v * np.asarray(size) / 2
    R = _rot_z(rng.uniform(0, 6.3)) @ _rot_x(rng.uniform(-0.5, 0.5))
    return v @ R.T, np.asarray(s.faces)


def cylinder(radius, length, seed, sections=28, rings=None, bark=0.02):
    """A cylinder along +z from 0 to length, with bark furrows (radial grooves) and a little wobble."""
    rings = rings or max(2, int(length / 0.06))
    th = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    z = np.linspace(0, length, rings)
    T, Z = np.meshgrid(th, z)
    p = np.column_stack([np.cos(T).ravel(), np.sin(T).ravel(), Z.ravel()])
    furrow = bark * (np.abs(np.sin(T.ravel() * sections / 4 + 2 * fbm(p, 0.5, seed, 2))) - 0.5)
    r = radius * (1 + 0.06 * fbm(p * [1, 1, 0.3], 0.5, seed + 5, 2)) + furrow
    v = np.column_stack([r * p[:, 0], r * p[:, 1], p[:, 2]])
    nr, nc = rings, sections
    i, j = np.meshgrid(np.arange(nr - 1), np.arange(nc), indexing="ij")
    a = (i * nc + j).ravel()
    b = (i * nc + (j + 1) % nc).ravel()
    f = np.vstack([np.column_stack([a, b, a + nc]), np.column_stack([b, b + nc, a + nc])])
    cap = len(v)
    v = np.vstack([v, [[0, 0, length]]])
    top = np.arange((nr - 1) * nc, nr * nc)
    f = np.vstack([f, np.column_stack([top, np.roll(top, -1), np.full(nc, cap)])])
    return v, f


def leaf_cloud(rng, centre, radii, n, leaf):
    c = rng.normal(size=(n, 3))
    c = c / np.linalg.norm(c, axis=1, keepdims=True) * rng.uniform(0, 1, (n, 1)) ** 0.4 * radii + centre
    a = rng.normal(size=(n, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.cross(a, rng.normal(size=(n, 3)))
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    s = leaf * rng.uniform(0.6, 1.4, (n, 1))
    v = np.stack([c, c + a * s, c + (a * 0.5 + b * 0.8) * s], axis=1).reshape(-1, 3)
    f = np.arange(3 * n).reshape(n, 3)
    return v, f


def grass_tuft(rng, base, height, blades):
    vs, fs = [], []
    k = 0
    for _ in range(blades):
        h = height * rng.uniform(0.5, 1.1)
        lean = rng.normal(size=2) * 0.35 * h
        w = rng.uniform(0.004, 0.01)
        az = rng.uniform(0, np.pi)
        side = np.array([np.cos(az), np.sin(az), 0]) * w
        t = np.array([0, 0.4, 0.75, 1.0])
        spine = base + np.column_stack([lean[0] * t ** 2, lean[1] * t ** 2, h * t]) + rng.normal(scale=0.01, size=3) * [1, 1, 0]
        width = (1 - t)[:, None] * 0.9 + 0.1
        left, right = spine - side * width, spine + side * width
        v = np.vstack([left, right])
        for s in range(3):
            fs.append([k + s, k + 4 + s, k + s + 1])
            fs.append([k + s + 1, k + 4 + s, k + 5 + s])
        vs.append(v)
        k += 8
    return np.vstack(vs), np.array(fs)


# -- scene layout ---------------------------------------------------------------------------------------------

class Builder:
    def __init__(self, rng, seed):
        self.rng = rng
        self.seed = seed
        self.parts: list[Part] = []
        self.objects: list[dict] = [dict(id=0, cls="terrain", kind="terrain")]

    def add(self, v, f, sem, mat, colour, kind, lith=0, moss=0.0, **info):
        inst = len(self.objects)
        size = float(np.max(np.ptp(v, axis=0)))
        self.parts.append(Part(np.asarray(v, float), np.asarray(f, np.int64), sem, inst, mat, np.asarray(colour, float),
                               lith, moss, int(self.rng.integers(1 << 30))))
        self.objects.append(dict(id=inst, cls=CLASSES[sem], kind=kind, size=round(size, 3),
                                 lithology=LITH_NAMES[lith] if mat in (M_ROCK, M_STONE) else None, **info))
        return inst


def _rock_colour(rng, lith):
    base = LITHOLOGY[LITH_NAMES[lith]]
    return np.clip(base * rng.uniform(0.8, 1.2) * np.exp(rng.normal(scale=0.06, size=3)), 0.02, 0.8)


def _place(v, ground, x, y, yaw, sink, tilt=(0.0, 0.0)):
    R = _rot_z(yaw) @ _rot_x(tilt[0]) @ _rot_y(tilt[1])
    v = v @ R.T
    h = np.ptp(v[:, 2])
    v = v - [0, 0, v[:, 2].min()]
    return v + [x, y, float(ground(np.array([[x, y]]))[0]) - sink * h]


def build_scene(seed: int, condition: str, knobs: dict):
    rng = np.random.default_rng([seed, CONDITIONS.index(condition), 3])
    b = Builder(rng, seed)
    P = dict(condition=condition, seed=seed)
    length = float(rng.uniform(12, 18)) if condition.startswith("outcrop") else float(rng.uniform(10, 14))
    width = float(rng.uniform(9, 12))
    P.update(site_length=length, site_width=width)
    soil_name = rng.choice(list(SOILS))
    soil = SOILS[soil_name] * rng.uniform(0.85, 1.15)
    P["soil"] = str(soil_name)
    liths = rng.choice(len(LITH_NAMES), size=2, replace=False)
    P["lithologies"] = [LITH_NAMES[i] for i in liths]
    relief = float(rng.uniform(0.1, 0.35))
    slope = np.radians(rng.uniform(0, 6))
    slope_dir = rng.uniform(0, 2 * np.pi)
    mounds, heaps = [], []  # (x, y, radius, height)
    scree = None  # (y0, angle) hillside rising for y > y0
    face = None

    if condition == "scree":
        scree = (float(rng.uniform(2.5, 3.5)), np.radians(rng.uniform(30, 36)))
    n_mounds = dict(slabs=3, forest=3, degraded=1, boulder_field=1).get(condition, int(rng.integers(0, 2)))
    n_heaps = dict(slabs=2, scree=3, degraded=1, tall_blocks=1).get(condition, int(rng.integers(0, 2)))
    for _ in range(n_mounds):
        mounds.append((rng.uniform(1, length - 1), rng.choice([-1, 1]) * rng.uniform(1.5, 4), rng.uniform(0.6, 1.3),
                       rng.uniform(0.3, 0.7)))
    for _ in range(n_heaps):
        r = rng.uniform(0.6, 1.4)
        heaps.append((rng.uniform(1, length - 1), rng.choice([-1, 1]) * rng.uniform(1.5, 4) if scree is None
                      else -rng.uniform(1.5, 3.5), r, r * np.tan(np.radians(rng.uniform(30, 36))) * 0.8))
    P["mounds"] = [list(map(float, m)) for m in mounds]
    P["heaps"] = [list(map(float, h)) for h in heaps]

    def ground(xy):
        xy = np.atleast_2d(xy)
        z = relief * fbm(xy, 6.0, seed + 11, octaves=3) + 0.02 * fbm(xy, 0.4, seed + 12, octaves=2)
        z += np.tan(slope) * (xy[:, 0] * np.cos(slope_dir) + xy[:, 1] * np.sin(slope_dir))
        for (mx, my, r, h) in mounds:  # smooth soil mounds
            d2 = ((xy[:, 0] - mx) ** 2 + (xy[:, 1] - my) ** 2) / r ** 2
            z += h * np.exp(-1.5 * d2) * (d2 < 4)
        for (hx, hy, r, h) in heaps:  # gravel heaps: cones at the angle of repose, rounded crest
            d = np.hypot(xy[:, 0] - hx, xy[:, 1] - hy) / r
            z += h * np.clip(1 - d, 0, None) ** 1.1 * (1 - 0.25 * np.exp(-8 * d * d))
        if scree is not None:
            y0, ang = scree
            over = np.clip(xy[:, 1] - y0, 0, None)
            z += np.tan(ang) * over + 0.04 * fbm(xy, 0.1, seed + 13, 2) * (over > 0)
        return z

    def terrain_class(xy):
        """Semantic class of the terrain surface at xy (colour-only patches and raised landforms)."""
        xy = np.atleast_2d(xy)
        cls = np.full(len(xy), C["soil"], np.uint8)
        litter_share = 0.45 if condition == "forest" else 0.12
        lit = vnoise(xy, 2.0, seed + 21) > 1 - litter_share
        cls[lit] = C["leaf_litter"]
        hard = vnoise(xy, 3.0, seed + 22) > 0.8
        cls[hard] = C["hard_soil"]
        cls[np.abs(xy[:, 1] - path_y(xy[:, 0])) < 0.6] = C["hard_soil"]  # the walked path
        for (mx, my, r, h) in mounds:
            d2 = ((xy[:, 0] - mx) ** 2 + (xy[:, 1] - my) ** 2) / r ** 2
            cls[h * np.exp(-1.5 * d2) > 0.05] = C["soil_mound"]
        for (hx, hy, r, h) in heaps:
            cls[np.hypot(xy[:, 0] - hx, xy[:, 1] - hy) < r * 1.05] = C["gravel"]
        if scree is not None:
            cls[xy[:, 1] > scree[0] - 0.3] = C["gravel"]
        if face is not None:
            cls[(xy[:, 1] > face["y"] - face["apron"]) & (vnoise(xy, 0.6, seed + 23) > 0.35)] = C["gravel"]
        return cls

    wiggle = rng.uniform(0.2, 0.8)

    def path_y(x):
        return wiggle * np.sin(x / length * np.pi * rng_phase[0] + rng_phase[1])

    rng_phase = (float(rng.uniform(1, 2.5)), float(rng.uniform(0, 6.3)))

    def lith_pick():
        return int(liths[0] if rng.random() < 0.7 else liths[1])

    def add_rock(v, f, sem, kind, lith, moss, **info):
        return b.add(v, f, sem, M_ROCK, _rock_colour(rng, lith), kind, lith=lith, moss=moss, **info)

    def lateral(lo=2.0, hi=5.0):
        return float(rng.choice([-1, 1]) * rng.uniform(lo, hi))

    moss_base = 0.35 if condition == "forest" else 0.1
    # --- the condition's main objects
    if condition in ("tall_blocks", "degraded"):
        for k in range(int(rng.integers(3, 6)) if condition == "tall_blocks" else 2):
            size = (rng.uniform(1.0, 1.5), rng.uniform(0.8, 1.4), rng.uniform(0.5, 0.9))
            v, f = angular_block(rng, size, seed + 100 + k)
            x = (k + 0.5) / 5 * length + rng.uniform(-0.5, 0.5)
            y = path_y(x) + lateral()
            add_rock(_place(v, ground, x, y, rng.uniform(0, 6.3), rng.uniform(0.03, 0.12)), f, C["block"], "tall_block",
                     lith_pick(), rng.uniform(0, 0.15), height=float(size[2]))
    if condition in ("slabs", "degraded"):
        for k in range(int(rng.integers(3, 6)) if condition == "slabs" else 1):
            size = (rng.uniform(1.0, 1.5), rng.uniform(0.7, 1.2), rng.uniform(0.1, 0.2))
            corners = np.array([[x, y, z] for x in (-.5, .5) for y in (-.5, .5) for z in (0, 1.0)]) * size
            corners += rng.normal(scale=0.02, size=corners.shape)
            v, f = _subdivided_hull(corners, 0.06, 0.006, rng, seed + 200 + k)
            x = (k + 0.5) / 5 * length + rng.uniform(-0.5, 0.5)
            y = path_y(x) + lateral(1.2, 4.0)
            add_rock(_place(v, ground, x, y, rng.uniform(0, 6.3), rng.uniform(0.05, 0.25),
                            tilt=rng.normal(scale=0.05, size=2)), f, C["slab"], "slab", lith_pick(), 0.1,
                     height=float(size[2]))
    if condition.startswith("outcrop"):
        H = float(rng.uniform(3, 6))
        fy = float(rng.uniform(3.5, 5.5))
        face = dict(y=fy, height=H, apron=1.5 if condition == "outcrop_talus" else 0.6, dip=float(rng.uniform(65, 85)))
        L = length + 2
        du = 0.05
        u = np.arange(-1, L, du)
        vv = np.arange(-0.4, H + 0.6, du)
        U, V = np.meshgrid(u, vv, indexing="ij")
        uv = np.column_stack([U.ravel(), V.ravel()])
        depth = 0.35 * fbm(uv, 2.5, seed + 31, 3) + 0.05 * fbm(uv, 0.3, seed + 32, 3)
        ledges = np.sort(rng.uniform(0.6, H - 0.5, int(rng.integers(2, 4))))
        for h in ledges:  # bedding ledges: the face steps back 0.2-0.6 m above each
            step = rng.uniform(0.2, 0.6) * (0.6 + 0.4 * vnoise(np.column_stack([uv[:, 0], np.zeros(len(uv))]), 3.0,
                                                                seed + int(h * 100)))
            depth += step * (1 / (1 + np.exp(-(uv[:, 1] - h) / 0.04)))
        for uj in rng.uniform(0, L, int(rng.integers(3, 7))):  # joints: vertical clefts
            depth += rng.uniform(0.1, 0.3) * np.exp(-((uv[:, 0] - uj) / rng.uniform(0.05, 0.15)) ** 2)
        top_lip = np.clip(uv[:, 1] - H, 0, None)  # the face bends back into the plateau above H
        cot = 1 / np.tan(np.radians(face["dip"]))
        x = uv[:, 0]
        base = ground(np.column_stack([x, np.full_like(x, fy)]))
        y = fy + np.minimum(uv[:, 1], H) * cot + depth + top_lip * 3
        z = base + np.minimum(uv[:, 1], H) + top_lip * 0.1
        vf = np.column_stack([x, y, z])
        ff = _grid_faces(len(u), len(vv))
        add_rock(vf, ff, C["outcrop"], "outcrop_face", int(liths[0]), rng.uniform(0.2, 0.4), height=H)
        P["face"] = dict(face, ledges=[float(h) for h in ledges])
        # grass on ledges
        for h in ledges:
            for uu in rng.uniform(0, L - 1, int(rng.integers(4, 10))):
                j = int(np.argmin(np.abs(u - uu)) * len(vv) + np.argmin(np.abs(vv - (h + 0.12))))
                for t in range(int(rng.integers(3, 8))):
                    gv, gf = grass_tuft(rng, vf[j] + [rng.normal(scale=0.25), -0.05, 0], rng.uniform(0.15, 0.35), 8)
                    b.add(gv, gf, C["grass"], M_GRASS, np.array([0.10, 0.16, 0.04]) * rng.uniform(0.7, 1.4), "grass")
        if condition == "outcrop_wall":
            wy = fy - float(rng.uniform(0.4, 1.2))
            wh = float(rng.uniform(0.6, 1.1))
            xs = 0.0
            course = 0
            zc = 0.0
            while zc < wh:
                ch = rng.uniform(0.15, 0.28)
                xs = -rng.uniform(0, 0.3) - 1
                while xs < L - 1:
                    sl = rng.uniform(0.22, 0.5)
                    st = np.array([[a, c, d] for a in (0, sl) for c in (-0.22, 0.22) for d in (0, ch)])
                    st += rng.normal(scale=0.015, size=st.shape)
                    gz = float(ground(np.array([[xs, wy]]))[0])
                    v = st + [xs, wy + rng.normal(scale=0.03), gz - 0.05 + zc]
                    hull = trimesh.convex.convex_hull(v)
                    add_rock(hull.vertices, hull.faces, C["wall"], "wall_stone", lith_pick(), 0.15)
                    xs += sl + rng.uniform(0.0, 0.03)
                zc += ch
                course += 1
            P["wall"] = dict(y=wy, height=wh, courses=course)
        else:  # talus: fallen blocks of all sizes at the foot
            for k in range(int(rng.integers(120, 200))):
                s = float(np.clip(0.05 * rng.pareto(1.4) + 0.05, 0.05, 0.9))
                x0 = rng.uniform(-0.5, L - 1.5)
                y0 = fy - rng.uniform(0, 1) ** 1.5 * 1.8
                if s >= ROCK_MIN_SIZE:
                    v, f = angular_block(rng, (s, s * rng.uniform(0.6, 1), s * rng.uniform(0.4, 0.8)), seed + 400 + k)
                    add_rock(_place(v, ground, x0, y0, rng.uniform(0, 6.3), rng.uniform(0.05, 0.3)), f, C["talus"],
                             "talus_block", int(liths[0]), 0.1)
                else:
                    v, f = small_stone(rng, (s, s * 0.8, s * 0.6))
                    b.add(_place(v, ground, x0, y0, 0, 0.3), f, C["gravel"], M_STONE, _rock_colour(rng, int(liths[0])),
                          "talus_fine", lith=int(liths[0]))
    if condition in ("boulder_field", "degraded", "scree", "forest"):
        n = dict(boulder_field=int(rng.integers(16, 26)), degraded=5, scree=int(rng.integers(5, 9)),
                 forest=int(rng.integers(3, 6)))[condition]
        for k in range(n):
            s = float(np.clip(0.4 * rng.pareto(1.5) + 0.35, 0.35, 1.6))
            x = rng.uniform(0.5, length - 0.5)
            y = path_y(x) + (rng.uniform(scree[0] + 0.2, scree[0] + 2.0) if scree is not None else lateral(1.3, 4.5))
            v, f = rounded_boulder(rng, (s, s * rng.uniform(0.6, 1.0), s * rng.uniform(0.45, 0.8)), seed + 500 + k)
            add_rock(_place(v, ground, x, y, 0, rng.uniform(0.1, 0.4)), f, C["boulder"], "rounded_boulder", lith_pick(),
                     moss_base + rng.uniform(0, 0.2))
    # a few mid-size angular stones anywhere (rock) and many pebbles (not rock)
    for k in range(int(rng.integers(3, 8))):
        s = float(rng.uniform(0.18, 0.45))
        v, f = angular_block(rng, (s, s * rng.uniform(0.6, 1), s * rng.uniform(0.4, 0.8)), seed + 600 + k, steep=False)
        x = rng.uniform(0.5, length - 0.5)
        add_rock(_place(v, ground, x, path_y(x) + lateral(), rng.uniform(0, 6.3), rng.uniform(0.1, 0.4)), f,
                 C["boulder"], "cobble_stone", lith_pick(), 0.05)
    n_peb = int(rng.integers(150, 300)) + (300 if condition in ("scree", "slabs") else 0)
    for k in range(n_peb):
        s = float(rng.uniform(0.03, 0.13))
        x, y = rng.uniform(-1, length + 1), rng.uniform(-width / 2, width / 2)
        if heaps and rng.random() < 0.4:
            hx, hy, r, h = heaps[int(rng.integers(len(heaps)))]
            a, d = rng.uniform(0, 6.3), r * np.sqrt(rng.random())
            x, y = hx + d * np.cos(a), hy + d * np.sin(a)
        elif scree is not None and rng.random() < 0.5:
            y = rng.uniform(scree[0], width / 2)
        v, f = small_stone(rng, (s, s * rng.uniform(0.6, 1), s * rng.uniform(0.4, 0.8)))
        b.add(_place(v, ground, x, y, 0, 0.35), f, C["gravel"], M_STONE, _rock_colour(rng, lith_pick()), "pebble",
              lith=lith_pick())
    # trunks (rock-coloured bark), logs, shrubs, grass
    n_trunks = dict(forest=int(rng.integers(5, 9)), degraded=1, boulder_field=1).get(condition, int(rng.integers(0, 2)))
    canopies = []
    for k in range(n_trunks):
        r = float(rng.uniform(0.12, 0.4))
        hgt = float(rng.uniform(5, 9))
        v, f = cylinder(r, hgt, seed + 700 + k, bark=r * 0.08)
        flare = np.exp(-v[:, 2] / 0.3) * 0.5 + 1
        v[:, :2] *= flare[:, None]
        x = rng.uniform(0.5, length - 0.5)
        y = path_y(x) + lateral()
        v = v @ (_rot_x(rng.normal(scale=0.05)) @ _rot_y(rng.normal(scale=0.05))).T
        v += [x, y, float(ground(np.array([[x, y]]))[0]) - 0.1]
        bark = LITHOLOGY["gneiss"] * rng.uniform(0.8, 1.4) * np.exp(rng.normal(scale=0.05, size=3))
        b.add(v, f, C["trunk"], M_BARK, bark, "trunk", radius=r)
        cv, cf = leaf_cloud(rng, np.array([x, y, v[:, 2].max() - rng.uniform(1, 2)]), np.array([2.0, 2.0, 1.5]) * rng.uniform(0.7, 1.3),
                            int(rng.integers(2500, 5000)), 0.08)
        b.add(cv, cf, C["canopy"], M_LEAF, np.array([0.06, 0.12, 0.03]), "canopy")
        canopies.append((x, y))
    for k in range(dict(forest=3, degraded=1).get(condition, int(rng.integers(0, 2)))):
        r = float(rng.uniform(0.12, 0.3))
        v, f = cylinder(r, rng.uniform(2, 5), seed + 800 + k, bark=r * 0.06)
        x = rng.uniform(1, length - 1)
        y = path_y(x) + lateral()
        v = v @ (_rot_z(rng.uniform(0, 6.3)) @ _rot_y(np.pi / 2)).T
        v += [x, y, float(ground(np.array([[x, y]]))[0]) + r * 0.7]
        b.add(v, f, C["log"], M_BARK, LITHOLOGY["limestone"] * rng.uniform(0.6, 1.0), "log", radius=r)
    for k in range(dict(forest=10, boulder_field=4).get(condition, int(rng.integers(2, 6)))):
        x = rng.uniform(0.5, length - 0.5)
        y = path_y(x) + lateral()
        rad = rng.uniform(0.3, 0.8, 3) * [1, 1, 0.7]
        cv, cf = leaf_cloud(rng, np.array([x, y, float(ground(np.array([[x, y]]))[0]) + rad[2]]), rad,
                            int(2500 * rad.prod() / 0.1), 0.05)
        b.add(cv, cf, C["shrub"], M_LEAF, np.array([0.07, 0.13, 0.04]) * rng.uniform(0.6, 1.5), "shrub")
    n_tufts = int(rng.integers(60, 160)) * (2 if condition in ("boulder_field", "forest") else 1)
    for k in range(n_tufts):
        x, y = rng.uniform(-1, length + 1), rng.uniform(-width / 2, width / 2)
        if abs(y - path_y(x)) < 0.6:
            continue
        z = float(ground(np.array([[x, y]]))[0])
        dry = rng.random() < 0.4
        col = np.array([0.30, 0.26, 0.12]) if dry else np.array([0.09, 0.17, 0.04])
        gv, gf = grass_tuft(rng, np.array([x, y, z - 0.02]), rng.uniform(0.1, 0.4), int(rng.integers(6, 14)))
        b.add(gv, gf, C["grass"], M_GRASS, col * rng.uniform(0.7, 1.3), "grass")

    # --- terrain heightfield (with the face's back cut out)
    step = 0.05
    gx = np.arange(-3, length + 3, step)
    gy = np.arange(-width / 2 - 3, width / 2 + 3 + (6 if scree else 0), step)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    xy = np.column_stack([X.ravel(), Y.ravel()])
    Z = ground(xy)
    gravel_rough = terrain_class(xy) == C["gravel"]
    Z = Z + gravel_rough * 0.02 * fbm(xy, 0.08, seed + 14, 2)
    tv = np.column_stack([xy, Z])
    tf = _grid_faces(len(gx), len(gy))
    if face is not None:
        keep = tv[tf].mean(axis=1)[:, 1] < face["y"] + 0.2
        tf = tf[keep]
    b.parts.insert(0, Part(tv, tf, C["soil"], 0, M_TERRAIN, soil, 0, 0.0, seed + 1))
    P["canopies"] = [list(map(float, c)) for c in canopies]
    return b, P, ground, terrain_class, path_y, soil, liths


# -- sensing --------------------------------------------------------------------------------------------------

def _draw_knobs(rng, condition):
    k = dict(
        lidar=str(rng.choice(["spin32", "spin64", "rosette"], p=[0.35, 0.3, 0.35])),
        height=float(rng.uniform(0.4, 0.7)),
        range_sigma=float(rng.uniform(0.01, 0.03)),
        voxel=float(rng.uniform(0.01, 0.05)),
        drift_xy=float(rng.uniform(0.01, 0.08)),
        drift_yaw_deg=float(rng.uniform(0.05, 0.6)),
        misreg_deg=float(rng.uniform(0.2, 1.0)),
        sun_elev=float(rng.uniform(12, 70)),
        sun_az=float(rng.uniform(0, 360)),
        overcast=bool(rng.random() < 0.25),
        exposure_jitter=float(rng.uniform(0.1, 0.35)),
        wb_jitter=float(rng.uniform(0.02, 0.08)),
        black_share=float(rng.uniform(0.003, 0.03)),
        outliers=float(rng.uniform(0.0002, 0.001)),
        frames=int(rng.integers(24, 34)),
    )
    if condition == "tall_blocks":
        k["height"] = float(rng.uniform(0.4, 0.5))
    if condition.startswith("outcrop"):
        k["look_side_deg"] = float(rng.uniform(35, 60))
    if condition == "outcrop_talus":
        k.update(sun_elev=float(rng.uniform(8, 18)), overcast=False, lidar="rosette", pitch_bias_deg=-20.0)
    if condition == "outcrop_wall":
        k["lidar"] = "spin64"
    if condition == "degraded":
        k.update(range_sigma=float(rng.uniform(0.025, 0.03)), drift_xy=float(rng.uniform(0.08, 0.15)),
                 drift_yaw_deg=float(rng.uniform(0.6, 1.0)), misreg_deg=float(rng.uniform(1.0, 1.5)),
                 voxel=float(rng.uniform(0.04, 0.05)), black_share=float(rng.uniform(0.05, 0.1)))
    return k


def _lidar_rays(kind, rng, n_az):
    """Unit ray directions in the sensor frame (x forward, z up) for one keyframe."""
    if kind.startswith("spin"):
        beams = 32 if kind == "spin32" else 64
        el = np.radians(np.linspace(-22.5, 22.5, beams)) if beams == 64 else \
            np.radians(np.concatenate([np.linspace(-25, -6, 14), np.linspace(-5, 15, 18)]))
        az = np.arange(n_az) / n_az * 2 * np.pi + rng.uniform(0, 2 * np.pi / n_az)
        E, A = np.meshgrid(el, az, indexing="ij")
        E = E + rng.normal(scale=0.0005, size=E.shape)
        return np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
    # Livox-like rosette: 6 emitters tracing a rose whose petals rotate, 70 deg circular field
    n = 8000 * 6
    t = rng.uniform(0, 1, n)
    t.sort()
    em = np.arange(n) % 6
    rho = np.radians(35) * np.sin(2 * np.pi * 270.0 * t + em * 0.5 + rng.uniform(0, 6.3))
    th = 2 * np.pi * 17.3 * t + em * np.pi / 3 + rng.uniform(0, 6.3)
    return np.column_stack([np.cos(rho), np.sin(rho) * np.cos(th), np.sin(rho) * np.sin(th)])


def _trajectory(rng, knobs, ground, path_y, length, frames):
    """Keyframe poses (R_world_lidar (F,3,3), p (F,3)) out along the path and back on a parallel line."""
    half = frames // 2
    xo = np.linspace(0.2, length - 0.2, half)
    xb = np.linspace(length - 0.2, 0.2, frames - half)
    x = np.concatenate([xo, xb])
    off = np.concatenate([np.zeros(half), np.full(frames - half, rng.uniform(0.3, 0.8))])
    y = path_y(x) + off
    heading = np.concatenate([np.zeros(half), np.full(frames - half, np.pi)])
    heading += np.radians(rng.normal(scale=12, size=frames))  # looking around
    look = np.radians(knobs.get("look_side_deg", 0.0))  # turned towards a feature on the +y side
    heading += np.concatenate([np.full(half, look), np.full(frames - half, -look)])
    z = ground(np.column_stack([x, y])) + knobs["height"] + rng.normal(scale=0.01, size=frames)
    pitch = np.radians(rng.normal(scale=1.5, size=frames))
    roll = np.radians(rng.normal(scale=1.5, size=frames))
    mount_pitch = np.radians(rng.uniform(5, 15)) if knobs["lidar"] == "rosette" else np.radians(rng.uniform(0, 4))
    mount_pitch += np.radians(knobs.get("pitch_bias_deg", 0.0))
    R = np.stack([_rot_z(h) @ _rot_y(p + mount_pitch) @ _rot_x(r) for h, p, r in zip(heading, pitch, roll)])
    return R, np.column_stack([x, y, z])


def _cast(mesh_ray, origins, dirs):
    loc, ir, it = mesh_ray.intersects_location(origins, dirs, multiple_hits=False)
    return loc, ir, it


def _albedo(parts, pidx, p, n, terrain_class, ground, soil, seed):
    """Linear albedo (M,3) and semantic (M,) of the surface points p on parts pidx."""
    M = len(p)
    alb = np.zeros((M, 3))
    sem = np.array([parts[i].sem for i in range(len(parts))], np.uint8)[pidx]
    mat = np.array([parts[i].mat for i in range(len(parts))])[pidx]
    col = np.array([parts[i].colour for i in range(len(parts))])[pidx]
    lith = np.array([parts[i].lith for i in range(len(parts))])[pidx]
    moss = np.array([parts[i].moss for i in range(len(parts))])[pidx]
    pseed = np.array([parts[i].seed for i in range(len(parts))])[pidx]
    fine = vnoise(p, 0.012, seed + 1)
    mid = vnoise(p, 0.15, seed + 2)
    m = mat == M_TERRAIN
    if m.any():
        cls = terrain_class(p[m, :2])
        sem[m] = cls
        a = soil * (0.75 + 0.5 * vnoise(p[m], 1.5, seed + 3))[:, None] * (0.85 + 0.3 * fine[m])[:, None]
        a = np.where((vnoise(p[m], 2.5, seed + 4) > 0.75)[:, None], a * 0.6, a)  # moist patches
        hard = cls == C["hard_soil"]
        a[hard] = a[hard] * 0.6 + 0.4 * np.array([0.33, 0.30, 0.27]) * (0.9 + 0.2 * fine[m][hard, None])
        lit = cls == C["leaf_litter"]
        leaf_cols = np.array([[0.30, 0.14, 0.05], [0.40, 0.28, 0.08], [0.18, 0.10, 0.05], [0.12, 0.09, 0.05]])
        a[lit] = leaf_cols[(vnoise(p[m][lit], 0.03, seed + 5) * 3.999).astype(int)]
        grv = cls == C["gravel"]
        g = LITHOLOGY["granite"] * 0.5 + soil * 0.5
        a[grv] = g * (0.6 + 0.8 * vnoise(p[m][grv], 0.04, seed + 6))[:, None]
        alb[m] = a
    m = mat == M_ROCK
    if m.any():
        base = col[m] * (0.85 + 0.3 * mid[m])[:, None]
        L = lith[m]
        gran = (L == 0) | (L == 4)
        grains = vnoise(p[m], 0.006, seed + 7)
        base[gran] *= np.where(grains[gran] > 0.8, 1.6, np.where(grains[gran] < 0.2, 0.4, 1.0))[:, None]
        sand = L == 1
        bed = 0.5 + 0.5 * np.sin(p[m][:, 2] * 2 * np.pi / 0.07 + 3 * mid[m])
        base[sand] *= (0.8 + 0.35 * bed[sand])[:, None]
        base *= (0.8 + 0.4 * fine[m])[:, None]
        # joints and cracks (dark), iron staining, lichen, dirt near the ground
        crack = vnoise(p[m], 0.25, seed + 8)
        base[np.abs(crack - 0.5) < 0.015] *= 0.35
        lichen = vnoise(p[m], 0.12, seed + 9) > 0.82
        lich_col = np.array([[0.45, 0.47, 0.38], [0.55, 0.30, 0.05], [0.08, 0.08, 0.07]])[(mid[m] * 2.999).astype(int)]
        base = np.where(lichen[:, None], lich_col, base)
        hz = p[m][:, 2] - ground(p[m][:, :2])
        dirt = np.clip(1 - hz / 0.2, 0, 1) * 0.7
        base = base * (1 - dirt[:, None]) + soil * dirt[:, None]
        # moss: a cushion on up-facing and low, shaded parts (a vegetation layer on the rock: semantic rock_moss)
        mossy = (vnoise(p[m], 0.3, seed + 10) < moss[m] * (0.6 + 0.8 * np.clip(n[m][:, 2], 0, 1)))
        base = np.where(mossy[:, None], np.array([0.07, 0.14, 0.03]) * (0.7 + 0.6 * fine[m][:, None]), base)
        s = sem[m]
        s[mossy] = C["rock_moss"]
        sem[m] = s
        alb[m] = base
    m = mat == M_BARK
    if m.any():
        furrow = vnoise(p[m] * [1, 1, 0.2], 0.03, seed + 11)
        alb[m] = col[m] * (0.55 + 0.7 * furrow)[:, None] * (0.9 + 0.2 * fine[m])[:, None]
        base_moss = (p[m][:, 2] - ground(p[m][:, :2]) < 0.3) & (mid[m] > 0.5)
        alb[m] = np.where(base_moss[:, None], np.array([0.08, 0.13, 0.04]), alb[m])
    m = (mat == M_LEAF) | (mat == M_GRASS)
    if m.any():
        alb[m] = col[m] * (0.6 + 0.8 * vnoise(p[m], 0.05, seed + 12))[:, None]
        dry = vnoise(p[m], 0.4, seed + 13) > 0.85
        alb[m] = np.where(dry[:, None], np.array([0.32, 0.22, 0.10]), alb[m])
    m = mat == M_STONE
    if m.any():
        alb[m] = col[m] * (0.7 + 0.5 * (pseed[m] % 97)[:, None] / 97) * (0.85 + 0.3 * fine[m])[:, None]
        coated = (pseed[m] % 3) == 0
        alb[m] = np.where(coated[:, None], alb[m] * 0.4 + soil * 0.6, alb[m])
    return np.clip(alb, 0.005, 0.95), sem


def generate_scene(seed: int, condition: str = "tall_blocks", **overrides) -> Scene:
    """One scene: ``condition`` in CONDITIONS, everything drawn from ``seed`` (same seed -> same scene)."""
    t0 = time.perf_counter()
    rng = np.random.default_rng([seed, CONDITIONS.index(condition), 1])
    knobs = _draw_knobs(rng, condition)
    knobs.update(overrides)
    b, P, ground, terrain_class, path_y, soil, liths = build_scene(seed, condition, knobs)
    parts = b.parts
    nv = np.cumsum([0] + [len(p.v) for p in parts])
    V = np.vstack([p.v for p in parts])
    F = np.vstack([p.f + o for p, o in zip(parts, nv[:-1])])
    face_part = np.concatenate([np.full(len(p.f), i, np.int32) for i, p in enumerate(parts)])
    inst_of_part = np.array([p.inst for p in parts], np.int32)
    mesh = trimesh.Trimesh(V, F, process=False)
    fn = mesh.face_normals
    t_build = time.perf_counter() - t0

    # --- LiDAR keyframes
    frames = knobs["frames"]
    R, pos = _trajectory(rng, knobs, ground, path_y, P["site_length"], frames)
    n_az = 900 if knobs["lidar"] == "spin32" else 700
    ray = mesh.ray
    O, D, FR = [], [], []
    for k in range(frames):
        d = _lidar_rays(knobs["lidar"], rng, n_az) @ R[k].T
        O.append(np.broadcast_to(pos[k], d.shape))
        D.append(d)
        FR.append(np.full(len(d), k, np.int32))
    O, D, FR = np.vstack(O), np.vstack(D), np.concatenate(FR)
    loc, ir, it = _cast(ray, O, D)
    rng_true = np.linalg.norm(loc - O[ir], axis=1)
    n_hit = fn[it]
    cosi = np.abs(np.einsum("ij,ij->i", n_hit, D[ir]))
    ok = (rng_true > 0.6) & (rng_true < 30) & (rng.random(len(ir)) < np.clip(cosi * 6, 0, 1))
    loc, ir, it, rng_true = loc[ok], ir[ok], it[ok], rng_true[ok]
    frame = FR[ir]
    d_ray = D[ir]
    sigma = knobs["range_sigma"] * (0.6 + 0.4 * np.clip(rng_true / 10, 0, 2))
    meas = rng_true + rng.normal(size=len(ir)) * sigma
    # mixed returns: a beam (0.2-0.3 deg footprint) straddling a depth edge returns an in-between range
    side = np.cross(d_ray, rng.normal(size=d_ray.shape))
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    d2 = d_ray + side * np.radians(rng.uniform(0.2, 0.3))
    d2 /= np.linalg.norm(d2, axis=1, keepdims=True)
    l2, i2, _ = _cast(ray, O[ir], d2)
    r2 = np.full(len(ir), np.inf)
    r2[i2] = np.linalg.norm(l2 - O[ir][i2], axis=1)
    mixed = (np.abs(r2 - rng_true) > 0.05) & np.isfinite(r2) & (rng.random(len(ir)) < 0.3)
    tmix = rng.uniform(0.2, 0.8, len(ir))
    meas = np.where(mixed, tmix * meas + (1 - tmix) * np.where(np.isfinite(r2), r2, 0), meas)
    # dust/insect outliers: a return at a random short range along the ray
    outl = rng.random(len(ir)) < knobs["outliers"]
    meas[outl] = rng.uniform(0.7, 1, outl.sum()) * meas[outl]
    p_sensor = np.einsum("fji,fj->fi", R[frame], d_ray * meas[:, None])  # sensor-frame point (R^T d r)
    part = face_part[it]
    t_cast = time.perf_counter() - t0 - t_build

    # --- truth at the hit
    p_true = loc
    n_true = np.where((np.einsum("ij,ij->i", fn[it], d_ray) > 0)[:, None], -fn[it], fn[it])
    alb, sem = _albedo(parts, part, p_true, n_true, terrain_class, ground, soil, seed)
    sem = sem.copy()
    sem[outl] = C["outlier"]
    inst = inst_of_part[part]
    inst[outl] = -1

    # --- drifting registration: random-walk translation and yaw per keyframe
    steps_xy = rng.normal(size=(frames, 2))
    walk = np.cumsum(steps_xy, axis=0)
    walk *= knobs["drift_xy"] / max(np.abs(walk).max(), 1e-9)
    yaw_walk = np.cumsum(rng.normal(size=frames))
    yaw_walk *= np.radians(knobs["drift_yaw_deg"]) / max(np.abs(yaw_walk).max(), 1e-9)
    jitter = rng.normal(scale=0.004, size=(frames, 3))
    walk = walk - walk[0]
    yaw_walk = yaw_walk - yaw_walk[0]
    Rb = np.stack([_rot_z(a) @ R[k] for k, a in enumerate(yaw_walk)])
    pb = pos + np.column_stack([walk, np.zeros(frames)]) + jitter
    p_map = np.einsum("fij,fj->fi", Rb[frame], p_sensor) + pb[frame]

    # --- colour: cameras beside the LiDAR with a small calibration error; the pixel shows what the true
    # camera sees along the misregistered ray (colour bleeds over depth edges, silhouettes take sky colour)
    if knobs["lidar"] == "rosette":
        cams = [0.0]
    else:
        cams = [0.0, np.radians(100), -np.radians(100)]
    cam_off = np.array([0.06, 0.0, -0.05])
    local = np.einsum("fji,fj->fi", R[frame], p_true - pos[frame]) - cam_off  # in the LiDAR frame
    best = np.full(len(local), -1)
    best_cos = np.full(len(local), -2.0)
    for ci, yaw in enumerate(cams):
        ax = np.array([np.cos(yaw), np.sin(yaw), 0])
        dl = local / np.linalg.norm(local, axis=1, keepdims=True)
        c = dl @ ax
        ang_h = np.abs(np.arctan2(dl @ np.array([-np.sin(yaw), np.cos(yaw), 0]), c))
        ang_v = np.abs(np.arctan2(dl[:, 2], c))
        inside = (c > 0) & (ang_h < np.radians(45)) & (ang_v < np.radians(35))
        upd = inside & (c > best_cos)
        best[upd] = ci
        best_cos[upd] = c[upd]
    mis = np.radians(knobs["misreg_deg"])
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R_err = np.eye(3) + np.sin(mis) * K + (1 - np.cos(mis)) * K @ K
    cam_c = pos[frame] + np.einsum("fij,j->fi", R[frame], cam_off)
    seen = best >= 0
    cdir = (p_true - cam_c) @ R_err.T
    cdir /= np.linalg.norm(cdir, axis=1, keepdims=True)
    cidx = np.flatnonzero(seen)
    cl, cir, cit = _cast(ray, cam_c[cidx], cdir[cidx])
    sky = np.array([0.55, 0.65, 0.85]) * 3.0
    col_lin = np.tile(sky, (len(cidx), 1))
    if len(cir):
        cpart = face_part[cit]
        cn = fn[cit]
        cn = np.where((np.einsum("ij,ij->i", cn, cdir[cidx][cir]) > 0)[:, None], -cn, cn)
        c_alb, _ = _albedo(parts, cpart, cl, cn, terrain_class, ground, soil, seed)
        e = np.radians(knobs["sun_elev"])
        a = np.radians(knobs["sun_az"])
        s = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        sun_col = np.array([1.0, 0.85, 0.65]) if knobs["sun_elev"] < 20 else np.array([1.0, 0.96, 0.9])
        ns = cn @ s
        lit = np.zeros(len(cl))
        if not knobs["overcast"]:
            sh = np.flatnonzero(ns > 0)
            _, sir, sit = _cast(ray, cl[sh] + cn[sh] * 0.01, np.broadcast_to(s, (len(sh), 3)))
            vis = np.ones(len(sh))
            occ_sem = np.array([p.sem for p in parts])[face_part[sit]]
            vis[sir] = np.where(np.isin(occ_sem, [C["canopy"], C["shrub"], C["grass"]]), 0.2, 0.0)
            lit[sh] = ns[sh] * vis
        sun_e = 0.0 if knobs["overcast"] else 3.0
        sky_e = 1.6 if knobs["overcast"] else 0.7
        rad = c_alb * (sun_e * sun_col * lit[:, None] + sky_e * np.array([0.8, 0.88, 1.0]) * (0.6 + 0.4 * cn[:, 2:3]))
        col_lin[cir] = rad
    colour = np.zeros((len(local), 3))
    colour[cidx] = col_lin
    # per-frame auto exposure (lagging, jittered) and white balance
    lum = colour @ np.array([0.3, 0.59, 0.11])
    fl = np.bincount(frame[seen], weights=np.log(lum[seen] + 1e-3), minlength=frames) / \
        np.maximum(np.bincount(frame[seen], minlength=frames), 1)
    fl = np.convolve(np.pad(fl, 2, mode="edge"), np.ones(3) / 3, mode="same")[2:-2]  # lag
    expo = 0.22 / np.exp(fl) * np.exp(rng.normal(scale=knobs["exposure_jitter"], size=frames))
    wb_scene = np.exp(rng.normal(scale=0.06, size=3))
    wb = wb_scene * np.exp(rng.normal(scale=knobs["wb_jitter"], size=(frames, 3)))
    v = colour * expo[frame, None] * wb[frame]
    v = np.clip(v, 0, None) ** (1 / 2.2)
    v = v / (1 + 0.25 * v)  # a soft shoulder before clipping
    rgb = np.clip(v * 300 + rng.normal(scale=2.5, size=v.shape), 0, 255)
    colourless = ~seen | (rng.random(len(local)) < knobs["black_share"])
    rgb[colourless] = 0
    # points never in a camera image: most are dropped (an RGB map); a few stay, black
    drop = ~seen & (rng.random(len(local)) > 0.15)
    keep = ~drop
    t_colour = time.perf_counter() - t0 - t_build - t_cast

    # --- crop to the site and voxel-downsample (PCL VoxelGrid-like: centroid, mean colour of coloured returns)
    y_lo, y_hi = -P["site_width"] / 2 - 1, P["site_width"] / 2 + 1
    if "face" in P:  # the whole face, and little of the flat in front of it
        y_lo = -2.5
        y_hi = P["face"]["y"] + P["face"]["height"] / np.tan(np.radians(P["face"]["dip"])) + 3.0
    site = (p_map[:, 0] > -1.5) & (p_map[:, 0] < P["site_length"] + 1.5) & (p_map[:, 1] > y_lo) & (p_map[:, 1] < y_hi)
    if knobs["voxel"] < 0.025 and "face" not in P:
        # a fine map is kept only near the walked line (a local map): within 4.5 m of a keyframe
        from scipy.spatial import cKDTree

        near, _ = cKDTree(pos[:, :2]).query(p_map[:, :2], distance_upper_bound=4.5)
        site &= np.isfinite(near)
        P["local_map_radius"] = 4.5
    keep &= site & (p_map[:, 2] < pos[:, 2].max() + 6)
    pm, rgbk, semk, instk, colk = p_map[keep], rgb[keep], sem[keep], inst[keep], ~colourless[keep]
    labk = np.isin(semk, list(ROCK_CLASSES)).astype(np.int64)
    voxel = knobs["voxel"]
    direction = 0
    for _ in range(40):  # the drawn voxel, coarsened or refined (1-6 cm) until the map holds 80-150 k points
        key = np.floor(pm / voxel).astype(np.int64)
        key -= key.min(axis=0)
        span = key.max(axis=0) + 1
        _, inv = np.unique((key[:, 0] * span[1] + key[:, 1]) * span[2] + key[:, 2], return_inverse=True)
        inv = inv.ravel()
        nvox = int(inv.max()) + 1
        if nvox > 150_000 and direction >= 0 and voxel < 0.05:
            direction, voxel = 1, min(voxel * 1.08, 0.05)
        elif nvox < 80_000 and direction <= 0 and voxel > 0.01:
            direction, voxel = -1, max(voxel / 1.08, 0.01)
        else:
            break
    cnt = np.bincount(inv, minlength=nvox)
    xyz = np.column_stack([np.bincount(inv, weights=pm[:, j], minlength=nvox) for j in range(3)]) / cnt[:, None]
    ccnt = np.bincount(inv, weights=colk, minlength=nvox)
    rgb_v = np.column_stack([np.bincount(inv, weights=rgbk[:, j] * colk, minlength=nvox) for j in range(3)])
    rgb_v = np.where(ccnt[:, None] > 0, rgb_v / np.maximum(ccnt, 1)[:, None], 0)
    label = (np.bincount(inv, weights=labk, minlength=nvox) > cnt / 2).astype(np.uint8)
    agree = labk == label[inv]

    def mode(values, nvals):
        k2 = inv[agree].astype(np.int64) * nvals + values[agree]
        u, c = np.unique(k2, return_counts=True)
        order = np.lexsort((-c, u // nvals))
        first = np.ones(len(order), bool)
        first[1:] = (u[order] // nvals)[1:] != (u[order] // nvals)[:-1]
        out = np.zeros(nvox, np.int64)
        out[u[order][first] // nvals] = u[order][first] % nvals
        return out

    semantic = mode(semk.astype(np.int64), len(CLASSES)).astype(np.uint8)
    instance = (mode(instk.astype(np.int64) + 1, len(b.objects) + 1) - 1).astype(np.int32)
    if nvox > 150_000:  # still too many at 5 cm: the map keeps a random 150 k (a point budget)
        sub = np.sort(rng.choice(nvox, 150_000, replace=False))
        xyz, rgb_v, label, semantic, instance = xyz[sub], rgb_v[sub], label[sub], semantic[sub], instance[sub]
        nvox = 150_000
    # map frame: gravity aligned, origin at the first LiDAR position as the odometry believes it
    xyz = xyz - pb[0]
    t_total = time.perf_counter() - t0
    counts = np.bincount(instance[instance >= 0], minlength=len(b.objects))
    for o in b.objects:
        o["points"] = int(counts[o["id"]])
    P.update(generator_sha=generator_sha(), knobs=knobs, voxel_used=float(voxel), returns=int(len(ir)), points=int(nvox),
             rock_share=float(label.mean()), origin_world=pb[0].tolist(),
             lidar_positions_map=(pos - pb[0]).tolist(),
             timings=dict(build=t_build, cast=t_cast, colour=t_colour, total=t_total))
    return Scene(xyz.astype(np.float32), rgb_v.astype(np.uint8), label, semantic, instance, P,
                 [o for o in b.objects if o["points"] > 0])


def generator_sha() -> str:
    """The first 12 hex digits of this file's SHA-1: scenes cached by another version are regenerated."""
    import hashlib

    return hashlib.sha1(Path(__file__).read_bytes()).hexdigest()[:12]


def save(scene: Scene, out: Path) -> None:
    from plyfile import PlyData, PlyElement

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    v = np.empty(len(scene.xyz), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"),
                                       ("red", "u1"), ("green", "u1"), ("blue", "u1")])
    v["x"], v["y"], v["z"] = scene.xyz.T
    v["red"], v["green"], v["blue"] = scene.rgb.T
    tmp = out / "cloud.ply.tmp"
    PlyData([PlyElement.describe(v, "vertex")], text=False).write(str(tmp))
    tmp.replace(out / "cloud.ply")
    np.save(out / "labels.npy", scene.label.astype(np.uint8))
    np.save(out / "semantic.npy", scene.semantic.astype(np.uint8))
    np.save(out / "instance.npy", scene.instance.astype(np.int32))
    (out / "classes.json").write_text(json.dumps(dict(classes=list(CLASSES), rock=sorted(int(c) for c in ROCK_CLASSES)),
                                                 indent=1))
    (out / "scene.json").write_text(json.dumps(dict(params=scene.params, objects=scene.instances), indent=1,
                                               default=float))


def load(out: Path) -> Scene:
    from plyfile import PlyData

    out = Path(out)
    v = PlyData.read(str(out / "cloud.ply"))["vertex"].data
    meta = json.loads((out / "scene.json").read_text())
    return Scene(np.column_stack([v["x"], v["y"], v["z"]]), np.column_stack([v["red"], v["green"], v["blue"]]),
                 np.load(out / "labels.npy"), np.load(out / "semantic.npy"), np.load(out / "instance.npy"),
                 meta["params"], meta["objects"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--condition", default="tall_blocks", choices=CONDITIONS)
    ap.add_argument("-o", "--output", type=Path, required=True)
    a = ap.parse_args(argv)
    s = generate_scene(a.seed, a.condition)
    save(s, a.output)
    print(f"{a.output}: {len(s.xyz)} points, rock {100 * s.rock_fraction:.1f} %, voxel {100 * s.params['voxel_used']:.1f} cm, "
          f"{s.params['timings']['total']:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
