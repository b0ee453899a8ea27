"""Every segmentation set's figures in one run (issue 9), so everyone measures the same way.

    .venv/bin/python benchmarks/seg_scoreboard.py [--sets sim confusers holdout1 holdout2 holdout3 closerange pose real]
        [--config C.toml] [--cache /tmp/s4_seg_cache] [--json OUT.json] [--quick]

Sets (TUNE: sim, confusers, holdout1; JUDGE only, never tune: holdout2, holdout3, closerange, pose, real):

``sim``        our simulator, S1-S3 seeds 0-3 (mean accuracy / rock IoU / worst), then the presets
               outcrop 0-1, blocks, slabs, low_sensor 0, domes 0-1, river_bed 0-1 (IoU each); segmented in-process
               with the config's segmenter and the known up (+z, ``cloud_frame``), as ``rocksight simulate`` maps are.
``confusers``  our simulator's field confusers (issue 9): presets scree, talus, forest, forest_sparse and
               river_bar, seeds 0-3 (scree fans with boulders on them; blocks sunk in steeper scree; fallen
               logs, stumps, soil mounds, dense shrubs; the same from sparse LiDAR stations; driftwood on a
               pebble bed), in-process, up +z,
               with the points wrongly labelled rock by true class.
``holdout1``   benchmarks/holdout, seeds 1000-1007, in-process, up +z.
``holdout2``   benchmarks/holdout2, seeds 0-7, in-process, up +z (as its evaluate.py does).
``holdout3``   benchmarks/holdout3/evaluate.py --scenes 16 (the CLI as a user runs it), with the false-rock
               shares of logs, trunks, gravel and soil mounds.
``closerange`` benchmarks/closerange_holdout/evaluate.py (``rocksight pose --hand-eye``): hits and errors per sensor.
``pose``       benchmarks/pose_holdout/evaluate.py --segment (the segmenter's clusters, not the true ones).
``real``       the real files in /work/shared/data/real: share of points labelled rock (forest path, river bar),
               up as the CLI resolves it for a PLY with no pose (``gravity.cloud_frame``).

Scenes are cached in ``--cache`` (generated once; the holdout3 / closerange caches are the evaluate scripts'
own). ``--quick`` takes a few scenes per set (S1-S3 seed 0, holdout1/2 first 4, holdout3 first 8, closerange
4 views per sensor). Prints one block per set and a final summary table.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PY = str(ROOT / ".venv" / "bin" / "python")
REAL = Path("/work/shared/data/real")
SETS = ("sim", "confusers", "holdout1", "holdout2", "holdout3", "closerange", "pose", "real")
CONFUSERS = ("scree", "talus", "forest", "forest_sparse", "river_bar")
CLASS_NAMES = {0: "soil", 2: "hard_soil", 3: "vegetation", 4: "trunk", 5: "gravel"}  # simulation.Semantic, non-rock


def _scores(pred, truth) -> dict:
    p, t = np.asarray(pred) != 0, np.asarray(truth) != 0
    tp, fp, fn = int((p & t).sum()), int((p & ~t).sum()), int((~p & t).sum())
    return dict(accuracy=float(np.mean(p == t)), iou=tp / max(tp + fp + fn, 1),
                precision=tp / max(tp + fp, 1), recall=tp / max(tp + fn, 1))


def _cached(cache: Path, name: str, make) -> dict:
    # a simulated scene's file also carries its preset's fingerprint: a preset widened since (new objects)
    # is simulated again instead of read stale from the cache
    path = cache / f"{name}{getattr(make, 'key', '')}.npz"
    if not path.exists():
        d = make()
        tmp = path.with_name(path.stem + ".tmp.npz")
        np.savez(tmp, **d)
        tmp.replace(path)
    return dict(np.load(path))


def _sim_scene(preset: str, seed: int):
    def make():
        from rocksight.simulation import simulate_scene

        s = simulate_scene(preset, seed=seed)
        return dict(xyz=s.cloud.xyz, rgb=s.cloud.rgb, label=s.label, semantic=s.semantic)

    from rocksight.simulation.spec import preset_spec

    make.key = f"_{zlib.crc32(repr(preset_spec(preset)).encode()):08x}"
    return make


def _hold1_scene(seed: int):
    def make():
        sys.path.insert(0, str(HERE / "holdout"))
        sys.path.insert(0, str(HERE))
        import evaluate as ev  # benchmarks/holdout/evaluate.py
        from generator import generate_scene

        s = generate_scene(seed, **ev.CONDITIONS[seed % len(ev.CONDITIONS)][1])
        for m in ("evaluate", "generator"):
            sys.modules.pop(m, None)
        sys.path.remove(str(HERE / "holdout"))
        return dict(xyz=s.cloud.xyz, rgb=s.cloud.rgb, label=s.label, semantic=s.semantic)
    return make


def _hold2_scene(seed: int):
    def make():
        import importlib.util

        spec = importlib.util.spec_from_file_location("h2gen", HERE / "holdout2" / "generator.py")
        gen = importlib.util.module_from_spec(spec)
        sys.modules["h2gen"] = gen
        spec.loader.exec_module(gen)
        cond = gen.CONDITIONS[seed % len(gen.CONDITIONS)]
        s = gen.generate_scene(seed, cond)
        return dict(xyz=s.xyz, rgb=s.rgb, label=s.label)
    return make


def _run_inprocess(items, seg, cache: Path, title: str) -> dict:
    from rocksight.cloud import ColoredCloud

    rows = []
    print(f"== {title}")
    for name, make in items:
        d = _cached(cache, name, make)
        t = time.perf_counter()
        r = seg.segment(ColoredCloud(d["xyz"], d["rgb"]), up=(0.0, 0.0, 1.0), up_source="cloud_frame")
        s = _scores(r.label, d["label"])
        s["name"] = name
        s["seconds"] = time.perf_counter() - t
        if "semantic" in d:  # the points wrongly labelled rock, by true class
            wrong = np.asarray(r.label) != 0
            s["false_rock"] = {v: int(np.count_nonzero(wrong & (d["semantic"] == c))) for c, v in CLASS_NAMES.items()}
        rows.append(s)
        print(f"  {name:<18} acc {100 * s['accuracy']:6.2f}  IoU {s['iou']:.3f}  P {s['precision']:.3f}  "
              f"R {s['recall']:.3f}  {s['seconds']:.1f} s", flush=True)
    return rows


def _mean(rows) -> dict:
    return dict(accuracy=float(np.mean([r["accuracy"] for r in rows])), iou=float(np.mean([r["iou"] for r in rows])),
                worst=float(np.min([r["iou"] for r in rows])),
                precision=float(np.mean([r["precision"] for r in rows])),
                recall=float(np.mean([r["recall"] for r in rows])), n=len(rows))


def _line(name: str, m: dict) -> str:
    return (f"{name:<12} {100 * m['accuracy']:6.2f} % / IoU {m['iou']:.3f}  worst {m['worst']:.3f}  "
            f"P {m['precision']:.3f}  R {m['recall']:.3f}  ({m['n']} scenes)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", nargs="+", default=[s for s in SETS if s != "pose"], choices=SETS)
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--cache", type=Path, default=Path("/tmp/s4_seg_cache"))
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    sys.path.insert(0, str(HERE))
    from _machine import describe_machine

    from rocksight.config import load_config
    from rocksight.segmentation.factory import make_segmenter

    a.cache.mkdir(parents=True, exist_ok=True)
    config = load_config(a.config)
    seg = make_segmenter(config)
    rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                         text=True, check=False).stdout.strip()
    dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--", "src"], capture_output=True,
                           text=True, check=False).stdout.strip()
    print(describe_machine())
    print(f"rocksight at {rev}{' (src modified)' if dirty else ''}; config {a.config or 'defaults'}")
    out: dict = {}
    summary: list[str] = []
    cfg_args = ["--config", str(a.config)] if a.config else []
    if "sim" in a.sets:
        seeds = (0,) if a.quick else (0, 1, 2, 3)
        items = [(f"sim_{p}_{s}", _sim_scene(p, s)) for s in seeds for p in ("S1", "S2", "S3")]
        rows = _run_inprocess(items, seg, a.cache, "sim S1-S3 (tuned)")
        out["sim"] = dict(rows=rows, mean=_mean(rows))
        summary.append(_line("S1-S3", out["sim"]["mean"]))
        presets = [("outcrop", 0), ("outcrop", 1), ("blocks", 0), ("slabs", 0), ("low_sensor", 0), ("domes", 0), ("domes", 1),
                   ("river_bed", 0), ("river_bed", 1)]
        prow = _run_inprocess([(f"sim_{p}_{s}", _sim_scene(p, s)) for p, s in presets], seg, a.cache, "presets")
        out["presets"] = prow
        summary.append("presets      " + "  ".join(f"{r['name'][4:]} {r['iou']:.3f}" for r in prow))
    if "confusers" in a.sets:
        seeds = (0, 1) if a.quick else (0, 1, 2, 3)
        items = [(f"sim_{p}_{s}", _sim_scene(p, s)) for p in CONFUSERS for s in seeds]
        rows = _run_inprocess(items, seg, a.cache, "confusers: " + ", ".join(CONFUSERS) + " (tuned)")
        out["confusers"] = dict(rows=rows, mean=_mean(rows))
        fr = {k: sum(r["false_rock"][k] for r in rows) for k in CLASS_NAMES.values()}
        print("  false rock points: " + "  ".join(f"{k} {v}" for k, v in fr.items()))
        for p in CONFUSERS:
            sub = [r for r in rows if r["name"].rsplit("_", 1)[0] == f"sim_{p}"]
            summary.append(_line(p, _mean(sub)))
        summary.append("confusers    false rock points " + "  ".join(f"{k} {v}" for k, v in fr.items()))
    if "holdout1" in a.sets:
        seeds = range(1000, 1004 if a.quick else 1008)
        rows = _run_inprocess([(f"hold_{s}", _hold1_scene(s)) for s in seeds], seg, a.cache, "holdout1 (tuned)")
        out["holdout1"] = dict(rows=rows, mean=_mean(rows))
        summary.append(_line("holdout1", out["holdout1"]["mean"]))
    if "holdout2" in a.sets:
        seeds = range(4 if a.quick else 8)
        rows = _run_inprocess([(f"hold2_{s}", _hold2_scene(s)) for s in seeds], seg, a.cache, "holdout2 (JUDGE)")
        out["holdout2"] = dict(rows=rows, mean=_mean(rows))
        summary.append(_line("holdout2", out["holdout2"]["mean"]))
    if "holdout3" in a.sets:
        print("== holdout3 (JUDGE, CLI)", flush=True)
        js = a.cache / "h3.json"
        n = 8 if a.quick else 16
        subprocess.run([PY, str(HERE / "holdout3" / "evaluate.py"), "--scenes", str(n), "--cache",
                        str(a.cache / "h3"), "--json", str(js)] + cfg_args, check=True, stdout=subprocess.DEVNULL)
        h3 = json.loads(js.read_text())
        rows = [dict(name=f"{r['seed']}_{r['condition']}", accuracy=r["accuracy"], iou=r["rock_iou"],
                     precision=r["precision"], recall=r["recall"]) for r in h3["rows"]]
        for r in rows:
            print(f"  {r['name']:<18} acc {100 * r['accuracy']:6.2f}  IoU {r['iou']:.3f}  P {r['precision']:.3f}  "
                  f"R {r['recall']:.3f}")
        fr = {k: v[0] / max(v[1], 1) for k, v in h3["false_rock"].items()}
        print("  false rock: " + "  ".join(f"{k} {100 * v:.1f} %" for k, v in sorted(fr.items(), key=lambda kv: -kv[1])))
        mk = {k: v[0] / max(v[1], 1) for k, v in h3["missed_by_kind"].items()}
        print("  missed rock: " + "  ".join(f"{k} {100 * v:.1f} %" for k, v in sorted(mk.items(), key=lambda kv: -kv[1])))
        out["holdout3"] = dict(rows=rows, mean=_mean(rows), false_rock=fr, missed=mk)
        summary.append(_line("holdout3", out["holdout3"]["mean"]) + "  false rock log {:.0f} % trunk {:.0f} % "
                       "gravel {:.0f} % mound {:.0f} %".format(*(100 * fr.get(k, 0) for k in
                                                                ("log", "trunk", "gravel", "soil_mound"))))
    if "closerange" in a.sets:
        print("== closerange_holdout (JUDGE, pose CLI)", flush=True)
        js = a.cache / "cr.json"
        subprocess.run([PY, str(HERE / "closerange_holdout" / "evaluate.py"), "--views", "4" if a.quick else "10",
                        "--cache", str(a.cache / "cr"), "--json", str(js)] + cfg_args, check=True,
                       stdout=subprocess.DEVNULL)
        cr = json.loads(js.read_text())["per_sensor"]
        parts = []
        for sensor, g in cr.items():
            nd = g["normal_deg_mean"]
            parts.append(f"{sensor} {g['hits']}/{g['views']} ({nd:.2f} deg, pos max {g['pos_cm_max']:.2f} cm)"
                         if nd is not None else f"{sensor} {g['hits']}/{g['views']}")
        print("  " + "  ".join(parts))
        out["closerange"] = cr
        summary.append("closerange   " + "  ".join(parts))
    if "pose" in a.sets:
        print("== pose_holdout --segment (JUDGE)", flush=True)
        r = subprocess.run([PY, str(HERE / "pose_holdout" / "evaluate.py"), "--segment", "--quiet"],
                           capture_output=True, text=True, check=True)
        last = r.stdout.strip().splitlines()[-1]
        print("  " + last)
        out["pose"] = last
        summary.append("pose --seg   " + last.strip())
    if "real" in a.sets:
        print("== real files (JUDGE)", flush=True)
        from rocksight.io import read_cloud
        from rocksight.pipeline import gravity_up

        up, source = gravity_up(config)
        real = {}
        for f in ("forest_path_ouster_colored.ply", "river_bar_boulders.ply"):
            c = read_cloud(REAL / f)
            r = seg.segment(c, up=up, up_source=source)
            lab = np.asarray(r.label)
            np.save(a.cache / f"real_{f.split('_')[0]}_label.npy", lab)
            real[f] = float(lab.mean())
            print(f"  {f:<32} {len(lab)} points, rock {100 * lab.mean():.2f} %, up {np.round(r.up, 3)} ({source}), "
                  f"{int(np.asarray(r.cluster).max()) + 1} clusters", flush=True)
        out["real"] = real
        summary.append("real         " + "  ".join(f"{k.split('_')[0]} {100 * v:.1f} % rock" for k, v in real.items()))
    print("\n== summary")
    print("\n".join(summary))
    if a.json:
        from rocksight.io.atomic import write_json_atomic

        write_json_atomic(a.json, dict(rocksight=rev, config=str(a.config) if a.config else None, **out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
