"""Whole-process timing of `rocksight segment` against PCL's RegionGrowing on the same cloud.

    python benchmarks/bench_cli_segment.py [--repeats 7] [--preset S1] [--points 113000] [--no-pcl]

Issue 9's speed target: `rocksight segment` as a whole process (interpreter start,
imports, argument parsing, read, segment, write) on a ~113k-point field scene at most
half of PCL RegionGrowing's whole-process time on the same cloud, in paired runs.

PCL: when PCL's headers are installed (Debian `libpcl-dev`, 1.4 GB, not a project
dependency) a small C++ program is built in a temporary folder (g++ -O2) running the
project's baseline parameters (rocksight.config.BaselineConfig: K = 30 nearest
neighbours for the normals and the growth, smoothness 3 deg, curvature threshold 1.0,
minimum cluster 50): read the PLY, K-NN normals, pcl::RegionGrowing, write the labels.
Without PCL that row is skipped and the ratio is not printed.

Rows, each the median over ``--repeats`` runs made in turn (rocksight, PCL, rocksight,
PCL, ...) so both see the same load: wall time and the process's CPU time (user +
system); on a machine shared with other jobs the wall time swings with their load, the
CPU time much less (compare with the load average printed). "segment, cold bytecode"
runs with no cached bytecode for rocksight (as with PYTHONDONTWRITEBYTECODE=1, the
setting of this project's development machines): every rocksight module is compiled
from source at every start. "segment, warm" runs with a bytecode cache written by a
first run (as after `pip install`). "the same pipeline without the CLI" runs
rocksight.pipeline.SegmentPipeline from `python -c`: what typer's start-up and
argument parsing cost is the difference. Also printed: the CPU time of each phase of one
warm process (interpreter start, imports, typer's argument parsing, the segmenter's
stages), which says where the time goes.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import describe_machine

# What `rocksight segment` imports before it reads the cloud (the CLI, the pipeline, the segmenter, the readers).
_SEGMENT_IMPORTS = "import rocksight.cli.segment, rocksight.pipeline, rocksight.io, rocksight.io.ply"

_PCL_SOURCE = r"""
#include <pcl/io/ply_io.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>
#include <pcl/features/normal_3d.h>
#include <pcl/segmentation/region_growing.h>
#include <cmath>
#include <cstdio>
#include <fstream>
int main(int argc, char** argv) {
  if (argc < 3) { std::fprintf(stderr, "usage: rg in.ply out.labels\n"); return 2; }
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  if (pcl::io::loadPLYFile<pcl::PointXYZ>(argv[1], *cloud) < 0) return 2;
  pcl::search::Search<pcl::PointXYZ>::Ptr tree(new pcl::search::KdTree<pcl::PointXYZ>);
  pcl::PointCloud<pcl::Normal>::Ptr normals(new pcl::PointCloud<pcl::Normal>);
  pcl::NormalEstimation<pcl::PointXYZ, pcl::Normal> ne;
  ne.setSearchMethod(tree); ne.setInputCloud(cloud); ne.setKSearch(30); ne.compute(*normals);
  pcl::RegionGrowing<pcl::PointXYZ, pcl::Normal> rg;
  rg.setMinClusterSize(50); rg.setMaxClusterSize(100000000); rg.setSearchMethod(tree);
  rg.setNumberOfNeighbours(30); rg.setInputCloud(cloud); rg.setInputNormals(normals);
  rg.setSmoothnessThreshold(3.0 / 180.0 * M_PI); rg.setCurvatureThreshold(1.0);
  std::vector<pcl::PointIndices> clusters; rg.extract(clusters);
  std::vector<int> label(cloud->size(), -1);
  for (size_t c = 0; c < clusters.size(); ++c) for (int i : clusters[c].indices) label[i] = (int)c;
  std::ofstream out(argv[2], std::ios::binary);
  out.write(reinterpret_cast<const char*>(label.data()), label.size() * sizeof(int));
  std::printf("%zu points, %zu clusters\n", cloud->size(), clusters.size());
  return 0;
}
"""

# What `rocksight segment CLOUD -o OUT` runs, called directly: the cost of the CLI framework is the difference.
_PIPELINE_ONLY = ("import sys\nfrom pathlib import Path\nfrom rocksight.pipeline import SegmentPipeline\n"
                  "SegmentPipeline(cloud_path=Path(sys.argv[1]), output_path=Path(sys.argv[2]), config_path=None, "
                  "method='multimodal', center=None, radius=None, summary_path=None).run()")

# One warm process, stamped: interpreter start to each phase's end (CPU seconds of the process).
_PHASES = r"""
import sys, time
stamps = [("interpreter start", time.process_time())]
import typer  # noqa: F401
stamps.append(("import typer", time.process_time()))
import rocksight.pipeline, rocksight.io.ply, rocksight.cli.segment  # noqa: F401
stamps.append(("import numpy, scipy, rocksight", time.process_time()))
import rocksight.pipeline as pipeline
run = pipeline.SegmentPipeline.run
def timed_run(self):
    stamps.append(("typer: build the command, parse, coerce", time.process_time()))
    out = run(self)
    stamps.append(("read, segment, write", time.process_time()))
    return out
pipeline.SegmentPipeline.run = timed_run
from rocksight.cli import main
code = main(sys.argv[1:])
last = 0.0
for name, t in stamps:
    print(f"  {name:42s} {t - last:6.3f} s CPU")
    last = t
sys.exit(code)
"""


def _find_pcl_include() -> Path | None:
    for base in (Path("/usr/include"), Path("/usr/local/include")):
        for found in sorted(base.glob("pcl-1.*")):
            if (found / "pcl" / "segmentation" / "region_growing.h").exists():
                return found
    return None


def build_pcl(folder: Path) -> Path | None:
    """The PCL RegionGrowing program built in ``folder``, or None (no PCL, no compiler, or a failed build)."""
    include = _find_pcl_include()
    compiler = shutil.which("g++")
    if include is None or compiler is None:
        return None
    source = folder / "rg.cpp"
    source.write_text(_PCL_SOURCE)
    exe = folder / "rg"
    eigen = ["-I/usr/include/eigen3"] if Path("/usr/include/eigen3").exists() else []
    command = [compiler, "-O2", "-std=c++17", str(source), "-o", str(exe), f"-I{include}", *eigen,
               "-lpcl_io", "-lpcl_search", "-lpcl_features", "-lpcl_segmentation", "-lpcl_kdtree", "-lpcl_common"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        print(f"PCL build failed: {done.stderr.strip().splitlines()[-1] if done.stderr.strip() else done.returncode}")
        return None
    return exe


def _timed(command: list[str], env: dict) -> tuple[float, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, env=env)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--preset", default="S1")
    parser.add_argument("--points", type=int, default=113_000, help="scene size (0: the preset's own)")
    parser.add_argument("--no-pcl", action="store_true", help="skip building and timing PCL")
    args = parser.parse_args()
    load = os.getloadavg()[0]
    print(f"{describe_machine()}; load average before: {load:.1f}")
    exe = [sys.executable, "-m", "rocksight"]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        simulate = exe + ["simulate", "scene", "--preset", args.preset, "--seed", "0", "-o", str(tmp / "s")]
        if args.points > 0:
            simulate += ["--points", str(args.points)]
        subprocess.run(simulate, check=True, capture_output=True)
        cloud = str(tmp / "s" / "cloud.ply")
        pcl = None if args.no_pcl else build_pcl(tmp)
        if pcl is None and not args.no_pcl:
            print("PCL not found (Debian: apt-get install libpcl-dev g++): PCL row skipped")
        cold = {k: v for k, v in os.environ.items() if k != "PYTHONPYCACHEPREFIX"}
        cold["PYTHONDONTWRITEBYTECODE"] = "1"
        warm = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        warm["PYTHONPYCACHEPREFIX"] = str(tmp / "pycache")  # a bytecode cache of its own, dropped at the end
        segment = exe + ["segment", cloud, "-o", str(tmp / "o.ply")]
        subprocess.run(segment, check=True, capture_output=True, env=warm)  # writes the bytecode cache
        runs = [("rocksight segment, warm bytecode", segment, warm),
                ("rocksight segment, cold bytecode", segment, cold),
                ("rocksight segment --method region-growing, warm",
                 segment + ["--method", "region-growing"], warm),
                ("the same pipeline without the CLI (no typer), warm",
                 [sys.executable, "-c", _PIPELINE_ONLY, cloud, str(tmp / "o.ply")], warm),
                ("rocksight --help, warm", exe + ["--help"], warm),
                ("imports of segment only, warm", [sys.executable, "-c", _SEGMENT_IMPORTS], warm),
                ("python -c pass", [sys.executable, "-c", "pass"], warm)]
        if pcl is not None:
            runs.insert(1, ("PCL RegionGrowing (C++, -O2)", [str(pcl), cloud, str(tmp / "pcl.labels")], warm))
        wall = {name: [] for name, _, _ in runs}
        cpu = {name: [] for name, _, _ in runs}
        for _ in range(args.repeats):
            for name, command, env in runs:
                w, c = _timed(command, env)
                wall[name].append(w)
                cpu[name].append(c)
        out = subprocess.run(segment, check=True, capture_output=True, text=True, env=warm).stdout.strip()
        phases = subprocess.run([sys.executable, "-c", _PHASES, "segment", cloud, "-o", str(tmp / "o.ply"),
                                 "--summary", str(tmp / "summary.json")],
                                check=True, capture_output=True, text=True, env=warm).stdout
        import json

        stages = json.loads((tmp / "summary.json").read_text())["timings_s"]
    print(f"scene {args.preset} seed 0: {out}")
    for name in wall:
        print(f"{name:50s} wall median {statistics.median(wall[name]):.3f} s (min {min(wall[name]):.3f}), "
              f"CPU median {statistics.median(cpu[name]):.3f} s over {len(wall[name])} runs")
    if pcl is not None:
        ours, theirs = "rocksight segment, warm bytecode", "PCL RegionGrowing (C++, -O2)"
        print(f"ratio rocksight / PCL: wall {statistics.median(wall[ours]) / statistics.median(wall[theirs]):.2f}, "
              f"CPU {statistics.median(cpu[ours]) / statistics.median(cpu[theirs]):.2f} (target <= 0.5)")
    print("one warm `rocksight segment` process, CPU per phase:")
    print(phases.rstrip().split("\n", 1)[-1] if phases.startswith(out) else phases.rstrip())
    print("its segmenter stages (wall, from --summary): "
          + ", ".join(f"{k} {v:.3f}" for k, v in stages.items()))
    print(f"load average after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
