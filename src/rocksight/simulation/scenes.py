"""Field-scene geometry: one triangle mesh whose faces carry a semantic class,
a rock instance id, a material code and per-vertex albedo.

Parts (paper §3.1: bare blocks, vegetation, unevenly sized gravel, uneven
terrain; §2.2: hard soil that looks like rock, rock-coloured trunks, tree
shadows):

- terrain: a heightfield with low-frequency relief and small clods (soil);
- hard soil: flat, raised, hard-packed crusts with desiccation cracks, laid
  over the terrain, coloured close to the rocks;
- rocks: loose blocks and large, deeply buried outcrops (procedural meshes,
  several lithologies), partly buried, dirt-stained at the ground line;
- gravel: mounds of many small angular stones of rock colours on a bed of
  fines, plus loose stones scattered over the area (not a sampling target);
- vegetation: grass tufts (thin bent blades), shrubs (clouds of small
  leaves), tree crowns (clumped leaves that cast dappled shadow);
- tree trunks and branches: tubes with bark furrows, bark coloured close to
  the rocks;
- tall jointed blocks and tabular slabs (flat faces, steep sides / flat tops,
  short flanks) when the spec asks for them;
- a cliff band (``outcrop.py``): a bedded rock face with ledges carrying soil
  and grass, moss, a talus apron with fallen blocks, optionally a dry-stone
  wall and a path along its base;
- field confusers when the spec asks for them: scree fans (loose rock-coloured
  stones at the angle of repose, class gravel) coming down into the area from
  outside it, with boulders (rock) resting on them; fallen logs (class trunk:
  weathered grey or barked, lying on the ground, with branch stubs); smooth
  soil mounds (class soil: spoil heaps, ant and mole hills). Whatever is placed
  after them (rocks, grass, shrubs, loose stones) sits on their surface;
- tree stumps (class trunk) when the spec asks for them: short upright cut
  cylinders (sawn, broken or rotted top; barked or weathered grey; root flare;
  moss), drawn last from their own random stream so every other draw of the
  scene is unchanged by them; the grass blades under them are taken out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from rocksight.simulation import _random as rnd
from rocksight.simulation.materials import (
    LITHOLOGIES,
    Material,
    blend_chromaticity,
    draw_soil_color,
    lithology_color,
    rock_albedo,
)
from rocksight.simulation.noise import NoiseField, smoothstep
from rocksight.simulation.outcrop import cliff_face, drystone_wall, talus_apron
from rocksight.simulation.rocks import jointed_block_mesh, rock_mesh
from rocksight.simulation.spec import SceneSpec

__all__ = ["CLASSES", "FieldScene", "Heightfield", "Semantic", "build_scene"]


class Semantic:
    """Semantic class ids (``label`` = 1 exactly for ROCK)."""

    SOIL = 0
    ROCK = 1
    HARD_SOIL = 2
    VEGETATION = 3
    TRUNK = 4
    GRAVEL = 5


CLASSES: dict[int, str] = {
    Semantic.SOIL: "soil",
    Semantic.ROCK: "rock",
    Semantic.HARD_SOIL: "hard_soil",
    Semantic.VEGETATION: "vegetation",
    Semantic.TRUNK: "trunk",
    Semantic.GRAVEL: "gravel",
}


@dataclass(frozen=True, eq=False)
class Heightfield:
    """A regular grid of heights ``z[i, j]`` at ``(x0 + j*res, y0 + i*res)``."""

    x0: float
    y0: float
    resolution: float
    z: np.ndarray  # (ny, nx) float64, metres

    def height(self, xy: np.ndarray) -> np.ndarray:
        """Height of the triangulated surface at (N, 2) points (clamped to the grid); (N,) metres.

        Interpolates on the same two triangles per cell as :meth:`faces`, so it is
        exactly the mesh's height.
        """
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        ny, nx = self.z.shape
        fx = np.clip((xy[:, 0] - self.x0) / self.resolution, 0.0, nx - 1.0)
        fy = np.clip((xy[:, 1] - self.y0) / self.resolution, 0.0, ny - 1.0)
        j = np.minimum(fx.astype(np.int64), nx - 2)
        i = np.minimum(fy.astype(np.int64), ny - 2)
        tx, ty = fx - j, fy - i
        z = self.z
        z00, z01, z10, z11 = z[i, j], z[i, j + 1], z[i + 1, j], z[i + 1, j + 1]
        lower = z00 + tx * (z01 - z00) + ty * (z11 - z01)  # triangle (00, 01, 11): tx >= ty
        upper = z00 + ty * (z10 - z00) + tx * (z11 - z10)  # triangle (00, 11, 10): ty > tx
        return np.where(tx >= ty, lower, upper)

    def grid_points(self) -> np.ndarray:
        ny, nx = self.z.shape
        x = self.x0 + self.resolution * np.arange(nx)
        y = self.y0 + self.resolution * np.arange(ny)
        gx, gy = np.meshgrid(x, y)
        return np.column_stack([gx.ravel(), gy.ravel(), self.z.ravel()])

    def faces(self) -> np.ndarray:
        """(F, 3) up-facing triangles over :meth:`grid_points`."""
        return _grid_faces(*self.z.shape)


def _grid_faces(ny: int, nx: int) -> np.ndarray:
    """Two up-facing triangles per cell of an (ny, nx) vertex grid (row-major, x fastest)."""
    idx = np.arange(ny * nx).reshape(ny, nx)
    a = idx[:-1, :-1].ravel()
    b = idx[:-1, 1:].ravel()
    c = idx[1:, 1:].ravel()
    d = idx[1:, :-1].ravel()
    return np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])


def _ring_faces(k: int, m: int) -> np.ndarray:
    """Two triangles per cell of k rings of m vertices (row-major, closed round each ring: a tube's side)."""
    idx = np.arange(k * m).reshape(k, m)
    a, b = idx[:-1], np.roll(idx, -1, axis=1)[:-1]
    c, d = np.roll(idx, -1, axis=1)[1:], idx[1:]
    return np.concatenate([np.column_stack([a.ravel(), b.ravel(), c.ravel()]),
                           np.column_stack([a.ravel(), c.ravel(), d.ravel()])])


def _angle_gap(theta: np.ndarray, at: np.ndarray) -> np.ndarray:
    """(len(theta), len(at)) radians in [0, pi]: the angle round the circle between each ``theta`` and each ``at``."""
    return np.abs(np.angle(np.exp(1j * (theta[:, None] - at[None, :]))))


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    tri = vertices[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # area-weighted
    vn = np.zeros_like(vertices)
    for k in range(3):
        for c in range(3):
            vn[:, c] += np.bincount(faces[:, k], weights=fn[:, c], minlength=len(vertices))
    return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)


def _face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    tri = vertices[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return fn / np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-20)


@dataclass(frozen=True, eq=False)
class FieldScene:
    """A field scene as one triangle mesh with per-face truth.

    Attributes
    ----------
    vertices : (V, 3) float64, metres, world frame (z up)
    faces : (F, 3) int64
    vertex_albedo : (V, 3) float32, linear reflectance
    face_semantic : (F,) uint8, ids of :data:`CLASSES`
    face_instance : (F,) int32, rock instance id, -1 for non-rock
    face_material : (F,) uint8, :class:`~rocksight.simulation.materials.Material` codes
    face_normals : (F, 3) float64, unit (outward for solids, up for terrain)
    terrain : Heightfield of the soil surface
    rocks : list of dict per rock instance (id, lithology, center, size, outcrop)
    info : dict of drawn scene parameters (colours, counts)
    """

    vertices: np.ndarray
    faces: np.ndarray
    vertex_albedo: np.ndarray
    face_semantic: np.ndarray
    face_instance: np.ndarray
    face_material: np.ndarray
    face_normals: np.ndarray
    terrain: Heightfield
    rocks: list = field(default_factory=list)
    info: dict = field(default_factory=dict)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    def faces_of(self, semantic: int) -> np.ndarray:
        return np.flatnonzero(self.face_semantic == semantic)


class _Parts:
    """Accumulates mesh parts and concatenates them once."""

    def __init__(self) -> None:
        self.vertices: list[np.ndarray] = []
        self.faces: list[np.ndarray] = []
        self.albedo: list[np.ndarray] = []
        self.semantic: list[np.ndarray] = []
        self.instance: list[np.ndarray] = []
        self.material: list[np.ndarray] = []
        self.n_vertices = 0

    def add(self, vertices, faces, albedo, semantic, material, instance=-1) -> None:
        vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
        faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        if len(faces) == 0:
            return
        albedo = np.broadcast_to(np.asarray(albedo, dtype=np.float32), vertices.shape)
        nf = len(faces)
        self.vertices.append(vertices)
        self.faces.append(faces + self.n_vertices)
        self.albedo.append(np.clip(albedo, 0.005, 0.98).astype(np.float32))
        self.semantic.append(np.broadcast_to(np.asarray(semantic, np.uint8), (nf,)))
        self.material.append(np.broadcast_to(np.asarray(material, np.uint8), (nf,)))
        self.instance.append(np.broadcast_to(np.asarray(instance, np.int32), (nf,)))
        self.n_vertices += len(vertices)

    def keep_faces(self, i: int, keep: np.ndarray) -> None:
        """Keep only the faces ``keep`` ((F_i,) bool) of the ``i``-th part added; its vertices stay."""
        for name in ("faces", "semantic", "material", "instance"):
            getattr(self, name)[i] = getattr(self, name)[i][keep]

    def build(self, terrain, rocks, info) -> FieldScene:
        vertices = np.concatenate(self.vertices)
        faces = np.concatenate(self.faces)
        return FieldScene(
            vertices=vertices,
            faces=faces,
            vertex_albedo=np.concatenate(self.albedo),
            face_semantic=np.concatenate(self.semantic),
            face_instance=np.concatenate(self.instance),
            face_material=np.concatenate(self.material),
            face_normals=_face_normals(vertices, faces),
            terrain=terrain,
            rocks=rocks,
            info=info,
        )


@dataclass
class _Layout:
    """Footprints placed so far (x, y, radius), to keep objects apart."""

    rocks: list = field(default_factory=list)
    patches: list = field(default_factory=list)
    piles: list = field(default_factory=list)
    trunks: list = field(default_factory=list)
    keep_clear: list = field(default_factory=list)  # robot stand points

    @staticmethod
    def _clear(items, x, y, r, factor) -> bool:
        return all(np.hypot(x - a, y - b) >= factor * (r + c) for a, b, c in items)


# --------------------------------------------------------------------------- parts


def _terrain(rng: np.random.Generator, spec: SceneSpec) -> Heightfield:
    ex, ey = spec.extent
    res = spec.terrain_resolution
    nx, ny = int(np.ceil(ex / res)) + 1, int(np.ceil(ey / res)) + 1
    hf = Heightfield(-ex / 2, -ey / 2, res, np.zeros((ny, nx)))
    pts = hf.grid_points()[:, :2]
    relief = rnd.uniform(rng, spec.terrain_relief)
    wavelength = rnd.uniform(rng, spec.terrain_wavelength)
    slope = rnd.uniform(rng, spec.terrain_slope)
    direction = rng.uniform(0, 2 * np.pi)
    z = relief * NoiseField.random(rng, wavelength, dim=2, octaves=3, gain=0.45)(pts)
    z += slope * (pts @ np.array([np.cos(direction), np.sin(direction)]))
    z += rnd.uniform(rng, spec.soil_roughness) * NoiseField.random(rng, 0.25, dim=2, octaves=2)(pts)
    return Heightfield(hf.x0, hf.y0, res, z.reshape(ny, nx))


def _soil_albedo(rng, points: np.ndarray, soil: np.ndarray) -> np.ndarray:
    moisture = NoiseField.random(rng, rnd.uniform(rng, (1.0, 3.0)), dim=2, octaves=3)(points)
    patchy = NoiseField.random(rng, 0.3, dim=2, octaves=2)(points)
    wet = smoothstep(0.6, 1.6, moisture)  # a few darker damp patches
    color = soil * np.exp(0.10 * patchy)[:, None] * (1 - 0.35 * wet)[:, None]
    litter = smoothstep(1.0, 2.0, NoiseField.random(rng, 0.8, dim=2, octaves=2)(points))
    return color * (1 - 0.4 * litter[:, None]) + 0.4 * litter[:, None] * np.array([0.22, 0.17, 0.11])


def _overlay_grid(terrain: Heightfield, cx: float, cy: float, half: float, res: float):
    n = int(np.ceil(2 * half / res)) + 1
    x = cx - half + res * np.arange(n)
    y = cy - half + res * np.arange(n)
    gx, gy = np.meshgrid(x, y)
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    return n, xy, terrain.height(xy)


def _blob_radius(rng, radius: float, xy: np.ndarray, center, wobble: float) -> tuple[np.ndarray, np.ndarray]:
    """Distance of ``xy`` from ``center`` and the blob's (noisy) radius in that direction."""
    d = xy - np.asarray(center)
    r = np.hypot(d[:, 0], d[:, 1])
    theta = np.arctan2(d[:, 1], d[:, 0])
    circle = np.column_stack([np.cos(theta), np.sin(theta)])
    edge = radius * (1 + wobble * NoiseField.random(rng, 2.5, dim=2, octaves=2)(circle))
    return r, edge


def _keep_faces(faces: np.ndarray, keep_vertex: np.ndarray) -> np.ndarray:
    return faces[keep_vertex[faces].any(axis=1)]


def _hard_soil_patch(rng, parts: _Parts, terrain: Heightfield, center, size, color) -> None:
    radius = size / 2
    res = 0.025
    n, xy, ground = _overlay_grid(terrain, center[0], center[1], 1.25 * radius, res)
    r, edge = _blob_radius(rng, radius, xy, center, 0.25)
    edge_width = rng.uniform(0.03, 0.1)
    mask = smoothstep(edge, edge - edge_width, r)
    inside = r < edge
    # plate: best plane through the terrain under the patch, raised, slightly rough
    a = np.column_stack([xy[inside] - center, np.ones(inside.sum())])
    coef = np.linalg.lstsq(a, ground[inside], rcond=None)[0]
    plate = np.column_stack([xy - center, np.ones(len(xy))]) @ coef + rng.uniform(0.015, 0.06)
    plate += rng.uniform(0.002, 0.006) * NoiseField.random(rng, 0.1, dim=2, octaves=2)(xy)
    # desiccation cracks: grooves along the edges of a Voronoi tessellation
    crack = np.zeros(len(xy))
    if rng.uniform() < 0.75:
        spacing = rng.uniform(0.15, 0.45)
        m = int(np.ceil(2.5 * radius / spacing)) + 1
        g = (np.arange(m) - (m - 1) / 2) * spacing
        seeds = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2) + center
        seeds += rng.uniform(-0.4, 0.4, size=seeds.shape) * spacing
        d, _ = cKDTree(seeds).query(xy, k=2)
        gap = 0.5 * (d[:, 1] - d[:, 0])
        crack = smoothstep(rng.uniform(0.008, 0.02), 0.0, gap) * rng.uniform(0.01, 0.03)
    z = (1 - mask) * (ground - 0.03) + mask * (plate - crack)
    faces = _keep_faces(_grid_faces(n, n), mask > 0.02)
    tone = np.exp(0.08 * NoiseField.random(rng, 0.4, dim=2, octaves=3)(xy))
    albedo = color * tone[:, None] * (1 - 12.0 * crack)[:, None].clip(0.5, 1)
    parts.add(np.column_stack([xy, z]), faces, albedo, Semantic.HARD_SOIL, Material.HARD_SOIL)


def _stones(rng, centers: np.ndarray, sizes: np.ndarray, colors: np.ndarray):
    """Angular stones: jittered icosahedra, randomly stretched and rotated.

    Returns vertices (S*12, 3), faces (S*20, 3), per-vertex albedo (S*12, 3).
    """
    import trimesh

    ico = trimesh.creation.icosahedron()
    base_v = np.asarray(ico.vertices) / np.linalg.norm(ico.vertices[0])
    base_f = np.asarray(ico.faces)
    s = len(centers)
    v = base_v[None] * rng.uniform(0.75, 1.2, size=(s, len(base_v), 1))
    stretch = np.column_stack([np.ones(s), rng.uniform(0.6, 1.0, s), rng.uniform(0.35, 0.8, s)])
    v = v * (0.5 * sizes[:, None] * stretch)[:, None, :]
    rot = rnd.random_rotations(rng, s)
    v = np.einsum("sij,svj->svi", rot, v) + centers[:, None, :]
    faces = (base_f[None] + (np.arange(s) * len(base_v))[:, None, None]).reshape(-1, 3)
    albedo = np.repeat(colors, len(base_v), axis=0) * np.exp(rng.normal(0, 0.05, size=(s * len(base_v), 1)))
    return v.reshape(-1, 3), faces, albedo


def _bark_color(rng, spec: SceneSpec, lithologies: list[str], tint: np.ndarray) -> np.ndarray:
    """(3,) one tree's, log's or stump's bark albedo: a bark colour, drawn towards a lithology's colour by
    ``spec.trunk_rock_similarity`` (wood that looks like the rock beside it)."""
    bark = _BARK[rng.integers(len(_BARK))] * np.exp(rng.normal(0, 0.1))
    w = rnd.uniform(rng, spec.trunk_rock_similarity)
    return (1 - w) * bark + w * lithology_color(rng, lithologies[int(rng.integers(len(lithologies)))], tint)


def _stone_colors(rng, n: int, lithologies: list[str], soil: np.ndarray, tint: np.ndarray) -> np.ndarray:
    names = list(LITHOLOGIES)
    local = rng.uniform(size=n) < 0.7
    pick = np.where(local, rng.choice(lithologies, size=n), rng.choice(names, size=n))
    colors = np.empty((n, 3))
    for name in sorted(set(pick.tolist())):
        sel = np.flatnonzero(pick == name)
        base = np.asarray(LITHOLOGIES[name].albedo)
        jitter = LITHOLOGIES[name].jitter
        colors[sel] = base * tint * np.exp(rng.normal(0, jitter, size=(len(sel), 1)))
    dust = rng.uniform(0.1, 0.5, size=(n, 1))
    return (1 - dust) * colors + dust * soil


def _gravel_pile(rng, parts, terrain, center, radius, height, spec, lithologies, soil, tint) -> None:
    res = 0.04
    n, xy, ground = _overlay_grid(terrain, center[0], center[1], 1.25 * radius, res)
    r, edge = _blob_radius(rng, radius, xy, center, 0.2)
    dome = np.clip(1 - (r / edge) ** 2, 0, 1) ** 1.2
    bed = ground + height * dome + 0.008 * NoiseField.random(rng, 0.15, dim=2)(xy) - 0.02 * (dome <= 0)
    faces = _keep_faces(_grid_faces(n, n), dome > 0)
    fines = blend_chromaticity(soil, np.mean([LITHOLOGIES[x].albedo for x in lithologies], axis=0), 0.4)
    parts.add(np.column_stack([xy, bed]), faces, 0.75 * fines, Semantic.GRAVEL, Material.GRAVEL_BED)
    # stones on the bed, cover ~ one layer
    mean_area = 0.35 * np.prod(spec.gravel_size)
    count = int(min(1500, 1.1 * np.pi * radius**2 / mean_area))
    theta = rng.uniform(0, 2 * np.pi, count)
    rr = np.sqrt(rng.uniform(0, 1, count))
    sxy = np.asarray(center) + np.column_stack([np.cos(theta), np.sin(theta)]) * (rr * radius)[:, None]
    _, edge_s = _blob_radius(rng, radius, sxy, center, 0.0)
    dome_s = np.clip(1 - (rr * radius / edge_s) ** 2, 0, 1) ** 1.2
    sizes = rnd.loguniform(rng, spec.gravel_size, count)
    sz = terrain.height(sxy) + height * dome_s - rng.uniform(0.1, 0.35, count) * sizes
    colors = _stone_colors(rng, count, lithologies, soil, tint)
    v, f, alb = _stones(rng, np.column_stack([sxy, sz]), sizes, colors)
    parts.add(v, f, alb, Semantic.GRAVEL, Material.STONE)


def _rock(rng, parts, terrain, instance, center_xy, size, roughness, burial, tilt, lithology,
          lichen, soil, outcrop, tint, kind: str | None = None) -> dict:
    """One rock instance resting in the terrain. ``kind``: None (a loose block or, with
    ``outcrop``, a buried bedrock exposure), "block" (tall, jointed), "slab" (tabular) or "dome" (a rounded
    boulder without cleavage facets or cracks, sunk past its equator)."""
    # icosphere edge ~ 1.05 r / 2**s: aim at ~4.5 cm facets (finer than the LiDAR spacing on rock)
    radius = 0.5 * float(np.mean(sorted(size)[1:]))
    subdivisions = int(np.clip(np.ceil(np.log2(1.05 * radius / 0.045)), 2, 5))
    if kind in ("block", "slab"):
        mesh = jointed_block_mesh(rng, size, roughness=roughness, subdivisions=max(subdivisions, 4),
                                  taper_deg=rng.uniform(0.0, 8.0) if kind == "block" else 0.0,
                                  rounding=rng.uniform(0.01, 0.05))
    elif kind == "dome":
        mesh = rock_mesh(rng, size, roughness=roughness, subdivisions=max(subdivisions, 4), facets=0, cracks=0)
    else:
        facets = int(rng.integers(2, 9)) if outcrop else None
        mesh = rock_mesh(rng, size, roughness=roughness, subdivisions=subdivisions, facets=facets)
    local = np.asarray(mesh.vertices)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    tilt_axis = np.array([np.cos(a := rng.uniform(0, 2 * np.pi)), np.sin(a), 0.0])
    rot = rnd.rot_z(rng.uniform(0, 2 * np.pi)) @ rnd.rot_axis(tilt_axis, rng.uniform(0, tilt))
    v = local @ rot.T
    h = np.ptp(v[:, 2])
    low = v[:, 2] < v[:, 2].min() + 0.3 * h
    ground = terrain.height(v[low, :2] + center_xy)
    z0 = ground.min() - v[:, 2].min() - burial * h
    v = v + np.array([center_xy[0], center_xy[1], z0])
    above = v[:, 2] - terrain.height(v[:, :2])
    base = lithology_color(rng, lithology, tint)
    albedo = rock_albedo(rng, local, _vertex_normals(v, faces), lithology, base, lichen_cover=lichen,
                         height_above_ground=above, soil_color=soil)
    parts.add(v, faces, albedo, Semantic.ROCK, Material.ROCK, instance)
    kind = kind or ("outcrop" if outcrop else "loose")
    return {"id": instance, "lithology": lithology, "center": [float(center_xy[0]), float(center_xy[1]),
            float(z0)], "size": [float(s) for s in size], "outcrop": bool(outcrop), "kind": kind,
            "height_above_ground": float(above.max()), "base_albedo": base.tolist()}


class _PointHeights:
    """``height(xy)``: the z of the nearest of a set of (x, y, z) points (grass on ledges, not on the terrain)."""

    def __init__(self, points: np.ndarray) -> None:
        self._z = np.asarray(points)[:, 2]
        self._tree = cKDTree(np.asarray(points)[:, :2])

    def height(self, xy: np.ndarray) -> np.ndarray:
        return self._z[self._tree.query(np.atleast_2d(xy), k=1)[1]]


def _points_on_faces(rng, vertices: np.ndarray, faces: np.ndarray, density: float) -> np.ndarray:
    """About ``density`` points per m^2 drawn uniformly on the given triangles; (M, 3)."""
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    m = int(density * area.sum())
    if m == 0:
        return np.zeros((0, 3))
    pick = rng.choice(len(faces), size=m, p=area / area.sum())
    a, b = rng.uniform(size=(2, m))
    flip = a + b > 1
    a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
    t = tri[pick]
    return t[:, 0] + a[:, None] * (t[:, 1] - t[:, 0]) + b[:, None] * (t[:, 2] - t[:, 0])


class _Surface:
    """``height(xy)``: the terrain raised by overlays (scree fans, soil mounds) where they stand on it.

    Each overlay maps (N, 2) xy to (N,) heights, -inf where it is absent."""

    def __init__(self, terrain: Heightfield, overlays: list) -> None:
        self.terrain = terrain
        self.overlays = overlays

    def height(self, xy: np.ndarray) -> np.ndarray:
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        z = self.terrain.height(xy)
        for overlay in self.overlays:
            z = np.maximum(z, overlay(xy))
        return z


def _soil_mound(rng, parts: _Parts, terrain: Heightfield, center, radius: float, height: float, soil: np.ndarray,
                max_slope_deg: float = 33.2, clods: tuple[float, float] = (0.003, 0.008)):
    """A smooth soil dome continuous with the ground (raised-cosine profile: level at the toe and the crown,
    steepest half-way, pi H / 2 R); returns its overlay height function and its toe radius."""
    center = np.asarray(center, dtype=np.float64)
    radius = max(radius, 0.5 * np.pi * height / np.tan(np.radians(max_slope_deg)))  # steepest flank pi H / 2 R
    wobble = NoiseField.random(rng, 2.5, dim=2, octaves=2)
    clod_amp = rnd.uniform(rng, clods)
    clods = NoiseField.random(rng, 0.25 if clod_amp < 0.01 else 0.4, dim=2, octaves=2)
    skew = rng.uniform(-0.2, 0.2, 2)  # an off-centre crown

    def rise(xy):
        d = xy - center
        r = np.hypot(d[:, 0], d[:, 1])
        theta = np.arctan2(d[:, 1], d[:, 0])
        edge = radius * (1 + 0.18 * wobble(np.column_stack([np.cos(theta), np.sin(theta)])))
        t = np.clip(r / edge, 0.0, 1.0)
        t = t * (1 + (d / np.maximum(edge, 1e-9)[:, None]) @ skew)  # crown shifted, flanks of unequal steepness
        return np.where(r < edge, height * 0.5 * (1 + np.cos(np.pi * np.clip(t, 0.0, 1.0))), 0.0)

    def overlay(xy):
        a = rise(xy)
        return np.where(a > 0, terrain.height(xy) + a + clod_amp * clods(xy), -np.inf)

    res = 0.03
    n, xy, ground = _overlay_grid(terrain, center[0], center[1], 1.3 * radius, res)
    a = rise(xy)
    z = np.where(a > 0, ground + a + clod_amp * clods(xy), ground - 0.02)
    faces = _keep_faces(_grid_faces(n, n), a > 0.002)
    fresh = rng.uniform(0.7, 1.15)  # freshly dug soil is damper and darker, an old heap dries paler
    tone = np.exp(0.12 * NoiseField.random(rng, 0.3, dim=2, octaves=2)(xy))
    parts.add(np.column_stack([xy, z]), faces, soil * fresh * tone[:, None], Semantic.SOIL, Material.SOIL)
    return overlay, radius


def _scree_fan(rng, parts: _Parts, layout: _Layout, terrain: Heightfield, spec: SceneSpec, rocks: list,
               lithologies: list, soil: np.ndarray, tint: np.ndarray, direction: np.ndarray):
    """A scree fan (class gravel): a cone of loose stones at the angle of repose, its apex outside the area
    in ``direction`` (unit xy, pointing away from the robot's stand points), coming down into it; boulders
    (class rock) rest on it. Returns (overlay height function, info) or None when the stand points leave
    no room for it."""
    ex, ey = spec.extent
    half = 0.5 * min(ex, ey)
    slope = np.tan(np.deg2rad(rnd.uniform(rng, spec.scree_repose_deg)))
    apex = direction * (half + rng.uniform(0.3, 1.2))
    d_edge = float(np.linalg.norm(apex)) - half  # apex to the area's edge
    h_edge = rnd.uniform(rng, spec.scree_height)
    if layout.keep_clear:  # the toe stops 0.8 m short of every stand point
        stand = np.asarray(layout.keep_clear)[:, :2]
        d_stand = float(np.min(np.hypot(*(stand - apex).T)))
        h_edge = min(h_edge, slope * (d_stand - 0.8 - d_edge))
    if h_edge < 0.3:
        return None
    # gentle lumps and a lobed toe line; their slopes (amplitude x 2 pi / wavelength) stay under ~0.15, so
    # the bed keeps its angle of repose within a few degrees (the stones on it make the grain-scale relief)
    lumps = NoiseField.random(rng, rng.uniform(0.8, 1.5), dim=2, octaves=2)
    lump_amp = rng.uniform(0.008, 0.02)
    lobes = NoiseField.random(rng, rng.uniform(2.5, 4.0), dim=2, octaves=1)

    def rise(xy):
        r = np.hypot(xy[:, 0] - apex[0], xy[:, 1] - apex[1])
        return h_edge + slope * (d_edge - r + 0.08 * lobes(xy))

    def overlay(xy):
        a = rise(xy)
        return np.where(a > 0, terrain.height(xy) + a + lump_amp * lumps(xy), -np.inf)

    res = 0.05
    reach = d_edge + h_edge / slope + 0.6
    lo = np.maximum(apex - reach, [-ex / 2, -ey / 2])
    hi = np.minimum(apex + reach, [ex / 2, ey / 2])
    if np.any(hi - lo < 4 * res):
        return None
    nx, ny = int(np.ceil((hi[0] - lo[0]) / res)) + 1, int(np.ceil((hi[1] - lo[1]) / res)) + 1
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], nx), np.linspace(lo[1], hi[1], ny))
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    ground = terrain.height(xy)
    a = rise(xy)
    z = np.where(a > 0, ground + a + lump_amp * lumps(xy), ground - 0.03)
    faces = _keep_faces(_grid_faces(ny, nx), a > 0)
    if len(faces) == 0:
        return None
    base = np.mean([LITHOLOGIES[x].albedo for x in lithologies], axis=0) * tint
    parts.add(np.column_stack([xy, z]), faces, 0.8 * blend_chromaticity(soil, base, 0.6), Semantic.GRAVEL,
              Material.GRAVEL_BED)
    # one layer of stones over the fan (coarser towards the toe, as scree sorts downslope)
    on = a > 0
    area = on.sum() * res**2
    s_lo, s_hi = spec.scree_stone_size
    count = int(min(12000, 1.1 * area / (0.35 * s_lo * s_hi)))
    pick = rng.choice(np.flatnonzero(on), size=count)
    sxy = xy[pick] + rng.uniform(-0.5, 0.5, (count, 2)) * res
    sa = rise(sxy)
    sxy = sxy[sa > 0]
    toe_share = 1.0 - np.clip(rise(sxy) / max(h_edge, 1e-9), 0.0, 1.0)
    sizes = np.exp(np.log(s_lo) + (np.log(s_hi) - np.log(s_lo)) * rng.uniform(0, 1, len(sxy)) ** (1.4 - 0.8 * toe_share))
    sz = overlay(sxy) - rng.uniform(0.1, 0.35, len(sxy)) * sizes
    colors = _stone_colors(rng, len(sxy), lithologies, soil, tint)
    v, f, alb = _stones(rng, np.column_stack([sxy, sz]), sizes, colors)
    parts.add(v, f, alb, Semantic.GRAVEL, Material.STONE)
    # the footprint: nothing else is put on the fan (discs 0.5 m apart)
    grid = np.unique(np.round(xy[on] / 0.5) * 0.5, axis=0)
    layout.piles.extend((float(x), float(y), 0.35) for x, y in grid)
    layout.trunks.extend((float(x), float(y), 0.35) for x, y in grid)
    surface = _Surface(terrain, [overlay])
    # boulders resting on the fan (rock), tilted with the slope
    n_boulders = 0
    for _ in range(rnd.integers(rng, spec.scree_boulders)):
        for _try in range(20):
            k = int(rng.choice(np.flatnonzero(on)))
            p = xy[k]
            if rise(p[None])[0] > 0.25 and layout._clear(layout.rocks, p[0], p[1], 0.3, 0.8) \
                    and layout._clear(layout.keep_clear, p[0], p[1], 0.5, 1.0):
                break
        else:
            continue
        longest = float(rnd.loguniform(rng, spec.scree_boulder_size))
        size = (longest, longest * rng.uniform(0.5, 0.9), longest * rng.uniform(0.4, 0.8))
        lith = lithologies[int(rng.integers(len(lithologies)))]
        rocks.append(_rock(rng, parts, surface, len(rocks), p, size, rng.uniform(0.01, 0.035),
                           rnd.uniform(rng, spec.scree_boulder_burial), np.arctan(slope), lith, rng.uniform(0.0, 0.15), soil, False, tint,
                           kind="block" if rng.uniform() < 0.5 else None))
        layout.rocks.append((float(p[0]), float(p[1]), 0.25 * (size[0] + size[1])))
        n_boulders += 1
    info = {"apex": apex.tolist(), "height_at_edge": float(h_edge), "slope_deg": float(np.degrees(np.arctan(slope))),
            "area": float(area), "stones": int(len(sxy)), "boulders": n_boulders}
    return overlay, info


def _log(rng, parts: _Parts, ground, spec: SceneSpec, center, bark: np.ndarray) -> dict:
    """A fallen log lying on ``ground`` (class trunk): a tapering tube along a horizontal axis, sunk a little,
    with bark furrows or, weathered, silver-grey wood with lengthwise checks, closed ends and branch stubs."""
    r0 = rnd.uniform(rng, spec.log_radius)
    length = rnd.uniform(rng, spec.log_length)
    yaw = rng.uniform(0, 2 * np.pi)
    axis = np.array([np.cos(yaw), np.sin(yaw)])
    k = max(int(length / 0.04), 8)
    s = np.linspace(-length / 2, length / 2, k)
    xy = np.asarray(center)[None, :] + s[:, None] * axis[None, :]
    g = ground.height(xy)
    coef = np.polyfit(s, g, 1)  # a straight log rests on the highest ground under it
    line = np.polyval(coef, s)
    sink = rng.uniform(0.05, 0.3) * r0
    zc = line + np.max(g - line) + r0 - sink
    centers = np.column_stack([xy, zc])
    m = 24
    theta = 2 * np.pi * np.arange(m) / m
    weathered = rnd.uniform(rng, spec.log_weathering)
    u = (s - s[0]) / length
    taper = 1.0 - rng.uniform(0.05, 0.3) * u  # butt end thicker
    knots = NoiseField.random(rng, 0.3, dim=2, octaves=2)(np.column_stack([np.repeat(s, m), np.tile(theta, k) * r0]))
    ridges = int(rng.integers(8, 17))
    furrow = np.abs(np.sin(0.5 * ridges * theta[None, :] + 0.8 * NoiseField.random(rng, 0.6, dim=2)(
        np.column_stack([s, np.zeros(k)]))[:, None])) ** 0.6
    n_checks = int(rng.integers(3, 8))
    check_at = rng.uniform(0, 2 * np.pi, n_checks)
    gap = np.min(_angle_gap(theta, check_at), axis=1)
    check = smoothstep(0.08, 0.0, gap)  # narrow lengthwise cracks of dry wood
    relief = (1 - weathered) * rng.uniform(0.03, 0.07) * (1 - furrow) + weathered * 0.04 * check[None, :]
    radii = r0 * taper[:, None] * (1 - relief) * (1 + 0.02 * knots.reshape(k, m))
    v, f, _ = _tube(centers, radii)
    grey = np.array([0.36, 0.35, 0.32]) * np.exp(rng.normal(0, 0.1))
    color = (1 - weathered) * bark + weathered * grey
    streak = NoiseField.random(rng, 0.5, dim=2, octaves=3)(np.column_stack([np.tile(theta * r0 * 4, k), np.repeat(s * 0.2, m)]))
    shade = (0.7 + 0.3 * furrow) * (1 - weathered) + weathered * (1 - 0.5 * check[None, :])
    albedo = color * (shade.ravel() * np.exp(0.12 * streak))[:, None]
    top = np.tile(np.sin(theta), k)  # moss and lichen on the damp upper side
    moss = smoothstep(0.3, 0.9, top) * rng.uniform(0.0, 0.6)
    albedo = albedo * (1 - 0.5 * moss[:, None]) + 0.5 * moss[:, None] * np.array([0.20, 0.25, 0.14])
    parts.add(v, f, albedo, Semantic.TRUNK, Material.BARK)
    # closed ends (sawn or broken): a fan from each end ring to its centre, facing outward
    for end, ring in ((0, np.arange(m)), (k - 1, (k - 1) * m + np.arange(m))):
        cv = np.vstack([v[ring], centers[end]])
        tri = np.column_stack([np.arange(m), np.roll(np.arange(m), -1), np.full(m, m)])
        outward = (centers[end] - centers[k // 2])
        fn = np.cross(cv[tri[0, 1]] - cv[tri[0, 0]], cv[tri[0, 2]] - cv[tri[0, 0]])
        if fn @ outward < 0:
            tri = tri[:, [0, 2, 1]]
        parts.add(cv, tri, color * 1.15, Semantic.TRUNK, Material.BARK)
    # branch stubs
    for _ in range(int(rng.integers(0, 4))):
        j = int(rng.integers(k // 5, k))
        a = rng.uniform(0, 2 * np.pi)
        t = np.array([axis[0], axis[1], 0.0])
        side = np.cross(t, [0.0, 0.0, 1.0])
        out = np.cos(a) * side + np.sin(a) * np.array([0.0, 0.0, 1.0])
        if out[2] < -0.3:
            continue
        start = centers[j] + 0.8 * radii[j].mean() * out
        path = start + np.linspace(0, 1, 4)[:, None] * (out * rng.uniform(0.1, 0.45) + 0.2 * t)
        rb = np.linspace(1, 0.5, 4) * rng.uniform(0.15, 0.35) * r0
        bv, bf, _ = _tube(path, np.repeat(rb[:, None], 8, axis=1))
        parts.add(bv, bf, color * 0.9, Semantic.TRUNK, Material.BARK)
    return {"x": float(center[0]), "y": float(center[1]), "radius": float(r0), "length": float(length),
            "yaw": float(yaw), "weathered": float(weathered)}


def _stump(rng, parts: _Parts, ground, spec: SceneSpec, center, bark: np.ndarray, extra=None,
           soil: np.ndarray | None = None) -> dict:
    """A tree stump (class trunk): a short upright cylinder standing in ``ground``, 0.2-0.9 m across.

    Its sides are barked (furrows) or weathered silver-grey with cracks, its foot sometimes flares into
    buttress roots that run out onto the ground, and its top is a sawn cut (flat, tilted a few degrees),
    broken (ragged splinters round the rim) or rotted (dished, dark); moss on the top and the shaded side.

    ``extra`` (a generator of its own, None: none of this) draws how a stump a field team meets departs from
    that, under the spec's stump_tilt_deg, stump_collar, stump_split and stump_flare_gain: its axis leans
    (the whole stump turned about its foot, the foot sunk deeper so no side lifts out of the ground), its top
    is split (one side, across a line through the axis, broken off higher), its root flare is stronger and
    reaches higher, and litter and soil (class soil, coloured between ``soil`` and dead leaves) have grown up
    round its foot. Every draw of ``rng`` is the same with or without ``extra``.
    """
    if extra is not None:
        lean = np.deg2rad(rnd.uniform(extra, spec.stump_tilt_deg))
        lean_axis = rnd.rot_z(extra.uniform(0, 2 * np.pi)) @ np.array([1.0, 0.0, 0.0])
        split = extra.uniform() < spec.stump_split
        split_dir, split_step = extra.uniform(0, 2 * np.pi), extra.uniform(0.4, 1.2)
        gain = rnd.uniform(extra, spec.stump_flare_gain)
        collar, collar_reach = rnd.uniform(extra, spec.stump_collar), extra.uniform(0.6, 1.6)
    else:
        lean, lean_axis, split, split_dir, split_step, gain, collar, collar_reach = 0.0, None, False, 0.0, 0.0, 1.0, 0.0, 0.0
    r0 = 0.5 * rnd.uniform(rng, spec.stump_diameter)
    height = rnd.uniform(rng, spec.stump_height)
    kind = ("sawn", "broken", "rotted")[int(rng.integers(3))]
    m = 32
    theta = 2 * np.pi * np.arange(m) / m
    cx, cy = float(center[0]), float(center[1])
    dirs = np.column_stack([np.cos(theta), np.sin(theta)])
    # buttress roots: a few lobes round the foot, decaying with height above it
    flare = (rng.uniform(0.0, 0.7) if rng.uniform() < 0.6 else 0.0) * gain
    n_roots = int(rng.integers(3, 7))
    at = rng.uniform(0, 2 * np.pi, n_roots)
    gap = _angle_gap(theta, at)
    lobes = np.max(np.exp(-0.5 * (gap / rng.uniform(0.15, 0.35)) ** 2), axis=1)
    decay = rng.uniform(0.05, 0.15) * gain
    # the top: height above the foot per angle (a tilted plane, plus splinters when broken)
    tilt = np.deg2rad(rng.uniform(0.0, 8.0))
    tilt_dir = rng.uniform(0, 2 * np.pi)
    top_rim = height + r0 * np.tan(tilt) * np.cos(theta - tilt_dir)
    if kind == "broken":
        spikes = NoiseField.random(rng, 0.15, dim=2, octaves=3)(dirs)
        top_rim = top_rim + r0 * rng.uniform(0.2, 0.6) * np.clip(spikes + 0.3, 0.0, None)
    half = lambda rho: smoothstep(-0.08, 0.08, rho * np.cos(theta - split_dir)) if split else 0.0  # noqa: E731
    top_rim = top_rim + split_step * r0 * half(1.0)
    foot_xy = np.array([cx, cy]) + (1 + flare) * r0 * dirs
    ground_c = float(ground.height(np.array([[cx, cy]]))[0])
    foot = np.minimum(ground.height(foot_xy), ground_c) - 0.04 - (1 + flare) * r0 * np.sin(lean)
    top_rim = np.maximum(ground_c + top_rim, foot + 0.05)
    k = max(int(np.max(top_rim - foot) / 0.03), 6)
    u = np.linspace(0.0, 1.0, k)[:, None]
    z = foot[None, :] + u * (top_rim - foot)[None, :]
    above = np.clip(z - ground_c, 0.0, None)
    weathered = rng.uniform(0.0, 1.0)
    ridges = int(rng.integers(8, 17))
    furrow = np.abs(np.sin(0.5 * ridges * theta)) ** 0.6
    checks = smoothstep(0.08, 0.0, np.min(_angle_gap(theta, rng.uniform(0, 2 * np.pi, 5)), axis=1))
    relief = (1 - weathered) * rng.uniform(0.03, 0.06) * (1 - furrow) + weathered * 0.04 * checks
    knots = NoiseField.random(rng, 0.25, dim=2, octaves=2)(np.column_stack([np.repeat(u[:, 0], m) * height, np.tile(theta, k) * r0]))
    radius = r0 * (1 - relief)[None, :] * (1 + 0.02 * knots.reshape(k, m)) * (1 + flare * lobes[None, :] * np.exp(-above / decay))
    side = np.concatenate([cx + radius[..., None] * dirs[None, :, :1], cy + radius[..., None] * dirs[None, :, 1:]], axis=2)
    verts = np.concatenate([side, z[..., None]], axis=2).reshape(-1, 3)
    faces = _ring_faces(k, m)
    pivot = np.array([cx, cy, ground_c])
    leaned = (lambda v: (v - pivot) @ rnd.rot_axis(lean_axis, lean).T + pivot) if lean > 0 else (lambda v: v)  # noqa: E731
    grey = np.array([0.38, 0.37, 0.34]) * np.exp(rng.normal(0, 0.1))
    color = (1 - weathered) * bark + weathered * grey
    shade = (0.7 + 0.3 * furrow) * (1 - weathered) + weathered * (1 - 0.5 * checks)
    moss_side = rng.uniform(0, 2 * np.pi)
    moss = smoothstep(0.3, 0.9, np.cos(theta - moss_side))[None, :] * np.exp(-above / 0.3) * rng.uniform(0.0, 0.7)
    albedo = color * shade[None, :, None] * (1 - 0.5 * moss[..., None]) + 0.5 * moss[..., None] * np.array([0.20, 0.25, 0.14])
    parts.add(leaned(verts), faces, albedo.reshape(-1, 3), Semantic.TRUNK, Material.BARK)
    # the top: polar rings from the rim to the centre; sawn flat, broken splintered, rotted dished
    n_ring = max(int(r0 / 0.03), 3)
    rho = np.linspace(1.0, 0.0, n_ring + 1)[:-1, None]
    rim_r = radius[-1][None, :]
    plane = ground_c + height + rho * r0 * np.tan(tilt) * np.cos(theta - tilt_dir)[None, :] + split_step * r0 * half(rho)
    rim_z = top_rim[None, :]
    if kind == "rotted":
        dip = rng.uniform(0.3, 1.0) * r0
        cap_z = rho * rim_z + (1 - rho) * plane - dip * (1 - rho**2)
    else:
        cap_z = rho**2 * rim_z + (1 - rho**2) * plane
        if kind == "broken":
            cap_z = cap_z + 0.02 * r0 * rng.normal(size=cap_z.shape)
    cap_xy = np.array([cx, cy]) + (rho * rim_r)[..., None] * dirs[None, :, :]
    cap = np.vstack([np.concatenate([cap_xy, cap_z[..., None]], axis=2).reshape(-1, 3),
                     [cx, cy, float(np.mean(cap_z[-1]) if kind != "rotted" else ground_c + height - dip)]])
    inner = np.arange((n_ring - 1) * m, n_ring * m)  # the innermost ring, fanned to the centre vertex
    cap_faces = np.concatenate([_ring_faces(n_ring, m),
                                np.column_stack([inner, np.roll(inner, -1), np.full(m, n_ring * m)])])
    wood = {"sawn": np.array([0.52, 0.42, 0.28]), "broken": np.array([0.45, 0.37, 0.26]),
            "rotted": np.array([0.20, 0.14, 0.09])}[kind]
    wood = (1 - weathered) * wood + weathered * grey * 1.1
    rings = 1 + 0.08 * np.sin(2 * np.pi * np.repeat(rho[:, 0], m) * r0 / rng.uniform(0.004, 0.012))
    cap_moss = rng.uniform(0.0, 0.8) * (kind != "sawn" or weathered > 0.5)
    cap_alb = wood * rings[:, None] * (1 - 0.5 * cap_moss) + 0.5 * cap_moss * np.array([0.20, 0.25, 0.14])
    cap_alb = np.vstack([cap_alb, wood[None, :]])
    parts.add(leaned(cap), cap_faces, cap_alb, Semantic.TRUNK, Material.BARK)
    info = {"x": cx, "y": cy, "radius": float(r0), "height": float(height), "kind": kind, "flare": float(flare),
            "weathered": float(weathered)}
    if extra is None:
        return info
    if collar > 0:
        _stump_collar(extra, parts, ground, cx, cy, 0.95 * r0, collar, (1 + flare) * r0 * collar_reach + 0.1, soil)
    info.update(lean_deg=float(np.degrees(lean)), split=bool(split), collar=float(collar))
    return info


def _stump_collar(rng, parts: _Parts, ground, cx: float, cy: float, inner: float, height: float, reach: float,
                  soil: np.ndarray | None) -> None:
    """Litter and soil grown up round a stump's foot (class soil): a ring from ``inner`` m (inside the stump)
    out ``reach`` m, ``height`` m high against the stump and falling to the ground (squared), with leaf-litter
    lumps, coloured between the soil and dead leaves."""
    m, n = 48, max(int(reach / 0.03), 4)
    theta = 2 * np.pi * np.arange(m) / m
    t = np.linspace(0.0, 1.0, n)[:, None]
    wobble = 1 + 0.25 * NoiseField.random(rng, 0.6, dim=2, octaves=2)(np.column_stack([np.cos(theta), np.sin(theta)]))
    rr = inner + t * reach * wobble[None, :]
    xy = np.stack([cx + rr * np.cos(theta)[None, :], cy + rr * np.sin(theta)[None, :]], axis=2).reshape(-1, 2)
    lumps = NoiseField.random(rng, 0.08, dim=2, octaves=2)(xy).reshape(n, m)
    rise = height * (1 - t) ** 2 * (1 + 0.3 * lumps) * wobble[None, :]
    z = ground.height(xy).reshape(n, m) + rise - 0.01 * (t >= 1.0)
    faces = _ring_faces(n, m)[:, ::-1]  # wound to face up (the rings run outward, a tube's run upward)
    leaves = np.array([0.30, 0.22, 0.13])
    base = leaves if soil is None else np.asarray(soil)
    mix = rng.uniform(0.3, 0.8)
    albedo = ((1 - mix) * base + mix * leaves)[None, :] * np.exp(0.15 * lumps.reshape(-1, 1))
    parts.add(np.column_stack([xy, z.reshape(-1)]), faces, albedo, Semantic.SOIL, Material.SOIL)


def _cliff_band(rng, parts: _Parts, layout: _Layout, terrain: Heightfield, spec: SceneSpec, rocks: list,
                lithology: str, tint: np.ndarray, soil: np.ndarray) -> dict:
    """The cliff band of ``spec.cliff``: face, ledge grass and shrubs, talus, fallen blocks,
    dry-stone wall and path; appends its rock instances to ``rocks`` and its footprint to ``layout``."""
    ex, ey = spec.extent
    length = min(rnd.uniform(rng, spec.cliff_length), ex - 1.0)
    height = rnd.uniform(rng, spec.cliff_height)
    y_foot = spec.cliff_offset
    foot_xy = np.column_stack([np.linspace(-length / 2, length / 2, 50), np.full(50, y_foot)])
    base_z = float(np.median(terrain.height(foot_xy)))
    base = lithology_color(rng, lithology, tint)
    face = cliff_face(rng, length=length, height=height, y_foot=y_foot, base_z=base_z,
                      dip_deg=rnd.uniform(rng, spec.cliff_dip_deg), bed_thickness=spec.cliff_bed_thickness,
                      ledge_fraction=rnd.uniform(rng, spec.cliff_ledge_fraction),
                      ledge_vegetation=rnd.uniform(rng, spec.cliff_ledge_vegetation),
                      moss_cover=rnd.uniform(rng, spec.cliff_moss_cover), lithology=lithology,
                      base_albedo=base, soil_color=soil, lichen_cover=rnd.uniform(rng, spec.lichen_cover))
    instance = len(rocks)
    material = np.select([face.face_class == Semantic.ROCK, face.face_class == Semantic.VEGETATION],
                         [Material.ROCK, Material.MOSS], Material.SOIL).astype(np.uint8)
    parts.add(face.vertices, face.faces, face.albedo, face.face_class, material,
              np.where(face.face_class == Semantic.ROCK, instance, -1))
    rocks.append({"id": instance, "lithology": lithology, "center": [0.0, float(y_foot), base_z],
                  "size": [float(length), 0.0, float(height)], "outcrop": False, "kind": "cliff",
                  "height_above_ground": float(height), "base_albedo": base.tolist()})

    # grass tufts on ledge and crest soil, a few small shrubs on the ledges
    soil_faces = face.faces[face.face_class == Semantic.SOIL]
    tufts = _points_on_faces(rng, face.vertices, soil_faces, rng.uniform(6.0, 14.0))
    if len(tufts):
        dry = rng.uniform(size=len(tufts)) < rnd.uniform(rng, spec.dry_grass)
        colors = np.where(dry[:, None], _STRAW[rng.integers(len(_STRAW), size=len(tufts))],
                          _GREENS[rng.integers(len(_GREENS), size=len(tufts))])
        v, f, alb = _blades(rng, _PointHeights(tufts + [0.0, 0.0, 0.01]), tufts[:, :2],
                            rng.uniform(0.06, 0.35, len(tufts)), colors)
        parts.add(v, f, alb, Semantic.VEGETATION, Material.GRASS)
    ledge_soil = tufts[tufts[:, 2] < base_z + height - 0.05]
    n_bushes = min(int(rng.integers(0, 5)), len(ledge_soil))
    for c in ledge_soil[rng.choice(len(ledge_soil), n_bushes, replace=False)] if n_bushes else []:
        r = rng.uniform(0.15, 0.35)
        n_leaves = int(600 * (r / 0.25) ** 2)
        p = c + rnd.unit_vectors(rng, n_leaves) * rng.uniform(0, 1, (n_leaves, 1)) ** 0.3 * [r, r, 0.8 * r]
        p[:, 2] = np.maximum(p[:, 2], c[2] + 0.01) + 0.6 * r
        col = _GREENS[rng.integers(len(_GREENS))] * np.exp(rng.normal(0, 0.1))
        lv, lf, la = _leaves(rng, p, rng.uniform(0.02, 0.05, n_leaves), np.broadcast_to(col, (n_leaves, 3)))
        parts.add(lv, lf, la, Semantic.VEGETATION, Material.LEAF)

    # talus: scree apron (gravel) with stones finer than 0.15 m, then fallen blocks (rock) at its toe
    tv, tf, toe, tu, th = talus_apron(rng, face, terrain.height, talus_height=spec.cliff_talus_height)
    fines = blend_chromaticity(soil, base, 0.5)
    parts.add(tv, tf, 0.8 * fines, Semantic.GRAVEL, Material.GRAVEL_BED)
    n_stones = int(min(6000, 40 * len(tf) * 0.06**2 / 0.5))
    pick = rng.integers(len(tu), size=n_stones)
    frac = rng.uniform(0, 1, n_stones) ** 0.7
    su = tu[pick] + rng.uniform(-0.03, 0.03, n_stones)
    sy = toe[pick] + frac * (y_foot - toe[pick])
    sizes = rnd.loguniform(rng, (0.03, 0.14), n_stones)
    sz = np.maximum(base_z + frac * th[pick], terrain.height(np.column_stack([su, sy])))  # on the ramp
    sz = sz - rng.uniform(0.1, 0.35, n_stones) * sizes
    colors = _stone_colors(rng, n_stones, [lithology], soil, tint)
    v, f, alb = _stones(rng, np.column_stack([su, sy, sz]), sizes, colors)
    parts.add(v, f, alb, Semantic.GRAVEL, Material.STONE)

    drystone = None
    if rng.uniform() < spec.cliff_drystone:
        span = length * rng.uniform(0.25, 0.5)
        u0 = rng.uniform(-length / 2 + 0.5, length / 2 - 0.5 - span)
        thickness = rng.uniform(0.4, 0.6)
        inside = (tu >= u0) & (tu <= u0 + span)
        y_front = float(toe[inside].min() if inside.any() else toe.min()) - thickness + 0.1
        wall_h = rng.uniform(0.4, 1.0)
        dv, df, dalb, n_st = drystone_wall(rng, u_range=(u0, u0 + span), y_front=y_front, ground=terrain.height,
                                           height=wall_h, thickness=thickness,
                                           base_albedo=lithology_color(rng, lithology, tint), soil_color=soil)
        parts.add(dv, df, dalb, Semantic.ROCK, Material.ROCK, len(rocks))
        rocks.append({"id": len(rocks), "lithology": lithology, "center": [u0 + span / 2, y_front + thickness / 2,
                      base_z], "size": [span, thickness, wall_h], "outcrop": False, "kind": "drystone",
                      "height_above_ground": float(wall_h), "base_albedo": base.tolist()})
        # a path of hard-packed soil along the wall's foot
        width = rng.uniform(0.8, 1.5)
        res = 0.05
        nx_, ny_ = int(np.ceil((span + 1.0) / res)) + 1, int(np.ceil(width / res)) + 1
        gx, gy = np.meshgrid(np.linspace(u0 - 0.5, u0 + span + 0.5, nx_), np.linspace(y_front - width, y_front, ny_))
        xy = np.column_stack([gx.ravel(), gy.ravel()])
        edge = np.minimum(gy.ravel() - (y_front - width), y_front - gy.ravel())
        z = terrain.height(xy) + np.where(edge < 0.08, -0.02, 0.012) + 0.003 * NoiseField.random(rng, 0.1, dim=2)(xy)
        color = blend_chromaticity(soil * 1.2, base, 0.7)
        parts.add(np.column_stack([xy, z]), _grid_faces(ny_, nx_), color, Semantic.HARD_SOIL, Material.HARD_SOIL)
        drystone = {"u_range": [float(u0), float(u0 + span)], "y_front": y_front, "height": float(wall_h),
                    "stones": int(n_st), "path_width": float(width)}

    # footprint: nothing else is put on the face, the talus or the wall (discs of 0.8 m, 1 m apart)
    y_lo = float(toe.min()) - (1.0 if drystone else 0.2)
    gx, gy = np.meshgrid(np.arange(-length / 2, length / 2 + 0.01, 1.0), np.arange(y_lo + 0.8, ey / 2, 1.0))
    discs = [(float(x), float(y), 0.8) for x, y in zip(gx.ravel(), gy.ravel())]
    layout.rocks.extend(discs)
    layout.trunks.extend(discs)
    # fallen blocks at the toe (rock: larger than 0.15 m), outside the dry-stone wall
    fallen = 0
    for _ in range(rnd.integers(rng, spec.cliff_fallen_blocks)):
        k = int(rng.integers(len(tu)))
        if drystone and drystone["u_range"][0] - 0.5 <= tu[k] <= drystone["u_range"][1] + 0.5:
            continue
        longest = float(rnd.loguniform(rng, (0.25, 0.9)))
        size = (longest, longest * rng.uniform(0.5, 0.9), longest * rng.uniform(0.4, 0.8))
        pos = np.array([tu[k], toe[k] + rng.uniform(-0.2, 0.5) * longest])
        rocks.append(_rock(rng, parts, terrain, len(rocks), pos, size, rng.uniform(0.01, 0.03),
                           rng.uniform(0.05, 0.25), np.deg2rad(25.0), lithology, 0.0, soil, False, tint,
                           kind="block" if rng.uniform() < 0.6 else None))
        fallen += 1
    return {**face.info, "y_foot": float(y_foot), "base_z": base_z, "instance": instance,
            "talus_height_max": float(th.max()), "talus_stones": n_stones, "fallen_blocks": fallen,
            "drystone": drystone}


def _place(rng, layout: _Layout, spec: SceneSpec, radius: float, near: list | None, cluster: float,
           margin: float = 0.3, tries: int = 60, disc: float | None = None):
    ex, ey = spec.extent
    for _ in range(tries):
        if near and rng.uniform() < cluster:
            x0, y0, r0 = near[int(rng.integers(len(near)))]
            a = rng.uniform(0, 2 * np.pi)
            d = (r0 + radius) * rng.uniform(0.75, 1.15)
            x, y = x0 + d * np.cos(a), y0 + d * np.sin(a)
        elif disc is not None:
            a = rng.uniform(0, 2 * np.pi)
            d = disc * np.sqrt(rng.uniform())
            x, y = d * np.cos(a), d * np.sin(a)
        else:
            x = rng.uniform(-ex / 2 + margin, ex / 2 - margin)
            y = rng.uniform(-ey / 2 + margin, ey / 2 - margin)
        if abs(x) > ex / 2 - 0.1 or abs(y) > ey / 2 - 0.1:
            continue
        if not (layout._clear(layout.rocks, x, y, radius, 0.6)
                and layout._clear(layout.keep_clear, x, y, radius, 1.0)
                and layout._clear(layout.trunks, x, y, radius, 1.0)
                and layout._clear(layout.patches, x, y, radius, 0.75)
                and layout._clear(layout.piles, x, y, radius, 0.7)):
            continue
        return x, y
    return None


def _blades(rng, terrain, tufts_xy: np.ndarray, heights: np.ndarray, colors: np.ndarray):
    """Grass tufts: bent, tapering blades, 3 triangles each."""
    counts = rng.integers(6, 20, size=len(tufts_xy))
    tuft = np.repeat(np.arange(len(tufts_xy)), counts)
    n = len(tuft)
    spread = rng.uniform(0.02, 0.06, len(tufts_xy))[tuft]
    a = rng.uniform(0, 2 * np.pi, n)
    rr = spread * np.sqrt(rng.uniform(0, 1, n))
    base = tufts_xy[tuft] + np.column_stack([np.cos(a), np.sin(a)]) * rr[:, None]
    z = terrain.height(base) - 0.01
    az = a + rng.normal(0, 0.5, n)
    lean = rng.uniform(0.0, 0.8, n)
    length = heights[tuft] * rng.uniform(0.5, 1.0, n)
    width = rng.uniform(0.003, 0.008, n)  # half-width at the base

    def direction(tilt):
        return np.column_stack([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)])

    p0 = np.column_stack([base, z])
    p1 = p0 + direction(lean) * (0.5 * length)[:, None]
    p2 = p1 + direction(lean + rng.uniform(0.2, 0.7, n)) * (0.5 * length)[:, None]
    side = np.column_stack([-np.sin(az), np.cos(az), np.zeros(n)])
    verts = np.stack([p0 - side * width[:, None], p0 + side * width[:, None],
                      p1 - side * 0.7 * width[:, None], p1 + side * 0.7 * width[:, None], p2], axis=1)
    local = np.array([[0, 1, 3], [0, 3, 2], [2, 3, 4]])
    faces = (local[None] + 5 * np.arange(n)[:, None, None]).reshape(-1, 3)
    blade_color = colors[tuft] * np.exp(rng.normal(0, 0.12, size=(n, 1)))
    tip = np.array([1.0, 1.0, 1.0, 1.0, 1.25])[None, :, None]
    albedo = blade_color[:, None, :] * tip
    return verts.reshape(-1, 3), faces, albedo.reshape(-1, 3)


def _leaves(rng, centers: np.ndarray, sizes: np.ndarray, colors: np.ndarray):
    """Small randomly oriented triangles (leaves or leaf clusters) of side ``sizes``."""
    n = len(centers)
    normal = rnd.unit_vectors(rng, n)
    ref = np.where(np.abs(normal[:, 2:3]) < 0.9, np.array([[0, 0, 1.0]]), np.array([[1.0, 0, 0]]))
    a = np.cross(normal, ref)
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.cross(normal, a)
    r = (sizes / np.sqrt(3))[:, None]
    verts = np.stack([centers + r * a, centers + r * (-0.5 * a + 0.866 * b), centers + r * (-0.5 * a - 0.866 * b)],
                     axis=1)
    faces = np.arange(3 * n).reshape(n, 3)
    albedo = np.repeat(colors * np.exp(rng.normal(0, 0.12, size=(n, 1))), 3, axis=0)
    return verts.reshape(-1, 3), faces, albedo


_GREENS = np.array([[0.07, 0.16, 0.04], [0.10, 0.20, 0.06], [0.14, 0.22, 0.07], [0.09, 0.14, 0.06]])
_STRAW = np.array([[0.42, 0.37, 0.20], [0.50, 0.44, 0.27], [0.33, 0.30, 0.18]])
_BARK = np.array([[0.26, 0.22, 0.18], [0.30, 0.28, 0.25], [0.20, 0.17, 0.14]])


def _tube(centers: np.ndarray, radii: np.ndarray):
    """A tube through ring centres (K, 3) with radii (K, M) per angle; outward normals, open ends."""
    k, m = radii.shape
    t = np.gradient(centers, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    ref = np.where(np.abs(t[:, 2:3]) < 0.9, np.array([[0, 0, 1.0]]), np.array([[1.0, 0, 0]]))
    u = np.cross(t, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = np.cross(t, u)
    theta = 2 * np.pi * np.arange(m) / m
    ring = np.cos(theta)[None, :, None] * u[:, None, :] + np.sin(theta)[None, :, None] * w[:, None, :]
    verts = centers[:, None, :] + radii[:, :, None] * ring
    return verts.reshape(-1, 3), _ring_faces(k, m), theta


def _tree(rng, parts, terrain, spec, x, y, bark_color, leaf_color) -> dict:
    r0 = rnd.uniform(rng, spec.trunk_radius)
    crown_base = rnd.uniform(rng, spec.canopy_height)
    crown_r = rnd.uniform(rng, spec.canopy_radius)
    ground = float(terrain.height(np.array([[x, y]]))[0])
    top = crown_base + 0.6 * crown_r * 0.6
    nz = max(int(top / 0.05), 8)
    s = np.linspace(-0.15, top, nz)
    lean = rng.normal(0, 0.04, 2)
    centers = np.column_stack([x + lean[0] * np.clip(s, 0, None) ** 1.2, y + lean[1] * np.clip(s, 0, None) ** 1.2,
                               ground + s])
    m = 28
    theta = 2 * np.pi * np.arange(m) / m
    ridges = int(rng.integers(8, 17))
    wobble = NoiseField.random(rng, 0.5, dim=2, octaves=2)(np.column_stack([s, np.zeros(nz)]))
    furrow = np.abs(np.sin(0.5 * ridges * theta[None, :] + 1.2 * wobble[:, None])) ** 0.6
    depth = rng.uniform(0.03, 0.08)
    taper = (1 - 0.25 * np.clip(s, 0, None) / top) * (1 + 0.35 * np.exp(-np.clip(s, 0, None) / 0.25))
    knots = NoiseField.random(rng, 0.3, octaves=2)(
        np.column_stack([np.repeat(s, m), np.tile(np.cos(theta), nz), np.tile(np.sin(theta), nz)]) * [1, 0.3, 0.3]
    ).reshape(nz, m)
    radii = r0 * taper[:, None] * (1 - depth * (1 - furrow)) * (1 + 0.015 * knots)
    v, f, _ = _tube(centers, radii)
    streak = NoiseField.random(rng, 0.4, dim=2, octaves=3)(np.column_stack([np.tile(theta * 3, nz),
                                                                              np.repeat(s * 0.15, m)]))
    albedo = bark_color * ((0.65 + 0.35 * furrow).ravel() * np.exp(0.12 * streak))[:, None]
    moss_side = rng.uniform(0, 2 * np.pi)
    moss = smoothstep(0.2, 0.8, np.cos(np.tile(theta, nz) - moss_side)) * np.exp(-np.repeat(s, m).clip(0) / 0.8)
    albedo = albedo * (1 - 0.5 * moss[:, None]) + 0.5 * moss[:, None] * np.array([0.22, 0.26, 0.16])
    parts.add(v, f, albedo, Semantic.TRUNK, Material.BARK)
    # a few branches into the crown
    top_c = centers[-1]
    crown_c = top_c + np.array([0, 0, 0.35 * crown_r])
    for _ in range(int(rng.integers(3, 6))):
        start = centers[int(rng.integers(int(0.75 * nz), nz))]
        a = rng.uniform(0, 2 * np.pi)
        end = crown_c + np.array([np.cos(a), np.sin(a), rng.uniform(-0.1, 0.4)]) * 0.7 * crown_r
        path = start + np.linspace(0, 1, 6)[:, None] * (end - start)
        rb = r0 * rng.uniform(0.2, 0.4) * np.linspace(1, 0.3, 6)
        bv, bf, _ = _tube(path, np.repeat(rb[:, None], 8, axis=1))
        parts.add(bv, bf, bark_color * 0.85, Semantic.TRUNK, Material.BARK)
    # crown: clumped leaf clusters; density sets the vertical gap fraction
    radii_c = np.array([crown_r, crown_r * rng.uniform(0.8, 1.2), crown_r * rng.uniform(0.45, 0.75)])
    density = rnd.uniform(rng, spec.canopy_density)
    lai = -2.0 * np.log(1.0 - density) * 1.6  # clumping lets more light through than a random layer
    leaf = rng.uniform(0.06, 0.14)
    n_leaves = int(min(14000, lai * np.pi * radii_c[0] * radii_c[1] / (0.433 * leaf**2)))
    n_clumps = int(rng.integers(25, 60))
    clump_dir = rnd.unit_vectors(rng, n_clumps) * rng.uniform(0, 1, (n_clumps, 1)) ** (1 / 3)
    clumps = crown_c + clump_dir * radii_c
    which = rng.integers(0, n_clumps, n_leaves)
    pos = clumps[which] + rng.normal(0, 1, (n_leaves, 3)) * (0.12 * crown_r)
    rel = (pos - crown_c) / radii_c
    out = np.linalg.norm(rel, axis=1) > 1.05
    pos[out] = crown_c + rel[out] / np.linalg.norm(rel[out], axis=1, keepdims=True) * 1.05 * radii_c
    colors = leaf_color * np.exp(rng.normal(0, 0.1, (n_leaves, 3)) * [0.3, 0.2, 0.3])
    lv, lf, la = _leaves(rng, pos, np.full(n_leaves, leaf) * rng.uniform(0.6, 1.3, n_leaves), colors)
    parts.add(lv, lf, la, Semantic.VEGETATION, Material.LEAF)
    return {"x": float(x), "y": float(y), "trunk_radius": float(r0), "crown_base": float(crown_base),
            "crown_radius": float(crown_r), "canopy_density": float(density), "leaves": n_leaves}


# --------------------------------------------------------------------------- builder


def build_scene(rng: np.random.Generator, spec: SceneSpec, keep_clear_xy: np.ndarray | None = None) -> FieldScene:
    """Draw the geometry, classes and albedo of one field scene.

    Parameters
    ----------
    rng : numpy.random.Generator
        Every random draw comes from it (same state -> same scene).
    spec : SceneSpec
    keep_clear_xy : (K, 2) float64, metres, optional
        Places where the robot stands: no rock, tree or gravel pile is put there.

    Returns
    -------
    FieldScene
    """
    parts = _Parts()
    layout = _Layout()
    ex, ey = spec.extent
    if keep_clear_xy is not None:
        layout.keep_clear = [(float(x), float(y), 0.45) for x, y in np.asarray(keep_clear_xy).reshape(-1, 2)]

    # scene-wide draws: lithologies present, colours
    n_lith = min(rnd.integers(rng, spec.lithologies_per_scene), len(spec.lithologies)) or 1
    lithologies = [str(x) for x in rng.choice(spec.lithologies, size=n_lith, replace=False)]
    lith_weights = rng.dirichlet(np.full(n_lith, 2.0))
    # scene-wide staining / dust coat of the rocks: brightness and a colour cast
    tint = np.exp(rng.normal(0.0, 0.06, 3) + rng.normal(0.0, 0.1))
    rock_ref = np.asarray(LITHOLOGIES[lithologies[int(np.argmax(lith_weights))]].albedo) * tint
    if spec.soil_color is not None:
        soil = blend_chromaticity(np.asarray(spec.soil_color), rock_ref, rnd.uniform(rng, spec.soil_rock_similarity))
    else:
        soil = draw_soil_color(rng, rock_ref, rnd.uniform(rng, spec.soil_rock_similarity))

    # terrain (soil)
    terrain = _terrain(rng, spec)
    tv = terrain.grid_points()
    parts.add(tv, terrain.faces(), _soil_albedo(rng, tv[:, :2], soil), Semantic.SOIL, Material.SOIL)

    rocks: list[dict] = []
    cliff_info = None
    if spec.cliff:  # the cliff band first: everything else keeps clear of its footprint
        cliff_info = _cliff_band(rng, parts, layout, terrain, spec, rocks, lithologies[int(np.argmax(lith_weights))],
                                 tint, soil)

    # scree fans and soil mounds (none in the paper's presets: no draw then); what comes later sits on them
    overlays: list = []
    fans, mounds = [], []
    stand = np.asarray(layout.keep_clear)[:, :2] if layout.keep_clear else np.zeros((0, 2))
    for _ in range(rnd.integers(rng, spec.n_scree_fans) if spec.n_scree_fans[1] else 0):
        away = -stand.mean(axis=0) if len(stand) else rng.normal(size=2)
        if np.linalg.norm(away) < 0.3:
            away = rng.normal(size=2)
        a = np.arctan2(away[1], away[0]) + rng.uniform(-1.0, 1.0) * (0.3 if not fans else 1.0)
        fan = _scree_fan(rng, parts, layout, terrain, spec, rocks, lithologies, soil, tint,
                         np.array([np.cos(a), np.sin(a)]))
        if fan is not None:
            overlays.append(fan[0])
            fans.append(fan[1])
    for _ in range(rnd.integers(rng, spec.n_soil_mounds) if spec.n_soil_mounds[1] else 0):
        radius = rnd.uniform(rng, spec.soil_mound_radius)
        pos = _place(rng, layout, spec, radius, None, 0.0, margin=radius)
        if pos is None:
            continue
        height = rnd.uniform(rng, spec.soil_mound_height)
        overlay, radius = _soil_mound(rng, parts, terrain, pos, radius, height, soil,
                                      rnd.uniform(rng, spec.soil_mound_max_slope_deg), spec.soil_mound_clods)
        overlays.append(overlay)
        layout.piles.append((pos[0], pos[1], radius))
        layout.trunks.append((pos[0], pos[1], radius))
        mounds.append({"x": pos[0], "y": pos[1], "radius": float(radius), "height": float(height)})
    ground = _Surface(terrain, overlays) if overlays else terrain

    # trees: trunks first (everything else keeps clear of them)
    trees = []
    for _ in range(rnd.integers(rng, spec.n_trees)):
        for _try in range(30):
            if rng.uniform() < spec.trees_inside:
                x, y = rng.uniform(-ex / 2 + 0.5, ex / 2 - 0.5), rng.uniform(-ey / 2 + 0.5, ey / 2 - 0.5)
            else:  # at the edge of the area, crown reaching in
                side = rng.integers(4)
                t = rng.uniform(-0.5, 0.5)
                inset = rng.uniform(0.3, 0.8)
                x, y = [(t * ex, ey / 2 - inset), (t * ex, -ey / 2 + inset),
                        (ex / 2 - inset, t * ey), (-ex / 2 + inset, t * ey)][side]
            if layout._clear(layout.keep_clear, x, y, 0.6, 1.0) and layout._clear(layout.trunks, x, y, 1.0, 1.0):
                break
        else:
            continue
        bark = _bark_color(rng, spec, lithologies, tint)
        leaf_color = _GREENS[rng.integers(len(_GREENS))] * np.exp(rng.normal(0, 0.1))
        info = _tree(rng, parts, terrain, spec, x, y, bark, leaf_color)
        layout.trunks.append((x, y, 2.0 * info["trunk_radius"] + 0.1))
        trees.append(info)

    # hard-soil patches and gravel piles lie among the rocks, in the rock field
    field_r = spec.rock_field_radius or 0.42 * min(ex, ey)
    hard_soil = []
    for _ in range(rnd.integers(rng, spec.n_hard_soil)):
        size = rnd.uniform(rng, spec.hard_soil_size)
        pos = _place(rng, layout, spec, size / 2, None, 0.0, margin=size / 2, disc=1.15 * field_r)
        if pos is None:
            continue
        w = rnd.uniform(rng, spec.hard_soil_rock_similarity)
        ref = lithology_color(rng, lithologies[int(rng.integers(n_lith))], tint)
        color = (1 - w) * soil * rng.uniform(1.0, 1.25) + w * ref
        _hard_soil_patch(rng, parts, terrain, pos, size, color)
        layout.patches.append((pos[0], pos[1], size / 2))
        hard_soil.append({"x": pos[0], "y": pos[1], "size": float(size), "rock_similarity": float(w)})

    # gravel piles
    piles = []
    for _ in range(rnd.integers(rng, spec.n_gravel_piles)):
        radius = rnd.uniform(rng, spec.gravel_pile_radius)
        pos = _place(rng, layout, spec, radius, None, 0.0, margin=radius, disc=1.15 * field_r)
        if pos is None:
            continue
        height = rnd.uniform(rng, spec.gravel_pile_height)
        _gravel_pile(rng, parts, terrain, pos, radius, height, spec, lithologies, soil, tint)
        layout.piles.append((pos[0], pos[1], radius))
        piles.append({"x": pos[0], "y": pos[1], "radius": float(radius), "height": float(height)})

    # tall jointed blocks and tabular slabs (none in the paper's presets: no draw then)
    lichen_range = spec.lichen_cover
    for kind, count in (("block", spec.n_tall_blocks), ("slab", spec.n_slabs)):
        if count[1] == 0:
            continue
        for _ in range(rnd.integers(rng, count)):
            if kind == "block":
                width = rnd.uniform(rng, spec.tall_block_width)
                size = (width, width * rnd.uniform(rng, spec.tall_block_depth),
                        width * rnd.uniform(rng, spec.tall_block_height))
                burial, tilt = rng.uniform(0.03, 0.12), np.deg2rad(4.0)
            else:
                width = rnd.uniform(rng, spec.slab_width)
                size = (width, width * rng.uniform(0.6, 1.0), rnd.uniform(rng, spec.slab_thickness))
                burial, tilt = rng.uniform(0.1, 0.35), np.deg2rad(6.0)
            radius = 0.25 * (size[0] + size[1])
            pos = _place(rng, layout, spec, radius, layout.rocks, spec.rock_clustering, margin=radius, disc=field_r)
            if pos is None:
                continue
            lith = lithologies[int(rng.choice(n_lith, p=lith_weights))]
            rocks.append(_rock(rng, parts, ground, len(rocks), np.asarray(pos), size,
                               0.5 * rnd.uniform(rng, spec.rock_roughness), burial, tilt, lith,
                               rnd.uniform(rng, lichen_range), soil, False, tint, kind=kind))
            layout.rocks.append((pos[0], pos[1], radius))

    # rocks: outcrops then loose blocks
    cover = rnd.uniform(rng, spec.rock_cover) * np.pi * field_r**2
    n_outcrops = rnd.integers(rng, spec.n_outcrops)
    dome_share = rnd.uniform(rng, spec.dome_share) if spec.dome_share[1] > 0 else 0.0  # no draw without domes
    covered, n_blocks, failures = 0.0, 0, 0
    k = 0
    while failures < 25:
        outcrop = k < n_outcrops
        k += 1
        if not outcrop and (n_blocks >= spec.n_rocks[1] or (covered >= cover and n_blocks >= spec.n_rocks[0])):
            break
        if outcrop:
            longest = rnd.uniform(rng, spec.outcrop_size)
            size = (longest, longest * rng.uniform(0.35, 0.7), min(1.2, longest * rng.uniform(0.25, 0.45)))
            burial = rng.uniform(0.35, 0.6)
            tilt = np.deg2rad(8.0)
            dome = False
        else:
            longest = float(rnd.loguniform(rng, spec.rock_size))
            dome = dome_share > 0 and rng.uniform() < dome_share
            size = (longest, longest * rnd.uniform(rng, spec.rock_aspect),
                    longest * rnd.uniform(rng, spec.dome_flatness if dome else spec.rock_flatness))
            burial = rnd.uniform(rng, spec.dome_burial if dome else spec.rock_burial)
            tilt = np.deg2rad(5.0 if dome else spec.rock_tilt_deg)
        radius = 0.5 * 0.5 * (size[0] + size[1])
        pos = _place(rng, layout, spec, radius, layout.rocks, spec.rock_clustering, margin=radius,
                     disc=field_r)
        if pos is None:
            failures += 1
            continue
        lith = lithologies[int(rng.choice(n_lith, p=lith_weights))]
        smooth = spec.dome_smoothness if dome else 1.0
        rocks.append(_rock(rng, parts, ground, len(rocks), np.asarray(pos), size,
                           smooth * rnd.uniform(rng, spec.rock_roughness), burial, tilt, lith,
                           rnd.uniform(rng, lichen_range), soil, outcrop, tint,
                           kind="dome" if dome else None))
        layout.rocks.append((pos[0], pos[1], radius))
        covered += np.pi / 4 * size[0] * size[1] * (1.0 - 0.5 * burial if outcrop else 1.0)
        n_blocks += not outcrop

    # fallen logs (none in the paper's presets: no draw then)
    logs = []
    for _ in range(rnd.integers(rng, spec.n_logs) if spec.n_logs[1] else 0):
        pos = _place(rng, layout, spec, 0.3 * spec.log_length[1], None, 0.0, margin=0.5)
        if pos is None:
            continue
        bark = _bark_color(rng, spec, lithologies, tint)
        info_log = _log(rng, parts, ground, spec, np.asarray(pos), bark)
        axis = np.array([np.cos(info_log["yaw"]), np.sin(info_log["yaw"])])
        for t in np.arange(-0.5, 0.51, 0.25) * info_log["length"]:
            layout.rocks.append((pos[0] + t * axis[0], pos[1] + t * axis[1], info_log["radius"] + 0.1))
        logs.append(info_log)

    # loose gravel scattered over the soil
    area = ex * ey
    n_scatter = int(rnd.uniform(rng, spec.scattered_gravel) * area)
    if n_scatter:
        xy = np.column_stack([rng.uniform(-ex / 2, ex / 2, n_scatter), rng.uniform(-ey / 2, ey / 2, n_scatter)])
        xy = xy[_outside(xy, layout.rocks, 0.9)]
        sizes = rnd.loguniform(rng, (0.012, 0.05), len(xy))
        z = ground.height(xy) - rng.uniform(0.2, 0.5, len(xy)) * sizes
        v, f, alb = _stones(rng, np.column_stack([xy, z]), sizes, _stone_colors(rng, len(xy), lithologies, soil, tint))
        parts.add(v, f, alb, Semantic.GRAVEL, Material.STONE)

    # a cobble bed (none in the paper's presets: no draw then): cobbles paving the ground, over the swells and
    # bars too, lapping bed_cobble_reach of the way in onto every footprint so the boulders' rims are buried
    n_cobbles = int(rnd.uniform(rng, spec.bed_cobbles) * area) if spec.bed_cobbles[1] > 0 else 0
    if n_cobbles:
        xy = np.column_stack([rng.uniform(-ex / 2, ex / 2, n_cobbles), rng.uniform(-ey / 2, ey / 2, n_cobbles)])
        xy = xy[_outside(xy, layout.rocks, spec.bed_cobble_reach)]
        sizes = rnd.loguniform(rng, spec.bed_cobble_size, len(xy))
        z = ground.height(xy) - rng.uniform(0.05, 0.25, len(xy)) * sizes  # standing 1-5 cm proud: a rough bed
        v, f, alb = _stones(rng, np.column_stack([xy, z]), sizes, _stone_colors(rng, len(xy), lithologies, soil, tint))
        parts.add(v, f, alb, Semantic.GRAVEL, Material.STONE)

    # grass tufts: scattered, crowded along rock bases, and dense meadow patches
    n_tufts = int(rnd.uniform(rng, spec.grass_density) * area)
    xy = np.column_stack([rng.uniform(-ex / 2, ex / 2, n_tufts), rng.uniform(-ey / 2, ey / 2, n_tufts)])
    if layout.rocks and n_tufts:
        near = rng.uniform(size=n_tufts) < 0.3
        pick = np.asarray(layout.rocks)[rng.integers(len(layout.rocks), size=near.sum())]
        a = rng.uniform(0, 2 * np.pi, near.sum())
        d = pick[:, 2] * rng.uniform(0.85, 1.2, near.sum())
        xy[near] = pick[:, :2] + np.column_stack([np.cos(a), np.sin(a)]) * d[:, None]
    meadow_area = rnd.uniform(rng, spec.meadow_cover) * area
    meadows = []
    while meadow_area > 0 and len(meadows) < 40:
        r = rng.uniform(0.4, 1.2)
        c = rng.uniform(-0.5, 0.5, 2) * [ex, ey]
        k = int(np.pi * r**2 * rng.uniform(25, 45))
        a = rng.uniform(0, 2 * np.pi, k)
        rr = r * np.sqrt(rng.uniform(0, 1, k)) * (1 + 0.3 * np.sin(3 * a + rng.uniform(0, 6)))
        xy = np.vstack([xy, c + np.column_stack([np.cos(a), np.sin(a)]) * rr[:, None]])
        meadows.append({"x": float(c[0]), "y": float(c[1]), "radius": float(r)})
        meadow_area -= np.pi * r**2
    xy = xy[_outside(xy, layout.rocks, 0.75) & _outside(xy, layout.keep_clear, 0.5)
            & (np.abs(xy) < [ex / 2, ey / 2]).all(axis=1)]
    tufts = xy
    grass_part = None
    if len(xy):
        dry = rng.uniform(size=len(xy)) < rnd.uniform(rng, spec.dry_grass)
        colors = np.where(dry[:, None], _STRAW[rng.integers(len(_STRAW), size=len(xy))],
                          _GREENS[rng.integers(len(_GREENS), size=len(xy))])
        heights = rng.uniform(0.06, 0.35, len(xy))
        v, f, alb = _blades(rng, ground, xy, heights, colors)
        grass_part = len(parts.faces)
        parts.add(v, f, alb, Semantic.VEGETATION, Material.GRASS)

    # shrubs
    shrubs = []
    for _ in range(rnd.integers(rng, spec.n_shrubs)):
        size = rnd.uniform(rng, spec.shrub_size)
        pos = _place(rng, layout, spec, 0.4 * size, None, 0.0, margin=0.3)
        if pos is None:
            continue
        radii = 0.5 * size * np.array([1.0, rng.uniform(0.7, 1.0), rng.uniform(0.5, 0.9)])
        foot = float(ground.height(np.asarray([pos]))[0])
        center = np.array([pos[0], pos[1], foot + 0.8 * radii[2]])
        n_leaves = int(min(3000, 1400 * (size / 0.8) ** 2))
        p = rnd.unit_vectors(rng, n_leaves) * rng.uniform(0, 1, (n_leaves, 1)) ** 0.3 * radii + center
        p[:, 2] = np.maximum(p[:, 2], ground.height(p[:, :2]) + 0.01)
        base = _GREENS[rng.integers(len(_GREENS))] * np.exp(rng.normal(0, 0.1))
        dead = rng.uniform(size=(n_leaves, 1)) < rng.uniform(0, 0.3)
        colors = np.where(dead, _STRAW[0] * 0.8, base)
        lv, lf, la = _leaves(rng, p, rng.uniform(0.02, 0.05, n_leaves), colors)
        parts.add(lv, lf, la, Semantic.VEGETATION, Material.LEAF)
        layout.rocks.append((pos[0], pos[1], 0.4 * size))  # keep later objects off the shrub
        shrubs.append({"x": pos[0], "y": pos[1], "size": float(size)})

    # tree stumps (none in the paper's presets): their own stream, so every draw above is unchanged by them;
    # placed clear of everything, and the grass blades they stand on are taken out
    stumps = []
    n_stumps = spec.n_stumps
    if n_stumps[1]:
        srng = rng.spawn(1)[0]
        widened = (spec.stump_tilt_deg[1] > 0 or spec.stump_collar[1] > 0 or spec.stump_split > 0
                   or spec.stump_flare_gain != (1.0, 1.0))
        xrng = srng.spawn(1)[0] if widened else None  # the widening's own stream: srng's draws as before
        r = 0.5 * spec.stump_diameter[1]  # the largest stump's radius: every one placed clear at that
        for _ in range(rnd.integers(srng, n_stumps)):
            pos = None
            for _try in range(40):
                x, y = srng.uniform(-ex / 2 + 0.6, ex / 2 - 0.6), srng.uniform(-ey / 2 + 0.6, ey / 2 - 0.6)
                if all(layout._clear(items, x, y, r, 1.0) for items in (layout.rocks, layout.trunks, layout.piles,
                                                                          layout.keep_clear)):
                    pos = (x, y)
                    break
            if pos is None:
                continue
            bark = _bark_color(srng, spec, lithologies, tint)
            info_stump = _stump(srng, parts, ground, spec, np.asarray(pos), bark, extra=xrng, soil=soil)
            layout.trunks.append((pos[0], pos[1], 1.7 * info_stump["radius"]))
            stumps.append(info_stump)
        if stumps and grass_part is not None:
            gv = parts.vertices[grass_part]
            inside = ~_outside(gv[:, :2], [(s["x"], s["y"], s["radius"] * (1 + s["flare"])) for s in stumps], 1.05)
            offset = sum(len(v) for v in parts.vertices[:grass_part])
            parts.keep_faces(grass_part, ~inside[parts.faces[grass_part] - offset].any(axis=1))

    info = {
        "lithologies": lithologies,
        "lithology_weights": lith_weights.tolist(),
        "soil_albedo": soil.tolist(),
        "rock_tint": tint.tolist(),
        "n_rocks": len(rocks),
        "n_outcrops": sum(r["outcrop"] for r in rocks),
        "n_tall_blocks": sum(r["kind"] == "block" for r in rocks),
        "n_slabs": sum(r["kind"] == "slab" for r in rocks),
        "cliff": cliff_info,
        "hard_soil": hard_soil,
        "gravel_piles": piles,
        "trees": trees,
        "shrubs": shrubs,
        "grass_tufts": int(len(tufts)),
        "meadows": meadows,
        "scattered_stones": n_scatter,
        **({"bed_cobbles": n_cobbles} if n_cobbles else {}),
        "scree_fans": fans,
        "soil_mounds": mounds,
        "logs": logs,
    }
    if n_stumps[1]:
        info["stumps"] = stumps
    return parts.build(terrain, rocks, info)


def _outside(xy: np.ndarray, discs: list, factor: float) -> np.ndarray:
    """(N,) bool: points farther than ``factor * r`` from every disc (x, y, r)."""
    if not discs or len(xy) == 0:
        return np.ones(len(xy), bool)
    d = np.asarray(discs)
    dist = np.hypot(xy[:, None, 0] - d[None, :, 0], xy[:, None, 1] - d[None, :, 1])
    return ~(dist < factor * d[None, :, 2]).any(axis=1)
