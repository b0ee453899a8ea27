"""Point colours as the robot's camera records them.

radiance = albedo x (sun x cos(incidence) x sun visibility + sky x sky visibility + bounce)

- albedo: mesh vertex albedo interpolated at the hit, times per-point grain;
- sun visibility: a shadow ray from the point towards a direction drawn in
  the solar disc (soft edges), so rocks, trunks and clumped crowns cast
  sharp, dappled shadows;
- sky visibility: a few cosine-weighted rays per point, smoothed over
  neighbouring points (crevices and ground under crowns get less sky);
- camera: per viewpoint auto exposure (from what that viewpoint sees) with
  an EV jitter and bias, white-balance gains, sRGB-like tone curve, read and
  shot noise, clipping to uint8 (saturates under strong sun).

Every point takes the exposure and white balance of the viewpoint that saw it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rocksight.simulation.materials import SPECKLE, TWO_SIDED
from rocksight.simulation.raycast import RayCaster
from rocksight.simulation.scenes import FieldScene

__all__ = ["Lighting", "Shading", "ShadowMap", "bake_sky_visibility", "draw_lighting", "shade_points", "sky_radiance",
           "sun_direction", "surface_radiance", "vertex_normals"]

SUN_ANGULAR_RADIUS = np.deg2rad(0.27)


def sun_direction(elevation: float, azimuth: float) -> np.ndarray:
    """Unit vector towards the sun (radians; azimuth from +x towards +y)."""
    ce = np.cos(elevation)
    return np.array([ce * np.cos(azimuth), ce * np.sin(azimuth), np.sin(elevation)])


@dataclass(frozen=True)
class Lighting:
    """Drawn light and camera parameters of one scene.

    sun_irradiance, sky_irradiance are relative (clear midday sun ~1.0);
    colours are linear RGB multipliers; exposure is per viewpoint (linear
    gain after auto exposure), white_balance (K, 3) per-viewpoint gains.
    """

    sun_elevation: float  # rad
    sun_azimuth: float  # rad
    sun_irradiance: float
    sky_irradiance: float
    sun_color: tuple[float, float, float]
    sky_color: tuple[float, float, float]
    overcast: float
    exposure_ev: tuple[float, ...]  # per viewpoint EV offset from auto exposure (bias + jitter)
    white_balance: tuple[tuple[float, float, float], ...]
    sensor_noise: float

    @property
    def sun(self) -> np.ndarray:
        return sun_direction(self.sun_elevation, self.sun_azimuth)

    def to_dict(self) -> dict:
        return {
            "sun_elevation_deg": float(np.rad2deg(self.sun_elevation)),
            "sun_azimuth_deg": float(np.rad2deg(self.sun_azimuth)),
            "sun_direction": self.sun.tolist(),
            "sun_irradiance": self.sun_irradiance,
            "sky_irradiance": self.sky_irradiance,
            "sun_color": list(self.sun_color),
            "sky_color": list(self.sky_color),
            "overcast": self.overcast,
        }


def draw_lighting(rng: np.random.Generator, spec, n_views: int) -> Lighting:
    """Sun, sky and per-viewpoint camera settings for a scene."""
    from rocksight.simulation import _random as rnd

    elevation = np.deg2rad(rnd.uniform(rng, spec.sun_elevation_deg))
    azimuth = np.deg2rad(rnd.uniform(rng, spec.sun_azimuth_deg))
    overcast = float(rnd.uniform(rng, spec.overcast))
    # a low sun is redder and weaker (longer air path); the sky is bluish
    warm = np.exp(-3.0 * max(np.sin(elevation), 0.05))
    sun_color = np.array([1.0, 1.0 - 0.25 * warm, 1.0 - 0.55 * warm])
    sun_color /= sun_color.mean()
    sun = (1.0 - overcast) * (0.55 + 0.45 * np.sin(elevation) ** 0.5)
    sky = 0.18 + 0.55 * overcast
    sky_color = (1 - overcast) * np.array([0.85, 0.97, 1.18]) + overcast * np.array([0.97, 1.0, 1.03])
    sky_color /= sky_color.mean()
    bias = rnd.uniform(rng, spec.exposure_bias_ev)
    ev = bias + rng.normal(0.0, spec.exposure_spread_ev, size=n_views)
    cast = rng.normal(0.0, 0.04, size=3)  # the camera's auto white balance is off by a scene-wide cast
    wb = np.exp(cast + rng.normal(0.0, spec.white_balance_spread, size=(n_views, 3)))
    wb /= np.exp(np.log(wb).mean(axis=1, keepdims=True))
    return Lighting(float(elevation), float(azimuth), float(sun), float(sky), tuple(sun_color.tolist()),
                    tuple(sky_color.tolist()), overcast, tuple(ev.tolist()), tuple(map(tuple, wb.tolist())),
                    float(spec.sensor_noise))


@dataclass(frozen=True, eq=False)
class Shading:
    """Colours and the intermediate terms (kept for tests and figures).

    rgb : (N, 3) uint8; albedo : (N, 3) linear; sun_visible : (N,) float (0..1,
    includes the cosine); in_shadow : (N,) bool (cast shadow, facing the sun);
    sky_visible : (N,) float; radiance : (N, 3) linear; exposure : (K,) linear
    gain per viewpoint (auto exposure x EV).
    """

    rgb: np.ndarray
    albedo: np.ndarray
    cos_sun: np.ndarray
    in_shadow: np.ndarray
    sky_visible: np.ndarray
    radiance: np.ndarray
    exposure: np.ndarray


def _voxel_mean(points: np.ndarray, values: np.ndarray, cell: float) -> np.ndarray:
    """Each value replaced by the mean over its ``cell``-sized voxel, averaged over two
    voxel grids offset by half a cell (softens the cell borders)."""
    out = np.zeros_like(values)
    for shift in (0.0, 0.5):
        idx = np.floor(points / cell + shift).astype(np.int64)
        idx -= idx.min(axis=0)
        span = idx.max(axis=0) + 1
        key = (idx[:, 0] * span[1] + idx[:, 1]) * span[2] + idx[:, 2]
        _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
        out += np.bincount(inverse, weights=values)[inverse] / counts[inverse]
    return out / 2


def _orthonormal_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ref = np.where(np.abs(n[:, 2:3]) < 0.9, np.array([[0, 0, 1.0]]), np.array([[1.0, 0, 0]]))
    a = np.cross(n, ref)
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    return a, np.cross(n, a)


def shade_points(
    rng: np.random.Generator,
    scene: FieldScene,
    caster: RayCaster,
    points: np.ndarray,
    face: np.ndarray,
    uv: np.ndarray,
    direction: np.ndarray,
    view: np.ndarray,
    lighting: Lighting,
    *,
    sky_rays: int = 3,
    sky_smoothing: float = 0.08,
) -> Shading:
    """Colour surface points as the camera of the viewpoint that saw each one.

    Parameters
    ----------
    points : (N, 3) float64, metres, true surface points (on the mesh)
    face : (N,) int, face hit; uv : (N, 2) barycentric coordinates
    direction : (N, 3) unit view rays (sensor -> point)
    view : (N,) int, viewpoint index (selects exposure and white balance)
    sky_rays : rays per point for sky visibility (0: fully open sky)
    sky_smoothing : metres, cell size over which sky visibility is averaged (0: none)
    """
    n = len(points)
    # albedo at the hit, plus per-point grain
    tri = scene.faces[face]
    w = np.column_stack([1.0 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]])
    albedo = np.einsum("nk,nkc->nc", w, scene.vertex_albedo[tri].astype(np.float64))
    material = scene.face_material[face]
    grain = SPECKLE[material]
    albedo *= np.exp(grain[:, None] * rng.normal(size=(n, 1)) + 0.25 * grain[:, None] * rng.normal(size=(n, 3)))

    # normals facing the viewer for thin two-sided parts
    normal = scene.face_normals[face].copy()
    facing = np.einsum("nc,nc->n", normal, direction)
    flip = (facing > 0) & TWO_SIDED[material]
    normal[flip] *= -1.0
    two_sided = TWO_SIDED[material]

    # direct sun: cosine and a shadow ray to a point of the solar disc
    sun = lighting.sun
    cos_sun = np.einsum("nc,c->n", normal, sun)
    translucent = np.where(two_sided & (cos_sun < 0), -0.35 * cos_sun, 0.0)
    cos_eff = np.where(cos_sun > 0, cos_sun, translucent)
    lit_candidate = cos_eff > 0
    sun_vis = np.zeros(n)
    in_shadow = np.zeros(n, bool)
    if lighting.sun_irradiance > 0 and lit_candidate.any():
        idx = np.flatnonzero(lit_candidate)
        a, b = _orthonormal_basis(np.broadcast_to(sun, (len(idx), 3)).copy())
        rr = SUN_ANGULAR_RADIUS * np.sqrt(rng.uniform(size=len(idx)))
        th = rng.uniform(0, 2 * np.pi, len(idx))
        d = sun + (rr * np.cos(th))[:, None] * a + (rr * np.sin(th))[:, None] * b
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        side = np.sign(cos_sun[idx])[:, None]
        origin = points[idx] + normal[idx] * side * 2e-3 + d * 1e-3
        blocked = caster.occluded(origin, d, max_distance=100.0)
        sun_vis[idx] = np.where(blocked, 0.0, cos_eff[idx])
        in_shadow[idx] = blocked & (cos_sun[idx] > 0)

    # sky: cosine-weighted hemisphere rays about the normal, smoothed over neighbours
    if sky_rays > 0:
        sky_vis = np.zeros(n)
        a, b = _orthonormal_basis(normal)
        for _ in range(sky_rays):
            r = np.sqrt(rng.uniform(size=n))
            th = rng.uniform(0, 2 * np.pi, n)
            d = (r * np.cos(th))[:, None] * a + (r * np.sin(th))[:, None] * b + np.sqrt(1 - r**2)[:, None] * normal
            up = d[:, 2] > 0.02
            origin = points + normal * 2e-3
            open_sky = ~caster.occluded(origin, d, max_distance=30.0) & up
            # downward rays see the ground: a dim bounce rather than sky
            sky_vis += np.where(open_sky, 1.0, np.where(up, 0.0, 0.3))
        sky_vis /= sky_rays
        if sky_smoothing > 0:
            sky_vis = _voxel_mean(points, sky_vis, sky_smoothing)
    else:
        sky_vis = np.ones(n)
    sky_vis = np.clip(sky_vis * (0.55 + 0.45 * np.clip(normal[:, 2], 0, 1)), 0.0, 1.0)  # horizon is dimmer

    sun_rgb = np.asarray(lighting.sun_color) * lighting.sun_irradiance
    sky_rgb = np.asarray(lighting.sky_color) * lighting.sky_irradiance
    bounce = 0.04 * (lighting.sun_irradiance * np.sin(lighting.sun_elevation) + lighting.sky_irradiance)
    irradiance = sun_vis[:, None] * sun_rgb + sky_vis[:, None] * sky_rgb + bounce
    radiance = albedo * irradiance

    # camera per viewpoint: auto exposure on what it sees, EV offset, white balance
    k = len(lighting.exposure_ev)
    exposure = np.ones(k)
    rgb = np.empty((n, 3))
    for v in range(k):
        sel = view == v
        if not sel.any():
            exposure[v] = 2.0 ** lighting.exposure_ev[v] / 0.25
            continue
        luminance = np.einsum("nc,c->n", radiance[sel], np.array([0.2126, 0.7152, 0.0722]))
        key = 0.16 / max(float(np.median(luminance)), 1e-6)  # median maps to ~0.16 linear (~110 DN)
        exposure[v] = key * 2.0 ** lighting.exposure_ev[v]
        rgb[sel] = radiance[sel] * exposure[v] * np.asarray(lighting.white_balance[v])
    signal = 255.0 * np.clip(rgb, 0.0, None) ** (1 / 2.2)
    if lighting.sensor_noise > 0:
        sigma = lighting.sensor_noise * np.sqrt(1.5**2 + 0.06 * signal)
        signal = signal + sigma * rng.normal(size=signal.shape)
    rgb8 = np.clip(np.rint(signal), 0, 255).astype(np.uint8)
    return Shading(rgb8, albedo, cos_sun, in_shadow, sky_vis, radiance, exposure)


# --------------------------------------------------------------------------- view-consistent shading (camera images)


class ShadowMap:
    """Sun visibility of any world point from one orthographic depth map along the sun.

    The map holds, per texel of a plane perpendicular to the sun, how far
    towards the sun the first surface lies (one ray cast per texel, once per
    scene: the sun does not move during a sequence). A point is in cast
    shadow when a surface lies between it and the sun by more than a
    slope-scaled bias; four-texel percentage-closer filtering softens the
    edge over one texel (~the penumbra of a 0.5 deg sun behind a 1-2 m
    occluder). What would fool it: occluders thinner than a texel (single
    grass blades) cast no or patchy shadow.

    Parameters
    ----------
    caster : RayCaster of the scene
    vertices : (V, 3) float64, metres: the scene's extent
    sun : (3,) unit vector towards the sun
    texel : metres
    """

    def __init__(self, caster: RayCaster, vertices: np.ndarray, sun: np.ndarray, texel: float = 0.02) -> None:
        self.sun = np.asarray(sun, dtype=np.float64) / np.linalg.norm(sun)
        a, b = _orthonormal_basis(self.sun[None, :])
        self.a, self.b = a[0], b[0]
        pa, pb, ps = vertices @ self.a, vertices @ self.b, vertices @ self.sun
        self.texel = float(texel)
        self.origin = np.array([pa.min(), pb.min()]) - texel
        self.top = float(ps.max()) + 1.0
        na = int(np.ceil((pa.max() - self.origin[0]) / texel)) + 2
        nb = int(np.ceil((pb.max() - self.origin[1]) / texel)) + 2
        ga, gb = np.meshgrid(self.origin[0] + texel * np.arange(na), self.origin[1] + texel * np.arange(nb),
                             indexing="ij")
        o = ga.reshape(-1, 1) * self.a + gb.reshape(-1, 1) * self.b + self.top * self.sun
        hits = caster.first_hits(o, np.broadcast_to(-self.sun, o.shape), max_distance=1e4)
        # height of the first surface along the sun; -inf where nothing lies below the texel
        self.depth = np.where(hits.hit, self.top - hits.distance, -np.inf).reshape(na, nb).astype(np.float32)

    def visibility(self, points: np.ndarray, normal: np.ndarray) -> np.ndarray:
        """(N,) float in [0, 1]: share of the sun reaching ``points`` ((N, 3) metres, unit ``normal``)."""
        # einsum, not BLAS: (N, 3) x (3,) products stall on busy cores with threaded BLAS
        dt = points.dtype if points.dtype in (np.float32, np.float64) else np.dtype(np.float64)
        a, b, sun = self.a.astype(dt), self.b.astype(dt), self.sun.astype(dt)
        fa = (np.einsum("nc,c->n", points, a) - dt.type(self.origin[0])) / dt.type(self.texel)
        fb = (np.einsum("nc,c->n", points, b) - dt.type(self.origin[1])) / dt.type(self.texel)
        s = np.einsum("nc,c->n", points, sun)
        cos = np.abs(np.einsum("nc,c->n", normal.astype(dt), sun))
        bias = 0.012 + 1.5 * self.texel * np.sqrt(np.maximum(1 - cos**2, 0)) / np.maximum(cos, 0.15)
        i0 = np.clip(np.floor(fa).astype(np.int64), 0, self.depth.shape[0] - 2)
        j0 = np.clip(np.floor(fb).astype(np.int64), 0, self.depth.shape[1] - 2)
        ta, tb = np.clip(fa - i0, 0, 1), np.clip(fb - j0, 0, 1)
        vis = np.zeros(len(points), dtype=dt)
        for di, dj, wgt in ((0, 0, (1 - ta) * (1 - tb)), (1, 0, ta * (1 - tb)), (0, 1, (1 - ta) * tb), (1, 1, ta * tb)):
            vis += wgt * (self.depth[i0 + di, j0 + dj] <= s + bias)
        return vis


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) unit area-weighted vertex normals."""
    tri = vertices[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    vn = np.zeros_like(vertices, dtype=np.float64)
    for k in range(3):
        for c in range(3):
            vn[:, c] += np.bincount(faces[:, k], weights=fn[:, c], minlength=len(vertices))
    norm = np.linalg.norm(vn, axis=1, keepdims=True)
    vn[norm[:, 0] < 1e-12] = (0.0, 0.0, 1.0)  # unused or degenerate vertices: up
    return vn / np.maximum(norm, 1e-12) * (norm >= 1e-12) + vn * (norm < 1e-12)


def bake_sky_visibility(rng: np.random.Generator, scene: FieldScene, caster: RayCaster, rays: int = 6,
                        chunk: int = 400_000) -> np.ndarray:
    """(V,) float32: share of cosine-weighted sky rays from each vertex that escape (0..1).

    Baked once per scene so every image sees the same ambient occlusion;
    thin two-sided parts (blades, leaves) use their upward normal. Rays
    pointing below the horizon count as a dim ground bounce (0.3), as in
    :func:`shade_points`.
    """
    n = vertex_normals(scene.vertices, scene.faces)
    two_sided = np.zeros(len(scene.vertices), bool)
    two_sided[scene.faces[TWO_SIDED[scene.face_material]].ravel()] = True
    n[two_sided & (n[:, 2] < 0)] *= -1.0
    if rays <= 0:
        return np.ones(len(n), np.float32)
    out = np.zeros(len(n))
    for start in range(0, len(n), chunk):
        sl = slice(start, start + chunk)
        nn = n[sl]
        a, b = _orthonormal_basis(nn)
        origin = scene.vertices[sl] + nn * 3e-3
        for _ in range(rays):
            r = np.sqrt(rng.uniform(size=len(nn)))
            th = rng.uniform(0, 2 * np.pi, len(nn))
            d = (r * np.cos(th))[:, None] * a + (r * np.sin(th))[:, None] * b + np.sqrt(1 - r**2)[:, None] * nn
            up = d[:, 2] > 0.02
            open_sky = ~caster.occluded(origin, d, max_distance=30.0) & up
            out[sl] += np.where(open_sky, 1.0, np.where(up, 0.0, 0.3))
    return (out / rays).astype(np.float32)


def surface_radiance(scene: FieldScene, lighting: Lighting, points: np.ndarray, face: np.ndarray, uv: np.ndarray,
                     view_dir: np.ndarray, sun_visibility: np.ndarray, sky_visibility: np.ndarray,
                     grain: np.ndarray, sun_scale: float | np.ndarray = 1.0) -> np.ndarray:
    """(N, 3) linear radiance of surface points, the same from every view (no random draws).

    The model of :func:`shade_points`: albedo x (sun x cos x visibility +
    sky x sky visibility + bounce), with two-sided parts lit through
    (translucent) when the sun is behind them.

    Parameters
    ----------
    points : (N, 3) metres; face : (N,) int; uv : (N, 2) barycentric
    view_dir : (N, 3) unit rays camera -> point (flips two-sided normals to face the viewer)
    sun_visibility : (N,) 0..1 share of the sun's disc visible (cast shadow), without the cosine
    sky_visibility : (N,) 0..1
    grain : (N,) unit-std texture field value at the points (scaled by the material's speckle)
    sun_scale : 0..1 multiplier of the sun (passing clouds)
    """
    # float32 and few temporaries: this runs on every pixel of every frame
    tri = scene.faces[face]
    u, v = uv[:, 0].astype(np.float32), uv[:, 1].astype(np.float32)
    va = scene.vertex_albedo
    albedo = va[tri[:, 0]] * (1 - u - v)[:, None] + va[tri[:, 1]] * u[:, None] + va[tri[:, 2]] * v[:, None]
    material = scene.face_material[face]
    albedo *= np.exp(SPECKLE[material].astype(np.float32) * grain.astype(np.float32))[:, None]
    normal = scene.face_normals[face]
    two_sided = TWO_SIDED[material]
    facing = np.einsum("nc,nc->n", normal, view_dir)
    cos_sun = np.einsum("nc,c->n", normal, lighting.sun)
    cos_sun = np.where((facing > 0) & two_sided, -cos_sun, cos_sun)  # thin parts face the viewer
    nz = np.where((facing > 0) & two_sided, -normal[:, 2], normal[:, 2])
    cos_eff = np.where(cos_sun > 0, cos_sun, np.where(two_sided, -0.35 * cos_sun, 0.0))
    sky = np.clip(sky_visibility * (0.55 + 0.45 * np.clip(nz, 0, 1)), 0.0, 1.0)
    sun_rgb = np.asarray(lighting.sun_color, dtype=np.float32) * lighting.sun_irradiance
    sky_rgb = np.asarray(lighting.sky_color, dtype=np.float32) * lighting.sky_irradiance
    bounce = 0.04 * (lighting.sun_irradiance * np.sin(lighting.sun_elevation) + lighting.sky_irradiance)
    sun_term = (np.asarray(sun_scale) * cos_eff * sun_visibility).astype(np.float32)
    return albedo * (sun_term[:, None] * sun_rgb + sky.astype(np.float32)[:, None] * sky_rgb + np.float32(bounce))


def sky_radiance(lighting: Lighting, directions: np.ndarray, sun_scale: float = 1.0) -> np.ndarray:
    """(N, 3) linear radiance of the sky along unit ``directions``: brighter towards the
    horizon and around the sun."""
    up = np.clip(directions[:, 2], 0.0, 1.0)
    glow = np.exp(-np.arccos(np.clip(np.einsum("nc,c->n", directions, lighting.sun), -1, 1)) / 0.25) * lighting.sun_irradiance * sun_scale
    level = lighting.sky_irradiance * 3.0 * (0.55 + 0.45 * (1 - up) ** 2) + 0.8 * glow
    return level[:, None] * np.asarray(lighting.sky_color)
