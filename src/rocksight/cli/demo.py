"""``rocksight demo``: the whole chain on a simulated traverse, or the segmenter alone on a simulated scene."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from rocksight.cli import app


@app.command("demo")
def demo_command(
    output: Annotated[Path, typer.Option("--output", "-o", help="Output folder.")] = Path("rocksight-demo"),
    scene_only: Annotated[bool, typer.Option("--scene-only", help="Skip the sensors and the mapping: segment a simulated coloured cloud (scene preset S1, ...) directly (~15 s).")] = False,
    preset: Annotated[Optional[str], typer.Option(help="Sequence preset of the full chain (short, traverse, flat; default short), or with --scene-only the scene preset (S1, S2, S3, ...; default S1).")] = None,
    seed: Annotated[int, typer.Option(help="Sequence or scene seed.")] = 0,
    config: Annotated[Optional[Path], typer.Option("--config", "-c", help="TOML file overlaid on the defaults.")] = None,
    crop_radius: Annotated[float, typer.Option(help="Full chain: crop radius (m) around the robot's final pose (2.7).")] = 2.0,
    compare_direct: Annotated[bool, typer.Option("--compare-direct/--no-compare-direct", help="Full chain: also segment the same crop simulated directly by the scene simulator, and report both.")] = True,
    mapped: Annotated[bool, typer.Option("--mapped", hidden=True, help="The full chain (now the default; kept for old scripts).")] = False,
) -> None:
    """The whole perception chain on simulated data, scored against the truth.

    By default the full chain from sensor streams: a short simulated traverse
    (LiDAR, camera, IMU) is mapped (map.ply, trajectory.tum, map.json; coloured
    from the camera, LiDAR+IMU+camera mapping), the map is cropped at the
    robot's final pose (2.7), segmented and a sampling pose planned on it
    (segmented.ply, pose.json, summary.json with the map and segmentation
    scores against the true mesh, figure.png). The same crop simulated directly
    by the scene simulator is segmented beside it for comparison.

    With --scene-only: a simulated coloured cloud (the segmenter's test scenes)
    is segmented, a pose planned, and the segmented PLY (label and cluster as
    scalar fields for CloudCompare), summary JSON, pose JSON and a top-down
    figure like the paper's fig. 7 are written.

    Examples: rocksight demo -o demo-out;  rocksight demo --scene-only -o demo-scene
    """
    from rocksight.errors import InputError
    from rocksight.pipeline import DemoPipeline, MappedDemoPipeline

    if scene_only and mapped:
        raise InputError("--scene-only and --mapped exclude each other")
    if scene_only:
        from rocksight.simulation import PRESETS

        preset = preset or "S1"
        if preset not in PRESETS:
            raise InputError(f"unknown scene preset {preset!r}: choose one of {', '.join(PRESETS)}")
        DemoPipeline(output_dir=output, preset=preset, seed=seed, config_path=config).run()
        return

    from rocksight.simulation.sequence_spec import SEQUENCE_PRESETS

    preset = preset or "short"
    if preset not in SEQUENCE_PRESETS:
        raise InputError(f"unknown sequence preset {preset!r}: choose one of {', '.join(SEQUENCE_PRESETS)} "
                         "(scene presets go with --scene-only)")
    if not crop_radius > 0:
        raise InputError(f"--crop-radius must be positive, got {crop_radius}")
    MappedDemoPipeline(output_dir=output, preset=preset, seed=seed, crop_radius=crop_radius, config_path=config,
                       compare_direct=compare_direct).run()
