"""Score `rocksight segment` on holdout4's independent field scenes, as a user would run it.

    .venv/bin/python benchmarks/holdout4/evaluate.py [--n 12] [--start 0] [--cache DIR]
        [--config C.toml] [--json OUT.json|-] [--png DIR]

Each scene is generated (or read from --cache), written as a binary PLY (x y z [red green blue]),
segmented by ``python -m rocksight segment`` in a subprocess with the default config (or --config),
and the output PLY's ``label`` is scored against the ground truth. The first line printed names the
rocksight module that ran (PYTHONPATH decides it, so a `git archive` copy can be judged).
Do not tune on this set: see README.md.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

import generator as gen

PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "<i2", "int16": "<i2",
             "ushort": "<u2", "uint16": "<u2", "int": "<i4", "int32": "<i4", "uint": "<u4",
             "uint32": "<u4", "float": "<f4", "float32": "<f4", "double": "<f8", "float64": "<f8"}


def read_ply(path):
    """Vertex element of a PLY (binary little/big endian or ascii) as a numpy structured array."""
    with open(path, "rb") as f:
        data = f.read()
    end = data.index(b"end_header") + len(b"end_header")
    end = data.index(b"\n", end) + 1
    header = data[:end].decode("ascii").splitlines()
    fmt, n, props, in_vertex = None, 0, [], False
    for line in header:
        w = line.split()
        if not w:
            continue
        if w[0] == "format":
            fmt = w[1]
        elif w[0] == "element":
            in_vertex = w[1] == "vertex"
            if in_vertex:
                n = int(w[2])
        elif w[0] == "property" and in_vertex:
            if w[1] == "list":
                raise ValueError(f"{path}: list property in vertex element")
            props.append((w[2], PLY_TYPES[w[1]]))
    if fmt == "ascii":
        rows = np.loadtxt(data[end:].decode("ascii").splitlines()[:n], ndmin=2)
        out = np.empty(n, dtype=props)
        for i, (name, _) in enumerate(props):
            out[name] = rows[:, i]
        return out
    dt = np.dtype(props)
    if fmt == "binary_big_endian":
        dt = dt.newbyteorder(">")
    return np.frombuffer(data, dtype=dt, count=n, offset=end)


def scene_files(seed, cache):
    d = Path(cache)
    d.mkdir(parents=True, exist_ok=True)
    stem = d / f"h4_v{gen.VERSION}_s{seed:03d}"
    ply, npz = stem.with_suffix(".ply"), stem.with_suffix(".npz")
    if not (ply.exists() and npz.exists()):
        sc = gen.generate(seed)
        gen.write_ply(str(ply) + ".tmp", sc.xyz, sc.rgb)
        os.replace(str(ply) + ".tmp", ply)
        tmp = str(npz) + ".tmp.npz"
        np.savez_compressed(tmp, cls=sc.cls, inst=sc.inst, kinds=sc.kinds, mixed=sc.mixed,
                            xyz=sc.xyz, meta=json.dumps(sc.meta, default=str))
        os.replace(tmp, npz)
    return ply, npz


def score(cls, inst, kinds, pred):
    """Per-scene figures from true classes / instances and predicted rock labels (bool)."""
    truth = cls == gen.C["rock"]
    tp = int(np.sum(truth & pred))
    fp = int(np.sum(~truth & pred))
    fn = int(np.sum(truth & ~pred))
    tn = int(np.sum(~truth & ~pred))
    out = dict(points=int(len(cls)), rock_share=float(truth.mean()),
               accuracy=(tp + tn) / len(cls), iou=tp / max(tp + fp + fn, 1),
               precision=tp / max(tp + fp, 1), recall=tp / max(tp + fn, 1))
    false_rock = {}
    for c, name in enumerate(gen.CLASSES):
        m = cls == c
        if c == gen.C["rock"] or not m.any():
            continue
        false_rock[name] = dict(points=int(m.sum()), labelled_rock=float(pred[m].mean()),
                                share_of_false_rock=float(np.sum(pred & m) / max(fp, 1)))
    out["false_rock_by_class"] = false_rock
    missed = {}
    k_of_point = np.where(inst >= 0, kinds[np.maximum(inst, 0)], -1)
    for k, name in enumerate(gen.ROCK_KINDS):
        m = truth & (k_of_point == k)
        if not m.any():
            continue
        n_inst = len(np.unique(inst[m]))
        per = [np.mean(pred[inst == i]) for i in np.unique(inst[m])]
        missed[name] = dict(points=int(m.sum()), missed=float(1 - pred[m].mean()), instances=n_inst,
                            lost_whole=int(sum(p < 0.1 for p in per)))
    out["missed_rock_by_kind"] = missed
    return out


def picture(path, xyz, cls, pred, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    cols = ["#d62728", "#8c6d31", "#7f7f7f", "#2ca02c", "#006400", "#8b4513", "#d2b48c", "#a0522d",
            "#bcbd22", "#ff7f0e", "#17becf", "#c7c7c7"]
    order = np.argsort(xyz[:, 2])
    fig, ax = plt.subplots(1, 2, figsize=(16, 8))
    ax[0].scatter(xyz[order, 0], xyz[order, 1], c=cls[order], cmap=ListedColormap(cols), vmin=-0.5,
                  vmax=len(cols) - 0.5, s=0.3, linewidths=0)
    ax[0].set_title(title + " - truth")
    handles = [plt.Line2D([], [], marker="s", ls="", color=cols[i], label=n)
               for i, n in enumerate(gen.CLASSES) if np.any(cls == i)]
    ax[0].legend(handles=handles, loc="upper right", fontsize=8)
    truth = cls == 0
    err = np.select([truth & pred, ~truth & pred, truth & ~pred], [0, 1, 2], 3)
    ecol = ["#d62728", "#ff00ff", "#1f77b4", "#d9d9d9"]
    ax[1].scatter(xyz[order, 0], xyz[order, 1], c=err[order], cmap=ListedColormap(ecol), vmin=-0.5,
                  vmax=3.5, s=0.3, linewidths=0)
    ax[1].set_title("segmenter: red TP rock, magenta false rock, blue missed rock, grey TN")
    for a in ax:
        a.set_aspect("equal")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=12, help="number of scenes (default 12)")
    ap.add_argument("--start", type=int, default=0, help="first seed")
    ap.add_argument("--seeds", type=int, nargs="*", help="explicit seeds (overrides --n/--start)")
    ap.add_argument("--cache", help="directory keeping generated scenes between runs")
    ap.add_argument("--config", help="TOML passed to rocksight segment (default: none, the defaults)")
    ap.add_argument("--json", help="write the figures as JSON to this path ('-' for stdout)")
    ap.add_argument("--png", help="write truth / output top views to this directory")
    args = ap.parse_args(argv)
    py = sys.executable
    mod = subprocess.run([py, "-c", "import rocksight; print(rocksight.__file__)"], capture_output=True,
                         text=True)
    where = mod.stdout.strip()
    commit = ""
    if where:   # the checkout it lives in, if any, and whether its sources carry uncommitted edits
        src = str(Path(where).parent)
        head = subprocess.run(["git", "-C", src, "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True)
        if head.returncode == 0:
            dirty = subprocess.run(["git", "-C", src, "status", "--porcelain", "--", "."],
                                   capture_output=True, text=True).stdout.strip()
            commit = f" (git {head.stdout.strip()}{', uncommitted edits in it' if dirty else ''})"
        else:
            commit = " (not a git checkout)"
    print(f"rocksight module: {where or mod.stderr.strip()}{commit}")
    try:
        from _machine import describe_machine
        print(describe_machine())
    except Exception:   # noqa: BLE001 - the machine line is informative only
        pass
    print(f"holdout4 generator VERSION {gen.VERSION}; config: {args.config or 'default'}")
    seeds = args.seeds if args.seeds else list(range(args.start, args.start + args.n))
    tmp = tempfile.TemporaryDirectory(prefix="holdout4_")
    cache = args.cache or tmp.name
    results = []
    hdr = (f"{'seed':>4} {'scene':<19}{'sensor':<9}{'pts':>7} {'rock%':>6} {'acc%':>6} {'IoU':>6} "
           f"{'P':>6} {'R':>6} {'seg_s':>6} {'up°':>5}  false rock (% of class) | missed rock by kind")
    print("(sensor /g: no colour; up°: angle between the segmenter's up and the true +z, from --summary)")
    print(hdr)
    for seed in seeds:
        t0 = time.time()
        ply, npz = scene_files(seed, cache)
        t_gen = time.time() - t0
        gt = np.load(npz)
        meta = json.loads(str(gt["meta"]))
        out = Path(tmp.name) / f"out_{seed}.ply"
        summ = Path(tmp.name) / f"out_{seed}.json"
        cmd = [py, "-m", "rocksight", "segment", str(ply), "-o", str(out), "--summary", str(summ)]
        if args.config:
            cmd += ["--config", args.config]
        t1 = time.time()
        run = subprocess.run(cmd, capture_output=True, text=True)
        t_seg = time.time() - t1
        if run.returncode != 0:
            print(f"{seed:>4} rocksight segment failed ({run.returncode}): {run.stderr.strip()[-300:]}")
            results.append(dict(seed=seed, meta=meta, error=run.stderr.strip()[-300:]))
            continue
        lab = read_ply(out)
        pred = np.asarray(lab["label"]) == 1
        if len(pred) != len(gt["cls"]):
            raise SystemExit(f"output has {len(pred)} points, input {len(gt['cls'])}")
        r = score(gt["cls"], gt["inst"], gt["kinds"], pred)
        r.update(seed=seed, meta=meta, segment_wall_s=t_seg, generate_wall_s=t_gen,
                 input_sha1=hashlib.sha1(ply.read_bytes()).hexdigest()[:16])
        try:   # the summary says which "up" the segmenter used and where it came from
            sj = json.loads(summ.read_text())
            up = np.asarray(sj.get("up"), float)
            r["up_source"] = sj.get("up_source")
            r["up_error_deg"] = float(np.degrees(np.arccos(np.clip(up[2] / np.linalg.norm(up), -1, 1))))
        except (OSError, ValueError, TypeError, IndexError):
            r["up_source"], r["up_error_deg"] = None, float("nan")
        results.append(r)
        fr = ", ".join(f"{k} {v['labelled_rock'] * 100:.0f}" for k, v in r["false_rock_by_class"].items()
                       if v["labelled_rock"] >= 0.005)
        mk = ", ".join(f"{k} {v['missed'] * 100:.0f}%" for k, v in r["missed_rock_by_kind"].items())
        print(f"{seed:>4} {meta['scene_type']:<19}{meta['sensor'] + ('' if meta['coloured'] else '/g'):<9}"
              f"{r['points']:>7} {r['rock_share'] * 100:6.1f} {r['accuracy'] * 100:6.2f} {r['iou']:6.3f} "
              f"{r['precision']:6.3f} {r['recall']:6.3f} {t_seg:6.1f} {r['up_error_deg']:5.1f}  {fr or '-'} | {mk}",
              flush=True)
        if args.png:
            Path(args.png).mkdir(parents=True, exist_ok=True)
            picture(Path(args.png) / f"h4_s{seed:03d}.png", gt["xyz"], gt["cls"], pred,
                    f"seed {seed} {meta['scene_type']} {meta['sensor']} IoU {r['iou']:.3f}")
    ok = [r for r in results if "error" not in r]
    summary = {}
    if ok:
        worst = min(ok, key=lambda r: r["iou"])
        summary = dict(scenes=len(ok), failed=len(results) - len(ok),
                       mean_accuracy=float(np.mean([r["accuracy"] for r in ok])),
                       mean_iou=float(np.mean([r["iou"] for r in ok])),
                       mean_precision=float(np.mean([r["precision"] for r in ok])),
                       mean_recall=float(np.mean([r["recall"] for r in ok])),
                       worst_seed=worst["seed"], worst_iou=worst["iou"])
        # false rock pooled over scenes, by class: share of that class's points labelled rock
        pooled, kinds = {}, {}
        for r in ok:
            for k, v in r["false_rock_by_class"].items():
                a = pooled.setdefault(k, [0, 0.0])
                a[0] += v["points"]
                a[1] += v["labelled_rock"] * v["points"]
            for k, v in r["missed_rock_by_kind"].items():
                a = kinds.setdefault(k, [0, 0.0, 0, 0])
                a[0] += v["points"]
                a[1] += v["missed"] * v["points"]
                a[2] += v["instances"]
                a[3] += v["lost_whole"]
        summary["false_rock_pooled"] = {k: v[1] / v[0] for k, v in pooled.items()}
        summary["missed_rock_pooled"] = {k: dict(missed=v[1] / v[0], instances=v[2], lost_whole=v[3])
                                         for k, v in kinds.items()}
        print(f"mean over {len(ok)} scenes: accuracy {summary['mean_accuracy'] * 100:.2f} %, "
              f"rock IoU {summary['mean_iou']:.3f}, precision {summary['mean_precision']:.3f}, "
              f"recall {summary['mean_recall']:.3f}; worst scene {worst['seed']} "
              f"({worst['meta']['scene_type']}, {worst['meta']['sensor']}) IoU {worst['iou']:.3f}")
        print("false rock, pooled (% of class labelled rock): " + ", ".join(
            f"{k} {v * 100:.1f}" for k, v in sorted(summary["false_rock_pooled"].items(), key=lambda x: -x[1])))
        print("missed rock, pooled by kind: " + ", ".join(
            f"{k} {v['missed'] * 100:.0f}% ({v['lost_whole']}/{v['instances']} lost whole)"
            for k, v in summary["missed_rock_pooled"].items()))
    if results and len(ok) < len(results):
        print(f"{len(results) - len(ok)} scene(s) failed")
    if args.json:
        doc = dict(module=mod.stdout.strip(), version=gen.VERSION, config=args.config, summary=summary,
                   scenes=results)
        text = json.dumps(doc, indent=1, default=str)
        if args.json == "-":
            print(text)
        else:
            Path(args.json).write_text(text)
    tmp.cleanup()
    return 0 if ok and len(ok) == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
