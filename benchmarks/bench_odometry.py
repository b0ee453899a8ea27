"""Odometry on simulated sequences, side by side: rocksight's mapper (lio:
LiDAR+IMU; lo: LiDAR only) and the LiDAR-only baselines a Python user would
reach for (KISS-ICP defaults with deskew; scan-to-local-map GICP with small_gicp, tuned:
baselines.GICP_TUNED; gicp-untuned: small_gicp's odometry-example settings).
lvio (LiDAR+IMU+camera) is a row too when asked (--methods lvio ...).

    .venv/bin/python benchmarks/bench_odometry.py                       # short + flat, seed 0
    .venv/bin/python benchmarks/bench_odometry.py --presets traverse --seeds 0 1 --cache /tmp/seqs
    .venv/bin/python benchmarks/bench_odometry.py --sequence DIR        # any sequence open_sequence reads

Prints the machine, then per sequence and method: ATE RMSE (SE(3)-aligned),
RPE over 1 m, processing time and real-time factor. Needs the baselines
extra: pip install -e '.[baselines]'.

Measured (2026-12-17, Intel Xeon 2.60 GHz, 2 cores shared with other jobs: times are inflated),
ATE RMSE in cm. GICP was tuned on short 0 and traverse 0 only (baselines.GICP_TUNED); lo was changed
on seeds 0 and 1 only; seed 2 is held out for every method. (*) figures of an earlier run of this
benchmark, same code paths (LIO/LVIO and KISS-ICP are untouched by the LiDAR-only changes).

    sequence       lvio    lio     lo    lo before  KISS-ICP  GICP tuned  GICP untuned
    short 0        0.19*  0.40*   1.82     1.99     52.2*      2.07        4.24*
    short 1        0.12*  0.60*   1.80     1.71     43.0*      2.25
    short 2          -      -     1.87     1.83       -        1.98
    flat 0         0.17*  6.68*  29.30    24.71    186.6*     35.11      149.1*
    flat 1         0.57*  13.90* 33.86    78.44    129.9*     40.57
    flat 2           -      -    57.97    83.33       -      180.27
    traverse 0     1.04*  2.20*   6.31    11.79    493*        9.00       40.9*
    traverse 1       -    2.30*   4.34     4.67    453.6*     17.61
    traverse 2       -      -     3.53     4.42       -       14.07

RPE over 1 m, cm / deg, held-out seed 2: lo short 2.17 / 0.34, flat 49.2 / 5.6, traverse 3.63 / 0.48;
GICP tuned short 2.39 / 1.12, flat 138.1 / 26.0, traverse 8.09 / 2.31. The LiDAR-only mode is no
worse than the tuned GICP on all nine. "lo before" is re-matching at every Gauss-Newton iterate:
there the iterations cycled (traverse 0: 484 of 600 scans at the 5-iteration limit; one scan run
to 30 iterations cycled with a period of 7 steps of 0.04-0.14 deg). Now the matches are held once
an iterate moves no point by more than the points' noise (LOdometry hold_matches). The flat preset
is still sensitive to small changes (variants measured on the way: flat 1 between 0.34 and 0.89 m).

What is left of the per-scan error is the deskew: on traverse 0 (first 20 s) the scan-to-scan
error is 1.2-1.5 cm / 0.2-0.24 deg RMS per axis with the previous sweep's motion, 0.4 cm / 0.03-0.08
deg with the true per-point poses, 0.7 cm / 0.08-0.13 deg with the true scan-to-scan motion. Two
ways to estimate the sweep's own motion inside the update were tried and not kept: the start pose
fixed at the previous end (a point at fraction u moving with u times the end pose) oscillates from
scan to scan (a direction seen early in the sweep has a feedback gain below -1); start and end
poses both estimated (12 unknowns, the start held to the previous end by half the prior's spread)
gave traverse 0 / 1 6.8-9.9 / 4.4 cm but short 2.05-2.69 cm (a spurious twist fitted to the still
start, 4 cm / 0.5 deg per scan) and flat 1 between 0.39 and 0.89 m.

Busy time per 10 Hz scan (this loaded machine, CPU time): lo 65-77 ms, lio 0.2-0.24 s, KISS-ICP
0.04 s, tuned GICP 0.5-1.1 s (0.05 m grid: 0.09-0.2x real time).

The point noise measured from the scan (lo_noise_from_scan) leaves the simulated rows as they are:
the simulator's 16-20k point sweeps give 19-60 flat 0.5 m patches, under the 100 the estimate needs,
so the calibration's noise stays. On small_gicp's real pair (tests/data/real_pair, 0.05 m
downsampled; measured noise 6.5 mm, scatter about every patch 1.8 cm / 0.083 deg) the LiDAR-only
pose is 0.57 cm / 0.178 deg from small_gicp's GICP run on the same files and 0.59 cm / 0.177 deg
from the transform its repository states (tests/mapping/test_lo_real_pair.py).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _machine import describe_machine  # noqa: E402


def _simulated(preset: str, seed: int, cache: Path) -> Path:
    out = cache / f"{preset}-{seed}"
    if not (out / "groundtruth.tum").exists():
        rocksight = Path(sys.executable).with_name("rocksight")
        subprocess.run([str(rocksight), "simulate", "sequence", "--preset", preset, "--seed", str(seed),
                        "-o", str(out)], check=True)
    return out


def _score(name: str, est, truth, info: dict, duration: float) -> str:
    from rocksight.evaluation.trajectory import absolute_trajectory_error, relative_pose_error

    try:
        ate = absolute_trajectory_error(est, truth, max_diff=0.02)
        rpe = relative_pose_error(est, truth, delta=1.0, unit="m", max_diff=0.02)
        scores = f"ATE {100 * ate.rmse:8.2f} cm   RPE/1m {100 * rpe.trans_rmse:6.2f} cm {rpe.rot_rmse_deg:6.3f} deg"
    except ValueError as exc:
        scores = f"not scored: {exc}"
    rtf = duration / info["seconds"] if info["seconds"] > 0 else float("inf")
    return f"  {name:<22} {scores}   {info['seconds']:7.1f} s  ({rtf:5.2f}x real time, {info['scans']} scans)"


def _rocksight(sequence, mode: str):
    """rocksight's odometry alone (no output map): the trajectory and the busy time of register_frame."""
    import time

    from rocksight.config import MappingConfig
    from rocksight.mapping.odometry import LIOdometry, LOdometry, TrackLost, TrackMonitor, run_odometry

    config = MappingConfig()
    if mode == "lvio":
        return _rocksight_lvio(sequence, config)
    cls = LIOdometry if mode == "lio" else LOdometry
    odometry = cls.from_config(config, sequence.calibration)
    monitor = TrackMonitor(max_frames=config.lost_frames, max_nis=config.lost_nis)
    results, note = [], ""
    original = odometry.register_frame
    busy = [0.0]

    def timed(scan, imus):
        t0 = time.perf_counter()
        out = original(scan, imus if mode == "lio" else ())
        busy[0] += time.perf_counter() - t0
        return out

    odometry.register_frame = timed
    try:
        traj = run_odometry(sequence, odometry, on_frame=lambda r: (results.append(r), monitor.check(r)))
    except TrackLost as lost:
        from rocksight.io.sequences import Trajectory
        import numpy as np

        note = f"   LOST: {lost}"
        kept = [r for r in results if r.status != "initialising"]
        traj = Trajectory(np.array([r.stamp for r in kept]), np.array([r.T_world_body for r in kept]))
    return traj, {"seconds": busy[0], "scans": len(results), "note": note}


def _rocksight_lvio(sequence, config):
    """LiDAR+IMU+camera: LVIOdometry over the sequence (each scan with the newest image)."""
    import time

    import numpy as np

    from rocksight.io.sequences import Trajectory
    from rocksight.mapping.lvio import LVIOdometry, run_lvio

    odometry = LVIOdometry.from_config(config, sequence.calibration)
    original, busy = odometry.register_frame, [0.0]

    def timed(scan, imus, image=None):
        t0 = time.perf_counter()
        out = original(scan, imus, image)
        busy[0] += time.perf_counter() - t0
        return out

    odometry.register_frame = timed
    results = [r for r in run_lvio(sequence, odometry) if r.status != "initialising"]
    traj = Trajectory(np.array([r.stamp for r in results]), np.array([r.T_world_body for r in results]))
    return traj, {"seconds": busy[0], "scans": len(results), "note": ""}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["short", "flat"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--sequence", type=Path, nargs="*", default=[], help="score these sequence folders instead")
    parser.add_argument("--cache", type=Path, default=Path("/tmp/rocksight-sequences"))
    parser.add_argument("--methods", nargs="+", default=["lio", "lo", "kiss-icp", "gicp"])
    args = parser.parse_args()

    import baselines

    from rocksight.io.sequences import open_sequence

    print(describe_machine())
    folders = list(args.sequence)
    if not folders:
        args.cache.mkdir(parents=True, exist_ok=True)
        folders = [_simulated(p, s, args.cache) for p in args.presets for s in args.seeds]
    for folder in folders:
        sequence = open_sequence(folder)
        truth = sequence.groundtruth
        if truth is None:
            print(f"{folder}: no ground truth, skipped")
            continue
        duration = float(truth.stamps[-1] - truth.stamps[0])
        print(f"{folder}  ({duration:.1f} s)")
        T_imu_lidar = sequence.calibration.lidar.T_imu_lidar
        for method in args.methods:
            if method in ("lio", "lo", "lvio"):
                est, info = _rocksight(sequence, method)
                print(_score(f"rocksight {method}", est, truth, info, duration) + info["note"])
                continue
            if method == "kiss-icp":
                lidar, info = baselines.kiss_icp_odometry(sequence)
            elif method == "gicp":
                lidar, info = baselines.gicp_odometry(sequence, **baselines.GICP_TUNED)
            elif method == "gicp-untuned":
                lidar, info = baselines.gicp_odometry(sequence, **baselines.GICP_UNTUNED)
            else:
                raise SystemExit(f"unknown method {method!r}")
            print(_score(method, baselines.body_trajectory(lidar, T_imu_lidar), truth, info, duration))


if __name__ == "__main__":
    main()
