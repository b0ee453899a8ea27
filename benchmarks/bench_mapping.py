"""Per-stage times of the LiDAR-inertial odometry on 24k-point scans (synthetic room run).

    .venv/bin/python benchmarks/bench_mapping.py [--frames 40] [--points 24000]

Prints the machine, then the mean and max time of each step of
``LIOdometry.register_frame`` (propagate, deskew, downsample, ESIKF update,
map update) over the tracked frames, the real-time factor at 10 Hz, the
accuracy against the exact truth, and the map's size.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from _machine import describe_machine  # noqa: E402
from mapping.synthetic import make_run  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--points", type=int, default=24000)
    args = ap.parse_args()
    print(describe_machine())
    t0 = time.perf_counter()
    from rocksight.config import MappingConfig
    from rocksight.io.sequences.base import ImuSample, LidarScan
    from rocksight.mapping import so3
    from rocksight.mapping.odometry import LIOdometry
    t_import = time.perf_counter() - t0

    duration = 0.1 * args.frames
    calib, messages, truth = make_run(seed=0, duration=duration, points_per_scan=args.points)
    odo = LIOdometry.from_config(MappingConfig(), calib)
    pending, results, walls = [], [], []
    for m in messages:
        if isinstance(m, ImuSample):
            pending.append(m)
        elif isinstance(m, LidarScan):
            t = time.perf_counter()
            r = odo.register_frame(m, pending)
            walls.append(time.perf_counter() - t)
            pending = []
            results.append(r)
    tracked = [(r, w) for r, w in zip(results, walls) if r.status == "tracking"]
    print(f"imports {t_import * 1e3:.0f} ms; {len(tracked)} tracked frames of {args.points} points "
          f"(downsampled to ~{np.mean([r.n_points for r, _ in tracked]):.0f}, "
          f"matched ~{np.mean([r.n_matched for r, _ in tracked]):.0f}), "
          f"ESIKF iterations mean {np.mean([r.iterations for r, _ in tracked]):.1f}")
    print(f"{'stage':<12}{'mean ms':>10}{'max ms':>10}")
    for stage in tracked[0][0].timings:
        v = np.array([r.timings[stage] for r, _ in tracked]) * 1e3
        print(f"{stage:<12}{v.mean():>10.1f}{v.max():>10.1f}")
    w = np.array([w for _, w in tracked]) * 1e3
    print(f"{'frame':<12}{w.mean():>10.1f}{w.max():>10.1f}   real-time factor at 10 Hz: {100.0 / w.mean():.2f}")
    stamps = np.array([r.stamp for r, _ in tracked])
    T = np.array([r.T_world_body for r, _ in tracked])
    R, p = truth(stamps)
    e_p = np.linalg.norm(T[:, :3, 3] - p, axis=1)
    e_r = np.degrees(np.linalg.norm(so3.log(np.swapaxes(R, 1, 2) @ T[:, :3, :3]), axis=1))
    print(f"accuracy (no alignment): position RMSE {np.sqrt(np.mean(e_p**2)) * 1e3:.2f} mm, max "
          f"{e_p.max() * 1e3:.2f} mm; rotation max {e_r.max():.3f} deg; path {np.linalg.norm(p[-1] - p[0]):.2f} m")
    print(f"map: {len(odo.map)} voxels, {odo.map.n_planes} planes, {odo.map.nbytes / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
