"""closerange_holdout2: independent held-out close-range single-rock views for `rocksight pose`.

    .venv/bin/python benchmarks/closerange_holdout2/generator.py --sensor stereo --seed 3 -o /tmp/v

Written from general knowledge of field geology and of RGB-D / stereo / LiDAR sensing, without reading
rocksight's simulator, segmenter, sampler or any other benchmark's generator. One view = one seeded
scene (world frame: z up, the target rock near the origin) seen by one sensor; the cloud is written in
the camera optical frame (x right, y down, z forward), with the true hand-eye ``T_base_cam``.

Object classes (``labels.npy``, one per point: the class of the noise-free surface the point's own
pixel ray or beam meets): 0 soil, 1 TARGET ROCK, 2 second rock, 3 gravel and pebbles, 4 grass,
5 leaf litter. ``artefact.npy`` flags points that lie on no surface (flying pixels, mixed returns,
fattened stereo edges). Do not tune rocksight on this set (README.md).
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh
from trimesh.ray.ray_pyembree import RayMeshIntersector

SENSORS = ("rgbd", "stereo", "lidar")
VERSION = 1
SOIL, ROCK, ROCK2, GRAVEL, GRASS, LITTER = range(6)
CLASS_NAMES = ("soil", "rock", "second_rock", "gravel", "grass", "litter")

_UNIT_SPHERE: dict[int, trimesh.Trimesh] = {}


def _sphere(sub: int) -> trimesh.Trimesh:
    if sub not in _UNIT_SPHERE:
        _UNIT_SPHERE[sub] = trimesh.creation.icosphere(subdivisions=sub)
    return _UNIT_SPHERE[sub]


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _rot_axis(axis, ang):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(ang) * k + (1 - np.cos(ang)) * k @ k


def _random_rotation(rng):
    q = _unit(rng.normal(size=4))
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _tilted_up_rotation(rng, max_tilt_deg):
    """A rotation that keeps its own z within ``max_tilt_deg`` of world up, any yaw."""
    yaw = _rot_axis([0, 0, 1], rng.uniform(0, 2 * np.pi))
    tilt = _rot_axis([np.cos(a := rng.uniform(0, 2 * np.pi)), np.sin(a), 0], np.radians(rng.uniform(0, max_tilt_deg)))
    return tilt @ yaw


class Waves:
    """Band-limited random field: a sum of plane waves with wavelengths log-uniform in [lo, hi] m and
    amplitude ~ wavelength**hurst, scaled to unit RMS. Evaluated at any (N, dim) positions."""

    def __init__(self, rng, lo, hi, n=32, hurst=1.0, dim=3):
        lam = np.exp(rng.uniform(np.log(lo), np.log(hi), n))
        k = _unit(rng.normal(size=(n, dim))) * (2 * np.pi / lam)[:, None]
        amp = lam ** hurst
        self.amp = (amp / np.sqrt(0.5 * np.sum(amp ** 2))).astype(np.float32)
        self.phase = rng.uniform(0, 2 * np.pi, n).astype(np.float32)
        self.kT = k.T.astype(np.float32)

    def rms_slope(self):
        """RMS gradient magnitude of the unit-RMS field [1/m]: amplitude x this = RMS slope."""
        return float(np.sqrt(0.5 * np.sum((self.amp * np.linalg.norm(self.kT, axis=0)) ** 2)))

    def __call__(self, x):
        x = np.asarray(x, np.float32)
        out = np.empty(len(x))
        for s in range(0, len(x), 65536):
            ph = x[s:s + 65536] @ self.kT
            ph += self.phase
            out[s:s + 65536] = np.sin(ph, out=ph) @ self.amp
        return out


# ----------------------------------------------------------------------------------------------- colour
# linear-light albedo (r, g, b) of rock types a field team meets, with a texture recipe
LITHOLOGIES = {
    "granite": dict(base=(0.46, 0.42, 0.40), speckle=0.45, grain=(0.002, 0.006), spec=(0.0, 0.15)),
    "basalt": dict(base=(0.075, 0.075, 0.08), speckle=0.15, grain=(0.002, 0.01), spec=(0.0, 0.35)),
    "sandstone": dict(base=(0.52, 0.40, 0.27), speckle=0.12, grain=(0.003, 0.02), spec=(0.0, 0.05)),
    "red_sandstone": dict(base=(0.42, 0.22, 0.15), speckle=0.12, grain=(0.003, 0.02), spec=(0.0, 0.05)),
    "limestone": dict(base=(0.58, 0.57, 0.53), speckle=0.10, grain=(0.004, 0.03), spec=(0.0, 0.1)),
    "schist": dict(base=(0.32, 0.32, 0.31), speckle=0.30, grain=(0.002, 0.008), spec=(0.1, 0.6)),
    "quartzite": dict(base=(0.68, 0.66, 0.62), speckle=0.08, grain=(0.003, 0.02), spec=(0.1, 0.5)),
}
LICHEN = np.array([[0.55, 0.58, 0.28], [0.75, 0.45, 0.12], [0.72, 0.72, 0.66], [0.25, 0.30, 0.12]])


@dataclass
class Material:
    """Procedural solid texture of one object: albedo as a function of world position."""

    base: np.ndarray
    speckle: float = 0.1
    fine: Waves | None = None
    coarse: Waves | None = None
    bands: tuple | None = None          # (unit normal, wavelength m, contrast)
    lichen: tuple | None = None         # (Waves, threshold, colour)
    stain: tuple | None = None          # (Waves, threshold, colour)
    spec: float = 0.0
    shininess: float = 40.0

    def albedo(self, x, n):
        a = np.tile(self.base, (len(x), 1))
        if self.fine is not None:
            a *= np.clip(1 + self.speckle * self.fine(x), 0.2, 2.5)[:, None]
        if self.coarse is not None:
            a *= np.clip(1 + 0.15 * self.coarse(x), 0.5, 1.6)[:, None]
        if self.bands is not None:
            nb, lam, c = self.bands
            a *= (1 + c * np.sin(2 * np.pi * (x @ nb) / lam))[:, None]
        if self.stain is not None:
            w, th, col = self.stain
            m = np.clip((w(x) - th) * 2, 0, 0.7)[:, None]
            a = a * (1 - m) + m * col
        if self.lichen is not None:
            w, th, col = self.lichen
            up = np.clip(n[:, 2], 0, 1)                       # lichen favours faces open to the sky
            m = ((w(x) + 0.8 * up) > th)[:, None] * 0.9
            a = a * (1 - m) + m * col
        return np.clip(a, 0.01, 0.95)


def _rock_material(rng, lith=None, lichen_p=0.4):
    lith = lith or rng.choice(list(LITHOLOGIES))
    p = LITHOLOGIES[lith]
    base = np.array(p["base"]) * rng.uniform(0.8, 1.2) * rng.uniform(0.93, 1.07, 3)
    m = Material(base=base, speckle=p["speckle"], fine=Waves(rng, *p["grain"], n=12, hurst=0.3),
                 coarse=Waves(rng, 0.03, 0.3, n=6), spec=rng.uniform(*p["spec"]),
                 shininess=rng.uniform(15, 150))
    if rng.random() < 0.35:
        m.stain = (Waves(rng, 0.04, 0.25, n=6), rng.uniform(0.6, 1.4), np.array([0.45, 0.26, 0.12]))
    if rng.random() < lichen_p:
        m.lichen = (Waves(rng, 0.01, 0.08, n=8, hurst=0.6), rng.uniform(1.2, 2.2),
                    LICHEN[rng.integers(len(LICHEN))] * rng.uniform(0.85, 1.1))
    return lith, m


# ----------------------------------------------------------------------------------------------- rocks
def _rock_radius(rng, shape, size, u):
    """Radius along unit directions u (V, 3) of a rock of largest dimension ``size`` (m), in its own frame,
    and a dict describing it."""
    a = size / 2
    if shape in ("block", "layered_block"):
        # angular jointed block: three joint sets (near-orthogonal planes) cut it, plus broken corners
        b, c = a * rng.uniform(0.55, 0.9), a * rng.uniform(0.35, 0.75)
        Q = np.eye(3) if rng.random() < 0.5 else _rot_axis(rng.normal(size=3), np.radians(rng.uniform(0, 12)))
        normals, dists = [], []
        for i, h in enumerate((a, b, c)):
            for s in (1, -1):
                n = _rot_axis(rng.normal(size=3), np.radians(rng.uniform(0, 10))) @ (s * Q[:, i])
                normals.append(n)
                dists.append(h * rng.uniform(0.85, 1.15))
        for _ in range(rng.integers(2, 7)):
            n = _unit(rng.normal(size=3))
            support = np.abs(n) @ np.array([a, b, c])
            normals.append(n)
            dists.append(support * rng.uniform(0.7, 0.93))
        N, D = np.array(normals), np.array(dists)
        cos = u @ N.T
        r_i = np.where(cos > 1e-6, D / np.maximum(cos, 1e-6), 1e3)
        s = rng.uniform(0.003, 0.012)                      # edge rounding by weathering
        rmin = r_i.min(axis=1)
        r = rmin - s * np.log(np.exp(-(r_i - rmin[:, None]) / s).sum(axis=1))
        return r, dict(half_axes=[a, b, c], edge_rounding=s, cuts=len(N))
    if shape in ("slab", "layered_slab"):
        b, c = a * rng.uniform(0.5, 0.9), a * rng.uniform(0.12, 0.3)
        p = rng.uniform(3.0, 7.0)
        r = (np.abs(u[:, 0] / a) ** p + np.abs(u[:, 1] / b) ** p + np.abs(u[:, 2] / c) ** p) ** (-1 / p)
        return r, dict(half_axes=[a, b, c], squareness=p)
    # rounded cobble / boulder (also the vesicular one): an ellipsoid deformed at low frequency
    b, c = a * rng.uniform(0.6, 0.92), a * rng.uniform(0.4, 0.8)
    r = 1 / np.sqrt((u[:, 0] / a) ** 2 + (u[:, 1] / b) ** 2 + (u[:, 2] / c) ** 2)
    r *= 1 + rng.uniform(0.03, 0.09) * Waves(rng, 0.6, 2.0, n=8)(u)
    return r, dict(half_axes=[a, b, c])


def build_rock(rng, shape, size, sub=6):
    """Vertices (V, 3) and faces of one rock in its own frame (centre at 0), with its surface relief."""
    sph = _sphere(sub)
    u = np.asarray(sph.vertices)
    r, info = _rock_radius(rng, shape, size, u)
    v = u * r[:, None]
    edge = np.sqrt(4 * np.pi * np.mean(r) ** 2 / len(sph.faces) * 4 / np.sqrt(3))   # mean mesh edge [m]
    info["mesh_edge"] = float(edge)
    # joint-surface undulation and grain-scale roughness, radial; no wavelength under 2.5 mesh edges
    # (the mesh could not carry it: it would alias into per-vertex jitter)
    # amplitudes set by RMS slope (deg): water-worn cobbles smooth, jointed and weathered faces rougher
    und_deg, grain_deg = {"cobble": ((0.5, 2.5), (0.5, 2.5)), "slab": ((1, 4), (1, 4)),
                          "layered_slab": ((1, 4), (1, 4))}.get(shape, ((1.5, 5), (1.5, 6)))
    w_und = Waves(rng, 0.04, 0.2, n=12)
    w_grain = Waves(rng, max(0.003, 2.5 * edge), 0.025, n=24, hurst=0.5)
    a_und = np.tan(np.radians(rng.uniform(*und_deg))) / w_und.rms_slope()
    a_grain = np.tan(np.radians(rng.uniform(*grain_deg))) / w_grain.rms_slope()
    disp = a_und * w_und(v) + a_grain * w_grain(v)
    info.update(undulation_rms_mm=1000 * a_und, grain_rms_mm=1000 * a_grain)
    if shape.startswith("layered"):
        # foliation / bedding: differential weathering leaves recessed layers along one normal
        nf = (_rot_axis(rng.normal(size=3), np.radians(rng.uniform(0, 35))) @ [0, 0, 1]
              if shape == "layered_slab" else _unit(rng.normal(size=3)))
        lam, depth = rng.uniform(0.008, 0.04), rng.uniform(0.002, 0.007)
        ph = (v @ nf) / lam
        disp -= depth * (0.5 + 0.5 * np.sin(2 * np.pi * ph + 0.7 * np.sin(2 * np.pi * ph))) ** 3
        info.update(foliation_normal=nf.tolist(), layer_spacing=lam, layer_depth=depth)
    if shape == "vesicular":
        # gas vesicles / weathering pits: spherical dimples 2-10 mm across the surface
        from scipy.spatial import cKDTree

        area = 4 * np.pi * np.mean(r) ** 2
        npits = int(area * rng.uniform(1500, 5000))
        centres = v[rng.integers(len(v), size=npits)]
        rad = rng.uniform(max(0.002, 1.5 * edge), 0.01, npits)
        d, j = cKDTree(centres).query(v, k=3)
        pit = np.clip(1 - (d / rad[j]) ** 2, 0, None) * (0.6 * rad[j])
        disp -= pit.max(axis=1)
        info.update(pits=npits)
    v = v + u * disp[:, None]
    return v, np.asarray(sph.faces), info


def build_pebbles(rng, centres, radii, sub=1):
    """Many small stones at once: flattened, deformed ellipsoids. Returns vertices, faces, instance id."""
    sph = _sphere(sub)
    u = np.asarray(sph.vertices)
    f = np.asarray(sph.faces)
    n = len(centres)
    axes = radii[:, None] * np.column_stack([np.ones(n), rng.uniform(0.6, 0.95, n), rng.uniform(0.35, 0.75, n)])
    rots = np.array([_tilted_up_rotation(rng, 25) for _ in range(n)])
    bump = 1 + rng.uniform(-0.12, 0.12, (n, len(u)))
    local = u[None] * axes[:, None, :] * bump[..., None]
    verts = np.einsum("nij,nvj->nvi", rots, local) + centres[:, None, :]
    faces = f[None] + (np.arange(n) * len(u))[:, None, None]
    return verts.reshape(-1, 3), faces.reshape(-1, 3), np.repeat(np.arange(n), len(f))


def build_grass(rng, bases, heights, widths, lean):
    """Grass blades as 3-segment strips: vertices, faces, instance id (blade)."""
    n = len(bases)
    segs = 3
    t = np.linspace(0, 1, segs + 1)
    az = rng.uniform(0, 2 * np.pi, n)
    side = np.column_stack([np.cos(az), np.sin(az), np.zeros(n)])
    bend_dir = np.column_stack([-np.sin(az), np.cos(az), np.zeros(n)])
    bend = lean[:, None] * t[None] ** 2                                  # (n, segs+1), horizontal drift / height
    spine = (bases[:, None, :] + heights[:, None, None] * (t[None, :, None] * [0, 0, 1]
             + bend[..., None] * bend_dir[:, None, :]))
    w = widths[:, None] * (1 - 0.85 * t[None])
    left = spine - 0.5 * w[..., None] * side[:, None, :]
    right = spine + 0.5 * w[..., None] * side[:, None, :]
    verts = np.stack([left, right], axis=2).reshape(n, 2 * (segs + 1), 3)
    q = np.arange(segs) * 2
    fb = np.concatenate([np.column_stack([q, q + 1, q + 2]), np.column_stack([q + 1, q + 3, q + 2])])
    faces = fb[None] + (np.arange(n) * 2 * (segs + 1))[:, None, None]
    return verts.reshape(-1, 3), faces.reshape(-1, 3), np.repeat(np.arange(n), len(fb))


def build_leaves(rng, centres, normals, lengths):
    """Leaves as curled elliptic fans lying on the surface below them: vertices, faces, instance id."""
    n = len(centres)
    k = 10
    ang = np.linspace(0, 2 * np.pi, k, endpoint=False)
    width = rng.uniform(0.35, 0.6, n)
    curl = rng.uniform(0.0, 0.25, n)
    loc = np.zeros((n, k + 1, 3))
    loc[:, 1:, 0] = 0.5 * lengths[:, None] * np.cos(ang)[None]
    loc[:, 1:, 1] = 0.5 * lengths[:, None] * width[:, None] * np.sin(ang)[None]
    loc[:, 1:, 2] = curl[:, None] * lengths[:, None] * (loc[:, 1:, 1] / (0.5 * lengths[:, None])) ** 2 * 0.5
    loc[:, :, 2] += 0.002
    verts = np.empty_like(loc)
    for i in range(n):                                  # n <= ~200 leaves: a small loop over objects
        z = normals[i]
        x = _unit(np.cross(z, rng.normal(size=3)))
        y = np.cross(z, x)
        verts[i] = centres[i] + loc[i] @ np.array([x, y, z])
    c = np.arange(1, k + 1)
    fb = np.column_stack([np.zeros(k, int), c, np.roll(c, -1)])
    faces = fb[None] + (np.arange(n) * (k + 1))[:, None, None]
    return verts.reshape(-1, 3), faces.reshape(-1, 3), np.repeat(np.arange(n), len(fb))


# ----------------------------------------------------------------------------------------------- scene
@dataclass
class Scene:
    vertices: np.ndarray                   # (V, 3) world
    faces: np.ndarray                      # (F, 3)
    face_class: np.ndarray                 # (F,) uint8
    face_inst: np.ndarray                  # (F,) int32, index into materials
    materials: list = field(default_factory=list)
    _mesh: trimesh.Trimesh | None = None
    _ray: RayMeshIntersector | None = None

    @property
    def mesh(self):
        if self._mesh is None:
            self._mesh = trimesh.Trimesh(self.vertices, self.faces, process=False)
        return self._mesh

    @property
    def ray(self):
        if self._ray is None:
            self._ray = RayMeshIntersector(self.mesh)
        return self._ray

    def cast(self, origins, dirs):
        """First hits: distance t (inf where none), face index (-1), of rays (N, 3) with unit dirs."""
        origins = np.broadcast_to(origins, dirs.shape)
        tri = self.ray.intersects_first(np.ascontiguousarray(origins, float), np.ascontiguousarray(dirs, float))
        t = np.full(len(dirs), np.inf)
        ok = tri >= 0
        fn = self.mesh.face_normals[tri[ok]]
        v0 = self.vertices[self.faces[tri[ok], 0]]
        den = np.einsum("ij,ij->i", dirs[ok], fn)
        den = np.where(np.abs(den) < 1e-12, 1e-12, den)
        t[ok] = np.einsum("ij,ij->i", v0 - origins[ok], fn) / den
        return t, tri

    def visible(self, points, target, eps=1e-4):
        """True where the segment from each point (N, 3) to ``target`` (3,) or (N, 3) is free."""
        d = np.broadcast_to(target, points.shape) - points
        L = np.linalg.norm(d, axis=1)
        d = d / L[:, None]
        t, _ = self.cast(points + d * eps, d)
        return t >= L - 2 * eps

    def albedo(self, x, tri):
        """Albedo (N, 3), specular weight, shininess at hit points x on faces tri."""
        inst = self.face_inst[tri]
        alb = np.empty((len(x), 3))
        spec = np.zeros(len(x))
        shin = np.ones(len(x))
        n = self.mesh.face_normals[tri]
        for i in np.unique(inst):
            m = inst == i
            mat = self.materials[i]
            alb[m] = mat.albedo(x[m], n[m])
            spec[m], shin[m] = mat.spec, mat.shininess
        return alb, spec, shin


class _Builder:
    def __init__(self):
        self.v, self.f, self.c, self.i = [], [], [], []
        self.nv = 0
        self.materials = []

    def add(self, v, f, cls, inst_local, mats):
        """Add a mesh whose faces use materials mats[inst_local]."""
        base = len(self.materials)
        self.materials.extend(mats)
        self.v.append(v)
        self.f.append(f + self.nv)
        self.c.append(np.full(len(f), cls, np.uint8))
        self.i.append(np.asarray(inst_local, np.int32) + base)
        self.nv += len(v)

    def scene(self):
        return Scene(np.concatenate(self.v), np.concatenate(self.f), np.concatenate(self.c),
                     np.concatenate(self.i), self.materials)


def _ground_axis():
    fine = np.arange(-1.4, 1.4 + 1e-9, 0.008)
    outer = 1.4 * np.geomspace(1, 7, 28)[1:]
    return np.concatenate([-outer[::-1], fine, outer])


class Ground:
    """Soil heightfield z = h(x, y): a gentle slope, undulation, clods and micro-relief."""

    def __init__(self, rng):
        slope = np.radians(rng.uniform(0, 12))
        az = rng.uniform(0, 2 * np.pi)
        self.grad = np.tan(slope) * np.array([np.cos(az), np.sin(az)])
        self.und = (rng.uniform(0.01, 0.04), Waves(rng, 0.25, 1.5, n=10, dim=2))
        self.clod = (rng.uniform(0.002, 0.006), Waves(rng, 0.012, 0.06, n=24, hurst=0.6, dim=2))
        self.micro = (rng.uniform(0.0005, 0.0015), Waves(rng, 0.004, 0.012, n=16, hurst=0.3, dim=2))
        self.slope_deg = float(np.degrees(slope))

    def __call__(self, xy):
        r = np.max(np.abs(xy), axis=1)
        fade = np.clip((1.6 - r) / 0.2, 0, 1)              # fine relief only where the grid resolves it
        return (xy @ self.grad + self.und[0] * self.und[1](xy)
                + fade * (self.clod[0] * self.clod[1](xy) + self.micro[0] * self.micro[1](xy)))

    def mesh(self):
        ax = _ground_axis()
        X, Y = np.meshgrid(ax, ax, indexing="ij")
        xy = np.column_stack([X.ravel(), Y.ravel()])
        v = np.column_stack([xy, self(xy)])
        n = len(ax)
        idx = np.arange(n * n).reshape(n, n)
        a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
        f = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
        return v, f


def _soil_material(rng):
    base = np.array([0.24, 0.17, 0.11]) * rng.uniform(0.7, 1.4) * rng.uniform(0.9, 1.1, 3)
    if rng.random() < 0.25:
        base = np.array([0.33, 0.18, 0.10]) * rng.uniform(0.8, 1.2)          # lateritic
    m = Material(base=base, speckle=0.25, fine=Waves(rng, 0.003, 0.02, n=12, hurst=0.3),
                 coarse=Waves(rng, 0.1, 0.8, n=6))
    m.stain = (Waves(rng, 0.15, 0.8, n=6), rng.uniform(0.5, 1.5), base * 0.55)  # damp, darker patches
    return m


def _camera_frame(tilt, yaw, roll):
    """R_world_cam for an optical frame looking ``tilt`` below the horizon towards ``yaw``, rolled."""
    z = np.array([np.cos(tilt) * np.cos(yaw), np.cos(tilt) * np.sin(yaw), -np.sin(tilt)])
    x = np.array([np.sin(yaw), -np.cos(yaw), 0.0])
    y = np.cross(z, x)
    R = np.column_stack([x, y, z])
    return R @ _rot_axis([0, 0, 1], roll)


@dataclass
class View:
    sensor: str
    seed: int
    xyz: np.ndarray                    # (N, 3) float32 camera optical frame
    rgb: np.ndarray                    # (N, 3) uint8
    labels: np.ndarray                 # (N,) uint8 class of the surface under the point
    artefact: np.ndarray               # (N,) bool flying pixel / mixed return / fattened edge
    T_world_cam: np.ndarray
    T_base_cam: np.ndarray
    scene: Scene
    info: dict

    # ---- truth, all in the camera optical frame
    def truth_along_ray(self, p_cam):
        """Where the camera ray through ``p_cam`` first meets the noise-free scene: (point_cam, class)."""
        R, c = self.T_world_cam[:3, :3], self.T_world_cam[:3, 3]
        d = R @ (np.asarray(p_cam, float) / np.linalg.norm(p_cam))
        t, tri = self.scene.cast(c[None], d[None])
        if tri[0] < 0:
            return np.full(3, np.nan), -1
        return np.asarray(p_cam, float) / np.linalg.norm(p_cam) * t[0], int(self.scene.face_class[tri[0]])

    def truth_normal(self, q_cam, radius, plane=False):
        """Area-weighted outward normal of the target rock's noise-free faces within ``radius`` (m) of
        ``q_cam`` (a point on the rock), on the same side as the face under it; camera frame. With
        ``plane``: the normal of the least-squares plane through those faces instead."""
        R, c = self.T_world_cam[:3, :3], self.T_world_cam[:3, 3]
        q = R @ np.asarray(q_cam, float) + c
        m = self.scene.mesh
        rock = np.flatnonzero(self.scene.face_class == ROCK)
        cen = m.triangles_center[rock]
        near = rock[np.linalg.norm(cen - q, axis=1) <= radius]
        if len(near) == 0:
            return np.full(3, np.nan)
        fn = m.face_normals[near]
        ref = fn[np.argmin(np.linalg.norm(m.triangles_center[near] - q, axis=1))]
        near = near[fn @ ref > 0]
        w = m.area_faces[near]
        n = (m.face_normals[near] * w[:, None]).sum(axis=0)
        n /= np.linalg.norm(n)
        if plane:
            # least-squares plane through the footprint's surface (area-weighted face centres)
            x = m.triangles_center[near]
            x = x - np.average(x, axis=0, weights=w)
            _, vec = np.linalg.eigh((x * w[:, None]).T @ x)
            n = vec[:, 0] * np.sign(vec[:, 0] @ n)
        return R.T @ n


def build_scene(rng):
    """The world: soil, the target rock, pebbles and gravel, grass, litter (second rock added later)."""
    info = {}
    B = _Builder()
    ground = Ground(rng)
    gv, gf = ground.mesh()
    B.add(gv, gf, SOIL, np.zeros(len(gf)), [_soil_material(rng)])
    info["ground_slope_deg"] = ground.slope_deg

    shape = rng.choice(["block", "cobble", "slab", "layered_block", "layered_slab", "vesicular"],
                       p=[0.22, 0.22, 0.16, 0.14, 0.12, 0.14])
    size = rng.uniform(0.2, 0.6)
    lith = {"vesicular": "basalt", "layered_slab": rng.choice(["sandstone", "red_sandstone", "schist", "limestone"]),
            "layered_block": rng.choice(["sandstone", "schist", "limestone"])}.get(shape)
    lith, mat = _rock_material(rng, lith)
    if shape.startswith("layered"):
        mat.bands = None
    rv, rf, rinfo = build_rock(rng, shape, size)
    if "foliation_normal" in rinfo:
        mat.bands = (np.array(rinfo["foliation_normal"]), rinfo["layer_spacing"] * rng.integers(1, 4),
                     rng.uniform(0.05, 0.25))
    R = _tilted_up_rotation(rng, {"block": 30, "layered_block": 30}.get(shape, 18))
    rv = rv @ R.T
    bury = rng.uniform(*{"cobble": (0.15, 0.5), "vesicular": (0.1, 0.4), "slab": (0.1, 0.5),
                         "layered_slab": (0.1, 0.5)}.get(shape, (0.05, 0.3)))
    zmin, zmax = rv[:, 2].min(), rv[:, 2].max()
    rv[:, 2] += ground(np.zeros((1, 2)))[0] - (zmin + bury * (zmax - zmin))
    B.add(rv, rf, ROCK, np.zeros(len(rf)), [mat])
    horiz = float(np.max(np.linalg.norm(rv[:, :2], axis=1)))
    info.update(shape=str(shape), size=float(size), lithology=str(lith), buried_fraction=float(bury),
                rock_height=float(rv[:, 2].max() - ground(np.zeros((1, 2)))[0]),
                lichen=mat.lichen is not None, rock_specular=float(mat.spec), rock_info=rinfo)

    # pebbles and gravel: dense at the rock's foot (washed or weathered off it), scattered elsewhere
    n_foot, n_scatter = rng.integers(60, 260), rng.integers(80, 400)
    ang = rng.uniform(0, 2 * np.pi, n_foot)
    rad_dir = np.column_stack([np.cos(ang), np.sin(ang)])
    # the rock's own horizontal radius in each direction, from its vertices near the ground
    low = rv[rv[:, 2] < ground(np.zeros((1, 2)))[0] + 0.05]
    low_ang = np.arctan2(low[:, 1], low[:, 0])
    bins = np.linspace(-np.pi, np.pi, 37)
    rr = np.zeros(36)
    np.maximum.at(rr, np.clip(np.digitize(low_ang, bins) - 1, 0, 35), np.linalg.norm(low[:, :2], axis=1))
    rr = np.where(rr > 0, rr, horiz)
    foot_r = rr[np.clip(np.digitize(np.arctan2(rad_dir[:, 1], rad_dir[:, 0]), bins) - 1, 0, 35)]
    xy_foot = rad_dir * (foot_r + rng.exponential(0.04, n_foot) - 0.005)[:, None]
    xy_sc = rng.uniform(-1.3, 1.3, (n_scatter, 2))
    xy = np.concatenate([xy_foot, xy_sc])
    radii = np.concatenate([rng.lognormal(np.log(0.012), 0.5, n_foot), rng.lognormal(np.log(0.009), 0.5, n_scatter)])
    radii = np.clip(radii, 0.004, 0.045)
    n_cob = rng.integers(3, 15)                        # a few larger stones (still well under 0.15 m)
    xy = np.concatenate([xy, rng.uniform(-1.0, 1.0, (n_cob, 2))])
    radii = np.concatenate([radii, rng.uniform(0.03, 0.06, n_cob)])
    keep = np.linalg.norm(xy, axis=1) > 0.6 * foot_r.min()
    xy, radii = xy[keep], radii[keep]
    z = ground(xy) + radii * rng.uniform(0.0, 0.4, len(radii))
    pv, pf, pi = build_pebbles(rng, np.column_stack([xy, z]), radii, sub=1)
    n_mat = 12
    mats = [_rock_material(rng, lichen_p=0.1)[1] for _ in range(n_mat)]
    pick = rng.integers(n_mat, size=len(radii))
    B.add(pv, pf, GRAVEL, pick[pi], mats)
    info["pebbles"] = int(len(radii))

    # grass tufts, some rooted in the soil at the rock's foot
    n_tuft = rng.integers(0, 14)
    blades, heights, widths, lean = [], [], [], []
    for k in range(n_tuft):
        if k < n_tuft // 2:
            a = rng.uniform(0, 2 * np.pi)
            ctr = np.array([np.cos(a), np.sin(a)]) * (horiz + rng.uniform(-0.02, 0.08))
        else:
            ctr = rng.uniform(-1.0, 1.0, 2)
        nb = rng.integers(8, 40)
        blades.append(ctr + rng.normal(0, rng.uniform(0.01, 0.04), (nb, 2)))
        heights.append(rng.uniform(0.04, 0.22, nb) * rng.uniform(0.5, 1.0))
        widths.append(rng.uniform(0.002, 0.006, nb))
        lean.append(rng.uniform(-0.5, 0.5, nb))
    info["grass_tufts"] = int(n_tuft)
    if n_tuft:
        bxy = np.concatenate(blades)
        bases = np.column_stack([bxy, ground(bxy) - 0.005])
        gv2, gf2, gi2 = build_grass(rng, bases, np.concatenate(heights), np.concatenate(widths), np.concatenate(lean))
        grass_mats = [Material(base=np.array(c) * rng.uniform(0.8, 1.2), speckle=0.1,
                               fine=Waves(rng, 0.005, 0.03, n=8))
                      for c in ([0.10, 0.22, 0.05], [0.14, 0.26, 0.07], [0.42, 0.38, 0.20], [0.30, 0.30, 0.12])]
        B.add(gv2, gf2, GRASS, rng.integers(len(grass_mats), size=len(bxy))[gi2], grass_mats)

    # leaf litter on the soil, a few leaves on the rock itself
    n_leaf = int(rng.choice([0, rng.integers(5, 40), rng.integers(40, 180)], p=[0.3, 0.4, 0.3]))
    lxy = rng.uniform(-1.2, 1.2, (n_leaf, 2))
    lz = ground(lxy)
    eps = 1e-3
    gnx = (ground(lxy + [eps, 0]) - lz) / eps
    gny = (ground(lxy + [0, eps]) - lz) / eps
    lnorm = _unit(np.column_stack([-gnx, -gny, np.ones(n_leaf)]))
    lcent = np.column_stack([lxy, lz])
    n_on = int(rng.integers(0, 4)) if n_leaf else 0
    if n_on:
        rock_mesh = trimesh.Trimesh(rv, rf, process=False)
        oxy = rng.uniform(-0.5, 0.5, (n_on * 4, 2)) * horiz
        o = np.column_stack([oxy, np.full(len(oxy), 5.0)])
        tri = RayMeshIntersector(rock_mesh).intersects_first(o, np.tile([0, 0, -1.0], (len(o), 1)))
        ok = np.flatnonzero(tri >= 0)[:n_on]
        if len(ok):
            fn = rock_mesh.face_normals[tri[ok]]
            cz = rv[rf[tri[ok], 0]]
            tz = ((cz - o[ok]) * fn).sum(1) / -fn[:, 2]
            on_pts = o[ok] + np.outer(tz, [0, 0, -1.0])
            lcent = np.concatenate([lcent, on_pts])
            lnorm = np.concatenate([lnorm, fn])
        n_on = len(ok)
    if len(lcent):
        lengths = rng.uniform(0.015, 0.06, len(lcent))
        lv, lf, li = build_leaves(rng, lcent, lnorm, lengths)
        leaf_mats = [Material(base=np.array(c) * rng.uniform(0.8, 1.2), speckle=0.15, fine=Waves(rng, 0.003, 0.02, n=8))
                     for c in ([0.35, 0.20, 0.08], [0.50, 0.40, 0.12], [0.22, 0.14, 0.07], [0.55, 0.25, 0.06])]
        B.add(lv, lf, LITTER, rng.integers(len(leaf_mats), size=len(lcent))[li], leaf_mats)
    info.update(leaves=int(len(lcent)), leaves_on_rock=int(n_on))
    return B, ground, info


def place_camera(rng, scene_rock, ground, info):
    """Camera pose looking at the rock: tilt 35-65 deg, 0.6-0.8 m to the rock on its line of sight,
    the rock off-centre by up to a fifth of the view; the arm base level (or nearly) within reach."""
    tilt = np.radians(rng.uniform(35, 65))
    yaw = rng.uniform(0, 2 * np.pi)
    roll = np.radians(rng.uniform(-4, 4))
    R = _camera_frame(tilt, yaw, roll)
    rv = scene_rock
    top = np.quantile(rv[:, 2], 0.8)
    aim = np.array([0, 0, top]) + np.r_[rng.normal(0, 0.03, 2), 0.0]
    d = R[:, 2]
    rock = trimesh.Trimesh(rv, _sphere(6).faces, process=False)
    tri = RayMeshIntersector(rock).intersects_first((aim - 3 * d)[None], d[None])
    if tri[0] < 0:
        tri = RayMeshIntersector(rock).intersects_first((np.array([0, 0, top]) - 3 * d)[None], d[None])
        aim = np.array([0, 0, top])
    fn = rock.face_normals[tri[0]]
    v0 = rv[rock.faces[tri[0], 0]]
    o = aim - 3 * d
    p = o + d * ((v0 - o) @ fn) / (d @ fn)
    dist = rng.uniform(0.6, 0.8)
    cam = p - dist * d
    # rotate the camera a little about its centre so the rock is not dead centre
    off = _rot_axis(R[:, 0], np.radians(rng.uniform(-8, 8))) @ _rot_axis(R[:, 1], np.radians(rng.uniform(-10, 10)))
    R = off @ R
    T_world_cam = np.eye(4)
    T_world_cam[:3, :3], T_world_cam[:3, 3] = R, cam
    # arm base: level on the body, body within a few degrees of level; forward = the camera's heading
    # +- a pan; placed so the rock's aim point is 0.45-0.7 m ahead and 0.1-0.45 m below the base
    heading = np.arctan2(d[1], d[0]) + np.radians(rng.uniform(-12, 12))
    body_tilt = np.radians(rng.uniform(0, 3))
    Rb = _rot_axis([np.cos(a := rng.uniform(0, 2 * np.pi)), np.sin(a), 0], body_tilt) @ _rot_axis([0, 0, 1], heading)
    # the team walks the robot up until the rock is in the arm's comfortable reach, with the camera
    # where a body or mast camera can be: -0.15..0.35 m ahead of the base, 0..0.5 m above it
    cand = np.column_stack([rng.uniform(0.35, 0.6, 64), rng.uniform(-0.1, 0.1, 64), -rng.uniform(0.05, 0.35, 64)])
    cam_b = cand + (Rb.T @ (cam - p))[None]
    ok = np.flatnonzero((cam_b[:, 0] > -0.15) & (cam_b[:, 0] < 0.35) & (cam_b[:, 2] > 0) & (cam_b[:, 2] < 0.5))
    ahead, side, below = cand[ok[0] if len(ok) else 0] * [1, 1, -1]
    base = p - Rb @ np.array([ahead, side, -below])
    T_world_base = np.eye(4)
    T_world_base[:3, :3], T_world_base[:3, 3] = Rb, base
    T_base_cam = np.linalg.inv(T_world_base) @ T_world_cam
    info.update(tilt_deg=float(np.degrees(tilt)), roll_deg=float(np.degrees(roll)), distance=float(dist),
                camera_height=float(cam[2] - ground(cam[None, :2])[0]), body_tilt_deg=float(np.degrees(body_tilt)),
                base_to_rock=[float(ahead), float(side), float(-below)],
                camera_in_base=T_base_cam[:3, 3].round(4).tolist())
    return T_world_cam, T_base_cam


def add_second_rock(rng, B, ground, T_world_cam, hfov, aspect, info):
    """A second, smaller rock near the left or right edge of the view (partly out of it), in 55 % of views."""
    if rng.random() > 0.55:
        info["second_rock"] = None
        return
    R, c = T_world_cam[:3, :3], T_world_cam[:3, 3]
    s = rng.choice([-1, 1])
    tx = s * np.tan(hfov / 2) * rng.uniform(0.85, 1.1)
    ty = np.tan(hfov / 2) * aspect * rng.uniform(-0.5, 0.6)
    d = R @ _unit(np.array([tx, ty, 1.0]))
    if d[2] > -0.05:
        info["second_rock"] = None
        return
    t = (ground(c[None, :2])[0] - c[2]) / d[2]
    for _ in range(3):                                  # refine the ground intersection
        q = c + t * d
        t = t + (ground(q[None, :2])[0] - q[2]) / d[2]
    q = c + t * d
    size = rng.uniform(0.15, 0.4)
    if np.linalg.norm(q[:2]) < 0.5 * (info["size"] + size):
        info["second_rock"] = None
        return
    shape = rng.choice(["block", "cobble", "slab"])
    lith, mat = _rock_material(rng)
    v, f, _ = build_rock(rng, shape, size, sub=5)
    v = v @ _tilted_up_rotation(rng, 20).T
    zmin, zmax = v[:, 2].min(), v[:, 2].max()
    v += [q[0], q[1], ground(q[None, :2])[0] - (zmin + rng.uniform(0.1, 0.4) * (zmax - zmin))]
    B.add(v, f, ROCK2, np.zeros(len(f)), [mat])
    info["second_rock"] = dict(shape=str(shape), size=float(size), lithology=str(lith),
                               distance_from_rock=float(np.linalg.norm(q[:2])))


# ----------------------------------------------------------------------------------------------- light
@dataclass
class Light:
    sun: np.ndarray          # unit, towards the sun (world)
    e_sun: float             # 0 when overcast
    e_sky: float
    tint: np.ndarray


def _light(rng, info):
    el = np.radians(rng.uniform(15, 75))
    az = rng.uniform(0, 2 * np.pi)
    overcast = rng.random() < 0.25
    info.update(sun_elevation_deg=float(np.degrees(el)), overcast=bool(overcast))
    return Light(np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]),
                 0.0 if overcast else 1.0, rng.uniform(0.6, 1.0) if overcast else rng.uniform(0.12, 0.3),
                 np.array([1.0, rng.uniform(0.96, 1.02), rng.uniform(0.88, 1.0)]))


def shade(scene, light, x, tri, view_dir):
    """Linear radiance (N, 3) at hit points, and the specular part (N,) (glare)."""
    n = scene.mesh.face_normals[tri].copy()
    flip = np.einsum("ij,ij->i", n, view_dir) > 0            # thin two-sided blades and leaves
    n[flip] *= -1
    alb, spec, shin = scene.albedo(x, tri)
    ndl = n @ light.sun
    lit = ndl > 0
    vis = np.zeros(len(x), bool)
    if light.e_sun > 0 and lit.any():
        vis[lit] = scene.visible(x[lit] + n[lit] * 5e-4, x[lit] + light.sun * 50)
    direct = light.e_sun * np.clip(ndl, 0, None) * vis
    sky = light.e_sky * (0.55 + 0.45 * n[:, 2])
    h = _unit(light.sun[None] - view_dir)
    glare = spec * direct * np.clip(np.einsum("ij,ij->i", n, h), 0, 1) ** shin * 3.0
    L = alb * (direct + sky)[:, None] * light.tint + glare[:, None]
    return L, glare, alb.mean(axis=1)


def expose(rng, L_img, valid):
    """Auto exposure, white balance error, gamma, noise, 8 bits. L_img (H, W, 3) linear."""
    lum = L_img.mean(axis=2)
    k = rng.uniform(0.12, 0.2) / max(np.median(lum[valid]), 1e-6) if valid.any() else 1.0
    wb = rng.uniform(0.92, 1.08, 3)
    I = np.clip(L_img * k * wb, 0, None)
    I = I + rng.normal(0, 1, I.shape) * (0.004 + 0.012 * np.sqrt(I))
    I = np.clip(I, 0, 1) ** (1 / 2.2)
    return (I * 255 + 0.5).astype(np.uint8), k


# ----------------------------------------------------------------------------------------------- sensors
def _pixel_rays(W, H, hfov):
    f = (W / 2) / np.tan(hfov / 2)
    u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    d = np.stack([(u - W / 2) / f, (v - H / 2) / f, np.ones_like(u)], axis=-1)
    return f, d.reshape(-1, 3)


def _render(scene, light, T_world_cam, dirs_cam):
    """Cast camera rays (cam-frame, any length): t along the unit ray, tri, hit points world, radiance."""
    R, c = T_world_cam[:3, :3], T_world_cam[:3, 3]
    du = _unit(dirs_cam) @ R.T
    t, tri = scene.cast(c[None], du)
    ok = tri >= 0
    x = c + du[ok] * t[ok, None]
    L = np.zeros((len(du), 3))
    glare = np.zeros(len(du))
    alb = np.zeros(len(du))
    L[ok], glare[ok], alb[ok] = shade(scene, light, x, tri[ok], du[ok])
    L[~ok] = light.e_sky * 1.2 + light.e_sun * 0.3            # sky
    return t, tri, L, glare, alb


def _box(img, w):
    """Mean over a w x w window (odd w), edges clamped: separable cumulative sums."""
    r = w // 2
    p = np.pad(img, ((r, r), (r, r)), mode="edge")
    c = np.cumsum(np.pad(p, ((1, 0), (0, 0))), axis=0)
    p = (c[w:] - c[:-w]) / w
    c = np.cumsum(np.pad(p, ((0, 0), (1, 0))), axis=1)
    return (c[:, w:] - c[:, :-w]) / w


def _odd(x):
    """Nearest odd window >= 3 to x pixels."""
    return max(3, 2 * int(round((x - 1) / 2)) + 1)


def _max_filter(img, r):
    out = img.copy()
    H, W = img.shape
    p = np.pad(img, r, mode="edge")
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            out = np.maximum(out, p[r + dy:r + dy + H, r + dx:r + dx + W])
    return out


def _colour_points(rng, scene, light, T_world_cam, pts_cam, W, H, hfov, offset_x, rot_err_deg):
    """Colour 3-D points (camera frame) from a colour camera ``offset_x`` m to the right whose true
    rotation differs from its calibration by ``rot_err_deg``: render it, project with the calibration."""
    Rerr = _rot_axis(rng.normal(size=3), np.radians(rot_err_deg))
    T_cam_rgb_true = np.eye(4)
    T_cam_rgb_true[:3, :3], T_cam_rgb_true[:3, 3] = Rerr, [offset_x, 0, 0]
    f, d = _pixel_rays(W, H, hfov)
    _, tri, L, _, _ = _render(scene, light, T_world_cam @ T_cam_rgb_true, d)
    img, _ = expose(rng, L.reshape(H, W, 3), (tri >= 0).reshape(H, W))
    q = pts_cam - [offset_x, 0, 0]                             # calibration: no rotation
    uu = np.floor(q[:, 0] / q[:, 2] * f + W / 2).astype(int)
    vv = np.floor(q[:, 1] / q[:, 2] * f + H / 2).astype(int)
    inside = (uu >= 0) & (uu < W) & (vv >= 0) & (vv < H) & (q[:, 2] > 0)
    rgb = np.zeros((len(q), 3), np.uint8)
    rgb[inside] = img[vv[inside], uu[inside]]
    return rgb, inside


def sense_rgbd(rng, scene, light, T_world_cam, info):
    """Active-IR stereo depth camera (RealSense-like) plus a registered colour camera."""
    W, H = (480, 360) if rng.random() < 0.5 else (512, 288)
    hfov = np.radians(rng.uniform(69, 87))
    base = 0.05 if rng.random() < 0.5 else 0.095        # D435-like or D455-like baseline
    sc = W / 848                                        # the matcher runs at 848 px wide; the cloud is decimated
    sig_d = rng.uniform(0.05, 0.12)                     # subpixel disparity noise at native resolution, px
    win = _odd(7 * sc)
    f, d = _pixel_rays(W, H, hfov)
    R, c = T_world_cam[:3, :3], T_world_cam[:3, 3]
    t, tri, _, glare, alb_all = _render(scene, light, T_world_cam, d)
    du = _unit(d)
    z = np.where(tri >= 0, t * du[:, 2], np.nan)
    valid = (tri >= 0) & (z > 0.2) & (z < 4.0)
    # holes: hidden from the second imager (occlusion shadow), grazing, dark, specular, random
    idx = np.flatnonzero(valid)
    x = c + (du[idx] @ R.T) * t[idx, None]
    occl = ~scene.visible(x, c + R @ [base, 0, 0])
    n = scene.mesh.face_normals[tri[idx]]
    cosi = np.abs(np.einsum("ij,ij->i", n, du[idx] @ R.T))
    alb = alb_all[idx]
    p_hole = np.clip((0.1 - cosi) / 0.07, 0, 1) + np.clip((0.05 - alb) / 0.04, 0, 0.9)
    p_hole += np.clip(glare[idx] * 4 - 0.8, 0, 1) + 0.005 + 0.5 * light.e_sun * np.clip((0.2 - alb) / 0.2, 0, 1) * 0.2
    drop = occl | (rng.random(len(idx)) < p_hole)
    valid[idx[drop]] = False
    # depth noise: disparity noise correlated over the matcher's window
    wn = rng.normal(size=(H, W))
    corr = _box(wn, win) * win
    noise_px = sc * sig_d * (0.7 * corr + 0.3 * wn).ravel() / np.sqrt(0.49 + 0.09)
    zn = f * base / (f * base / np.where(valid, z, 1.0) + noise_px)
    zn = np.round(zn * 1000) / 1000                       # 1 mm depth units
    # flying pixels: across a depth edge the sensor reports something in between
    Z = np.where(valid, zn, np.nan).reshape(H, W)
    Zf = np.nan_to_num(Z, nan=0.0)
    art = np.zeros((H, W), bool)
    for dy, dx in ((0, 1), (1, 0), (0, -1), (-1, 0)):
        nb = np.roll(np.roll(Zf, dy, 0), dx, 1)
        edge = (Zf > 0) & (nb > 0) & (np.abs(nb - Zf) > 0.02 + 0.01 * Zf) & (nb > Zf)
        pick = edge & (rng.random((H, W)) < 0.25) & ~art
        w = rng.uniform(0.1, 0.9, (H, W))
        Zf = np.where(pick, Zf + w * (nb - Zf), Zf)
        art |= pick
    zn = Zf.ravel()
    keep = valid & (zn > 0)
    pts = du[keep] / du[keep, 2:3] * zn[keep, None]
    rgb, inside = _colour_points(rng, scene, light, T_world_cam, pts, W, H, hfov,
                                 rng.uniform(0.015, 0.06), rng.uniform(0.1, 0.5))
    labels = scene.face_class[tri[keep]]
    info.update(sensor_model=dict(kind="active IR stereo depth + colour", width=W, height=H,
                                  hfov_deg=float(np.degrees(hfov)), baseline=float(base),
                                  disparity_noise_native_px=float(sig_d), window_px=win,
                                  flying=int(art.ravel()[keep].sum())))
    return pts[inside], rgb[inside], labels[inside], art.ravel()[keep][inside]


def sense_stereo(rng, scene, light, T_world_cam, info):
    """Passive stereo pair (ZED-like) with a block/semi-global matcher; the left camera is the frame."""
    W, H = (512, 288) if rng.random() < 0.6 else (480, 360)
    hfov = np.radians(rng.uniform(70, 100))
    base = rng.uniform(0.06, 0.12)
    native = int(rng.choice([1280, 1920]))              # HD720 / HD1080 matcher, cloud decimated to W
    sc = W / native
    win_native = int(rng.choice([5, 7, 9, 11]))
    win = _odd(win_native * sc)
    sig_d = rng.uniform(0.15, 0.5)                      # native px (outdoor natural texture, SGM-like)
    f, d = _pixel_rays(W, H, hfov)
    R, c = T_world_cam[:3, :3], T_world_cam[:3, 3]
    t, tri, L, _, _ = _render(scene, light, T_world_cam, d)
    img, _ = expose(rng, L.reshape(H, W, 3), (tri >= 0).reshape(H, W))
    du = _unit(d)
    hit = tri >= 0
    z = np.where(hit, t * du[:, 2], np.inf)
    disp = np.where(hit, f * base / z, 0.0).reshape(H, W)
    # matching cost aggregation over the window smooths relief finer than the window
    dsm = _box(disp, win)
    edge_zone = np.abs(dsm - disp) > 0.5
    dmeas = np.where(edge_zone, disp, dsm)
    # foreground fattening: near a depth edge the window is dominated by the nearer surface
    fat_r = max(1, int(round(rng.integers(1, win_native // 2 + 1) * sc)))
    dmax = _max_filter(disp, fat_r)
    fat = dmax - disp > 1.0
    dmeas = np.where(fat, dmax, dmeas)
    # noise correlated over the window + pixel locking + 1/16 px quantisation
    wn = rng.normal(size=(H, W))
    corr = _box(wn, win) * win
    dn = dmeas / sc + sig_d * (0.75 * corr + 0.25 * wn) / np.sqrt(0.5625 + 0.0625)     # native px
    lock = rng.uniform(0.1, 0.4)
    fl = np.floor(dn)
    fr = dn - fl
    dn = fl + fr - lock * np.sin(2 * np.pi * fr) / (2 * np.pi)
    dmeas = sc * np.round(dn * 16) / 16
    # invalid: not seen by the right camera (occlusion), texture-less windows, glare, too far
    grey = img.astype(float).mean(axis=2) / 255
    tex = np.sqrt(np.clip(_box(grey ** 2, win) - _box(grey, win) ** 2, 0, None))
    valid = hit.reshape(H, W) & (dmeas > f * base / 8.0)
    idx = np.flatnonzero(valid.ravel() & ~fat.ravel())
    x = c + (du[idx] @ R.T) * t[idx, None]
    occl = np.zeros(H * W, bool)
    occl[idx] = ~scene.visible(x, c + R @ [base, 0, 0])
    p_fail = np.clip((0.012 - tex) / 0.008, 0, 1) + np.clip((grey - 0.97) * 30, 0, 1)
    valid &= ~occl.reshape(H, W) & (rng.random((H, W)) >= p_fail) & (rng.random((H, W)) >= 0.01)
    keep = valid.ravel()
    zz = f * base / dmeas.ravel()[keep]
    pts = du[keep] / du[keep, 2:3] * zz[:, None]
    rgb = img.reshape(-1, 3)[keep]
    ray_hit = np.where(hit, tri, 0)
    labels = np.where(hit[keep], scene.face_class[ray_hit[keep]], SOIL).astype(np.uint8)
    art = fat.ravel()[keep] & (np.abs(zz - z[keep]) > 0.02)
    info.update(sensor_model=dict(kind="passive stereo, window matcher", width=W, height=H,
                                  hfov_deg=float(np.degrees(hfov)), baseline=float(base), native_width=native,
                                  window_native_px=win_native, window_px=win,
                                  disparity_noise_native_px=float(sig_d), pixel_locking=float(lock)))
    return pts, rgb, labels, art


def sense_lidar(rng, scene, light, T_world_cam, info):
    """Sparse spinning multi-beam LiDAR on the camera bracket (its rings across the view), coloured from
    the camera by projection (the camera's rotation calibrated to within a fraction of a degree)."""
    nch = int(rng.choice([16, 32]))
    vfov = np.radians(rng.uniform(30, 45))
    ncol = int(rng.choice([1024, 2048]))
    sig_r = rng.uniform(0.003, 0.01)
    aperture = rng.uniform(0.004, 0.01)
    diverg = np.radians(rng.uniform(0.1, 0.25))
    W, H = 512, 384
    hfov = np.radians(rng.uniform(75, 90))
    # LiDAR frame in the camera frame: above and behind the camera, spin axis ~ the camera's y (down)
    Rm = _rot_axis(rng.normal(size=3), np.radians(rng.uniform(0, 3)))
    o_l = np.array([rng.uniform(-0.03, 0.03), -rng.uniform(0.04, 0.1), -rng.uniform(0.0, 0.04)])
    el = np.linspace(-vfov / 2, vfov / 2, nch) + np.radians(rng.normal(0, 0.05, nch))
    az = np.arange(ncol) * 2 * np.pi / ncol
    az = az[np.abs(np.angle(np.exp(1j * az))) < hfov / 2 + np.radians(5)]
    AZ, EL = np.meshgrid(az, el)
    dl = np.column_stack([np.cos(EL.ravel()) * np.sin(AZ.ravel()), -np.sin(EL.ravel()),
                          np.cos(EL.ravel()) * np.cos(AZ.ravel())])
    d_cam = dl @ Rm.T
    nb = len(d_cam)
    # beam footprint: centre ray + 4 sub-rays across the aperture and divergence
    ex = _unit(np.cross(d_cam, [0, 1.0, 0]))
    ey = np.cross(d_cam, ex)
    offs = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], float)
    R, c = T_world_cam[:3, :3], T_world_cam[:3, 3]
    origins, dirs = [], []
    for ox, oy in offs:
        origins.append(o_l + 0.5 * aperture * (ox * ex + oy * ey))
        dirs.append(_unit(d_cam + 0.5 * diverg * (ox * ex + oy * ey)))
    O = np.concatenate(origins) @ R.T + c
    D = np.concatenate(dirs) @ R.T
    t, tri = scene.cast(O, D)
    t = t.reshape(5, nb)
    tri = tri.reshape(5, nb)
    tc = t[0]
    ok = np.isfinite(tc) & (tc > 0.3) & (tc < 20)
    fin = np.isfinite(t)
    span = np.where(fin, t, 0.0)
    cnt = np.maximum(fin.sum(axis=0), 1)
    near = np.where(fin, t, np.inf).min(axis=0)
    spread = np.where(fin, t, -np.inf).max(axis=0) - near
    mixed = ok & ((spread > 0.02) | ~np.all(fin, axis=0))
    # at an edge the detector sees two pulses: it returns their blend, the nearer one, or nothing
    r = rng.random(nb)
    blend = span.sum(axis=0) / cnt
    rng_m = np.where(mixed & (r < 0.5), blend, np.where(mixed & (r < 0.8), near, tc))
    ok &= ~(mixed & (r >= 0.9))
    art = mixed & (r < 0.5) & (np.abs(blend - tc) > 0.01)
    # range noise, per-beam bias, 1 mm units; dropouts on dark or grazing surfaces
    idx = np.flatnonzero(ok)
    x = c + D[idx] * tc[idx, None]
    alb = scene.albedo(x, tri[0, idx])[0].mean(axis=1)
    n = scene.mesh.face_normals[tri[0, idx]]
    cosi = np.abs(np.einsum("ij,ij->i", n, D[idx]))
    p_drop = np.clip((0.03 - alb) / 0.03, 0, 0.8) + np.clip((0.12 - cosi) / 0.1, 0, 1) + 0.01
    ok[idx[rng.random(len(idx)) < p_drop]] = False
    bias = np.repeat(rng.normal(0, 0.002, nch), len(az))
    rr = rng_m + rng.normal(0, sig_r, nb) + bias
    rr = np.round(rr * 1000) / 1000
    pts = o_l + d_cam * rr[:, None]
    pts, lab, art = pts[ok], scene.face_class[tri[0, ok]], art[ok]
    rgb, inside = _colour_points(rng, scene, light, T_world_cam, pts, W, H, hfov, 0.0, rng.uniform(0.1, 0.5))
    info.update(sensor_model=dict(kind="spinning multi-beam LiDAR", channels=nch, vfov_deg=float(np.degrees(vfov)),
                                  columns=ncol, range_noise=float(sig_r), aperture=float(aperture),
                                  divergence_deg=float(np.degrees(diverg)),
                                  colour_camera_hfov_deg=float(np.degrees(hfov)),
                                  mixed=int(art.sum())))
    return pts[inside], rgb[inside], lab[inside], art[inside]


def generate(sensor: str, seed: int) -> View:
    """One view: deterministic in (sensor, seed); sensors draw independent scenes."""
    if sensor not in SENSORS:
        raise ValueError(f"sensor must be one of {SENSORS}")
    rng = np.random.default_rng([VERSION, SENSORS.index(sensor), seed])
    B, ground, info = build_scene(rng)
    T_world_cam, T_base_cam = place_camera(rng, B.v[1], ground, info)
    add_second_rock(rng, B, ground, T_world_cam, np.radians(85), 0.7, info)
    scene = B.scene()
    light = _light(rng, info)
    fn = dict(rgbd=sense_rgbd, stereo=sense_stereo, lidar=sense_lidar)[sensor]
    pts, rgb, labels, art = fn(rng, scene, light, T_world_cam, info)
    pts = pts.astype(np.float32)
    info.update(sensor=sensor, seed=int(seed), version=VERSION, points=int(len(pts)),
                rock_share_of_points=float(np.mean(labels == ROCK)) if len(pts) else 0.0,
                class_counts={CLASS_NAMES[k]: int(np.sum(labels == k)) for k in range(6)},
                artefacts=int(art.sum()))
    return View(sensor, seed, pts, rgb, labels.astype(np.uint8), art.astype(bool), T_world_cam, T_base_cam,
                scene, info)


# ----------------------------------------------------------------------------------------------- files
def _write_ply(path, xyz, rgb, label=None):
    n = len(xyz)
    head = ("ply\nformat binary_little_endian 1.0\n"
            f"element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
            "property uchar red\nproperty uchar green\nproperty uchar blue\n"
            + ("property uchar label\n" if label is not None else "") + "end_header\n").encode()
    dt = [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")]
    rec = np.empty(n, dtype=dt + ([("label", "u1")] if label is not None else []))
    rec["x"], rec["y"], rec["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    rec["r"], rec["g"], rec["b"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    if label is not None:
        rec["label"] = label
    tmp = Path(str(path) + ".tmp")
    with open(tmp, "wb") as fh:
        fh.write(head)
        fh.write(rec.tobytes())
    os.replace(tmp, path)


def save(view: View, out: Path, truth=True) -> None:
    """cloud.ply, T_base_cam.txt, labels.npy, artefact.npy, view.json and (truth) scene.npz plus
    truth_labels.ply (the cloud with ``label`` 1 on the target rock: `rocksight pose --labels` input)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _write_ply(out / "cloud.ply", view.xyz, view.rgb)
    if truth:
        _write_ply(out / "truth_labels.ply", view.xyz, view.rgb, (view.labels == ROCK).astype(np.uint8))
    np.savetxt(out / "T_base_cam.txt", view.T_base_cam, fmt="%.9f")
    np.savetxt(out / "T_world_cam.txt", view.T_world_cam, fmt="%.9f")
    np.save(out / "labels.npy", view.labels)
    np.save(out / "artefact.npy", view.artefact)
    if truth:
        s = view.scene
        np.savez(out / "scene.npz", vertices=s.vertices.astype(np.float64), faces=s.faces.astype(np.int32),
                 face_class=s.face_class)
    (out / "view.json").write_text(json.dumps(view.info, indent=1, default=float))


def load(out: Path) -> View:
    """A saved view, with its truth mesh (materials are not saved: enough to score, not to render)."""
    out = Path(out)
    z = np.load(out / "scene.npz")
    scene = Scene(z["vertices"], z["faces"], z["face_class"], np.zeros(len(z["faces"]), np.int32))
    from plyfile import PlyData

    v = PlyData.read(str(out / "cloud.ply"))["vertex"]
    xyz = np.column_stack([v["x"], v["y"], v["z"]])
    rgb = np.column_stack([v["red"], v["green"], v["blue"]])
    info = json.loads((out / "view.json").read_text())
    return View(info["sensor"], info["seed"], xyz, rgb, np.load(out / "labels.npy"), np.load(out / "artefact.npy"),
                np.loadtxt(out / "T_world_cam.txt"), np.loadtxt(out / "T_base_cam.txt"), scene, info)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sensor", choices=SENSORS, default="rgbd")
    ap.add_argument("-o", "--out", type=Path, required=True)
    a = ap.parse_args(argv)
    view = generate(a.sensor, a.seed)
    save(view, a.out)
    print(json.dumps({k: view.info[k] for k in ("shape", "size", "distance", "tilt_deg", "points",
                                                 "rock_share_of_points")}, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
