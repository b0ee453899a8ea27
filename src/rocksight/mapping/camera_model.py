"""The mapper's camera: pinhole with radial-tangential distortion (DESIGN §6.1, calibration.yaml).

Projection of camera-frame (optical: z forward) points, OpenCV's ``k1 k2 p1 p2`` model::

    x = X/Z, y = Y/Z, r^2 = x^2 + y^2
    x' = x (1 + k1 r^2 + k2 r^4) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y' = y (1 + k1 r^2 + k2 r^4) + p1 (r^2 + 2 y^2) + 2 p2 x y
    u = fx x' + cx,  v = fy y' + cy

with its analytic 2x3 Jacobian ``d(u, v)/d(X, Y, Z)`` (the photometric update's chain
rule) and unprojection by Gauss-Newton on the distortion (a few iterations, exact to
~1e-12 for the mild distortion of a real lens).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rocksight.io.sequences.base import CameraCalibration

__all__ = ["PinholeRadTan"]


@dataclass(frozen=True)
class PinholeRadTan:
    """Intrinsics ``(fx, fy, cx, cy)`` in pixels, distortion ``(k1, k2, p1, p2)``, image size in pixels."""

    fx: float
    fy: float
    cx: float
    cy: float
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    width: int = 640
    height: int = 480
    min_depth: float = 0.05  # m, points nearer (or behind) are not projected

    @classmethod
    def from_calibration(cls, calib: CameraCalibration) -> PinholeRadTan:
        fx, fy, cx, cy = (float(v) for v in calib.intrinsics)
        k1, k2, p1, p2 = (float(v) for v in calib.distortion)
        return cls(fx, fy, cx, cy, k1, k2, p1, p2, int(calib.width), int(calib.height))

    def scaled(self, factor: float) -> PinholeRadTan:
        """The same lens at an image ``factor`` times the size (a pyramid level: factor 1/2^l).

        Pixel centres map as ``u' = factor (u + 0.5) - 0.5``.
        """
        f = float(factor)
        return PinholeRadTan(self.fx * f, self.fy * f, f * (self.cx + 0.5) - 0.5, f * (self.cy + 0.5) - 0.5,
                             self.k1, self.k2, self.p1, self.p2, max(round(self.width * f), 1),
                             max(round(self.height * f), 1), self.min_depth)

    # ---------------------------------------------------------------- distortion

    def _distort(self, xy: np.ndarray, jacobian: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """Distorted normalised coordinates (N, 2) and their Jacobian (N, 2, 2) w.r.t. ``xy`` (or None)."""
        x, y = xy[:, 0], xy[:, 1]
        k1, k2, p1, p2 = self.k1, self.k2, self.p1, self.p2
        r2 = x * x + y * y
        radial = 1.0 + k1 * r2 + k2 * r2 * r2
        d_radial = 2.0 * (k1 + 2.0 * k2 * r2)                    # d radial / d(r^2) x 2: times x or y
        out = np.column_stack([x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
                               y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y])
        if not jacobian:
            return out, None
        J = np.empty((len(xy), 2, 2))
        J[:, 0, 0] = radial + x * x * d_radial + 2 * p1 * y + 6 * p2 * x
        J[:, 0, 1] = x * y * d_radial + 2 * p1 * x + 2 * p2 * y
        J[:, 1, 0] = x * y * d_radial + 2 * p1 * x + 2 * p2 * y
        J[:, 1, 1] = radial + y * y * d_radial + 6 * p1 * y + 2 * p2 * x
        return out, J

    # ---------------------------------------------------------------- projection

    def project(self, points_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2) (u, v; pixel centres at integers) of camera-frame points (N, 3), m, and (N,) bool:
        in front of the camera and inside the image."""
        uv, _, valid = self._project(np.asarray(points_cam, dtype=np.float64), jacobian=False)
        return uv, valid

    def project_jacobian(self, points_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixels (N, 2), ``d(u, v)/d(X, Y, Z)`` (N, 2, 3) in px/m, and (N,) bool valid."""
        return self._project(np.asarray(points_cam, dtype=np.float64), jacobian=True)

    def _project(self, P: np.ndarray, *, jacobian: bool):
        z = P[:, 2]
        front = z > self.min_depth
        iz = 1.0 / np.where(front, z, 1.0)
        xy = P[:, :2] * iz[:, None]
        # beyond |x|,|y| < 1.5 the polynomial folds back: such rays are not in a real lens's image
        sane = front & (np.abs(xy) < 1.5).all(axis=1)
        d, Jd = self._distort(xy, jacobian)
        uv = np.column_stack([self.fx * d[:, 0] + self.cx, self.fy * d[:, 1] + self.cy])
        valid = sane & (uv[:, 0] > -0.5) & (uv[:, 0] < self.width - 0.5) & (uv[:, 1] > -0.5) & \
            (uv[:, 1] < self.height - 0.5)
        if not jacobian:
            return uv, None, valid
        Jn = np.zeros((len(P), 2, 3))                             # d(x, y) / d(X, Y, Z)
        Jn[:, 0, 0] = iz
        Jn[:, 1, 1] = iz
        Jn[:, 0, 2] = -xy[:, 0] * iz
        Jn[:, 1, 2] = -xy[:, 1] * iz
        J = np.array([self.fx, self.fy])[None, :, None] * (Jd @ Jn)
        return uv, J, valid

    def unproject(self, uv: np.ndarray, iterations: int = 8) -> np.ndarray:
        """Normalised rays (N, 3) with z = 1 through pixels (N, 2): Gauss-Newton on the distortion."""
        uv = np.asarray(uv, dtype=np.float64)
        target = np.column_stack([(uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy])
        xy = target.copy()
        for _ in range(iterations):
            d, J = self._distort(xy)
            xy = xy + np.linalg.solve(J, (target - d)[:, :, None])[:, :, 0]
        return np.column_stack([xy, np.ones(len(xy))])
