"""What the footprint-normal error of a close-range view is made of: the fit, or the sensor's noise (issue 9).

    python benchmarks/bench_footprint_noise.py [--kind stereo] [--views 8] [--footprints 15] [--first-seed 0]

For tunable close-range views (``simulate_camera_view``, the true rock mask), random footprints on the rock
that ``surface_at`` accepts are fitted on several versions of the same view's points, and the reported normal
is scored against the true mean normal of the rock inside the footprint ball (``truth_normal``):

- ``truth``: the noise-free surface points (each pixel's true hit): the error of the estimator itself on
  this relief (a quadric's misfit, grain relief the fit cannot follow);
- ``white``: the truth plus independent noise along each ray, of the view's own robust level;
- ``measured``: the view's points as simulated;
- stereo only: the view's disparity noise re-drawn on the truth, with its per-view level and correlation
  span (``stereo_noise`` in the view's info): ``quant`` (disparity quantisation alone), ``white_disp``
  (the same level, uncorrelated, quantised), ``corr`` (correlated, as the simulator does), ``corr+quant``.

Measured 2026-12-17 (this script's defaults: 8 views, seeds 0-7, 15 footprints each, 2-core Xeon @ 2.60 GHz
shared, HEAD bf0a9ca, about 60 s): stereo truth 1.62, quant 1.64, white_disp 1.75, corr 2.85, corr+quant
2.85, measured 2.90 deg: the stereo error is the correlation of the disparity noise (1.5-3.5 px, 3-7 mm, a
third to half of the footprint radius, so a footprint holds only a few independent noise cells), not the
fit, the quantisation or the edge fattening; fits of other radii, weights and polynomial orders (2-4) were
all 3.0-5.2 deg on the measured points (/tmp studies, not kept). RGB-D (independent noise): truth 1.80,
measured 1.92 (``white`` 2.53 is higher: one robust level for the whole view overstates the noise of the
frontal spots): there the error is the fit's misfit to the relief, which cubic / quartic fits lower by
about 0.2 deg on RGB-D while they lose 0.2-0.6 deg on stereo (they follow the correlated noise).
Each version is scored against three truths of the same footprint (``CloseRangeView``): the mean normal of
the rock's surface inside the ball (``truth_normal``, what the evaluations score), the least-squares plane
of that surface (``truth_plane_normal``) and the seat of a rigid flat disc of the footprint's radius pressed
onto it (``truth_seat_normal``), and the truths' own spread is printed: mean normal against plane and seat,
and the mean normal over 0.8 against 1.2 footprint radii. Measured 2026-12-17 (defaults, stereo, HEAD
281a1d6 + this change, shared 2-core Xeon, 58 s CPU): against the mean normal truth 1.62 / measured 2.90
deg (as above), against the plane 2.45 / 3.44, against the disc's seat 4.44 / 4.93; the truths' spread:
mean-plane 1.85, mean-seat 4.20, 0.8R-1.2R 3.36 deg. RGB-D (the same run, 8 views): noise-free / measured
1.80 / 1.98 against the mean normal, 2.84 / 3.02 against the plane, 4.81 / 4.88 against the seat; spread
mean-plane 2.08, mean-seat 4.36, 0.8R-1.2R 3.93 deg. So the noise-free floor is the size of the truth's own
ill-definedness on this relief (the grain relief, 4-8 mm wavelengths and up to 1.2 mm, which no smooth fit
follows and which a mean over the ball, a plane and a rigid seat weigh differently): the 1.0 deg target is
below what "the footprint's normal" means on such a surface, except where it is flat over the footprint.
Prints the machine, then the mean error of each version against each truth, and the truths' spread.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import describe_machine  # noqa: E402

from rocksight.sampling.surface import surface_at  # noqa: E402
from rocksight.simulation.closerange import StereoModel, simulate_camera_view  # noqa: E402

FOOTPRINT = 0.015


def _angle(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b, -1.0, 1.0))))


def _versions(view, rng) -> dict[str, np.ndarray]:
    """The view's points in several noise versions (see the module docstring), (N, 3) each."""
    from scipy import ndimage

    tp = view.true_points
    dirs = tp / np.linalg.norm(tp, axis=1, keepdims=True)
    err = np.linalg.norm(view.cloud.xyz, axis=1) - np.linalg.norm(tp, axis=1)
    sigma = 1.4826 * float(np.median(np.abs(err - np.median(err))))
    out = {"truth": tp, "white": tp + dirs * rng.normal(0.0, sigma, len(tp))[:, None],
           "measured": view.cloud.xyz.astype(np.float64)}
    if view.kind == "stereo":
        st, sens, noise = StereoModel(), view.sensor, view.info["stereo_noise"]
        h, w = sens.height, sens.width
        u = np.clip(np.floor(tp[:, 0] / tp[:, 2] * sens.fx + 0.5 * w).astype(int), 0, w - 1)
        v = np.clip(np.floor(tp[:, 1] / tp[:, 2] * sens.fx + 0.5 * h).astype(int), 0, h - 1)
        fb = st.f_full * st.baseline
        disp = fb / tp[:, 2]
        white = rng.normal(size=(h, w))
        corr = ndimage.gaussian_filter(white, noise["correlation_px"])
        corr *= noise["sigma_disparity_px"] / corr.std()

        def cloud(field, quantised):
            d = disp + field[v, u]
            if quantised:
                d = np.round(d * st.subpixel) / st.subpixel
            return dirs * (fb / d / dirs[:, 2])[:, None]

        out.update({"quant": cloud(np.zeros((h, w)), True),
                    "white_disp": cloud(white * noise["sigma_disparity_px"], True),
                    "corr": cloud(corr, False), "corr+quant": cloud(corr, True)})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kind", default="stereo", choices=["rgbd", "stereo"])
    ap.add_argument("--views", type=int, default=8)
    ap.add_argument("--footprints", type=int, default=15, help="accepted footprints per view")
    ap.add_argument("--first-seed", type=int, default=0)
    args = ap.parse_args(argv)
    print(describe_machine())
    errors: dict[str, dict[str, list[float]]] = {}  # truth -> version -> errors
    spreads: dict[str, list[float]] = {}
    for seed in range(args.first_seed, args.first_seed + args.views):
        view = simulate_camera_view(np.random.default_rng(seed), kind=args.kind)
        rng = np.random.default_rng(1000 + seed)
        versions = _versions(view, rng)
        rock = np.flatnonzero(view.cloud.attributes["label"] == 1)
        other = np.flatnonzero(view.cloud.attributes["label"] != 1)
        done = 0
        for k in rng.permutation(len(rock))[: 3 * args.footprints]:
            if done >= args.footprints:
                break
            row, truths, spread = {}, {}, {}
            for name, xyz in versions.items():
                pts = xyz[rock]
                patch = surface_at(pts, pts[k], np.zeros(3), footprint_radius=FOOTPRINT, threshold=0.004,
                                   iterations=200, min_inlier_ratio=0.6, min_points=12,
                                   rng=np.random.default_rng(int(rock[k])), background=xyz[other],
                                   max_normal_se=None, max_bend=np.radians(8.0), min_spread=0.05,
                                   max_roi_growth=4.0)
                if not patch.ok:
                    break
                truth, on_rock = view.truth_along_ray(patch.point)
                if not on_rock:
                    break
                if not truths:  # the truths at this footprint (the same ray for every version: the truth's hit)
                    truths = {"mean": view.truth_normal(truth, FOOTPRINT),
                              "plane": view.truth_plane_normal(truth, FOOTPRINT),
                              "seat": view.truth_seat_normal(truth, FOOTPRINT)}
                    spread = {"mean-plane": _angle(truths["mean"], truths["plane"]),
                              "mean-seat": _angle(truths["mean"], truths["seat"]),
                              "mean 0.8R-1.2R": _angle(view.truth_normal(truth, 0.8 * FOOTPRINT),
                                                       view.truth_normal(truth, 1.2 * FOOTPRINT))}
                row[name] = {t: _angle(patch.normal, n) for t, n in truths.items()}
            if len(row) == len(versions) and all(np.isfinite(v) for v in spread.values()):
                done += 1
                for name, e in row.items():
                    for t, v in e.items():
                        errors.setdefault(t, {}).setdefault(name, []).append(v)
                for t, v in spread.items():
                    spreads.setdefault(t, []).append(v)
        print(f"view {args.kind} {seed}: {done} footprints", flush=True)
    n = len(next(iter(spreads.values()), []))
    for t, label in (("mean", "the mean normal in the footprint ball (the evaluation's truth)"),
                     ("plane", "the least-squares plane of the surface in the ball"),
                     ("seat", "a rigid flat disc's seat on the surface")):
        print(f"{args.kind}, {n} footprints, mean normal error (deg) against {label}: "
              + "  ".join(f"{name} {np.mean(v):.2f}" for name, v in errors.get(t, {}).items()))
    print(f"{args.kind}, the truths' own spread (deg, mean over the footprints): "
          + "  ".join(f"{t} {np.mean(v):.2f}" for t, v in spreads.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
