"""``rocksight pose`` (DESIGN §4) and ``rocksight evaluate table2`` (paper §3.2)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from rocksight.cli import app, evaluate_app


def _clusters_from_labels(path: Path, n_points: int):
    """Rock cluster ids (N,) int32 from a segmented PLY (``cluster``, else ``label`` as one cluster)."""
    import numpy as np

    from rocksight.errors import InputError
    from rocksight.io import read_cloud

    seg = read_cloud(path)
    if len(seg) != n_points:
        raise InputError(f"has {len(seg)} points, the cloud has {n_points}: not a segmentation of it", path)
    attrs = seg.attributes
    for name in ("cluster", "scalar_cluster"):
        if name in attrs:
            return np.asarray(attrs[name]).astype(np.int64).ravel()
    for name in ("label", "scalar_label", "labels"):
        if name in attrs:
            return np.where(np.asarray(attrs[name]).ravel() != 0, 0, -1)
    raise InputError("no `cluster` or `label` property: not a segmented cloud (see `rocksight segment`)", path)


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

    "No rock" and "no reachable point" are normal outcomes (exit 0), reported in
    the JSON's `status` and `message`, with every candidate tried and why it was
    rejected.

    Examples:

      rocksight pose view.ply -o pose.json --hand-eye T_base_cam.txt

      rocksight pose map.ply -o pose.json --labels map_rocks.ply --camera-pose T_world_cam.txt --hand-eye T_base_cam.txt
    """
    import sys
    import time

    import numpy as np

    from rocksight.config import load_config
    from rocksight.geometry.transforms import read_transform
    from rocksight.io import read_cloud
    from rocksight.io.atomic import write_json_atomic
    from rocksight.sampling import SamplingPlanner
    from rocksight.pipeline import hand_eye, pose_record

    cfg = load_config(config)
    # Check every input before the slow work.
    T_base_cam = hand_eye(hand_eye_path, cfg)
    T_world_cam = read_transform(camera_pose) if camera_pose else None
    points = read_cloud(cloud)
    planner = SamplingPlanner.from_config(cfg)

    t0 = time.perf_counter()
    if labels is not None:
        clusters = _clusters_from_labels(labels, len(points))
        source = f"labels file {labels}"
    else:
        from rocksight.segmentation import RockSegmenter

        clusters = RockSegmenter.from_config(cfg.segmentation).segment(points).cluster
        source = "rocksight segmenter (multimodal)"
    t1 = time.perf_counter()
    plan = planner.plan(points, clusters, T_base_cam=T_base_cam, T_world_cam=T_world_cam)
    t2 = time.perf_counter()

    out = pose_record(plan, cfg)
    out["input"] = {"cloud": str(cloud), "points": len(points), "clusters_from": source,
                    "rock_clusters": int(len(np.unique(clusters[clusters >= 0]))),
                    "hand_eye": str(hand_eye_path) if hand_eye_path else "config arm.T_base_cam",
                    "camera_pose": str(camera_pose) if camera_pose else None,
                    "urdf": str(planner.arm.urdf), "ee_frame": planner.arm.ee_frame}
    out["timings_s"] = {"segmentation": t1 - t0, "planning": t2 - t1}
    write_json_atomic(output, out)
    if plan.point_base is not None:
        p = plan.point_base
        print(f"{plan.status}: cluster {plan.cluster}, point_base ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m, "
              f"reachable={plan.reachable}, {len(plan.candidates_tried)} candidate(s) tried -> {output}")
    else:
        print(f"{plan.status}: {plan.message} -> {output}")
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
