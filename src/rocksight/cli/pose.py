"""``rocksight pose`` (DESIGN §4) and ``rocksight evaluate table2`` (paper §3.2)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from rocksight.cli import app, evaluate_app


@app.command("pose")
def pose_command(
    cloud: Annotated[Path, typer.Argument(help="Input cloud (camera frame unless --camera-pose): .ply .pcd .las .laz .npz .xyz")],
    output: Annotated[Path, typer.Option("--output", "-o", help="POSE.json to write.")],
    hand_eye_path: Annotated[Optional[Path], typer.Option("--hand-eye", help="T_base_cam: text file, 4 rows of 4 numbers. "
                                                     "Default: arm.T_base_cam of the config (identity: camera frame = arm base frame).")] = None,
    camera_pose: Annotated[Optional[Path], typer.Option("--camera-pose", help="T_world_cam: the camera's pose in the cloud's frame (4x4 text).")] = None,
    labels: Annotated[Optional[Path], typer.Option("--labels", help="Segmented PLY of CLOUD (from `rocksight segment`); skips segmentation.")] = None,
    config: Annotated[Optional[Path], typer.Option("--config", "-c", help="TOML file overlaid on the defaults.")] = None,
) -> None:
    """Plan where to strike and with what arm pose: sampling point, outward normal,
    T_target in the arm base frame, and the arm's joints (or why not).

    "Up" for the segmentation comes from the frame: with --camera-pose the
    cloud is in the world frame (+z); with --hand-eye, the arm base's up in the
    camera frame (config gravity.base_up); otherwise it is estimated. The
    JSON's input.up_source says which.

    "No rock" and "no reachable point" are normal outcomes (exit 0), reported in
    the JSON's `status` and `message`, with every candidate tried and why it was
    rejected.

    Examples:

      rocksight pose view.ply -o pose.json --hand-eye T_base_cam.txt

      rocksight pose map.ply -o pose.json --labels map_rocks.ply --camera-pose T_world_cam.txt --hand-eye T_base_cam.txt
    """
    import sys

    from rocksight.pipeline import PosePipeline

    PosePipeline(cloud_path=cloud, output_path=output, config_path=config, hand_eye_path=hand_eye_path,
                 camera_pose_path=camera_pose, labels_path=labels).run()
    sys.stdout.flush()


@evaluate_app.command("table2")
def table2_command(
    cases: Annotated[int, typer.Option(help="Simulated views (sampling points), >= 5 for the paper's table.")] = 8,
    seed: Annotated[int, typer.Option(help="Seed of the first view (view k uses seed + k).")] = 0,
    segment: Annotated[bool, typer.Option("--segment/--truth-clusters", help="Clusters from the segmenter instead of the ground-truth rock mask.")] = False,
    config: Annotated[Optional[Path], typer.Option("--config", "-c", help="TOML file overlaid on the defaults.")] = None,
    json_out: Annotated[Optional[Path], typer.Option("--json", help="Also write the rows and means as JSON.")] = None,
) -> None:
    """Rerun the sampling-pose experiment (paper §3.2, table 2) on simulated
    close-range views at 0.7 m: position error (3.2) and normal error (3.3)
    per sampling point, the means, and the paper's 0.696 cm and 1.44 deg.

    Example: rocksight evaluate table2 --cases 8 --json table2.json
    """
    from rocksight.config import load_config
    from rocksight.errors import InputError
    from rocksight.evaluation.table2 import format_table2, run_table2
    from rocksight.io.atomic import write_json_atomic

    if cases < 1:
        raise InputError(f"--cases must be >= 1, got {cases}")
    result = run_table2(cases, seed, config=load_config(config), segment=segment)
    print(format_table2(result))
    if json_out is not None:
        write_json_atomic(json_out, result.as_dict())
