"""Reading a bag back through open_sequence: messages/s, real-time factor, memory growth.

Writes a synthetic bag (default 60 s: 24k-point scans at 10 Hz, 200 Hz IMU,
640x512 JPEG images at 10 Hz) into a temporary folder with write_rosbag2, then
reads it back and prints: write time, bag size, read time, messages/s, the
real-time factor, peak RSS, and the traced Python heap in use after the first
and the last 10 s of the sequence (memory must not grow with the bag).

    .venv/bin/python benchmarks/bench_bag_read.py [--seconds 60] [--storage sqlite3|mcap]
        [--lidar-format pointcloud2|livox] [--image-format jpeg|png|raw]
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import describe_machine  # noqa: E402

from rocksight.io.sequences import (  # noqa: E402
    CameraCalibration,
    CameraImage,
    ImuSample,
    LidarCalibration,
    LidarScan,
    RigCalibration,
    open_sequence,
)
from rocksight.io.sequences.rosbag import write_rosbag2  # noqa: E402


def synthetic(seconds: float, rng: np.random.Generator, points: int = 24_000):
    """Messages in time order, generated lazily (a few templates, perturbed, so generation is cheap)."""
    y, x = np.mgrid[0:512, 0:640]
    base = np.stack([100 + 50 * np.sin(x / 40.0), 90 + 40 * np.cos(y / 30.0), 70 + 0.1 * (x + y)], axis=-1)
    xyz = rng.uniform(-30, 30, size=(points, 3))
    offsets = np.sort(rng.uniform(0, 0.0999, points))
    intensity = rng.uniform(0, 1, points).astype(np.float32)
    n_imu = int(seconds * 200)
    events = [(k * 0.005, 0, k) for k in range(n_imu)]
    events += [(k * 0.1 + 0.0999, 1, k) for k in range(int(seconds * 10))]
    events += [(k * 0.1 + 0.033, 2, k) for k in range(int(seconds * 10))]
    events.sort()
    t0 = 1.0  # s: stamps stay positive after the sensors' time offsets
    for t, kind, k in events:
        t += t0
        if kind == 0:
            yield ImuSample(t, rng.normal(0, 0.01, 3), rng.normal(0, 0.05, 3) + (0, 0, 9.81))
        elif kind == 1:
            yield LidarScan(t0 + k * 0.1, xyz + rng.normal(0, 0.01, 3), offsets=offsets, intensity=intensity)
        else:
            noise = rng.integers(0, 8, size=(512, 640, 1), dtype=np.uint8)
            yield CameraImage(t, np.clip(base + noise + (k % 20), 0, 255).astype(np.uint8))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--storage", default="sqlite3", choices=["sqlite3", "mcap"])
    parser.add_argument("--lidar-format", default="pointcloud2", choices=["pointcloud2", "livox"])
    parser.add_argument("--image-format", default="jpeg", choices=["jpeg", "png", "raw"])
    args = parser.parse_args()
    print(describe_machine())
    rig = RigCalibration(lidar=LidarCalibration(time_offset=0.003), camera=CameraCalibration(time_offset=-0.002))
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "bag"
        t0 = time.perf_counter()
        counts = write_rosbag2(bag, synthetic(args.seconds, np.random.default_rng(0)), rig, storage=args.storage,
                               lidar_format=args.lidar_format, image_format=args.image_format)
        t_write = time.perf_counter() - t0
        size = sum(p.stat().st_size for p in bag.iterdir())
        print(f"bag: {args.seconds:g} s, {args.storage}, {args.lidar_format}, {args.image_format}: "
              f"{sum(counts.values())} messages {counts}, {size / 1e6:.0f} MB, written in {t_write:.1f} s "
              f"(incl. generating and encoding)")

        seq = open_sequence(bag, calibration=rig)
        t0 = time.perf_counter()
        n = sum(1 for _ in seq)
        t_read = time.perf_counter() - t0
        print(f"read: {n} messages in {t_read:.2f} s = {n / t_read:.0f} messages/s, "
              f"{args.seconds / t_read:.1f}x real time")
        # Second pass under tracemalloc (slower) for the heap in use along the bag.
        tracemalloc.start()
        heap_at: dict[str, float] = {}
        n = 0
        points = 0
        first = None
        t0 = time.perf_counter()
        for message in seq:
            n += 1
            if first is None:
                first = message.time
            if isinstance(message, LidarScan):
                points += len(message)
            elapsed = message.time - first
            if "10 s" not in heap_at and elapsed >= 10.0:
                heap_at["10 s"] = tracemalloc.get_traced_memory()[0] / 1e6
            if elapsed >= args.seconds - 10.0 and "last 10 s" not in heap_at:
                heap_at["last 10 s"] = tracemalloc.get_traced_memory()[0] / 1e6
        t_traced = time.perf_counter() - t0
        peak_heap = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3
    print(f"traced pass: {n} messages ({points / 1e6:.1f} M points) in {t_traced:.2f} s")
    print(f"memory: traced heap in use {heap_at.get('10 s', float('nan')):.1f} MB at 10 s, "
          f"{heap_at.get('last 10 s', float('nan')):.1f} MB at {args.seconds - 10:g} s; traced peak {peak_heap:.1f} MB; "
          f"process peak RSS {rss:.0f} MB (includes writing)")


if __name__ == "__main__":
    main()
