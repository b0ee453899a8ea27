"""``rocksight demo``: the whole pipeline on a built-in simulated scene."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from rocksight.cli import app


@app.command("demo")
def demo_command(
    output: Annotated[Path, typer.Option("--output", "-o", help="Output folder.")] = Path("rocksight-demo"),
    preset: Annotated[str, typer.Option(help="Scene preset (S1, S2, S3, ...).")] = "S1",
    seed: Annotated[int, typer.Option(help="Scene seed.")] = 0,
    config: Annotated[Optional[Path], typer.Option("--config", "-c", help="TOML file overlaid on the defaults.")] = None,
    mapped: Annotated[bool, typer.Option("--mapped", help="The full chain from sensor streams: simulate the short traverse, map it, crop the map at the final pose, segment, plan (~1 min).")] = False,
    crop_radius: Annotated[float, typer.Option(help="With --mapped: crop radius (m) around the robot's final pose (2.7).")] = 2.0,
) -> None:
    """Simulate a field scene, segment its rock, plan a sampling pose, and write
    the segmented PLY (label and cluster as scalar fields for CloudCompare), a
    summary JSON, the pose JSON and a top-down figure like the paper's fig. 7.

    With --mapped it starts from the sensors instead: a simulated traverse
    (LiDAR, camera, IMU) is mapped (map.ply, trajectory.tum, map.json), the map
    is cropped at the robot's final pose, segmented and a pose planned on it
    (segmented.ply, pose.json, summary.json with the map and segmentation
    scores against the true mesh). The map is coloured from the camera
    (LiDAR+IMU+camera mapping).

    Examples: rocksight demo -o demo-out;  rocksight demo --mapped -o demo-mapped
    """
    from rocksight.errors import InputError
    from rocksight.pipeline import DemoPipeline, MappedDemoPipeline
    from rocksight.simulation import PRESETS

    if mapped:
        if not crop_radius > 0:
            raise InputError(f"--crop-radius must be positive, got {crop_radius}")
        MappedDemoPipeline(output_dir=output, seed=seed, crop_radius=crop_radius, config_path=config).run()
        return

    if preset not in PRESETS:
        raise InputError(f"unknown preset {preset!r}: choose one of {', '.join(PRESETS)}")
    DemoPipeline(output_dir=output, preset=preset, seed=seed, config_path=config).run()
