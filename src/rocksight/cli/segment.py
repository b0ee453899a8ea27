"""``rocksight segment``: label every point of a cloud rock / non-rock."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from rocksight.cli import app
from rocksight.cli.direct import run_segment

METHODS = ("multimodal", "region-growing")


@app.command("segment")
def segment_command(
    cloud: Annotated[Path, typer.Argument(help="Input cloud: .ply .pcd .las .laz .npz .xyz .txt")],
    output: Annotated[Path, typer.Option("--output", "-o", help="Output cloud (PLY) with label and cluster per point.")],
    config: Annotated[Optional[Path], typer.Option("--config", "-c", help="TOML file overlaid on the defaults.")] = None,
    method: Annotated[str, typer.Option(help="multimodal (the paper's method) or region-growing (table 1's baseline).")] = "multimodal",
    center: Annotated[Optional[tuple[float, float, float]], typer.Option(help="Crop centre X Y Z (m), with --radius.")] = None,
    radius: Annotated[Optional[float], typer.Option(help="Crop radius R_work (m) around --center (2.7).")] = None,
    summary: Annotated[Optional[Path], typer.Option(help="Write a JSON summary: thresholds used, clusters, timings.")] = None,
) -> None:
    """Segment rock from a coloured point cloud (geometry and colour together).

    The output holds every input point in input order with `label` (1 rock,
    0 non-rock) and `cluster` (rock cluster id, -1 for non-rock), plus the
    input's own per-point properties.

    Examples:

      rocksight segment scan.ply -o scan_rocks.ply --summary scan_rocks.json

      rocksight segment map.laz -o near.ply --center 2 0 0 --radius 1.2
    """
    # the body shared with the typer-free path of plain invocations (rocksight.cli.direct)
    run_segment(cloud, output, config, method, center, radius, summary)
