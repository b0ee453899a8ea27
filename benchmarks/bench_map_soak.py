"""Memory soak: ``rocksight map --mode lvio`` over 10 minutes of sensor data; peak RSS and the maps' sizes over time.

    .venv/bin/rocksight simulate sequence --preset traverse --seed 0 -o /tmp/traverse0
    .venv/bin/python benchmarks/bench_map_soak.py /tmp/traverse0 [--minutes 10] [--set output_radius=5]

Ten minutes of data without twenty minutes of simulation: the 60 s traverse is
walked forth and back (:class:`PingPongSequence`). Its path is a loop that does not
close (the robot ends 17 cm and 3 deg from its start, walking at 0.7 m/s), so
replaying it lap after lap would teleport the robot at every seam. Instead the
replay turns round where the robot stands still: it walks forward from the start
to the middle of the traverse's last pause, then the same stretch backward in time
to the middle of the start's still period, then forward again, and so on, stamps
running on. A time-reversed walk is a physically valid one (the same poses,
velocity negated: at a standstill both agree, so the turns are seamless): its
accelerometer readings are the forward ones (acceleration is even in time), its
gyro readings are negated (the gyro bias, which the simulator reports at the
sequence's start and end, is put back with its sign: ``-w_m + 2 b(t)``), every
LiDAR sweep is played from its end to its start (point times mirrored in the
sweep) and the images come in reverse order. The ground truth is mapped the same
way. The messages are cached once in a file (one pickle per message, read back by
offset), so the replay holds one message at a time and the RSS is the mapper's.

Printed every ``--every`` seconds of data: frames, process RSS now and peak,
the voxel map's voxels, the output map's voxels and bytes, the colourer's voxels
and bytes, the visual map's points, and the real-time factor so far (wall and
process CPU). The maps stay bounded by the voxel map's sliding window
(``map_radius``) and the output map's radius (``output_radius``, which the
colourer follows); in this 15 m world everything is revisited, so give smaller
radii (``--set output_radius=5``) to watch the dropping work.

Measured at dc02ea3 on traverse seed 0, ``--minutes 10 --set output_radius=5`` (2-core Xeon
2.6 GHz shared, load average 10 falling to 3 during the run): 5986 scans, all tracked; 600 s of
data in 1399 s wall (real-time factor 0.43 on this load) and 730 s process CPU (122 ms per scan,
0.82 on CPU time); peak RSS 349 MB (RSS 285-340 MB from the first minute on, 119 MB before
mapping); the output map 176k-419k voxels (16-37 MB) and the colourer 166k-418k voxels
(32-41 MB), both rising and falling with the 5 m radius as the robot walks; the visual map
243-1279 points; the voxel map 5.9k voxels at 30 s, 8.1k at 60 s, 10.2k at 300 s, 14.0k at
570 s (its planes keep splitting finer on each revisit; its 50 m window never acts in this 15 m
world). ATE over the 10 minutes 10.7 cm (max 21 cm; 1.04 cm over the first 60 s: drift over
14 laps without loop closure).

The voxel map's cap (``map_max_voxels``: the roots no scan touched for longest go, down to 90 %),
at 3755000 (voxel_map as committed there) and 282884c, ``--minutes 5 --set output_radius=5``, load
average 2.5-7.6; voxel map voxels every 30 s of data:

    uncapped                      5857 8090 8549 8790 9116 9424 9734 9995 10492   ATE 8.85 cm (max 26.7)
    --set map_max_voxels=8000     5857 7234 7944 7786 7255 7501 7250 7872  7456   ATE 6.64 cm (max 12.4)

both 2987 of 2993 scans tracking, peak RSS 371 / 355 MB. The default cap (200k voxels, ~75 MB)
never acts on the traverse (9.4k) or this soak, so their figures are unchanged.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _machine import apply_overrides, describe_machine


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


class PingPongSequence:
    """A sequence walked forth and back between two standstills (see the module docstring).

    Parameters
    ----------
    base : the sequence (a simulated folder's): its messages are cached to ``cache`` once
    turn_a, turn_b : s, the standstill times (IMU clock) the replay turns round at (turn_a < turn_b)
    duration : s of data to give (from the base's first message)
    gyro_bias : callable t -> (3,) the gyro bias at base time t (for the reversed readings)
    """

    def __init__(self, base, turn_a: float, turn_b: float, duration: float, gyro_bias, cache: Path):
        from rocksight.io.sequences.base import (
            CameraImage,
            ImuSample,
            LidarScan,
            Trajectory,
        )

        self._types = (LidarScan, ImuSample, CameraImage)
        self.name = f"{getattr(base, 'name', 'sequence')} forth and back"
        self.calibration = base.calibration
        self.path = getattr(base, "path", None)
        self.turn_a, self.turn_b, self.duration = float(turn_a), float(turn_b), float(duration)
        self.gyro_bias = gyro_bias
        self.cache = Path(cache)
        self.index: list[tuple[float, int, int, bool]] = []  # (first time, byte offset, length, a scan) in base order
        with open(self.cache, "wb") as f:
            for m in base:
                t = m.stamp
                if t > self.turn_b:
                    break
                if isinstance(m, LidarScan) and m.offsets is not None and len(m.offsets):
                    t += float(m.offsets.min())                 # its first point: its end when reversed
                blob = pickle.dumps(m, protocol=pickle.HIGHEST_PROTOCOL)
                self.index.append((t, f.tell(), len(blob), isinstance(m, LidarScan)))
                f.write(blob)
        self.t0 = self.index[0][0]
        gt = base.groundtruth
        self.groundtruth = None if gt is None else self._map_trajectory(gt, Trajectory)

    # ------------------------------------------------------------------ the replay's clock

    def laps(self):
        """(lap, start time of the lap in replay time) until ``duration`` is covered: lap 0 forward from the
        base's start to turn_b, then reversed and forward laps between turn_a and turn_b."""
        period = self.turn_b - self.turn_a
        k, start = 0, self.t0
        while start < self.t0 + self.duration:
            yield k, start
            start = self.turn_b if k == 0 else start + period
            k += 1

    def _to_replay(self, lap: int, lap_start: float, t):
        if lap == 0:
            return t
        if lap % 2:
            return lap_start + (self.turn_b - t)
        return lap_start + (t - self.turn_a)

    def _map_trajectory(self, gt, Trajectory):
        stamps, poses = [], []
        for lap, start in self.laps():
            if lap == 0:
                sel = gt.stamps <= self.turn_b
            elif lap % 2:
                sel = (gt.stamps >= self.turn_a) & (gt.stamps < self.turn_b)
            else:
                sel = (gt.stamps > self.turn_a) & (gt.stamps <= self.turn_b)
            s, T = gt.stamps[sel], gt.T[sel]
            if lap % 2:
                s, T = s[::-1], T[::-1]
            stamps.append(self._to_replay(lap, start, s))
            poses.append(T)
        stamps, poses = np.concatenate(stamps), np.concatenate(poses)
        keep = stamps <= self.t0 + self.duration
        return Trajectory(stamps[keep], poses[keep])

    # ------------------------------------------------------------------ messages

    def _load(self, f, offset: int, length: int):
        f.seek(offset)
        return pickle.loads(f.read(length))

    def _reverse(self, m, lap_start: float):
        LidarScan, ImuSample, CameraImage = self._types
        if isinstance(m, ImuSample):
            return ImuSample(self._to_replay(1, lap_start, m.stamp), -m.gyro + 2.0 * self.gyro_bias(m.stamp),
                             m.accel, topic=m.topic)
        if isinstance(m, CameraImage):
            return CameraImage(self._to_replay(1, lap_start, m.stamp), m.image, m.exposure, m.topic)
        span = m.end - m.stamp                                # the sweep played from its end to its start
        offsets = None if m.offsets is None else (span - m.offsets)[::-1]
        return LidarScan(self._to_replay(1, lap_start, m.end), m.xyz[::-1],
                         offsets, None if m.intensity is None else m.intensity[::-1],
                         {k: v[::-1] for k, v in m.fields.items()}, m.topic)

    def _shift(self, m, lap: int, lap_start: float):
        import dataclasses

        if lap == 0:
            return m
        return dataclasses.replace(m, stamp=self._to_replay(lap, lap_start, m.stamp))

    deadline: float | None = None                            # perf_counter time after which the replay ends early
    stopped_early = False

    def __iter__(self):
        end = self.t0 + self.duration
        with open(self.cache, "rb") as f:
            for lap, start in self.laps():
                if lap == 0:
                    rows = list(self.index)
                elif lap % 2:        # reversed: latest start first (a sweep after the samples taken during it)
                    rows = sorted((r for r in self.index if self.turn_a <= r[0] < self.turn_b),
                                  key=lambda r: (-r[0], r[3]))
                else:
                    rows = [r for r in self.index if self.turn_a < r[0] <= self.turn_b]
                for _, offset, length, _ in rows:
                    m = self._load(f, offset, length)
                    m = self._reverse(m, start) if lap % 2 else self._shift(m, lap, start)
                    if m.time > end:
                        return
                    if self.deadline is not None and time.perf_counter() > self.deadline:
                        self.stopped_early = True
                        return
                    yield m


def _standstills(gt, speed: float = 1e-3, min_length: float = 1.0):
    """(start, end) s of the ground truth's standstills at least ``min_length`` long."""
    v = np.linalg.norm(np.gradient(gt.T[:, :3, 3], gt.stamps, axis=0), axis=1)
    still = np.r_[False, v < speed, False]
    edges = np.flatnonzero(np.diff(still.astype(int)))
    spans = [(gt.stamps[a], gt.stamps[b - 1]) for a, b in zip(edges[::2], edges[1::2])]
    return [(a, b) for a, b in spans if b - a >= min_length]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("sequence", help="a simulated folder (ground truth and sequence.json's IMU biases)")
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--every", type=float, default=30.0, help="s of data between report lines")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a mapping config field")
    ap.add_argument("--cache", type=Path, default=None, help="the message cache file (default: in /tmp)")
    ap.add_argument("--wall-limit", type=float, default=0.0,
                    help="s of wall time after which the replay ends early (a shared machine); 0: none")
    args = ap.parse_args()
    print(describe_machine())

    from rocksight.config import RocksightConfig
    from rocksight.evaluation.trajectory import absolute_trajectory_error
    from rocksight.io.sequences.base import open_sequence
    from rocksight.mapping.pipeline import MappingPipeline

    folder = Path(args.sequence)
    base = open_sequence(str(folder))
    meta = json.loads((folder / "sequence.json").read_text())
    bias = meta["imu_bias"]
    g0, g1 = np.array(bias["gyro_first"]), np.array(bias["gyro_last"])
    ta, tb = base.groundtruth.stamps[0], base.groundtruth.stamps[-1]
    gyro_bias = lambda t: g0 + (g1 - g0) * np.clip((t - ta) / (tb - ta), 0.0, 1.0)
    stills = _standstills(base.groundtruth)
    turn_a, turn_b = 0.5 * sum(stills[0]), 0.5 * sum(stills[-1])
    cache = args.cache or Path(f"/tmp/rocksight_soak_{os.getpid()}.pkl")
    t = time.perf_counter()
    seq = PingPongSequence(base, turn_a, turn_b, 60.0 * args.minutes, gyro_bias, cache)
    print(f"sequence {folder}: standstills {[(round(a, 2), round(b, 2)) for a, b in stills]} s; replay turns at "
          f"{turn_a:.2f} and {turn_b:.2f} s ({turn_b - turn_a:.1f} s per lap), {args.minutes:g} min of data; "
          f"cache {cache} ({cache.stat().st_size / 1e6:.0f} MB, {time.perf_counter() - t:.0f} s)")
    config = RocksightConfig()
    apply_overrides(config.mapping, args.set)
    print(f"config overrides: {args.set or 'none'}; map_radius {config.mapping.map_radius} m, output_radius "
          f"{config.mapping.output_radius} m; RSS before mapping {_rss_mb():.0f} MB (peak {_peak_mb():.0f})")
    print(f"  {'data s':>7}{'frames':>7}{'RSS MB':>8}{'peak MB':>8}{'voxel map':>10}{'out map':>9}{'out MB':>7}"
          f"{'colour vox':>11}{'col MB':>7}{'visual':>7}{'RTF wall':>9}{'RTF CPU':>8}{'load':>6}")
    state = {"next": args.every, "w": time.perf_counter(), "c": time.process_time()}
    pipe = None

    def report(progress):
        if progress.sensor_seconds < state["next"]:
            return
        state["next"] += args.every
        odo, out, col = pipe.odometry, pipe.output, pipe.colourer
        w, c = time.perf_counter() - state["w"], time.process_time() - state["c"]
        print(f"  {progress.sensor_seconds:>7.0f}{progress.frames:>7}{_rss_mb():>8.0f}{max(_peak_mb(), _rss_mb()):>8.0f}"
              f"{len(odo.map):>10}{len(out):>9}{out.nbytes / 1e6:>7.0f}{len(col):>11}{col.nbytes / 1e6:>7.0f}"
              f"{len(odo.visual_map):>7}{progress.sensor_seconds / w:>9.2f}{progress.sensor_seconds / c:>8.2f}"
              f"{os.getloadavg()[0]:>6.1f}", flush=True)

    pipe = MappingPipeline(seq, config, mode="lvio", on_progress=report)
    if args.wall_limit > 0:
        seq.deadline = time.perf_counter() + args.wall_limit
    try:
        summary = pipe.run()
    finally:
        cache.unlink(missing_ok=True)
    w, c = time.perf_counter() - state["w"], time.process_time() - state["c"]
    frames, sensor = summary["frames"], summary["sensor_seconds"]
    if seq.stopped_early:
        print(f"the replay was ended early by --wall-limit {args.wall_limit:g} s")
    print(f"status {summary['status']} {summary['message']}; {frames} scans, {sensor:.0f} s of data in {w:.0f} s wall "
          f"(real-time factor {sensor / w:.2f}), {c:.0f} s process CPU ({1e3 * c / frames:.1f} ms/scan, real-time "
          f"factor on CPU {sensor / c:.2f}); statuses {summary['statuses']}")
    print("  stage ms/scan (wall): " + ", ".join(f"{k} {v:.1f}" for k, v in summary["stage_ms_per_frame"].items()))
    if pipe.trajectory is not None:
        ate = absolute_trajectory_error(pipe.trajectory, seq.groundtruth, alignment="se3", max_diff=0.02)
        print(f"  ATE over the {sensor / 60:.1f} min {ate.rmse * 100:.2f} cm (max {ate.max * 100:.2f}); final map "
              f"{len(pipe.cloud)} points, colourer {len(pipe.colourer)} voxels")
    print(f"process peak RSS {_peak_mb():.0f} MB")


if __name__ == "__main__":
    main()
