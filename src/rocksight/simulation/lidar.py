"""LiDAR viewpoints, scan patterns and ray-cast returns.

Patterns (sensor frame: x forward, y left, z up):

- ``rosette``: Livox-Avia-like non-repetitive scanning. Two Risley prisms
  turning at incommensurate rates trace a rose curve that fills a 70.4° x
  77.2° field of view more densely the longer it integrates; denser near
  the centre, as on the real sensor.
- ``spinning``: a 32-beam rotating LiDAR, 360° x [-25°, +15°].

Returns are first hits (occlusion), with Gaussian range noise along the ray,
a minimum and a maximum range; density falls with range because the
sampling is angular.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rocksight.simulation import _random as rnd
from rocksight.simulation.raycast import RayCaster
from rocksight.simulation.spec import SceneSpec

__all__ = ["LidarReturns", "Viewpoint", "plan_viewpoints", "scan", "scan_directions"]

AVIA_FOV_DEG = (70.4, 77.2)  # horizontal, vertical
SPINNING_ELEVATION_DEG = (-25.0, 15.0)
SPINNING_BEAMS = 32


@dataclass(frozen=True)
class Viewpoint:
    """A LiDAR pose: position (metres, world) and heading (radians)."""

    position: tuple[float, float, float]
    yaw: float  # rad, about +z, 0 looks along +x
    pitch: float  # rad, negative looks down

    @property
    def R_world_lidar(self) -> np.ndarray:
        """(3, 3) rotation mapping sensor-frame directions into the world frame."""
        cy, sy = np.cos(self.yaw), np.sin(self.yaw)
        cp, sp = np.cos(self.pitch), np.sin(self.pitch)
        rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        # pitch about the sensor's y axis; negative pitch tips the x axis down
        ry = np.array([[cp, 0.0, -sp], [0.0, 1.0, 0.0], [sp, 0.0, cp]])
        return rz @ ry

    def to_dict(self) -> dict:
        return {"position": list(self.position), "yaw_deg": float(np.rad2deg(self.yaw)),
                "pitch_deg": float(np.rad2deg(self.pitch))}


def plan_viewpoints_xy(rng: np.random.Generator, spec: SceneSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Robot stand points and headings before the terrain exists.

    Returns
    -------
    xy : (K, 2) metres
    yaw : (K,) rad
    pitch : (K,) rad
    """
    k = rnd.integers(rng, spec.n_viewpoints)
    dist = rnd.uniform(rng, spec.view_distance, size=k)
    if spec.view_layout == "around":
        start = rng.uniform(0, 2 * np.pi)
        angles = start + 2 * np.pi * np.arange(k) / k + rng.normal(0, 0.25, k)
        xy = np.column_stack([np.cos(angles), np.sin(angles)]) * dist[:, None]
    else:  # "along": a walk along one side of the area
        side = rng.uniform(0, 2 * np.pi)
        normal = np.array([np.cos(side), np.sin(side)])
        tangent = np.array([-normal[1], normal[0]])
        half = 0.35 * min(spec.extent)
        t = np.linspace(-half, half, k) + rng.normal(0, 0.2, k)
        xy = -normal * dist[:, None] + tangent * t[:, None]
    # aim at a point near the centre, plus heading jitter and a systematic oblique offset
    target = rng.normal(0, 0.06 * min(spec.extent), size=(k, 2))
    to_target = target - xy
    yaw = np.arctan2(to_target[:, 1], to_target[:, 0])
    yaw += np.deg2rad(rng.normal(0, spec.view_yaw_jitter_deg, k))
    if spec.view_yaw_offset_deg:
        yaw += np.deg2rad(spec.view_yaw_offset_deg) * rng.choice([-1.0, 1.0], size=k)
    pitch = np.deg2rad(rnd.uniform(rng, spec.view_pitch_deg, size=k))
    return xy, yaw, pitch


def plan_viewpoints(rng, spec: SceneSpec, ground_height) -> list[Viewpoint]:
    """Viewpoints at LiDAR height above the ground; ``ground_height`` maps (K, 2) -> (K,)."""
    xy, yaw, pitch = plan_viewpoints_xy(rng, spec)
    z = ground_height(xy) + rnd.uniform(rng, spec.lidar_height, size=len(xy))
    return [Viewpoint((float(p[0]), float(p[1]), float(h)), float(a), float(b)) for p, h, a, b in zip(xy, z, yaw, pitch)]


def scan_directions(rng: np.random.Generator, pattern: str, n: int) -> np.ndarray:
    """(n, 3) unit ray directions in the sensor frame for one integration of ``pattern``."""
    if pattern == "rosette":
        # two prisms: deflections add as two rotating vectors; incommensurate rates
        t = np.sort(rng.uniform(0.0, 1.0, n))
        w1 = 2 * np.pi * 61.7
        w2 = -2 * np.pi * 97.3 * (1.0 + 0.02 * rng.uniform())
        phase = rng.uniform(0, 2 * np.pi, 2)
        half_h, half_v = np.deg2rad(AVIA_FOV_DEG[0] / 2), np.deg2rad(AVIA_FOV_DEG[1] / 2)
        a = 0.5 * (np.cos(w1 * t + phase[0]) + np.cos(w2 * t + phase[1]))
        b = 0.5 * (np.sin(w1 * t + phase[0]) + np.sin(w2 * t + phase[1]))
        az, el = half_h * a, half_v * b
    elif pattern == "spinning":
        beams = np.deg2rad(np.linspace(*SPINNING_ELEVATION_DEG, SPINNING_BEAMS))
        el = beams[rng.integers(0, SPINNING_BEAMS, n)] + rng.normal(0, 1e-3, n)
        az = rng.uniform(-np.pi, np.pi, n)
    else:
        raise ValueError(f"unknown scan pattern {pattern!r}")
    ce = np.cos(el)
    return np.column_stack([ce * np.cos(az), ce * np.sin(az), np.sin(el)])


@dataclass(frozen=True, eq=False)
class LidarReturns:
    """Merged returns of all viewpoints.

    Attributes
    ----------
    xyz : (N, 3) float64, metres, world (noisy)
    xyz_true : (N, 3) float64, metres, the noise-free hit point on the mesh
    face : (N,) int64, hit face
    uv : (N, 2) float64, barycentric coordinates of the true hit
    direction : (N, 3) float64, unit ray direction (world)
    range_true : (N,) float64, metres
    view : (N,) int32, index of the viewpoint that saw the point
    camera_center : (N, 3) float64, metres, where the rig's camera was when the point was scanned
    n_rays : (K,) int64, rays cast per viewpoint
    """

    xyz: np.ndarray
    xyz_true: np.ndarray
    face: np.ndarray
    uv: np.ndarray
    direction: np.ndarray
    range_true: np.ndarray
    view: np.ndarray
    camera_center: np.ndarray
    n_rays: np.ndarray

    def __len__(self) -> int:
        return len(self.xyz)

    def subset(self, index: np.ndarray) -> LidarReturns:
        return LidarReturns(self.xyz[index], self.xyz_true[index], self.face[index], self.uv[index],
                            self.direction[index], self.range_true[index], self.view[index],
                            self.camera_center[index], self.n_rays)


def scan(
    rng: np.random.Generator,
    caster: RayCaster,
    viewpoints: list[Viewpoint],
    *,
    pattern: str,
    n_target: int,
    range_noise: float,
    min_range: float,
    max_range: float,
    wander: float = 0.0,
    camera_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
    n_sub: int = 8,
    max_rounds: int = 6,
) -> LidarReturns:
    """Cast rays from every viewpoint until at least ``n_target`` returns are collected.

    Rays are split evenly over the viewpoints; more are cast in further rounds
    (each a continuation of the scan) while the returns fall short, so the
    count adapts to how much of each field of view is sky. While scanning
    from one viewpoint the robot moves a little (``wander`` metres across,
    a few degrees of heading and pitch): ``n_sub`` poses around the nominal
    one share its rays, which smears the scan pattern as in an accumulated map.
    ``camera_offset`` (metres, sensor frame) places the rig's camera for each
    return (``LidarReturns.camera_center``).
    """
    k = len(viewpoints)
    sub_origin, sub_rot = [], []
    for vp in viewpoints:
        side = np.array([-np.sin(vp.yaw), np.cos(vp.yaw), 0.0])
        fwd = np.array([np.cos(vp.yaw), np.sin(vp.yaw), 0.0])
        offs = (rng.uniform(-1, 1, (n_sub, 1)) * side + rng.uniform(-0.5, 0.5, (n_sub, 1)) * fwd) * wander
        offs[:, 2] += rng.normal(0, 0.02, n_sub) * (wander > 0)
        jitter = rng.normal(0, 1, (n_sub, 2)) * np.deg2rad([5.0, 2.5]) * (wander > 0)
        sub_origin.append(np.asarray(vp.position) + offs)
        sub_rot.append(np.stack([Viewpoint(vp.position, vp.yaw + a, vp.pitch + b).R_world_lidar
                                 for a, b in jitter]))
    sub_camera = [o + np.einsum("sij,j->si", r, np.asarray(camera_offset, dtype=np.float64))
                  for o, r in zip(sub_origin, sub_rot)]
    chunks: list[tuple] = []
    n_rays = np.zeros(k, dtype=np.int64)
    have = 0
    per_view = int(np.ceil(1.6 * n_target / k))
    for _round in range(max_rounds):
        for i in range(k):
            sub = rng.integers(0, n_sub, per_view)
            d_world = np.einsum("nij,nj->ni", sub_rot[i][sub], scan_directions(rng, pattern, per_view))
            origin = sub_origin[i][sub]
            hits = caster.first_hits(origin, d_world, max_distance=max_range)
            ok = hits.hit & (hits.distance >= min_range)
            n_rays[i] += per_view
            if not ok.any():
                continue
            r = hits.distance[ok]
            d = d_world[ok]
            true = origin[ok] + d * r[:, None]
            noisy_r = r + rng.normal(0.0, range_noise, size=len(r)) if range_noise > 0 else r
            chunks.append((origin[ok] + d * noisy_r[:, None], true, hits.face[ok], hits.uv[ok], d, r,
                           np.full(len(r), i, dtype=np.int32), sub_camera[i][sub[ok]]))
            have += len(r)
        if have >= n_target:
            break
        hit_rate = max(have, 1) / max(n_rays.sum(), 1)
        per_view = int(np.ceil(1.15 * (n_target - have) / hit_rate / k)) + 16
    if not chunks:
        empty = np.zeros((0, 3))
        return LidarReturns(empty, empty, np.zeros(0, np.int64), np.zeros((0, 2)), empty, np.zeros(0),
                            np.zeros(0, np.int32), empty, n_rays)
    cols = [np.concatenate(c) for c in zip(*chunks)]
    # scan order: viewpoint by viewpoint (a map accumulated along the walk)
    order = np.argsort(cols[6], kind="stable")
    return LidarReturns(*(c[order] for c in cols), n_rays)
