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
ATE RMSE in cm. GICP was tuned on short 0 and traverse 0 only (baselines.GICP_TUNED); seeds 1
are held out for every method. (*) figures of the previous run of this benchmark, same code
paths (LIO/LVIO and KISS-ICP are untouched by the LiDAR-only changes).

    sequence       lvio    lio     lo   KISS-ICP  GICP tuned  GICP untuned
    short 0        0.19*  0.40*   1.99   52.2*      2.07        4.24*
    short 1        0.12   0.60    1.71   43.0       2.25
    traverse 0     1.04*  2.20*  11.79  493*        9.00       40.9*
    traverse 1       -    2.30    4.67  453.6      17.61
    flat 0         0.17*  6.68*  24.71  186.6*     35.11      149.1*
    flat 1         0.57  13.90   78.44  129.9      40.57

Busy time per 10 Hz scan (this loaded machine): lo 0.07-0.43 s, lio 0.2-0.24 s, KISS-ICP 0.04 s,
tuned GICP 0.5-1.1 s (0.05 m grid: 0.09-0.2x real time). The LiDAR-only mode is no worse than the
tuned GICP on 4 of the 6 (not traverse 0, not flat 1); on flat ground it stays chaotic (see
LOdometry): small changes move flat 1 between 0.8 and 11 m.

The point noise measured from the scan (lo_noise_from_scan, 2026-12-17) leaves every row above as it
is: the simulator's 16-20k point sweeps give 19-60 flat 0.5 m patches, under the 100 the estimate
needs, so the calibration's noise stays (checked: short 0 1.99, traverse 0 11.79 cm). On small_gicp's
real pair (70k points, ~300 patches; measured noise 6.5 mm / 0.000 deg, scatter about every patch
1.8 cm / 0.083 deg) the LiDAR-only pose against its reference goes 0.73 cm / 0.244 deg -> 0.57 cm /
0.165 deg. Traverse 0 stays chaotic in the LiDAR-only settings (all ATE, cm): as committed 11.8;
max_iterations 10: 10.5; lo_motion_time_constant 0.3: 13.4, 0 (constant velocity): 431; plane
errors not shared: 391; lo_deskew_iterations 1 / 4: 6.2 / 7.3, but short 0 1.99 -> 3.49 / 2.74 and short 1
1.71 -> 2.85 / 2.11, so the default stays 2. The jumps are at 23-27 s (steady walking after a 0.2 m climb;
scan-to-scan errors of 10-20 cm there); over the run 484 of 600 scans end unconverged at the
iteration limit (5). Not fixed.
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
