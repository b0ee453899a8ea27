"""Map colouring (paper (2.6), DESIGN §6.1): every map point's colour from the images that see it.

For each view (an image, its camera pose and its estimated inverse exposure
``tau``, relative to the first frame's) the map points are projected, a depth
buffer of the view (the nearest occluder per ``cell`` x ``cell`` pixel block, from
the map itself or the view's own scan) hides the points behind a nearer surface,
points seen from behind or at a grazing angle are skipped, and each visible point
samples the image bilinearly in linear intensity (``(I / 255)^gamma``), multiplied
by ``tau``: the radiance as the first frame would have recorded it. Clipped pixels
tell nothing and are skipped. A point keeps the ``max_views`` best samples (nearest
and most frontal) and its colour is their per-channel median, robust to the odd
misregistered or shadow-crossed view.

Two ways to use it:

- :func:`colour_map` colours a finished map from any iterable of views (a second
  pass over a sequence streams its images: nothing is held but the samples);
- :class:`MapColourer` does the same incrementally: ``add_view`` per frame as the
  map grows (points are keyed by their index in the array passed to ``colour``).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from rocksight.mapping.camera_model import PinholeRadTan
from rocksight.mapping.photometric import bilinear

__all__ = ["ColourView", "ColouredMap", "KeyframeColourer", "MapColourer", "colour_map", "encode_colours"]


@dataclass(frozen=True, eq=False)
class ColourView:
    """One image to colour from.

    image : (H, W, 3) uint8 RGB, not undistorted
    T_world_cam : (4, 4) the camera (optical frame) in the world
    inv_exposure : tau, the frame's inverse exposure relative to the reference (1: ignore exposure)
    occluders : (K, 3) world points that make this view's depth buffer (e.g. its scan), or None (the map)
    """

    image: np.ndarray
    T_world_cam: np.ndarray
    inv_exposure: float = 1.0
    occluders: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class ColouredMap:
    """linear : (N, 3) float32 exposure-compensated linear RGB (NaN where no view saw the point);
    rgb : (N, 3) uint8 through the tone curve (grey 128 where unseen); n_views : (N,) samples used."""

    linear: np.ndarray
    rgb: np.ndarray
    n_views: np.ndarray


def encode_colours(linear: np.ndarray, gamma: float) -> np.ndarray:
    """(N, 3) uint8 sRGB-like colours of linear RGB (NaN -> 128)."""
    out = np.clip(np.nan_to_num(linear, nan=(128 / 255) ** gamma), 0.0, 1.0) ** (1.0 / gamma) * 255.0
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


class MapColourer:
    """Accumulates each map point's best colour samples over views.

    Parameters
    ----------
    camera : the camera model
    n_points : map points (indices 0..n_points-1 of the array given to ``add_view``)
    gamma : the camera response, linear = (I / 255)^gamma
    max_views : samples kept per point (the best by distance x obliquity)
    cell : px, depth-buffer block
    depth_tolerance : (m, fraction of the depth) a point is hidden when farther than the block's nearest
        occluder by more than ``a + b z``
    min_cos : points seen at a cosine below this (normal vs. view ray) are skipped; 0 disables
    """

    def __init__(self, camera: PinholeRadTan, n_points: int, *, gamma: float = 2.2, max_views: int = 8,
                 cell: int = 4, depth_tolerance: tuple[float, float] = (0.05, 0.03), min_cos: float = 0.15):
        self.camera = camera
        self.gamma = float(gamma)
        self.max_views = int(max_views)
        self.cell = int(cell)
        self.depth_tolerance = tuple(float(t) for t in depth_tolerance)
        self.min_cos = float(min_cos)
        self.samples = np.full((n_points, self.max_views, 3), np.nan, np.float32)
        self.score = np.full((n_points, self.max_views), np.inf, np.float32)
        self._lut = ((np.arange(256) / 255.0) ** self.gamma).astype(np.float32)

    def _depth_buffer(self, P_c: np.ndarray) -> np.ndarray:
        """(rows, cols) nearest depth per block of the camera-frame points ``P_c``."""
        cam, c = self.camera, self.cell
        rows, cols = -(-cam.height // c), -(-cam.width // c)
        zbuf = np.full(rows * cols, np.inf)
        uv, ok = cam.project(P_c)
        idx = (uv[ok, 1] + 0.5).astype(np.int64) // c * cols + (uv[ok, 0] + 0.5).astype(np.int64) // c
        np.minimum.at(zbuf, idx, P_c[ok, 2])
        return zbuf.reshape(rows, cols)

    def add_view(self, view: ColourView, points: np.ndarray, normals: np.ndarray | None = None) -> int:
        """Sample one view for the map ``points`` (N, 3) world (optionally (N, 3) unit normals); returns how
        many points it saw."""
        cam, c = self.camera, self.cell
        T = np.asarray(view.T_world_cam, dtype=np.float64)
        P_c = (points - T[:3, 3]) @ T[:3, :3]
        uv, ok = cam.project(P_c)
        occ = P_c if view.occluders is None else (np.asarray(view.occluders) - T[:3, 3]) @ T[:3, :3]
        zbuf = self._depth_buffer(occ)
        idx = np.flatnonzero(ok)
        z = P_c[idx, 2]
        row = (uv[idx, 1] + 0.5).astype(np.int64) // c
        col = (uv[idx, 0] + 0.5).astype(np.int64) // c
        rows, cols = zbuf.shape
        front = zbuf[row, col]
        # a block the occluders left empty (a gap between sparse returns) takes its neighbours' nearest
        gap = ~np.isfinite(front)
        if gap.any():
            near = np.full(int(gap.sum()), np.inf)
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    near = np.minimum(near, zbuf[np.clip(row[gap] + dr, 0, rows - 1),
                                                 np.clip(col[gap] + dc, 0, cols - 1)])
            front[gap] = near
        a, b = self.depth_tolerance
        visible = ~np.isfinite(front) | (z <= front + a + b * z)          # not behind a nearer surface
        ray = P_c[idx] / np.linalg.norm(P_c[idx], axis=1, keepdims=True)
        cos = np.ones(len(idx))
        if normals is not None:
            n_c = normals[idx] @ T[:3, :3]
            cos = np.abs(np.einsum("ki,ki->k", n_c, ray))
            visible &= cos >= self.min_cos
        idx, uvv, z, cos = idx[visible], uv[idx[visible]], z[visible], cos[visible]
        lin = self._lut[view.image]
        clipped = (view.image >= 254).any(axis=2) | (view.image <= 1).all(axis=2)
        rgb = np.stack([bilinear(np.where(clipped, np.nan, lin[:, :, k]), uvv[:, 0], uvv[:, 1])
                        for k in range(3)], axis=1)
        good = np.isfinite(rgb).all(axis=1)
        idx, rgb, score = idx[good], rgb[good] * np.float32(view.inv_exposure), (z / np.maximum(cos, 1e-3))[good]
        # replace each point's worst kept sample when this one is better
        worst = np.argmax(self.score[idx], axis=1)
        better = score < self.score[idx, worst]
        i, w = idx[better], worst[better]
        self.samples[i, w] = rgb[better]
        self.score[i, w] = score[better]
        return len(idx)

    def result(self) -> ColouredMap:
        """The per-channel median of each point's kept samples."""
        n = np.isfinite(self.samples[:, :, 0]).sum(axis=1)
        with np.errstate(all="ignore"):
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                linear = np.nanmedian(self.samples, axis=1).astype(np.float32)
        return ColouredMap(linear, encode_colours(linear, self.gamma), n)


def colour_map(points: np.ndarray, normals: np.ndarray | None, views: Iterable[ColourView], camera: PinholeRadTan,
               **options) -> ColouredMap:
    """Colour map points (N, 3, world) from views (see :class:`MapColourer` for the options)."""
    points = np.asarray(points, dtype=np.float64)
    colourer = MapColourer(camera, len(points), **options)
    for view in views:
        colourer.add_view(view, points, normals)
    return colourer.result()


class KeyframeColourer:
    """Colours a map at the end of a run from keyframe images kept during it (bounded memory).

    The interface of :class:`rocksight.mapping.pipeline`'s colourers: ``add_frame`` per image, then
    ``colours(points, normals)``. An image is kept when the camera has moved ``min_motion`` (m, deg)
    since the last kept one; beyond ``max_images`` every other kept image is dropped (the views stay
    spread over the run). Give each image its camera pose and inverse exposure as the LVIO estimated them
    (``T_world_cam``, ``inv_exposure``: :attr:`rocksight.mapping.lvio.LVIOdometry.colourer` does this),
    or a body pose (``T_world_body``, then ``T_imu_cam`` places the camera and the exposure is ignored).

    Parameters
    ----------
    camera : the camera model; T_imu_cam : (4, 4) the camera in the body frame
    options : passed to :class:`MapColourer` (gamma, max_views, cell, depth_tolerance, min_cos)
    """

    available = True

    def __init__(self, camera: PinholeRadTan, T_imu_cam: np.ndarray, *, min_motion: tuple[float, float] = (0.25, 10.0),
                 max_images: int = 200, **options):
        self.camera = camera
        self.T_imu_cam = np.asarray(T_imu_cam, dtype=np.float64)
        self.min_motion = (float(min_motion[0]), np.radians(float(min_motion[1])))
        self.max_images = int(max_images)
        self.options = options
        self.views: list[ColourView] = []

    def add_frame(self, image, T_world_body: np.ndarray | None = None, *, T_world_cam: np.ndarray | None = None,
                  inv_exposure: float = 1.0) -> bool:
        """Offer one image (a CameraImage or an (H, W, 3) uint8 array); returns whether it was kept."""
        pixels = getattr(image, "image", image)
        if T_world_cam is None:
            T_world_cam = np.asarray(T_world_body, dtype=np.float64) @ self.T_imu_cam
        T_world_cam = np.asarray(T_world_cam, dtype=np.float64)
        if self.views:
            last = self.views[-1].T_world_cam
            moved = np.linalg.norm(T_world_cam[:3, 3] - last[:3, 3])
            cos = np.clip((np.trace(last[:3, :3].T @ T_world_cam[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)
            if moved < self.min_motion[0] and np.arccos(cos) < self.min_motion[1]:
                return False
        self.views.append(ColourView(np.asarray(pixels), T_world_cam, float(inv_exposure)))
        if len(self.views) > self.max_images:
            self.views = self.views[::2]
        return True

    def colours(self, points: np.ndarray, normals: np.ndarray | None = None) -> np.ndarray | None:
        """(N, 3) uint8 colours of map points (world), or None when no image was kept."""
        if not self.views:
            return None
        return colour_map(points, normals, self.views, self.camera, **self.options).rgb
