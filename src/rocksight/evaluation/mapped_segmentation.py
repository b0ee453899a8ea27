"""Segmentation on the mapped cloud against the same scene simulated directly (issue 8's target).

The question: does the rock segmentation of the *map* of a traverse (what a
robot has) score like the segmentation of the scene simulator's own coloured
cloud of the same place (what the segmenter was built and scored on)? Both
clouds cover the same region, the arm's work radius around the robot's final
pose (2.7), of the same mesh, and are segmented with the same config and the
gravity-aligned world's "up" (``cloud_frame``):

* **mapped**: the map (``rocksight map``'s output, in the odometry's world
  frame) cropped at the estimated final body position; each point's truth is
  the class of its nearest true mesh face, after the trajectory's SE(3)
  alignment to the ground truth (:func:`label_by_mesh`);
* **direct**: the scene simulator's LiDAR (its scan pattern, range noise) cast
  from the traverse's own LiDAR poses, coloured by its camera model
  (sun from the sequence's lighting stream, shadows, sky, exposure),
  made as the scene simulator makes a scene's cloud (``n_points`` over the
  whole scene, density equalised), cropped to the same sphere in the scene
  frame and subsampled to the mapped crop's point count
  (:func:`direct_cloud`): the two differ in how the points were made (sensor
  noise, averaging, colour), not in where they are or how many. Its truth is
  the hit face's class.

The segmenter depends on density: the scene simulator's own density here
(100k points over the traverse's views, 0.55 cm spacing in the crop, 1 cm
noise) segments at 86-90 % where 0.7-1.2 cm spacing gives 93-98 % on the same
crop (``match_count=False`` measures it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rocksight.cloud import ColoredCloud

__all__ = ["CropComparison", "compare_crops", "direct_cloud", "label_by_mesh", "segment_and_score"]


def label_by_mesh(xyz_map: np.ndarray, T_scene_map: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                  semantic: np.ndarray, rock_class: int) -> tuple[np.ndarray, np.ndarray]:
    """True rock labels of map points: the class of the nearest mesh face.

    Parameters
    ----------
    xyz_map : (N, 3) m, points in the map frame
    T_scene_map : (4, 4) map frame -> scene frame (the trajectory alignment)
    vertices, faces, semantic : the scene mesh (V, 3) m, (F, 3), per-face class (F,)
    rock_class : the class id of rock

    Returns
    -------
    label : (N,) uint8, 1 rock; distance : (N,) m to the mesh
    """
    from rocksight.evaluation.mapping import point_mesh_distances

    T = np.asarray(T_scene_map, dtype=np.float64)
    xyz = np.asarray(xyz_map, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
    distance, face = point_mesh_distances(xyz, vertices, faces)
    return (np.asarray(semantic)[face] == rock_class).astype(np.uint8), distance


def _viewpoints_from_poses(T_world_lidar: np.ndarray):
    """Scene-simulator viewpoints (position, yaw, pitch of the sensor's +x) of LiDAR poses (K, 4, 4)."""
    from rocksight.simulation.lidar import Viewpoint

    forward = T_world_lidar[:, :3, 0]
    yaw = np.arctan2(forward[:, 1], forward[:, 0])
    pitch = np.arcsin(np.clip(forward[:, 2], -1.0, 1.0))
    return [Viewpoint(tuple(map(float, T[:3, 3])), float(a), float(b)) for T, a, b in zip(T_world_lidar, yaw, pitch)]


def direct_cloud(sequence, centre: np.ndarray, radius: float, *, n_points: int | None = None,
                 crop_points: int | None = None, seed: int = 0,
                 views_per_second: float = 2.0) -> tuple[ColoredCloud, np.ndarray]:
    """The scene simulator's coloured cloud of a traverse's scene, cropped within ``radius`` of ``centre``.

    It is made as :func:`~rocksight.simulation.scenarios.simulate_scene` makes a scene's cloud (the
    scene spec's scan pattern, range noise, ``n_points`` over the whole scene with its density
    equalisation, camera offset and calibration error, shading), with the traverse's mesh and its
    LiDAR poses as the viewpoints, then cropped: the density is the scene simulator's own.

    Parameters
    ----------
    sequence : a :class:`~rocksight.simulation.sequence.SimulatedSequence` (its world: mesh, trajectory)
    centre : (3,) m, scene frame, the crop centre (the robot's final body position)
    radius : m, the crop radius
    n_points : points of the whole simulated cloud before the crop (default: the scene spec's)
    crop_points : subsample the crop to this many points (density equalised as the scene spec says),
        e.g. the mapped crop's count; a crop holding fewer is scanned again with proportionally more
        points (at most 20 x); default: no subsampling
    seed : the scan's and shading's random streams
    views_per_second : LiDAR poses of the traverse used as viewpoints, per second of the sequence

    Returns
    -------
    cloud : ColoredCloud, xyz (M, 3) m (with the scene spec's range noise), rgb (M, 3) uint8
    label : (M,) uint8, 1 rock (the hit face's class)
    """
    from rocksight.simulation.lidar import scan
    from rocksight.simulation.scenarios import camera_samples, subsample_map
    from rocksight.simulation.scenes import Semantic
    from rocksight.simulation.shading import draw_lighting, shade_points

    spec, world = sequence.spec, sequence.world
    scene_spec, scene, caster = world.scene_spec, world.scene, world.caster
    n_points = int(scene_spec.n_points if n_points is None else n_points)
    rng_scan, rng_shade = (np.random.default_rng(s) for s in np.random.SeedSequence([int(seed), 0xD1EC]).spawn(2))
    n_views = max(round(spec.duration * views_per_second), 1)
    times = spec.start_time + spec.duration * (np.arange(n_views) + 0.5) / n_views
    viewpoints = _viewpoints_from_poses(world.trajectory.poses(times) @ spec.T_imu_lidar)
    centre = np.asarray(centre, dtype=np.float64).reshape(3)
    for attempt in range(2):          # a second, denser scan when the crop holds fewer than crop_points
        n_target = int(np.ceil(n_points * (1.0 + 2.0 * scene_spec.density_equalization)))
        returns = scan(rng_scan, caster, viewpoints, pattern=scene_spec.scan_pattern, n_target=n_target,
                       range_noise=scene_spec.range_noise, min_range=scene_spec.min_range,
                       max_range=scene_spec.max_range, camera_offset=scene_spec.camera_offset)
        if len(returns) > n_points:
            returns = returns.subset(subsample_map(rng_scan, returns.xyz, n_points, scene_spec.density_equalization))
        inside = np.flatnonzero(np.linalg.norm(returns.xyz - centre, axis=1) <= radius)
        if crop_points is None or len(inside) >= crop_points or len(inside) == 0 or attempt == 1:
            break
        n_points = int(n_points * min(1.2 * crop_points / len(inside), 20.0))
    returns = returns.subset(inside)
    if crop_points is not None and len(returns) > crop_points:
        returns = returns.subset(subsample_map(rng_scan, returns.xyz, int(crop_points),
                                               scene_spec.density_equalization))
    # the sequence's sun (its lighting stream's first draws), per-viewpoint exposure and white balance
    lighting = draw_lighting(np.random.default_rng(sequence._seeds["light"]), scene_spec, len(viewpoints))
    colour = camera_samples(rng_shade, caster, returns, len(viewpoints), np.deg2rad(scene_spec.calibration_error_deg))
    shading = shade_points(rng_shade, scene, caster, colour.points, colour.face, colour.uv, colour.direction,
                           returns.view, lighting)
    label = (scene.face_semantic[returns.face] == Semantic.ROCK).astype(np.uint8)
    return ColoredCloud(returns.xyz, shading.rgb), label


@dataclass
class CropComparison:
    """Scores of the mapped and the direct crop of one sequence (see the module docstring)."""

    sequence: str
    mode: str
    crop_radius: float
    mapped: dict            # SegmentationScores.as_dict() + points, spacing, seconds
    direct: dict
    mapping: dict = field(default_factory=dict)   # ATE, map accuracy in the crop, frames, wall time

    @property
    def accuracy_gap(self) -> float:
        """Direct minus mapped accuracy, in percentage points."""
        return 100.0 * (self.direct["accuracy"] - self.mapped["accuracy"])

    def as_dict(self) -> dict:
        return {"sequence": self.sequence, "mode": self.mode, "crop_radius": self.crop_radius,
                "mapped": self.mapped, "direct": self.direct, "mapping": self.mapping,
                "accuracy_gap_points": self.accuracy_gap}


def segment_and_score(cloud: ColoredCloud, truth: np.ndarray, config) -> tuple[dict, object]:
    """Segment ``cloud`` (in a gravity-aligned frame, z up) and score it against ``truth``."""
    import time

    from rocksight.evaluation.metrics import segmentation_scores
    from rocksight.segmentation.factory import make_segmenter
    from rocksight.segmentation.gravity import GravityFrame

    up, source = GravityFrame.from_config(config.gravity).resolve(world=True)
    start = time.perf_counter()
    result = make_segmenter(config).segment(cloud, up=up, up_source=source)
    seconds = time.perf_counter() - start
    scores = segmentation_scores(result.label, truth).as_dict()
    scores.update(seconds=seconds, spacing=float(result.thresholds.get("spacing", float("nan"))),
                  up_source=result.up_source, has_color=cloud.has_color)
    return scores, result


def compare_crops(sequence, map_cloud: ColoredCloud, trajectory, config, *, mode: str, crop_radius: float = 2.0,
                  seed: int = 0, match_count: bool = True, mapping: dict | None = None) -> tuple[CropComparison, dict]:
    """Segment the mapped crop and the direct crop of a simulated traverse and score both.

    Parameters
    ----------
    sequence : the :class:`~rocksight.simulation.sequence.SimulatedSequence` that was mapped
    map_cloud : the map (map frame); trajectory : the mapped trajectory (body frame, map frame)
    config : RocksightConfig; mode : the mapping mode (for the record)
    crop_radius : m around the estimated final body position
    seed : the direct cloud's random streams
    match_count : the direct crop is subsampled to the mapped crop's point count (same region, same
        mean density); else it keeps the scene simulator's own density (``n_points`` over the scene)
    mapping : extra mapping figures to record (frames, wall time, ...)

    Returns
    -------
    (CropComparison, clouds) with clouds = {"mapped": (cloud, truth, result), "direct": (...)}
    """
    from rocksight.evaluation.trajectory import absolute_trajectory_error
    from rocksight.simulation.scenes import Semantic

    ate = absolute_trajectory_error(trajectory, sequence.groundtruth, max_diff=0.02)
    T_scene_map = np.asarray(ate.T_ref_est)
    robot_map = np.asarray(trajectory.positions[-1], dtype=np.float64)
    near = np.linalg.norm(map_cloud.xyz - robot_map, axis=1) <= crop_radius
    mapped = map_cloud.subset(near)
    scene = sequence.world.scene
    truth_m, distance = label_by_mesh(mapped.xyz, T_scene_map, scene.vertices, scene.faces, scene.face_semantic,
                                      int(Semantic.ROCK))
    centre_scene = T_scene_map[:3, :3] @ robot_map + T_scene_map[:3, 3]
    direct, truth_d = direct_cloud(sequence, centre_scene, crop_radius, seed=seed,
                                   crop_points=len(mapped) if match_count else None)
    scores_m, result_m = segment_and_score(mapped, truth_m, config)
    scores_d, result_d = segment_and_score(direct, truth_d, config)
    record = {"ate_rmse": float(ate.rmse), "crop_points": len(mapped),
              "crop_median_distance": float(np.median(distance)) if len(distance) else float("nan"),
              "crop_p90_distance": float(np.percentile(distance, 90)) if len(distance) else float("nan"),
              **(mapping or {})}
    comparison = CropComparison(sequence=str(getattr(sequence, "name", "")), mode=mode, crop_radius=float(crop_radius),
                                mapped=scores_m, direct=scores_d, mapping=record)
    return comparison, {"mapped": (mapped, truth_m, result_m), "direct": (direct, truth_d, result_d)}
