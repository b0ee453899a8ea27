"""Time the sampling-pose planner: segmented 100k-point cloud -> T_target with IK, and single IK solves.

    python benchmarks/bench_sampling.py [--repeats 9] [--views 3] [--ik 200]

Prints the machine, then per simulated close-range view (0.7 m, the table-2
sensor, the 100k pixels around the rock at full density, with the ground-truth
rock mask as the segmentation): the candidates tried, status and median wall time of
``SamplingPlanner.plan`` (curvature, candidates, RANSAC + rim normal, frames,
work-radius check, stand-off IK, strike IK); then the median and 90th
percentile of single IK solves of the bundled Panda, for targets drawn as the FK
of random in-limit configurations and for targets near the planned pose.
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


def _median_ms(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return 1000 * statistics.median(times), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--views", type=int, default=3)
    parser.add_argument("--ik", type=int, default=200, help="IK solves per target kind")
    args = parser.parse_args()
    print(describe_machine())

    arm = Arm()
    planner = SamplingPlanner(arm)
    plan_ms, plans = [], []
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
        ms, plan = _median_ms(lambda: planner.plan(cloud, clusters, T_base_cam=T_base_cam), args.repeats)
        plan_ms.append(ms)
        plans.append(plan)
        print(f"view {seed}: {len(cloud)} points, {int((clusters >= 0).sum())} rock; status {plan.status}, "
              f"{len(plan.candidates_tried)} candidate(s) tried; plan median {ms:.1f} ms over {args.repeats}")
    print(f"plan (100k-point segmented cloud -> T_target + IK): median {statistics.median(plan_ms):.1f} ms "
          f"(target <= 150 ms)")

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
    for name, targets in (("random in-limit FK targets", random_targets), ("targets near the planned pose", near_targets)):
        if not targets:
            continue
        times, ok = [], 0
        for T in targets:
            t = time.perf_counter()
            res = arm.ik(T)
            times.append(time.perf_counter() - t)
            ok += res.success
        times_ms = 1000 * np.array(times)
        print(f"IK, {name}: {ok}/{len(targets)} solved; median {np.median(times_ms):.2f} ms, "
              f"p90 {np.percentile(times_ms, 90):.2f} ms, max {times_ms.max():.1f} ms (target <= 20 ms)")


if __name__ == "__main__":
    main()
