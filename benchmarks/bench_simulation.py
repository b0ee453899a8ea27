"""Time the field-scene simulator per stage, per preset.

    python benchmarks/bench_simulation.py [--presets S1,S2,S3] [--seeds 3]

Prints the machine, then one line per (preset, seed): points, rock share,
faces, and seconds per stage (build_scene: geometry; lidar: BVH build + ray
casting; subsample; shading: shadow + sky rays, camera), then the median total.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import describe_machine  # noqa: E402

from rocksight.simulation import PRESETS, simulate_scene_with_details  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--presets", default="S1,S2,S3", help=f"comma-separated, from {PRESETS}")
    parser.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 per preset")
    args = parser.parse_args()

    print(describe_machine())
    print(f"load average at start: {os.getloadavg()[0]:.2f} (the machine is shared: times scale with load)")
    simulate_scene_with_details(PRESETS[0], 999)  # warm-up: imports, caches
    for name in args.presets.split(","):
        totals = []
        for seed in range(args.seeds):
            t0 = time.perf_counter()
            scene, det = simulate_scene_with_details(name, seed)
            total = time.perf_counter() - t0
            totals.append(total)
            stages = "  ".join(f"{k}={v:.2f}" for k, v in det.timings.items())
            print(f"{name:16s} seed={seed}  points={len(scene):6d}  rock={scene.meta['rock_share']:.3f}  "
                  f"faces={det.scene.n_faces:7d}  total={total:.2f}s  {stages}")
        print(f"{name:16s} median total {statistics.median(totals):.2f}s over {len(totals)} seeds")


if __name__ == "__main__":
    main()
