"""``rocksight simulate``: simulated field data with ground truth."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from rocksight.cli import simulate_app


@simulate_app.command("scene")
def simulate_scene_command(
    output: Annotated[Path, typer.Option("--output", "-o", help="Output folder (created if missing).")],
    preset: Annotated[str, typer.Option(help="Scene preset: S1, S2, S3 (the paper's data sets), a hard condition, "
                                             "blocks, slabs, low_sensor, outcrop, a field confuser (scree, talus, "
                                             "forest, forest_sparse, river_bar), or a close-range camera-frame view: "
                                             "closerange_rgbd, closerange_stereo, closerange_lidar, "
                                             "closerange_lidar_rings.")] = "S1",
    seed: Annotated[int, typer.Option(help="Random seed: the same seed gives the same scene.")] = 0,
    points: Annotated[Optional[int], typer.Option(help="Override the preset's point count.")] = None,
    ground: Annotated[str, typer.Option(help="Close-range views only: plain, or cluttered (the rock sunk 10-50 % in "
                                             "a gravel bed on a 0-12 deg slope; the same rock, pose and noise as "
                                             "plain for the same seed).")] = "plain",
    ranges: Annotated[str, typer.Option(help="Close-range views only: default (the pose experiment's ranges), or "
                                             "wide (rock 0.15-0.6 m, camera 0.5-1.0 m, tilt 30-70 deg, the rock "
                                             "partly out of the frame, low sun and cast shadows, rock-coloured "
                                             "stones, 16-beam rings).")] = "default",
) -> None:
    """Simulate a field scene: a coloured cloud and its ground-truth labels.

    Writes DIR/cloud.ply (x y z red green blue), DIR/truth.npz (label, semantic,
    instance per point) and DIR/scene.json (the scene's parameters).

    A closerange_* preset writes one rock among soil and pebbles seen by an arm
    camera (RGB-D, stereo or sparse LiDAR) in the camera optical frame:
    DIR/cloud.ply, DIR/truth.npz (label, semantic, true_points), DIR/T_base_cam.txt
    (the hand-eye, arm base level) and DIR/view.json. ``--ground cluttered`` sinks
    its rock in a gravel bed on sloping ground; ``--ranges wide`` draws harder views
    (see simulation.closerange.WIDE_RANGES).

    Examples:

      rocksight simulate scene --preset S2 --seed 3 -o s2

      rocksight simulate scene --preset closerange_stereo --seed 1 -o v1 &&
      rocksight pose v1/cloud.ply --hand-eye v1/T_base_cam.txt -o v1/pose.json
    """
    import dataclasses

    from rocksight.errors import InputError
    from rocksight.simulation import PRESETS, preset_spec, simulate_scene, write_scene
    from rocksight.simulation.closerange import CLOSERANGE_PRESETS

    if preset not in PRESETS and preset not in CLOSERANGE_PRESETS:
        raise InputError(f"unknown preset {preset!r}: choose one of {', '.join([*PRESETS, *CLOSERANGE_PRESETS])}")
    if output.exists() and not output.is_dir():
        raise InputError("output exists and is not a folder", output)
    # the close-range views' own options: their values, the first one the default
    view_options = {"--ground": (ground, ("plain", "cluttered")), "--ranges": (ranges, ("default", "wide"))}
    if preset in CLOSERANGE_PRESETS:
        import numpy as np

        from rocksight.simulation.closerange import simulate_camera_view, write_camera_view

        if points is not None:
            raise InputError("--points does not apply to a close-range view (the sensor decides)")
        for name, (value, allowed) in view_options.items():
            if value not in allowed:
                raise InputError(f"{name} must be {' or '.join(allowed)}, got {value!r}")
        view = simulate_camera_view(np.random.default_rng(seed), kind=CLOSERANGE_PRESETS[preset], ground=ground,
                                    ranges=ranges)
        write_camera_view(view, output)
        info = view.info
        print(f"{preset} seed {seed}: {info['n_points']} points, {info['n_rock_points']} rock, {info['shape']} rock "
              f"{info['rock_size_m']:.2f} m at {info['distance_m']:.2f} m, tilt {info['tilt_deg']:.0f} deg"
              f"{' on cluttered ground' if ground == 'cluttered' else ''}"
              f"{' (wide ranges)' if ranges == 'wide' else ''} -> {output}")
        return
    for name, (value, allowed) in view_options.items():
        if value != allowed[0]:
            raise InputError(f"{name} applies to a close-range view only, not to the field preset {preset!r}")
    spec = preset_spec(preset)
    if points is not None:
        if points < 100:
            raise InputError(f"--points must be at least 100, got {points}")
        spec = dataclasses.replace(spec, n_points=points)
    if output.exists() and not output.is_dir():
        raise InputError("output exists and is not a folder", output)
    output.mkdir(parents=True, exist_ok=True)
    scene = simulate_scene(spec, seed=seed)
    write_scene(scene, output)
    rock = int(scene.label.sum())
    print(f"{preset} seed {seed}: {len(scene.cloud)} points, {rock} rock ({100 * rock / len(scene.cloud):.1f} %) -> {output}")


@simulate_app.command("sequence")
def simulate_sequence_command(
    output: Annotated[Path, typer.Option("--output", "-o", help="Output folder (created if missing).")],
    preset: Annotated[str, typer.Option(help="Sequence preset: short (~5 s, tests), traverse (60 s), flat (20 s, "
                                             "open flat ground: a degenerate case).")] = "short",
    seed: Annotated[int, typer.Option(help="Random seed: the same seed gives the same sequence.")] = 0,
    lidar: Annotated[Optional[str], typer.Option(help="LiDAR pattern: avia (Livox-Avia-like rosette), spinning16 "
                                                      "or spinning32 (default: the preset's).")] = None,
    storage: Annotated[str, typer.Option(help="ROS 2 bag storage: sqlite3 or mcap.")] = "sqlite3",
    image_format: Annotated[str, typer.Option(help="Images in the bag: raw (sensor_msgs/Image), jpeg or png "
                                                   "(sensor_msgs/CompressedImage).")] = "raw",
    lidar_format: Annotated[str, typer.Option(help="LiDAR messages: pointcloud2 (sensor_msgs/PointCloud2, per-point "
                                                   "'t') or livox (livox_ros_driver2/CustomMsg).")] = "pointcloud2",
    motion_blur: Annotated[bool, typer.Option("--motion-blur", help="Blur images over their exposure time.")] = False,
    duration: Annotated[Optional[float], typer.Option(help="Override the preset's duration (s); the robot stands "
                                                           "still for the first 2 s.")] = None,
    workers: Annotated[int, typer.Option(help="Helper processes ray casting camera frames (0: none); the output "
                                              "is the same either way; helps when cores are idle.")] = 0,
) -> None:
    """Simulate a field traverse: LiDAR, camera and IMU streams with ground truth.

    Writes DIR/bag (ROS 2: sensor_msgs/PointCloud2 with per-point time 't',
    sensor_msgs/Imu, sensor_msgs/Image or CompressedImage), DIR/calibration.yaml,
    DIR/groundtruth.tum (IMU frame, gravity-aligned world), DIR/scene.ply (the
    mesh with per-face semantic and instance), DIR/exposure.csv (true exposure
    time per image) and DIR/sequence.json (spec, counts, timings, sizes).

    Examples:

      rocksight simulate sequence --preset short --seed 0 -o short

      rocksight simulate sequence --preset traverse --lidar spinning32 --storage mcap --image-format jpeg -o trav
    """
    import time

    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from rocksight.errors import InputError
    from rocksight.simulation.sequence import simulate_sequence
    from rocksight.simulation.sequence_spec import LIDAR_PATTERNS, SEQUENCE_PRESETS, sequence_preset

    if preset not in SEQUENCE_PRESETS:
        raise InputError(f"unknown preset {preset!r}: choose one of {', '.join(SEQUENCE_PRESETS)}")
    if lidar is not None and lidar not in LIDAR_PATTERNS:
        raise InputError(f"unknown --lidar {lidar!r}: choose one of {', '.join(LIDAR_PATTERNS)}")
    if storage not in ("sqlite3", "mcap"):
        raise InputError(f"unknown --storage {storage!r}: choose sqlite3 or mcap")
    if image_format not in ("raw", "jpeg", "png"):
        raise InputError(f"unknown --image-format {image_format!r}: choose raw, jpeg or png")
    if lidar_format not in ("pointcloud2", "livox"):
        raise InputError(f"unknown --lidar-format {lidar_format!r}: choose pointcloud2 or livox")
    spec = sequence_preset(preset, lidar=lidar)
    if motion_blur:
        spec = spec.replace(motion_blur=True)
    if duration is not None:
        if not spec.still < duration <= 3600:
            raise InputError(f"--duration must be more than the {spec.still:g} s standing start and at most 3600 s, "
                             f"got {duration:g}")
        spec = spec.replace(duration=float(duration))
    if not 0 <= workers <= 16:
        raise InputError(f"--workers must be in 0..16, got {workers}")
    if output.exists() and not output.is_dir():
        raise InputError("output exists and is not a folder", output)
    start = time.perf_counter()
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.completed:.1f}/{task.total:.0f} s"),
                  TimeElapsedColumn(), transient=True) as bar:
        task = bar.add_task(f"simulating {spec.name}", total=spec.duration)
        meta = simulate_sequence(spec, seed, output, storage=storage, image_format=image_format, lidar_format=lidar_format,
                                 workers=workers,
                                 progress=lambda done, total: bar.update(task, completed=done))
    c = meta["counts"]
    size = meta["sizes"]["bag"] / 1e6
    print(f"{spec.name} seed {seed} ({spec.lidar}): {spec.duration:g} s, {c['lidar']} scans ({c['lidar_points']} points), "
          f"{c['camera']} images, {c['imu']} IMU samples; bag {size:.1f} MB; {time.perf_counter() - start:.1f} s -> {output}")
