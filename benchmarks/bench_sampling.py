"""Time the sampling-pose planner: segmented 100k-point cloud -> T_target with IK, and single IK solves.

    python benchmarks/bench_sampling.py [--repeats 9] [--views 3] [--ik 200] [--no-demo]

Prints the machine, then

- per simulated close-range view (0.7 m, the table-2 sensor, the 100k pixels
  around the rock at full density, with the ground-truth rock mask as the
  segmentation): the candidates tried, status and median / max wall time of
  ``SamplingPlanner.plan`` (curvature, candidates, RANSAC + rim normal,
  frames, work-radius check, stand-off IK, strike IK);
- the demo scene (``rocksight demo``: preset S1, seed 0, segmented by the
  default segmenter, the demo's rig), where many candidates are tried;
- single IK solves of the bundled Panda, for targets drawn as the FK of random
  in-limit configurations and for targets near the planned pose: solved share,
  median / 90th percentile / max time and the most iterations one solve used
  (bounded by ``Arm.ik_budget``).

Targets: plan <= 150 ms median, one IK solve <= 20 ms.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import describe_machine  # noqa: E402

from rocksight.cloud import ColoredCloud  # noqa: E402
from rocksight.sampling import Arm, SamplingPlanner  # noqa: E402
from rocksight.simulation.closerange import rig_T_base_cam, simulate_closerange_view  # noqa: E402


def _times_ms(fn, repeats: int) -> tuple[list[float], list[float], object]:
    """(wall times, process CPU times) in ms, and the last result."""
    times, cpu, out = [], [], None
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        times.append(1000 * (time.perf_counter() - t))
        cpu.append(1000 * (time.process_time() - c))
    return times, cpu, out


def _load() -> str:
    try:
        import os

        return f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    except (AttributeError, OSError):
        return "load unknown"


def _demo_case():
    """The demo's planning problem: (cloud, clusters, T_base_cam, T_world_cam)."""
    from rocksight.config import load_config
    from rocksight.geometry.transforms import invert
    from rocksight.pipeline import demo_rig, make_segmenter
    from rocksight.simulation import simulate_scene

    scene = simulate_scene("S1", seed=0)
    cluster = make_segmenter(load_config(None)).segment(scene.cloud).cluster
    robot = np.asarray(scene.meta["viewpoints"][0]["position"], dtype=float)
    T_world_cam, T_world_base = demo_rig(scene.cloud.xyz, cluster, robot)
    return scene.cloud, cluster, invert(T_world_base) @ T_world_cam, T_world_cam


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--views", type=int, default=3)
    parser.add_argument("--ik", type=int, default=200, help="IK solves per target kind")
    parser.add_argument("--no-demo", action="store_true", help="skip the demo scene (it simulates and segments S1)")
    args = parser.parse_args()
    print(describe_machine())
    print(f"{_load()} (wall times on a busy machine run above the CPU times)")

    arm = Arm()
    planner = SamplingPlanner(arm)
    plan_ms, plan_cpu, plans = [], [], []
    for seed in range(args.views):
        view = simulate_closerange_view(np.random.default_rng(seed), crop_to_rock=False)  # full frame: > 100k points
        # The 100k pixels nearest the rock's direction: a window of the frame at full density.
        rock_dir = view.cloud.xyz[view.cloud.attributes["cluster"] >= 0].mean(axis=0)
        rays = view.cloud.xyz / np.linalg.norm(view.cloud.xyz, axis=1, keepdims=True)
        keep = np.sort(np.argsort(-(rays @ (rock_dir / np.linalg.norm(rock_dir))))[:100_000])
        cloud = ColoredCloud(view.cloud.xyz[keep], view.cloud.rgb[keep])
        clusters = view.cloud.attributes["cluster"][keep]
        T_base_cam = rig_T_base_cam(view)
        planner.plan(cloud, clusters, T_base_cam=T_base_cam)  # warm-up (imports, caches)
        times, cpu, plan = _times_ms(lambda: planner.plan(cloud, clusters, T_base_cam=T_base_cam), args.repeats)
        plan_ms += times
        plan_cpu += cpu
        plans.append(plan)
        print(f"view {seed}: {len(cloud)} points, {int((clusters >= 0).sum())} rock; status {plan.status}, "
              f"{len(plan.candidates_tried)} candidate(s) tried; plan median {statistics.median(times):.1f} ms, "
              f"max {max(times):.1f} ms (CPU median {statistics.median(cpu):.1f} ms) over {args.repeats}")
    print(f"plan (100k-point segmented cloud -> T_target + IK): median {statistics.median(plan_ms):.1f} ms, "
          f"max {max(plan_ms):.1f} ms; CPU median {statistics.median(plan_cpu):.1f} ms, max {max(plan_cpu):.1f} ms "
          f"(target <= 150 ms median)")
    if not args.no_demo:
        cloud, cluster, T_base_cam, T_world_cam = _demo_case()
        planner.plan(cloud, cluster, T_base_cam=T_base_cam, T_world_cam=T_world_cam)
        times, cpu, plan = _times_ms(
            lambda: planner.plan(cloud, cluster, T_base_cam=T_base_cam, T_world_cam=T_world_cam), args.repeats)
        print(f"demo scene (S1 seed 0, {len(cloud)} points, segmented): status {plan.status}, "
              f"{len(plan.candidates_tried)} candidate(s) tried; plan median {statistics.median(times):.1f} ms, "
              f"max {max(times):.1f} ms; CPU median {statistics.median(cpu):.1f} ms, max {max(cpu):.1f} ms")

    rng = np.random.default_rng(0)
    random_targets = [arm.fk(q) for q in rng.uniform(arm.lower, arm.upper, (args.ik, 7))]
    near_targets = []
    for plan in plans:
        if plan.T_target is None:
            continue
        for _ in range(args.ik // max(1, len(plans))):
            T = plan.T_target.copy()
            T[:3, 3] += rng.normal(0, 0.03, 3)
            near_targets.append(T)
    _ = arm.seed_bank  # built once, on first use (not timed)
    for name, targets in (("random in-limit FK targets", random_targets), ("targets near the planned pose", near_targets)):
        if not targets:
            continue
        times, cpu, ok, iters = [], [], 0, []
        for T in targets:
            t, c = time.perf_counter(), time.process_time()
            res = arm.ik(T)
            times.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
            ok += res.success
            iters.append(res.iterations)
        times_ms, cpu_ms = 1000 * np.array(times), 1000 * np.array(cpu)
        print(f"IK, {name}: {ok}/{len(targets)} solved; median {np.median(times_ms):.2f} ms, "
              f"p90 {np.percentile(times_ms, 90):.2f} ms, max {times_ms.max():.1f} ms; CPU median "
              f"{np.median(cpu_ms):.2f} ms, max {cpu_ms.max():.1f} ms (target <= 20 ms); "
              f"iterations median {np.median(iters):.0f}, max {max(iters)} (budget {arm.ik_budget})")


if __name__ == "__main__":
    main()
