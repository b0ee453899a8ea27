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
) -> None:
    """Simulate a field scene, segment its rock, plan a sampling pose, and write
    the segmented PLY (label and cluster as scalar fields for CloudCompare), a
    summary JSON, the pose JSON and a top-down figure like the paper's fig. 7.

    Example: rocksight demo -o demo-out
    """
    from rocksight.errors import InputError
    from rocksight.pipeline import DemoPipeline
    from rocksight.simulation import PRESETS

    if preset not in PRESETS:
        raise InputError(f"unknown preset {preset!r}: choose one of {', '.join(PRESETS)}")
    DemoPipeline(output_dir=output, preset=preset, seed=seed, config_path=config).run()
