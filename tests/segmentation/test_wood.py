"""Wood that is not rock: a stump is an upright cylinder of one radius however short it is, a rounded boulder's
horizontal radius changes with height (``decision.circle_fit`` and the cylinder criterion's standing-round part)."""

import numpy as np
import pytest

from rocksight.segmentation.decision import DecisionThresholds, circle_fit, cluster_table, failing

UP = np.array([0.0, 0.0, 1.0])
T = DecisionThresholds(min_protrusion=0.06, max_base_height=0.5, turn_limit_deg=20.0, ground_turn_deg=6.0,
                       max_cylinder_axial=0.08, min_cylinder_roundness=0.3, max_trunk_axis_angle=25.0,
                       min_trunk_slenderness=2.0, min_log_slenderness=3.5, min_steep_fraction=0.12, heap_min_slope=15.0,
                       heap_max_base_ratio=0.5, max_round_axial=0.012, max_circle_rms=0.06,
                       max_circle_noise=2.0)


def _stump(rng, n, radius, height, noise, centre=(0.0, 0.0)):
    """The half of a stump a sensor sees: its side (normals horizontal) and a flat cut top (normals up)."""
    ns = int(0.8 * n)
    theta = rng.uniform(-0.6 * np.pi, 0.6 * np.pi, ns)
    z = rng.uniform(0.0, height, ns)
    side = np.column_stack([radius * np.cos(theta) + centre[0], radius * np.sin(theta) + centre[1], z])
    side_n = np.column_stack([np.cos(theta), np.sin(theta), np.zeros(ns)])
    r = radius * np.sqrt(rng.uniform(0, 1, n - ns))
    a = rng.uniform(0, 2 * np.pi, n - ns)
    top = np.column_stack([r * np.cos(a) + centre[0], r * np.sin(a) + centre[1], np.full(n - ns, height)])
    top_n = np.tile(UP, (n - ns, 1))
    xyz = np.vstack([side, top]) + rng.normal(0, noise, (n, 3))
    normals = np.vstack([side_n, top_n]) + rng.normal(0, 0.04, (n, 3))
    return xyz, normals / np.linalg.norm(normals, axis=1, keepdims=True)


def _boulder(rng, n, radii, centre=(0.0, 0.0), below=-0.3):
    """The half of an ellipsoidal boulder a sensor at its height sees, its lower part buried (z > below x c)."""
    v = rng.normal(size=(4 * n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    v = v[(v[:, 0] > -0.2) & (v[:, 2] > below)][:n]
    xyz = v * radii + [centre[0], centre[1], 0.0]
    normals = v / np.asarray(radii)
    return xyz, normals / np.linalg.norm(normals, axis=1, keepdims=True)


def _table(parts, ground_residual=float("nan")):
    xyz = np.vstack([p[0] for p in parts])
    normals = np.vstack([p[1] for p in parts])
    clusters = np.concatenate([np.full(len(p[0]), i) for i, p in enumerate(parts)])
    residual = None if not ground_residual > 0 else np.full(len(xyz), ground_residual)
    return cluster_table(clusters, xyz=xyz, height=xyz[:, 2] - xyz[:, 2].min(), normals=normals, up=UP,
                         plane=xyz[:, :2], pairs=np.zeros((0, 2), np.int64), color=None, weights=None, spacing=0.01,
                         steep_angle=np.radians(50.0), residual=residual, ground_residual=ground_residual)


def test_circle_fit_recovers_a_radius_from_an_arc_and_flags_a_changing_radius():
    rng = np.random.default_rng(4)
    theta = rng.uniform(-1.2, 1.2, 800)  # a third of the circumference, as one side of a log shows it
    ring = np.column_stack([0.23 * np.cos(theta) + 5.0, 0.23 * np.sin(theta) - 2.0, rng.uniform(0, 0.4, 800)])
    cone = ring.copy()
    cone[:, :2] = (ring[:, :2] - [5.0, -2.0]) * (1.0 - 1.2 * ring[:, 2:3]) + [5.0, -2.0]  # radius 0.23 -> 0.12
    ring += rng.normal(0, 0.004, ring.shape)
    vecs = np.tile(np.eye(3)[[2, 1, 0]], (2, 1, 1))  # rows: the axis (z), then the two across it
    radius, rms = circle_fit(np.vstack([ring, cone]), np.r_[np.zeros(800, int), np.ones(800, int)], vecs, 2)
    assert radius[0] == pytest.approx(0.23, abs=0.01) and rms[0] < 0.03
    assert rms[1] > 0.1  # one circle does not hold a radius that changes along the axis
    r1, rms1 = circle_fit(ring[:2], np.zeros(2, int), vecs[:1], 1)  # too few points: unknown, never a fit
    assert np.isnan(r1[0]) and np.isnan(rms1[0])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_short_stump_is_a_cylinder_and_rounded_boulders_are_not(seed):
    rng = np.random.default_rng(seed)
    stump = _stump(rng, 900, radius=rng.uniform(0.12, 0.4), height=rng.uniform(0.15, 0.5), noise=0.005)
    # rounded boulders: wider than tall, taller than wide, a near-sphere; seen side-on, their bases buried
    boulders = [_boulder(rng, 1500, radii, centre=(3.0 * (i + 1), 0.0)) for i, radii in
                enumerate([(0.6, 0.5, 0.35), (0.3, 0.3, 0.5), (0.4, 0.38, 0.37)])]
    # a block with upright sides whose section is no circle (three lobes, radius 0.3 +- 25 %)
    theta = rng.uniform(-0.6 * np.pi, 0.6 * np.pi, 1200)
    r = 0.3 * (1 + 0.25 * np.cos(3 * theta))
    dr = -0.3 * 0.75 * np.sin(3 * theta)
    side = np.column_stack([r * np.cos(theta) + 15.0, r * np.sin(theta), rng.uniform(0, 0.5, 1200)])
    tangent = np.column_stack([dr * np.cos(theta) - r * np.sin(theta), dr * np.sin(theta) + r * np.cos(theta)])
    lobed = (side, np.column_stack([tangent[:, 1], -tangent[:, 0], np.zeros(1200)])
             / np.hypot(tangent[:, 0], tangent[:, 1])[:, None])
    t = _table([stump] + boulders + [lobed])
    assert t["trimmed_axis_up_deg"][0] < 5.0 and t["trimmed_axial"][0] < 0.003 and t["trimmed_circle_rms"][0] < 0.04
    # a rounded boulder's sides are upright only round its widest girth: its trimmed fit is far from tight
    assert t["trimmed_axial"][1:4].min() > 0.03
    # the lobed block's sides are upright and its normals turn round the axis, but it is no circle
    assert t["trimmed_axial"][4] < 0.003 and t["trimmed_roundness"][4] > 0.3 and t["trimmed_circle_rms"][4] > 0.08
    cyl = failing(t, T)["cylinder"]
    assert cyl.tolist() == [True, False, False, False, False]
    assert t["trimmed_length"][0] < 2.0 * t["trimmed_width"][0]  # no slenderness: the old standing test kept it
    off = DecisionThresholds(**{**T.as_dict(), "max_round_axial": 0.0})
    assert not failing(t, off)["cylinder"][0]


def test_a_lying_round_log_piece_is_not_taken_by_the_standing_test():
    """The standing-round part asks for an upright axis: a short round piece lying down (axis horizontal) is left
    to the lying test's slenderness, which an elongated rounded boulder shares."""
    rng = np.random.default_rng(7)
    xyz, normals = _stump(rng, 900, radius=0.2, height=0.5, noise=0.004)
    rot = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # the axis z -> x
    t = _table([(xyz @ rot.T, normals @ rot.T)])
    assert t["trimmed_axis_up_deg"][0] > 80.0 and t["trimmed_circle_rms"][0] < 0.05
    assert not failing(t, T)["cylinder"][0]


def test_a_small_stump_in_a_noisy_scan_is_off_its_circle_by_the_noise_alone():
    """2 cm of range noise on a 0.1 m stump: 0.2 of its radius off the circle, but within twice the ground's noise
    (a plane's neighbourhood residual under that noise, about half the noise); a rounded block with upright sides of
    0.3 m radius varying by +-25 % is off its circle by several times the noise, noisy or not."""
    rng = np.random.default_rng(5)
    stump = _stump(rng, 700, radius=0.1, height=0.45, noise=0.02 / np.sqrt(3))
    t = _table([stump], ground_residual=0.01)
    assert t["trimmed_circle_rms"][0] > 0.06 and t["trimmed_circle_noise"][0] < 2.0
    assert failing(t, T)["cylinder"][0]
    assert not failing(_table([stump]), T)["cylinder"][0]  # no ground noise known: the relative test alone
    theta = rng.uniform(-0.6 * np.pi, 0.6 * np.pi, 1200)
    r = 0.3 * (1 + 0.25 * np.cos(3 * theta))
    lobed = np.column_stack([r * np.cos(theta), r * np.sin(theta), rng.uniform(0, 0.5, 1200)])
    t = _table([(lobed, np.column_stack([np.cos(theta), np.sin(theta), np.zeros(1200)]))], ground_residual=0.01)
    assert t["trimmed_circle_noise"][0] > 4.0 and not failing(t, T)["cylinder"][0]


def test_a_log_seen_end_on_is_found_from_its_points_long_axis():
    """A 3 m log lying along x, seen from near its sawn end: the end disc holds a quarter of the points, its normals
    along the axis. From the normals' least direction alone the trim settles between end and side; started also
    from the points' long axis it finds the log (kept normals perpendicular to x, 3 m long, round)."""
    from rocksight.segmentation.decision import _normal_eigen, trimmed_cylinder

    rng = np.random.default_rng(9)
    n_side, n_end, r = 2400, 800, 0.25
    theta = rng.uniform(0.05 * np.pi, 0.6 * np.pi, n_side)  # the top and the flank facing the sensor (low, to one side)
    x = rng.uniform(0.0, 3.0, n_side) ** 1.5 / np.sqrt(3.0)  # denser near the sensor's end
    side = np.column_stack([x, r * np.cos(theta), r * np.sin(theta) + r])
    side_n = np.column_stack([np.zeros(n_side), np.cos(theta), np.sin(theta)])
    rho, a = r * np.sqrt(rng.uniform(0, 1, n_end)), rng.uniform(0, np.pi, n_end)
    end = np.column_stack([np.zeros(n_end), rho * np.cos(a), rho * np.sin(a) + r])
    end_n = np.tile([-1.0, 0.0, 0.0], (n_end, 1))
    xyz = np.vstack([side, end]) + rng.normal(0, 0.004, (n_side + n_end, 3))
    normals = np.vstack([side_n, end_n]) + rng.normal(0, 0.03, (n_side + n_end, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    labels = np.zeros(len(xyz), int)
    _, vecs = _normal_eigen(normals, labels, 1)
    axial_n, _, _ = trimmed_cylinder(normals, labels, 1, vecs)
    axial, cvecs, on = trimmed_cylinder(normals, labels, 1, vecs, xyz=xyz)
    assert axial[0] < 0.005 < axial_n[0]
    assert abs(cvecs[0, 0, 0]) > 0.99  # the axis is the log's (x)
    assert on[n_side:].mean() < 0.05  # the end disc is what the trim left out
    t = _table([(xyz, normals)])
    assert t["trimmed_length"][0] > 3.5 * t["trimmed_width"][0] and failing(t, T)["cylinder"][0]


def test_a_stump_with_noisy_normals_is_still_round_at_the_default_limit():
    """At 2 cm of range noise from a few stations a stump's normals scatter: its trimmed fit reads 0.013-0.022 (the
    sparse forest's stumps), above the 0.012 the limit had. The default (0.02) takes such a stump; the rounded
    boulders beside it stay far above it (their sides are upright only round their widest girth)."""
    from rocksight.config import SegmentationConfig

    limit = SegmentationConfig().max_round_axial
    default = DecisionThresholds(**{**T.as_dict(), "max_round_axial": limit})
    for seed in (0, 1, 2):
        rng = np.random.default_rng(seed)
        xyz, normals = _stump(rng, 900, radius=0.2, height=0.35, noise=0.005)
        normals = normals + rng.normal(0, 0.14, normals.shape)  # about 11 deg of scatter per normal
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        boulders = [_boulder(rng, 1500, radii, centre=(3.0 * (i + 1), 0.0)) for i, radii in
                    enumerate([(0.6, 0.5, 0.35), (0.3, 0.3, 0.5), (0.4, 0.38, 0.37)])]
        t = _table([(xyz, normals)] + boulders)
        assert T.max_round_axial < t["trimmed_axial"][0] < limit  # the old limit kept it as rock
        assert not failing(t, T)["cylinder"][0]
        assert failing(t, default)["cylinder"].tolist() == [True, False, False, False]
