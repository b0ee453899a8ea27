"""Speed and memory of the rock segmenter (and the region-growing baseline) versus cloud size.

    .venv/bin/python benchmarks/bench_segmentation.py [--sizes 25000 50000 ...] [--repeat 3] [--baseline]

Clouds of every size are tiles of simulated S1 scenes (seeds 0, 1, ...), shifted side
by side, so the density and the content stay those of a real field map; the smaller
sizes are crops of one scene. Printed: the machine, then per size the median wall time
of ``RockSegmenter.segment`` over ``--repeat`` runs (one run above 200k points), the median CPU time of the
process over the same runs (on a machine shared with other jobs the wall time swings with their load,
the CPU time much less: compare the two, and the load average printed with the machine), its per-stage times, and
the peak traced memory (tracemalloc: numpy buffers included) of one run. ``ROCKSIGHT_NO_KERNELS=1`` times the
numpy path (no compiled kernels).
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

from rocksight.cloud import ColoredCloud
from rocksight.segmentation import RegionGrowingBaseline, RockSegmenter

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import describe_machine


def _machine() -> str:
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    from rocksight import _kernels

    kernels = ("compiled kernels loaded (their own C buffers, up to ~16 bytes per neighbour pair while the radius "
               "graph is built, are not in tracemalloc's peak)" if _kernels.available()
               else "numpy path (no compiled kernels)")
    return f"{describe_machine()}; load average {load:.1f}; {kernels}"


def _tiles(n_points: int) -> ColoredCloud:
    from rocksight.simulation import simulate_scene

    parts_xyz, parts_rgb, total, seed = [], [], 0, 0
    while total < n_points:
        scene = simulate_scene("S1", seed=seed)
        xyz = scene.cloud.xyz.copy()
        width = np.ptp(xyz[:, 0]) + 0.5
        xyz[:, 0] += (seed % 4) * width
        xyz[:, 1] += (seed // 4) * (np.ptp(xyz[:, 1]) + 0.5)
        parts_xyz.append(xyz)
        parts_rgb.append(scene.cloud.rgb)
        total += len(xyz)
        seed += 1
    xyz = np.concatenate(parts_xyz)
    rgb = np.concatenate(parts_rgb)
    if len(xyz) > n_points:  # a spatial crop (a square around the first tile's centre), not a thinning
        d = np.max(np.abs(xyz[:, :2] - np.median(parts_xyz[0][:, :2], axis=0)), axis=1)
        keep = np.argsort(d, kind="stable")[:n_points]
        xyz, rgb = xyz[np.sort(keep)], rgb[np.sort(keep)]
    return ColoredCloud(xyz, rgb)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+",
                        default=[25_000, 50_000, 100_000, 200_000, 400_000, 800_000, 1_600_000])
    parser.add_argument("--repeat", type=int, default=3, help="runs per size up to 200k points (median reported)")
    parser.add_argument("--baseline", action="store_true", help="also time the region-growing baseline")
    args = parser.parse_args()
    print(_machine())
    segmenter = RockSegmenter()
    stages = list(segmenter.segment(_tiles(args.sizes[0])).timings)  # every stage the segmenter clocks, in order
    print(f"{'points':>9} {'median s':>9} {'cpu s':>7} {'s/100k':>7} {'peak MiB':>9}  "
          + " ".join(f"{s:>10}" for s in stages))
    for n in args.sizes:
        cloud = _tiles(n)
        runs, cpu, timings = [], [], []
        for _ in range(max(args.repeat, 1) if n <= 200_000 else 1):
            t0, c0 = time.perf_counter(), time.process_time()
            result = segmenter.segment(cloud)
            runs.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            timings.append(result.timings)
        tracemalloc.start()
        segmenter.segment(cloud)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        med = float(np.median(runs))
        per_stage = {s: float(np.median([t.get(s, 0.0) for t in timings])) for s in stages}
        print(f"{len(cloud):>9} {med:>9.3f} {np.median(cpu):>7.3f} {med / len(cloud) * 1e5:>7.3f} {peak / 2**20:>9.0f}  "
              + " ".join(f"{per_stage[s]:>10.3f}" for s in stages), flush=True)
        if args.baseline:
            t0 = time.perf_counter()
            RegionGrowingBaseline().segment(cloud)
            print(f"{'':>9} baseline region growing: {time.perf_counter() - t0:.3f} s", flush=True)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"process peak RSS (all sizes, incl. the simulator): {rss:.0f} MiB")


if __name__ == "__main__":
    main()
