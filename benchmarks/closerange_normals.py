"""Close-range pose accuracy by sensor on our proxy, as a user runs it: hits, normal errors, what the error depends on.

    .venv/bin/python benchmarks/closerange_normals.py [--kinds rgbd stereo lidar lidar_rings] [--grounds plain cluttered]
        [--seeds 0 10] [--ranges default|wide] [--config C.toml] [--json OUT.json]

For each simulated close-range view (``simulation.closerange.simulate_camera_view``, seeded by its seed; TUNABLE:
the same views the project's sessions measured on, seeds 0-19; 20 and above are fresh) the view is written as
``rocksight simulate closerange`` writes it and ``rocksight pose --hand-eye`` runs on it in-process
(``pipeline.PosePipeline``: the segmenter's clusters, not the true ones). Per sensor it prints

- hits: struck points on the true rock (the view ray through the point meets a rock face first);
- the normal error of the hits against the true footprint normal (the area-weighted mean normal of the rock's
  surface within the footprint radius of the struck point), mean and median, and against the same truth over
  0.5 / 0.67 / 1.33 / 2 x that radius: the scale the estimate follows (our rocks carry relief at the
  footprint's scale, so the truth itself changes with the radius);
- how the reported figures cover it: the share of hits whose error is within 2.45 x ``normal_uncertainty_deg``
  (a 2-D Gaussian's 95 %) and within 2.45 x ``normal_se_deg``, and the median error over each.

Nothing is asserted; tests/sampling holds the bounds. Wall time: ~2-3 s per view on the project's 2-core machine.

At bfd4095 (the defaults: 80 views, 132 s): hits 20/20 per sensor; normal error RGB-D 1.21 / stereo 2.73 / rosette
LiDAR 2.08 / rings 9.26 deg; within 2.45 x the uncertainty 100 / 95 / 100 / 100 %, within 2.45 x the standard error
60 / 10 / 45 / 40 %.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import describe_machine  # noqa: E402

from rocksight.config import load_config  # noqa: E402
from rocksight.evaluation.metrics import normal_error_deg  # noqa: E402
from rocksight.pipeline import PosePipeline  # noqa: E402
from rocksight.simulation.closerange import simulate_camera_view, write_camera_view  # noqa: E402

SCALES = (0.5, 2.0 / 3.0, 1.0, 4.0 / 3.0, 2.0)  # x the footprint radius


def _one(kind: str, ground: str, seed: int, ranges: str, config: Path | None, radius: float, folder: Path) -> dict:
    view = simulate_camera_view(np.random.default_rng(seed), kind=kind, ground=ground, ranges=ranges)
    out = folder / f"{kind}_{ground}_{seed}"
    write_camera_view(view, out)
    pipe = PosePipeline(cloud_path=out / "cloud.ply", output_path=out / "pose.json", config_path=config,
                        hand_eye_path=out / "T_base_cam.txt")
    with contextlib.redirect_stdout(io.StringIO()):
        rec = pipe.run()
    row = dict(kind=kind, ground=ground, seed=seed, status=rec["status"], hit=False)
    if rec.get("point_cam") is None:
        return row
    point, normal = np.asarray(rec["point_cam"], float), np.asarray(rec["normal_cam"], float)
    _, on_rock = view.truth_along_ray(point)
    errors = [normal_error_deg(normal, view.truth_normal(point, s * radius)) for s in SCALES]
    row.update(hit=bool(on_rock), errors=errors, se=rec.get("normal_se_deg"),
               uncertainty=rec.get("normal_uncertainty_deg"))
    return row


def _summary(rows: list[dict]) -> str:
    hits = [r for r in rows if r["hit"]]
    line = f"hits {len(hits)}/{len(rows)}"
    if not hits:
        return line
    e = np.array([r["errors"] for r in hits])
    main = e[:, SCALES.index(1.0)]
    line += f"  normal {main.mean():.2f} mean / {np.median(main):.2f} median deg"
    line += "  vs truth at " + " / ".join(f"{s:.2g}" for s in SCALES) + " R: " + " / ".join(
        f"{v:.2f}" for v in e.mean(axis=0))
    for name in ("uncertainty", "se"):
        v = np.array([r[name] if r[name] is not None else np.nan for r in hits], float)
        ok = np.isfinite(v)
        if ok.any():
            line += (f"  | within 2.45 x {name} {np.mean(main[ok] <= 2.45 * v[ok]):.0%},"
                     f" median err / {name} {np.median(main[ok] / v[ok]):.2f}")
    return line


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kinds", nargs="+", default=["rgbd", "stereo", "lidar", "lidar_rings"])
    ap.add_argument("--grounds", nargs="+", default=["plain", "cluttered"])
    ap.add_argument("--seeds", nargs=2, type=int, default=[0, 10], metavar=("FIRST", "END"))
    ap.add_argument("--ranges", default="default", choices=["default", "wide"])
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    print(describe_machine())
    print(f"views: {args.kinds} x {args.grounds} x seeds {args.seeds[0]}-{args.seeds[1] - 1}, ranges {args.ranges}; "
          f"config {args.config or 'default'}")
    radius = load_config(args.config).sampling.footprint_radius  # the truth's footprint: the sampler's own
    rows, t0 = [], time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for kind in args.kinds:
            mine = [_one(kind, g, s, args.ranges, args.config, radius, Path(tmp)) for g in args.grounds
                    for s in range(*args.seeds)]
            rows += mine
            print(f"{kind:12s} {_summary(mine)}", flush=True)
    print(f"{len(rows)} views in {time.perf_counter() - t0:.0f} s wall")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
