"""LiDAR-inertial vs LiDAR-visual-inertial odometry on simulated sequences: ATE/RPE, exposure, colour error, timings.

    .venv/bin/rocksight simulate sequence --preset short -o /tmp/short [--seed 1]
    .venv/bin/python benchmarks/bench_lvio.py /tmp/short [--colour-every 3] [--no-colour]
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_lvio.py /tmp/traverse0 --pipeline [--compare-global]

``--pipeline`` is the real-time figure: what ``rocksight map --mode lvio`` runs
(MappingPipeline: odometry, output map, colouring while mapping, the final
cloud), once with every stage timed by process CPU time and once by wall time,
ms per scan per stage, the real-time factor both ways and the load average
(the machine is shared: wall time there is other people's load), then KISS-ICP
(defaults, LiDAR only) on the same scans, its ms per scan beside, and the colour
error of the mapped cloud (the same measure as below; a point's truth is the
surface a ray along its sensor-facing normal hits). ``--compare-global`` also
colours the same map at the end from the same keyframes (the KeyframeColourer
that the incremental VoxelColourer replaced) for the before/after.

For each mode (LIO = LiDAR+IMU, LVIO = LiDAR+IMU+camera) prints ATE (SE(3)-aligned)
and RPE (1 s) against groundtruth.tum and the mean/max per-stage wall times per
frame (the real-time budget is 100 ms per 10 Hz frame with its image). For LVIO it
prints how the estimated inverse exposure tau follows the truth (exposure.csv:
tau_k * e_k should be constant, up to the clouds' dimming of the sun, which tau
absorbs).

Colour: the map (every frame's map-resolution points at the final pose, 3 cm voxel
grid) is coloured by a second pass over the images (``colour_map``, every
``--colour-every``-th image) three ways: LVIO poses with the estimated exposure
(rocksight), LVIO poses ignoring exposure (naive), LIO poses ignoring exposure (no
camera in the loop). The truth of a point is the simulator's radiance of the surface
the LiDAR ray hit there (albedo x sun/shadow/sky shading x texture, from the
scene's shader at the first image's time) as the first image would have recorded
it (x its exposure, sensitivity, white balance). Errors are per-channel relative
|c - c_true| / c_true (median, 90th percentile) in linear intensity, raw and after
the best per-channel gain (which forgives a global brightness offset), and the
mean absolute difference of the 8-bit colours.

Measured at 004482e (2-core Xeon 2.6 GHz shared with other jobs, load average 3-5):

    preset (seed)   ATE LIO  ATE LVIO   colour after gain: median / p90 / 8-bit MAE
                                        rocksight        naive            LIO poses, naive
    short (0)       0.40 cm  0.19 cm    8.5/37.3 %/7.1   9.8/39.6 %/7.6   10.0/43.9 %/7.9
    short (1)       0.60 cm  0.12 cm    8.6/35.4 %/6.4   8.7/35.4 %/6.4    9.1/40.2 %/6.9
    traverse (0)    2.20 cm  1.04 cm   11.2/39.8 %/7.4  15.5/51.3 %/9.4   16.6/56.8 %/10.2
    traverse (1)    2.30 cm  1.25 cm    9.8/28.0 %/6.6  11.9/34.1 %/7.8   12.6/38.0 %/8.5
    flat (0)        6.68 cm  0.17 cm    (not coloured)

Frame wall time on traverse (0), load 3.0: LIO 52 ms, LVIO 71 ms (photometric 30 ms,
visual map 4 ms); on traverse (1), heavier load, 51 and 102 ms.

``--pipeline`` on traverse (0), measured at dc02ea3 (2-core Xeon 2.6 GHz, load average 2.4-3.9
from other jobs), ms per scan, each stage timed by process CPU time / by wall time (two runs):

    stage        CPU   wall        stage        CPU   wall
    read         3.1    3.3        map         24.8   22.9
    map output  32.1   30.1        photometric 26.5   24.8
    colour      18.5   17.9        visual_map   4.5    4.2
    propagate    2.7    2.4        deskew      11.4   10.2
    downsample   3.7    3.6        update       5.1    4.8
    total: wall 75.7 s = 126 ms per scan (real-time factor 0.79), process CPU 125 ms per scan
    ("map output" includes the end of the run: the final cloud's tail filter and normals; before the
    colouring while mapping the same command took 202 s, 130 s of it colouring at the end)
    ATE 1.04 cm. Colour after gain, median / p90 / 8-bit MAE, share of map points coloured
    (``--compare-global`` at 65e59d2, load 11-14):
    while mapping (VoxelColourer)   11.2 % / 37.6 % / 7.2, 88 %   (in the colour stage above)
    at the end (KeyframeColourer)   11.2 % / 37.8 % / 7.2, 89 %   +29.4 s CPU = +49 ms per scan
    KISS-ICP (defaults): 7.9 ms per scan wall in register_frame, 12.8 ms process CPU (its threads);
    ATE 4.93 m.

After the speed pass (issue 8: np.take row gathers, IMU deskew on all points at once, packed output-map
tables, sorted-index merge in the voxel map, lighter pyramid and colour sampling), ``--clocks cpu``,
traverse (0), the committed trees at d9b62ef and at 0cdd477 run back to back (same machine, load
average 2.1-2.6), CPU ms per scan:

    stage        d9b62ef  0cdd477        stage        d9b62ef  0cdd477
    read             2.7      2.6        map            21.3     17.2
    map output      29.2     23.9        photometric    22.4     19.3
    colour          16.9     16.1        visual_map      3.9      3.9
    propagate        2.3      2.2        deskew          9.3      5.5
    downsample       3.4      3.3        update          4.4      4.3
    total CPU       117.5    100.1 ms per scan (real-time factor on CPU time 0.85 -> 1.00);
    wall            126.9    100.2 ms per scan (real-time factor 0.79 -> 1.00)
    ATE 1.04 cm both; map 713975 -> 713974 points; colour after gain 11.2 % / 37.6 % / 7.2, 88 % both
    (the map and trajectory of the first 100 scans match bit for bit except the deskew's float
    rounding: trajectory within 1.2e-9 m, 0.3 % of the map's normals and 0.04 % of its colours moved).
    A second pair, d9b62ef against 540380e (two more lookup changes), load 0.8-0.9 but a slower machine
    spell (the same base tree 7 % slower): 125.5 -> 111.1 ms CPU per scan, real-time factor 0.79 -> 0.90
    (map output 30.7 -> 26.6, map 22.8 -> 19.2, photometric 24.3 -> 21.2, deskew 9.9 -> 6.0, colour
    17.9 -> 17.7). So about -11 to -15 % CPU; under 100 ms per scan only on a fast spell of this machine.

Session 5 speed pass (issue 8), the committed trees a8459aa (before) and 3755000 (after), whole
pipeline on traverse (0), 600 scans, stages by process CPU time, two interleaved pairs (load average
3.7-7: five engineers on 2 cores; a same-tree run moves 96 -> 87 ms between spells), ms per scan:

    stage          before (2 runs)   after (2 runs)
    map output      23.1  21.0        15.9  16.1    remove_far only when a voxel can be beyond the
                                                    radius (a reach bound), per-point columns before one
                                                    gather, final cloud's block sums by integer key shifts
    photometric     18.4  16.3        15.3  14.3    channel-first pyramid (value, gradients), reference
                                                    warps per component, Huber weights in one pass
    map             16.9  15.0        14.9  13.8    plane covariances from per-point scalars (rank-2
                                                    Jacobian), run-length voxel lookups, no pool pass
                                                    when nothing split, remove_far on the reach bound
    colour          14.9  13.9        12.7  12.4    only the live voxels in the camera's cone projected,
                                                    channel-first colour samples, row gathers by take
    deskew, update, downsample, read, propagate, visual_map: unchanged (21.0 / 18.9 before, 20.5 / 19.6 after)
    total CPU       96.0  86.7        80.7  77.6    ms per scan: real-time factor on CPU 1.04 / 1.15
                                                    -> 1.24 / 1.29
    ATE 1.039 cm both; map 713974 -> 713975 points (the covariances' rounding: trajectory within 1.3e-8 m).
    With --pipeline at 3755000's parent (df2fbe4, one run, load 6.6): ATE 1.04 cm; colour after gain
    median 11.2 % / p90 37.6 % / MAE 7.2, 88 % coloured (as before); the map against the true surface
    median 0.65 cm, p90 1.61 cm, 95.5 % within 2 cm (as before); KISS-ICP 7.9 ms process CPU per scan
    (ATE 4.93 m). Wall time on this load is other people's: 325-381 ms per scan for both trees.
The issue's margin target of 75 ms per scan CPU is not reached (77.6-80.7); what is left is spread
over the voxel map's refits and pool passes, the output map's insert (sort, reduceat, merges:
~9 ms), the colourer's keyframe merge and settle, and the photometric samples, each a few ms.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _machine import apply_overrides, describe_machine


def run(seq, odo, with_camera: bool):
    from rocksight.io.sequences.base import CameraImage, ImuSample, LidarScan
    from rocksight.mapping.odometry import voxel_downsample

    pending, image, results, walls, chunks, origins = [], None, [], [], [], []
    for m in seq:
        if isinstance(m, ImuSample):
            pending.append(m)
        elif isinstance(m, CameraImage):
            image = m
        elif isinstance(m, LidarScan):
            t, c = time.perf_counter(), time.process_time()
            r = odo.register_frame(m, pending, image) if with_camera else odo.register_frame(m, pending)
            walls.append((time.perf_counter() - t, time.process_time() - c))
            results.append(r)
            pending, image = [], None
            if r.status in ("tracking", "initialised"):
                pts = _last_world(odo)
                chunks.append(pts)
                origins.append(np.broadcast_to(odo.state.p, pts.shape))
    pts, org = np.concatenate(chunks), np.concatenate(origins)
    keep = voxel_downsample(pts, 0.03)
    return results, np.array(walls), pts[keep], org[keep]


def _last_world(odo):
    xyz = getattr(odo, "_inserted", None)
    if xyz is None:
        raise RuntimeError("odometry keeps no inserted points")
    R_il, t_il = odo.T_imu_lidar[:3, :3], odo.T_imu_lidar[:3, 3]
    return (xyz @ R_il.T + t_il) @ odo.state.R.T + odo.state.p


class _KeepInserted:
    """Mixin for LIOdometry: keep the last inserted (map-resolution, LiDAR-frame) points."""

    def _insert(self, xyz_lidar):
        self._inserted = xyz_lidar
        super()._insert(xyz_lidar)


def trajectory_scores(seq, results):
    from rocksight.evaluation.trajectory import (
        absolute_trajectory_error,
        relative_pose_error,
    )
    from rocksight.io.sequences.base import Trajectory

    ok = [r for r in results if r.status != "initialising"]
    est = Trajectory(np.array([r.stamp for r in ok]), np.array([r.T_world_body for r in ok]))
    ate = absolute_trajectory_error(est, seq.groundtruth, alignment="se3", max_diff=0.02)
    rpe = relative_pose_error(est, seq.groundtruth, delta=1.0, unit="s", max_diff=0.02)
    return est, ate, rpe


def stage_table(results, walls):
    tracked = [r for r in results if r.status in ("tracking", "imu-only")]
    stages = []
    for r in tracked:
        stages += [s for s in r.timings if s not in stages]
    rows = []
    for s in stages:
        v = np.array([r.timings.get(s, 0.0) for r in tracked]) * 1e3
        rows.append(f"    {s:<12}{v.mean():>8.1f}{v.max():>8.1f}")
    sel = [i for i, r in enumerate(results) if r.status in ("tracking", "imu-only")]
    w, cpu = walls[sel, 0] * 1e3, walls[sel, 1] * 1e3
    rows.append(f"    {'frame total':<12}{w.mean():>8.1f}{w.max():>8.1f}   (real-time factor {100.0 / w.mean():.2f})")
    rows.append(f"    {'frame CPU':<12}{cpu.mean():>8.1f}{cpu.max():>8.1f}   (process CPU time, all threads: with "
                f"OMP_NUM_THREADS=1 what the frame costs without other load; real-time factor {100.0 / cpu.mean():.2f}; load average {os.getloadavg()[0]:.1f})")
    return "\n".join([f"    {'stage':<12}{'mean ms':>8}{'max ms':>8}"] + rows)


def true_colours(folder: Path, points_gt, origins_gt, t0):
    """(N, 3) linear colour as the first image records the surface the ray origin -> point hits; NaN if missed."""
    from rocksight.simulation.sequence import SimulatedSequence
    from rocksight.simulation.sequence_spec import SequenceSpec

    meta = json.loads((folder / "sequence.json").read_text())
    sim = SimulatedSequence(SequenceSpec.from_dict(meta["spec"]), seed=int(meta["seed"]))
    shader = sim.shader()
    ex = np.loadtxt(folder / "exposure.csv")
    e0 = float(ex[0, 1])
    d = points_gt - origins_gt
    dist = np.linalg.norm(d, axis=1)
    d /= dist[:, None]
    out = np.full((len(points_gt), 3), np.nan)
    step = 200_000
    for a in range(0, len(d), step):
        rad, hits = shader.radiance(np.ascontiguousarray(origins_gt[a:a + step]), np.ascontiguousarray(d[a:a + step]), t0)
        good = hits.hit & (np.abs(hits.distance - dist[a:a + step]) < 0.05)
        lin = rad * e0 * sim.spec.sensitivity * shader.white_balance
        out[a:a + step][good] = lin[good]
    return out


def colour_errors(est, truth):
    ok = np.isfinite(est).all(axis=1) & np.isfinite(truth).all(axis=1) & (truth > 0.01).all(axis=1) \
        & (truth < 0.95).all(axis=1)
    e, t = est[ok], truth[ok]
    rel = np.abs(e - t) / t
    gain = np.exp(np.median(np.log(np.maximum(e, 1e-6) / t), axis=0))
    rel_g = np.abs(e / gain - t) / t
    enc = lambda x: np.clip(x, 0, 1) ** (1 / 2.2) * 255
    mae8 = np.abs(enc(e / gain) - enc(t)).mean()
    return (f"median {np.median(rel) * 100:5.1f} %  p90 {np.percentile(rel, 90) * 100:5.1f} %  | after gain "
            f"{np.round(gain, 3)}: median {np.median(rel_g) * 100:5.1f} %  p90 {np.percentile(rel_g, 90) * 100:5.1f} %"
            f"  8-bit MAE {mae8:.1f}  ({ok.sum()} points)")


class _CpuClock:
    """Stands in for the ``time`` module of the mapping modules: their stage clocks read process CPU time."""

    perf_counter = staticmethod(time.process_time)
    process_time = staticmethod(time.process_time)
    monotonic = staticmethod(time.monotonic)


def _pipeline_run(folder: Path, config, clock: str, max_frames: int, compare_global: bool):
    """One ``rocksight map --mode lvio`` run (MappingPipeline) with its stages timed by ``clock`` (wall or cpu)."""
    import rocksight.mapping.odometry as odometry_module
    import rocksight.mapping.pipeline as pipeline_module
    from rocksight.io.sequences.base import open_sequence
    from rocksight.mapping.pipeline import MappingPipeline

    seq = open_sequence(str(folder))
    colourer = keyframes = None
    if compare_global:                       # the end-of-run colouring it replaces, fed the same keyframes
        from rocksight.mapping.camera_model import PinholeRadTan
        from rocksight.mapping.colouring import KeyframeColourer, VoxelColourer

        c = config.mapping
        cam, T_ic = PinholeRadTan.from_calibration(seq.calibration.camera), np.asarray(seq.calibration.camera.T_imu_cam)
        keyframes = KeyframeColourer(cam, T_ic, gamma=c.camera_gamma)
        colourer = VoxelColourer(cam, T_ic, voxel=c.output_voxel, window=c.colour_window,
                                 min_motion=(c.colour_keyframe_motion, c.colour_keyframe_angle),
                                 radius=c.output_radius, gamma=c.camera_gamma, max_views=c.colour_max_views)
        add_frame = colourer.add_frame

        def both(image, T_world_body=None, **kw):
            keyframes.add_frame(image, T_world_body, **kw)
            return add_frame(image, T_world_body, **kw)

        colourer.add_frame = both
    saved = odometry_module.time, pipeline_module.time
    if clock == "cpu":
        odometry_module.time = pipeline_module.time = _CpuClock
    try:
        pipe = MappingPipeline(seq, config, mode="lvio", max_frames=max_frames, colourer=colourer)
        w, c = time.perf_counter(), time.process_time()
        summary = pipe.run()
        wall, cpu = time.perf_counter() - w, time.process_time() - c
    finally:
        odometry_module.time, pipeline_module.time = saved
    return seq, pipe, summary, wall, cpu, keyframes


def _cloud_colour_errors(folder: Path, cloud, T_gt_est, t0, linear=None):
    """The colour error of a mapped cloud: the truth of a point is the surface hit by a ray cast along its
    (sensor-facing) normal from 0.3 m off, at the first image's time (see true_colours)."""
    R, t = T_gt_est[:3, :3], T_gt_est[:3, 3]
    P = cloud.xyz @ R.T + t
    truth = true_colours(folder, P, P + 0.3 * (cloud.normals @ R.T), t0)
    if linear is None:
        linear = (cloud.rgb.astype(np.float64) / 255.0) ** 2.2
        linear[(cloud.rgb == 128).all(axis=1)] = np.nan                   # unseen
    seen = np.isfinite(linear).all(axis=1)
    return f"{colour_errors(linear, truth)}; {seen.mean() * 100:.0f} % of {len(P)} map points coloured"


def pipeline_benchmark(args) -> None:
    """The real-time figure: ``rocksight map --mode lvio`` (MappingPipeline) on one sequence, per-stage
    CPU and wall ms per scan, colouring included, KISS-ICP beside it."""
    import resource

    from rocksight.config import RocksightConfig
    from rocksight.evaluation.trajectory import absolute_trajectory_error

    folder = Path(args.sequence)
    config = RocksightConfig()
    apply_overrides(config.mapping, args.set)
    print(f"sequence {folder}; config overrides: {args.set or 'none'}; OMP_NUM_THREADS="
          f"{os.environ.get('OMP_NUM_THREADS', 'unset')}")
    runs = {}
    for clock in args.clocks:
        load0 = os.getloadavg()[0]
        seq, pipe, summary, wall, cpu, keyframes = _pipeline_run(folder, config, clock, args.max_frames,
                                                                 args.compare_global and clock == args.clocks[-1])
        runs[clock] = (summary, wall, cpu, 0.5 * (load0 + os.getloadavg()[0]))
    summary = runs[args.clocks[-1]][0]
    frames, sensor = summary["frames"], summary["sensor_seconds"]
    stages = list(summary["stage_ms_per_frame"])
    head = "".join(f"{c + ' ms':>10}" for c in args.clocks)
    print(f"  LVIO (rocksight map --mode lvio): {frames} scans, {sensor:.1f} s of data; ms per scan:")
    print(f"    {'stage':<12}{head}")
    for stage in stages:
        print(f"    {stage:<12}" + "".join(f"{runs[c][0]['stage_ms_per_frame'].get(stage, 0.0):>10.1f}" for c in args.clocks))
    for c in args.clocks:
        s, w, u, ld = runs[c]
        print(f"    run timed by {c}: wall {w:.1f} s = {1e3 * w / s['frames']:.1f} ms/scan (real-time factor "
              f"{s['sensor_seconds'] / w:.2f}), process CPU {u:.1f} s = {1e3 * u / s['frames']:.1f} ms/scan "
              f"(real-time factor on CPU time {s['sensor_seconds'] / u:.2f}); load average {ld:.1f}")
    ate = absolute_trajectory_error(pipe.trajectory, seq.groundtruth, alignment="se3", max_diff=0.02)
    print(f"    ATE {ate.rmse * 100:.2f} cm (max {ate.max * 100:.2f}); map {len(pipe.cloud)} points; "
          f"colourer {len(pipe.colourer)} voxels, {pipe.colourer.nbytes / 1e6:.0f} MB")
    T = np.array(ate.T_ref_est)
    t0 = pipe.odometry.camera_track.stamps[0]
    if (folder / "sequence.json").exists():
        print(f"    colour, incremental (VoxelColourer, in the run): {_cloud_colour_errors(folder, pipe.cloud, T, t0)}")
        if keyframes is not None:
            w, c = time.perf_counter(), time.process_time()
            rgb = keyframes.colours(pipe.cloud.xyz, pipe.cloud.normals)
            dw, dc = time.perf_counter() - w, time.process_time() - c
            from rocksight.cloud import ColoredCloud

            old = ColoredCloud(pipe.cloud.xyz, rgb, pipe.cloud.normals)
            print(f"    colour, at the end (KeyframeColourer, {len(keyframes.views)} keyframes; {dw:.1f} s wall, "
                  f"{dc:.1f} s CPU = {1e3 * dc / frames:.0f} ms/scan more): {_cloud_colour_errors(folder, old, T, t0)}")
    if (folder / "scene.ply").exists():                 # the map against the true surface (rocksight evaluate map)
        from rocksight.evaluation.mapping import map_accuracy, read_scene_mesh

        vertices, faces, _ = read_scene_mesh(folder / "scene.ply")
        acc, _ = map_accuracy(pipe.cloud.xyz, vertices, faces, T_scene_map=T, aligned_by="ate")
        print(f"    map against the true surface: median {acc.median * 100:.2f} cm, p90 {acc.p90 * 100:.2f} cm, "
              f"within 2 cm {acc.within_2cm * 100:.1f} % of {acc.points} points; voxel map {len(pipe.odometry.map)} "
              f"voxels")
    if not args.no_kiss:
        import baselines

        w, c = time.perf_counter(), time.process_time()
        lidar, info = baselines.kiss_icp_odometry(seq)
        dw, dc = time.perf_counter() - w, time.process_time() - c
        est = baselines.body_trajectory(lidar, seq.calibration.lidar.T_imu_lidar)
        k_ate = absolute_trajectory_error(est, seq.groundtruth, alignment="se3", max_diff=0.02)
        n = info["scans"]
        print(f"  KISS-ICP (defaults, deskew on, LiDAR only): {n} scans; register_frame {1e3 * info['seconds'] / n:.1f} "
              f"ms/scan wall; with reading the scans {1e3 * dw / n:.1f} ms wall, {1e3 * dc / n:.1f} ms process CPU "
              f"(all its threads); ATE {k_ate.rmse * 100:.2f} cm; load average {os.getloadavg()[0]:.1f}")
    print(f"process peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("sequence")
    ap.add_argument("--colour-every", type=int, default=3)
    ap.add_argument("--no-colour", action="store_true")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--pipeline", action="store_true",
                    help="time rocksight map --mode lvio (colouring included) with KISS-ICP beside it")
    ap.add_argument("--clocks", nargs="+", default=["cpu", "wall"], choices=["cpu", "wall"],
                    help="--pipeline: one run per clock timing the stages")
    ap.add_argument("--max-frames", type=int, default=0)
    ap.add_argument("--compare-global", action="store_true",
                    help="--pipeline: also colour the same map at the end (the KeyframeColourer it replaced)")
    ap.add_argument("--no-kiss", action="store_true")
    args = ap.parse_args()
    print(describe_machine())
    if args.pipeline:
        pipeline_benchmark(args)
        return
    from rocksight.config import MappingConfig
    from rocksight.io.sequences.base import open_sequence
    from rocksight.mapping.camera_model import PinholeRadTan
    from rocksight.mapping.colouring import colour_map
    from rocksight.mapping.lvio import CameraTrack, LVIOdometry, colour_views
    from rocksight.mapping.odometry import LIOdometry

    folder = Path(args.sequence)
    seq = open_sequence(args.sequence)
    config = MappingConfig()
    apply_overrides(config, args.set)
    print(f"sequence {folder}; config overrides: {args.set or 'none'}")

    class LIO(_KeepInserted, LIOdometry):
        pass

    lio = LIO.from_config(config, seq.calibration)
    res_lio, walls_lio, map_lio, org_lio = run(seq, lio, with_camera=False)
    est_lio, ate, rpe = trajectory_scores(seq, res_lio)
    print(f"LIO : ATE {ate.rmse * 100:.2f} cm (max {ate.max * 100:.2f}), RPE {rpe.trans_rmse * 100:.2f} cm "
          f"{rpe.rot_rmse_deg:.3f} deg")
    print(stage_table(res_lio, walls_lio))
    lvio = LVIOdometry.from_config(config, seq.calibration)
    res_lvio, walls_lvio, map_lvio, org_lvio = run(seq, lvio, with_camera=True)
    _, ate_v, rpe_v = trajectory_scores(seq, res_lvio)
    print(f"LVIO: ATE {ate_v.rmse * 100:.2f} cm (max {ate_v.max * 100:.2f}), RPE {rpe_v.trans_rmse * 100:.2f} cm "
          f"{rpe_v.rot_rmse_deg:.3f} deg")
    print(stage_table(res_lvio, walls_lvio))
    tr = [r for r in res_lvio if r.photometric_iterations]
    print(f"    photometric: {len(tr)} updates; visual points tried {np.mean([r.n_visual for r in tr]):.0f}, "
          f"inliers {np.mean([r.n_inliers for r in tr]):.0f}, iterations {np.mean([r.photometric_iterations for r in tr]):.1f}")
    ex = np.loadtxt(folder / "exposure.csv")
    track = lvio.camera_track
    tt, tau = np.array(track.stamps), np.array(track.inv_exposure)
    e = np.interp(tt, ex[:, 0], ex[:, 1])
    sun = np.interp(tt, ex[:, 0], ex[:, 2])
    x = tau * e / (tau[0] * e[0])
    print(f"    exposure: true e spans {e.min() * 1e3:.2f}-{e.max() * 1e3:.2f} ms, sun x{sun.min():.2f}-{sun.max():.2f}; "
          f"tau*e/(tau0*e0) {x.min():.3f}-{x.max():.3f} (1 = exact exposure; the sun's dimming is absorbed too: "
          f"tau*e*sun {np.std(x * sun) / np.mean(x * sun) * 100:.1f} % spread)")
    if args.no_colour or not (folder / "sequence.json").exists():
        return
    cam = PinholeRadTan.from_calibration(seq.calibration.camera)
    T_ic = np.asarray(seq.calibration.camera.T_imu_cam)
    # LIO-only views: poses interpolated at the image stamps
    images = [m.stamp for m in seq if type(m).__name__ == "CameraImage"]
    images = [t for t in images if est_lio.stamps[0] <= t <= est_lio.stamps[-1]]
    lio_track = CameraTrack(images, list(est_lio.interpolate(np.array(images)) @ T_ic), [1.0] * len(images))
    T_gt_est = np.array(ate_v.T_ref_est)
    T_gt_est_lio = np.array(ate.T_ref_est)
    t0 = tt[0]
    for name, points, origins, trk, expo, T in (
            ("rocksight (LVIO, exposure)", map_lvio, org_lvio, track, True, T_gt_est),
            ("naive (LVIO, no exposure) ", map_lvio, org_lvio, track, False, T_gt_est),
            ("no camera (LIO, no expo.) ", map_lio, org_lio, lio_track, False, T_gt_est_lio)):
        t = time.perf_counter()
        coloured = colour_map(points, None, colour_views(seq, trk, exposure=expo, every=args.colour_every), cam,
                              gamma=config.camera_gamma)
        dt = time.perf_counter() - t
        P = points @ T[:3, :3].T + T[:3, 3]
        O = origins @ T[:3, :3].T + T[:3, 3]
        truth = true_colours(folder, P, O, t0)
        seen = coloured.n_views > 0
        print(f"colour {name}: {colour_errors(coloured.linear, truth)}; {seen.mean() * 100:.0f} % of "
              f"{len(points)} points seen; colouring {dt:.1f} s")
    import resource

    print(f"process peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
