"""Score the rock segmenters on the independent held-out generator.

    .venv/bin/python benchmarks/holdout/evaluate.py [--seeds 8] [--first-seed 1000]
        [--methods multimodal region-growing] [--save DIR] [--figure [DIR]]
        [--condition NAME] [--set KNOB=VALUE ...] [--config C.toml]

Seed i runs under condition ``CONDITIONS[i % len(CONDITIONS)]``. Printed: one row
per seed and method (accuracy = the paper's A, rock IoU, precision, recall,
time), the means per method, where the false rock comes from (per semantic
class: the share of that class labelled rock and its share of all false rock)
and which rocks are missed (recall by rock size, kind, surface state, lithology
and distance from the robot path), then the large rocks the first method missed.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from generator import ROCK_CLASSES, SEMANTIC, generate_scene  # noqa: E402

CONDITIONS = [
    ("noon-boulders", dict(sun_elevation=70, shadow_strength=0.6, rock_cover=2.5, vegetation=0.5)),
    ("low-sun", dict(sun_elevation=14, shadow_strength=0.85)),
    ("grey-soil", dict(soil_rock_similarity=0.9, sun_elevation=40)),
    ("dense-veg", dict(vegetation=2.0, sun_elevation=50)),
    ("noisy-drift", dict(range_noise=0.03, drift=1.0, misregistration=1.5)),
    ("overcast", dict(shadow_strength=0.15, cloud_cover=0.0, sun_elevation=35)),
    ("sparse", dict(density=0.5, range_noise=0.015)),
    ("harsh-mixed", dict(sun_elevation=25, shadow_strength=0.9, soil_rock_similarity=0.7, vegetation=1.5,
                         range_noise=0.02, drift=0.8, exposure_variation=1.8, cloud_cover=0.4)),
]
PATH_BINS = [(0.0, 1.0, "<1 m"), (1.0, 2.0, "1-2 m"), (2.0, np.inf, ">2 m")]
SIZE_BINS = [(0.0, 0.2, "<0.2 m"), (0.2, 0.5, "0.2-0.5 m"), (0.5, 1.0, "0.5-1 m"), (1.0, np.inf, ">1 m")]


def _rock_size(xyz: np.ndarray) -> float:
    return float(np.max(np.ptp(xyz, axis=0))) if len(xyz) else 0.0


def error_breakdown(scene, predicted: np.ndarray) -> dict:
    """Where a prediction goes wrong: false rock per class, missed rock per size / kind / state."""
    pred = predicted != 0
    truth = scene.label != 0
    fp_total = max(int(np.count_nonzero(pred & ~truth)), 1)
    leak = {}
    for i, name in enumerate(SEMANTIC):
        if name in ROCK_CLASSES:
            continue
        m = scene.semantic == i
        if m.any():
            leak[name] = (int(m.sum()), int(np.count_nonzero(pred & m)))
    groups: dict[str, list] = {}
    missed: list[dict] = []
    for inst, info in scene.rocks.items():
        m = scene.instance == inst
        if not m.any():
            continue
        hit = int(np.count_nonzero(pred & m))
        size = info["size_m"] if info["kind"] == "outcrop" else _rock_size(scene.cloud.xyz[m])
        for lo, hi, name in SIZE_BINS:
            if lo <= size < hi:
                groups.setdefault(f"size {name}", []).append((int(m.sum()), hit))
        groups.setdefault(f"kind {info['kind']}", []).append((int(m.sum()), hit))
        if info["wet"]:
            groups.setdefault("state wet", []).append((int(m.sum()), hit))
        if info["lichen"] > 0:
            groups.setdefault("state lichen", []).append((int(m.sum()), hit))
        if info["buried"] >= 0.4:
            groups.setdefault("state buried>=40%", []).append((int(m.sum()), hit))
        if info["kind"] in ("boulder", "slab") and info.get("visible_height_m", 1) < 0.1:
            groups.setdefault("state <10 cm high", []).append((int(m.sum()), hit))
        groups.setdefault(f"lith {info['lithology']}", []).append((int(m.sum()), hit))
        # distance from the robot path: the map gets sparser with it
        dpath = float(np.min(np.linalg.norm(scene.path[:, :2] - scene.cloud.xyz[m, :2].mean(0), axis=1)))
        for lo, hi, name in PATH_BINS:
            if lo <= dpath < hi:
                groups.setdefault(f"path dist {name}", []).append((int(m.sum()), hit))
        found = hit / m.sum() > 0.5
        groups.setdefault("rocks found (count, >50 %)", []).append((1, int(found)))
        if size >= 0.4 and hit / m.sum() < 0.25:
            rgb = scene.cloud.rgb[m].astype(float)
            missed.append(dict(instance=int(inst), points=int(m.sum()), recall=hit / m.sum(), size=size,
                               mean_rgb=rgb.mean(0).round().astype(int).tolist(),
                               **{k: info[k] for k in ("kind", "lithology", "wet", "lichen", "buried",
                                                       "visible_height_m")}))
    return {"leak": leak, "fp_total": fp_total, "groups": groups, "missed": missed}


def _merge(total: dict, part: dict) -> None:
    for name, (n, k) in part["leak"].items():
        a = total["leak"].setdefault(name, [0, 0])
        a[0] += n
        a[1] += k
    total["fp_total"] += part["fp_total"]
    for name, items in part["groups"].items():
        a = total["groups"].setdefault(name, [0, 0, 0])
        a[0] += sum(n for n, _ in items)
        a[1] += sum(k for _, k in items)
        a[2] += len(items)


def print_breakdown(method: str, total: dict) -> None:
    print(f"\n{method}: false rock by class (share of the class labelled rock | share of all false rock)")
    fp = sum(k for _, k in total["leak"].values()) or 1
    for name, (n, k) in sorted(total["leak"].items(), key=lambda kv: -kv[1][1]):
        print(f"  {name:13s} {n:8d} pts  {100 * k / max(n, 1):6.1f} % -> rock   {100 * k / fp:6.1f} % of FP")
    print(f"{method}: rock recall by group (points found / rock points, number of rocks)")
    for name in sorted(total["groups"]):
        n, k, c = total["groups"][name]
        print(f"  {name:26s} {100 * k / max(n, 1):6.1f} %   ({n} pts, {c} rocks)")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=8, help="number of scenes (default 8: one per condition)")
    parser.add_argument("--first-seed", type=int, default=1000)
    parser.add_argument("--methods", nargs="+", default=["multimodal", "region-growing"])
    parser.add_argument("--config", type=Path, default=None, help="rocksight TOML config (default: built-in)")
    parser.add_argument("--save", type=Path, default=None, help="write scene PLYs (truth, semantic, predictions)")
    parser.add_argument("--figure", type=Path, nargs="?", const=Path("holdout-figures"), default=None,
                        help="write top-down PNGs into this folder (default ./holdout-figures)")
    parser.add_argument("--condition", default=None, choices=[c for c, _ in CONDITIONS],
                        help="run every seed under this one condition")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KNOB=VALUE",
                        help="override a generator knob on top of the condition (repeatable), e.g. range_noise=0.03")
    args = parser.parse_args(argv)

    from _machine import describe_machine

    from rocksight.cloud import ColoredCloud
    from rocksight.config import load_config
    from rocksight.evaluation.metrics import segmentation_scores
    from rocksight.segmentation.factory import make_segmenter

    print(describe_machine())
    config = load_config(args.config)
    segmenters = {m: make_segmenter(config, m) for m in args.methods}
    for folder in (args.save, args.figure):
        if folder is not None:
            folder.mkdir(parents=True, exist_ok=True)
    conditions = dict(CONDITIONS)
    overrides = {}
    for item in args.overrides:
        key, _, value = item.partition("=")
        overrides[key] = None if value == "None" else float(value)
    rows = []
    missed_rows = []
    totals = {m: {"leak": {}, "fp_total": 0, "groups": {}} for m in args.methods}
    header = (f"{'seed':>5s} {'condition':13s} {'method':15s} {'points':>7s} {'rock%':>6s} {'acc%':>6s} "
              f"{'IoU':>6s} {'prec':>6s} {'recall':>6s} {'gen s':>6s} {'seg s':>6s}")
    print(header)
    for i in range(args.seeds):
        seed = args.first_seed + i
        name, knobs = (args.condition, conditions[args.condition]) if args.condition else CONDITIONS[i % len(CONDITIONS)]
        knobs = {**knobs, **overrides}
        t0 = time.perf_counter()
        scene = generate_scene(seed, **knobs)
        t_gen = time.perf_counter() - t0
        plain = ColoredCloud(xyz=scene.cloud.xyz, rgb=scene.cloud.rgb)  # the segmenter sees xyz + rgb only
        predictions = {}
        for method, seg in segmenters.items():
            t0 = time.perf_counter()
            label = np.asarray(seg.segment(plain, up=(0.0, 0.0, 1.0), up_source="cloud_frame").label)  # a z-up map
            t_seg = time.perf_counter() - t0
            predictions[method] = label
            s = segmentation_scores(label, scene.label)
            rows.append((seed, name, method, s))
            breakdown = error_breakdown(scene, label)
            _merge(totals[method], breakdown)
            for r in breakdown["missed"]:
                missed_rows.append((seed, name, method, r))
            print(f"{seed:5d} {name:13s} {method:15s} {s.points:7d} {100 * scene.label.mean():6.1f} "
                  f"{100 * s.accuracy:6.2f} {s.rock_iou:6.3f} {s.precision:6.3f} {s.recall:6.3f} "
                  f"{t_gen:6.1f} {t_seg:6.1f}", flush=True)
        if args.save is not None:
            from rocksight.io import write_cloud

            attrs = dict(truth=scene.label, semantic=scene.semantic, instance=scene.instance)
            attrs.update({f"pred_{m.replace('-', '_')}": p.astype(np.uint8) for m, p in predictions.items()})
            write_cloud(args.save / f"holdout_{seed}_{name}.ply", scene.cloud.with_attributes(**attrs))
        if args.figure is not None:
            from rocksight.report.figures import segmentation_figure

            for method, label in predictions.items():
                s = segmentation_scores(label, scene.label)
                segmentation_figure(
                    args.figure / f"holdout_{seed}_{name}_{method}.png", scene.cloud.xyz, scene.cloud.rgb, label,
                    scene.label, title=f"holdout seed {seed} ({name}) {method}: A {100 * s.accuracy:.1f} %, "
                                       f"IoU {s.rock_iou:.2f}, P {s.precision:.2f}, R {s.recall:.2f}")
    print("\nmeans over seeds")
    for method in args.methods:
        sc = [r[3] for r in rows if r[2] == method]
        print(f"  {method:15s} accuracy {100 * np.mean([s.accuracy for s in sc]):6.2f} %   "
              f"rock IoU {np.mean([s.rock_iou for s in sc]):.3f}   precision {np.mean([s.precision for s in sc]):.3f}"
              f"   recall {np.mean([s.recall for s in sc]):.3f}   (min accuracy "
              f"{100 * np.min([s.accuracy for s in sc]):.2f} %)")
    for method in args.methods:
        print_breakdown(method, totals[method])
    print(f"\n{args.methods[0]}: rocks >= 0.4 m with < 25 % of their points found")
    for seed, name, method, r in missed_rows:
        if method != args.methods[0]:
            continue
        print(f"  {seed} {name:13s} {method:15s} {r['kind']:8s} {r['size']:.2f} m, {r['points']} pts, recall "
              f"{100 * r['recall']:.0f} %, {r['lithology']}, wet {r['wet']}, lichen {r['lichen']:.2f}, buried "
              f"{r['buried']:.2f}, visible height {r['visible_height_m']:.2f} m, mean rgb {r['mean_rgb']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
