"""Simulated field scenes with ground truth: the data sets of table 1.

``simulate_scene(spec, seed)`` runs, in order:

1. plan the robot's stand points (viewpoints) and build the scene around
   them (geometry, per-face class / rock instance / albedo);
2. scan it with the LiDAR from every viewpoint (first hits, range noise,
   a little robot motion per viewpoint) until the map holds enough returns;
3. subsample the merged map to ``n_points`` (density partly equalised, as a
   map voxel filter would);
4. colour every point from the rig's camera (offset from the LiDAR, small
   calibration error: colour bleeds across depth edges) with sun, cast and
   canopy shadows, sky light, per-viewpoint exposure and white balance, noise;
5. return the cloud (xyz + rgb only) with per-point truth and a JSON-ready meta.

Same spec and seed give identical arrays; each stage draws from its own
stream spawned from the seed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rocksight.cloud import ColoredCloud
from rocksight.simulation.lidar import LidarReturns, Viewpoint, plan_viewpoints_xy, scan
from rocksight.simulation.raycast import RayCaster
from rocksight.simulation.scenes import CLASSES, FieldScene, Semantic, build_scene
from rocksight.simulation.shading import Lighting, Shading, draw_lighting, shade_points
from rocksight.simulation.spec import SceneSpec, preset_spec
from rocksight.simulation import _random as rnd

__all__ = ["SceneDetails", "SimulatedScene", "simulate_scene", "simulate_scene_with_details", "write_scene"]

GENERATOR = "rocksight.simulation/1"


@dataclass(frozen=True, eq=False)
class SimulatedScene:
    """A simulated coloured map with per-point ground truth.

    Attributes
    ----------
    cloud : ColoredCloud
        ``xyz`` (N, 3) float64 metres (with range noise), ``rgb`` (N, 3) uint8;
        no normals, no truth attributes.
    label : (N,) uint8, 1 rock, 0 everything else
    semantic : (N,) uint8, class ids of ``classes``
    instance : (N,) int32, rock instance id, -1 for non-rock
    classes : dict int -> str
    meta : dict, JSON-ready: spec, seed, sun, viewpoints, exposures, counts
    """

    cloud: ColoredCloud
    label: np.ndarray
    semantic: np.ndarray
    instance: np.ndarray
    classes: dict[int, str]
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.cloud)


@dataclass(frozen=True, eq=False)
class SceneDetails:
    """Everything behind a SimulatedScene (for tests, figures and benchmarks)."""

    spec: SceneSpec
    scene: FieldScene
    viewpoints: list[Viewpoint]
    lighting: Lighting
    returns: LidarReturns  # the kept (subsampled) returns, in cloud order
    shading: Shading
    colour: CameraSamples  # where each point's colour was taken from
    timings: dict[str, float]


def _resolve(spec_or_preset: SceneSpec | str) -> SceneSpec:
    if isinstance(spec_or_preset, SceneSpec):
        return spec_or_preset
    if isinstance(spec_or_preset, str):
        return preset_spec(spec_or_preset)
    raise TypeError(f"expected a SceneSpec or a preset name, got {type(spec_or_preset).__name__}")


def simulate_scene(spec_or_preset: SceneSpec | str, seed: int) -> SimulatedScene:
    """Simulate one field scene.

    Parameters
    ----------
    spec_or_preset : SceneSpec or str
        A spec, or a preset name from ``PRESETS`` ("S1", "S2", "S3", "low_sun", ...).
    seed : int
        Same seed and spec -> identical arrays.

    Returns
    -------
    SimulatedScene
        Exactly ``spec.n_points`` points unless the viewpoints see fewer
        surfaces than that (then every return; ``meta["n_points"]`` says).
    """
    return simulate_scene_with_details(spec_or_preset, seed)[0]


def simulate_scene_with_details(spec_or_preset: SceneSpec | str, seed: int) -> tuple[SimulatedScene, SceneDetails]:
    """:func:`simulate_scene`, also returning the geometry, returns and shading terms."""
    spec = _resolve(spec_or_preset)
    seed = int(seed)
    # independent streams per stage: a change in one stage leaves the others' draws alone
    rng_layout, rng_lidar, rng_light, rng_shade = (
        np.random.default_rng(s) for s in np.random.SeedSequence([seed, 0x5EED]).spawn(4)
    )
    timings: dict[str, float] = {}
    t = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal t
        now = time.perf_counter()
        timings[name] = now - t
        t = now

    # robot stand points, then the scene around them
    if spec.view_layout == "facing":
        xy, yaw, pitch = plan_facing_viewpoints_xy(rng_layout, spec)
    else:
        xy, yaw, pitch = plan_viewpoints_xy(rng_layout, spec)
    scene = build_scene(rng_layout, spec, keep_clear_xy=xy)
    z = scene.terrain.height(xy) + rnd.uniform(rng_layout, spec.lidar_height, size=len(xy))
    viewpoints = [Viewpoint((float(p[0]), float(p[1]), float(h)), float(a), float(b))
                  for p, h, a, b in zip(xy, z, yaw, pitch)]
    lap("build_scene")

    caster = RayCaster(scene.vertices, scene.faces)
    n_target = int(np.ceil(spec.n_points * (1.0 + 2.0 * spec.density_equalization)))
    all_returns = scan(rng_lidar, caster, viewpoints, pattern=spec.scan_pattern, n_target=n_target,
                       range_noise=spec.range_noise, min_range=spec.min_range, max_range=spec.max_range,
                       wander=spec.view_wander, camera_offset=spec.camera_offset)
    lap("lidar")

    # the accumulated map, subsampled to the target count (scan order kept)
    m = len(all_returns)
    if m > spec.n_points:
        keep = subsample_map(rng_lidar, all_returns.xyz, spec.n_points, spec.density_equalization)
        returns = all_returns.subset(keep)
    else:
        returns = all_returns
    lap("subsample")

    lighting = draw_lighting(rng_light, spec, len(viewpoints))
    colour = camera_samples(rng_light, caster, returns, len(viewpoints), np.deg2rad(spec.calibration_error_deg))
    shading = shade_points(rng_shade, scene, caster, colour.points, colour.face, colour.uv,
                           colour.direction, returns.view, lighting)
    lap("shading")

    semantic = scene.face_semantic[returns.face].astype(np.uint8)
    bleed = float(np.mean(scene.face_semantic[colour.face] != semantic)) if len(semantic) else 0.0
    instance = scene.face_instance[returns.face].astype(np.int32)
    label = (semantic == Semantic.ROCK).astype(np.uint8)
    # coordinates rounded to float32 precision (< 1 um here), so the cloud written to
    # PLY (float32 x y z) reads back bit-identical
    cloud = ColoredCloud(xyz=returns.xyz.astype(np.float32).astype(np.float64), rgb=shading.rgb)
    counts = {CLASSES[c]: int(np.count_nonzero(semantic == c)) for c in CLASSES}
    n = len(cloud)
    meta = {
        "generator": GENERATOR,
        "preset": spec.name,
        "seed": seed,
        "spec": spec.to_dict(),
        "n_points": n,
        "n_points_before_subsampling": int(m),
        "classes": {str(k): v for k, v in CLASSES.items()},
        "counts": counts,
        "shares": {k: (v / n if n else 0.0) for k, v in counts.items()},
        "rock_share": float(label.mean()) if n else 0.0,
        "rock_instances_seen": int(len(np.unique(instance[instance >= 0]))),
        "sun": lighting.to_dict(),
        "viewpoints": [
            {**vp.to_dict(), "n_rays": int(returns.n_rays[i]), "n_points": int(np.count_nonzero(returns.view == i)),
             "exposure_ev": float(lighting.exposure_ev[i]), "exposure_gain": float(shading.exposure[i]),
             "white_balance": list(lighting.white_balance[i])}
            for i, vp in enumerate(viewpoints)
        ],
        "exposures": [float(g) for g in shading.exposure],
        "range_noise": spec.range_noise,
        "colour_from_other_class": bleed,
        "scene": {**scene.info, "n_faces": scene.n_faces, "rocks": scene.rocks},
    }
    lap("assemble")
    result = SimulatedScene(cloud=cloud, label=label, semantic=semantic, instance=instance,
                            classes=dict(CLASSES), meta=meta)
    details = SceneDetails(spec, scene, viewpoints, lighting, returns, shading, colour, timings)
    return result, details


def plan_facing_viewpoints_xy(rng: np.random.Generator, spec: SceneSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stand points in front of the cliff band (``view_layout = "facing"``), looking at its face.

    The face's foot line is ``y = spec.cliff_offset``; the robot stands
    ``view_distance`` in front of it, spread along the middle half of the
    scene's width, heading +y with ``view_yaw_jitter_deg`` of jitter.

    Returns
    -------
    xy : (K, 2) metres; yaw : (K,) rad; pitch : (K,) rad
    """
    k = rnd.integers(rng, spec.n_viewpoints)
    dist = rnd.uniform(rng, spec.view_distance, size=k)
    half = 0.25 * spec.extent[0]
    x = np.linspace(-half, half, k) + rng.normal(0, 0.1 * half / max(k, 1), k)
    xy = np.column_stack([x, spec.cliff_offset - dist])
    yaw = 0.5 * np.pi + np.deg2rad(rng.normal(0, spec.view_yaw_jitter_deg, k))
    pitch = np.deg2rad(rnd.uniform(rng, spec.view_pitch_deg, size=k))
    return xy, yaw, pitch


@dataclass(frozen=True, eq=False)
class CameraSamples:
    """Where the camera's pixel for each map point actually looks.

    points : (N, 3) surface point seen; face : (N,) its face; uv : (N, 2);
    direction : (N, 3) unit camera ray; displaced : (N,) bool, the camera sees another surface
    (depth along its ray differs from the point's by more than 2 cm).
    """

    points: np.ndarray
    face: np.ndarray
    uv: np.ndarray
    direction: np.ndarray
    displaced: np.ndarray


def camera_samples(rng: np.random.Generator, caster: RayCaster, returns: LidarReturns, n_views: int,
                   calibration_error: float) -> CameraSamples:
    """Colour each map point from the camera, not from the LiDAR's line of sight.

    The camera sits ``camera_offset`` from the LiDAR and its extrinsic
    calibration is off by a small rotation per viewpoint (std
    ``calibration_error`` rad). The camera ray to each point therefore can end
    on a foreground object (parallax) or slip past an edge onto the
    background: colour bleeds across depth edges, as in real coloured maps.
    Rays that hit nothing (sky) keep the point's own surface.
    """
    n = len(returns)
    errors = []
    for _ in range(n_views):
        axis = rng.normal(size=3)
        errors.append(rnd.rot_axis(axis, rng.normal(0.0, calibration_error)) if calibration_error > 0 else np.eye(3))
    rot = np.stack(errors)[returns.view] if n else np.zeros((0, 3, 3))
    vec = returns.xyz_true - returns.camera_center
    dist = np.linalg.norm(vec, axis=1)
    ok = dist > 1e-6
    d = np.where(ok[:, None], vec / np.maximum(dist, 1e-12)[:, None], returns.direction)
    d = np.einsum("nij,nj->ni", rot, d)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    hits = caster.first_hits(returns.camera_center, d, max_distance=dist + 1.0)
    use = hits.hit & ok
    points = np.where(use[:, None], returns.camera_center + d * np.where(use, hits.distance, 0.0)[:, None],
                      returns.xyz_true)
    face = np.where(use, hits.face, returns.face)
    uv = np.where(use[:, None], hits.uv, returns.uv)
    direction = np.where(use[:, None], d, returns.direction)
    displaced = use & (np.abs(np.where(use, hits.distance, 0.0) - dist) > 0.02)
    return CameraSamples(points, face, uv, direction, displaced)


def subsample_map(rng: np.random.Generator, xyz: np.ndarray, n: int, equalization: float,
                  voxel: float = 0.1) -> np.ndarray:
    """Indices (sorted) of ``n`` of the points, drawn without replacement with
    weight ``count_in_voxel ** -equalization``: 0 keeps the sensor's density
    profile, 1 flattens density over ``voxel``-sized cells (as a map voxel
    filter would). Efraimidis-Spirakis weighted sampling, vectorised.
    """
    m = len(xyz)
    if n >= m:
        return np.arange(m)
    u = rng.uniform(size=m)
    if equalization > 0:
        cells = np.floor(xyz / voxel).astype(np.int64)
        cells -= cells.min(axis=0)
        span = cells.max(axis=0) + 1
        key1d = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
        _, inverse, counts = np.unique(key1d, return_inverse=True, return_counts=True)
        weight = counts[inverse].astype(np.float64) ** -equalization
        key = np.log(np.maximum(u, 1e-300)) / weight
    else:
        key = u
    return np.sort(np.argpartition(-key, n - 1)[:n])


def write_scene(scene: SimulatedScene, out_dir: str | Path) -> dict[str, Path]:
    """Write ``cloud.ply`` (x y z red green blue), ``truth.npz`` (label, semantic,
    instance) and ``scene.json`` (meta) into ``out_dir``, each atomically.

    The folder is created if needed. Returns the paths written.
    """
    from rocksight.errors import InputError
    from rocksight.io import write_cloud
    from rocksight.io.atomic import atomic_path, write_json_atomic

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputError(f"cannot create output folder: {error.strerror}", out) from None
    paths = {"cloud": out / "cloud.ply", "truth": out / "truth.npz", "meta": out / "scene.json"}
    write_cloud(paths["cloud"], ColoredCloud(xyz=scene.cloud.xyz, rgb=scene.cloud.rgb))
    with atomic_path(paths["truth"]) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, label=scene.label, semantic=scene.semantic, instance=scene.instance)
    write_json_atomic(paths["meta"], scene.meta)
    return paths
