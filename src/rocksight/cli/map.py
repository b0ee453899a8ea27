"""``rocksight map``: the map (points, normals, colours) and the trajectory from a sensor sequence."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from rocksight.cli import app


@app.command("map")
def map_command(
    sequence: Annotated[str, typer.Argument(help="A simulated sequence folder, a ROS 1 .bag or ROS 2 bag folder "
                                                 "(with --calibration), a folder of PLY/PCD scans, or sim:PRESET[:SEED].")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Output map: .ply (binary, normals, colours) or .pcd.")],
    trajectory: Annotated[Optional[Path], typer.Option(help="Write the trajectory (IMU/body frame, sensor time) in TUM format.")] = None,
    calibration: Annotated[Optional[Path], typer.Option(help="calibration.yaml (needed for a bag that has none beside it).")] = None,
    mode: Annotated[str, typer.Option(help="auto (the richest the sequence allows), lvio (LiDAR+IMU+camera: coloured map), lio (LiDAR+IMU), lo (LiDAR only).")] = "auto",
    no_imu: Annotated[bool, typer.Option("--no-imu", help="Ignore the IMU: the same as --mode lo.")] = False,
    lidar_topic: Annotated[Optional[str], typer.Option(help="LiDAR topic (default: the calibration's, or the only one).")] = None,
    imu_topic: Annotated[Optional[str], typer.Option(help="IMU topic (default: the calibration's, or the only one).")] = None,
    camera_topic: Annotated[Optional[str], typer.Option(help="Camera topic (default: the calibration's, or the only one).")] = None,
    voxel: Annotated[Optional[float], typer.Option(help="Output map voxel edge in m (default: mapping.output_voxel).")] = None,
    summary: Annotated[Optional[Path], typer.Option(help="Write a JSON summary: mode, frames, statuses, per-stage times, real-time factor, config.")] = None,
    config: Annotated[Optional[Path], typer.Option("--config", "-c", help="TOML file overlaid on the defaults.")] = None,
    max_frames: Annotated[int, typer.Option(help="Stop after this many scans (0: all).")] = 0,
) -> None:
    """Map a sensor sequence: LiDAR-visual-inertial odometry (or LiDAR+IMU, or
    LiDAR only) into a world-frame map with normals (and colours with the
    camera), and the body trajectory for `evo` or `rocksight evaluate
    trajectory`. Without a camera (modes lio, lo) the map has no colour.
    A lost track stops the run (exit 1, nothing written but the summary).

    Examples:

      rocksight map seq/ -o map.ply --trajectory traj.tum --summary map.json

      rocksight map run.bag --calibration rig.yaml -o map.pcd --mode lo
    """
    import sys

    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from rocksight.config import load_config
    from rocksight.errors import InputError
    from rocksight.io.clouds import supported_extensions
    from rocksight.io.sequences import open_sequence
    from rocksight.mapping.pipeline import MappingPipeline
    from rocksight.pipeline import config_values

    if max_frames < 0:
        raise InputError(f"--max-frames must be 0 (all) or positive, got {max_frames}")
    if output.suffix.lower() not in supported_extensions():
        raise InputError(f"unsupported map format {output.suffix!r} (use .ply or .pcd)", output)
    for path in (output, trajectory, summary):
        if path is not None and not path.parent.resolve().is_dir():
            raise InputError("output folder does not exist", path.parent)
    cfg = load_config(config)
    if voxel is not None:
        if not voxel > 0:
            raise InputError(f"--voxel must be positive, got {voxel}")
        cfg.mapping.output_voxel = float(voxel)
    if no_imu:
        if mode not in ("auto", "lo"):
            raise InputError(f"--no-imu contradicts --mode {mode}")
        mode = "lo"
    topics = {k: v for k, v in (("lidar_topic", lidar_topic), ("imu_topic", imu_topic),
                                ("camera_topic", camera_topic)) if v}
    seq = open_sequence(sequence, calibration=calibration, **topics)
    with config_values(config):  # a value the odometry or the output map rejects is the config file's error
        pipeline = MappingPipeline(seq, cfg, mode=mode, map_path=output, trajectory_path=trajectory,
                                   summary_path=summary, max_frames=max_frames)
    total = _scan_count(seq)
    console = Console(stderr=True)
    with Progress(TextColumn("mapping ({task.fields[mode]})"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[rtf]}"), TimeElapsedColumn(), console=console, transient=True) as bar:
        task = bar.add_task("map", total=total, mode=pipeline.mode, rtf="")

        def show(progress) -> None:
            bar.update(task, completed=progress.frames,
                       rtf=f"{progress.real_time_factor:.2f}x real time  {progress.status}")

        pipeline.on_progress = show
        result = pipeline.run()
    if result["status"] != "ok":
        print(f"rocksight: error: {result['message']}; nothing written"
              + (f" but the summary {summary}" if summary else ""), file=sys.stderr)
        raise typer.Exit(1)
    m = result["map"]
    colour = "coloured" if m["colour"] else "no colour (no camera colouring in this mode)"
    print(f"{result['frames']} scans ({result['mode']}), {result['real_time_factor']:.2f}x real time; "
          f"map {m['points']} points at {m['voxel'] * 100:g} cm, normals, {colour} -> {output}"
          + (f"; trajectory {result['trajectory']['poses']} poses -> {trajectory}" if trajectory else ""))


def _scan_count(sequence) -> int | None:
    counts = getattr(sequence, "message_counts", None)
    if isinstance(counts, dict) and "lidar" in counts:
        return int(counts["lidar"])
    files = getattr(sequence, "files", None)
    return len(files) if files is not None else None
