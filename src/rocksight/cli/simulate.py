"""``rocksight simulate``: simulated field data with ground truth."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from rocksight.cli import simulate_app


@simulate_app.command("scene")
def simulate_scene_command(
    output: Annotated[Path, typer.Option("--output", "-o", help="Output folder (created if missing).")],
    preset: Annotated[str, typer.Option(help="Scene preset: S1, S2, S3 (the paper's data sets) or a hard condition.")] = "S1",
    seed: Annotated[int, typer.Option(help="Random seed: the same seed gives the same scene.")] = 0,
    points: Annotated[Optional[int], typer.Option(help="Override the preset's point count.")] = None,
) -> None:
    """Simulate a field scene: a coloured cloud and its ground-truth labels.

    Writes DIR/cloud.ply (x y z red green blue), DIR/truth.npz (label, semantic,
    instance per point) and DIR/scene.json (the scene's parameters).

    Example: rocksight simulate scene --preset S2 --seed 3 -o s2
    """
    import dataclasses

    from rocksight.errors import InputError
    from rocksight.simulation import PRESETS, preset_spec, simulate_scene, write_scene

    if preset not in PRESETS:
        raise InputError(f"unknown preset {preset!r}: choose one of {', '.join(PRESETS)}")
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
