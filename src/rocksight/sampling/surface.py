"""The surface the sampler's tip meets: RANSAC plane in the footprint ROI (paper 2.18-2.20).

The ROI is a ball of the sampler's contact-footprint radius around the
candidate (the normal that matters is the one under the tip, not a wider
average); it grows, up to twice the footprint, only when it holds fewer than
``min_points`` points (a sparse LiDAR-like cloud). The plane's normal is
oriented towards the sensor with the view ray (camera centre - point), which is
right anywhere in the image, unlike the optical axis Z_cam of (2.20). The
sampling point is where the view ray through the candidate meets the fitted
plane: the plane averages the depth noise of the whole footprint, and "where
the ray meets the surface" is what a depth sensor measures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rocksight.geometry.ransac import PlaneFit, fit_plane_ransac

__all__ = ["SurfacePatch", "surface_at"]


@dataclass(frozen=True, eq=False)
class SurfacePatch:
    """The local surface at a candidate, or why there is none.

    Attributes
    ----------
    ok : bool
    reason : str
        "" when ok, else "too_few_points" or "too_rough".
    point : (3,) float64, metres, cloud frame (NaN when not ok)
    normal : (3,) float64, unit, outward (towards the sensor)
    roi_radius : float, metres
    roi_points : int
    inlier_ratio : float
    rms : float, metres
    """

    ok: bool
    reason: str
    point: np.ndarray
    normal: np.ndarray
    roi_radius: float
    roi_points: int
    inlier_ratio: float
    rms: float
    detail: str = ""


def surface_at(
    xyz: np.ndarray,
    center: np.ndarray,
    camera_centre: np.ndarray,
    *,
    footprint_radius: float,
    threshold: float,
    iterations: int,
    min_inlier_ratio: float,
    min_points: int,
    rng: np.random.Generator,
) -> SurfacePatch:
    """Fit the plane under the sampler at ``center``.

    Parameters
    ----------
    xyz : (N, 3) float64, metres
        Points of the rock cluster (cloud frame).
    center : (3,) float64
        The candidate (or the temporally filtered) sampling point.
    camera_centre : (3,) float64
        Sensor origin in the same frame, for the view ray.
    footprint_radius, threshold : float, metres
    iterations : int
    min_inlier_ratio : float
    min_points : int
    rng : numpy.random.Generator
    """
    center = np.asarray(center, dtype=np.float64)
    camera_centre = np.asarray(camera_centre, dtype=np.float64)
    nan3 = np.full(3, np.nan)
    d2 = np.einsum("ij,ij->i", xyz - center, xyz - center)
    radius = float(footprint_radius)
    roi = d2 <= radius * radius
    if roi.sum() < min_points and len(d2) >= min_points:
        needed = float(np.sqrt(np.partition(d2, min_points - 1)[min_points - 1]))
        radius = min(max(radius, needed), 2.0 * footprint_radius)
        roi = d2 <= radius * radius
    n_roi = int(roi.sum())
    if n_roi < max(3, min_points):
        return SurfacePatch(False, "too_few_points", nan3, nan3, radius, n_roi, 0.0, float("nan"),
                            f"{n_roi} points within {radius * 100:.1f} cm (need {min_points})")
    plane: PlaneFit = fit_plane_ransac(xyz[roi], threshold, iterations=iterations, rng=rng)
    if plane.inlier_ratio < min_inlier_ratio:
        return SurfacePatch(False, "too_rough", nan3, nan3, radius, n_roi, plane.inlier_ratio, plane.rms,
                            f"RANSAC inlier ratio {plane.inlier_ratio:.2f} < {min_inlier_ratio:.2f} "
                            f"at tau = {threshold * 1000:.1f} mm")
    normal = plane.normal
    ray = center - camera_centre
    ray_len = float(np.linalg.norm(ray))
    if ray_len > 0 and normal @ ray > 0:
        normal = -normal  # outward: from the rock towards the sensor
    elif ray_len == 0 and normal[2] > 0:
        normal = -normal
    # The view ray through the candidate meets the fitted plane here.
    point = center - plane.distance(center[None, :])[0] * plane.normal
    if ray_len > 0:
        u = ray / ray_len
        cos = float(normal @ u)
        if abs(cos) > 0.2:
            t = -(normal @ camera_centre + plane.offset * np.sign(normal @ plane.normal)) / cos
            hit = camera_centre + t * u
            if np.linalg.norm(hit - center) <= radius:
                point = hit
    return SurfacePatch(True, "", point, normal, radius, n_roi, plane.inlier_ratio, plane.rms)
