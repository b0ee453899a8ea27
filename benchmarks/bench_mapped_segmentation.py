"""Segmentation on the mapped cloud vs the same scene simulated directly (issue 8's target: within 3 points).

    .venv/bin/python benchmarks/bench_mapped_segmentation.py [--preset short] [--seed 0]
        [--mode lvio --mode lio] [--cache /tmp/s4_mapseg] [--radius 2.0] [--figures DIR]

For a sequence preset and seed: simulate the traverse (cached in ``CACHE/PRESET-SEED``),
map it in each mode (map and trajectory cached beside it), crop the map within ``--radius``
of the estimated final body position, label each cropped point by its nearest true mesh face
(after the trajectory's SE(3) alignment), and segment it with the default config and the
world frame's "up". The direct cloud is the scene simulator's LiDAR and camera model on the
same mesh, from the traverse's own LiDAR poses, cropped to the same sphere and subsampled to
the same point count (:mod:`rocksight.evaluation.mapped_segmentation`); "native" is that crop
at the scene simulator's own density (not subsampled). Prints accuracy, rock IoU, precision and
recall for each, the gap, and the crop's distance to the true surface.

Measured at e6e76ee + the working tree of b4b6d9d (2-core Xeon 2.6 GHz, load 10-14: the timings are
not the machine's), default config, 2 m crop; "tail" is the output map's ``tail_ratio`` (0: every
voxel, as before e6e76ee; 0.5: the default). Accuracy % / rock IoU / precision / recall:

    sequence    mode tail  mapped                     direct, same count          direct, own density
    short-0     lvio 0     92.14 / 0.286 / .31 / .77  86.85 / 0.117 (76k, 0.56 cm) the same
    short-0     lvio 0.5   96.75 / 0.543 / .60 / .86  90.26 / 0.231 / .24 / .83   86.85 / 0.117
    short-0     lio  0.5   97.22 / 0.522 / .68 / .70  89.06 / 0.205 / .21 / .83   87.19 / 0.118
    short-1     lvio 0     92.18 / 0.679 / .78 / .85  90.45 / 0.301 (82k, 0.55 cm) the same
    short-1     lvio 0.5   98.65 / 0.940 / .96 / .98  97.49 / 0.859 / .91 / .94   90.45 / 0.301
    short-1     lio  0.5   97.50 / 0.885 / .98 / .90  97.14 / 0.842 / .89 / .94   86.66 / 0.237
    short-2     lvio 0     86.26 / 0.580 / .91 / .62  89.91 / 0.706 / .76 / .91   85.91 / 0.584 (91k, 0.55 cm)
    short-2     lvio 0.5   92.58 / 0.784 / .99 / .79  94.61 / 0.829 / .89 / .92   85.91 / 0.584
    traverse-0  lvio 0     96.30 / 0.719 / .77 / .92  89.39 / 0.496 (141k)        98.91 / 0.897 (10.6k, 1.38 cm)
    traverse-0  lvio 0.5   96.13 / 0.732 / .75 / .97  96.27 / 0.733 / .75 / .97   98.91 / 0.897 / .96 / .93

(short-2 was not looked at while choosing ``tail_ratio``. Re-run at ab4e415, where the map is
coloured while mapping: short-0 lvio 0.5 96.93 / 0.537, short-1 98.51 / 0.934, short-2 unchanged.) The crop's median distance to the
true surface: 1.06-1.20 cm (p90 2.9-3.0 cm) with every voxel,
0.61-0.80 cm (p90 1.6-1.8 cm) without the tails; the crop keeps 47-50 % of its points. The
mapped crop is within 3 points of the direct one in every row (above it on short: the direct
crop there is 0.55-0.70 cm spacing with 1 cm noise, where the segmenter loses rock; on the
traverse it is within 0.14 points at the same count and 2.78 below the sparser 10.6k-point
direct crop; on short-2 2.03 below at the same count). Map points no camera image saw are grey
(128, 128, 128) in the map (9.2 / 3.1 / 5.7 % of the short-0/1/2 crops); on short-2 they cover part
of a rock, the growth stopped at the grey edge and that part was lost (recall 0.79 against 0.92).

Since 8d5c3aa the lvio map marks them (PLY/PCD property ``colour_seen`` uchar, 0 = no view saw
the voxel) and the segmenter gives them no colour evidence (their pairs pass the colour criterion on
geometry alone; colour statistics use the known points). Same maps (re-mapped at 8d5c3aa), the
attribute dropped ("grey") or kept ("mask"), lvio tail 0.5, accuracy % / IoU / precision / recall:

    sequence  grey                       mask
    short-0   96.93 / 0.537 / .63 / .79  96.71 / 0.527 / .60 / .81
    short-1   98.52 / 0.934 / .96 / .97  98.81 / 0.947 / .97 / .98
    short-2   92.58 / 0.784 / .99 / .79  94.09 / 0.827 / .99 / .84   (direct: 94.61 / 0.829 / .89 / .92)

(``--cache`` folders with the maps re-made: a map cached before 8d5c3aa has no ``colour_seen`` and is
segmented as "grey".) Short-2's gap to the direct crop is now 0.52 points (was 2.03); short-0 loses
0.01 IoU: geometry alone lets the rock growth pass into the unseen soil next to it, as on a
colourless cloud.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from _machine import describe_machine


def cached_map(sequence_dir: Path, mode: str, config, tail_ratio: float):
    """(map cloud, trajectory, mapping record), mapping once per folder, mode and output-map tail ratio."""
    import json

    from rocksight.io import read_cloud
    from rocksight.io.sequences import open_sequence
    from rocksight.io.trajectory import read_tum
    from rocksight.mapping.pipeline import MappingPipeline

    out = sequence_dir / f"map-{mode}-tail{tail_ratio:g}"
    out.mkdir(exist_ok=True)
    paths = {"map_path": out / "map.ply", "trajectory_path": out / "trajectory.tum", "summary_path": out / "map.json"}
    if not all(p.is_file() for p in paths.values()):
        mapper = MappingPipeline(open_sequence(sequence_dir), config, mode=mode, **paths)
        mapper.output.tail_ratio = tail_ratio
        summary = mapper.run()
        if summary["status"] != "ok":
            raise SystemExit(f"mapping {sequence_dir} ({mode}) failed: {summary['message']}")
    summary = json.loads(paths["summary_path"].read_text())
    record = {"frames": summary["frames"], "map_wall_seconds": summary["wall_seconds"],
              "map_points": summary["map"]["points"], "colour": summary["map"]["colour"]}
    return read_cloud(paths["map_path"]), read_tum(paths["trajectory_path"]), record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="short")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--mode", action="append", choices=["lvio", "lio"])
    parser.add_argument("--cache", type=Path, default=Path("/tmp/s4_mapseg"))
    parser.add_argument("--radius", type=float, default=2.0)
    parser.add_argument("--figures", type=Path, default=None, help="write a top-down figure of each crop here")
    parser.add_argument("--tail-ratio", type=float, action="append",
                        help="output map's tail_ratio (OutputMap; 0 keeps every voxel); repeat to compare")
    args = parser.parse_args()
    modes = args.mode or ["lvio", "lio"]

    from rocksight.config import load_config
    from rocksight.evaluation.mapped_segmentation import compare_crops
    from rocksight.simulation.sequence import SimulatedSequence, simulate_sequence

    print(describe_machine())
    config = load_config(None)
    folder = args.cache / f"{args.preset}-{args.seed}"
    if not (folder / "sequence.json").is_file():
        t = time.perf_counter()
        simulate_sequence(args.preset, args.seed, folder)
        print(f"simulated {folder} in {time.perf_counter() - t:.1f} s")
    sequence = SimulatedSequence(args.preset, args.seed)
    import json

    if json.loads((folder / "sequence.json").read_text())["scene"]["n_faces"] != sequence.world.scene.n_faces:
        raise SystemExit(f"{folder} was simulated by another version of the simulator: delete it")
    print(f"{args.preset} seed {args.seed}, crop radius {args.radius:g} m, default config")
    print(f"{'mode tail':9s} {'cloud':7s} {'points':>7s} {'spacing':>8s} {'acc %':>7s} {'IoU':>6s} {'prec':>6s} "
          f"{'recall':>6s} {'seg s':>6s}  notes")
    from rocksight.mapping.pipeline import OutputMap

    runs = [(mode, r) for mode in modes for r in (args.tail_ratio or [OutputMap().tail_ratio])]
    for mode, tail in runs:
        t = time.perf_counter()
        cloud, trajectory, record = cached_map(folder, mode, config, tail)
        t_map = time.perf_counter() - t
        comparison, clouds = compare_crops(sequence, cloud, trajectory, config, mode=f"{mode}, tail {tail:g}",
                                           crop_radius=args.radius, seed=args.seed, mapping=record)
        m = comparison.mapping
        native, _ = compare_crops(sequence, cloud, trajectory, config, mode=mode, crop_radius=args.radius,
                                  seed=args.seed, match_count=False)
        comparison.direct_native = native.direct
        for name in ("mapped", "direct", "direct_native"):
            s = getattr(comparison, name)
            note = (f"ATE {100 * m['ate_rmse']:.2f} cm, crop median {100 * m['crop_median_distance']:.2f} cm / p90 "
                    f"{100 * m['crop_p90_distance']:.2f} cm from the mesh, {'coloured' if s['has_color'] else 'no colour'}"
                    if name == "mapped" else
                    f"gap {comparison.accuracy_gap:+.2f} points (same count)" if name == "direct" else
                    "the scene simulator's own density")
            print(f"{mode + ' ' + format(tail, 'g'):9s} {name.replace('direct_native', 'native'):7s} {s['points']:7d} {100 * s['spacing']:6.2f}cm {100 * s['accuracy']:7.2f} "
                  f"{s['rock_iou']:6.3f} {s['precision']:6.3f} {s['recall']:6.3f} {s['seconds']:6.2f}  {note}")
        print(f"      (map {m['frames']} frames in {m['map_wall_seconds']:.1f} s; loaded/mapped in {t_map:.1f} s)")
        if args.figures is not None:
            from rocksight.report.figures import segmentation_figure

            args.figures.mkdir(parents=True, exist_ok=True)
            for name, (c, truth, result) in clouds.items():
                s = getattr(comparison, name)
                segmentation_figure(args.figures / f"{args.preset}-{args.seed}-{mode}-t{tail:g}-{name}.png", c.xyz, c.rgb,
                                    result.label, truth,
                                    title=f"{name} ({mode}): accuracy {100 * s['accuracy']:.2f} %, "
                                          f"IoU {s['rock_iou']:.3f}")


if __name__ == "__main__":
    main()
