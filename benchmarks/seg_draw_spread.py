"""How much of a segmentation figure is luck: the same scenes under other draws of the scale estimate's sample.

    .venv/bin/python benchmarks/seg_draw_spread.py [--draws 4] [--sets sim confusers holdout1]
        [--config C.toml] [--cache /tmp/s4_seg_cache] [--json OUT.json]

The segmenter's neighbourhood radius comes from the median k-th neighbour distance over a sample of 5000
points (``geometry.neighbors._sample``: by default the points whose coordinates hash lowest, so the same
cloud in any order gives the same answer). Any other sample of 5000 points is as good a choice; the radius
then moves by about 1 %, and every threshold that scales with it moves too. This script reruns the
scoreboard's tunable sets (``seg_scoreboard.py``'s scenes and cache) with the default sample and with
``--draws`` seeded random samples (the config key ``segmentation.scale_sample_seed`` = 1..D, which any other
evaluation script takes through ``--config`` too), and prints per scene the rock IoU
of each run and its spread, and per set the mean IoU of each run: the spread is the part of a figure, or of
a before / after difference, that a change of the radius by a hair decides (a cluster on a decision's
threshold flips whole). A change whose gain is inside that spread has not been shown to help.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def main(argv=None) -> int:
    import seg_scoreboard as sb
    from _machine import describe_machine

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=4)
    ap.add_argument("--sets", nargs="+", default=["sim", "confusers", "holdout1"],
                    choices=["sim", "presets", "confusers", "holdout1"])
    ap.add_argument("--config", type=Path, default=None, help="the segmenter's config (default: the defaults)")
    ap.add_argument("--cache", type=Path, default=Path("/tmp/s4_seg_cache"))
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)

    import dataclasses

    from rocksight.cloud import ColoredCloud
    from rocksight.config import load_config
    from rocksight.segmentation.factory import make_segmenter

    a.cache.mkdir(parents=True, exist_ok=True)
    items: dict[str, list] = {}
    if "sim" in a.sets:
        items["S1-S3"] = [(f"sim_{p}_{s}", sb._sim_scene(p, s)) for s in range(4) for p in ("S1", "S2", "S3")]
    if "sim" in a.sets or "presets" in a.sets:
        items["presets"] = [(f"sim_{p}_{s}", sb._sim_scene(p, s)) for p, s in
                            [("outcrop", 0), ("outcrop", 1), ("blocks", 0), ("slabs", 0), ("low_sensor", 0),
                             ("domes", 0), ("domes", 1), ("river_bed", 0), ("river_bed", 1)]]
    if "confusers" in a.sets:
        items["confusers"] = [(f"sim_{p}_{s}", sb._sim_scene(p, s)) for p in sb.CONFUSERS for s in range(4)]
    if "holdout1" in a.sets:
        items["holdout1"] = [(f"hold_{s}", sb._hold1_scene(s)) for s in range(1000, 1008)]

    config = load_config(a.config)
    runs = ["default"] + [f"draw {d}" for d in range(1, a.draws + 1)]
    segmenters = [make_segmenter(dataclasses.replace(
        config, segmentation=dataclasses.replace(config.segmentation, scale_sample_seed=run if run else -1)))
        for run in range(len(runs))]
    print(describe_machine())
    print("scene               " + "  ".join(f"{r:>8s}" for r in runs) + "    spread")
    out: dict = {}
    for group, scenes in items.items():
        table = []
        for name, make in scenes:
            d = sb._cached(a.cache, name, make)
            cloud = ColoredCloud(d["xyz"], d["rgb"])
            ious = []
            for seg in segmenters:
                r = seg.segment(cloud, up=(0.0, 0.0, 1.0), up_source="cloud_frame")
                ious.append(sb._scores(r.label, d["label"])["iou"])
            table.append(ious)
            print(f"  {name:<18}" + "  ".join(f"{v:8.3f}" for v in ious) + f"    {max(ious) - min(ious):.3f}",
                  flush=True)
        means = np.mean(np.array(table), axis=0)
        print(f"{group:<20}" + "  ".join(f"{v:8.4f}" for v in means)
              + f"    {means.max() - means.min():.4f} (set mean; over the draws {means[1:].mean():.4f}"
              + f" +- {means[1:].std(ddof=1) if a.draws > 1 else 0.0:.4f})")
        out[group] = dict(scenes=[n for n, _ in scenes], iou=table, means=means.tolist())
    if a.json:
        a.json.write_text(json.dumps(dict(runs=runs, sets=out), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
