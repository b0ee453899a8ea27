"""LiDAR-inertial odometry on a recorded or simulated sequence: ATE/RPE against its ground truth.

    .venv/bin/rocksight simulate sequence --preset short -o /tmp/short
    .venv/bin/python benchmarks/bench_mapping_sequence.py /tmp/short [--frames N]

Prints the machine, per-stage times, the frame statuses, ATE (SE(3)-aligned and
aligned at the first pose) and RPE (1 s) of the body trajectory against
groundtruth.tum, the map's size and the process's peak memory.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _machine import apply_overrides, describe_machine  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("sequence")
    ap.add_argument("--frames", type=int, default=0, help="stop after this many scans (0 = all)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a [mapping] config value, e.g. --set downsample=0.1")
    args = ap.parse_args()
    print(describe_machine())
    from rocksight.config import MappingConfig
    from rocksight.evaluation.trajectory import absolute_trajectory_error, relative_pose_error
    from rocksight.io.sequences.base import ImuSample, LidarScan, Trajectory, open_sequence
    from rocksight.mapping.odometry import LIOdometry

    seq = open_sequence(args.sequence)
    config = MappingConfig()
    apply_overrides(config, args.set)
    if args.set:
        print("mapping config:", ", ".join(args.set))
    odo = LIOdometry.from_config(config, seq.calibration)
    pending, results, walls = [], [], []
    t_start = time.perf_counter()
    for m in seq:
        if isinstance(m, ImuSample):
            pending.append(m)
        elif isinstance(m, LidarScan):
            t = time.perf_counter()
            results.append(odo.register_frame(m, pending))
            walls.append(time.perf_counter() - t)
            pending = []
            if args.frames and len(results) >= args.frames:
                break
    total = time.perf_counter() - t_start
    n_raw = np.mean([r.n_points for r in results if r.status == "tracking"])
    nis = np.nanmedian([r.nis for r in results if r.status == "tracking"])
    iters = np.mean([r.iterations for r in results if r.status == "tracking"])
    print(f"{len(results)} scans in {total:.1f} s (reading included); statuses {dict(Counter(r.status for r in results))}; "
          f"update points ~{n_raw:.0f}; ESIKF iterations {iters:.1f}; median NIS {nis:.2f}")
    tracked = [r for r in results if r.status in ("tracking", "imu-only")]
    print(f"{'stage':<12}{'mean ms':>10}{'max ms':>10}")
    for stage in tracked[0].timings:
        v = np.array([r.timings[stage] for r in tracked]) * 1e3
        print(f"{stage:<12}{v.mean():>10.1f}{v.max():>10.1f}")
    est = Trajectory(np.array([r.stamp for r in results if r.status != "initialising"]),
                     np.array([r.T_world_body for r in results if r.status != "initialising"]))
    if seq.groundtruth is None:
        print("no ground truth")
        return
    for alignment in ("se3", "origin"):
        ate = absolute_trajectory_error(est, seq.groundtruth, alignment=alignment, max_diff=0.02)
        print(f"ATE ({alignment}): RMSE {ate.rmse * 100:.2f} cm, max {ate.max * 100:.2f} cm over {ate.pairs} poses")
    rpe = relative_pose_error(est, seq.groundtruth, delta=1.0, unit="s", max_diff=0.02)
    print(f"RPE (1 s): translation RMSE {rpe.trans_rmse * 100:.2f} cm, rotation RMSE {rpe.rot_rmse_deg:.3f} deg")
    gt = seq.groundtruth
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"path length {np.sum(np.linalg.norm(np.diff(gt.positions, axis=0), axis=1)):.2f} m; "
          f"map {len(odo.map)} voxels, {odo.map.n_planes} planes, {odo.map.nbytes / 1e6:.1f} MB; "
          f"process peak RSS {peak:.0f} MB")


if __name__ == "__main__":
    main()
