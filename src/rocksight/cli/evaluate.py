"""``rocksight evaluate``: segmentation, the paper's table 1, trajectories."""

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


@evaluate_app.command("trajectory")
def evaluate_trajectory_command(
    estimate: Annotated[Path, typer.Argument(help="Estimated trajectory, TUM format (t x y z qx qy qz qw).")],
    truth: Annotated[Path, typer.Option(help="Reference trajectory, TUM format (e.g. groundtruth.tum of a simulated sequence).")],
    align: Annotated[str, typer.Option(help="Alignment before the ATE: se3 (rigid, Umeyama), sim3 (with scale), origin or none.")] = "se3",
    delta: Annotated[float, typer.Option(help="RPE step between the poses of a pair, in --delta-unit.")] = 1.0,
    delta_unit: Annotated[str, typer.Option(help="RPE step unit: s (seconds), m (metres travelled) or frames.")] = "s",
    max_diff: Annotated[float, typer.Option(help="Largest stamp difference (s) for two poses to be associated.")] = 0.01,
    json_out: Annotated[Optional[Path], typer.Option("--json", help="Also write the scores as JSON.")] = None,
) -> None:
    """Score a trajectory against a reference: ATE after SE(3) alignment and RPE
    (the TUM benchmark's definitions, as evo computes them).

    Example: rocksight evaluate trajectory traj.tum --truth seq/groundtruth.tum --delta 1 --delta-unit m
    """
    from rocksight.errors import InputError
    from rocksight.evaluation.trajectory import absolute_trajectory_error, relative_pose_error
    from rocksight.io.atomic import write_json_atomic
    from rocksight.io.trajectory import read_tum

    if align not in ("se3", "sim3", "origin", "none"):
        raise InputError(f"--align must be se3, sim3, origin or none, got {align!r}")
    if delta_unit not in ("s", "m", "frames"):
        raise InputError(f"--delta-unit must be s, m or frames, got {delta_unit!r}")
    if not delta > 0:
        raise InputError(f"--delta must be positive, got {delta}")
    est, ref = read_tum(estimate), read_tum(truth)
    try:
        ate = absolute_trajectory_error(est, ref, alignment=align, max_diff=max_diff)
        rpe = relative_pose_error(est, ref, delta=delta, unit=delta_unit, max_diff=max_diff)
    except ValueError as exc:
        raise InputError(str(exc), estimate) from None
    print(f"ATE ({align}, {ate.pairs} poses): RMSE {100 * ate.rmse:.2f} cm  mean {100 * ate.mean:.2f} cm  "
          f"median {100 * ate.median:.2f} cm  max {100 * ate.max:.2f} cm")
    print(f"RPE ({rpe.pairs} pairs, {delta:g} {delta_unit}): translation RMSE {100 * rpe.trans_rmse:.2f} cm  "
          f"rotation RMSE {rpe.rot_rmse_deg:.3f} deg")
    if json_out is not None:
        write_json_atomic(json_out, {"estimate": str(estimate), "truth": str(truth), "ate": ate.as_dict(),
                                     "rpe": rpe.as_dict()})


@evaluate_app.command("map")
def evaluate_map_command(
    map_cloud: Annotated[Path, typer.Argument(help="The map (PLY/PCD from `rocksight map`).")],
    scene: Annotated[Path, typer.Option(help="The true mesh: scene.ply of a simulated sequence.")],
    trajectory: Annotated[Optional[Path], typer.Option(help="The map's trajectory (TUM): aligns the map to the scene by its SE(3) alignment to the ground truth.")] = None,
    truth: Annotated[Optional[Path], typer.Option(help="Ground-truth trajectory (default: groundtruth.tum beside --scene).")] = None,
    json_out: Annotated[Optional[Path], typer.Option("--json", help="Also write the scores as JSON.")] = None,
) -> None:
    """Score a map against the true surface: each point's distance to the scene mesh
    (median, 90th percentile, share within 2 cm). Without --trajectory the map is taken
    to be in the scene's frame already.

    Example: rocksight evaluate map map.ply --scene seq/scene.ply --trajectory traj.tum
    """
    import numpy as np

    from rocksight.errors import InputError
    from rocksight.evaluation.mapping import map_accuracy, read_scene_mesh
    from rocksight.evaluation.trajectory import absolute_trajectory_error
    from rocksight.io import read_cloud
    from rocksight.io.atomic import write_json_atomic
    from rocksight.io.trajectory import read_tum

    cloud = read_cloud(map_cloud)
    vertices, faces, _ = read_scene_mesh(scene)
    T, aligned_by = None, "none (the map is in the scene's frame)"
    if trajectory is not None:
        truth = truth or scene.parent / "groundtruth.tum"
        try:
            ate = absolute_trajectory_error(read_tum(trajectory), read_tum(truth), max_diff=0.02)
        except ValueError as exc:
            raise InputError(str(exc), trajectory) from None
        T, aligned_by = np.array(ate.T_ref_est), f"trajectory SE(3) alignment (ATE {100 * ate.rmse:.2f} cm)"
    acc, _ = map_accuracy(cloud.xyz, vertices, faces, T_scene_map=T, aligned_by=aligned_by)
    print(f"map {acc.points} points vs {len(faces)} faces ({aligned_by}): distance to the true surface "
          f"median {100 * acc.median:.2f} cm  90% {100 * acc.p90:.2f} cm  mean {100 * acc.mean:.2f} cm  "
          f"within 2 cm {100 * acc.within_2cm:.1f} %")
    if json_out is not None:
        write_json_atomic(json_out, {"map": str(map_cloud), "scene": str(scene), **acc.as_dict(),
                                     "colour": "not scored here (the camera's colour error is scored by its own command)"})
