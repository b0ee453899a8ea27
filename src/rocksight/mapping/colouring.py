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
from rocksight.mapping.photometric import _bilinear_taps, bilinear

__all__ = ["ColourView", "ColouredMap", "KeyframeColourer", "MapColourer", "VoxelColourer", "colour_map", "encode_colours"]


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
        coloured = self.coloured(points, normals)
        return None if coloured is None else coloured.rgb

    def coloured(self, points: np.ndarray, normals: np.ndarray | None = None) -> ColouredMap | None:
        """The :class:`ColouredMap` of map points (``n_views == 0``: no view saw it), or None when no image
        was kept."""
        if not self.views:
            return None
        return colour_map(points, normals, self.views, self.camera, **self.options)


def _sample_linear(image: np.ndarray, lut: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(K, 3) bilinear linear-RGB samples of a uint8 image at pixels ``uv`` (K, 2); NaN where a taking-part
    pixel is clipped (a channel >= 254, or all <= 1) or the sample is outside the image."""
    h, w = image.shape[:2]
    planes = np.ascontiguousarray(image.reshape(h * w, 3).T)           # (3, H W): arithmetic on contiguous rows
    inside, i, fu, fv = _bilinear_taps(uv[:, 0], uv[:, 1], h, w, np.float32)     # float32 weights
    corners = ((i, (1 - fu) * (1 - fv)), (i + 1, fu * (1 - fv)), (i + w, (1 - fu) * fv), (i + w + 1, fu * fv))
    out = np.zeros((3, len(uv)), np.float32)
    for j, weight in corners:                                           # only the pixels taking part
        px = np.take(planes, j, axis=1)                                 # (3, K) uint8
        top = np.maximum(np.maximum(px[0], px[1]), px[2])
        weight[(top >= 254) | (top <= 1)] = np.nan                      # clipped: NaN
        out += np.take(lut, px) * weight
    out[:, ~inside] = np.nan
    return out.T


def _median_of_first(sorted_values: np.ndarray, n: np.ndarray) -> np.ndarray:
    """(R, C) medians of the first ``n[r]`` (>= 1) values of each row of ``sorted_values`` (R, C, V),
    sorted along V."""
    r = np.arange(len(n))
    return 0.5 * (sorted_values[r, :, (n - 1) // 2] + sorted_values[r, :, n // 2])


class VoxelColourer:
    """Colours the output map's voxels while the run goes (no pass over the map at its end).

    The pipeline hands it every scan's registered world points (``add_points``: their
    ``voxel``-edge voxels, the output map's, with the voxel map's plane normals) and the
    LVIO every image with its estimated camera pose and inverse exposure (``add_frame``).
    The voxels of the last ``window`` scans are the map near the camera: at a keyframe
    (the camera moved ``min_motion`` (m, deg) since the last, or ``window`` scans passed)
    they are projected, a depth buffer of those same voxels hides the ones behind a nearer
    surface, and each visible voxel samples the image (exposure-compensated linear RGB, as
    :class:`MapColourer`) and keeps its ``max_views`` best samples (nearest and most frontal).
    A voxel that leaves the window is settled: its colour is the per-channel median of its
    kept samples, stored with the quality of that visit (a voxel seen again on a later visit,
    e.g. a closed loop, keeps the better visit). Settled voxels farther than ``radius`` from
    the camera are dropped, as the output map drops them (bounded memory). ``colours`` looks
    the map's points up by their voxel.

    Parameters
    ----------
    camera : the camera model; T_imu_cam : (4, 4) the camera in the body frame (for ``T_world_body``)
    voxel : m, the output map's voxel edge; window : scans whose voxels are coloured at a keyframe
    min_motion : (m, deg) camera motion that makes a keyframe; radius : m, settled voxels kept around the camera
    gamma, max_views, cell, depth_tolerance, min_cos : as :class:`MapColourer`
    """

    available = True

    def __init__(self, camera: PinholeRadTan, T_imu_cam: np.ndarray, *, voxel: float = 0.015, window: int = 10,
                 min_motion: tuple[float, float] = (0.25, 10.0), radius: float = 60.0, gamma: float = 2.2,
                 max_views: int = 8, cell: int = 4, depth_tolerance: tuple[float, float] = (0.05, 0.03),
                 min_cos: float = 0.15):
        if voxel <= 0 or window < 1:
            raise ValueError("voxel must be positive and window at least 1")
        self.camera = camera
        self.T_imu_cam = np.asarray(T_imu_cam, dtype=np.float64)
        self.voxel, self.window, self.radius = float(voxel), int(window), float(radius)
        self.min_motion = (float(min_motion[0]), np.radians(float(min_motion[1])))
        self.gamma, self.max_views, self.cell = float(gamma), int(max_views), int(cell)
        self.depth_tolerance = tuple(float(t) for t in depth_tolerance)
        self.min_cos = float(min_cos)
        self._lut = ((np.arange(256) / 255.0) ** self.gamma).astype(np.float32)
        # live voxels (seen in the window's scans): unsorted rows, a sorted key index, free rows reused
        self._rows = 0                                      # rows in use (live or free) at the front
        self._key = np.zeros(0, np.int64)
        self._moments = np.zeros((0, 7))                    # count, point sum (3), plane-normal sum (3)
        self._samples_ = np.zeros((0, self.max_views, 3), np.float32)
        self._score = np.zeros((0, self.max_views), np.float32)
        self._last = np.zeros(0, np.int64)                  # the scan that last saw the voxel; -1: a free row
        self._index_key = np.zeros(0, np.int64)             # sorted keys of the live rows
        self._index_row = np.zeros(0, np.int64)
        self._scan = 0
        self._waiting: list = []                            # scans' voxels not merged yet (keys, moments, scan)
        self._settled: list[dict[str, np.ndarray]] = []     # sorted tables, largest first
        self._pending: ColourView | None = None
        self._last_key_T: np.ndarray | None = None
        self._scans_since_key = 0
        self.keyframes = 0

    # ------------------------------------------------------------------ input

    def add_frame(self, image, T_world_body: np.ndarray | None = None, *, T_world_cam: np.ndarray | None = None,
                  inv_exposure: float = 1.0) -> bool:
        """Offer one image (a CameraImage or (H, W, 3) uint8) with its pose; returns whether it is a keyframe
        (coloured from at the next ``add_points``, i.e. with the scan it belongs to in the window)."""
        pixels = np.asarray(getattr(image, "image", image))
        if T_world_cam is None:
            T_world_cam = np.asarray(T_world_body, dtype=np.float64) @ self.T_imu_cam
        T_world_cam = np.asarray(T_world_cam, dtype=np.float64)
        if self._last_key_T is not None and self._scans_since_key < self.window:
            last = self._last_key_T
            moved = np.linalg.norm(T_world_cam[:3, 3] - last[:3, 3])
            cos = np.clip((np.trace(last[:3, :3].T @ T_world_cam[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)
            if moved < self.min_motion[0] and np.arccos(cos) < self.min_motion[1]:
                return False
        if self._pending is not None:                       # no scan came for the last keyframe
            self._colour(self._pending)
        self._pending = ColourView(pixels, T_world_cam, float(inv_exposure))
        self._last_key_T, self._scans_since_key = T_world_cam, 0
        return True

    def add_points(self, points_world: np.ndarray, normals: np.ndarray | None = None) -> None:
        """A registered scan's world points (N, 3) with the voxel map's plane normals (N, 3; zero rows: no
        plane) join the window; a pending keyframe is coloured (and the voxels the last ``window`` scans did
        not see settled first)."""
        from rocksight.mapping.voxel_map import voxel_keys

        points_world = np.asarray(points_world, dtype=np.float64)
        if not len(points_world):
            return self.add_voxels(np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)))
        keys = voxel_keys(points_world, self.voxel)
        order = np.argsort(keys, kind="stable")
        keys = keys[order]
        starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
        n = np.zeros_like(points_world) if normals is None else np.asarray(normals, dtype=np.float64)
        sums = np.add.reduceat(np.concatenate([points_world[order], n[order]], axis=1), starts, axis=0)
        self.add_voxels(keys[starts], np.diff(np.r_[starts, len(keys)]), sums[:, :3], sums[:, 3:])

    def add_voxels(self, keys: np.ndarray, counts: np.ndarray, point_sums: np.ndarray,
                   normal_sums: np.ndarray) -> None:
        """:meth:`add_points` with the scan already reduced to its voxels (the output map does this when it
        inserts the scan): sorted unique keys (K,) of ``voxel_keys(points, voxel)``, returns per voxel (K,),
        sums of their world points (K, 3) and of their plane normals (K, 3; any sign)."""
        self._scan += 1
        self._scans_since_key += 1
        if len(keys):                                                   # merged into the live voxels at a keyframe
            self._waiting.append((np.asarray(keys, np.int64), np.column_stack([counts, point_sums, normal_sums]),
                                  self._scan))
        if self._pending is not None or len(self._waiting) >= self.window:
            view, self._pending = self._pending, None
            self._colour(view)

    # ------------------------------------------------------------------ the live voxels

    def _merge_waiting(self) -> None:
        """Add the scans' voxels that came since the last keyframe to the live ones."""
        if not self._waiting:
            return
        if len(self._waiting) == 1:
            keys, moments, last = self._waiting[0]
            last = np.full(len(keys), last)
        else:
            keys = np.concatenate([w[0] for w in self._waiting])
            order = np.argsort(keys, kind="stable")                     # sorted runs: a merge
            keys = keys[order]
            starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
            moments = np.add.reduceat(np.concatenate([w[1] for w in self._waiting])[order], starts, axis=0)
            last = np.maximum.reduceat(np.concatenate([np.full(len(w[0]), w[2]) for w in self._waiting])[order],
                                       starts)
            keys = keys[starts]
        self._waiting = []
        self._merge(keys, moments, last)

    def _merge(self, keys: np.ndarray, moments: np.ndarray, last: np.ndarray) -> None:
        """Add voxels (sorted unique keys (K,), moments (K, 7), the last scan that saw each (K,)) to the live
        ones."""
        n_index = len(self._index_key)
        j = np.minimum(np.searchsorted(self._index_key, keys), max(n_index - 1, 0))
        found = (self._index_key[j] == keys) if n_index else np.zeros(len(keys), bool)
        rows = self._index_row[j[found]]
        self._moments[rows] = np.take(self._moments, rows, axis=0) + np.compress(found, moments, axis=0)
        self._last[rows] = last[found]
        new = ~found
        k = int(np.count_nonzero(new))
        if not k:
            return
        free = np.flatnonzero(self._last[:self._rows] < 0)[:k]          # reuse settled voxels' rows
        fresh = k - len(free)
        if self._rows + fresh > len(self._key):                           # grow the capacity (doubling)
            self._grow(max(2 * len(self._key), self._rows + fresh, 1024))
        rows = np.concatenate([free, np.arange(self._rows, self._rows + fresh)])
        self._rows += fresh
        self._key[rows] = keys[new]
        self._moments[rows] = np.compress(new, moments, axis=0)
        self._samples_[rows] = np.nan
        self._score[rows] = np.inf
        self._last[rows] = last[new]
        at = np.searchsorted(self._index_key, keys[new])
        self._index_key = np.insert(self._index_key, at, keys[new])
        self._index_row = np.insert(self._index_row, at, rows)

    def _grow(self, capacity: int) -> None:
        def grown(a, fill):
            out = np.full((capacity,) + a.shape[1:], fill, a.dtype)
            out[:len(a)] = a
            return out

        self._key, self._moments = grown(self._key, 0), grown(self._moments, 0.0)
        self._samples_, self._score = grown(self._samples_, np.nan), grown(self._score, np.inf)
        self._last = grown(self._last, -1)

    def _settle_old(self, everything: bool = False) -> None:
        """Settle the live voxels the last ``window`` scans did not see (all with ``everything``)."""
        last = self._last[:self._rows]
        old = last >= 0
        if not everything:
            old &= last <= self._scan - self.window
        rows = np.flatnonzero(old)
        if not len(rows):
            return
        self._settle(self._key[rows], np.take(self._samples_, rows, axis=0), np.take(self._score, rows, axis=0))
        self._last[rows] = -1
        keep = self._last[self._index_row] >= 0
        self._index_key, self._index_row = self._index_key[keep], self._index_row[keep]

    def _live(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The live voxels: rows (M,), mean points (M, 3), unit plane normals or zeros (M, 3)."""
        rows = self._index_row
        m = np.take(self._moments, rows, axis=0)               # np.take: faster than a fancy index on rows
        count = m[:, 0]
        xyz = m[:, 1:4] / count[:, None]
        nrm = m[:, 4:7]
        length = np.sqrt(np.einsum("ij,ij->i", nrm, nrm))
        plane = length > 0.5 * count                       # most of its returns fell in a plane voxel
        nrm = nrm * np.where(plane, 1.0 / np.maximum(length, 1e-12), 0.0)[:, None]
        return rows, xyz, nrm

    # ------------------------------------------------------------------ one keyframe

    def _colour(self, view: ColourView | None) -> None:
        self._merge_waiting()
        self._settle_old()                                               # voxels that left the window
        if view is None:
            return
        rows, xyz, nrm = self._live()
        self.keyframes += 1
        if len(rows):
            idx, rgb, score = self._samples(view, xyz, nrm)
            r = rows[idx]
            kept = np.take(self._score, r, axis=0)
            worst = np.argmax(kept, axis=1)                              # replace the worst kept sample
            better = score < kept[np.arange(len(r)), worst]
            i, w = r[better], worst[better]
            self._samples_[i, w] = rgb[better]
            self._score[i, w] = score[better]
        if self.keyframes % 10 == 0:
            self._drop_far(view.T_world_cam[:3, 3])

    def _samples(self, view: ColourView, xyz: np.ndarray, nrm: np.ndarray):
        """Visible voxels of a view: their rows (K,), linear RGB x tau (K, 3) and score (K,) (lower is better)."""
        cam, c = self.camera, self.cell
        T = np.asarray(view.T_world_cam, dtype=np.float64)
        P_c = (xyz - T[:3, 3]) @ T[:3, :3]
        z = P_c[:, 2]                                                     # the LiDAR sees all round, the camera
        near = np.flatnonzero((z > getattr(cam, "min_depth", 0.0)) & (np.abs(P_c[:, 0]) <= 1.6 * z)
                              & (np.abs(P_c[:, 1]) <= 1.6 * z))          # a cone: project only what is in it
        P_c = np.take(P_c, near, axis=0)                                  # (a superset of what the camera takes)
        uv, ok = cam.project(P_c)
        idx = np.flatnonzero(ok)
        uv, P_c, idx = np.take(uv, idx, axis=0), np.take(P_c, idx, axis=0), np.take(near, idx)
        z = P_c[:, 2]
        rows, cols = -(-cam.height // c), -(-cam.width // c)
        row = (uv[:, 1] + 0.5).astype(np.int64) // c
        col = (uv[:, 0] + 0.5).astype(np.int64) // c
        cell = row * cols + col
        zbuf = np.full(rows * cols, np.inf)
        np.minimum.at(zbuf, cell, z)                                      # nearest voxel per block
        zbuf = zbuf.reshape(rows, cols)
        front = zbuf[row, col]                                            # every block holds its own voxel
        a, b = self.depth_tolerance
        visible = z <= front + a + b * z                                  # not behind a nearer surface
        ray = P_c / np.linalg.norm(P_c, axis=1, keepdims=True)
        n_c = np.take(nrm, idx, axis=0) @ T[:3, :3]
        has = (n_c[:, 0] != 0.0) | (n_c[:, 1] != 0.0) | (n_c[:, 2] != 0.0)
        cos = np.where(has, np.abs(np.einsum("ki,ki->k", n_c, ray)), 1.0)
        visible &= ~has | (cos >= self.min_cos)
        idx, uv, z, cos = idx[visible], np.compress(visible, uv, axis=0), z[visible], cos[visible]
        rgb = _sample_linear(view.image, self._lut, uv)
        good = np.isfinite(rgb).all(axis=1)
        score = (z / np.maximum(cos, 1e-3)).astype(np.float32)
        return idx[good], np.compress(good, rgb, axis=0) * np.float32(view.inv_exposure), score[good]

    # ------------------------------------------------------------------ the live and settled voxels

    def _settle(self, keys: np.ndarray, samples: np.ndarray, score: np.ndarray) -> None:
        from rocksight.mapping.voxel_map import _key_centres

        n = np.isfinite(score).sum(axis=1)
        seen = n > 0
        if not seen.any():
            return
        keys, n = keys[seen], n[seen]
        samples, score = np.compress(seen, samples, axis=0), np.compress(seen, score, axis=0)
        linear = _median_of_first(np.sort(np.ascontiguousarray(samples.transpose(0, 2, 1)), axis=2), n)   # NaN last
        median_score = _median_of_first(np.sort(score, axis=1)[:, None, :], n)[:, 0]     # inf sorts last

        batch = {"key": keys, "linear": linear, "n": n.astype(np.uint8),
                 "quality": (np.minimum(n, 3) + 1.0 / (1.0 + median_score)).astype(np.float32),
                 "xyz": _key_centres(keys, np.full(len(keys), self.voxel)).astype(np.float32)}
        for table in self._settled:                                       # seen before: the better visit
            if not len(table["key"]) or not len(batch["key"]):
                continue
            i = np.minimum(np.searchsorted(table["key"], batch["key"]), len(table["key"]) - 1)
            found = table["key"][i] == batch["key"]
            if found.any():
                rows = i[found]
                better = batch["quality"][found] > table["quality"][rows]
                for name in ("linear", "n", "quality"):
                    table[name][rows[better]] = batch[name][found][better]
                batch = {name: np.compress(~found, v, axis=0) for name, v in batch.items()}
        self._settled.append(batch)
        while len(self._settled) > 1 and 2 * len(self._settled[-1]["key"]) >= len(self._settled[-2]["key"]):
            b = self._settled.pop()
            a = self._settled[-1]
            order = np.argsort(np.concatenate([a["key"], b["key"]]), kind="stable")
            self._settled[-1] = {name: np.take(np.concatenate([a[name], b[name]]), order, axis=0) for name in a}

    def _drop_far(self, centre: np.ndarray) -> None:
        for j, table in enumerate(self._settled):
            keep = np.linalg.norm(table["xyz"] - centre.astype(np.float32), axis=1) <= self.radius
            if not keep.all():
                self._settled[j] = {k: np.compress(keep, v, axis=0) for k, v in table.items()}

    # ------------------------------------------------------------------ output

    def __len__(self) -> int:
        """Voxels held: live (in the window) and settled."""
        return self.n_live + sum(len(t["key"]) for t in self._settled)

    @property
    def n_live(self) -> int:
        """Voxels in the window (not settled yet)."""
        return len(self._index_key)

    @property
    def nbytes(self) -> int:
        live = sum(a.nbytes for a in (self._key, self._moments, self._samples_, self._score, self._last,
                                      self._index_key, self._index_row))
        return live + sum(a.nbytes for t in self._settled for a in t.values())

    def finish(self) -> None:
        """Colour a pending keyframe and settle every live voxel (``colours`` does this)."""
        view, self._pending = self._pending, None
        self._colour(view)
        self._settle_old(everything=True)

    def result(self, points: np.ndarray) -> ColouredMap:
        """The colours of map points (N, 3, world; each looked up by its voxel)."""
        from rocksight.mapping.voxel_map import voxel_keys

        self.finish()
        points = np.asarray(points, dtype=np.float64)
        linear = np.full((len(points), 3), np.nan, np.float32)
        n = np.zeros(len(points), np.int64)
        if len(points):
            keys = voxel_keys(points, self.voxel)
            order = np.argsort(keys)                    # binary searches in key order stay in cache: ~3x faster
            sorted_keys = np.take(keys, order)
            for table in self._settled:
                if not len(table["key"]):
                    continue
                i = np.empty(len(keys), np.int64)
                i[order] = np.searchsorted(table["key"], sorted_keys)
                i = np.minimum(i, len(table["key"]) - 1)
                found = table["key"][i] == keys
                linear[found] = table["linear"][i[found]]
                n[found] = table["n"][i[found]]
        return ColouredMap(linear, encode_colours(linear, self.gamma), n)

    def colours(self, points: np.ndarray, normals: np.ndarray | None = None) -> np.ndarray | None:
        """(N, 3) uint8 colours of map points (world), or None when no keyframe came."""
        coloured = self.coloured(points, normals)
        return None if coloured is None else coloured.rgb

    def coloured(self, points: np.ndarray, normals: np.ndarray | None = None) -> ColouredMap | None:
        """The :class:`ColouredMap` of map points (``n_views == 0``: no view saw the voxel), or None when no
        keyframe came."""
        if self.keyframes == 0 and self._pending is None:
            return None
        return self.result(points)
