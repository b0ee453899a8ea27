"""Score the sampling-pose planner on the held-out close-range generator (see generator.py).

    .venv/bin/python benchmarks/pose_holdout/evaluate.py [--seeds 2] [--segment] [--shape S] [--sensor S]

For every shape x sensor x seed: plan a pose with the default config
(clusters = ground-truth rock labels, or the segmenter's with --segment), then
score the chosen point: position error = distance to the true surface point on
its view ray; normal error = angle to the true mean rock normal over the
1.5 cm footprint around that true point; on rock = that ray hits the rock.
Prints per-case rows, per-sensor and per-shape means, and the overall means.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from generator import SENSORS, SHAPES, base_transform, generate  # noqa: E402

from rocksight.cloud import ColoredCloud  # noqa: E402
from rocksight.config import load_config  # noqa: E402
from rocksight.sampling import SamplingPlanner  # noqa: E402


def score(view, plan, radius):
    if plan.point_cam is None:
        return dict(pos=np.nan, nrm=np.nan, on=False)
    truth, on = view.truth_along_ray(plan.point_cam)
    if not np.all(np.isfinite(truth)):
        return dict(pos=np.nan, nrm=np.nan, on=False)
    if not on:
        return dict(pos=float(np.linalg.norm(plan.point_cam - truth)), nrm=np.nan, on=False)
    n = view.truth_normal(truth, radius)
    ang = float(np.degrees(np.arccos(np.clip(n @ plan.normal_cam, -1, 1))))
    return dict(pos=float(np.linalg.norm(plan.point_cam - truth)), nrm=ang, on=True)


def run(seeds, shapes, sensors, segment, verbose=True):
    config = load_config(None)
    planner = SamplingPlanner.from_config(config)
    radius = config.sampling.footprint_radius
    segmenter = None
    if segment:
        from rocksight.pipeline import make_segmenter

        segmenter = make_segmenter(config)
    rows = []
    for sensor in sensors:
        for shape in shapes:
            for seed in range(seeds):
                view = generate(shape, sensor, seed)
                cloud = ColoredCloud(view.xyz, view.rgb)
                if segmenter is not None:
                    up = np.asarray(base_transform(view))[:3, :3].T @ [0.0, 0.0, 1.0]  # base +z through the hand-eye
                    # the planner's clusters, as `rocksight pose` gives them: without the points the surface
                    # fill added (rock, but no seat for the sampler: SegmentationResult.strike_cluster)
                    clusters = segmenter.segment(cloud, up=up, up_source="hand_eye").strike_cluster
                else:
                    clusters = np.where(view.label == 1, 0, -1)
                t = time.perf_counter()
                plan = planner.plan(cloud, clusters, T_base_cam=base_transform(view))
                ms = 1000 * (time.perf_counter() - t)
                s = score(view, plan, radius)
                rows.append(dict(sensor=sensor, shape=shape, seed=seed, status=plan.status, n=len(view.xyz),
                                 dist=view.distance, elev=view.elevation_deg, ms=ms,
                                 tried=len(plan.candidates_tried), roi=plan.roi_points, **s))
                if verbose:
                    r = rows[-1]
                    print(f"{sensor:8s} {shape:8s} {seed:2d}  n={r['n']:6d} d={r['dist']:.2f} el={r['elev']:4.0f}  "
                          f"{r['status']:11s} tried={r['tried']:2d} roi={r['roi']!s:>5}  pos={100 * r['pos']:6.3f} cm  "
                          f"normal={r['nrm']:5.2f} deg  {'rock' if r['on'] else 'OFF'}  {ms:5.0f} ms", flush=True)
    return rows


def summary(rows, key):
    groups = defaultdict(list)
    for r in rows:
        groups[r[key]].append(r)
    out = []
    for k, g in groups.items():
        out.append(_line(k, g))
    return out


def _line(name, g):
    pos = np.array([r["pos"] for r in g])
    nrm = np.array([r["nrm"] for r in g])
    on = np.mean([r["on"] for r in g])
    ok = np.mean([r["status"] == "ok" for r in g])
    return (f"  {name:10s} cases={len(g):3d}  pos={100 * np.nanmean(pos):6.3f} cm  normal={np.nanmean(nrm):5.2f} deg "
            f"(max {np.nanmax(nrm) if np.isfinite(nrm).any() else np.nan:5.2f})  on rock={100 * on:5.1f} %  ok={100 * ok:5.1f} %")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--segment", action="store_true")
    p.add_argument("--shape", action="append", choices=SHAPES)
    p.add_argument("--sensor", action="append", choices=SENSORS)
    p.add_argument("--quiet", action="store_true")
    a = p.parse_args()
    rows = run(a.seeds, a.shape or SHAPES, a.sensor or SENSORS, a.segment, verbose=not a.quiet)
    print("by sensor:")
    print("\n".join(summary(rows, "sensor")))
    print("by shape:")
    print("\n".join(summary(rows, "shape")))
    print("overall:")
    print(_line("all", rows))


if __name__ == "__main__":
    main()
