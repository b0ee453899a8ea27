"""Whole-process timing of `rocksight segment` on a simulated ~100k-point scene,
the figure to compare with PCL's RegionGrowing run as a whole process
(about 1.3 s on a 113k-point field scene on this kind of machine).

    python benchmarks/bench_cli_segment.py [--repeats 7] [--preset S1]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import describe_machine  # noqa: E402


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
        times = {"--help": [], "segment": [], "segment --method region-growing": []}
        for _ in range(args.repeats):
            for name, extra in (("--help", ["--help"]),
                                ("segment", ["segment", str(tmp / "s" / "cloud.ply"), "-o", str(tmp / "o.ply")]),
                                ("segment --method region-growing",
                                 ["segment", str(tmp / "s" / "cloud.ply"), "-o", str(tmp / "o.ply"),
                                  "--method", "region-growing"])):
                start = time.perf_counter()
                subprocess.run(exe + extra, check=True, capture_output=True)
                times[name].append(time.perf_counter() - start)
        out = subprocess.run(exe + ["segment", str(tmp / "s" / "cloud.ply"), "-o", str(tmp / "o.ply")],
                             check=True, capture_output=True, text=True).stdout.strip()
    print(f"scene {args.preset} seed 0: {out}")
    for name, values in times.items():
        print(f"rocksight {name:32s} whole process: median {statistics.median(values):.3f} s, "
              f"min {min(values):.3f} s over {len(values)} runs")


if __name__ == "__main__":
    main()
