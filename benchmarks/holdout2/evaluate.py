"""Score rocksight's segmenters on holdout2 scenes (a generator independent of rocksight.simulation).

    /tmp/venv/bin/python benchmarks/holdout2/evaluate.py [--seeds 8] [--first-seed 0]
        [--conditions noon low_sun ...] [--methods multimodal region-growing] [--config C.toml]
        [--save DIR] [--json OUT.json]

Scene i uses seed first_seed + i and condition conditions[i % len(conditions)] (by default the eight
of ``generator.CONDITIONS``: noon, low_sun, overcast, grey_soil, dense_vegetation, scree, noisy_drift,
sparse). Each method is built as the CLI builds it (``rocksight.pipeline.make_segmenter`` on the
config, defaults when none) and run on the whole cloud. Printed: the machine; per scene and method the
paper's accuracy (3.1), rock IoU, precision, recall, the points, the true rock share and the times; the
means per method; then the error breakdown summed over scenes: false rock per semantic class (share of
that class's points labelled rock) and missed rock (share of true rock points labelled non-rock) by rock
size, kind and burial, with the number of rocks more than half missed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

import generator as gen  # noqa: E402

SIZE_BINS = ((0.15, 0.3), (0.3, 0.6), (0.6, 1.2), (1.2, 99.0))
BURIAL_BINS = ((0.0, 0.2), (0.2, 0.4), (0.4, 0.6), (0.6, 1.01))


def _bin_name(value: float, bins) -> str:
    for lo, hi in bins:
        if lo <= value < hi:
            return f"{lo:g}-{hi:g}" if hi < 50 else f">={lo:g}"
    return "?"


def breakdown(scene: gen.Scene, predicted: np.ndarray, acc: dict) -> None:
    """Add this scene's error counts to ``acc`` (nested dicts of [errors, total] and rock counts)."""
    pred = np.asarray(predicted) != 0
    truth = scene.label != 0
    for c, name in enumerate(gen.CLASSES):
        m = scene.semantic == c
        if m.any() and c not in gen.ROCK_CLASSES:
            e = acc["false_rock"].setdefault(name, [0, 0])
            e[0] += int(np.count_nonzero(pred[m]))
            e[1] += int(np.count_nonzero(m))
    by_id = {i["id"]: i for i in scene.instances}
    ids = np.unique(scene.instance[truth])
    for iid in ids:
        info = by_id.get(int(iid))
        if info is None or info["class"] not in ("boulder", "outcrop"):
            continue
        m = truth & (scene.instance == iid)
        n = int(np.count_nonzero(m))
        missed = int(np.count_nonzero(~pred[m]))
        keys = {
            "size": _bin_name(info["size"], SIZE_BINS),
            "kind": info["kind"],
            "burial": _bin_name(info["burial"], BURIAL_BINS),
            "lithology": info["lithology"],
        }
        for group, key in keys.items():
            e = acc["missed_" + group].setdefault(key, [0, 0, 0, 0])
            e[0] += missed
            e[1] += n
            e[2] += int(missed > n / 2)
            e[3] += 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8, help="number of scenes")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument(
        "--conditions", nargs="+", default=list(gen.CONDITIONS), choices=list(gen.CONDITIONS + gen.EXTRA_CONDITIONS)
    )
    ap.add_argument(
        "--methods", nargs="+", default=["multimodal", "region-growing"], choices=["multimodal", "region-growing"]
    )
    ap.add_argument("--config", type=Path, default=None, help="rocksight TOML config (defaults when absent)")
    ap.add_argument("--save", type=Path, default=None, help="write every scene and the predictions here")
    ap.add_argument("--json", type=Path, default=None, help="also write all figures as JSON")
    a = ap.parse_args(argv)

    from _machine import describe_machine
    from rocksight.cloud import ColoredCloud
    from rocksight.config import load_config
    from rocksight.evaluation.metrics import segmentation_scores
    from rocksight.segmentation.factory import make_segmenter

    config = load_config(a.config)
    print(describe_machine())
    print(f"holdout2: {a.seeds} scenes, conditions {', '.join(a.conditions)}; methods {', '.join(a.methods)}")
    header = (
        f"{'scene':>5} {'condition':<17} {'points':>7} {'rock%':>6} {'gen s':>6} | "
        f"{'method':<14} {'acc':>6} {'IoU':>6} {'prec':>6} {'rec':>6} {'seg s':>6}"
    )
    print(header)
    print("-" * len(header))
    rows = []
    acc = {m: defaultdict(dict) for m in a.methods}
    for i in range(a.seeds):
        seed = a.first_seed + i
        cond = a.conditions[i % len(a.conditions)]
        t0 = time.perf_counter()
        scene = gen.generate_scene(seed, cond)
        t_gen = time.perf_counter() - t0
        cloud = ColoredCloud(scene.xyz, scene.rgb)
        if a.save:
            gen.save(scene, a.save / f"scene{seed:03d}_{cond}")
        for method in a.methods:
            seg = make_segmenter(config, method)
            t0 = time.perf_counter()
            result = seg.segment(cloud, up=(0.0, 0.0, 1.0), up_source="cloud_frame")  # a z-up map
            t_seg = time.perf_counter() - t0
            s = segmentation_scores(result.label, scene.label)
            breakdown(scene, result.label, acc[method])
            rows.append(
                dict(
                    seed=seed,
                    condition=cond,
                    method=method,
                    rock_share=scene.rock_fraction,
                    generate_s=t_gen,
                    segment_s=t_seg,
                    **s.as_dict(),
                )
            )
            print(
                f"{seed:>5} {cond:<17} {len(scene.xyz):>7} {100 * scene.rock_fraction:>6.1f} {t_gen:>6.1f} | "
                f"{method:<14} {100 * s.accuracy:>6.2f} {100 * s.rock_iou:>6.2f} {100 * s.precision:>6.2f} "
                f"{100 * s.recall:>6.2f} {t_seg:>6.1f}",
                flush=True,
            )
            if a.save:
                np.save(a.save / f"scene{seed:03d}_{cond}" / f"pred_{method}.npy", result.label.astype(np.uint8))
    print()
    print("means over scenes (percent):")
    for method in a.methods:
        r = [x for x in rows if x["method"] == method]
        mean = {
            k: 100 * float(np.mean([x[k] for x in r])) for k in ("accuracy", "rock_iou", "precision", "recall", "f1")
        }
        print(
            f"  {method:<14} acc {mean['accuracy']:6.2f}  IoU {mean['rock_iou']:6.2f}  prec {mean['precision']:6.2f}"
            f"  rec {mean['recall']:6.2f}  F1 {mean['f1']:6.2f}  "
            f"seg {np.mean([x['segment_s'] for x in r]):.1f} s/scene"
        )
    for method in a.methods:
        print()
        print(f"error breakdown, {method} (summed over scenes):")
        fr = acc[method]["false_rock"]
        print("  false rock by class: share of the class's points labelled rock (points)")
        for name, (e, n) in sorted(fr.items(), key=lambda kv: -kv[1][0]):
            print(f"    {name:<12} {100 * e / max(n, 1):6.2f}%  ({e} of {n})")
        for group in ("size", "kind", "burial", "lithology"):
            print(f"  missed rock by {group}: share of rock points labelled non-rock; rocks more than half missed")
            for key, (e, n, half, cnt) in sorted(acc[method]["missed_" + group].items()):
                print(f"    {key:<12} {100 * e / max(n, 1):6.2f}%  ({e} of {n} points)  {half:>3} of {cnt:>3} rocks")
    if a.json:
        a.json.write_text(json.dumps(dict(rows=rows, breakdown={m: dict(v) for m, v in acc.items()}), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
