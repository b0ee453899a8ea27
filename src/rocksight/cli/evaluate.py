"""``rocksight evaluate segmentation`` and ``rocksight evaluate table1``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from rocksight.cli import evaluate_app


@evaluate_app.command("segmentation")
def evaluate_segmentation_command(
    predicted: Annotated[Path, typer.Argument(help="Segmented cloud (PLY with a `label` property) or a label file.")],
    truth: Annotated[Path, typer.Option(help="Ground-truth labels: truth.npz from `simulate`, a PLY with `label`, .npy or text.")],
    json_out: Annotated[Optional[Path], typer.Option("--json", help="Also write the scores as JSON.")] = None,
) -> None:
    """Score a segmentation against ground truth: the paper's accuracy (3.1),
    rock IoU, precision, recall and F1.

    Example: rocksight evaluate segmentation out.ply --truth scene/truth.npz
    """
    from rocksight.evaluation.metrics import segmentation_scores
    from rocksight.io import read_labels
    from rocksight.io.atomic import write_json_atomic

    pred = read_labels(predicted)
    true = read_labels(truth, n_points=len(pred))
    s = segmentation_scores(pred, true)
    print(f"points {s.points}  correct {s.correct}  accuracy {100 * s.accuracy:.2f} %  "
          f"rock IoU {s.rock_iou:.3f}  precision {s.precision:.3f}  recall {s.recall:.3f}  F1 {s.f1:.3f}")
    if json_out is not None:
        write_json_atomic(json_out, s.as_dict())


@evaluate_app.command("table1")
def evaluate_table1_command(
    seed: Annotated[int, typer.Option(help="Seed of the simulated S1-S3 scenes.")] = 0,
    config: Annotated[Optional[Path], typer.Option("--config", "-c", help="TOML file overlaid on the defaults.")] = None,
    ablations: Annotated[bool, typer.Option(help="Also run the ablations (geometry only, colour only, one round).")] = True,
    json_out: Annotated[Optional[Path], typer.Option("--json", help="Also write the table as JSON.")] = None,
) -> None:
    """Rerun the paper's table 1 on simulated S1-S3: region growing against the
    multimodal method, with the paper's figures beside them.

    Example: rocksight evaluate table1 --seed 0 --json table1.json
    """
    from rich.console import Console

    from rocksight.config import load_config
    from rocksight.evaluation.table1 import format_table1, run_table1, table1_as_dict
    from rocksight.io.atomic import write_json_atomic

    console = Console(stderr=True)
    with console.status("running table 1") as status:
        rows = run_table1(load_config(config), seed=seed, ablations=ablations,
                          on_step=lambda msg: status.update(msg))

    print(format_table1(rows))
    if json_out is not None:
        write_json_atomic(json_out, table1_as_dict(rows))
