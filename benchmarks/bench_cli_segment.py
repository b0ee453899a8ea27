"""Whole-process timing of `rocksight segment` on a simulated ~100k-point scene,
the figure to compare with PCL's RegionGrowing run as a whole process
(about 1.3 s on a 113k-point field scene on this kind of machine).

    python benchmarks/bench_cli_segment.py [--repeats 7] [--preset S1]

Also timed: `--help`, and a process that only imports what `segment` imports (the
fixed start-up cost). Besides the wall time each row gives the median CPU time
(user + system) of the process: on a machine shared with other jobs the wall time
swings with their load, the CPU time much less (compare with the load average).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import describe_machine

# What `rocksight segment` imports before it reads the cloud (the CLI, the pipeline, the segmenter, the readers).
_SEGMENT_IMPORTS = ("import rocksight.cli.commands, rocksight.pipeline, rocksight.segmentation, rocksight.io, "
                    "rocksight.io.ply")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--preset", default="S1")
    args = parser.parse_args()
    print(describe_machine())
    exe = [sys.executable, "-m", "rocksight"]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        subprocess.run(exe + ["simulate", "scene", "--preset", args.preset, "--seed", "0", "-o", str(tmp / "s")],
                       check=True, capture_output=True)
        runs = (("--help", exe + ["--help"]),
                ("imports of segment", [sys.executable, "-c", _SEGMENT_IMPORTS]),
                ("segment", exe + ["segment", str(tmp / "s" / "cloud.ply"), "-o", str(tmp / "o.ply")]),
                ("segment --method region-growing",
                 exe + ["segment", str(tmp / "s" / "cloud.ply"), "-o", str(tmp / "o.ply"),
                        "--method", "region-growing"]))
        times = {name: [] for name, _ in runs}
        cpu = {name: [] for name, _ in runs}
        for _ in range(args.repeats):
            for name, command in runs:
                before = resource.getrusage(resource.RUSAGE_CHILDREN)
                start = time.perf_counter()
                subprocess.run(command, check=True, capture_output=True)
                times[name].append(time.perf_counter() - start)
                after = resource.getrusage(resource.RUSAGE_CHILDREN)
                cpu[name].append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
        out = subprocess.run(exe + ["segment", str(tmp / "s" / "cloud.ply"), "-o", str(tmp / "o.ply")],
                             check=True, capture_output=True, text=True).stdout.strip()
    print(f"scene {args.preset} seed 0: {out}")
    for name, values in times.items():
        print(f"rocksight {name:32s} whole process: median {statistics.median(values):.3f} s, "
              f"min {min(values):.3f} s, CPU median {statistics.median(cpu[name]):.3f} s over {len(values)} runs")
    print(f"load average after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
