"""Held-out close-range views for `rocksight pose`, in the camera OPTICAL frame, with the true hand-eye.

Written without reading rocksight's simulator, segmenter or planner. Do not tune on it.

A view: one rock of 0.2-0.6 m (angular block, rounded cobble/boulder, or tabular slab, sunk 10-30 % into the
soil) on a soil heightfield strewn with pebbles (1-4 cm) and small stones (5-12 cm, not rock: under 0.15 m),
seen from 0.6-0.8 m (camera centre to the rock's surface on the optical axis) by a camera tilted down 35-65 deg.
The cloud is in the camera optical frame (x right, y down, z forward); ``T_base_cam`` is the true hand-eye: the
arm base level (base +z = up), its x axis horizontal towards the view, 0.3-0.5 m from the camera, below and
a little behind it.

Sensors:

- ``rgbd``: 480x360, 75 x 59 deg (an active-stereo RGB-D camera), depth noise sigma_z = z^2 * 0.08 px / (f B)
  with B = 50 mm, flying pixels on half the depth-edge pixels, holes at grazing incidence (cos < 0.15) and
  1 % dropouts; the colour image registered to depth with a 0.3-0.8 deg error;
- ``stereo``: 512x288, 90 x 59 deg, B = 120 mm, disparity noise 0.15 px correlated over 7x7 px (block
  matching), foreground fattening (the nearer depth bleeds 2-3 px over depth edges), holes where the image is
  too dark to match;
- ``lidar``: a sparse Livox-like rosette (0.5 s, ~12 k returns in a 70 deg circle) mounted 6 cm above the
  camera, range noise 3 mm; points put into the camera frame by the (known)
  extrinsic and coloured from the camera with a 0.5 deg calibration error; half the beams that straddle a
  depth edge (a ray 0.25 deg aside differs by > 3 cm) return an in-between range (mixed returns).

Colour: lithology albedo with grain/texture, sun (20-70 deg) with ray-cast shadows plus sky light, auto
exposure, white balance, gamma, noise. Truth: ``truth_along_ray`` casts the ray through a point against the
clean scene (camera frame), ``truth_normal`` is the area-weighted mean rock normal over the 1.5 cm footprint.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy import ndimage


def _holdout3():
    import importlib.util

    name = "holdout3_generator"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, Path(__file__).resolve().parent.parent / "holdout3" / "generator.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


_h3 = _holdout3()  # noise helpers and albedos only
LITHOLOGY, fbm, vnoise = _h3.LITHOLOGY, _h3.fbm, _h3.vnoise

SENSORS = ("rgbd", "stereo", "lidar")
SHAPES = ("angular", "rounded", "slab")
ROCK, SOIL, PEBBLE = 1, 0, 2


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _inv(T):
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def make_rock(shape, size, rng, seed):
    if shape == "rounded":
        s = trimesh.creation.icosphere(subdivisions=5)
        v = np.asarray(s.vertices).copy()
        v *= (1 + 0.12 * fbm(v, 0.9, seed, 3))[:, None]
        v *= np.array([1.0, rng.uniform(0.65, 0.95), rng.uniform(0.5, 0.8)]) * size / 2
        m = trimesh.Trimesh(v, s.faces, process=False)
    else:
        if shape == "slab":
            half = np.array([0.5, rng.uniform(0.35, 0.5), rng.uniform(0.1, 0.18)]) * size
            pts = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) * half
            pts += rng.normal(scale=0.03 * size, size=pts.shape)
        else:
            axes = np.array([0.5, rng.uniform(0.35, 0.5), rng.uniform(0.3, 0.45)]) * size
            pts = rng.normal(size=(int(rng.integers(10, 20)), 3))
            pts = pts / np.linalg.norm(pts, axis=1, keepdims=True) * axes
        hull = trimesh.convex.convex_hull(pts)
        v, f = trimesh.remesh.subdivide_to_size(hull.vertices, hull.faces, max_edge=0.004, max_iter=12)
        m = trimesh.Trimesh(v, f, process=True)
    v = np.asarray(m.vertices)
    v = v + m.vertex_normals * (0.0015 * fbm(v, 0.03, seed + 1, 2))[:, None]  # mm-scale surface roughness
    v = v @ (_rz(rng.uniform(0, 6.3)) @ _rx(rng.normal(scale=0.15))).T
    return trimesh.Trimesh(v, m.faces, process=False)


def soil_height(xy, seed):
    xy = np.atleast_2d(xy)
    return 0.03 * fbm(xy, 1.0, seed + 2, 3) + 0.004 * fbm(xy, 0.05, seed + 3, 2)


def make_soil(rng, seed, half=1.4, step=0.008):
    g = np.arange(-half, half + 1e-9, step)
    X, Y = np.meshgrid(g, g, indexing="ij")
    xy = np.column_stack([X.ravel(), Y.ravel()])
    z = soil_height(xy, seed)
    n = len(g)
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a = (i * n + j).ravel()
    f = np.vstack([np.column_stack([a, a + n, a + 1]), np.column_stack([a + 1, a + n, a + n + 1])])
    return trimesh.Trimesh(np.column_stack([xy, z]), f, process=False)


@dataclass(eq=False)
class View:
    xyz: np.ndarray  # (N,3) camera optical frame, m
    rgb: np.ndarray  # (N,3) uint8
    label: np.ndarray  # (N,) 1 rock
    T_base_cam: np.ndarray
    T_world_cam: np.ndarray
    scene_cam: trimesh.Trimesh  # clean scene in the camera frame
    face_class: np.ndarray
    rock_cam: trimesh.Trimesh
    info: dict

    def truth_along_ray(self, point):
        d = np.asarray(point, float)
        d = d / np.linalg.norm(d)
        loc, ir, it = self.scene_cam.ray.intersects_location([[0, 0, 0]], [d], multiple_hits=False)
        if len(ir) == 0:
            return np.full(3, np.nan), False
        return loc[0], bool(self.face_class[it[0]] == ROCK)

    def truth_normal(self, point, radius=0.015):
        c = self.rock_cam.triangles_center
        near = np.linalg.norm(c - point, axis=1) <= radius
        if not near.any():
            return np.full(3, np.nan)
        n = (self.rock_cam.face_normals[near] * self.rock_cam.area_faces[near, None]).sum(axis=0)
        return n / np.linalg.norm(n)


def generate(sensor: str, seed: int, shape: str | None = None) -> View:
    """One view for ``sensor`` (in SENSORS); rock shape, size, pose, light and hand-eye drawn from ``seed``."""
    rng = np.random.default_rng([seed, SENSORS.index(sensor), 91])
    shape = shape or SHAPES[int(rng.integers(len(SHAPES)))]
    size = float(rng.uniform(0.2, 0.6))
    rock = make_rock(shape, size, rng, seed)
    soil = make_soil(rng, seed)
    z_soil = float(soil_height([0.0, 0.0], seed)[0])
    lo, hi = rock.bounds
    sink = rng.uniform(0.1, 0.3) * (hi[2] - lo[2])
    rock.apply_translation([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, z_soil - lo[2] - sink])
    # pebbles and small stones (not rock) around it
    parts = [soil, rock]
    cls = [SOIL, ROCK]
    liths = list(LITHOLOGY)
    lith = liths[int(rng.integers(len(liths)))]
    n_peb = int(rng.integers(150, 300)) + int(rng.integers(10, 25))
    rad = rng.uniform(0.6 * size / 2 + 0.02, 1.0, n_peb)
    ang = rng.uniform(0, 2 * np.pi, n_peb)
    pxy = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    pz = soil_height(pxy, seed)
    icos = {k: trimesh.creation.icosphere(subdivisions=k) for k in (1, 2)}
    for k in range(n_peb):
        small = k >= 15 and rng.random() < 0.95
        s = rng.uniform(0.01, 0.04) if small else rng.uniform(0.05, 0.12)
        ico = icos[1 if small else 2]
        v = np.asarray(ico.vertices) * (1 + rng.uniform(-0.25, 0.25, (len(ico.vertices), 1))) * [s, s * 0.8, s * 0.55] / 2
        p = np.array([pxy[k, 0], pxy[k, 1], pz[k] - 0.3 * s * 0.55])
        parts.append(trimesh.Trimesh(v @ _rz(rng.uniform(0, 6.3)).T + p, ico.faces, process=False))
        cls.append(PEBBLE)
    face_class = np.concatenate([np.full(len(m.faces), c, np.uint8) for m, c in zip(parts, cls)])
    face_part = np.concatenate([np.full(len(m.faces), i) for i, m in enumerate(parts)])
    scene = trimesh.util.concatenate(parts)

    # camera: tilted down 35-65 deg, 0.6-0.8 m from the rock surface on its optical axis
    tilt = np.radians(rng.uniform(35, 65))
    az = rng.uniform(0, 2 * np.pi)
    dist = float(rng.uniform(0.6, 0.8))
    fwd = np.array([np.cos(tilt) * np.cos(az), np.cos(tilt) * np.sin(az), -np.sin(tilt)])
    aim = rock.bounds.mean(axis=0) + [0, 0, 0.2 * (hi[2] - lo[2])] + rng.normal(scale=0.03, size=3) * [1, 1, 0]
    hit, _, _ = rock.ray.intersects_location([aim - 2 * fwd], [fwd], multiple_hits=False)
    surf = hit[0] if len(hit) else aim
    cam = surf - dist * fwd
    x = np.cross(fwd, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(fwd, x)
    T_wc = np.eye(4)
    T_wc[:3, :3] = np.column_stack([x, y, fwd])
    T_wc[:3, 3] = cam
    # arm base: level, x horizontal towards the view, below and a little behind the camera
    h = np.array([fwd[0], fwd[1], 0.0])
    h /= np.linalg.norm(h)
    down, back = rng.uniform(0.25, 0.4), rng.uniform(0.05, 0.25)
    T_wb = np.eye(4)
    T_wb[:3, :3] = np.column_stack([h, np.cross([0, 0, 1.0], h), [0, 0, 1.0]])
    T_wb[:3, 3] = cam - back * h - [0, 0, down]
    T_bc = _inv(T_wb) @ T_wc
    T_cw = _inv(T_wc)
    scene_c = scene.copy()
    scene_c.apply_transform(T_cw)
    rock_c = rock.copy()
    rock_c.apply_transform(T_cw)

    # sensor rays (camera frame, or LiDAR frame 6 cm above)
    if sensor == "rgbd":
        W, H, hfov = 480, 360, 75.0
    elif sensor == "stereo":
        W, H, hfov = 512, 288, 90.0
    if sensor in ("rgbd", "stereo"):
        f = W / 2 / np.tan(np.radians(hfov) / 2)
        u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
        d = np.stack([(u - W / 2) / f, (v - H / 2) / f, np.ones_like(u)], -1).reshape(-1, 3)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        origin = np.zeros(3)
    else:
        n = 12000
        t = np.sort(rng.uniform(0, 1, n))
        rho = np.radians(35) * np.sin(2 * np.pi * 135 * t + rng.uniform(0, 6.3))
        th = 2 * np.pi * 8.7 * t + (np.arange(n) % 6) * np.pi / 3
        d = np.column_stack([np.sin(rho) * np.cos(th), np.sin(rho) * np.sin(th), np.cos(rho)])
        origin = np.array([0.0, -0.06, 0.0])
    loc, ir, it = scene_c.ray.intersects_location(np.broadcast_to(origin, d.shape), d, multiple_hits=False)
    r = np.full(len(d), np.nan)
    r[ir] = np.linalg.norm(loc - origin, axis=1)
    face = np.full(len(d), -1)
    face[ir] = it
    nrm = np.zeros_like(d)
    nrm[ir] = scene_c.face_normals[it]
    cosi = np.abs(np.einsum("ij,ij->i", nrm, d))
    valid = np.isfinite(r) & (cosi > 0.15)
    lab = np.where(face >= 0, face_class[np.maximum(face, 0)], 255)

    # colour of every valid sample: albedo x (sun with shadows + sky), seen through a slightly wrong extrinsic
    err = np.radians(rng.uniform(0.3, 0.8) if sensor != "lidar" else 0.5)
    ax = rng.normal(size=3)
    ax /= np.linalg.norm(ax)
    Rerr = trimesh.transformations.rotation_matrix(err, ax)[:3, :3]
    pts = origin + d * np.nan_to_num(r)[:, None]
    cd = pts @ Rerr.T
    cd /= np.maximum(np.linalg.norm(cd, axis=1, keepdims=True), 1e-9)
    idx = np.flatnonzero(valid)
    cl, cir, cit = scene_c.ray.intersects_location(np.zeros((len(idx), 3)), cd[idx], multiple_hits=False)
    sun_el, sun_az = np.radians(rng.uniform(20, 70)), rng.uniform(0, 2 * np.pi)
    s_w = np.array([np.cos(sun_el) * np.cos(sun_az), np.cos(sun_el) * np.sin(sun_az), np.sin(sun_el)])
    s_c = T_cw[:3, :3] @ s_w
    up_c = T_cw[:3, :3] @ np.array([0, 0, 1.0])
    cn = scene_c.face_normals[cit]
    cn = np.where((np.einsum("ij,ij->i", cn, cd[idx][cir]) > 0)[:, None], -cn, cn)
    ns = cn @ s_c
    lit = np.clip(ns, 0, None)
    sh = np.flatnonzero(ns > 0)
    _, sir, _ = scene_c.ray.intersects_location(cl[sh] + cn[sh] * 0.002, np.broadcast_to(s_c, (len(sh), 3)),
                                                multiple_hits=False)
    lit[sh[sir]] = 0
    pw = cl @ T_wc[:3, :3].T + T_wc[:3, 3]
    fc = face_class[cit]
    soil_col = np.array([0.22, 0.15, 0.09]) * rng.uniform(0.7, 1.4)
    rock_col = LITHOLOGY[lith] * rng.uniform(0.85, 1.2)
    fine = vnoise(pw, 0.004, seed + 5)
    alb = np.where((fc == ROCK)[:, None], rock_col * (0.75 + 0.5 * vnoise(pw, 0.05, seed + 6))[:, None],
                   soil_col * (0.8 + 0.4 * vnoise(pw, 0.2, seed + 7))[:, None])
    peb = fc == PEBBLE
    pcol = LITHOLOGY[liths[int(rng.integers(len(liths)))]]
    alb[peb] = (0.5 * rock_col + 0.5 * pcol) * (0.6 + 0.8 * (face_part[cit][peb] % 13)[:, None] / 13)
    alb = alb * (0.8 + 0.4 * fine)[:, None]
    rad = alb * (3.0 * lit[:, None] * [1.0, 0.95, 0.88] + 0.7 * (0.6 + 0.4 * (cn @ up_c))[:, None] * [0.8, 0.88, 1.0])
    colour = np.zeros((len(d), 3))
    colour[idx[cir]] = rad
    lum = colour[idx] @ [0.3, 0.59, 0.11]
    expo = 0.2 / np.exp(np.mean(np.log(lum + 1e-3))) * np.exp(rng.normal(scale=0.2))
    wb = np.exp(rng.normal(scale=0.05, size=3))
    rgb = np.clip((np.clip(colour * expo * wb, 0, None) ** (1 / 2.2)) * 255 + rng.normal(scale=2.5, size=colour.shape), 0, 255)

    # depth noise and sensor artefacts
    if sensor == "lidar":
        meas = r + rng.normal(size=len(r)) * 0.003
        # mixed returns: the beam (0.25 deg footprint) straddles a depth edge and returns an in-between range;
        # the other edge is what a ray 0.25 deg aside hits
        side = np.cross(d, rng.normal(size=(len(d), 3)))
        side /= np.linalg.norm(side, axis=1, keepdims=True)
        d2 = d + side * np.radians(0.25)
        d2 /= np.linalg.norm(d2, axis=1, keepdims=True)
        l2, i2, _ = scene_c.ray.intersects_location(np.broadcast_to(origin, d2.shape), d2, multiple_hits=False)
        r2 = np.full(len(d), np.inf)
        r2[i2] = np.linalg.norm(l2 - origin, axis=1)
        mix = valid & (np.abs(r2 - np.nan_to_num(r)) > 0.03) & np.isfinite(r2) & (rng.random(len(r)) < 0.5)
        tt = rng.uniform(0.2, 0.8, len(r))
        meas = np.where(mix, r * tt + np.where(np.isfinite(r2), r2, 0) * (1 - tt), meas)
        valid &= np.isfinite(meas) & (meas > 0.1)
        xyz = origin + d * meas[:, None]
        keep = valid
        label = lab
    else:
        z = (np.nan_to_num(r) * d[:, 2]).reshape(H, W)
        vmask = valid.reshape(H, W)
        if sensor == "rgbd":
            B, sub = 0.05, 0.08
            disp_noise = rng.normal(size=(H, W)) * sub
        else:
            B, sub = 0.12, 0.15
            wn = ndimage.uniform_filter(rng.normal(size=(H, W)), size=7) * 7.0
            disp_noise = wn * sub
        disp = np.where(vmask, f * B / np.maximum(z, 1e-6), 0.0)
        zz = np.where(vmask, f * B / np.maximum(disp + disp_noise, 1e-6), np.nan)
        labi = lab.reshape(H, W).astype(np.int64)
        zinf = np.where(vmask, z, np.inf)
        zmin = ndimage.minimum_filter(zinf, size=3)
        zmax = ndimage.maximum_filter(np.where(vmask, z, -np.inf), size=3)
        edge = vmask & (zmax - zmin > 0.02)
        if sensor == "stereo":
            fat = ndimage.minimum_filter(zinf, size=5)
            bleed = vmask & (z - fat > 0.02)
            src_rock = ndimage.minimum_filter(np.where(vmask & (labi == ROCK), z, np.inf), size=5) <= fat + 1e-9
            zz = np.where(bleed, fat * (1 + disp_noise / np.maximum(disp, 1e-6)), zz)
            labi = np.where(bleed, np.where(src_rock, ROCK, labi), labi)
            dark = (rgb.reshape(H, W, 3).mean(axis=2) < 6) & vmask
            vmask = vmask & ~dark
            edge &= ~bleed
        fly = edge & (rng.random((H, W)) < 0.5)
        tt = rng.uniform(0.1, 0.9, (H, W))
        zz = np.where(fly, np.nan_to_num(zmin) + tt * (np.nan_to_num(np.where(np.isfinite(zmax), zmax, z)) - np.nan_to_num(zmin)), zz)
        vmask &= rng.random((H, W)) > 0.01
        zz = zz.ravel()
        xyz = d / d[:, 2:3] * zz[:, None]
        keep = vmask.ravel() & np.isfinite(zz)
        label = labi.ravel()
    keep &= label != 255
    info = dict(sensor=sensor, seed=seed, shape=shape, size=size, lithology=lith, distance=dist,
                tilt_deg=float(np.degrees(tilt)), sun_elevation_deg=float(np.degrees(sun_el)),
                base_offset=dict(down=float(down), back=float(back)),
                rock_share_of_points=float(np.mean(label[keep] == ROCK)))
    return View(xyz[keep], rgb[keep].astype(np.uint8), (label[keep] == ROCK).astype(np.uint8), T_bc, T_wc, scene_c,
                face_class, rock_c, info)


def save(view: View, out: Path) -> None:
    import json

    from plyfile import PlyData, PlyElement

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    v = np.empty(len(view.xyz), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("red", "u1"), ("green", "u1"),
                                       ("blue", "u1")])
    v["x"], v["y"], v["z"] = view.xyz.T
    v["red"], v["green"], v["blue"] = view.rgb.T
    tmp = out / "cloud.ply.tmp"
    PlyData([PlyElement.describe(v, "vertex")]).write(str(tmp))
    tmp.replace(out / "cloud.ply")
    np.savetxt(out / "T_base_cam.txt", view.T_base_cam, fmt="%.9f")
    np.save(out / "labels.npy", view.label)
    (out / "view.json").write_text(json.dumps(view.info, indent=1))
