"""Score `rocksight pose` (the installed CLI, as a user runs it) on held-out close-range views.

    .venv/bin/python benchmarks/closerange_holdout/evaluate.py [--views 10] [--first-seed 0]
        [--sensors rgbd stereo lidar] [--config C.toml] [--cache DIR] [--json OUT.json]

Per view: write cloud.ply (camera optical frame) and the true T_base_cam.txt, run
`rocksight pose cloud.ply -o pose.json --hand-eye T_base_cam.txt` as a subprocess, then score the chosen
point: hit = status ok and the view ray through point_cam meets the true rock; position error = distance
from point_cam to the true surface on that ray (cm); normal error = angle between normal_cam and the true
area-weighted rock normal over the 1.5 cm footprint (deg, sign-blind: acos |n.n_true|). Views without a hit
are listed with the status, message and the rejection reasons pose.json gives. Do not tune on this.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

import generator as gen  # noqa: E402

ROOT = HERE.parent.parent


def score(view, pose):
    out = dict(status=pose.get("status"), message=pose.get("message"), hit=False, on_rock=False,
               pos_cm=float("nan"), normal_deg=float("nan"))
    reasons = Counter(c.get("reason") or "accepted" for c in pose.get("candidates_tried") or [])
    out["reasons"] = dict(reasons)
    if pose.get("point_cam") is None:
        return out
    p = np.asarray(pose["point_cam"], float)
    truth, on = view.truth_along_ray(p)
    out["on_rock"] = on
    if not np.all(np.isfinite(truth)):
        return out
    out["pos_cm"] = 100 * float(np.linalg.norm(p - truth))
    if on:
        n = view.truth_normal(truth)
        m = np.asarray(pose["normal_cam"], float)
        out["normal_deg"] = float(np.degrees(np.arccos(np.clip(abs(n @ m) / np.linalg.norm(m), -1, 1))))
    out["hit"] = bool(on and out["status"] == "ok")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, default=10, help="views per sensor")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--sensors", nargs="+", default=list(gen.SENSORS), choices=list(gen.SENSORS))
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--cache", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--rocksight", default=str(ROOT / ".venv" / "bin" / "rocksight"))
    a = ap.parse_args(argv)

    from _machine import describe_machine

    print(describe_machine())
    rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                         text=True).stdout.strip()
    if subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--", "src"], capture_output=True,
                      text=True).stdout.strip():
        rev += " (src modified)"
    where = subprocess.run([str(Path(a.rocksight).with_name("python")), "-c", "import rocksight; print(rocksight.__file__)"],
                           capture_output=True, text=True).stdout.strip()
    print(f"rocksight module: {where}")
    print(f"closerange_holdout: {a.views} views per sensor from seed {a.first_seed}; rocksight at {rev}")
    tmp = None
    cache = a.cache
    if cache is None:
        tmp = tempfile.TemporaryDirectory(prefix="closerange_")
        cache = Path(tmp.name)
    head = (f"{'sensor':<7} {'seed':>4} {'shape':<8} {'size':>5} {'dist':>5} {'tilt':>5} {'points':>7} {'rock%':>6} | "
            f"{'status':<11} {'on rock':<7} {'pos cm':>7} {'nrm deg':>7} {'s':>5}")
    print(head)
    print("-" * len(head))
    rows = []
    for sensor in a.sensors:
        for i in range(a.views):
            seed = a.first_seed + i
            view = gen.generate(sensor, seed)
            d = cache / f"{sensor}_{seed:03d}"
            gen.save(view, d)
            cmd = [a.rocksight, "pose", str(d / "cloud.ply"), "-o", str(d / "pose.json"), "--hand-eye",
                   str(d / "T_base_cam.txt")]
            if a.config:
                cmd += ["--config", str(a.config)]
            t = time.perf_counter()
            r = subprocess.run(cmd, capture_output=True, text=True)
            t = time.perf_counter() - t
            if r.returncode != 0:
                pose = dict(status=f"exit{r.returncode}", message=r.stderr.strip().splitlines()[-1:] or [""])
            else:
                pose = json.loads((d / "pose.json").read_text())
            s = score(view, pose)
            info = view.info
            rows.append(dict(sensor=sensor, seed=seed, shape=info["shape"], size=info["size"],
                             distance=info["distance"], tilt_deg=info["tilt_deg"], points=len(view.xyz),
                             rock_share=info["rock_share_of_points"], seconds=t, **s))
            print(f"{sensor:<7} {seed:>4} {info['shape']:<8} {info['size']:>5.2f} {info['distance']:>5.2f} "
                  f"{info['tilt_deg']:>5.1f} {len(view.xyz):>7} {100 * info['rock_share_of_points']:>6.1f} | "
                  f"{s['status']!s:<11} {'yes' if s['on_rock'] else 'NO':<7} {s['pos_cm']:>7.3f} {s['normal_deg']:>7.2f} "
                  f"{t:>5.1f}", flush=True)
    print()
    print("per sensor: hit rate (status ok and on the true rock); errors over hits (mean, max)")
    summary = {}
    for sensor in a.sensors:
        g = [r for r in rows if r["sensor"] == sensor]
        hits = [r for r in g if r["hit"]]
        pos = np.array([r["pos_cm"] for r in hits])
        nrm = np.array([r["normal_deg"] for r in hits])
        summary[sensor] = dict(views=len(g), hits=len(hits),
                               pos_cm_mean=float(pos.mean()) if len(pos) else None,
                               pos_cm_max=float(pos.max()) if len(pos) else None,
                               normal_deg_mean=float(nrm.mean()) if len(nrm) else None,
                               normal_deg_max=float(nrm.max()) if len(nrm) else None,
                               statuses=dict(Counter(r["status"] for r in g)))
        line = f"  {sensor:<7} hit {len(hits):>2} of {len(g):>2}"
        if len(hits):
            line += (f"   pos {pos.mean():.3f} cm (max {pos.max():.3f})   normal {nrm.mean():.2f} deg "
                     f"(max {nrm.max():.2f})")
        print(line + f"   statuses {dict(Counter(r['status'] for r in g))}")
    print("views without a hit (status, message, candidate rejection reasons):")
    for r in rows:
        if not r["hit"]:
            where = "point off the rock" if r["status"] == "ok" else ""
            print(f"  {r['sensor']:<7} seed {r['seed']:>3} {r['shape']:<8} {r['status']}: {r['message']} {where} "
                  f"{r['reasons']}")
    allh = [r for r in rows if r["hit"]]
    print(f"overall: hit {len(allh)} of {len(rows)}; "
          f"pos {np.mean([r['pos_cm'] for r in allh]) if allh else float('nan'):.3f} cm; "
          f"normal {np.mean([r['normal_deg'] for r in allh]) if allh else float('nan'):.2f} deg; "
          f"{np.median([r['seconds'] for r in rows]):.1f} s median per `rocksight pose`")
    if a.json:
        out = dict(machine=describe_machine(), rocksight=rev, rows=rows, per_sensor=summary)
        tj = a.json.with_name(a.json.name + ".tmp")
        tj.write_text(json.dumps(out, indent=1, default=str))
        os.replace(tj, a.json)
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
