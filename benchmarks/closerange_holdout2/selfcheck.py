"""Check the generator against itself (no rocksight involved): exits 1 if a check fails.

    .venv/bin/python benchmarks/closerange_holdout2/selfcheck.py [--seeds 0 1]

Per sensor and seed: the view is deterministic (generated twice, bit-identical); the points labelled
target rock lie on it (the camera ray through a non-artefact rock point first meets the rock); their
error along that ray is within the sensor's noise; the footprint truth normal there faces the camera;
the arm base is level to within the modelled body tilt (<= 3 deg) and the rock's aim point in reach.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import generator as gen  # noqa: E402

# median |error along the ray| of rock points must stay under this [mm] (noise models: RGB-D about
# 1-3 mm at 0.7 m, stereo 0.5-4 mm, LiDAR 3-10 mm 1-sigma plus mixed returns)
MEDIAN_ERROR_MM = {"rgbd": 4.0, "stereo": 5.0, "lidar": 12.0}
ON_ROCK_SHARE = {"rgbd": 0.95, "stereo": 0.95, "lidar": 0.85}   # LiDAR: its origin is not the camera's


def check(sensor, seed):
    t = time.process_time()
    v = gen.generate(sensor, seed)
    cpu = time.process_time() - t
    w = gen.generate(sensor, seed)
    fails = []
    if not (np.array_equal(v.xyz, w.xyz) and np.array_equal(v.rgb, w.rgb) and np.array_equal(v.labels, w.labels)):
        fails.append("not deterministic")
    R, c = v.T_world_cam[:3, :3], v.T_world_cam[:3, 3]
    x = v.xyz.astype(float)
    rock = np.flatnonzero((v.labels == gen.ROCK) & ~v.artefact)
    if len(rock) < 200:
        fails.append(f"only {len(rock)} rock points")
        return fails, cpu, {}
    d = x[rock] / np.linalg.norm(x[rock], axis=1)[:, None]
    tt, tri = v.scene.cast(np.broadcast_to(c, d.shape), d @ R.T)
    on = (tri >= 0) & (v.scene.face_class[np.maximum(tri, 0)] == gen.ROCK)
    err = np.abs(np.linalg.norm(x[rock], axis=1) - tt)[on] * 1000
    share, med = float(on.mean()), float(np.median(err))
    if share < ON_ROCK_SHARE[sensor]:
        fails.append(f"{share:.3f} of rock points have the rock on their camera ray")
    if med > MEDIAN_ERROR_MM[sensor]:
        fails.append(f"median error along the ray {med:.2f} mm > {MEDIAN_ERROR_MM[sensor]}")
    pick = rock[on][:: max(1, on.sum() // 40)]
    facing = []
    for i in pick:
        q, _ = v.truth_along_ray(x[i])
        n = v.truth_normal(q, 0.015)
        facing.append(n @ (-q / np.linalg.norm(q)) > 0)
    if np.mean(facing) < 0.9:
        fails.append(f"footprint normal faces the camera at only {np.mean(facing):.2f} of rock points")
    T_world_base = v.T_world_cam @ np.linalg.inv(v.T_base_cam)
    tilt = np.degrees(np.arccos(np.clip(T_world_base[2, 2], -1, 1)))
    if tilt > 3.0 + 1e-6:
        fails.append(f"arm base tilted {tilt:.2f} deg")
    ahead, _, down = v.info["base_to_rock"]
    if not (0.35 <= ahead <= 0.6 and -0.35 <= down <= -0.05):
        fails.append(f"aim point at {ahead:.2f} m ahead, {down:.2f} m up of the base")
    return fails, cpu, dict(points=len(v.xyz), rock=len(rock), on_rock=share, median_mm=med, base_tilt=tilt)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    a = ap.parse_args(argv)
    bad = 0
    for sensor in gen.SENSORS:
        for seed in a.seeds:
            fails, cpu, f = check(sensor, seed)
            fig = " ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in f.items())
            print(f"{sensor:<7} seed {seed:>3}  {'FAIL ' + '; '.join(fails) if fails else 'ok'}  {fig}  "
                  f"generation {cpu:.1f} s CPU")
            bad += bool(fails)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
