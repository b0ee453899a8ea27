"""Score `rocksight segment` (the installed CLI, as a user runs it) on holdout3 scenes.

    .venv/bin/python benchmarks/holdout3/evaluate.py [--scenes 8] [--first-seed 0] [--conditions ...]
        [--config C.toml] [--cache DIR] [--json OUT.json] [--rocksight PATH]

Scene i uses seed first_seed + i and condition conditions[i % len(conditions)] (default: the eight of
generator.CONDITIONS, one scene each). Each scene is written to --cache DIR (reused when present with the same
seed and condition), then `rocksight segment cloud.ply -o seg.ply --summary summary.json` runs as a subprocess
(its outputs in a private temporary folder, so runs sharing a cache never read each other's labels)
and its `label` is scored against the truth: the paper's accuracy (all points), rock IoU, precision and
recall per scene; the means and the worst scene; false rock per semantic class (share of the class's points
labelled rock) and missed rock per rock kind (share of its true rock points labelled non-rock, and how many
objects lost more than half their points). Do not tune on this benchmark.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

import generator as gen  # noqa: E402

ROOT = HERE.parent.parent


def scores(pred: np.ndarray, truth: np.ndarray) -> dict:
    p, t = pred != 0, truth != 0
    tp = int(np.count_nonzero(p & t))
    fp = int(np.count_nonzero(p & ~t))
    fn = int(np.count_nonzero(~p & t))
    return dict(accuracy=float(np.mean(p == t)), rock_iou=tp / max(tp + fp + fn, 1),
                precision=tp / max(tp + fp, 1), recall=tp / max(tp + fn, 1))


def scene_dir(cache: Path, seed: int, cond: str) -> Path:
    return cache / f"scene{seed:03d}_{cond}"


def get_scene(cache: Path, seed: int, cond: str):
    d = scene_dir(cache, seed, cond)
    meta = d / "scene.json"
    if meta.exists() and (d / "cloud.ply").exists():
        p = json.loads(meta.read_text())["params"]
        if p.get("seed") == seed and p.get("condition") == cond and p.get("generator_sha") == gen.generator_sha():
            return gen.load(d), d, 0.0
    t = time.perf_counter()
    scene = gen.generate_scene(seed, cond)
    t = time.perf_counter() - t
    gen.save(scene, d)
    return scene, d, t


def run_segment(exe: str, d: Path, config: Path | None):
    """Segment the cached scene's cloud; outputs go to a private temporary folder, never into the
    shared cache, so two runs sharing a cache (say, two configs at once) cannot read each other's labels."""
    from plyfile import PlyData

    with tempfile.TemporaryDirectory(prefix="holdout3_seg_") as out:
        out = Path(out)
        cmd = [exe, "segment", str(d / "cloud.ply"), "-o", str(out / "seg.ply"), "--summary", str(out / "summary.json")]
        if config is not None:
            cmd += ["--config", str(config)]
        t = time.perf_counter()
        r = subprocess.run(cmd, capture_output=True, text=True)
        t = time.perf_counter() - t
        if r.returncode != 0:
            raise RuntimeError(f"rocksight segment failed on {d} (exit {r.returncode}): {r.stderr.strip()[-400:]}")
        label = np.asarray(PlyData.read(str(out / "seg.ply"))["vertex"].data["label"])
    return label, t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--conditions", nargs="+", default=list(gen.CONDITIONS), choices=list(gen.CONDITIONS))
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--cache", type=Path, default=None, help="scene cache (default: a temporary directory)")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--rocksight", default=str(ROOT / ".venv" / "bin" / "rocksight"))
    a = ap.parse_args(argv)

    from _machine import describe_machine

    print(describe_machine())
    git = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--", "src"], capture_output=True,
                           text=True).stdout.strip()
    rev = git.stdout.strip() + (" (src modified)" if dirty else "")
    where = subprocess.run([str(Path(a.rocksight).with_name("python")), "-c", "import rocksight; print(rocksight.__file__)"],
                           capture_output=True, text=True).stdout.strip()
    print(f"rocksight module: {where}")
    print(f"holdout3: {a.scenes} scenes from seed {a.first_seed}; rocksight at {rev}; "
          f"config {a.config or 'defaults'}")
    tmp = None
    cache = a.cache
    if cache is None:
        tmp = tempfile.TemporaryDirectory(prefix="holdout3_")
        cache = Path(tmp.name)
    cache.mkdir(parents=True, exist_ok=True)
    head = (f"{'seed':>4} {'condition':<14} {'lidar':<8} {'points':>7} {'vox cm':>6} {'rock%':>6} {'gen s':>6} | "
            f"{'acc':>6} {'IoU':>6} {'prec':>6} {'rec':>6} {'seg s':>6}")
    print(head)
    print("-" * len(head))
    rows = []
    false_rock = defaultdict(lambda: [0, 0])
    missed = defaultdict(lambda: [0, 0, 0, 0])
    for i in range(a.scenes):
        seed = a.first_seed + i
        cond = a.conditions[i % len(a.conditions)]
        scene, d, t_gen = get_scene(cache, seed, cond)
        pred, t_seg = run_segment(a.rocksight, d, a.config)
        if len(pred) != len(scene.label):
            raise RuntimeError(f"{d}: {len(pred)} labels for {len(scene.label)} points")
        s = scores(pred, scene.label)
        p = pred != 0
        for c, name in enumerate(gen.CLASSES):
            m = scene.semantic == c
            if m.any() and c not in gen.ROCK_CLASSES:
                false_rock[name][0] += int(np.count_nonzero(p[m]))
                false_rock[name][1] += int(np.count_nonzero(m))
        kinds = {o["id"]: o["kind"] for o in scene.instances}
        truth = scene.label != 0
        for iid in np.unique(scene.instance[truth]):
            m = truth & (scene.instance == iid)
            kind = kinds.get(int(iid), "?")
            n, miss = int(m.sum()), int(np.count_nonzero(~p[m]))
            e = missed[kind]
            e[0] += miss
            e[1] += n
            e[2] += int(miss > n / 2)
            e[3] += 1
        kn = scene.params["knobs"]
        rows.append(dict(seed=seed, condition=cond, lidar=kn["lidar"], points=len(scene.label),
                         voxel=scene.params["voxel_used"], rock_share=float(scene.label.mean()), generate_s=t_gen,
                         segment_s=t_seg, **s))
        print(f"{seed:>4} {cond:<14} {kn['lidar']:<8} {len(scene.label):>7} {100 * scene.params['voxel_used']:>6.1f} "
              f"{100 * scene.label.mean():>6.1f} {t_gen:>6.1f} | {100 * s['accuracy']:>6.2f} {100 * s['rock_iou']:>6.2f} "
              f"{100 * s['precision']:>6.2f} {100 * s['recall']:>6.2f} {t_seg:>6.2f}", flush=True)
    keys = ("accuracy", "rock_iou", "precision", "recall")
    mean = {k: float(np.mean([r[k] for r in rows])) for k in keys}
    worst = min(rows, key=lambda r: r["rock_iou"])
    print()
    print("mean  " + "  ".join(f"{k} {100 * mean[k]:.2f}" for k in keys))
    print(f"worst scene by IoU: seed {worst['seed']} {worst['condition']}: acc {100 * worst['accuracy']:.2f} "
          f"IoU {100 * worst['rock_iou']:.2f} prec {100 * worst['precision']:.2f} rec {100 * worst['recall']:.2f}")
    print(f"lowest accuracy {100 * min(r['accuracy'] for r in rows):.2f}; "
          f"segment {np.median([r['segment_s'] for r in rows]):.2f} s median per scene (whole process)")
    print("false rock by class: share of the class's points labelled rock (points), summed over scenes")
    for name, (e, n) in sorted(false_rock.items(), key=lambda kv: -kv[1][0] / max(kv[1][1], 1)):
        print(f"  {name:<12} {100 * e / max(n, 1):6.2f} %  ({e} of {n})")
    print("missed rock by kind: share of true rock points labelled non-rock; objects more than half missed")
    for kind, (e, n, half, cnt) in sorted(missed.items(), key=lambda kv: -kv[1][0] / max(kv[1][1], 1)):
        print(f"  {kind:<16} {100 * e / max(n, 1):6.2f} %  ({e} of {n} points)  {half:>3} of {cnt:>3} objects")
    if a.json:
        out = dict(machine=describe_machine(), rocksight=rev, config=str(a.config) if a.config else None, rows=rows,
                   mean=mean, worst=worst, false_rock=dict(false_rock), missed_by_kind=dict(missed))
        tmpj = a.json.with_name(a.json.name + ".tmp")
        tmpj.write_text(json.dumps(out, indent=1))
        os.replace(tmpj, a.json)
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
