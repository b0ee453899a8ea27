"""The visual map of the photometric update: LiDAR map points with a reference patch (FAST-LIVO2's
visual map, DESIGN §6.1).

Points are chosen from the current scan's (registered) LiDAR points that lie on a
voxel plane: projected into the image, the one with the highest image gradient in
each cell of a ``grid`` x ``grid`` pixel grid that holds no tracked point yet becomes
a visual map point, with the plane's normal and an ``S`` x ``S`` patch of the frame at
every pyramid level as its reference (in exposure-compensated linear intensity).
A point's reference is renewed from a later frame when the view has turned more than
``max_view_angle`` from its reference view or its range changed by more than
``max_scale`` (the affine warp stays small), and a point is dropped when it has
failed as an outlier ``max_failures`` times or has not been seen for ``max_unseen``
frames; the map holds ``max_points`` at most (the oldest go first).
"""

from __future__ import annotations

import numpy as np

from rocksight.mapping.camera_model import PinholeRadTan
from rocksight.mapping.photometric import ImagePyramid, PatchResiduals, bilinear, bilinear_planes

__all__ = ["VisualMap"]


class VisualMap:
    """Visual map points (world frame) with reference patches.

    Parameters
    ----------
    levels : pyramid levels of the reference patches
    patch_store : S, side of the stored reference patch per level (pixels of the level): large enough
        for an 8x8 patch warped by the affine map
    grid : px, cell of the selection grid (one point per cell)
    min_gradient : linear intensity per pixel, the weakest gradient a new point may have
    max_view_angle : rad, and max_scale: when the reference is renewed
    max_failures, max_unseen, max_points : when points are dropped
    """

    def __init__(self, *, levels: int = 3, patch_store: int = 20, grid: int = 32, min_gradient: float = 0.004,
                 max_view_angle: float = np.radians(20.0), max_scale: float = 1.3, max_failures: int = 3,
                 max_unseen: int = 30, max_points: int = 2000, max_depth: float = 30.0):
        self.levels, self.S, self.grid = int(levels), int(patch_store), int(grid)
        self.min_gradient = float(min_gradient)
        self.max_view_angle, self.max_scale = float(max_view_angle), float(max_scale)
        self.max_failures, self.max_unseen, self.max_points = int(max_failures), int(max_unseen), int(max_points)
        self.max_depth = float(max_depth)
        self.points = np.zeros((0, 3))
        self.normals = np.zeros((0, 3))
        self.patches = np.zeros((0, self.levels, self.S, self.S), np.float32)
        self.ref_uv = np.zeros((0, 2))
        self.ref_R = np.zeros((0, 3, 3))
        self.ref_t = np.zeros((0, 3))
        self.failures = np.zeros(0, np.int64)
        self.last_seen = np.zeros(0, np.int64)
        self.frame = 0

    def __len__(self) -> int:
        return len(self.points)

    # ---------------------------------------------------------------- queries

    def visible(self, camera: PinholeRadTan, T_world_cam: np.ndarray, margin: float = 8.0) -> np.ndarray:
        """Indices of the points in front of the camera, inside the image by ``margin`` px, facing it."""
        if not len(self):
            return np.zeros(0, np.int64)
        Pc = (self.points - T_world_cam[:3, 3]) @ T_world_cam[:3, :3]
        uv, ok = camera.project(Pc)
        ok &= (uv[:, 0] >= margin) & (uv[:, 1] >= margin) & (uv[:, 0] <= camera.width - 1 - margin) \
            & (uv[:, 1] <= camera.height - 1 - margin) & (Pc[:, 2] < self.max_depth)
        view = self.points - T_world_cam[:3, 3]
        facing = np.einsum("ki,ki->k", view, self.normals) < -0.2 * np.linalg.norm(view, axis=1)
        return np.flatnonzero(ok & facing)

    def residuals(self, pyramid: ImagePyramid, T_imu_cam: np.ndarray, index: np.ndarray) -> PatchResiduals:
        """The photometric model of the points ``index`` in a frame."""
        return PatchResiduals(pyramid, T_imu_cam, self.points[index], self.normals[index], self.patches[index],
                              self.ref_uv[index], self.ref_R[index], self.ref_t[index])

    # ---------------------------------------------------------------- patches

    def extract(self, pyramid: ImagePyramid, uv: np.ndarray, tau: float) -> np.ndarray:
        """(N, L, S, S) patches ``tau * I`` around pixels ``uv`` (N, 2, level 0) at every level."""
        out = np.empty((len(uv), self.levels, self.S, self.S), np.float32)
        g = np.arange(self.S) - self.S // 2
        for level in range(self.levels):
            c = np.round(uv / 2.0**level + (0.5 / 2.0**level - 0.5))
            u = c[:, 0, None, None] + g[None, None, :]
            v = c[:, 1, None, None] + g[None, :, None]
            out[:, level] = tau * bilinear(pyramid.levels[level], u, v)
        return out

    # ---------------------------------------------------------------- maintenance

    def observe(self, pyramid: ImagePyramid, T_world_cam: np.ndarray, tau: float, index: np.ndarray,
                inlier: np.ndarray) -> None:
        """After a frame's update: ``index`` were tried, ``inlier`` (bool, same length) passed. Counts failures,
        renews references that have turned or scaled too far, drops dead points."""
        self.frame += 1
        index = np.asarray(index, np.int64)
        inlier = np.asarray(inlier, bool)
        self.last_seen[index[inlier]] = self.frame
        self.failures[index[~inlier]] += 1
        good = index[inlier]
        if len(good):
            o = T_world_cam[:3, 3]
            cur = self.points[good] - o
            ref = self.points[good] - self.ref_t[good]
            dc, dr = np.linalg.norm(cur, axis=1), np.linalg.norm(ref, axis=1)
            angle = np.arccos(np.clip(np.einsum("ki,ki->k", cur, ref) / (dc * dr), -1.0, 1.0))
            scale = np.maximum(dc / dr, dr / dc)
            renew = good[(angle > self.max_view_angle) | (scale > self.max_scale)]
            if len(renew):
                Pc = (self.points[renew] - o) @ T_world_cam[:3, :3]
                uv, _ = pyramid.cameras[0].project(Pc)
                patches = self.extract(pyramid, uv, tau)
                ok = np.isfinite(patches).all(axis=(1, 2, 3))
                renew, uv = renew[ok], uv[ok]
                self.patches[renew] = patches[ok]
                self.ref_uv[renew] = uv
                self.ref_R[renew] = T_world_cam[:3, :3]
                self.ref_t[renew] = o
                self.failures[renew] = 0
        dead = (self.failures >= self.max_failures) | (self.frame - self.last_seen > self.max_unseen)
        if dead.any():
            self._keep(~dead)

    def add(self, pyramid: ImagePyramid, T_world_cam: np.ndarray, tau: float, points: np.ndarray,
            normals: np.ndarray) -> int:
        """Add candidates (world (N, 3) with unit normals) in grid cells that hold no visible point; returns
        how many were added."""
        cam = pyramid.cameras[0]
        if not len(points):
            return 0
        Pc = (points - T_world_cam[:3, 3]) @ T_world_cam[:3, :3]
        uv, ok = cam.project(Pc)
        m = self.S // 2 * 2**(self.levels - 1) + 2                      # the coarsest patch must fit
        ok &= (uv[:, 0] >= m) & (uv[:, 1] >= m) & (uv[:, 0] <= cam.width - 1 - m) & (uv[:, 1] <= cam.height - 1 - m)
        ok &= Pc[:, 2] < self.max_depth
        view = points - T_world_cam[:3, 3]
        ok &= np.einsum("ki,ki->k", view, normals) < -0.3 * np.linalg.norm(view, axis=1)   # not grazing
        cand = np.flatnonzero(ok)
        if not len(cand):
            return 0
        _, gx, gy = bilinear_planes(pyramid.stacked[0], uv[cand, 0], uv[cand, 1])   # value, gradients at once
        score = np.nan_to_num(np.hypot(gx, gy), nan=0.0)
        cols = int(np.ceil(cam.width / self.grid))
        cell = (uv[cand, 1] // self.grid).astype(np.int64) * cols + (uv[cand, 0] // self.grid).astype(np.int64)
        vis = self.visible(cam, T_world_cam)
        if len(vis):
            Pv = (self.points[vis] - T_world_cam[:3, 3]) @ T_world_cam[:3, :3]
            uvv, _ = cam.project(Pv)
            taken = (uvv[:, 1] // self.grid).astype(np.int64) * cols + (uvv[:, 0] // self.grid).astype(np.int64)
            free = ~np.isin(cell, taken)
            cand, cell, score = cand[free], cell[free], score[free]
        strong = score >= self.min_gradient
        cand, cell, score = cand[strong], cell[strong], score[strong]
        if not len(cand):
            return 0
        order = np.lexsort((-score, cell))                               # best first within each cell
        first = order[np.r_[True, cell[order][1:] != cell[order][:-1]]]
        new = cand[first]
        patches = self.extract(pyramid, uv[new], tau)
        fine = np.isfinite(patches).all(axis=(1, 2, 3))
        new, patches = new[fine], patches[fine]
        k = len(new)
        self.points = np.concatenate([self.points, points[new]])
        self.normals = np.concatenate([self.normals, normals[new]])
        self.patches = np.concatenate([self.patches, patches])
        self.ref_uv = np.concatenate([self.ref_uv, uv[new]])
        self.ref_R = np.concatenate([self.ref_R, np.broadcast_to(T_world_cam[:3, :3], (k, 3, 3))])
        self.ref_t = np.concatenate([self.ref_t, np.broadcast_to(T_world_cam[:3, 3], (k, 3))])
        self.failures = np.concatenate([self.failures, np.zeros(k, np.int64)])
        self.last_seen = np.concatenate([self.last_seen, np.full(k, self.frame)])
        if len(self) > self.max_points:
            keep = np.zeros(len(self), bool)
            keep[np.argsort(-self.last_seen, kind="stable")[:self.max_points]] = True
            self._keep(keep)
        return k

    def _keep(self, mask: np.ndarray) -> None:
        for name in ("points", "normals", "patches", "ref_uv", "ref_R", "ref_t", "failures", "last_seen"):
            setattr(self, name, getattr(self, name)[mask])
