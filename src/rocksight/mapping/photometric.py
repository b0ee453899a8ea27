"""The photometric update of the ESIKF (paper (2.3)-(2.4), FAST-LIVO2's direct method).

A visual map point ``P_w`` (world, m) carries a reference patch from a reference
frame, in exposure-compensated linear intensity ``tau_ref * I_ref``. In a new frame
with inverse exposure ``tau`` (relative to the first frame's) each of its 8x8 patch
pixels ``u + du`` (``u`` the projection of ``P_w``) gives the residual::

    r = tau * I_k(u + du) - I_ref(u_ref + A du)

where ``A`` (2x2) is the affine warp from the current to the reference image that the
point's plane (normal ``n`` from its voxel) induces: the current pixel's ray meets the
plane and is projected into the reference camera. The whole patch moves with its
centre, so with ``P_c = R_ic^T (R^T (P_w - p) - t_ic)`` (rotation perturbed on the
right, ``T_imu_cam = (R_ic, t_ic)``)::

    dr/d(dtheta, dp) = tau * grad I_k(u + du) . J_proj(P_c) . R_ic^T [ [P_b]x , -R^T ]
    dr/d tau         = I_k(u + du)

Residuals are compared coarse to fine over an image pyramid (a level halves the
image; the patch keeps 8x8 pixels of its level, so it covers 4x the area two levels
up), with a Huber weight per pixel and a patch whose RMS error is far beyond the
others' dropped as an outlier (occluded, specular, a moving shadow). Images are
linearised through the camera's response (``linear = (I / 255)^gamma``, the green
channel of an RGB image) before anything is compared: exposure scales linear
intensity, not the tone-mapped one.

The update runs the iterated Kalman step of :mod:`rocksight.mapping.esikf` on the
pose block and ``tau`` (7 of the 19 error dimensions).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from rocksight.mapping import so3
from rocksight.mapping.camera_model import PinholeRadTan
from rocksight.mapping.state import EXPO, NavState

__all__ = [
    "PATCH",
    "ImagePyramid",
    "PatchResiduals",
    "PhotometricResult",
    "PhotometricUpdate",
    "bilinear",
    "bilinear_planes",
    "linearise_image",
    "patch_offsets",
]

PATCH = 8                      # patch side, pixels of its level
BLOCK = np.r_[0:6, EXPO]       # the error-state indices the camera observes: rotation, position, tau


def patch_offsets(size: int = PATCH) -> np.ndarray:
    """(size^2, 2) pixel offsets (du, dv) of a patch around its centre, row-major."""
    h = (np.arange(size) - (size - 1) / 2.0)
    dv, du = np.meshgrid(h, h, indexing="ij")
    return np.column_stack([du.ravel(), dv.ravel()])


def linearise_image(image: np.ndarray, gamma: float) -> np.ndarray:
    """(H, W) float32 linear intensity in [0, 1] of a uint8 image: its green channel if RGB (the one with
    most of the luminance; one channel keeps the model exact: an exposure change scales it by exactly the
    exposure ratio); NaN where clipped (near 0 or 255 nothing is known about the radiance)."""
    image = np.asarray(image)
    grey = image[:, :, 1] if image.ndim == 3 else image
    lut = ((np.arange(256) / 255.0) ** gamma).astype(np.float32)
    lut[:3] = np.nan
    lut[252:] = np.nan
    return np.take(lut, grey)                                        # np.take: faster than lut[grey]


def _bilinear_taps(u: np.ndarray, v: np.ndarray, h: int, w: int, dtype):
    """Where bilinear samples of an (h, w) image at ``u, v`` fall: ``inside`` (bool), the flat index of the
    top-left tap ``i`` (int64; 0 outside), and the fractions ``fu, fv`` (float32 for float32 images)."""
    inside = (u >= 0) & (v >= 0) & (u <= w - 1) & (v <= h - 1)
    u = np.where(inside, u, 0.0)
    v = np.where(inside, v, 0.0)
    u0 = np.minimum(u.astype(np.int64), w - 2)                       # u >= 0: truncation is floor
    v0 = np.minimum(v.astype(np.int64), h - 2)
    fu, fv = u - u0, v - v0
    if dtype == np.float32:                                          # float32 images: float32 arithmetic
        fu, fv = fu.astype(np.float32), fv.astype(np.float32)
    return inside, v0 * w + u0, fu, fv


def bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``img`` ((H, W) or (H, W, C)) at pixel coordinates ``u, v`` (any equal shapes;
    pixel centres at integers): shape ``u.shape`` (+ (C,)); NaN outside the image (and wherever a NaN pixel
    takes part)."""
    h, w = img.shape[:2]
    inside, i, fu, fv = _bilinear_taps(u, v, h, w, img.dtype)
    flat = img.reshape((h * w,) + img.shape[2:])
    if img.ndim == 3:
        fu, fv, inside = fu[..., None], fv[..., None], inside[..., None]
    take = lambda k: np.take(flat, k, axis=0)                        # np.take: several times a fancy index's speed
    out = ((1 - fv) * ((1 - fu) * take(i) + fu * take(i + 1))
           + fv * ((1 - fu) * take(i + w) + fu * take(i + w + 1)))
    np.copyto(out, np.nan, where=~np.broadcast_to(inside, out.shape))
    return out


def bilinear_planes(planes: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """:func:`bilinear` of a channel-first stack ``planes`` (C, H, W): shape (C,) + ``u.shape``.

    The same samples as ``bilinear(np.moveaxis(planes, 0, -1), u, v)`` moved to the front; the planes
    keep every arithmetic step on contiguous rows (a trailing axis of 3 makes numpy's loops slow)."""
    c, h, w = planes.shape
    inside, i, fu, fv = _bilinear_taps(u, v, h, w, planes.dtype)
    flat = planes.reshape(c, h * w)
    take = lambda k: np.take(flat, k, axis=1)
    out = ((1 - fv) * ((1 - fu) * take(i) + fu * take(i + 1))
           + fv * ((1 - fu) * take(i + w) + fu * take(i + w + 1)))
    np.copyto(out, np.nan, where=~np.broadcast_to(inside, out.shape))
    return out


class ImagePyramid:
    """Linear grey levels (level 0 the image, each next one 2x2-averaged) with their central-difference
    gradients, and the camera at each level."""

    def __init__(self, grey: np.ndarray, camera: PinholeRadTan, levels: int = 3):
        self.levels, self.cameras, self.grad_u, self.grad_v, self.stacked = [], [], [], [], []
        img = np.asarray(grey, dtype=np.float32)
        for level in range(levels):
            if level:
                h, w = (img.shape[0] // 2) * 2, (img.shape[1] // 2) * 2
                img = 0.25 * (img[0:h:2, 0:w:2] + img[1:h:2, 0:w:2] + img[0:h:2, 1:w:2] + img[1:h:2, 1:w:2])
            stacked = np.empty((3,) + img.shape, np.float32)             # one gather for value and gradient
            stacked[0] = img
            gu, gv = stacked[1], stacked[2]                               # views (NaN where no central difference)
            gu[:, [0, -1]] = np.nan
            gv[[0, -1], :] = np.nan
            np.subtract(img[:, 2:], img[:, :-2], out=gu[:, 1:-1])
            gu[:, 1:-1] *= 0.5
            np.subtract(img[2:, :], img[:-2, :], out=gv[1:-1, :])
            gv[1:-1, :] *= 0.5
            self.levels.append(img)
            self.grad_u.append(gu)
            self.grad_v.append(gv)
            self.stacked.append(stacked)
            self.cameras.append(camera.scaled(0.5**level))


def _cam_points(state: NavState, T_imu_cam: np.ndarray, P_w: np.ndarray):
    """Body (N, 3) and camera (N, 3) coordinates of world points at the state's pose."""
    P_b = (P_w - state.p) @ state.R
    P_c = (P_b - T_imu_cam[:3, 3]) @ T_imu_cam[:3, :3]
    return P_b, P_c


def affine_warps(camera: PinholeRadTan, T_world_cam: np.ndarray, P_w: np.ndarray, normal_w: np.ndarray,
                 uv: np.ndarray, ref_R_wc: np.ndarray, ref_t_wc: np.ndarray, ref_camera: PinholeRadTan) -> np.ndarray:
    """(N, 2, 2) ``A = d u_ref / d u`` at each point: current pixels ``uv`` (N, 2) and their neighbours one pixel
    along u and v, through the point's plane, into its reference camera ((N, 3, 3), (N, 3) world poses)."""
    n = len(P_w)
    px = np.concatenate([uv, uv + [1.0, 0.0], uv + [0.0, 1.0]])
    rays = camera.unproject(px) @ T_world_cam[:3, :3].T                 # world directions
    o = T_world_cam[:3, 3]
    nn = np.tile(normal_w, (3, 1))
    Pq = np.tile(P_w, (3, 1))
    denom = np.einsum("ki,ki->k", rays, nn)
    denom = np.where(np.abs(denom) < 1e-9, 1e-9, denom)
    X = o + rays * (np.einsum("ki,ki->k", Pq - o, nn) / denom)[:, None]   # ray-plane intersections
    Rr, tr = np.tile(ref_R_wc, (3, 1, 1)), np.tile(ref_t_wc, (3, 1))
    Xc = np.matmul((X - tr)[:, None, :], Rr)[:, 0]                      # into each reference camera
    ur, _ = ref_camera.project(Xc)
    ur = ur.reshape(3, n, 2)
    return np.stack([ur[1] - ur[0], ur[2] - ur[0]], axis=2)


@dataclass(frozen=True, eq=False)
class PatchLinearisation:
    """Residuals (M,), Jacobian (M, 7) w.r.t. (dtheta, dp, dtau), the point of each residual (M,), its
    patch's RMS residual (K,) per point index, and the points taking part (K,)."""

    residuals: np.ndarray
    H: np.ndarray
    point: np.ndarray
    rms: np.ndarray
    points: np.ndarray


class PatchResiduals:
    """The photometric residuals of a set of visual map points in one frame.

    Parameters
    ----------
    pyramid : the current frame's :class:`ImagePyramid`
    T_imu_cam : (4, 4) camera (optical) into the body frame
    points, normals : (N, 3) world positions (m) and unit plane normals of the visual map points
    ref_patches : (N, L, S, S) float32 reference patches, ``tau_ref * I_ref`` around ``ref_uv`` at each level
        (patch pixel (i, j) is level-l pixel ``round(ref_uv / 2^l) + (j, i) - S // 2``)
    ref_uv : (N, 2) reference pixels, level 0
    ref_R_wc, ref_t_wc : (N, 3, 3), (N, 3) reference camera poses in the world
    """

    def __init__(self, pyramid: ImagePyramid, T_imu_cam: np.ndarray, points: np.ndarray, normals: np.ndarray,
                 ref_patches: np.ndarray, ref_uv: np.ndarray, ref_R_wc: np.ndarray, ref_t_wc: np.ndarray):
        self.pyr = pyramid
        self.T_imu_cam = np.asarray(T_imu_cam, dtype=np.float64)
        self.points, self.normals = points, normals
        self.ref_patches, self.ref_uv = ref_patches, ref_uv
        self.ref_R_wc, self.ref_t_wc = ref_R_wc, ref_t_wc
        self.offsets = patch_offsets()
        self._ref_cache: tuple[np.ndarray | None, dict[int, np.ndarray]] = (None, {})

    def warps(self, state: NavState) -> np.ndarray:
        """(N, 2, 2) affine warps at the state's pose (NaN where a point does not project)."""
        cam0 = self.pyr.cameras[0]
        _, P_c = _cam_points(state, self.T_imu_cam, self.points)
        uv, valid = cam0.project(P_c)
        T_wc = state.T_world_body @ self.T_imu_cam
        A = affine_warps(cam0, T_wc, self.points, self.normals, uv, self.ref_R_wc, self.ref_t_wc, cam0)
        A[~valid] = np.nan
        return A

    def reference_values(self, level: int, A: np.ndarray) -> np.ndarray:
        """(N, 64) reference intensities at ``u_ref + A du`` for the patch offsets at ``level`` (kept for the
        same warps ``A``: they do not depend on the state)."""
        warps, cache = self._ref_cache
        if warps is not A:
            cache = {}
            self._ref_cache = (A, cache)
        if level not in cache:
            cache[level] = self._reference_values(level, A)
        return cache[level]

    def _reference_values(self, level: int, A: np.ndarray) -> np.ndarray:
        S = self.ref_patches.shape[-1]
        c = self.ref_uv / 2.0**level + (0.5 / 2.0**level - 0.5)          # reference pixel at the level
        frac = c - np.round(c)
        du, dv = self.offsets[:, 0], self.offsets[:, 1]                     # A du per component, (N, 64) each
        u = (du * A[:, 0, 0, None] + dv * A[:, 0, 1, None]) + (frac[:, 0, None] + S // 2)
        v = (du * A[:, 1, 0, None] + dv * A[:, 1, 1, None]) + (frac[:, 1, None] + S // 2)
        N = len(A)
        patch = self.ref_patches[:, level]
        # bilinear inside each point's own patch (flattened: every point's patch side by side)
        inside = (u >= 0) & (v >= 0) & (u <= S - 1) & (v <= S - 1)
        u = np.where(inside, u, 0.0)
        v = np.where(inside, v, 0.0)
        u0 = np.minimum(np.floor(u).astype(np.int64), S - 2)
        v0 = np.minimum(np.floor(v).astype(np.int64), S - 2)
        fu, fv = u - u0, v - v0
        flat = patch.reshape(N * S * S)
        base = v0 * S + u0 + (S * S) * np.arange(N)[:, None]              # into all the patches side by side
        g = lambda k: np.take(flat, base + k)
        out = (1 - fv) * ((1 - fu) * g(0) + fu * g(1)) + fv * ((1 - fu) * g(S) + fu * g(S + 1))
        return np.where(inside, out, np.nan)

    def patch_ratios(self, state: NavState, level: int, A: np.ndarray) -> np.ndarray:
        """(N,) per point ``sum I_ref / sum I_k`` over the patch pixels both images have: the inverse exposure
        that makes the patch's mean match (NaN where not seen). A patch mean hardly moves with a sub-pixel
        misalignment, and a ratio of sums has no regression dilution (the least-squares tau of
        ``tau I_k - I_ref`` shrinks towards 0 by the share of I_k's variance that is noise or misalignment,
        a bias that the references of new points then carry on, frame after frame)."""
        _, P_c = _cam_points(state, self.T_imu_cam, self.points)
        uv, valid = self.pyr.cameras[level].project(P_c)
        I = bilinear(self.pyr.levels[level], uv[:, None, 0] + self.offsets[None, :, 0],
                     uv[:, None, 1] + self.offsets[None, :, 1])
        ref = self.reference_values(level, A)
        both = np.isfinite(I) & np.isfinite(ref) & valid[:, None]
        num = np.where(both, ref, 0.0).sum(axis=1)
        den = np.where(both, I, 0.0).sum(axis=1)
        return np.where((both.sum(axis=1) >= 0.75 * I.shape[1]) & (den > 0), num / np.maximum(den, 1e-12), np.nan)

    def evaluate(self, state: NavState, level: int, A: np.ndarray, *, jacobian: bool = True):
        """Per point (N, 64) residuals, and (N, 64, 7) Jacobians, at ``level`` with warps ``A`` held fixed."""
        if not jacobian:
            return self.parts(state, level, A, jacobian=False)[0], None
        r, I, gu, gv, du_dx = self.parts(state, level, A)
        tau = state.inv_exposure
        H = np.empty(r.shape + (7,))
        H[..., :6] = tau * (gu[..., None] * du_dx[:, None, 0, :] + gv[..., None] * du_dx[:, None, 1, :])
        H[..., 6] = I
        return r, H

    def parts(self, state: NavState, level: int, A: np.ndarray, *, jacobian: bool = True):
        """The factors of :meth:`evaluate`: residuals r, intensities I and gradients gu, gv (N, 64 each) and
        ``d uv / d(dtheta, dp)`` (N, 2, 6); the Jacobian row of a pixel is ``[tau (gu, gv) du_dx, I]``."""
        cam = self.pyr.cameras[level]
        P_b, P_c = _cam_points(state, self.T_imu_cam, self.points)
        uv, J_proj, valid = cam.project_jacobian(P_c)
        u = uv[:, None, 0] + self.offsets[None, :, 0]
        v = uv[:, None, 1] + self.offsets[None, :, 1]
        if not jacobian:                                              # sampled in float32, the algebra in float64
            I = bilinear(self.pyr.levels[level], u, v).astype(np.float64)
        else:
            I, gu, gv = bilinear_planes(self.pyr.stacked[level], u, v).astype(np.float64)
        ref = self.reference_values(level, A)
        r = state.inv_exposure * I - ref
        r[~valid] = np.nan
        if not jacobian:
            return r, I, None, None, None
        R_ic = self.T_imu_cam[:3, :3]
        # d P_c / d(dtheta, dp) = R_ic^T [ [P_b]x , -R^T ]
        dPc = np.concatenate([R_ic.T @ so3.hat(P_b), np.broadcast_to(-(R_ic.T @ state.R.T), (len(P_b), 3, 3))],
                             axis=2)
        return r, I, gu, gv, J_proj @ dPc


@dataclass(frozen=True, eq=False)
class PhotometricResult:
    """Posterior state and covariance, iterations run, the points kept as inliers (indices), the patches'
    RMS residual (N,) at the end (NaN where not seen), and the mean normalised squared residual."""

    state: NavState
    P: np.ndarray
    iterations: int
    inliers: np.ndarray
    rms: np.ndarray
    nis: float


class PhotometricUpdate:
    """Coarse-to-fine iterated ESIKF update of pose and inverse exposure from patch residuals.

    Parameters
    ----------
    levels : pyramid levels used, coarse to fine (3: levels 2, 1, 0)
    iterations : Gauss-Newton iterations per level at most
    pixel_sigma : linear-intensity noise of one patch pixel (image in [0, 1])
    huber : pixel residuals beyond this many sigmas are down-weighted (Huber)
    outlier_factor : a patch whose RMS residual exceeds this times the median patch's (and 3 sigma) is dropped
    min_points : fewer inlier patches: no update
    tolerance : (rad, m) steps below both end a level
    exposure_from_means : after the iterations, tau is the median over the inlier patches of their mean ratio
        (:meth:`PatchResiduals.patch_ratios`) instead of the joint least-squares value
    """

    def __init__(self, *, levels: int = 3, iterations: int = 4, pixel_sigma: float = 0.01, huber: float = 2.0,
                 outlier_factor: float = 3.0, min_points: int = 10, tolerance: tuple[float, float] = (1e-4, 1e-4),
                 exposure_from_means: bool = True):
        self.levels = int(levels)
        self.iterations = int(iterations)
        self.pixel_sigma = float(pixel_sigma)
        self.huber = float(huber)
        self.outlier_factor = float(outlier_factor)
        self.min_points = int(min_points)
        self.tolerance = tuple(float(t) for t in tolerance)
        self.exposure_from_means = bool(exposure_from_means)

    def update(self, prior: NavState, P: np.ndarray, residuals: PatchResiduals) -> PhotometricResult:
        P = np.asarray(P, dtype=np.float64)
        P_bb = P[np.ix_(BLOCK, BLOCK)]
        P_cols = P[:, BLOCK]
        x = prior
        A_info, S = np.zeros((7, 7)), np.eye(7)
        total, nis = 0, float("nan")
        inliers = np.zeros(0, np.int64)
        rms = np.full(len(residuals.points), np.nan)
        used = False
        warps = residuals.warps(prior)                                   # the warps at the prior (they vary slowly)
        for level in range(self.levels - 1, -1, -1):
            for _ in range(self.iterations):
                r, I, gu, gv, du_dx = residuals.parts(x, level, warps)
                ok = np.isfinite(r) & np.isfinite(gu) & np.isfinite(gv)    # the Jacobian row is finite
                counts = ok.sum(axis=1)
                rms = np.sqrt(np.nansum(np.where(ok, r, 0.0)**2, axis=1) / np.maximum(counts, 1))
                seen = counts >= 0.75 * r.shape[1]
                rms[~seen] = np.nan
                if seen.sum() < self.min_points:
                    break
                gate = max(self.outlier_factor * np.median(rms[seen]), 3.0 * self.pixel_sigma)
                inlier = seen & (rms <= gate)                            # patch outliers
                inliers = np.flatnonzero(inlier)
                if len(inliers) < self.min_points:
                    break
                A_info, b, nis = self._normal_equations(r[inlier], I[inlier], gu[inlier], gv[inlier],
                                                        du_dx[inlier], ok[inlier], x.inv_exposure)
                dx0 = x.boxminus(prior)
                S = np.linalg.inv(np.eye(7) + P_bb @ A_info)
                AS = A_info @ S
                step = -P_cols @ (b - AS @ (P_bb @ b)) - dx0 + P_cols @ (AS @ dx0[BLOCK])
                x = x.boxplus(step)
                total += 1
                used = True
                if np.linalg.norm(step[0:3]) < self.tolerance[0] and np.linalg.norm(step[3:6]) < self.tolerance[1]:
                    break
        if not used:
            return PhotometricResult(prior, P, 0, np.zeros(0, np.int64), rms, float("nan"))
        if self.exposure_from_means:
            # the exposure from the inlier patches' mean ratios at the final pose (see patch_ratios)
            ratios = residuals.patch_ratios(x, 0, warps)[inliers]
            ratios = ratios[np.isfinite(ratios)]
            if len(ratios) >= self.min_points:
                x = replace(x, inv_exposure=float(np.median(ratios)))
        P_post = P - P_cols @ (A_info @ S) @ P_cols.T
        return PhotometricResult(x, 0.5 * (P_post + P_post.T), total, inliers, rms, nis)

    def _normal_equations(self, r, I, gu, gv, du_dx, ok, tau):
        """``A = sum w h h^T`` (7, 7), ``b = sum w h r`` (7,) and the mean normalised squared residual over the
        pixels ``ok`` (N, 64), Huber-weighted, without forming the (M, 7) Jacobian: the row of a pixel is
        ``h = [tau g^T D, I]`` with its gradient g = (gu, gv) and its point's ``D = du_dx`` (2, 6), so the
        pose block sums ``D^T (sum w g g^T) D`` over the points."""
        sigma2 = self.pixel_sigma**2
        r0, I0 = np.where(ok, r, 0.0), np.where(ok, I, 0.0)
        a = np.abs(r0) / self.pixel_sigma
        w = np.minimum(self.huber / np.maximum(a, 1e-12), 1.0) / sigma2      # Huber: 1 within, huber / a beyond
        w *= ok
        gu0, gv0 = np.where(ok, gu, 0.0), np.where(ok, gv, 0.0)
        wu, wv, wI = w * gu0, w * gv0, w * I0
        G = np.array([[(wu * gu0).sum(axis=1), (wu * gv0).sum(axis=1)],
                      [(wu * gv0).sum(axis=1), (wv * gv0).sum(axis=1)]])          # (2, 2, N)
        gI = np.array([(wu * I0).sum(axis=1), (wv * I0).sum(axis=1)])             # (2, N)
        gr = np.array([(wu * r0).sum(axis=1), (wv * r0).sum(axis=1)])
        A = np.empty((7, 7))
        A[:6, :6] = tau**2 * np.einsum("nai,abn,nbj->ij", du_dx, G, du_dx)
        A[:6, 6] = A[6, :6] = tau * np.einsum("nai,an->i", du_dx, gI)
        A[6, 6] = (wI * I0).sum()
        b = np.empty(7)
        b[:6] = tau * np.einsum("nai,an->i", du_dx, gr)
        b[6] = (wI * r0).sum()
        nis = float((r0**2).sum() / sigma2 / max(int(ok.sum()), 1))
        return A, b, nis
