"""The footprint surface: scale-selected mean normal, see-through (silhouette) gate, seats next to edges."""

from dataclasses import replace

import numpy as np
import pytest

from rocksight.geometry.transforms import look_at
from rocksight.sampling import SamplingPlanner
from rocksight.sampling.arm import Arm
from rocksight.sampling.surface import SurfacePatch, _quadratic_mean_normal, _select_scale, apply_gates, surface_at

R = 0.015


def _sphere_cap(rng, radius, n, noise, centre=(0.0, 0.0, 0.8)):
    """Points on the camera-facing cap of a sphere (camera at the origin, optical axis z)."""
    c = np.asarray(centre)
    v = rng.normal(size=(4 * n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    v = v[v[:, 2] < -0.5][:n]  # facing the camera
    p = c + radius * v
    ray = p / np.linalg.norm(p, axis=1, keepdims=True)
    return p + rng.normal(0, noise, (len(p), 1)) * ray, c


def _angle(a, b):
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


@pytest.mark.parametrize("seed", range(4))
def test_quadratic_mean_normal_on_a_sphere_is_within_its_standard_error(seed):
    rng = np.random.default_rng(seed)
    pts, c = _sphere_cap(rng, 0.08, 20000, 0.002)
    point = c + 0.08 * np.array([0.3, 0.2, -np.sqrt(1 - 0.13)])
    truth = (point - c) / 0.08  # a sphere's mean normal over a ball centred on it is the radial one
    n, se = _quadratic_mean_normal(pts, point, truth + [0.05, -0.03, 0.0], R, R)
    err = np.radians(_angle(n, truth))
    assert 0 < se < np.radians(3.0)
    assert err < 4 * se


def test_scale_selection_averages_noise_on_a_smooth_surface_and_keeps_the_footprint_at_a_crease():
    rng = np.random.default_rng(5)
    # Smooth: a gently curved sphere, sparse and noisy (~100 points under the footprint, 2.5 mm noise).
    pts, c = _sphere_cap(rng, 0.2, 30000, 0.0025)
    point = c + 0.2 * np.array([0.0, 0.0, -1.0])
    truth = np.array([0.0, 0.0, -1.0])
    errs_small, errs_sel = [], []
    for k in range(8):
        sub = pts[rng.random(len(pts)) < 0.5]
        n1, se1 = _quadratic_mean_normal(sub, point, truth, R, R)
        n, se, scale, _ = _select_scale(sub, point, truth, float("nan"), R, R)
        errs_small.append(_angle(n1, truth))
        errs_sel.append(_angle(n, truth))
        assert se <= se1 + 1e-12 and scale >= R
    assert np.mean(errs_sel) < 0.8 * np.mean(errs_small)
    # A crease: two planes meeting at 30 deg under the footprint; a large fit would average the wrong area.
    uv = rng.uniform(-0.04, 0.04, (40000, 2))
    tilt = np.radians(30.0)
    h = np.where(uv[:, 0] > 0.004, (uv[:, 0] - 0.004) * np.tan(tilt), 0.0)
    pts = np.column_stack([uv[:, 0], uv[:, 1], 0.8 - h + rng.normal(0, 0.0003, len(h))])
    point = np.array([0.0, 0.0, 0.8])
    n, se, scale, _ = _select_scale(pts, point, np.array([0.0, 0.0, -1.0]), float("nan"), R, R)
    assert scale < 2.0 * R  # the 2R fit disagrees with the footprint-scale one: rejected


def _slab(rng, n=60000, noise=0.0008):
    """A box-shaped rock face seen from 0.7 m: a flat top (z = 0.7) ending at a sharp edge x = 0.04, with soil
    2 cm further behind. Returns (xyz, ids)."""
    uv = rng.uniform(-0.1, 0.1, (n, 2))
    rock = np.column_stack([uv, np.full(n, 0.7)])
    rock = rock[rock[:, 0] < 0.04]
    soil = np.column_stack([rng.uniform(0.0, 0.2, (n // 2, 1)), rng.uniform(-0.1, 0.1, (n // 2, 1)),
                            np.full((n // 2, 1), 0.75)])
    soil = soil[soil[:, 0] / soil[:, 2] > 0.04 / 0.7]  # only what is not hidden behind the rock
    xyz = np.vstack([rock, soil])
    xyz = xyz + rng.normal(0, noise, (len(xyz), 1)) * xyz / np.linalg.norm(xyz, axis=1, keepdims=True)
    ids = np.concatenate([np.zeros(len(rock), int), -np.ones(len(soil), int)])
    return xyz, ids


def _slab_surface_at(centre, **extra):
    """``surface_at`` on the slab of ``_slab(default_rng(2))`` seen from the origin, the soil as background."""
    xyz, ids = _slab(np.random.default_rng(2))
    rock, soil = xyz[ids == 0], xyz[ids != 0]
    return surface_at(rock, np.asarray(centre, float), np.zeros(3), rng=np.random.default_rng(0), footprint_radius=R,
                      threshold=0.004, iterations=100, min_inlier_ratio=0.6, min_points=12, background=soil, **extra)


def test_a_footprint_over_the_silhouette_is_partial_and_one_inside_is_not():
    edge = _slab_surface_at([0.035, 0.0, 0.7])
    assert not edge.ok and edge.reason == "partial_footprint"
    inside = _slab_surface_at([0.0, 0.0, 0.7])
    assert inside.ok
    assert _angle(inside.normal, np.array([0.0, 0.0, -1.0])) < 0.5
    assert abs(inside.point[2] - 0.7) < 0.001


def test_a_seat_next_to_an_edge_candidate_when_no_candidate_passes(monkeypatch):
    # The slab's edge candidate (forced: high-curvature candidates of angular rocks sit on edges) is partial:
    # the planner must find a seat on the top face next to it, with the top's normal.
    import rocksight.sampling.planner as planner_module
    from rocksight.sampling.candidates import Candidates

    rng = np.random.default_rng(4)
    xyz, ids = _slab(rng)
    edge = int(np.argmin(np.linalg.norm(xyz - [0.036, 0.0, 0.7], axis=1) + 10 * (ids != 0)))

    def on_the_edge(pts, **kw):
        j = int(np.argmin(np.linalg.norm(pts - xyz[edge], axis=1)))
        return Candidates(index=np.array([j]), kappa=np.array([0.1]), centroid=pts.mean(axis=0), threshold=0.1)

    monkeypatch.setattr(planner_module, "rank_candidates", on_the_edge)
    planner = SamplingPlanner(Arm(), candidate_policy="curvature")  # the paper's candidates: the stage under test
    T_base_cam = look_at([0.0, 0.0, 0.6], [0.6, 0.0, 0.05])  # the slab ends up ~0.55 m in front of the arm
    a = planner.plan(xyz, ids, T_base_cam=T_base_cam)
    b = planner.plan(xyz, ids, T_base_cam=T_base_cam)
    np.testing.assert_array_equal(a.point_cam, b.point_cam)  # deterministic
    assert a.candidates_tried[0].reason == "partial_footprint"
    assert a.status == "ok" and "seat" in a.message and "seat" in a.candidates_tried[-1].detail
    seats = [c for c in a.candidates_tried if "seat" in c.detail]
    assert 1 <= len(seats) <= 6
    for c in seats:  # 1.2-2.4 footprints from the candidate
        assert 1.2 * R - 1e-9 <= np.linalg.norm(np.array(c.point_cam) - xyz[edge]) <= 2.4 * R + 1e-9
    # The seat is on the top face, a footprint clear of the edge: the top's normal and height.
    assert a.point_cam[0] < 0.04 - R
    assert _angle(a.normal_cam, -a.point_cam / np.linalg.norm(a.point_cam)) < 5.0
    assert _angle(a.normal_cam, np.array([0.0, 0.0, -1.0])) < 0.5
    assert abs(a.point_cam[2] - 0.7) < 0.001
    np.testing.assert_allclose(a.T_target[:3, 3], a.point_base, atol=1e-9)
    np.testing.assert_allclose(a.T_target[:3, 2], a.approach_base, atol=1e-9)


def test_the_see_through_test_is_only_for_a_single_view():
    # Near the slab's edge: partial for a camera-frame view; a map from many viewpoints has no such test.
    centre = [0.034, 0.0, 0.7]  # the edge 6 mm away
    view = _slab_surface_at(centre)
    assert not view.ok and view.reason == "partial_footprint" and "see past" in view.detail
    mapped = _slab_surface_at(centre, see_through=False)
    assert mapped.ok or "see past" not in mapped.detail


def _noisy_plane(rng, n, sigma, bump=0.0):
    """A plane facing the camera at 0.7 m (1.5 mm spacing), white noise ``sigma`` along z, optional smooth relief."""
    g = np.arange(-0.03, 0.03, 0.0015)
    x, y = (v.ravel() for v in np.meshgrid(g, g))
    z = 0.7 + bump * np.cos(2 * np.pi * x / 0.06) + rng.normal(0, sigma, len(x))
    return np.column_stack([x, y, z])


@pytest.mark.parametrize("sigma", [0.0005, 0.002, 0.004])
def test_noise_scale_measures_the_noise_not_the_relief(sigma):
    from rocksight.sampling.surface import noise_scale

    rng = np.random.default_rng(int(sigma * 1e5))
    flat = _noisy_plane(rng, 0, sigma)
    # 4 mm of smooth relief over the patch (a 6 cm wavelength): the plane residuals are relief, the estimate is not.
    wavy = _noisy_plane(rng, 0, sigma, bump=0.004)
    for pts in (flat, wavy):
        assert noise_scale(pts[np.linalg.norm(pts[:, :2], axis=1) < R]) == pytest.approx(sigma, rel=0.2)


def test_a_noisy_sensor_is_not_too_rough_and_a_rough_surface_is():
    # 4 mm range noise (a LiDAR map) on a flat face: the noise-derived tau keeps it; 4 mm tolerance alone does not.
    rng = np.random.default_rng(5)
    pts = _noisy_plane(rng, 0, 0.004)
    kw = dict(footprint_radius=R, threshold=0.004, iterations=200, min_inlier_ratio=0.6, min_points=12)
    patch = surface_at(pts, np.array([0.0, 0.0, 0.7]), np.zeros(3), rng=np.random.default_rng(0), **kw)
    assert patch.ok and _angle(patch.normal, np.array([0.0, 0.0, -1.0])) < 3.0
    # Grooves 8 mm deep every 12 mm (far above tolerance and noise): rough for the sampler.
    rough = _noisy_plane(rng, 0, 0.0005)
    rough[:, 2] += 0.008 * np.sin(2 * np.pi * rough[:, 0] / 0.012)
    patch = surface_at(rough, np.array([0.0, 0.0, 0.7]), np.zeros(3), rng=np.random.default_rng(0), **kw)
    assert not patch.ok and patch.reason == "too_rough"


def test_adaptive_ransac_finds_the_plane_and_draws_few_hypotheses_when_inliers_dominate():
    from rocksight.sampling.surface import _adaptive_ransac

    rng = np.random.default_rng(1)
    pts = _noisy_plane(rng, 0, 0.0005)
    out = rng.uniform(-0.03, 0.03, (60, 3)) + [0, 0, 0.7]
    pts = np.vstack([pts, out])

    class Counting:
        def __init__(self):
            self.rng, self.drawn = np.random.default_rng(0), 0

        def integers(self, lo, hi, size):
            self.drawn += size
            return self.rng.integers(lo, hi, size=size)

    counter = Counting()
    plane = _adaptive_ransac(pts, 0.002, 200, counter, 0.6)
    assert _angle(plane.normal, np.array([0.0, 0.0, 1.0])) < 0.5 or _angle(plane.normal, [0.0, 0.0, -1.0]) < 0.5
    assert plane.inlier_ratio > 0.85
    assert counter.drawn == 3 * 29  # log(1e-3) / log(1 - 0.6^3) -> 29 triples settle it


def _raster_cap(rng, radius, noise, centre=(0.0, 0.0, 0.8), pixel=0.0012):
    """A depth camera's view of a sphere: rays of a pixel raster (``pixel`` rad apart) from the origin, first
    hits on the sphere, noise along the ray."""
    c = np.asarray(centre)
    g = np.arange(-0.12, 0.12, pixel)
    u, v = (w.ravel() for w in np.meshgrid(g, g))
    d = np.column_stack([u, v, np.ones_like(u)])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    b = d @ c
    disc = b * b - (c @ c - radius * radius)
    hit = disc > 0
    t = b[hit] - np.sqrt(disc[hit])
    return d[hit] * (t + rng.normal(0, noise, len(t)))[:, None], c


def test_kernel_normal_is_nearer_the_footprint_truth_than_the_footprint_scale_fit_on_a_noisy_curved_rock():
    # A 6 cm-radius cobble seen by a depth camera (a raster) with 1.5 mm noise: the Gaussian-weighted quadric
    # draws on the pixels round the footprint, so over 8 draws it is nearer the true mean normal than the
    # quadratic within the footprint.
    from rocksight.sampling.surface import _kernel_normal

    rng = np.random.default_rng(11)
    errs_foot, errs_kernel = [], []
    for _ in range(8):
        pts, c = _raster_cap(rng, 0.06, 0.0015)
        d = np.array([0.25, -0.2, -1.0])
        point = c + 0.06 * d / np.linalg.norm(d)
        truth = (point - c) / 0.06
        start = truth + [0.04, 0.03, 0.0]
        start /= np.linalg.norm(start)
        n1, se1 = _quadratic_mean_normal(pts, point, start, R, R)
        n, se, cut = _kernel_normal(pts, point, start, se1, R, R)
        assert se == se1 and 1.5 * R < cut <= 2.0 * R  # the gate's error is the footprint-scale one
        errs_foot.append(_angle(n1, truth))
        errs_kernel.append(_angle(n, truth))
    assert np.mean(errs_kernel) < 0.8 * np.mean(errs_foot)
    assert np.mean(errs_kernel) < 1.0


def test_kernel_normal_keeps_the_given_estimate_off_a_raster_and_without_points():
    # Scan lines (a LiDAR's rings or rosette) and irregular samples (a map) are not a raster: the given
    # (Lepski) estimate is returned, with its fit radius.
    from rocksight.sampling.surface import _kernel_normal, _line_sampled

    rng = np.random.default_rng(2)
    tilt = np.radians(20.0)
    point = np.array([0.0, 0.0, 0.7])
    start = np.array([0.0, 0.0, -1.0])
    lines = np.column_stack([np.tile(np.linspace(-0.05, 0.05, 60), 6), np.repeat(np.linspace(-0.03, 0.03, 6), 60)])
    scattered = rng.uniform(-0.05, 0.05, (600, 2))
    grid = np.column_stack([w.ravel() for w in np.meshgrid(np.arange(-0.05, 0.05, 0.002), np.arange(-0.05, 0.05, 0.002))])
    assert _line_sampled(*lines.T) and _line_sampled(*scattered.T) and not _line_sampled(*grid.T)
    for uv in (lines, scattered):
        pts = np.column_stack([uv, 0.7 + np.tan(tilt) * uv[:, 0] + rng.normal(0, 0.001, len(uv))])
        n, se, cut = _kernel_normal(pts, point, start, 0.01, R, R, scale=2 * R)
        assert np.array_equal(n, start) and se == 0.01 and cut == 2 * R
    pts = np.column_stack([grid, 0.7 + np.tan(tilt) * grid[:, 0] + rng.normal(0, 0.001, len(grid))])
    n, se, cut = _kernel_normal(pts, point, start, 0.01, R, R, scale=2 * R)
    assert _angle(n, np.array([np.sin(tilt), 0.0, -np.cos(tilt)])) < 1.0 and se == 0.01  # the raster: fitted
    n, se, cut = _kernel_normal(pts[:5], point, start, 0.01, R, R)  # too few points: the given estimate
    assert np.array_equal(n, start) and se == 0.01


def test_support_spread_tells_a_line_from_a_patch():
    from rocksight.sampling.surface import support_spread

    rng = np.random.default_rng(0)
    view = np.array([0.0, 0.0, 1.0])
    line = np.column_stack([np.linspace(-0.015, 0.015, 30), np.zeros(30), 0.7 + rng.normal(0, 0.008, 30)])
    assert support_spread(line, view) < 1e-3  # range noise lies along the ray: still a line
    disc = rng.uniform(-0.015, 0.015, (400, 2))
    disc = np.column_stack([disc, np.full(400, 0.7)])
    assert support_spread(disc, view) > 0.6  # a square of 400 random points: ~0.8
    # a raster on a plane seen 60 deg off its normal: foreshortened by cos 60, variance ratio ~0.25
    tilted = np.column_stack([disc[:, 0] * 0.5, disc[:, 1], 0.7 + disc[:, 0] * np.tan(np.radians(60)) * 0.5])
    assert 0.15 < support_spread(tilted, view) < 0.35


@pytest.mark.parametrize("seed", [2, 4])
def test_a_ring_lidar_view_is_struck_once_the_footprint_holds_two_rings(seed):
    # Simulated 16/32-ring LiDAR views (true rock labels) where every footprint held one ring and was rejected
    # as grazing: growing the support until it spreads in 2-D strikes the rock, its normal near the truth.
    from rocksight.config import RocksightConfig
    from rocksight.evaluation.metrics import normal_error_deg
    from rocksight.simulation.closerange import simulate_camera_view

    view = simulate_camera_view(np.random.default_rng(seed), kind="lidar_rings")
    ids = np.where(view.cloud.attributes["label"] == 1, 0, -1)
    cfg = RocksightConfig().sampling
    plans = {}
    for spread in (0.0, cfg.min_support_spread):
        planner = SamplingPlanner.from_config(replace(cfg, min_support_spread=spread))
        plans[spread] = planner.plan(view.cloud, ids, T_base_cam=view.T_base_cam)
    before, after = plans[0.0], plans[cfg.min_support_spread]
    assert before.status == "no_surface"
    assert {c.reason for c in before.candidates_tried} >= {"grazing_view"}
    assert after.status == "ok"
    truth, on = view.truth_along_ray(after.point_cam)
    assert on and np.linalg.norm(after.point_cam - truth) < 0.01
    assert normal_error_deg(after.normal_cam, view.truth_normal(truth, cfg.footprint_radius)) < 15.0


def test_a_raster_footprint_is_not_grown():
    rng = np.random.default_rng(3)
    pts = _noisy_plane(rng, 30, 0.0005)
    kw = dict(footprint_radius=R, threshold=0.004, iterations=200, min_inlier_ratio=0.6, min_points=12)
    on = surface_at(pts, np.array([0.0, 0.0, 0.7]), np.zeros(3), rng=np.random.default_rng(0), min_spread=0.05, **kw)
    off = surface_at(pts, np.array([0.0, 0.0, 0.7]), np.zeros(3), rng=np.random.default_rng(0), min_spread=0.0, **kw)
    assert on.ok and on.roi_radius == off.roi_radius == R
    np.testing.assert_array_equal(on.normal, off.normal)
    np.testing.assert_array_equal(on.point, off.point)


def test_roi_growth_keeps_the_point_that_completes_the_needed_count():
    """The ROI grows to the min_points-th nearest point: that point is in it (compared as squared distances;
    sqrt(d2) ** 2 rounds below d2 for some distances and left it out: "11 points within 4.6 cm (need 12)")."""
    rng = np.random.default_rng(0)
    c = np.array([0.0, 0.0, 0.7])
    for _ in range(4):  # the 4th draw is a case where the rounding bites (found by search)
        pts = c + np.column_stack([rng.uniform(-0.04, 0.04, (40, 2)), np.zeros(40)])
    d2 = np.einsum("ij,ij->i", pts - c, pts - c)
    k = np.partition(d2, 11)[11]
    assert np.sqrt(k) ** 2 < k and k > 0.015 ** 2  # the case: the 12th point is beyond the footprint, rounding bites
    patch = surface_at(pts, c, np.zeros(3), rng=np.random.default_rng(0), footprint_radius=0.015, threshold=0.004,
                       iterations=100, min_inlier_ratio=0.6, min_points=12, max_roi_growth=4.0)
    assert patch.roi_points == 12 and patch.reason != "too_few_points"
    assert patch.roi_radius == pytest.approx(np.sqrt(k), rel=1e-12)


def test_a_footprint_normal_without_a_standard_error_is_not_known_to_pass_the_gate():
    # a sparse footprint whose rim held too few points for the mean normal keeps the RANSAC plane's, with no
    # standard error (NaN): the uncertainty gate rejects it as unknown (the relaxed search then tries it last); on
    # our 16/32-ring close-range views the two footprints struck so were 48 deg off the true normal
    point, normal = np.zeros(3), np.array([0.0, 0.0, 1.0])
    unknown = SurfacePatch(True, "", point, normal, 0.015, 12, 1.0, 0.001, "", float("nan"), bend=0.0)
    known = SurfacePatch(True, "", point, normal, 0.015, 12, 1.0, 0.001, "", np.radians(0.5), bend=0.0)
    gate = np.radians(1.0)
    assert apply_gates(unknown, max_normal_se=gate, max_bend=None).reason == "normal_uncertain"
    assert apply_gates(known, max_normal_se=gate, max_bend=None).ok
    assert apply_gates(unknown, max_normal_se=None, max_bend=None).ok  # no gate: nothing to fail


def test_the_normal_uncertainty_covers_the_error_the_standard_error_understates():
    """Simulated close-range stereo views (true rock labels): the struck footprint's standard error counts the
    matcher's noise as independent and comes from the candidate that read lowest, so the true error is several
    times it; the uncertainty (standard error, bend and the scale chain's spread together) holds the error within
    2.45 x itself (a 2-D Gaussian's 95 %) in every view, and is never below the standard error."""
    from rocksight.config import RocksightConfig
    from rocksight.evaluation.metrics import normal_error_deg
    from rocksight.simulation.closerange import simulate_camera_view

    planner = SamplingPlanner.from_config(RocksightConfig().sampling)
    beyond_se = 0
    for seed in range(6):
        view = simulate_camera_view(np.random.default_rng(seed), kind="stereo")
        ids = np.where(view.cloud.attributes["label"] == 1, 0, -1)
        plan = planner.plan(view.cloud, ids, T_base_cam=view.T_base_cam)
        assert plan.status == "ok"
        err = normal_error_deg(plan.normal_cam, view.truth_normal(plan.point_cam, planner.footprint_radius))
        assert plan.normal_uncertainty_deg >= plan.normal_se_deg
        assert err <= 2.45 * plan.normal_uncertainty_deg
        beyond_se += err > 2.45 * plan.normal_se_deg
        assert plan.as_dict()["normal_uncertainty_deg"] == plan.normal_uncertainty_deg
    assert beyond_se >= 4
