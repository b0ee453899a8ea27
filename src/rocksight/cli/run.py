"""``rocksight run``: segment a cloud and plan a sampling pose in one go."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from rocksight.cli import app


@app.command("run")
def run_command(
    cloud: Annotated[Path, typer.Argument(help="Input cloud: .ply .pcd .las .laz .npz .xyz .txt")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Output folder (created if missing).")],
    config: Annotated[Optional[Path], typer.Option("--config", "-c", help="TOML file overlaid on the defaults.")] = None,
    hand_eye: Annotated[Optional[Path], typer.Option("--hand-eye", help="T_base_cam: text file, 4 rows of 4 numbers.")] = None,
    camera_pose: Annotated[Optional[Path], typer.Option("--camera-pose", help="T_world_cam: the camera's pose in the cloud's frame.")] = None,
    center: Annotated[Optional[tuple[float, float, float]], typer.Option(help="Crop centre X Y Z (m), with --radius.")] = None,
    radius: Annotated[Optional[float], typer.Option(help="Crop radius R_work (m) around --center.")] = None,
) -> None:
    """Segment rock and plan a sampling pose: writes DIR/segmented.ply,
    DIR/summary.json, DIR/pose.json and DIR/figure.png.

    Example: rocksight run view.ply -o out --hand-eye T_base_cam.txt
    """
    from rocksight.pipeline import RunPipeline

    RunPipeline(cloud_path=cloud, output_dir=output, config_path=config, hand_eye_path=hand_eye,
                camera_pose_path=camera_pose, center=center, radius=radius).run()
