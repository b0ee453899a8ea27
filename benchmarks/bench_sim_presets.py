"""Issue 9's wider simulator presets: sizes, rock shares, generation times, and how
today's segmenter and pose planner score on them, run as a user would (the CLI).

Field presets (blocks, slabs, low_sensor, outcrop, scree, forest): `rocksight simulate scene`
(timed in-process), `rocksight segment`, `rocksight evaluate segmentation`.
Close-range camera-frame views (closerange_rgbd|stereo|lidar|lidar_rings): `rocksight pose
CLOUD --hand-eye T_base_cam.txt`; a hit is a chosen point whose view ray meets
the true rock; errors as in table 2 (along the ray; normal averaged over the
sampler's footprint). ``--grounds plain cluttered`` and ``--ranges default wide``
(``simulate_camera_view``'s options) widen the views; ``--config`` is passed to
every command; ``--no-segment-score`` skips the per-view segmentation score (pose only, 3x faster).

    .venv/bin/python benchmarks/bench_sim_presets.py                 # 2 seeds per field preset, 4 views per sensor
    .venv/bin/python benchmarks/bench_sim_presets.py --seeds 4 --views 8 --markdown
    .venv/bin/python benchmarks/bench_sim_presets.py --seeds 0 --views 20 --sensors rgbd stereo lidar lidar_rings \
        --grounds plain cluttered --ranges default wide --no-segment-score --markdown
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import describe_machine  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CLI = str(ROOT / ".venv" / "bin" / "rocksight")
FIELD = ("blocks", "slabs", "low_sensor", "outcrop", "scree", "forest")
SENSORS = ("rgbd", "stereo", "lidar")
ALL_SENSORS = ("rgbd", "stereo", "lidar", "lidar_rings")
CONFIG: list[str] = []  # ["--config", PATH] when given


def _run(*args: str) -> float:
    t = time.perf_counter()
    config = CONFIG if args[0] in ("pose", "segment") else []  # `evaluate` takes no config
    subprocess.run([CLI, *args, *config], check=True, capture_output=True, text=True)
    return time.perf_counter() - t


def field_rows(seeds: int, work: Path) -> list[dict]:
    from rocksight.simulation import simulate_scene, write_scene

    rows = []
    for preset in FIELD:
        for seed in range(seeds):
            t = time.perf_counter()
            scene = simulate_scene(preset, seed)
            gen = time.perf_counter() - t
            d = work / f"{preset}_{seed}"
            write_scene(scene, d)
            seg = _run("segment", str(d / "cloud.ply"), "-o", str(d / "seg.ply"))
            _run("evaluate", "segmentation", str(d / "seg.ply"), "--truth", str(d / "truth.npz"),
                 "--json", str(d / "score.json"))
            score = json.loads((d / "score.json").read_text())
            rows.append({"preset": preset, "seed": seed, "points": len(scene), "rock_share": scene.meta["rock_share"],
                         "gen_s": gen, "segment_s": seg, **{k: score.get(k) for k in
                                                            ("accuracy", "precision", "recall")}, "iou": score.get("rock_iou")})
            print(json.dumps(rows[-1]), flush=True)
    return rows


def view_rows(views: int, work: Path, sensors=SENSORS, grounds=("plain",), ranges=("default",),
              segment_score: bool = True) -> list[dict]:
    from rocksight.config import RocksightConfig
    from rocksight.evaluation.metrics import normal_error_deg, position_error
    from rocksight.simulation.closerange import simulate_camera_view, write_camera_view

    radius = RocksightConfig().sampling.footprint_radius
    rows = []
    cases = [(k, g, r, s) for k in sensors for g in grounds for r in ranges for s in range(views)]
    for kind, ground, rng_name, seed in cases:
        t = time.perf_counter()
        view = simulate_camera_view(np.random.default_rng(seed), kind=kind, ground=ground, ranges=rng_name)
        gen = time.perf_counter() - t
        d = work / f"view_{kind}_{ground}_{rng_name}_{seed}"
        write_camera_view(view, d)
        pose_s = _run("pose", str(d / "cloud.ply"), "--hand-eye", str(d / "T_base_cam.txt"),
                      "-o", str(d / "pose.json"))
        score = {}
        if segment_score:
            _run("segment", str(d / "cloud.ply"), "-o", str(d / "seg.ply"))
            _run("evaluate", "segmentation", str(d / "seg.ply"), "--truth", str(d / "truth.npz"),
                 "--json", str(d / "score.json"))
            score = json.loads((d / "score.json").read_text())
        pose = json.loads((d / "pose.json").read_text())
        row = {"sensor": kind, "ground": ground, "ranges": rng_name, "seed": seed, "shape": view.info["shape"],
               "size": view.info["rock_size_m"],
               "tilt": view.info["tilt_deg"], "points": len(view.cloud), "rock_points": view.info["n_rock_points"],
               "gen_s": gen, "pose_s": pose_s, "status": pose["status"], "hit": False,
               "pos_err_cm": float("nan"), "normal_err_deg": float("nan"),
               "iou": score.get("rock_iou", float("nan")), "accuracy": score.get("accuracy", float("nan"))}
        if pose.get("point_cam") is not None:
            truth, on_rock = view.truth_along_ray(np.asarray(pose["point_cam"]))
            if on_rock and np.all(np.isfinite(truth)):
                row["hit"] = True
                row["pos_err_cm"] = 100 * position_error(np.asarray(pose["point_cam"]), truth)
                row["normal_err_deg"] = normal_error_deg(np.asarray(pose["normal_cam"]),
                                                         view.truth_normal(truth, radius))
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def markdown(field: list[dict], views: list[dict]) -> str:
    out = ["| preset | scenes | points | rock share | gen s | segment s | accuracy | rock IoU | precision | recall |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for p in FIELD:
        r = [x for x in field if x["preset"] == p]
        if not r:
            continue
        m = {k: np.mean([x[k] for x in r]) for k in ("points", "rock_share", "gen_s", "segment_s", "accuracy", "iou",
                                                       "precision", "recall")}
        worst = min(x["iou"] for x in r)
        out.append(f"| {p} | {len(r)} | {m['points']:.0f} | {100 * m['rock_share']:.1f} % | {m['gen_s']:.1f} | "
                   f"{m['segment_s']:.1f} | {100 * m['accuracy']:.1f} % | {m['iou']:.3f} (worst {worst:.3f}) | "
                   f"{m['precision']:.3f} | {m['recall']:.3f} |")
    out += ["", "| sensor | ground | ranges | views | points (rock) | gen s | pose s | hit rate | no rock | "
                "pos. error cm | normal error deg | view IoU |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    groups = dict.fromkeys((x["sensor"], x["ground"], x["ranges"]) for x in views)
    for k, g, rn in groups:
        r = [x for x in views if (x["sensor"], x["ground"], x["ranges"]) == (k, g, rn)]
        hits = [x for x in r if x["hit"]]
        pe = np.mean([x["pos_err_cm"] for x in hits]) if hits else float("nan")
        ne = np.mean([x["normal_err_deg"] for x in hits]) if hits else float("nan")
        no_rock = sum(x["status"] == "no_rock" for x in r)
        out.append(f"| {k} | {g} | {rn} | {len(r)} | {np.mean([x['points'] for x in r]):.0f} "
                   f"({np.mean([x['rock_points'] for x in r]):.0f}) | {np.mean([x['gen_s'] for x in r]):.1f} | "
                   f"{np.mean([x['pose_s'] for x in r]):.1f} | {len(hits)}/{len(r)} | {no_rock} | {pe:.3f} | {ne:.2f} | "
                   f"{np.mean([x['iou'] for x in r]):.3f} |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2, help="seeds per field preset")
    ap.add_argument("--views", type=int, default=4, help="close-range views per sensor")
    ap.add_argument("--sensors", nargs="+", choices=ALL_SENSORS, default=list(SENSORS), help="close-range sensors")
    ap.add_argument("--grounds", nargs="+", choices=("plain", "cluttered"), default=["plain"])
    ap.add_argument("--ranges", nargs="+", choices=("default", "wide"), default=["default"])
    ap.add_argument("--config", type=Path, help="TOML passed to every rocksight command")
    ap.add_argument("--no-segment-score", action="store_true", help="views: pose only, no segmentation score")
    ap.add_argument("--markdown", action="store_true", help="print the tables as markdown at the end")
    args = ap.parse_args()
    if args.config is not None:
        CONFIG[:] = ["--config", str(args.config.resolve())]
    print(describe_machine(), flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        field = field_rows(args.seeds, Path(tmp)) if args.seeds else []
        views = view_rows(args.views, Path(tmp), args.sensors, args.grounds, args.ranges,
                          not args.no_segment_score) if args.views else []
    print(markdown(field, views))


if __name__ == "__main__":
    main()
