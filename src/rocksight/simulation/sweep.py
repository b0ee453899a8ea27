"""LiDAR sweeps from a moving robot: every ray cast from the pose at its own time.

One sweep (``1 / rate`` seconds) is one batch ray cast: the firing times of
the pattern, the body pose at each of them (exact, from the analytic
trajectory), the ray origins and directions in the world, first hits, then:

- range noise (Gaussian along the ray, ``range_noise`` 1-sigma);
- dropouts: the return's strength ``q = albedo x cos(incidence) x (10 m / r)^2``
  falls below the detector's threshold ``dropout_reflectance`` on dark or
  grazing surfaces far away (a smooth 50 % point: ``p = 1 / (1 + (q0/q)^4)``);
  rays that hit nothing (sky) or closer than ``min_range`` return nothing;
- intensity (0..255, like Livox reflectivity): from the surface's albedo and
  incidence, with a mild fall-off with range.

Points are reported in the LiDAR frame at their own time (so the motion
distorts the scan, as on the real sensor), with offsets from the sweep start.

Patterns: ``avia`` continues one rosette across sweeps (non-repetitive: each
sweep fills different gaps), ``spinning16`` / ``spinning32`` fire all beams
at 1800 azimuth steps per revolution.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rocksight.simulation.lidar import AVIA_FOV_DEG
from rocksight.simulation.raycast import RayCaster

__all__ = ["LidarPattern", "Sweep", "cast_sweep"]

SPINNING_BEAMS = {"spinning16": (16, (-15.0, 15.0)), "spinning32": (32, (-25.0, 15.0))}
AZIMUTH_STEPS = 1800  # firings per revolution (0.2 deg)
_LUMA = np.array([0.2126, 0.7152, 0.0722])


@dataclass(frozen=True)
class LidarPattern:
    """A LiDAR's firing pattern: directions (sensor frame, x forward, z up) and times.

    ``rates`` (rad/s) and ``phases`` (rad) of the avia's two prisms; ``azimuth0`` (rad)
    of a spinning sensor's first firing.
    """

    name: str
    rate: float  # Hz, sweeps per second
    points_per_second: float
    rates: tuple[float, float] = (2 * np.pi * 617.0, -2 * np.pi * 973.0)
    phases: tuple[float, float] = (0.0, 0.0)
    azimuth0: float = 0.0

    @classmethod
    def draw(cls, rng: np.random.Generator, name: str, rate: float, points_per_second: float) -> LidarPattern:
        """A pattern with this unit's own prism rates / phases (drawn once per sensor)."""
        jitter = 1.0 + 0.02 * rng.uniform()
        return cls(name, float(rate), float(points_per_second),
                   (2 * np.pi * 617.0, -2 * np.pi * 973.0 * jitter), tuple(rng.uniform(0, 2 * np.pi, 2)),
                   float(rng.uniform(-np.pi, np.pi)))

    def rays(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Sweep ``index``: (directions (N, 3) unit, offsets (N,) s from the sweep start, ring (N,) or None)."""
        period = 1.0 / self.rate
        t0 = index * period
        if self.name == "avia":
            n = int(round(self.points_per_second * period))
            offsets = (np.arange(n) + 0.5) * (period / n)
            t = t0 + offsets
            a = 0.5 * (np.cos(self.rates[0] * t + self.phases[0]) + np.cos(self.rates[1] * t + self.phases[1]))
            b = 0.5 * (np.sin(self.rates[0] * t + self.phases[0]) + np.sin(self.rates[1] * t + self.phases[1]))
            az = np.deg2rad(AVIA_FOV_DEG[0] / 2) * a
            el = np.deg2rad(AVIA_FOV_DEG[1] / 2) * b
            ring = None
        elif self.name in SPINNING_BEAMS:
            beams, (lo, hi) = SPINNING_BEAMS[self.name]
            step = np.repeat(np.arange(AZIMUTH_STEPS), beams)
            ring = np.tile(np.arange(beams, dtype=np.uint16), AZIMUTH_STEPS)
            # beams fire one after the other within a firing step (~1.5 us apart)
            offsets = (step + (ring + 0.5) / beams) * (period / AZIMUTH_STEPS)
            az = self.azimuth0 - 2 * np.pi * step / AZIMUTH_STEPS  # clockwise from above
            el = np.deg2rad(np.linspace(lo, hi, beams))[ring]
        else:
            raise ValueError(f"unknown LiDAR pattern {self.name!r}")
        ce = np.cos(el)
        d = np.column_stack([ce * np.cos(az), ce * np.sin(az), np.sin(el)])
        return d, offsets, ring


@dataclass(frozen=True, eq=False)
class Sweep:
    """One simulated sweep and its truth.

    stamp : s, sweep start (IMU clock)
    xyz : (N, 3) float64, metres, LiDAR frame at each point's own time (noisy)
    offsets : (N,) float64, s after ``stamp``
    intensity : (N,) float32, 0..255
    ring : (N,) uint16 or None
    world_true : (N, 3) float64, the noise-free hit on the mesh (world)
    face : (N,) int64, the face hit
    n_rays : rays cast
    """

    stamp: float
    xyz: np.ndarray
    offsets: np.ndarray
    intensity: np.ndarray
    ring: np.ndarray | None
    world_true: np.ndarray
    face: np.ndarray
    n_rays: int


def cast_sweep(rng: np.random.Generator, caster: RayCaster, scene, trajectory, pattern: LidarPattern, index: int,
               T_imu_lidar: np.ndarray, *, range_noise: float, min_range: float, max_range: float,
               dropout_reflectance: float, start: float = 0.0) -> Sweep:
    """Simulate sweep ``index`` of ``pattern`` from the body ``trajectory`` (one batch ray cast).

    Parameters
    ----------
    rng : Generator for range noise and dropouts
    caster : RayCaster of ``scene`` (a FieldScene)
    trajectory : BodyTrajectory (``poses_fast(t)``: the exact pose, to ~1 um)
    T_imu_lidar : (4, 4) the LiDAR's mount
    start : s, the clock at sweep 0's start
    """
    d_lidar, offsets, ring = pattern.rays(index)
    stamp = start + index / pattern.rate
    R_wb, p_wb = trajectory.poses_fast(stamp + offsets)
    R_wl = np.einsum("nij,jk->nik", R_wb, T_imu_lidar[:3, :3])
    origin = p_wb + np.einsum("nij,j->ni", R_wb, T_imu_lidar[:3, 3])
    d_world = np.einsum("nij,nj->ni", R_wl, d_lidar)
    hits = caster.first_hits(origin, d_world, max_distance=max_range)
    ok = hits.hit & (hits.distance >= min_range)

    # the return's strength decides dropouts; albedo interpolated at the hit
    idx = np.flatnonzero(ok)
    face = hits.face[idx]
    r = hits.distance[idx]
    uv = hits.uv[idx]
    w = np.column_stack([1.0 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]])
    albedo = np.einsum("nk,nkc->nc", w, scene.vertex_albedo[scene.faces[face]].astype(np.float64)).dot(_LUMA)
    cos_inc = np.abs(np.einsum("nc,nc->n", scene.face_normals[face], d_world[idx]))
    q = np.maximum(albedo * cos_inc * (10.0 / r) ** 2, 1e-12)
    keep = rng.uniform(size=len(idx)) < 1.0 / (1.0 + (dropout_reflectance / q) ** 4)
    idx, face, r, albedo, cos_inc = idx[keep], face[keep], r[keep], albedo[keep], cos_inc[keep]

    noisy = r + rng.normal(0.0, range_noise, len(r)) if range_noise > 0 else r
    xyz = d_lidar[idx] * noisy[:, None]
    world_true = origin[idx] + d_world[idx] * r[:, None]
    intensity = np.clip(255.0 * 1.6 * albedo * (0.35 + 0.65 * cos_inc) / (1.0 + (r / 40.0) ** 2), 0, 255)
    return Sweep(float(stamp), xyz, offsets[idx], intensity.astype(np.float32),
                 None if ring is None else ring[idx], world_true, face, len(d_lidar))
