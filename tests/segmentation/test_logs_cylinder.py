"""The cylinder criterion on measured clusters (issue 9, field precision): the trimmed fit finds the log that
three quarters of a cluster lie on, so a log with a branch stub or a second, shorter log across it is still a
log, while a boulder, an elongated rounded boulder and a block stay rock."""

import numpy as np

from rocksight.segmentation.decision import DecisionThresholds, cluster_table, failing

UP = np.array([0.0, 0.0, 1.0])
T = DecisionThresholds(min_protrusion=0.06, max_base_height=0.5, turn_limit_deg=20.0, ground_turn_deg=6.0,
                       max_cylinder_axial=0.08, min_cylinder_roundness=0.3, max_trunk_axis_angle=25.0,
                       min_trunk_slenderness=2.0, min_log_slenderness=3.5, min_steep_fraction=0.12,
                       heap_min_slope=15.0, heap_max_base_ratio=0.5)


def _log(rng, n, start, direction, length, radius, noise_deg=4.0):
    """The upper half of a lying cylinder from ``start`` along horizontal ``direction``: (n, 3) points, normals."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    side = np.cross(UP, d)
    phi = rng.uniform(0.0, np.pi, n)
    s = rng.uniform(0.0, length, n)
    normal = np.cos(phi)[:, None] * side + np.sin(phi)[:, None] * UP
    xyz = np.asarray(start, float) + s[:, None] * d + radius * normal + [0.0, 0.0, radius]
    return xyz, _jitter(rng, normal, noise_deg)


def _jitter(rng, normals, deg):
    n = normals + rng.normal(scale=np.radians(deg), size=normals.shape)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _half_ellipsoid(rng, n, centre, axes, noise_deg=4.0):
    """The upper half of an ellipsoid with semi-axes ``axes`` (x, y, z): (n, 3) points and normals."""
    v = rng.normal(size=(n, 3))
    v[:, 2] = np.abs(v[:, 2])
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    a = np.asarray(axes, float)
    xyz = v * a
    normal = xyz / a**2
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return xyz + centre, _jitter(rng, normal, noise_deg)


def _table(parts):
    xyz = np.vstack([p[0] for p in parts])
    normals = np.vstack([p[1] for p in parts])
    clusters = np.concatenate([np.full(len(p[0]), p[2]) for p in parts])
    return cluster_table(clusters, xyz=xyz, height=xyz[:, 2], normals=normals, up=UP, plane=xyz[:, :2],
                         pairs=np.zeros((0, 2), np.int64), color=None, weights=None, spacing=0.01,
                         steep_angle=np.radians(50.0))


def test_a_log_with_a_branch_stub_or_a_short_log_across_it_is_a_cylinder():
    rng = np.random.default_rng(7)
    # 0: a log 2 m long, 0.15 m in radius, and a branch 0.9 m long, 0.1 m in radius, leaving it at 63 deg (forest seed 0)
    log, log_n = _log(rng, 3000, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 2.0, 0.15)
    stub, stub_n = _log(rng, 1000, (1.4, 0.1, 0.0), (0.5, 1.0, 0.0), 0.9, 0.1)
    # 1: a log 2.4 m long with a 0.7 m section lying across it
    log2, log2_n = _log(rng, 3000, (5.0, 0.0, 0.0), (1.0, 0.0, 0.0), 2.4, 0.15)
    cross, cross_n = _log(rng, 800, (6.0, -0.35, 0.0), (0.0, 1.0, 0.0), 0.7, 0.12)
    t = _table([(np.vstack([log, stub]), np.vstack([log_n, stub_n]), 0),
                (np.vstack([log2, cross]), np.vstack([log2_n, cross_n]), 1)])
    # the whole cluster's normals no longer fit one cylinder (the old test, smallest eigenvalue <= 0.08, missed them)
    assert (t["normal_eig3"] > 0.08).all()
    # the trimmed fit finds the main log: its axis lies along x, its points 1.8 / 2.16 m long (p05-p95) and 0.3 m wide
    assert (t["trimmed_axial"] < 0.01).all() and (t["trimmed_axis_up_deg"] > 80.0).all()
    assert np.allclose(t["trimmed_length"], [1.8, 2.16], atol=0.08) and np.allclose(t["trimmed_width"], 0.29, atol=0.03)
    assert (t["trimmed_roundness"] > 0.4).all()
    assert failing(t, T)["cylinder"].tolist() == [True, True]


def test_boulders_an_elongated_boulder_and_a_block_are_not_cylinders():
    rng = np.random.default_rng(8)
    boulder = _half_ellipsoid(rng, 3000, (0.0, 0.0, 0.0), (0.5, 0.4, 0.35))
    loaf = _half_ellipsoid(rng, 3000, (3.0, 0.0, 0.0), (0.75, 0.25, 0.22))  # 3 : 1, rounded: a river cobble's shape
    # a block 1.5 x 0.5 x 0.4 m seen from above and two sides: flat faces meeting at edges
    top = np.column_stack([rng.uniform(-0.75, 0.75, 2000), rng.uniform(-0.25, 0.25, 2000), np.full(2000, 0.4)])
    side = np.column_stack([rng.uniform(-0.75, 0.75, 1200), np.full(1200, 0.25), rng.uniform(0.0, 0.4, 1200)])
    end = np.column_stack([np.full(500, 0.75), rng.uniform(-0.25, 0.25, 500), rng.uniform(0.0, 0.4, 500)])
    block = np.vstack([top, side, end]) + [6.0, 0.0, 0.0]
    block_n = _jitter(rng, np.vstack([np.tile(UP, (2000, 1)), np.tile([0.0, 1.0, 0.0], (1200, 1)),
                                      np.tile([1.0, 0.0, 0.0], (500, 1))]), 4.0)
    t = _table([(*boulder, 0), (*loaf, 1), (block, block_n, 2)])
    slender = t["trimmed_length"] / t["trimmed_width"]
    assert slender[0] < 2.0 and slender[1] < 3.5  # the loaf's rounded ends leave the fitted cylinder
    # the block's top and long side fit one cylinder along it, but its normals lie in two directions, not round it
    assert t["trimmed_roundness"][2] < 0.3 and t["roundness"][2] < 0.3
    assert not failing(t, T)["cylinder"].any()


def test_the_trimmed_test_off_leaves_the_whole_cluster_test():
    rng = np.random.default_rng(7)
    log, log_n = _log(rng, 3000, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 2.0, 0.15)
    stub, stub_n = _log(rng, 1000, (1.4, 0.1, 0.0), (0.5, 1.0, 0.0), 0.9, 0.1)
    clean, clean_n = _log(rng, 3000, (5.0, 0.0, 0.0), (1.0, 0.0, 0.0), 2.0, 0.15)
    t = _table([(np.vstack([log, stub]), np.vstack([log_n, stub_n]), 0), (clean, clean_n, 1)])
    off = DecisionThresholds(**{**T.as_dict(), "max_trimmed_axial": 0.0})
    assert failing(t, T)["cylinder"].tolist() == [True, True]
    assert failing(t, off)["cylinder"].tolist() == [False, True]  # the clean log passes the whole-cluster test
