"""Score `rocksight pose` (the installed CLI, default config, as a user runs it) on closerange_holdout2.

    .venv/bin/python benchmarks/closerange_holdout2/evaluate.py [--views 10] [--first-seed 0]
        [--sensors rgbd stereo lidar] [--footprint 0.015] [--config C.toml] [--cache DIR] [--json OUT.json]

Per view: generate (or load from --cache) the view, run
`rocksight pose cloud.ply -o pose.json --hand-eye T_base_cam.txt` as a subprocess and score its answer
against the noise-free scene:
- hit: `status` is "ok" and the camera ray through `point_cam` first meets the TARGET rock;
- position error: |point_cam - q| where q is that ray's first hit on the noise-free scene (cm);
- normal error: angle between `normal_cam` and the area-weighted outward normal of the noise-free target
  rock over the footprint (faces within --footprint m of q; default 0.015 = 1.5 cm, rocksight's default
  `sampling.footprint_radius`), sign-aware: a normal pointing into the rock scores > 90 deg.
Means come with their standard error (std / sqrt(n)); the hit rate with sqrt(p (1 - p) / n).
Do not tune on this set (README.md).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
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


def score(view, pose, footprint):
    """Score one pose.json (dict) against its view's truth."""
    out = dict(status=pose.get("status"), message=pose.get("message"), hit=False, lands_on=None,
               pos_cm=float("nan"), signed_cm=float("nan"), normal_deg=float("nan"),
               normal_plane_deg=float("nan"), truths_apart_deg=float("nan"))
    out["reasons"] = dict(Counter(c.get("reason") or "accepted" for c in pose.get("candidates_tried") or []))
    if pose.get("point_cam") is None:
        return out
    p = np.asarray(pose["point_cam"], float)
    q, cls = view.truth_along_ray(p)
    out["lands_on"] = gen.CLASS_NAMES[cls] if cls >= 0 else "nothing"
    if cls < 0:
        return out
    out["pos_cm"] = 100 * float(np.linalg.norm(p - q))
    out["signed_cm"] = 100 * float(np.linalg.norm(p) - np.linalg.norm(q))     # + behind the surface
    if cls == gen.ROCK:
        n = view.truth_normal(q, footprint)
        m = np.asarray(pose["normal_cam"], float)
        out["normal_deg"] = float(np.degrees(np.arccos(np.clip(n @ m / np.linalg.norm(m), -1, 1))))
        n2 = view.truth_normal(q, footprint, plane=True)
        out["normal_plane_deg"] = float(np.degrees(np.arccos(np.clip(n2 @ m / np.linalg.norm(m), -1, 1))))
        out["truths_apart_deg"] = float(np.degrees(np.arccos(np.clip(n @ n2, -1, 1))))
    out["hit"] = bool(cls == gen.ROCK and out["status"] == "ok")
    return out


def run_pose(a, d, name, extra=()):
    """Run `rocksight pose` on view directory d; (pose dict, wall s, CPU s of the child)."""
    cmd = [a.rocksight, "pose", str(d / "cloud.ply"), "-o", str(d / name), "--hand-eye", str(d / "T_base_cam.txt"),
           *extra]
    if a.config:
        cmd += ["--config", str(a.config)]
    (d / name).unlink(missing_ok=True)
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    t = time.perf_counter() - t
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    if r.returncode != 0 or not (d / name).exists():
        tail = (r.stderr.strip().splitlines() or [""])[-1]
        return dict(status=f"exit{r.returncode}", message=tail), t, cpu
    return json.loads((d / name).read_text()), t, cpu


def _mean_se(x):
    x = np.asarray(x, float)
    if len(x) == 0:
        return float("nan"), float("nan")
    return float(x.mean()), float(x.std(ddof=1) / np.sqrt(len(x))) if len(x) > 1 else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, default=10, help="views per sensor")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--sensors", nargs="+", default=list(gen.SENSORS), choices=list(gen.SENSORS))
    ap.add_argument("--footprint", type=float, default=0.015, help="footprint radius of the true normal [m]")
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--cache", type=Path, default=None, help="keep views here; reuse views already there")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--oracle", action="store_true",
                    help="also run pose with the TRUE rock labels (--labels truth_labels.ply): planner alone")
    ap.add_argument("--rocksight", default=str(ROOT / ".venv" / "bin" / "rocksight"))
    a = ap.parse_args(argv)

    from _machine import describe_machine

    print(describe_machine())
    rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                         text=True).stdout.strip()
    where = subprocess.run([str(Path(a.rocksight).with_name("python")), "-c",
                            "import rocksight; print(rocksight.__file__)"], capture_output=True,
                           text=True, env=os.environ).stdout.strip()
    if not where.startswith(str(ROOT / "src")):
        rev += f" (rocksight imported from {Path(where).parent.parent}, e.g. a `git archive` export)"
    elif subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--", "src"], capture_output=True,
                        text=True).stdout.strip():
        rev += " (src modified)"
    print(f"rocksight module: {where}; checkout HEAD {rev}")
    print(f"closerange_holdout2 v{gen.VERSION}: {a.views} views per sensor from seed {a.first_seed}; "
          f"normal truth over a {100 * a.footprint:.1f} cm footprint")
    tmp = None
    cache = a.cache
    if cache is None:
        tmp = tempfile.TemporaryDirectory(prefix="closerange2_")
        cache = Path(tmp.name)
    head = (f"{'sensor':<7}{'seed':>5} {'shape':<14}{'size':>5}{'dist':>6}{'tilt':>6}{'points':>8}{'rock%':>6} | "
            f"{'status':<12}{'lands on':<12}{'pos cm':>7}{'nrm deg':>8}{'plane':>6}{'gen':>6}{'pose':>6}")
    print(head)
    print("-" * len(head))
    rows = []
    t_all = time.perf_counter()
    for sensor in a.sensors:
        for i in range(a.views):
            seed = a.first_seed + i
            d = cache / f"{sensor}_{seed:03d}"
            tg = time.perf_counter()
            cg = time.process_time()
            view = None
            if (d / "scene.npz").exists() and (d / "view.json").exists():
                view = gen.load(d)
                if view.info.get("version") != gen.VERSION:
                    view = None
            if view is None:
                view = gen.generate(sensor, seed)
                gen.save(view, d)
            tg = time.perf_counter() - tg
            cg = time.process_time() - cg
            if a.oracle and not (d / "truth_labels.ply").exists():
                gen.save(view, d)
            pose, t, cpu = run_pose(a, d, "pose.json")
            s = score(view, pose, a.footprint)
            if a.oracle:
                po, _, _ = run_pose(a, d, "pose_true_labels.json", ["--labels", str(d / "truth_labels.ply")])
                so = score(view, po, a.footprint)
                s.update({f"oracle_{k}": v for k, v in so.items()})
            info = view.info
            rows.append(dict(sensor=sensor, seed=seed, shape=info["shape"], size=info["size"],
                             lithology=info["lithology"], distance=info["distance"], tilt_deg=info["tilt_deg"],
                             points=len(view.xyz), rock_share=info["rock_share_of_points"],
                             second_rock=info["second_rock"] is not None, gen_s=tg, gen_cpu_s=cg, pose_wall_s=t,
                             pose_cpu_s=cpu,
                             **s))
            print(f"{sensor:<7}{seed:>5} {info['shape']:<14}{info['size']:>5.2f}{info['distance']:>6.2f}"
                  f"{info['tilt_deg']:>6.1f}{len(view.xyz):>8}{100 * info['rock_share_of_points']:>6.1f} | "
                  f"{s['status']!s:<12}{s['lands_on']!s:<12}{s['pos_cm']:>7.3f}{s['normal_deg']:>8.2f}"
                  f"{s['normal_plane_deg']:>6.2f}"
                  f"{cg:>6.1f}{cpu:>6.1f}"
                  + (f"  | true labels: {s['oracle_status']} on {s['oracle_lands_on']} {s['oracle_pos_cm']:.3f} cm "
                     f"{s['oracle_normal_deg']:.2f} deg" if a.oracle else ""), flush=True)
    wall = time.perf_counter() - t_all
    print()
    print("per sensor: hit = status ok and on the target rock; position and normal errors over hits, "
          "mean +- standard error (max)")
    summary = {}
    for sensor in a.sensors:
        g = [r for r in rows if r["sensor"] == sensor]
        hits = [r for r in g if r["hit"]]
        p = len(hits) / len(g)
        pos_m, pos_se = _mean_se([r["pos_cm"] for r in hits])
        nrm_m, nrm_se = _mean_se([r["normal_deg"] for r in hits])
        npl_m, npl_se = _mean_se([r["normal_plane_deg"] for r in hits])
        on_rock = [r for r in g if r["lands_on"] == "rock"]
        summary[sensor] = dict(views=len(g), hits=len(hits), hit_rate=p,
                               hit_rate_se=float(np.sqrt(p * (1 - p) / len(g))),
                               on_target_any_status=len(on_rock),
                               pos_cm_mean=pos_m, pos_cm_se=pos_se,
                               pos_cm_max=max((r["pos_cm"] for r in hits), default=None),
                               normal_deg_mean=nrm_m, normal_deg_se=nrm_se,
                               normal_deg_max=max((r["normal_deg"] for r in hits), default=None),
                               normal_plane_deg_mean=npl_m, normal_plane_deg_se=npl_se,
                               normal_within_1deg=sum(r["normal_deg"] <= 1.0 for r in hits),
                               pos_within_0p5cm=sum(r["pos_cm"] <= 0.5 for r in hits),
                               statuses=dict(Counter(r["status"] for r in g)),
                               lands_on=dict(Counter(str(r["lands_on"]) for r in g)))
        sm = summary[sensor]
        line = f"  {sensor:<7} hit {len(hits):>2}/{len(g):<2} ({100 * p:.0f} +- {100 * sm['hit_rate_se']:.0f} %)"
        if hits:
            line += (f"  pos {pos_m:.3f} +- {pos_se:.3f} cm (max {sm['pos_cm_max']:.3f}, "
                     f"{sm['pos_within_0p5cm']} <= 0.5)"
                     f"  normal {nrm_m:.2f} +- {nrm_se:.2f} deg (max {sm['normal_deg_max']:.2f}, "
                     f"{sm['normal_within_1deg']} <= 1.0; against the footprint's plane {npl_m:.2f} +- {npl_se:.2f})")
        print(line)
        print(f"          statuses {sm['statuses']}  chosen point lands on {sm['lands_on']}")
    if a.oracle:
        print("with the TRUE rock labels (`pose --labels truth_labels.ply`: segmentation taken out):")
        for sensor in a.sensors:
            g = [r for r in rows if r["sensor"] == sensor]
            hits = [r for r in g if r["oracle_hit"]]
            pm, ps = _mean_se([r["oracle_pos_cm"] for r in hits])
            nm, ns = _mean_se([r["oracle_normal_deg"] for r in hits])
            summary[sensor]["true_labels"] = dict(hits=len(hits), pos_cm_mean=pm, pos_cm_se=ps, normal_deg_mean=nm,
                                                  normal_deg_se=ns,
                                                  statuses=dict(Counter(r["oracle_status"] for r in g)))
            print(f"  {sensor:<7} hit {len(hits):>2}/{len(g):<2}  pos {pm:.3f} +- {ps:.3f} cm  "
                  f"normal {nm:.2f} +- {ns:.2f} deg"
                  f"  statuses {summary[sensor]['true_labels']['statuses']}")
    print("views without a hit (status, where the chosen point lands, message, candidate rejection reasons):")
    for r in rows:
        if not r["hit"]:
            print(f"  {r['sensor']:<7} seed {r['seed']:>3} {r['shape']:<14} {r['status']} on {r['lands_on']}: "
                  f"{r['message']} {r['reasons']}")
    allh = [r for r in rows if r["hit"]]
    print(f"overall: hit {len(allh)} of {len(rows)}; pos {_mean_se([r['pos_cm'] for r in allh])[0]:.3f} cm; "
          f"normal {_mean_se([r['normal_deg'] for r in allh])[0]:.2f} deg")
    print(f"time: {wall:.0f} s wall; generation median {np.median([r['gen_s'] for r in rows]):.1f} s wall, "
          f"{np.median([r['gen_cpu_s'] for r in rows]):.1f} s CPU per view (in process; a cached view is a load); "
          f"`rocksight pose` median {np.median([r['pose_wall_s'] for r in rows]):.1f} s wall, "
          f"{np.median([r['pose_cpu_s'] for r in rows]):.1f} s CPU per process")
    if a.json:
        out = dict(machine=describe_machine(), rocksight=rev, footprint=a.footprint, version=gen.VERSION,
                   rows=rows, per_sensor=summary)
        tj = a.json.with_name(a.json.name + ".tmp")
        tj.write_text(json.dumps(out, indent=1, default=str))
        os.replace(tj, a.json)
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
