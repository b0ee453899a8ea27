"""Time the simulated traverse: generation by stage, message counts, bag size.

    python benchmarks/bench_simulate_sequence.py [--preset traverse] [--seed 0] [--lidar avia]
                                                 [--image-format raw] [--storage sqlite3] [--keep DIR]

Writes the whole folder (bag, calibration, ground truth, scene mesh) to a
temporary directory (or --keep DIR), then prints the machine, the load, the
seconds per stage (scene, trajectory, shading set-up: shadow map and sky
bake, IMU, LiDAR sweeps, camera frames, bag encoding, other files), the
counts and the sizes. Target (issue 7): the 60 s traverse in <= 180 s.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import describe_machine  # noqa: E402

from rocksight.simulation.sequence import simulate_sequence  # noqa: E402
from rocksight.simulation.sequence_spec import SEQUENCE_PRESETS, sequence_preset  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="traverse", choices=SEQUENCE_PRESETS)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--lidar", default=None)
    parser.add_argument("--image-format", default="raw", choices=("raw", "jpeg", "png"))
    parser.add_argument("--storage", default="sqlite3", choices=("sqlite3", "mcap"))
    parser.add_argument("--workers", type=int, default=0, help="helper processes for camera frames")
    parser.add_argument("--keep", type=Path, default=None, help="write here instead of a temporary folder")
    args = parser.parse_args()

    print(describe_machine())
    print(f"load average at start: {os.getloadavg()[0]:.2f} (the machine is shared: times scale with load)")
    spec = sequence_preset(args.preset, lidar=args.lidar)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.keep or Path(tmp) / "seq"
        t0 = time.perf_counter()
        meta = simulate_sequence(spec, args.seed, out, storage=args.storage, image_format=args.image_format,
                                 workers=args.workers)
        wall = time.perf_counter() - t0
    s, c, z = meta["seconds"], meta["counts"], meta["sizes"]
    print(f"{spec.name} seed {args.seed}: {spec.duration:g} s, {args.workers} camera helper process(es), lidar {spec.lidar}, camera {spec.width}x{spec.height} "
          f"@ {spec.camera_rate:g} Hz, IMU {spec.imu_rate:g} Hz; scene {meta['scene']['n_faces']} faces, "
          f"{meta['scene']['n_rocks']} rocks, extent {meta['scene']['extent'][0]:.1f} m")
    print("seconds: " + ", ".join(f"{k} {s[k]:.2f}" for k in ("scene", "trajectory", "shading_setup", "imu", "lidar",
                                                              "camera", "bag_encoding", "files")))
    per = f"{1e3 * s['lidar'] / max(c['lidar'], 1):.1f} ms/scan, {1e3 * s['camera'] / max(c['camera'], 1):.0f} ms/image"
    print(f"per message: {per}")
    per_scan = c["lidar_points"] / max(c["lidar"], 1)
    print(f"counts: {c['lidar']} scans ({c['lidar_points']} points, {per_scan:.0f}/scan), "
          f"{c['camera']} images, {c['imu']} IMU samples")
    print(f"sizes: bag {z['bag'] / 1e6:.1f} MB ({args.storage}, images {args.image_format}), "
          f"scene.ply {z['scene.ply'] / 1e6:.1f} MB")
    print(f"total {wall:.1f} s wall, {s['total_cpu']:.1f} s CPU in the main process "
          f"for {spec.duration:g} s "
          f"simulated ({wall / spec.duration:.2f} x real time); "
          f"target <= 180 s: wall {'met' if wall <= 180 else 'NOT met'}, main-process CPU {'met' if s['total_cpu'] <= 180 else 'NOT met'}; "
          f"load average now {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
