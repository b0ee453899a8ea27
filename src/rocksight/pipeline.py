"""Pipelines: they own reading, timing, evaluation and writing around the
algorithm objects, as a flat list of private steps in ``run()``."""

from __future__ import annotations

import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rocksight.cloud import ColoredCloud
from rocksight.config import RocksightConfig, config_to_dict, load_config
from rocksight.errors import InputError
from rocksight.segmentation.factory import METHODS, make_segmenter  # noqa: F401  (re-exported for old callers)


@contextmanager
def config_values(config_path: Path | None):
    """Around building a component from the config: the ValueError it raises on a value of the user's config
    file (a negative radius, a colour range of two values, an unknown cloud frame) becomes that file's
    InputError -- one line naming the file, exit 2 -- instead of an internal error. With no config file the
    values are the defaults, and an error is rocksight's own: it is left as it is."""
    try:
        yield
    except InputError:
        raise
    except ValueError as exc:
        if config_path is None:
            raise
        raise InputError(f"bad config value: {exc}", config_path) from None


def warn(message: str) -> None:
    """A warning for the user: one line on stderr."""
    print(f"rocksight: warning: {message}", file=sys.stderr)


def segmented_cloud(cloud: ColoredCloud, result) -> ColoredCloud:
    """The input cloud with ``label`` and ``cluster`` attributes set from a result."""
    return cloud.with_attributes(
        label=np.asarray(result.label, dtype=np.uint8), cluster=np.asarray(result.cluster, dtype=np.int32)
    )


def hand_eye(path: Path | None, config: RocksightConfig) -> np.ndarray:
    """T_base_cam from a 4x4 text file, else the config's ``arm.T_base_cam``."""
    from rocksight.geometry.transforms import read_transform
    from rocksight.sampling.arm import transform_from_config

    return read_transform(path) if path else transform_from_config(config.arm.T_base_cam, "arm.T_base_cam")


def known_hand_eye(path: Path | None, config: RocksightConfig, T_base_cam: np.ndarray) -> np.ndarray | None:
    """The hand-eye when it is *known* (a file given, or a config value other than the identity default), else None.

    The identity default says nothing about gravity (it would make the camera's
    forward axis "up"), so it does not give "up"."""
    if path is not None or not np.allclose(T_base_cam, np.eye(4)):
        return T_base_cam
    return None


def gravity_up(config: RocksightConfig, *, T_base_cam=None, T_world_cam=None, world: bool = False):
    """(up or None, up_source) for a cloud, from what is known of its frame (``segmentation.gravity``)."""
    from rocksight.segmentation.gravity import GravityFrame

    return GravityFrame.from_config(config.gravity).resolve(T_base_cam=T_base_cam, T_world_cam=T_world_cam,
                                                            world=world)


def segment_world(cloud: ColoredCloud, config: RocksightConfig, config_path: Path | None):
    """The segmentation of a cloud in a gravity-aligned world frame (a simulated scene, a map rocksight built)."""
    with config_values(config_path):
        up, source = gravity_up(config, world=True)
        segmenter = make_segmenter(config)
    return segmenter.segment(cloud, up=up, up_source=source)


def plan_demo_pose(cloud: ColoredCloud, result, robot: np.ndarray, config: RocksightConfig,
                   config_path: Path | None) -> tuple:
    """(plan, POSE.json record) of a demo: the robot walks from ``robot`` to the segmentation's rock
    (``demo_rig``) and plans a strike on its strike clusters; (None, None) when no rock was found."""
    from rocksight.geometry.transforms import invert
    from rocksight.sampling import SamplingPlanner

    if not np.any(result.cluster >= 0):
        return None, None
    T_world_cam, T_world_base = demo_rig(cloud.xyz, result.cluster, robot)
    with config_values(config_path):
        planner = SamplingPlanner.from_config(config)
    plan = planner.plan(cloud, result.strike_cluster, T_base_cam=invert(T_world_base) @ T_world_cam,
                        T_world_cam=T_world_cam)
    return plan, pose_record(plan, config)


def pose_record(plan, config: RocksightConfig) -> dict:
    """The POSE.json fields of a plan, with the sampling and arm config used."""
    return plan.as_dict(config={"sampling": config_to_dict(config.sampling), "arm": config_to_dict(config.arm)})


def pose_in_cloud_frame(plan) -> dict | None:
    """The chosen point and normal in the cloud's frame (for figures), or None."""
    if plan is None or plan.point_cam is None:
        return None
    T = np.eye(4) if plan.T_world_cam is None else np.asarray(plan.T_world_cam)
    return {"point": T[:3, :3] @ np.asarray(plan.point_cam) + T[:3, 3],
            "normal": T[:3, :3] @ np.asarray(plan.normal_cam)}


def segmentation_summary(cloud: ColoredCloud, result, *, method: str, config: RocksightConfig,
                         source: str | None = None, timings: dict | None = None) -> dict:
    """The JSON summary of one segmentation run."""
    label = np.asarray(result.label)
    section = config.segmentation if method == "multimodal" else config.baseline
    return {
        "input": source,
        "method": method,
        "points": len(cloud),
        "finite_points": int(np.count_nonzero(cloud.finite)),
        "has_color": cloud.has_color,
        "rock_points": int(np.count_nonzero(label)),
        "rock_share": float(np.count_nonzero(label) / max(len(label), 1)),
        "clusters": list(result.clusters),
        "up": None if getattr(result, "up", None) is None else [float(v) for v in result.up],
        "up_source": getattr(result, "up_source", None),
        "decisions": list(getattr(result, "decisions", [])),
        "thresholds": dict(result.thresholds),
        "timings_s": {**dict(result.timings), **(timings or {})},
        "warnings": list(result.warnings),
        "config": config_to_dict(section),
    }


@dataclass(kw_only=True)
class _CloudSteps:
    """The read and segment steps shared by the pipelines that start from a file,
    and the inputs they read: the cloud, the config, the work-radius crop.

    ``self.up`` / ``self.up_source`` (from :func:`gravity_up`) are set by the
    pipeline's input checks; the segmenter is given them."""

    cloud_path: Path
    config_path: Path | None = None
    center: tuple[float, float, float] | None = None
    radius: float | None = None
    timings: dict = field(default_factory=dict)

    method = "multimodal"
    up = None
    up_source = "estimated"

    def _read(self) -> None:
        from rocksight.io import read_cloud

        start = time.perf_counter()
        self.cloud = read_cloud(self.cloud_path)
        self.timings["read"] = time.perf_counter() - start

    def _load_frames(self) -> None:
        """Config, hand-eye, camera pose and the "up" they give (every input checked before the slow work)."""
        from rocksight.geometry.transforms import read_transform

        self.config = load_config(self.config_path)
        if (self.center is None) != (self.radius is None):
            raise InputError("--center and --radius go together")
        self.T_base_cam = hand_eye(self.hand_eye_path, self.config)
        self.T_world_cam = read_transform(self.camera_pose_path) if self.camera_pose_path else None
        with config_values(self.config_path):
            self.up, self.up_source = gravity_up(
                self.config, T_base_cam=known_hand_eye(self.hand_eye_path, self.config, self.T_base_cam),
                T_world_cam=self.T_world_cam)

    def _plan_pose(self) -> None:
        from rocksight.sampling import SamplingPlanner

        start = time.perf_counter()
        with config_values(self.config_path):
            self.planner = SamplingPlanner.from_config(self.config)
        # the segmenter's clusters without the points only its surface fill took (no seat there), or a labels file's
        result = getattr(self, "result", None)
        clusters = result.strike_cluster if result is not None else self.clusters
        self.plan = self.planner.plan(self.cloud, clusters, T_base_cam=self.T_base_cam, T_world_cam=self.T_world_cam)
        self.timings["plan_pose"] = time.perf_counter() - start

    def _segment(self) -> None:
        with config_values(self.config_path):
            segmenter = make_segmenter(self.config, self.method)
        start = time.perf_counter()
        self.result = segmenter.segment(self.cloud, center=self.center, radius=self.radius, up=self.up,
                                        up_source=self.up_source)
        self.timings["segment"] = time.perf_counter() - start
        for message in self.result.warnings:  # e.g. "no colour: segmented by geometry alone"
            warn(f"{self.cloud_path}: {message}")


@dataclass(kw_only=True)
class SegmentPipeline(_CloudSteps):
    """``rocksight segment``: read -> segment -> write PLY (+ summary JSON)."""

    output_path: Path
    method: str = "multimodal"
    summary_path: Path | None = None

    def run(self) -> dict:
        self._check_arguments()
        self.config = load_config(self.config_path)
        with config_values(self.config_path):
            self.up, self.up_source = gravity_up(self.config)
        self._read()
        self._segment()
        self._write()
        return self.summary

    def _check_arguments(self) -> None:
        if self.method not in METHODS:
            raise InputError(f"unknown --method {self.method!r}: choose one of {', '.join(METHODS)}")
        if (self.center is None) != (self.radius is None):
            raise InputError("--center and --radius go together")
        if self.radius is not None and not (np.isfinite(self.radius) and self.radius > 0):
            raise InputError(f"--radius must be a positive number of metres, got {self.radius}")
        if self.center is not None and not np.all(np.isfinite(self.center)):
            raise InputError("--center must be three finite numbers")
        if self.output_path.suffix.lower() != ".ply":
            raise InputError("output must be a .ply file", self.output_path)
        if self.summary_path is not None and self.summary_path.suffix.lower() != ".json":
            raise InputError("summary must be a .json file", self.summary_path)
        for path in (self.output_path, self.summary_path):
            if path is not None and not path.resolve().parent.is_dir():
                raise InputError("output folder does not exist", path.parent)

    def _write(self) -> None:
        from rocksight.io import write_cloud
        from rocksight.io.atomic import write_json_atomic

        start = time.perf_counter()
        write_cloud(self.output_path, segmented_cloud(self.cloud, self.result))
        self.timings["write"] = time.perf_counter() - start
        self.summary = segmentation_summary(
            self.cloud, self.result, method=self.method, config=self.config,
            source=str(self.cloud_path), timings=self.timings,
        )
        if self.summary_path is not None:
            write_json_atomic(self.summary_path, self.summary)
        s = self.summary
        print(f"{s['points']} points, {s['rock_points']} rock ({100 * s['rock_share']:.1f} %) "
              f"in {len(s['clusters'])} clusters -> {self.output_path}")


def prepare_output_dir(path: Path) -> None:
    """Create a demo's output folder (and its parents); an existing file of that name is an input error."""
    if path.exists() and not path.is_dir():
        raise InputError("output exists and is not a folder", path)
    path.mkdir(parents=True, exist_ok=True)


@dataclass
class DemoPipeline:
    """``rocksight demo``: simulate a field scene -> segment it -> score it ->
    plan a sampling pose -> write the PLY, summary, pose and a fig.-7 figure."""

    output_dir: Path
    preset: str = "S1"
    seed: int = 0
    config_path: Path | None = None
    timings: dict = field(default_factory=dict)

    def run(self) -> dict:
        self.config = load_config(self.config_path)
        prepare_output_dir(self.output_dir)
        self._simulate()
        self._segment()
        self._evaluate()
        self._plan_pose()
        self._write()
        self._report()
        return self.summary

    def _simulate(self) -> None:
        from rocksight.simulation import simulate_scene

        start = time.perf_counter()
        self.scene = simulate_scene(self.preset, seed=self.seed)
        self.timings["simulate"] = time.perf_counter() - start

    def _segment(self) -> None:
        start = time.perf_counter()
        self.result = segment_world(self.scene.cloud, self.config, self.config_path)  # a simulated scene: z up
        self.timings["segment"] = time.perf_counter() - start

    def _evaluate(self) -> None:
        from rocksight.evaluation.metrics import segmentation_scores

        self.scores = segmentation_scores(self.result.label, self.scene.label)

    def _plan_pose(self) -> None:
        start = time.perf_counter()
        robot = np.asarray(self.scene.meta["viewpoints"][0]["position"], dtype=float)
        self.plan, self.pose = plan_demo_pose(self.scene.cloud, self.result, robot, self.config, self.config_path)
        self.timings["plan_pose"] = time.perf_counter() - start

    def _write(self) -> None:
        from rocksight.io import write_cloud
        from rocksight.io.atomic import write_json_atomic
        from rocksight.report.figures import segmentation_figure

        out = self.output_dir
        self.paths = {"cloud": out / "segmented.ply", "summary": out / "summary.json", "figure": out / "figure.png"}
        write_cloud(self.paths["cloud"], segmented_cloud(self.scene.cloud, self.result).with_attributes(
            truth=self.scene.label))
        self.summary = segmentation_summary(self.scene.cloud, self.result, method="multimodal", config=self.config,
                                            source=f"simulated {self.preset} seed {self.seed}", timings=self.timings)
        self.summary["path"] = "scene only (a simulated coloured cloud, no mapping)"
        self.summary["scores"] = self.scores.as_dict()
        if self.plan is not None and self.plan.index is not None:
            self.summary["pose"] = {"status": self.plan.status, "cluster": self.plan.cluster,
                                    "on_true_rock": bool(self.scene.label[self.plan.index])}
        if self.pose is not None:
            self.paths["pose"] = out / "pose.json"
            write_json_atomic(self.paths["pose"], self.pose)
        write_json_atomic(self.paths["summary"], self.summary)
        s = self.scores
        segmentation_figure(
            self.paths["figure"], self.scene.cloud.xyz, self.scene.cloud.rgb, self.result.label, self.scene.label,
            title=f"{self.preset} seed {self.seed}: accuracy {100 * s.accuracy:.2f} %, rock IoU {s.rock_iou:.3f}",
            pose=pose_in_cloud_frame(self.plan),
        )

    def _report(self) -> None:
        s = self.scores
        print("rocksight demo, scene only: a simulated coloured cloud -> segment -> pose (no mapping)")
        print(f"simulated {self.preset} (seed {self.seed}): {s.points} points, {s.true_rock} rock")
        print(f"segmented in {self.timings['segment']:.2f} s: accuracy {100 * s.accuracy:.2f} %, "
              f"rock IoU {s.rock_iou:.3f}, precision {s.precision:.3f}, recall {s.recall:.3f}")
        print(self._pose_line())
        for name, path in self.paths.items():
            print(f"  {name:8s} {path}")

    def _pose_line(self) -> str:
        plan = self.plan
        if plan is None:
            return "sampling pose: no rock found, nothing to sample"
        if plan.point_cam is None:
            return f"sampling pose: none ({plan.status}: {plan.message})"
        p, n = np.asarray(plan.point_base), np.asarray(plan.normal_base)
        on_rock = "on true rock" if self.scene.label[plan.index] else "NOT on true rock"
        joints = "unreachable" if plan.joints is None else "joints [" + ", ".join(f"{q:+.3f}" for q in plan.joints) + "] rad"
        return (f"sampling pose ({plan.status}, cluster {plan.cluster}, {len(plan.candidates_tried)} candidates tried, {on_rock}): "
                f"point_base [{p[0]:+.3f}, {p[1]:+.3f}, {p[2]:+.3f}] m, normal_base [{n[0]:+.3f}, {n[1]:+.3f}, "
                f"{n[2]:+.3f}], {joints}")


def demo_rig(xyz: np.ndarray, cluster: np.ndarray, robot: np.ndarray, *, base_distance: float = 0.6,
             base_height: float = 0.35) -> tuple[np.ndarray, np.ndarray]:
    """Where the demo's robot stands to sample: ``(T_world_cam, T_world_base)``.

    The robot walks from ``robot`` (its first viewpoint) to the largest rock
    cluster the arm can reach over and stops with its arm base ``base_distance`` m from the cluster's
    centre (horizontally, on its side of the rock), ``base_height`` m above the
    rock's foot, x axis towards the rock; the camera sits 0.25 m above and 0.1 m
    ahead of the arm base, looking at the rock's centre.
    """
    from rocksight.geometry.transforms import look_at

    # The target: the largest rock the arm can reach over (horizontal radius
    # under 0.6 m), else the largest rock.
    ids, counts = np.unique(cluster[cluster >= 0], return_counts=True)
    best, best_count = None, -1
    for cid, count in zip(ids, counts):
        members = xyz[cluster == cid]
        spread = np.linalg.norm(members[:, :2] - members[:, :2].mean(axis=0), axis=1)
        fits = float(np.percentile(spread, 90)) <= 0.6
        key = (fits, count)
        if best is None or key > best_count:
            best, best_count = cid, key
    members = xyz[cluster == best]
    centre = members.mean(axis=0)
    foot = float(np.percentile(members[:, 2], 5))
    toward = robot[:2] - centre[:2]
    toward = toward / np.linalg.norm(toward) if np.linalg.norm(toward) > 1e-6 else np.array([1.0, 0.0])
    x = np.array([-toward[0], -toward[1], 0.0])
    z = np.array([0.0, 0.0, 1.0])
    T_world_base = np.eye(4)
    T_world_base[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T_world_base[:3, 3] = [centre[0] + base_distance * toward[0], centre[1] + base_distance * toward[1],
                           foot + base_height]
    eye = T_world_base[:3, 3] + 0.1 * x + [0.0, 0.0, 0.25]
    return look_at(eye, centre), T_world_base


@dataclass(kw_only=True)
class RunPipeline(_CloudSteps):
    """``rocksight run``: read a cloud -> segment it -> plan a sampling pose ->
    write the segmented PLY, the summary, the pose and a top-down figure."""

    output_dir: Path
    hand_eye_path: Path | None = None
    camera_pose_path: Path | None = None

    def run(self) -> dict:
        self._check_inputs()
        self._read()
        self._segment()
        self._plan_pose()
        self._write()
        return self.summary

    def _check_inputs(self) -> None:
        # Every input is checked before the slow work.
        self._load_frames()
        if self.output_dir.exists() and not self.output_dir.is_dir():
            raise InputError("output exists and is not a folder", self.output_dir)

    def _write(self) -> None:
        from rocksight.io import write_cloud
        from rocksight.io.atomic import write_json_atomic
        from rocksight.report.figures import segmentation_figure

        self.output_dir.mkdir(parents=True, exist_ok=True)
        out = self.output_dir
        paths = {"cloud": out / "segmented.ply", "summary": out / "summary.json", "pose": out / "pose.json",
                 "figure": out / "figure.png"}
        write_cloud(paths["cloud"], segmented_cloud(self.cloud, self.result))
        write_json_atomic(paths["pose"], pose_record(self.plan, self.config))
        self.summary = segmentation_summary(self.cloud, self.result, method="multimodal", config=self.config,
                                            source=str(self.cloud_path), timings=self.timings)
        self.summary["pose"] = {"status": self.plan.status, "message": self.plan.message,
                                "cluster": self.plan.cluster, "reachable": self.plan.reachable}
        write_json_atomic(paths["summary"], self.summary)
        segmentation_figure(paths["figure"], self.cloud.xyz, self.cloud.rgb, self.result.label,
                            title=f"{self.cloud_path.name}: {self.summary['rock_points']} rock points in "
                                  f"{len(self.summary['clusters'])} clusters; pose: {self.plan.status}",
                            pose=pose_in_cloud_frame(self.plan))
        s = self.summary
        print(f"{s['points']} points, {s['rock_points']} rock ({100 * s['rock_share']:.1f} %) in "
              f"{len(s['clusters'])} clusters; sampling pose: {self.plan.status} ({self.plan.message})")
        for name, path in paths.items():
            print(f"  {name:8s} {path}")


@dataclass(kw_only=True)
class PosePipeline(_CloudSteps):
    """``rocksight pose``: read a cloud -> its rock clusters (a labels file, or the run path's segmentation,
    with "up" from the hand-eye or camera pose) -> plan a sampling pose -> write POSE.json."""

    output_path: Path
    hand_eye_path: Path | None = None
    camera_pose_path: Path | None = None
    labels_path: Path | None = None

    def run(self) -> dict:
        self._check_inputs()
        self._read()
        self._clusters()
        self._plan_pose()
        self._write()
        return self.record

    def _check_inputs(self) -> None:
        self._load_frames()
        if not self.output_path.resolve().parent.is_dir():
            raise InputError("output folder does not exist", self.output_path.parent)

    def _clusters(self) -> None:
        if self.labels_path is not None:
            start = time.perf_counter()
            self.clusters = clusters_from_labels(self.labels_path, len(self.cloud))
            self.timings["segment"] = time.perf_counter() - start
            self.source = f"labels file {self.labels_path}"
            self.result = None
        else:
            self._segment()
            self.clusters = self.result.cluster
            self.source = "rocksight segmenter (multimodal)"

    def _write(self) -> None:
        from rocksight.io.atomic import write_json_atomic

        plan, clusters = self.plan, self.clusters
        out = pose_record(plan, self.config)
        out["input"] = {"cloud": str(self.cloud_path), "points": len(self.cloud), "clusters_from": self.source,
                        "rock_clusters": int(len(np.unique(clusters[clusters >= 0]))),
                        "hand_eye": str(self.hand_eye_path) if self.hand_eye_path else "config arm.T_base_cam",
                        "camera_pose": str(self.camera_pose_path) if self.camera_pose_path else None,
                        "up": None if self.result is None or self.result.up is None else
                        [float(v) for v in self.result.up],
                        "up_source": None if self.result is None else self.result.up_source}
        planner = self.planner
        out["input"].update(urdf=str(planner.arm.urdf), ee_frame=planner.arm.ee_frame)
        out["timings_s"] = {"segmentation": self.timings.get("segment", 0.0),
                            "planning": self.timings.get("plan_pose", 0.0)}
        write_json_atomic(self.output_path, out)
        self.record = out
        if plan.point_base is not None:
            p = plan.point_base
            u = plan.normal_uncertainty_deg
            normal = f", normal uncertainty {u:.1f} deg" if u is not None else ""
            print(f"{plan.status}: cluster {plan.cluster}, point_base ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m{normal}, "
                  f"reachable={plan.reachable}, {len(plan.candidates_tried)} candidate(s) tried -> {self.output_path}")
        else:
            print(f"{plan.status}: {plan.message} -> {self.output_path}")


def clusters_from_labels(path: Path, n_points: int) -> np.ndarray:
    """Rock cluster ids (N,) int64 from a segmented PLY (``cluster``, else ``label`` as one cluster)."""
    from rocksight.io import read_cloud

    seg = read_cloud(path)
    if len(seg) != n_points:
        raise InputError(f"has {len(seg)} points, the cloud has {n_points}: not a segmentation of it", path)
    attrs = seg.attributes
    for name in ("cluster", "scalar_cluster"):
        if name in attrs:
            return np.asarray(attrs[name]).astype(np.int64).ravel()
    for name in ("label", "scalar_label", "labels"):
        if name in attrs:
            return np.where(np.asarray(attrs[name]).ravel() != 0, 0, -1)
    raise InputError("no `cluster` or `label` property: not a segmented cloud (see `rocksight segment`)", path)


@dataclass
class MappedDemoPipeline:
    """``rocksight demo --mapped``: the whole chain from sensor streams, on a simulated traverse.

    simulate a sequence (LiDAR, camera, IMU, ground truth) -> map it (``rocksight map``'s
    :class:`~rocksight.mapping.pipeline.MappingPipeline`) -> crop the map at the robot's final
    pose (2.7) -> segment the crop -> plan a sampling pose on it. The map is scored against the
    true mesh and the segmentation against the mesh's per-face classes, both after the
    trajectory's SE(3) alignment to the ground truth. The mapping mode is ``mode`` (``auto``:
    LiDAR+IMU+camera, so the map is coloured; ``lio`` gives an uncoloured map, segmented by
    geometry alone).

    With ``compare_direct`` the same crop of the same mesh is also simulated directly by the
    scene simulator (:func:`~rocksight.evaluation.mapped_segmentation.direct_cloud`) and
    segmented, and the summary gives both scores and the accuracy gap (issue 8's target:
    within 3 points).

    Writes into ``output_dir``: ``sequence/`` (the simulated folder), ``map.ply``,
    ``trajectory.tum``, ``map.json`` (the mapping summary), ``segmented.ply`` (the crop with
    ``label``, ``cluster`` and ``truth``), ``pose.json`` (when a rock was found), ``summary.json``
    and ``figure.png``.
    """

    output_dir: Path
    preset: str = "short"
    seed: int = 0
    crop_radius: float = 2.0
    config_path: Path | None = None
    sequence_dir: Path | None = None   # a simulated folder to map instead of simulating one
    mode: str = "auto"
    compare_direct: bool = True
    timings: dict = field(default_factory=dict)

    def run(self) -> dict:
        self.config = load_config(self.config_path)
        prepare_output_dir(self.output_dir)
        self._simulate()           # the sensor streams and the true mesh
        self._map()                # LIO: map.ply, trajectory.tum, map.json
        self._crop()               # the map within the arm's work radius of the final pose (2.7)
        self._label_truth()        # the true class of each cropped map point (nearest mesh face)
        self._segment()
        self._segment_direct()     # the same crop of the scene simulated directly, for comparison
        self._plan_pose()
        self._write()
        self._report()
        return self.summary

    def _simulate(self) -> None:
        from rocksight.simulation.sequence import simulate_sequence

        start = time.perf_counter()
        if self.sequence_dir is None:
            self.sequence_dir = self.output_dir / "sequence"
            simulate_sequence(self.preset, self.seed, self.sequence_dir)
        elif not (Path(self.sequence_dir) / "scene.ply").is_file():
            raise InputError("not a simulated sequence folder with its scene.ply", self.sequence_dir)
        self.timings["simulate"] = time.perf_counter() - start

    def _map(self) -> None:
        from rocksight.io.sequences import open_sequence
        from rocksight.mapping.pipeline import MappingPipeline

        start = time.perf_counter()
        out = self.output_dir
        mapper = MappingPipeline(open_sequence(self.sequence_dir), self.config, mode=self.mode, map_path=out / "map.ply",
                                 trajectory_path=out / "trajectory.tum", summary_path=out / "map.json")
        self.map_summary = mapper.run()
        if self.map_summary["status"] != "ok":
            raise InputError(f"mapping failed: {self.map_summary['message']}", self.sequence_dir)
        self.map_cloud, self.trajectory = mapper.cloud, mapper.trajectory
        self.timings["map"] = time.perf_counter() - start

    def _crop(self) -> None:
        from rocksight.evaluation.trajectory import absolute_trajectory_error
        from rocksight.io.trajectory import read_tum

        self.robot = self.trajectory.positions[-1]
        self.near = np.linalg.norm(self.map_cloud.xyz - self.robot, axis=1) <= self.crop_radius
        self.cloud = self.map_cloud.subset(self.near)
        ate = absolute_trajectory_error(self.trajectory, read_tum(self.sequence_dir / "groundtruth.tum"), max_diff=0.02)
        self.ate = ate
        self.T_scene_map = np.array(ate.T_ref_est)

    def _label_truth(self) -> None:
        from rocksight.evaluation.mapping import (
            MapAccuracy,
            point_mesh_distances,
            read_scene_mesh,
        )
        from rocksight.simulation.scenes import CLASSES

        start = time.perf_counter()
        vertices, faces, semantic = read_scene_mesh(self.sequence_dir / "scene.ply")
        rock = [k for k, name in CLASSES.items() if name == "rock"][0]
        # one distance pass over the whole map: its accuracy, and the crop's truth from its nearest faces
        T = self.T_scene_map
        distance, face = point_mesh_distances(self.map_cloud.xyz @ T[:3, :3].T + T[:3, 3], vertices, faces)
        finite = np.isfinite(distance)
        d = distance[finite]
        self.map_accuracy = MapAccuracy(len(d), float(np.median(d)), float(np.percentile(d, 90)), float(d.mean()),
                                        float(np.sqrt(np.mean(d ** 2))), float(np.mean(d <= 0.02)),
                                        "trajectory SE(3) alignment", T.tolist())
        self.distance = distance[self.near]
        self.truth = (semantic[face[self.near]] == rock).astype(np.uint8)
        self.timings["score_map"] = time.perf_counter() - start

    def _segment(self) -> None:
        from rocksight.evaluation.metrics import segmentation_scores

        start = time.perf_counter()
        self.result = segment_world(self.cloud, self.config, self.config_path)  # the LIO's world: z up
        self.timings["segment"] = time.perf_counter() - start
        self.scores = segmentation_scores(self.result.label, self.truth)

    def _segment_direct(self) -> None:
        """The scene simulator's own cloud of the same crop, segmented with the same config and "up"."""
        import json

        from rocksight.evaluation.mapped_segmentation import (
            direct_cloud,
            segment_and_score,
        )
        from rocksight.simulation.sequence import SimulatedSequence
        from rocksight.simulation.sequence_spec import SequenceSpec

        self.direct = None
        if not self.compare_direct:
            return
        start = time.perf_counter()
        meta = json.loads((Path(self.sequence_dir) / "sequence.json").read_text())
        sequence = SimulatedSequence(SequenceSpec.from_dict(meta["spec"]), int(meta["seed"]))
        T = self.T_scene_map
        cloud, truth = direct_cloud(sequence, T[:3, :3] @ self.robot + T[:3, 3], self.crop_radius, seed=self.seed,
                                    crop_points=len(self.cloud))      # same region, same number of points
        self.direct, _ = segment_and_score(cloud, truth, self.config)
        self.timings["direct"] = time.perf_counter() - start

    def _plan_pose(self) -> None:
        start = time.perf_counter()
        self.plan, self.pose = plan_demo_pose(self.cloud, self.result, self.robot, self.config, self.config_path)
        self.timings["plan_pose"] = time.perf_counter() - start

    def _write(self) -> None:
        from rocksight.io import write_cloud
        from rocksight.io.atomic import write_json_atomic

        out = self.output_dir
        self.paths = {"sequence": self.sequence_dir, "map": out / "map.ply", "trajectory": out / "trajectory.tum",
                      "map summary": out / "map.json", "cloud": out / "segmented.ply", "summary": out / "summary.json"}
        write_cloud(self.paths["cloud"], segmented_cloud(self.cloud, self.result).with_attributes(truth=self.truth))
        self.summary = segmentation_summary(self.cloud, self.result, method="multimodal", config=self.config,
                                            source=f"mapped {self.preset} seed {self.seed}, cropped to "
                                                   f"{self.crop_radius:g} m of the final pose", timings=self.timings)
        self.summary["path"] = "full chain (simulate sensor streams, map, crop, segment, plan)"
        self.summary["scores"] = self.scores.as_dict()
        if self.direct is not None:
            self.summary["direct"] = {**self.direct, "cloud": "the scene simulator's cloud of the same crop, "
                                                               "subsampled to the mapped crop's point count",
                                      "accuracy_gap_points": 100.0 * (self.direct["accuracy"] - self.scores.accuracy)}
        self.summary["mapping"] = {"ate": self.ate.as_dict(), "map_accuracy": self.map_accuracy.as_dict(),
                                   "frames": self.map_summary["frames"], "mode": self.map_summary["mode"],
                                   "real_time_factor": self.map_summary["real_time_factor"],
                                   "colour": self.map_summary["map"]["colour"]}
        if self.plan is not None and self.plan.index is not None:
            self.summary["pose"] = {"status": self.plan.status, "cluster": self.plan.cluster,
                                    "on_true_rock": bool(self.truth[self.plan.index])}
        if self.pose is not None:
            self.paths["pose"] = out / "pose.json"
            write_json_atomic(self.paths["pose"], self.pose)
        write_json_atomic(self.paths["summary"], self.summary)
        from rocksight.report.figures import segmentation_figure

        self.paths["figure"] = out / "figure.png"
        s = self.scores
        segmentation_figure(self.paths["figure"], self.cloud.xyz, self.cloud.rgb, self.result.label, self.truth,
                            title=f"mapped {self.preset} seed {self.seed}, {self.crop_radius:g} m crop: accuracy "
                                  f"{100 * s.accuracy:.2f} %, rock IoU {s.rock_iou:.3f}",
                            pose=pose_in_cloud_frame(self.plan))

    def _report(self) -> None:
        s, m = self.scores, self.map_accuracy
        total = sum(v for k, v in self.timings.items() if k in ("simulate", "map", "score_map", "segment", "direct",
                                                                 "plan_pose"))
        print(f"rocksight demo, full chain: sensor streams -> map -> crop -> segment -> pose ({total:.0f} s)")
        colour = "coloured" if self.map_cloud.rgb is not None else "no colour"
        print(f"simulated {self.preset} (seed {self.seed}) in {self.timings['simulate']:.1f} s; mapped "
              f"{self.map_summary['frames']} scans ({self.map_summary['mode']}) in {self.timings['map']:.1f} s: "
              f"ATE {100 * self.ate.rmse:.2f} cm, map {len(self.map_cloud)} points ({colour}), median "
              f"{100 * m.median:.2f} cm from the true surface")
        print(f"cropped {len(self.cloud)} points within {self.crop_radius:g} m of the final pose; segmented in "
              f"{self.timings['segment']:.2f} s: accuracy {100 * s.accuracy:.2f} %, rock IoU {s.rock_iou:.3f}, "
              f"precision {s.precision:.3f}, recall {s.recall:.3f}")
        if self.direct is not None:
            d = self.direct
            print(f"the same crop simulated directly ({d['points']} points): accuracy {100 * d['accuracy']:.2f} %, "
                  f"rock IoU {d['rock_iou']:.3f}, precision {d['precision']:.3f}, recall {d['recall']:.3f}; "
                  f"mapped minus direct {100 * (s.accuracy - d['accuracy']):+.2f} accuracy points")
        if self.plan is None:
            print("sampling pose: no rock found, nothing to sample")
        elif self.plan.point_cam is None:
            print(f"sampling pose: none ({self.plan.status}: {self.plan.message})")
        else:
            on_rock = "on true rock" if self.truth[self.plan.index] else "NOT on true rock"
            print(f"sampling pose ({self.plan.status}, cluster {self.plan.cluster}, {on_rock}), "
                  f"{'reachable' if self.plan.joints is not None else 'unreachable'}")
        for name, path in self.paths.items():
            print(f"  {name:12s} {path}")
