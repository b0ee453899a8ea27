"""Where the segmenter loses rock points (issue 9's recall), on TUNABLE scenes only: by height, whole rock or edge, cause.

    .venv/bin/python benchmarks/seg_recall_losses.py [--scenes S1_0 S2_2 hold_1004 blocks_0 ...] [--cache /tmp/s4_seg_cache]

A scene is ``<preset>_<seed>`` (our simulator, any preset) or ``hold_<seed>`` (benchmarks/holdout, seeds 1000-1007);
the default is S1-S3 seeds 0-3, holdout1, blocks, slabs, outcrop 0-1, low_sensor, domes 0-1 and river_bed 0-3.
Judged sets are not offered.
Each missed rock point (true rock, labelled non-rock) is counted
- by its height above the support surface (``segmentation.ground``), in cm;
- by whether its rock is kept at all: "whole" when under 20 % of its rock instance is labelled rock (instances: the
  connected components of the true rock points in the radius graph), "edge" otherwise;
- the rocks lost whole (of at least ``min_cluster_points`` points), counted by the stage that lost most of their
  points, with their median points, horizontal extent and 90th-percentile height above the support;
- by the stage that lost it: ``band`` (in the support band: no part in seeding or growth, not taken back by the foot
  recovery or the colour reclaim), ``unseeded_frag`` (above the band, its growth component under
  ``min_cluster_points``: an edge, a crease, a noise spike), ``unseeded`` (a larger growth component no seed fell in),
  ``refine_drop`` (grown, dropped by the size floor), ``rej:<criterion>`` (grown, rejected by the decision;
  ``split_sheet`` when the loose-sheet split took it out), ``shed`` (accepted, shed as soil by ``_shed_soil``).
The stages are read by wrapping the segmenter's step methods for the run (the labels are the segmenter's own).
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
HEIGHT_EDGES = (0.0, 0.02, 0.04, 0.08, 0.16, 0.32)  # metres
HEIGHT_NAMES = ("<0", "0-2", "2-4", "4-8", "8-16", "16-32", ">32")
STEPS = ("_features", "_support", "_components", "_seed_rounds", "_refine", "_decide", "_reclaim_by_color",
         "_shed_soil")
DEFAULT = ([f"{p}_{s}" for s in range(4) for p in ("S1", "S2", "S3")] + [f"hold_{s}" for s in range(1000, 1008)]
           + ["blocks_0", "slabs_0", "outcrop_0", "outcrop_1", "low_sensor_0", "domes_0", "domes_1"]
           + [f"river_bed_{s}" for s in range(4)])


def _record(segmenter_cls, store: dict) -> None:
    """Wrap the segmenter's step methods so each call's output lands in ``store`` under the step's name."""
    for name in STEPS:
        fn = getattr(segmenter_cls, name)

        def wrapped(self, *a, _fn=fn, _name=name, **k):
            out = _fn(self, *a, **k)
            store[_name] = out
            return out
        setattr(segmenter_cls, name, wrapped)


def losses(d: dict, seg, store: dict) -> dict:
    """One scene's missed rock points by height, whole/edge and cause."""
    from rocksight.cloud import ColoredCloud
    from rocksight.geometry.neighbors import pair_mask
    from rocksight.segmentation.growing import connected_regions

    truth = np.asarray(d["label"]) != 0
    r = seg.segment(ColoredCloud(d["xyz"], d["rgb"]), up=(0.0, 0.0, 1.0), up_source="cloud_frame")
    pred = np.asarray(r.label) != 0
    pairs = store["_features"][1]
    height, support = store["_support"][:2]  # (height, support, rest height[, smooth tops])
    comps, _ = store["_components"]
    regions, seeds = store["_seed_rounds"]
    refined = store["_refine"]
    decided, rows = store["_decide"]
    before_shed, final = store["_reclaim_by_color"], store["_shed_soil"]
    reason = {row["id"]: row["reason"] for row in rows}
    inst = connected_regions(len(truth), pairs, pair_mask(pairs, truth, both=1))
    k = int(inst.max()) + 1
    size = np.bincount(inst[truth], minlength=k)
    kept = np.bincount(inst[truth & pred], minlength=k) >= 0.2 * size
    miss = truth & ~pred
    whole = miss & ~kept[inst]
    seeded = np.zeros(int(comps.max()) + 1, bool)
    seeded[comps[seeds]] = True
    small = np.bincount(comps)[comps] < seg.min_cluster_points  # the flank extension's fragments
    cause = np.full(len(truth), "", dtype=object)
    above = miss & ~support
    cause[miss & support] = "band"
    cause[above & (regions < 0) & ~seeded[comps]] = "unseeded"
    cause[above & (regions < 0) & ~seeded[comps] & small] = "unseeded_frag"
    cause[above & (regions >= 0) & (refined < 0)] = "refine_drop"
    rejected = np.flatnonzero(above & (refined >= 0) & (decided < 0))
    cause[rejected] = ["rej:" + str(reason.get(int(c), "split_sheet")) for c in refined[rejected]]
    cause[miss & (before_shed >= 0) & (final < 0)] = "shed"
    cause[miss & (cause == "")] = "other"
    hb = np.digitize(height, HEIGHT_EDGES)
    # each rock lost whole (of at least min_cluster_points points), by the cause of most of its points: its
    # points, horizontal extent (m) and 90th-percentile height above the support (m)
    lost_rocks = []
    for i in np.flatnonzero(~kept & (size >= seg.min_cluster_points)):
        m = np.flatnonzero(truth & (inst == i))
        c, _ = Counter(cause[m]).most_common(1)[0]
        p = d["xyz"][m]
        lost_rocks.append((c, len(m), float(np.hypot(np.ptp(p[:, 0]), np.ptp(p[:, 1]))),
                           float(np.percentile(height[m], 90))))
    return dict(rock=int(truth.sum()), missed=int(miss.sum()), false_rock=int((pred & ~truth).sum()),
                whole=int(whole.sum()), edge=int((miss & ~whole).sum()),
                height={n: int((miss & (hb == i)).sum()) for i, n in enumerate(HEIGHT_NAMES)},
                cause_whole=Counter(cause[whole]), cause_edge=Counter(cause[miss & ~whole]), lost_rocks=lost_rocks)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=DEFAULT)
    ap.add_argument("--cache", type=Path, default=Path("/tmp/s4_seg_cache"))
    ap.add_argument("--config", type=Path, default=None)
    a = ap.parse_args(argv)
    sys.path.insert(0, str(HERE))
    import seg_scoreboard as sb
    from _machine import describe_machine

    from rocksight.config import load_config
    from rocksight.segmentation.factory import make_segmenter
    from rocksight.segmentation.multimodal import RockSegmenter

    store: dict = {}
    _record(RockSegmenter, store)
    seg = make_segmenter(load_config(a.config))
    a.cache.mkdir(parents=True, exist_ok=True)
    print(describe_machine())
    total = dict(rock=0, missed=0, false_rock=0, whole=0, edge=0, height=Counter(), cause_whole=Counter(),
                 cause_edge=Counter(), lost_rocks=[])
    print(f"{'scene':<14} {'rock':>7} {'missed':>7} {'whole':>6} {'edge':>6} | height (cm) " + " ".join(
        f"{n:>6}" for n in HEIGHT_NAMES) + " | top causes")
    for name in a.scenes:
        if name.startswith("hold_"):
            make, key = sb._hold1_scene(int(name[5:])), name
        else:
            preset, seed = name.rsplit("_", 1)
            make, key = sb._sim_scene(preset, int(seed)), f"sim_{name}"
        o = losses(sb._cached(a.cache, key, make), seg, store)
        top = (o["cause_whole"] + o["cause_edge"]).most_common(3)
        print(f"{name:<14} {o['rock']:7d} {o['missed']:7d} {o['whole']:6d} {o['edge']:6d} |             " + " ".join(
            f"{o['height'][n]:6d}" for n in HEIGHT_NAMES) + " | " + ", ".join(f"{c} {v}" for c, v in top), flush=True)
        for key2 in ("rock", "missed", "false_rock", "whole", "edge"):
            total[key2] += o[key2]
        for key2 in ("height", "cause_whole", "cause_edge"):
            total[key2].update(o[key2])
        total["lost_rocks"] += o["lost_rocks"]
    print(f"\ntotal: {total['missed']} of {total['rock']} rock points missed ({100 * total['missed'] / max(total['rock'], 1):.1f} %), "
          f"{total['false_rock']} false rock; whole rocks lost {total['whole']}, edges of kept rocks {total['edge']}")
    print("by height (cm): " + "  ".join(f"{n} {total['height'][n]}" for n in HEIGHT_NAMES))
    print("whole rocks lost, by cause: " + "  ".join(f"{c} {v}" for c, v in total["cause_whole"].most_common()))
    print("edges of kept rocks, by cause: " + "  ".join(f"{c} {v}" for c, v in total["cause_edge"].most_common()))
    rocks = total["lost_rocks"]
    print(f"rocks lost whole (>= {seg.min_cluster_points} points): {len(rocks)}; by the cause of most of their points "
          "(rocks, points; median points, extent m, h90 m):")
    for c, k in Counter(r[0] for r in rocks).most_common():
        sel = np.array([r[1:] for r in rocks if r[0] == c])
        print(f"  {c:<18} {k:4d} rocks {int(sel[:, 0].sum()):7d} points; median {np.median(sel[:, 0]):6.0f} points, "
              f"{np.median(sel[:, 1]):.2f} m, h90 {np.median(sel[:, 2]):.3f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
