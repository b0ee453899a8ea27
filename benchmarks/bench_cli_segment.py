"""Whole-process timing of `rocksight segment` against PCL's RegionGrowing on the same cloud.

    python benchmarks/bench_cli_segment.py [--repeats 5] [--preset S1] [--points 113000] [--no-pcl]
        [--other-src DIR] [--all-rows]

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
PCL, ...) so all see the same load: wall time and the process's CPU time (user +
system); on a machine shared with other jobs the wall time swings with their load, the
CPU time much less (compare with the load averages printed). "warm" runs with a bytecode
cache written by a first run (as after `pip install`); "cold bytecode" with none (as
with PYTHONDONTWRITEBYTECODE=1): every rocksight module compiled at every start.
"numpy path" runs the same command with ``ROCKSIGHT_NO_KERNELS=1``: without the compiled
kernels (``rocksight._kernels``, built by ``pip install`` when a C compiler is there), as on a
machine that has none; its labels must be the same, which is checked. "typer path" gives the output as ``-oOUT``, a form the typer-free parser of plain calls
(rocksight.cli.direct) leaves to typer: what building the typer app costs is the
difference. ``--other-src DIR`` adds the same command run from another source tree (e.g.
a ``git archive`` of an older commit, for a paired before / after); it must write the
same labels, which is checked. Also printed: the CPU time of each phase of one warm
process (interpreter start, imports, parsing and reading, segmenting, writing) and of
each segmenter stage (its stage clock read as process CPU time), which say where the
time goes, with the kernels and without them. Threads: PCL runs one, and so does rocksight by
default; the "two kernel threads" row runs its compiled radius pairs, k-NN distances and moment sums
on two (``ROCKSIGHT_THREADS=2``; the same bits on any number), where CPU time can exceed wall time.
Its numpy work runs with one BLAS thread (``rocksight segment`` sets
``OPENBLAS_NUM_THREADS=1`` before numpy loads unless a BLAS thread count is set,
rocksight.cli.SINGLE_BLAS_THREAD); the "BLAS threads" row runs it with two, as before, for the difference.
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
_SEGMENT_IMPORTS = "import rocksight.cli, rocksight.cli.direct, rocksight.pipeline, rocksight.io, rocksight.io.ply"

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

# One warm process, stamped: CPU seconds of each phase; the segmenter's stage clock reads process CPU time.
_PHASES = r"""
import sys, time, types
stamps = [("interpreter start", time.process_time())]
import rocksight.cli, rocksight.cli.direct  # noqa: F401
rocksight.cli._single_blas_thread(sys.argv[1:])  # as main() does, before numpy loads
stamps.append(("import rocksight.cli", time.process_time()))
import rocksight.pipeline, rocksight.io.ply  # noqa: F401
stamps.append(("import numpy, scipy kernels, the segmenter, readers", time.process_time()))
import rocksight.segmentation.multimodal as multimodal
multimodal.time = types.SimpleNamespace(perf_counter=time.process_time)  # stage timings in CPU seconds
segment = multimodal.RockSegmenter.segment
def timed(self, *args, **kwargs):
    stamps.append(("parse arguments, config, read the cloud", time.process_time()))
    out = segment(self, *args, **kwargs)
    stamps.append(("segment", time.process_time()))
    return out
multimodal.RockSegmenter.segment = timed
from rocksight.cli import main
code = main(sys.argv[1:])
stamps.append(("write the cloud and summary", time.process_time()))
last = 0.0
for name, t in stamps:
    print(f"  {name:52s} {t - last:6.3f} s CPU")
    last = t
print(f"  {'whole process (as seen from inside)':52s} {last:6.3f} s CPU")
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


def _env(base: dict, src: str | None) -> dict:
    env = dict(base)
    if src is not None:
        env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _labels(path: Path):
    from rocksight.io import read_cloud

    cloud = read_cloud(path)
    return cloud.attributes["label"], cloud.attributes["cluster"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--preset", default="S1")
    parser.add_argument("--points", type=int, default=113_000, help="scene size (0: the preset's own)")
    parser.add_argument("--no-pcl", action="store_true", help="skip building and timing PCL")
    parser.add_argument("--other-src", help="another rocksight source tree (its src/ folder) to time as a row")
    parser.add_argument("--all-rows", action="store_true",
                        help="also the cold-bytecode, region-growing and --help rows")
    args = parser.parse_args()
    load_before = os.getloadavg()
    print(f"{describe_machine()}; load average before: {load_before[0]:.1f} (5 min {load_before[1]:.1f})")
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
        ours = "rocksight segment, warm bytecode"
        slow = "rocksight segment, numpy path (no kernels), warm"
        no_kernels = dict(warm, ROCKSIGHT_NO_KERNELS="1")
        probe = "from rocksight import _kernels as k; print(k.available(), k.library_path(), 'threads', k.default_threads())"
        kernels = subprocess.run([sys.executable, "-c", probe], check=True, capture_output=True, text=True,
                                 env=warm).stdout.strip()
        print(f"compiled kernels loaded, library, threads: {kernels}")
        runs = [(ours, segment, warm)]
        if pcl is not None:
            runs.append(("PCL RegionGrowing (C++, -O2)", [str(pcl), cloud, str(tmp / "pcl.labels")], warm))
        runs.append((slow, exe + ["segment", cloud, "-o", str(tmp / "numpy.ply")], no_kernels))
        blas = "rocksight segment, BLAS threads (OPENBLAS_NUM_THREADS=2)"
        runs.append((blas, exe + ["segment", cloud, "-o", str(tmp / "blas.ply")], dict(warm, OPENBLAS_NUM_THREADS="2")))
        one = "rocksight segment, two kernel threads (ROCKSIGHT_THREADS=2)"
        runs.append((one, exe + ["segment", cloud, "-o", str(tmp / "one.ply")], dict(warm, ROCKSIGHT_THREADS="2")))
        if args.other_src:
            other = _env(warm, args.other_src)
            other["PYTHONPYCACHEPREFIX"] = str(tmp / "pycache_other")
            runs.append(("the same from --other-src, warm", exe + ["segment", cloud, "-o", str(tmp / "other.ply")],
                         other))
        runs += [("rocksight segment, typer path (-oOUT), warm", exe + ["segment", cloud, f"-o{tmp / 't.ply'}"], warm),
                 ("imports of segment only, warm", [sys.executable, "-c", _SEGMENT_IMPORTS],
                  dict(warm, OPENBLAS_NUM_THREADS="1")),  # as `rocksight segment` loads numpy
                 ("python -c pass", [sys.executable, "-c", "pass"], warm)]
        if args.all_rows:
            runs += [("rocksight segment, cold bytecode", segment, cold),
                     ("rocksight segment --method region-growing, warm", segment + ["--method", "region-growing"], warm),
                     ("rocksight --help, warm", exe + ["--help"], warm)]
        for _, command, env in runs:  # writes each tree's bytecode cache
            subprocess.run(command, check=True, capture_output=True, env=env)
        wall = {name: [] for name, _, _ in runs}
        cpu = {name: [] for name, _, _ in runs}
        for _ in range(args.repeats):
            for name, command, env in runs:
                w, c = _timed(command, env)
                wall[name].append(w)
                cpu[name].append(c)
        out = subprocess.run(segment, check=True, capture_output=True, text=True, env=warm).stdout.strip()
        phases, stages = {}, {}
        import json

        for path, env in (("kernels", warm), ("numpy path", no_kernels)):
            phases[path] = subprocess.run([sys.executable, "-c", _PHASES, "segment", cloud, "-o", str(tmp / "p.ply"),
                                           "--summary", str(tmp / "summary.json")],
                                          check=True, capture_output=True, text=True, env=env).stdout
            stages[path] = json.loads((tmp / "summary.json").read_text())["timings_s"]
        import numpy as np

        ours_labels = _labels(tmp / "o.ply")  # read once, compared with each other run's

        def same_as_ours(name: str) -> bool:  # False (not an error) on a length change
            return all(np.array_equal(x, y) for x, y in zip(ours_labels, _labels(tmp / name)))

        same_numpy, same_blas, same_one = (same_as_ours(f"{name}.ply") for name in ("numpy", "blas", "one"))
        same = same_as_ours("other.ply") if args.other_src else None
    load_after = os.getloadavg()
    print(f"scene {args.preset} seed 0: {out}")
    for name in wall:
        print(f"{name:50s} wall median {statistics.median(wall[name]):.3f} s (min {min(wall[name]):.3f}), "
              f"CPU median {statistics.median(cpu[name]):.3f} s (min {min(cpu[name]):.3f}) over {len(wall[name])} runs")
    if pcl is not None:
        theirs = "PCL RegionGrowing (C++, -O2)"
        for name in (ours, one, slow):
            print(f"ratio {'kernels' if name == ours else 'two kernel threads' if name == one else 'numpy path'} / PCL "
                  f"(medians): wall "
                  f"{statistics.median(wall[name]) / statistics.median(wall[theirs]):.2f}, "
                  f"CPU {statistics.median(cpu[name]) / statistics.median(cpu[theirs]):.2f} (target <= 0.5); "
                  f"paired per round, CPU: " + ", ".join(f"{a / b:.2f}" for a, b in zip(cpu[name], cpu[theirs])))
    if args.other_src:
        theirs = "the same from --other-src, warm"
        diffs = sorted((a - b) * 1e3 for a, b in zip(cpu[ours], cpu[theirs]))
        print(f"this tree - --other-src, paired per round: CPU median {statistics.median(diffs):+.0f} ms "
              f"({sum(d < 0 for d in diffs)} of {len(diffs)} rounds less; sorted: "
              + ", ".join(f"{d:+.0f}" for d in diffs) + ")")
    print(f"the numpy path wrote the same labels and clusters: {same_numpy}")
    print(f"with two BLAS threads, the same labels and clusters: {same_blas}; with two kernel threads: {same_one}")
    if same is not None:
        print(f"--other-src wrote the same labels and clusters: {same}")
    for path, text in phases.items():
        print(f"one warm `rocksight segment` process ({path}), CPU per phase:")
        print(text.rstrip().split("\n", 1)[-1] if text.startswith(out[:20]) else text.rstrip())
        print("  its segmenter stages (CPU, from --summary): "
              + ", ".join(f"{k} {v:.3f}" for k, v in stages[path].items() if k not in ("read", "segment", "write")))
    print(f"load average after: {load_after[0]:.1f} (5 min {load_after[1]:.1f})")


if __name__ == "__main__":
    main()
