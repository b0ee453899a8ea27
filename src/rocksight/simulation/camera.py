"""A pinhole camera with radial-tangential distortion, rendered by ray casting.

Every pixel's ray (through the pixel centre, distortion inverted once) is
cast against the scene mesh from the camera pose at the image time; the hit
is shaded with the scene's sun (cast shadows from a :class:`ShadowMap`,
canopy included since crowns are geometry), baked sky visibility and a
view-consistent surface grain (a 3-D texture field, so a surface looks the
same in every frame); rays that escape see the sky. The camera then
applies its exposure time ``tau`` (an auto-exposure controller chasing a
target brightness, one frame behind, as real ones are; passing clouds dim
the sun meanwhile), white balance, an sRGB-like tone curve, read and shot
noise, and clips to uint8.

Projection (OpenCV radial-tangential, ``k1 k2 p1 p2``)::

    x' = x (1 + k1 r^2 + k2 r^4) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y' = y (1 + k1 r^2 + k2 r^4) + p1 (r^2 + 2 y^2) + 2 p2 x y
    u = fx x' + cx,  v = fy y' + cy          (x = X/Z, y = Y/Z, camera optical frame)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rocksight.io.sequences.base import CameraCalibration
from rocksight.simulation.noise import NoiseField
from rocksight.simulation.raycast import RayCaster
from rocksight.simulation.shading import Lighting, ShadowMap, sky_radiance, surface_radiance

__all__ = ["AutoExposure", "CameraModel", "Rendering", "SceneShader", "expose", "frame_rays", "render_image"]

_LUMA = np.array([0.2126, 0.7152, 0.0722])


class CameraModel:
    """Projection and pixel rays of a :class:`CameraCalibration`."""

    def __init__(self, calib: CameraCalibration) -> None:
        self.calib = calib
        self.width, self.height = int(calib.width), int(calib.height)
        self._rays: np.ndarray | None = None

    def distort(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) normalised image coordinates -> distorted normalised coordinates."""
        k1, k2, p1, p2 = self.calib.distortion
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * r2 * r2
        return np.column_stack([x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
                                y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y])

    def undistort(self, xy_distorted: np.ndarray, iterations: int = 20) -> np.ndarray:
        """Inverse of :meth:`distort` by fixed-point iteration (exact to ~1e-12 for mild distortion)."""
        xy = xy_distorted.copy()
        for _ in range(iterations):
            xy = xy + (xy_distorted - self.distort(xy))
        return xy

    def project(self, points_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates ((N, 2) u, v) of camera-frame points and (N,) bool: in front and inside."""
        fx, fy, cx, cy = self.calib.intrinsics
        z = points_cam[:, 2]
        front = z > 1e-6
        xy = points_cam[:, :2] / np.where(front, z, 1.0)[:, None]
        d = self.distort(xy)
        uv = np.column_stack([fx * d[:, 0] + cx, fy * d[:, 1] + cy])
        inside = front & (uv[:, 0] > -0.5) & (uv[:, 0] < self.width - 0.5) & (uv[:, 1] > -0.5) & \
            (uv[:, 1] < self.height - 0.5) & (np.abs(xy) < 2.0).all(axis=1)
        return uv, inside

    def pixel_rays(self) -> np.ndarray:
        """(H * W, 3) unit rays (camera frame) through the pixel centres, row-major."""
        if self._rays is None:
            fx, fy, cx, cy = self.calib.intrinsics
            v, u = np.mgrid[0:self.height, 0:self.width].astype(np.float64)
            xd = np.column_stack([(u.ravel() - cx) / fx, (v.ravel() - cy) / fy])
            xy = self.undistort(xd)
            d = np.column_stack([xy, np.ones(len(xy))])
            self._rays = d / np.linalg.norm(d, axis=1, keepdims=True)
        return self._rays


@dataclass
class AutoExposure:
    """Exposure-time controller: ``tau <- tau * (target / measured)^gain``, clipped.

    ``measured`` is the mean linear brightness of the last frame (what a
    camera's AE does, one frame behind), so the exposure lags scene and
    light changes and ``tau`` changes from frame to frame.
    """

    target: float
    gain: float
    tau_range: tuple[float, float]
    tau: float

    def update(self, measured: float) -> float:
        """Next frame's exposure time (s) after a frame measured ``measured``."""
        ratio = self.target / max(measured, 1e-6)
        self.tau = float(np.clip(self.tau * ratio**self.gain, *self.tau_range))
        return self.tau


@dataclass(frozen=True, eq=False)
class SceneShader:
    """What stays fixed for a scene while the camera moves: light, shadow map, sky visibility, texture.

    lighting : Lighting (sun direction and colours); shadow : ShadowMap;
    sky_vertex : (V,) baked sky visibility; texture : NoiseField (3-D, unit std);
    white_balance : (3,) camera gains; cloud : (periods (2,) s, phases (2,)) of the passing clouds;
    cloud_shadow : max fraction of sun a cloud removes.
    """

    scene: object
    caster: RayCaster
    lighting: Lighting
    shadow: ShadowMap
    sky_vertex: np.ndarray
    texture: NoiseField
    white_balance: np.ndarray
    cloud_periods: tuple[float, float]
    cloud_phases: tuple[float, float]
    cloud_shadow: float

    def sun_scale(self, t: float) -> float:
        """0..1 share of sunlight at time ``t`` (s): a smooth product of two slow waves."""
        c = 1.0
        for period, phase in zip(self.cloud_periods, self.cloud_phases):
            c *= 0.5 + 0.5 * np.sin(2 * np.pi * t / period + phase)
        return float(1.0 - self.cloud_shadow * c)

    def radiance(self, origins: np.ndarray, directions: np.ndarray, t: float) -> tuple[np.ndarray, object]:
        """(N, 3) linear radiance seen along rays, and the first hits."""
        hits = self.caster.first_hits(origins, directions, max_distance=200.0)
        scale = self.sun_scale(t)
        out = np.empty((len(origins), 3), dtype=np.float32)
        sky = ~hits.hit
        if sky.any():
            out[sky] = sky_radiance(self.lighting, directions[sky], scale)
        idx = np.flatnonzero(hits.hit)
        if len(idx):
            face, uv = hits.face[idx], hits.uv[idx]
            # float32 from here on: ample for shading, and this runs on every pixel of every frame
            p = (origins[idx] + directions[idx] * hits.distance[idx, None]).astype(np.float32)
            normal = self.scene.face_normals[face]
            sun_vis = self.shadow.visibility(p, normal)
            tri = self.scene.faces[face]
            u, v = uv[:, 0].astype(np.float32), uv[:, 1].astype(np.float32)
            sv = self.sky_vertex
            sky_vis = sv[tri[:, 0]] * (1 - u - v) + sv[tri[:, 1]] * u + sv[tri[:, 2]] * v
            out[idx] = surface_radiance(self.scene, self.lighting, p, face, uv, directions[idx], sun_vis, sky_vis,
                                        self.texture(p), scale)
        return out, hits


@dataclass(frozen=True, eq=False)
class Rendering:
    """One rendered frame: image (H, W, 3) uint8; linear (H*W, 3) radiance x exposure x gains
    before tone mapping and noise; hits of the pixel rays (row-major); mean linear brightness."""

    image: np.ndarray
    linear: np.ndarray
    hits: object
    brightness: float


def frame_rays(camera: CameraModel, T_world_cam: np.ndarray, blur_poses: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """World ray origins and unit directions ((H*W, 3) each, row-major) of a frame.

    ``blur_poses`` ((K, 4, 4)): camera poses across the exposure; each pixel
    takes one of them (a fixed dither), approximating motion blur at the
    cost of one ray per pixel.
    """
    rays = camera.pixel_rays()
    if blur_poses is None:
        d = np.einsum("ij,nj->ni", T_world_cam[:3, :3], rays)
        o = np.broadcast_to(T_world_cam[:3, 3], d.shape)
    else:
        k = len(blur_poses)
        h, w = camera.height, camera.width
        which = ((np.arange(h)[:, None] * 3 + np.arange(w)[None, :] * 5) % k).ravel()
        d = np.einsum("nij,nj->ni", blur_poses[which, :3, :3], rays)
        o = blur_poses[which, :3, 3]
    return np.ascontiguousarray(o), d


def expose(rng: np.random.Generator, radiance: np.ndarray, exposure: float, white_balance: np.ndarray,
           shape: tuple[int, int], *, sensitivity: float, sensor_noise: float
           ) -> tuple[np.ndarray, np.ndarray, float]:
    """The camera's response to (H*W, 3) linear radiance: (image (H, W, 3) uint8, linear signal, mean brightness).

    linear = radiance x exposure (s) x sensitivity x white balance; sRGB-like
    tone curve; read + shot noise; clipped to uint8.
    """
    linear = (radiance * (exposure * sensitivity) * white_balance).astype(np.float32)
    brightness = float(np.mean(np.clip(np.einsum("nc,c->n", linear[::7], _LUMA.astype(np.float32)), 0.0, 1.0)))
    signal = np.clip(linear, 0.0, 1.0) ** np.float32(1 / 2.2) * np.float32(255.0)
    if sensor_noise > 0:
        sigma = np.float32(sensor_noise) * np.sqrt(np.float32(1.5**2) + np.float32(0.06) * signal)
        signal += sigma * rng.standard_normal(signal.shape, dtype=np.float32)
    image = np.clip(np.rint(signal), 0, 255).astype(np.uint8).reshape(shape[0], shape[1], 3)
    return image, linear, brightness


def render_image(rng: np.random.Generator, shader: SceneShader, camera: CameraModel, T_world_cam: np.ndarray,
                 t: float, exposure: float, *, sensitivity: float, sensor_noise: float,
                 blur_poses: np.ndarray | None = None) -> Rendering:
    """Render one frame seen from ``T_world_cam`` ((4, 4)) at time ``t`` with exposure time ``exposure`` (s).

    The radiance does not depend on the exposure (only :func:`expose` does),
    so frames can be ray cast ahead, in other processes.
    """
    o, d = frame_rays(camera, T_world_cam, blur_poses)
    radiance, hits = shader.radiance(o, d, t)
    image, linear, brightness = expose(rng, radiance, exposure, shader.white_balance,
                                       (camera.height, camera.width), sensitivity=sensitivity,
                                       sensor_noise=sensor_noise)
    return Rendering(image, linear, hits, brightness)
