"""The simulated field traverse as a sequence source, and its folder writer.

``SimulatedSequence(preset_or_spec, seed)`` builds, in order:

1. the ground track: a random loop sized to the walk (``plan_loop``);
2. the field scene around it (``build_scene`` with the loop kept clear of
   rocks, trees, shrubs and gravel piles; the scene spec's extent is the
   loop's plus a margin);
3. the body trajectory: terrain height along the loop (smoothed), pauses
   where a rock lies 0.8-2.5 m ahead, the trot gait and vibration;

and, when iterated, streams IMU samples, LiDAR sweeps and camera frames in
``message.time`` order, generated on the fly (memory does not grow with the
duration). Times are on the IMU clock from ``spec.start_time`` (the first IMU sample). Every
random draw comes from its own stream spawned from the seed, so the same
spec and seed give identical messages, and iterating again repeats them.

``simulate_sequence(spec, seed, out_dir)`` writes the folder that the
``simulated`` source reads (``bag/``, ``calibration.yaml``,
``groundtruth.tum``) plus ``scene.ply`` (the mesh with per-face ``semantic``
and ``instance``, per-vertex albedo as sRGB colour), ``exposure.csv`` and
``sequence.json``. The source ``simulator`` opens ``sim:NAME`` or
``sim:NAME:SEED`` paths (``rocksight map sim:short``).
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rocksight.errors import InputError
from rocksight.io.sequences.base import (
    CameraCalibration,
    CameraImage,
    ImuCalibration,
    ImuSample,
    LidarCalibration,
    LidarScan,
    Message,
    RigCalibration,
    Trajectory,
)
from rocksight.simulation.raycast import RayCaster
from rocksight.simulation.scenes import CLASSES, FieldScene, build_scene
from rocksight.simulation.sequence_spec import SequenceSpec, sequence_preset
from rocksight.simulation.spec import SceneSpec
from rocksight.simulation.trajectory import BodyTrajectory, fit_height, gait_terms, plan_loop, plan_schedule

__all__ = ["GENERATOR", "SimulatedSequence", "rig_calibration", "simulate_sequence", "write_scene_ply"]

GENERATOR = "rocksight.simulation.sequence/1"
TOPICS = {"imu": "/imu/data", "lidar": "/lidar/points", "camera": "/camera/image"}
_STREAMS = ("path", "scene", "gait", "light", "sky", "imu", "lidar", "camera")


def rig_calibration(spec: SequenceSpec) -> RigCalibration:
    """The calibration a sequence of ``spec`` states (what ``calibration.yaml`` holds)."""
    imu = ImuCalibration(topic=TOPICS["imu"], acc_noise_density=spec.acc_noise_density,
                         gyro_noise_density=spec.gyro_noise_density, acc_random_walk=spec.acc_random_walk,
                         gyro_random_walk=spec.gyro_random_walk, gravity=spec.gravity)
    lidar = LidarCalibration(topic=TOPICS["lidar"], T_imu_lidar=spec.T_imu_lidar, time_offset=spec.lidar_time_offset,
                             range_noise=spec.range_noise)
    camera = CameraCalibration(topic=TOPICS["camera"], T_imu_cam=spec.T_imu_cam, width=spec.width, height=spec.height,
                               intrinsics=spec.intrinsics, distortion=spec.distortion,
                               time_offset=spec.camera_time_offset)
    return RigCalibration(imu=imu, lidar=lidar, camera=camera)


def _resolve(spec_or_preset: SequenceSpec | str) -> SequenceSpec:
    if isinstance(spec_or_preset, SequenceSpec):
        return spec_or_preset
    if isinstance(spec_or_preset, str):
        return sequence_preset(spec_or_preset)
    raise TypeError(f"expected a SequenceSpec or a preset name, got {type(spec_or_preset).__name__}")


def _walk_time(spec: SequenceSpec) -> float:
    """Seconds of nominal-speed walking in the sequence (ramps count half)."""
    return max(spec.duration - spec.still - spec.n_pauses * (spec.ramp + spec.pause_duration) - 0.5 * spec.ramp, 0.1)


def _choose_stops(path, rocks: list, omega: float, spec: SequenceSpec) -> list[float]:
    """Progress values (rad) where the robot stops: each near an even share of the walk,
    where a rock centre lies 0.8-2.5 m ahead, most nearly straight ahead."""
    n = spec.n_pauses
    if n == 0:
        return []
    total = omega * _walk_time(spec)
    share = total / (n + 1)
    centres = np.asarray([r["center"][:2] for r in rocks]) if rocks else np.zeros((0, 2))
    stops = []
    for i in range(1, n + 1):
        u = np.linspace(i * share - 0.3 * share, i * share + 0.3 * share, 200)
        c, c1 = path.derivatives(u, 1)
        best = i * share
        if len(centres):
            heading = c1 / np.linalg.norm(c1, axis=1, keepdims=True)
            rel = centres[None, :, :] - c[:, None, :]
            dist = np.linalg.norm(rel, axis=2)
            cos = np.einsum("mrk,mk->mr", rel, heading) / np.maximum(dist, 1e-9)
            ok = (dist > 0.8) & (dist < 2.5) & (cos > np.cos(np.deg2rad(25.0)))
            score = np.where(ok, cos, -np.inf).max(axis=1)
            if np.isfinite(score).any():
                best = float(u[int(np.argmax(score))])
        stops.append(best)
    return stops


@dataclass(frozen=True, eq=False)
class World:
    """The simulated world of one sequence: scene, its ray caster and the body trajectory.

    ``scene_spec`` is the spec the scene was built from (the sequence's scene spec with the
    extent fitted to the loop); ``stops`` the loop progress (rad) of each pause.
    """

    spec: SequenceSpec
    scene_spec: SceneSpec
    scene: FieldScene
    caster: RayCaster
    trajectory: BodyTrajectory
    stops: list
    timings: dict


def build_world(spec: SequenceSpec, seeds: dict[str, np.random.SeedSequence]) -> World:
    """Loop, scene around it, trajectory along it (steps 1-3 of the module docstring)."""
    timings = {}
    t0 = time.perf_counter()
    rng_path = np.random.default_rng(seeds["path"])
    loop = plan_loop(rng_path, spec.speed * _walk_time(spec), spec.loop_radius, spec.loop_wobble)
    _, clear_xy = loop.points(0.35)
    half = float(np.abs(clear_xy).max()) + spec.scene_margin
    scene_spec = spec.scene.replace(extent=(2 * half, 2 * half))
    scene = build_scene(np.random.default_rng(seeds["scene"]), scene_spec, keep_clear_xy=clear_xy)
    timings["scene"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    caster = RayCaster(scene.vertices, scene.faces)
    omega = spec.speed * 2 * np.pi / loop.length()
    stops = _choose_stops(loop, scene.rocks, omega, spec)
    schedule = plan_schedule(spec.still, spec.duration, spec.ramp, omega, stops, spec.pause_duration)
    hc, hs = fit_height(loop, scene.terrain.height, spec.terrain_smoothing)
    trajectory = BodyTrajectory(loop, schedule, omega, hc, hs, spec.body_height,
                                {"terms": gait_terms(np.random.default_rng(seeds["gait"]), spec)}, spec.start_time)
    timings["trajectory"] = time.perf_counter() - t0
    return World(spec, scene_spec, scene, caster, trajectory, stops, timings)


@dataclass
class _Stats:
    """Counts and time spent per stage while generating."""

    counts: dict = field(default_factory=lambda: {"imu": 0, "lidar": 0, "camera": 0, "lidar_points": 0})
    seconds: dict = field(default_factory=lambda: {"imu": 0.0, "lidar": 0.0, "camera": 0.0, "shading_setup": 0.0})
    exposures: list = field(default_factory=list)  # (stamp, exposure s, sun scale, brightness)
    imu_bias: dict = field(default_factory=dict)  # true biases at the first and last sample


class SimulatedSequence:
    """A simulated traverse behind the :class:`~rocksight.io.sequences.Sequence` protocol.

    Parameters
    ----------
    preset_or_spec : a preset name (``SEQUENCE_PRESETS``) or a SequenceSpec
    seed : int, same spec and seed -> identical messages
    workers : helper processes that ray cast camera frames ahead (0: none). Each
        builds the same world from the seed; the messages are identical either way.
        Not used with motion blur (a frame's blur needs the exposure the previous one set).

    Attributes
    ----------
    name, calibration, groundtruth : the protocol (ground truth at the IMU rate)
    spec : SequenceSpec; world : World (scene, caster, trajectory)
    stats : counts, seconds per stage and exposures of the last iteration
    """

    def __init__(self, preset_or_spec: SequenceSpec | str, seed: int = 0, *, workers: int = 0) -> None:
        self.spec = _resolve(preset_or_spec)
        self.seed = int(seed)
        if workers < 0:
            raise ValueError(f"workers must be >= 0, got {workers}")
        self.workers = int(workers) if not self.spec.motion_blur else 0  # blur needs each frame's exposure first
        self.name = f"sim:{self.spec.name}:{self.seed}"
        children = np.random.SeedSequence([self.seed, 0x5E9]).spawn(len(_STREAMS))
        self._seeds = dict(zip(_STREAMS, children))
        self.calibration = rig_calibration(self.spec)
        self.world = build_world(self.spec, self._seeds)
        self._shader = None
        self.stats = _Stats()

    # --- ground truth ------------------------------------------------------------------

    @property
    def trajectory(self) -> BodyTrajectory:
        return self.world.trajectory

    def imu_times(self) -> np.ndarray:
        """(N,) s, every IMU sample's stamp."""
        n = int(np.floor(self.spec.duration * self.spec.imu_rate + 1e-9)) + 1
        return self.spec.start_time + np.arange(n) / self.spec.imu_rate

    @property
    def groundtruth(self) -> Trajectory:
        """``T_world_body`` (IMU frame) at every IMU stamp."""
        t = self.imu_times()
        return Trajectory(t, self.trajectory.poses(t))

    # --- generation --------------------------------------------------------------------

    def shader(self):
        """The scene's fixed shading state (shadow map, baked sky light, texture); built once."""
        if self._shader is None:
            from rocksight.simulation.camera import SceneShader
            from rocksight.simulation.noise import NoiseField
            from rocksight.simulation.shading import ShadowMap, bake_sky_visibility, draw_lighting

            t0 = time.perf_counter()
            rng = np.random.default_rng(self._seeds["light"])
            lighting = draw_lighting(rng, self.spec.scene, 1)
            scene, caster = self.world.scene, self.world.caster
            shadow = ShadowMap(caster, scene.vertices, lighting.sun, texel=0.02)
            sky = bake_sky_visibility(np.random.default_rng(self._seeds["sky"]), scene, caster, self.spec.sky_rays)
            texture = NoiseField.random(rng, 0.04, dim=3, octaves=2, waves_per_octave=4)
            periods = (self.spec.cloud_period * rng.uniform(0.8, 1.2), self.spec.cloud_period * rng.uniform(2.0, 2.6))
            self._shader = SceneShader(scene, caster, lighting, shadow, sky, texture,
                                       np.asarray(lighting.white_balance[0]), periods,
                                       tuple(rng.uniform(0, 2 * np.pi, 2)), self.spec.cloud_shadow)
            self.stats.seconds["shading_setup"] += time.perf_counter() - t0
        return self._shader

    def _events(self) -> list[tuple[float, int, str, int, float]]:
        """(nominal time, order, kind, index, earliest possible message time), sorted."""
        spec = self.spec
        events = [(float(t), 0, "imu", i, float(t)) for i, t in enumerate(self.imu_times())]
        t0 = spec.start_time
        n_sweeps = int(np.floor(spec.duration * spec.lidar_rate + 1e-9))
        events += [(t0 + (j + 1) / spec.lidar_rate, 1, "lidar", j, t0 + j / spec.lidar_rate) for j in range(n_sweeps)]
        n_frames = int(np.floor(spec.duration * spec.camera_rate - 0.5 + 1e-9)) + 1
        events += [(t0 + (i + 0.5) / spec.camera_rate, 2, "camera", i, t0 + (i + 0.5) / spec.camera_rate)
                   for i in range(n_frames)]
        events.sort()
        return events

    def generate(self) -> Iterator[tuple[Message, Any]]:
        """Yield ``(message, truth)`` in ``message.time`` order.

        truth is the :class:`~rocksight.simulation.sweep.Sweep` of a scan, the
        :class:`~rocksight.simulation.camera.Rendering` of an image (with
        ``exposure``), or ``(gyro_true, accel_true, gyro_bias, accel_bias)`` of an IMU sample.
        """
        from rocksight.simulation.camera import AutoExposure, CameraModel
        from rocksight.simulation.imu import simulate_imu
        from rocksight.simulation.sweep import LidarPattern

        spec, world = self.spec, self.world
        self.stats = _Stats()
        t0 = time.perf_counter()
        imu = simulate_imu(np.random.default_rng(self._seeds["imu"]), world.trajectory, spec, self.imu_times())
        self.stats.imu_bias = {"gyro_first": imu.gyro_bias[0].tolist(), "gyro_last": imu.gyro_bias[-1].tolist(),
                               "accel_first": imu.accel_bias[0].tolist(), "accel_last": imu.accel_bias[-1].tolist()}
        self.stats.seconds["imu"] += time.perf_counter() - t0
        rng_lidar = np.random.default_rng(self._seeds["lidar"])
        rng_camera = np.random.default_rng(self._seeds["camera"])
        points_per_second = spec.lidar_points_per_second
        pattern = LidarPattern.draw(rng_lidar, spec.lidar, spec.lidar_rate, points_per_second)
        camera = CameraModel(self.calibration.camera)
        ae = AutoExposure(spec.exposure_target, spec.exposure_gain, spec.exposure_range,
                          float(np.clip(spec.exposure_target / (spec.sensitivity * 0.25), *spec.exposure_range)))
        events = self._events()
        lower = np.minimum.accumulate(np.array([e[4] for e in events])[::-1])[::-1]
        farm = None
        if self.workers:
            frames = [e[3] for e in events if e[2] == "camera" and e[3] % (self.workers + 1)]
            farm = _FrameFarm(self.spec, self.seed, self.workers, frames)
        try:
            yield from self._emit(events, lower, imu, rng_lidar, rng_camera, pattern, camera, ae, farm)
        finally:
            if farm is not None:
                farm.close()

    def _emit(self, events, lower, imu, rng_lidar, rng_camera, pattern, camera, ae, farm
              ) -> Iterator[tuple[Message, Any]]:
        """The event loop of :meth:`generate`: make each message, release them in time order."""
        from rocksight.simulation.camera import Rendering, expose, render_image
        from rocksight.simulation.sweep import cast_sweep

        spec, world = self.spec, self.world
        T_imu_cam, T_imu_lidar = spec.T_imu_cam, spec.T_imu_lidar
        pending: list[tuple[float, int, Message, Any]] = []
        for k, (_nominal, _order, kind, i, _low) in enumerate(events):
            while pending and pending[0][0] <= lower[k]:
                _, _, msg, truth = heapq.heappop(pending)
                yield msg, truth
            start = time.perf_counter()
            if kind == "imu":
                msg = ImuSample(float(imu.t[i]), imu.gyro[i], imu.accel[i], topic=TOPICS["imu"])
                truth = (imu.gyro_true[i], imu.accel_true[i], imu.gyro_bias[i], imu.accel_bias[i])
            elif kind == "lidar":
                sweep = cast_sweep(rng_lidar, world.caster, world.scene, world.trajectory, pattern, i, T_imu_lidar,
                                   range_noise=spec.range_noise, min_range=spec.min_range, max_range=spec.max_range,
                                   dropout_reflectance=spec.dropout_reflectance, start=spec.start_time)
                fields = {} if sweep.ring is None else {"ring": sweep.ring}
                msg = LidarScan(sweep.stamp, sweep.xyz, sweep.offsets, sweep.intensity, fields, topic=TOPICS["lidar"])
                truth = sweep
                self.stats.counts["lidar_points"] += len(sweep.xyz)
            else:
                shader = self.shader()
                start = time.perf_counter()
                t = spec.start_time + (i + 0.5) / spec.camera_rate
                tau = ae.tau
                blur = None
                if spec.motion_blur:
                    tb = t + tau * (np.arange(4) + 0.5 - 2) / 4
                    blur = world.trajectory.poses(tb) @ T_imu_cam
                T_world_cam = world.trajectory.poses(np.array([t]))[0] @ T_imu_cam
                if farm is not None and i in farm.assigned:
                    radiance, hits = farm.get(i)
                    image, linear, brightness = expose(rng_camera, radiance, tau, shader.white_balance,
                                                       (camera.height, camera.width), sensitivity=spec.sensitivity,
                                                       sensor_noise=spec.sensor_noise)
                    rendering = Rendering(image, linear, hits, brightness)
                else:
                    rendering = render_image(rng_camera, shader, camera, T_world_cam, t, tau,
                                             sensitivity=spec.sensitivity, sensor_noise=spec.sensor_noise,
                                             blur_poses=blur)
                self.stats.exposures.append((t, tau, shader.sun_scale(t), rendering.brightness))
                ae.update(rendering.brightness)
                msg = CameraImage(t, rendering.image, exposure=tau, topic=TOPICS["camera"])
                truth = rendering
            self.stats.seconds[kind] += time.perf_counter() - start
            self.stats.counts[kind] += 1
            heapq.heappush(pending, (msg.time, k, msg, truth))
        while pending:
            _, _, msg, truth = heapq.heappop(pending)
            yield msg, truth

    def __iter__(self) -> Iterator[Message]:
        for message, _truth in self.generate():
            yield message


# --------------------------------------------------------------------------- camera frames in helper processes

_FARM: dict[str, Any] = {}


def _frame_radiance(seq: SimulatedSequence, camera, index: int):
    """(radiance (H*W, 3) float32, hits) of camera frame ``index`` (no motion blur)."""
    from rocksight.simulation.camera import frame_rays

    t = seq.spec.start_time + (index + 0.5) / seq.spec.camera_rate
    T_world_cam = seq.trajectory.poses(np.array([t]))[0] @ seq.spec.T_imu_cam
    o, d = frame_rays(camera, T_world_cam)
    return seq.shader().radiance(o, d, t)


def _farm_init(spec_dict: dict, seed: int) -> None:
    from rocksight.simulation.camera import CameraModel

    seq = SimulatedSequence(SequenceSpec.from_dict(spec_dict), seed)
    seq.shader()
    _FARM["seq"], _FARM["camera"] = seq, CameraModel(seq.calibration.camera)


def _farm_radiance(index: int):
    from rocksight.simulation.raycast import Hits

    radiance, hits = _frame_radiance(_FARM["seq"], _FARM["camera"], index)
    # smaller to send back: the renderer keeps float32 / int32
    return radiance, Hits(hits.hit, hits.distance.astype(np.float32), hits.face.astype(np.int32),
                          hits.uv.astype(np.float32))


class _FrameFarm:
    """Camera frames ray cast ahead in spawned helper processes, a few per worker in flight."""

    def __init__(self, spec: SequenceSpec, seed: int, workers: int, frames: list[int], ahead: int = 3) -> None:
        import multiprocessing
        from collections import deque
        from concurrent.futures import ProcessPoolExecutor

        # spawn, not fork: the parent's Embree scene and thread pools must not be copied
        self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                        initializer=_farm_init, initargs=(spec.to_dict(), seed))
        self.assigned = set(frames)
        self.queue = deque(frames)
        self.futures: dict[int, Any] = {}
        self.limit = ahead * workers
        self._fill()

    def _fill(self) -> None:
        while self.queue and len(self.futures) < self.limit:
            index = self.queue.popleft()
            self.futures[index] = self.pool.submit(_farm_radiance, index)

    def get(self, index: int):
        result = self.futures.pop(index).result()
        self._fill()
        return result

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


# --------------------------------------------------------------------------- writing a folder


def write_scene_ply(path: str | Path, scene: FieldScene) -> None:
    """The scene mesh as binary PLY (atomically): vertices ``x y z`` float32 with
    ``red green blue`` (the albedo through an sRGB-like curve, uchar), faces with
    ``vertex_indices``, ``semantic`` (uchar, class ids of ``CLASSES``) and ``instance``
    (int32 rock instance, -1 otherwise)."""
    from rocksight.io.atomic import atomic_path

    # written directly (header + two packed arrays): plyfile's list-property path
    # takes seconds on a few 100k faces; plyfile and other readers read this back
    v = np.empty(len(scene.vertices), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                                                ("red", "u1"), ("green", "u1"), ("blue", "u1")])
    for k, name in enumerate("xyz"):
        v[name] = scene.vertices[:, k]
    rgb = np.clip(np.rint(255.0 * np.clip(scene.vertex_albedo, 0, 1) ** (1 / 2.2)), 0, 255).astype(np.uint8)
    for k, name in enumerate(("red", "green", "blue")):
        v[name] = rgb[:, k]
    f = np.empty(len(scene.faces), dtype=[("n", "u1"), ("vertex_indices", "<i4", (3,)), ("semantic", "u1"),
                                          ("instance", "<i4")])
    f["n"] = 3
    f["vertex_indices"] = scene.faces
    f["semantic"] = scene.face_semantic
    f["instance"] = scene.face_instance
    header = ["ply", "format binary_little_endian 1.0", f"comment {GENERATOR}"]
    header += [f"comment class {k} {name}" for k, name in CLASSES.items()]
    header += [f"element vertex {len(v)}", "property float x", "property float y", "property float z",
               "property uchar red", "property uchar green", "property uchar blue",
               f"element face {len(f)}", "property list uchar int vertex_indices", "property uchar semantic",
               "property int instance", "end_header"]
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(("\n".join(header) + "\n").encode("ascii"))
            fh.write(v.tobytes())
            fh.write(f.tobytes())


def simulate_sequence(spec_or_preset: SequenceSpec | str, seed: int, out_dir: str | Path, *,
                      progress: Callable[[float, float], None] | None = None, storage: str = "sqlite3",
                      lidar_format: str = "pointcloud2", image_format: str = "raw", workers: int = 0) -> dict[str, Any]:
    """Simulate a traverse and write its folder (every file atomically).

    Writes ``bag/`` (ROS 2, via :func:`~rocksight.io.sequences.rosbag.write_rosbag2`),
    ``calibration.yaml``, ``groundtruth.tum`` (IMU frame, every IMU stamp),
    ``scene.ply``, ``exposure.csv`` (``t exposure_s sun_scale brightness`` per
    image) and ``sequence.json`` (spec, seed, counts, seconds per stage, sizes).

    Parameters
    ----------
    progress : called as ``progress(simulated_seconds, duration)`` after each message
    workers : helper processes ray casting camera frames (see :class:`SimulatedSequence`)

    Returns
    -------
    dict : the content of ``sequence.json``
    """
    from rocksight.io.atomic import write_json_atomic, write_text_atomic
    from rocksight.io.sequences.calibration import write_calibration
    from rocksight.io.sequences.rosbag import write_rosbag2
    from rocksight.io.trajectory import write_tum

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError("output exists and is not a folder", out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputError(f"cannot create output folder: {error.strerror}", out) from None
    t_start, cpu_start = time.perf_counter(), time.process_time()
    seq = SimulatedSequence(spec_or_preset, seed, workers=workers)
    spec = seq.spec
    t_world = time.perf_counter() - t_start

    def messages() -> Iterator[Message]:
        for message in seq:
            if progress is not None:
                progress(min(message.time - spec.start_time, spec.duration), spec.duration)
            yield message

    t0 = time.perf_counter()
    counts = write_rosbag2(out / "bag", messages(), seq.calibration, storage=storage, lidar_format=lidar_format,
                           image_format=image_format)
    t_bag = time.perf_counter() - t0
    t0 = time.perf_counter()
    write_calibration(out / "calibration.yaml", seq.calibration)
    write_tum(out / "groundtruth.tum", seq.groundtruth,
              header=f"{GENERATOR} {spec.name} seed {seq.seed}: T_world_imu, world z up, IMU clock")
    write_scene_ply(out / "scene.ply", seq.world.scene)
    rows = "\n".join(f"{t:.6f} {tau:.9g} {s:.6f} {b:.6f}" for t, tau, s, b in seq.stats.exposures)
    write_text_atomic(out / "exposure.csv", "# t exposure_s sun_scale brightness\n" + rows + "\n")
    t_files = time.perf_counter() - t0
    generation = sum(v for k, v in seq.stats.seconds.items())
    sizes = {"bag": int(sum(p.stat().st_size for p in (out / "bag").rglob("*") if p.is_file())),
             "scene.ply": (out / "scene.ply").stat().st_size}
    meta = {
        "generator": GENERATOR,
        "preset": spec.name,
        "seed": seq.seed,
        "spec": spec.to_dict(),
        "duration": spec.duration,
        "counts": {**seq.stats.counts, "topics": counts},
        "seconds": {**seq.world.timings, "world": t_world, **{k: v for k, v in seq.stats.seconds.items()},
                    "bag_encoding": t_bag - generation, "files": t_files,
                    "total": time.perf_counter() - t_start, "total_cpu": time.process_time() - cpu_start},
        "sizes": sizes,
        "stops_u": [float(u) for u in seq.world.stops],
        "imu_bias": seq.stats.imu_bias,  # rad/s and m/s^2, body frame
        "scene": {"n_faces": seq.world.scene.n_faces, "n_vertices": len(seq.world.scene.vertices),
                  "n_rocks": len(seq.world.scene.rocks), "extent": list(seq.world.scene_spec.extent)},
        "classes": {str(k): v for k, v in CLASSES.items()},
        "storage": storage, "lidar_format": lidar_format, "image_format": image_format,
        "camera_workers": seq.workers,  # seconds are the main process's (helpers' CPU not in total_cpu)
    }
    write_json_atomic(out / "sequence.json", meta)
    return meta
