"""Small synthetic field scenes for the segmentation tests (independent of rocksight.simulation).

A gently undulating soil ground, half-buried rock blobs (noisy ellipsoids), grass
tufts and a tree trunk, sampled at a roughly uniform areal density, shaded by a
sun direction (Lambert + ambient) with colour noise and range noise.
"""

from __future__ import annotations

import numpy as np

from rocksight.cloud import ColoredCloud


def _shade(albedo, normals, sun, rng, ambient=0.35, noise=4.0):
    lam = np.clip(np.abs(normals @ sun), 0, 1)
    rgb = albedo * (ambient + (1 - ambient) * lam)[:, None] + rng.normal(0, noise, (len(normals), 3))
    return np.clip(rgb, 0, 255)


def field_scene(rng: np.random.Generator, *, size: float = 6.0, spacing: float = 0.012, n_rocks: int = 6,
                rock_albedo=(125, 120, 112), soil_albedo=(140, 100, 60), range_noise: float = 0.002,
                grass_tufts: int = 25, trunk: bool = True, sun=(0.3, 0.2, 0.93), rock_axes=(0.18, 0.45)):
    """A field scene: returns (ColoredCloud, label (N,) uint8 1 = rock, semantic (N,) str codes).

    semantic: 0 soil, 1 rock, 2 vegetation, 3 trunk.
    """
    sun = np.asarray(sun, float)
    sun /= np.linalg.norm(sun)
    area = size * size
    n_ground = int(area / spacing**2)
    xy = rng.uniform(-size / 2, size / 2, (n_ground, 2))

    def ground_z(p):
        return 0.05 * np.sin(0.8 * p[:, 0]) * np.cos(0.6 * p[:, 1])

    z = ground_z(xy)
    ground = np.column_stack([xy, z])
    # ground normal from the height field's gradient
    gx = 0.05 * 0.8 * np.cos(0.8 * xy[:, 0]) * np.cos(0.6 * xy[:, 1])
    gy = -0.05 * 0.6 * np.sin(0.8 * xy[:, 0]) * np.sin(0.6 * xy[:, 1])
    gn = np.column_stack([-gx, -gy, np.ones(n_ground)])
    gn /= np.linalg.norm(gn, axis=1, keepdims=True)

    rocks = []
    centers = []
    for _ in range(n_rocks):
        for _try in range(50):
            c = rng.uniform(-size / 2 + 0.6, size / 2 - 0.6, 2)
            if all(np.linalg.norm(c - o) > 1.1 for o in centers):
                break
        centers.append(c)
        axes = rng.uniform(rock_axes[0], rock_axes[1], 3)
        axes[2] *= rng.uniform(0.6, 1.0)
        rocks.append((c, axes, rng.uniform(0.2, 0.5)))  # centre, semi-axes, burial fraction

    def rock_radius(dirs, seedv):
        # lumpy radial multiplier
        return 1.0 + 0.12 * np.sin(3 * dirs[:, 0] + seedv) * np.cos(2 * dirs[:, 1] - seedv) + 0.06 * np.sin(5 * dirs[:, 2] + 2 * seedv)

    keep_ground = np.ones(n_ground, bool)
    rock_pts, rock_n = [], []
    for k, (c, axes, burial) in enumerate(rocks):
        zc = ground_z(c[None])[0] + axes[2] * (1 - 2 * burial)
        # remove ground under the rock footprint
        d = ((ground[:, 0] - c[0]) / axes[0]) ** 2 + ((ground[:, 1] - c[1]) / axes[1]) ** 2
        keep_ground &= d > 1.0
        surf = 4 * np.pi * (axes.prod() ** (2 / 3))
        m = int(surf / spacing**2)
        dirs = rng.normal(size=(m, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        rr = rock_radius(dirs, k * 1.7)
        p = np.array([c[0], c[1], zc]) + dirs * axes * rr[:, None]
        above = p[:, 2] > ground_z(p[:, :2]) + 0.003
        p = p[above]
        nrm = dirs[above] / axes
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        rock_pts.append(p)
        rock_n.append(nrm)
    ground, gn = ground[keep_ground], gn[keep_ground]
    rock_xyz = np.concatenate(rock_pts) if rock_pts else np.zeros((0, 3))
    rock_nrm = np.concatenate(rock_n) if rock_n else np.zeros((0, 3))

    # grass tufts: thin vertical blades -> scattered points in small volumes
    veg = []
    for _ in range(grass_tufts):
        c = rng.uniform(-size / 2, size / 2, 2)
        m = 600
        p = np.column_stack([c + rng.normal(0, 0.08, (m, 2)), rng.uniform(0, 0.25, m)])
        p[:, 2] += ground_z(p[:, :2])
        veg.append(p)
    veg = np.concatenate(veg) if veg else np.zeros((0, 3))
    veg_n = rng.normal(size=veg.shape)
    veg_n /= np.linalg.norm(veg_n, axis=1, keepdims=True) + 1e-12

    trunk_xyz = np.zeros((0, 3))
    trunk_n = np.zeros((0, 3))
    if trunk:
        c = np.array([size / 2 - 0.4, -size / 2 + 0.4])
        h = 1.5
        rad = 0.12
        m = int(2 * np.pi * rad * h / spacing**2)
        ang = rng.uniform(0, 2 * np.pi, m)
        zz = rng.uniform(0, h, m)
        trunk_n = np.column_stack([np.cos(ang), np.sin(ang), np.zeros(m)])
        trunk_xyz = np.column_stack([c[0] + rad * np.cos(ang), c[1] + rad * np.sin(ang), zz])

    xyz = np.concatenate([ground, rock_xyz, veg, trunk_xyz])
    nrm = np.concatenate([gn, rock_nrm, veg_n, trunk_n])
    sem = np.concatenate([np.zeros(len(ground), np.uint8), np.ones(len(rock_xyz), np.uint8),
                          np.full(len(veg), 2, np.uint8), np.full(len(trunk_xyz), 3, np.uint8)])
    albedo = np.zeros((len(xyz), 3))
    albedo[sem == 0] = soil_albedo
    albedo[sem == 1] = rock_albedo
    albedo[sem == 2] = (70, 130, 40)
    albedo[sem == 3] = (95, 70, 50)
    albedo *= rng.uniform(0.85, 1.15, (len(xyz), 1))  # texture
    rgb = _shade(albedo, nrm, sun, rng)
    # range noise along a view direction from a sensor above one corner
    sensor = np.array([-size / 2, -size / 2, 1.5])
    ray = xyz - sensor
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    xyz = xyz + ray * rng.normal(0, range_noise, (len(xyz), 1))
    order = rng.permutation(len(xyz))
    cloud = ColoredCloud(xyz[order], rgb[order].astype(np.uint8))
    return cloud, (sem[order] == 1).astype(np.uint8), sem[order]
