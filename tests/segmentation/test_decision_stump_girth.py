"""The standing-round part of the cylinder criterion measures the circle MOST of a stump's side lies on
(``decision.trimmed_circle_fit``): a flared root collar, the splinters of a split top or litter against its foot
are local departures from one girth, a rock's changing radius is not."""

import numpy as np
import pytest

from rocksight.segmentation.decision import DecisionThresholds, circle_fit, cluster_table, failing, trimmed_circle_fit

UP = np.array([0.0, 0.0, 1.0])
T = DecisionThresholds(min_protrusion=0.06, max_base_height=0.5, turn_limit_deg=20.0, ground_turn_deg=6.0,
                       max_cylinder_axial=0.08, min_cylinder_roundness=0.3, max_trunk_axis_angle=25.0,
                       min_trunk_slenderness=2.0, min_log_slenderness=3.5, min_steep_fraction=0.12, heap_min_slope=15.0,
                       heap_max_base_ratio=0.5, max_round_axial=0.012, max_circle_rms=0.06, max_circle_noise=2.0)
AXIS_Z = np.eye(3)[[2, 1, 0]][None]  # rows: the axis (z), then the two across it


def _flared_stump(rng, n, radius, height, lobe_share, noise=0.003):
    """The side of a stump a sensor sees (normals horizontal), with ``lobe_share`` of it on root lobes or
    splinters standing 0.3-0.8 radii off its girth, and its cut top (normals up, a fifth of the points)."""
    ns = int(0.8 * n)
    theta = rng.uniform(-0.6 * np.pi, 0.6 * np.pi, ns)
    z = rng.uniform(0.0, height, ns)
    r = np.full(ns, radius)
    lobe = rng.uniform(size=ns) < lobe_share
    r[lobe] *= 1.0 + rng.uniform(0.3, 0.8, lobe.sum())
    side = np.column_stack([r * np.cos(theta), r * np.sin(theta), z])
    side_n = np.column_stack([np.cos(theta), np.sin(theta), np.zeros(ns)])
    rt = radius * np.sqrt(rng.uniform(0, 1, n - ns))
    a = rng.uniform(0, 2 * np.pi, n - ns)
    top = np.column_stack([rt * np.cos(a), rt * np.sin(a), np.full(n - ns, height)])
    xyz = np.vstack([side, top]) + rng.normal(0, noise, (n, 3))
    normals = np.vstack([side_n, np.tile(UP, (n - ns, 1))]) + rng.normal(0, 0.04, (n, 3))
    return xyz, normals / np.linalg.norm(normals, axis=1, keepdims=True)


def test_the_trimmed_circle_sets_local_departures_aside_and_keeps_a_changing_radius():
    rng = np.random.default_rng(3)
    theta = rng.uniform(-1.5, 1.5, 1000)
    z = rng.uniform(0.0, 0.4, 1000)
    r = np.full(1000, 0.25)
    r[:150] *= 1.0 + rng.uniform(0.3, 0.8, 150)  # 15 % on root lobes and splinters
    girth = np.column_stack([r * np.cos(theta), r * np.sin(theta), z]) + rng.normal(0, 0.003, (1000, 3))
    cone = girth.copy()
    cone[:, :2] = np.column_stack([np.cos(theta), np.sin(theta)]) * (0.25 * (1.0 - 1.2 * z))[:, None]  # 0.25 -> 0.13
    labels = np.repeat([0, 1], 1000)
    vecs = np.repeat(AXIS_Z, 2, axis=0)
    pts = np.vstack([girth, cone])
    radius, rms = circle_fit(pts, labels, vecs, 2)
    t_radius, t_rms = trimmed_circle_fit(pts, labels, vecs, 2)
    assert rms[0] > 0.1  # one circle through all of it: the lobes put the stump out of the limit (0.06)
    assert t_rms[0] < 0.03 and t_radius[0] == pytest.approx(0.25, abs=0.01)  # the girth most of it lies on
    # a radius that changes with height stays off any one circle (the axial test, not this, rules out an
    # ellipsoid's section: an arc of an ellipse fits a circle within a few per cent)
    assert t_rms[1] > 0.1 and t_rms[1] > 0.7 * rms[1]


@pytest.mark.parametrize("seed", [0, 1])
def test_a_flared_stump_is_a_cylinder_and_rounded_boulders_still_are_not(seed):
    rng = np.random.default_rng(seed)
    stump = _flared_stump(rng, 1000, radius=rng.uniform(0.15, 0.35), height=rng.uniform(0.2, 0.5), lobe_share=0.15)
    parts = [stump]
    for i, radii in enumerate([(0.6, 0.5, 0.35), (0.3, 0.3, 0.5), (0.4, 0.38, 0.37)]):
        v = rng.normal(size=(6000, 3))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        v = v[(v[:, 0] > -0.2) & (v[:, 2] > -0.3)][:1500]
        nrm = v / np.asarray(radii)
        parts.append((v * radii + [3.0 * (i + 1), 0.0, 0.0], nrm / np.linalg.norm(nrm, axis=1, keepdims=True)))
    xyz = np.vstack([p[0] for p in parts])
    normals = np.vstack([p[1] for p in parts])
    clusters = np.concatenate([np.full(len(p[0]), i) for i, p in enumerate(parts)])
    t = cluster_table(clusters, xyz=xyz, height=xyz[:, 2] - xyz[:, 2].min(), normals=normals, up=UP,
                      plane=xyz[:, :2], pairs=np.zeros((0, 2), np.int64), color=None, weights=None, spacing=0.01,
                      steep_angle=np.radians(50.0))
    assert t["trimmed_axial"][0] < T.max_round_axial and t["trimmed_circle_rms"][0] < T.max_circle_rms
    assert failing(t, T)["cylinder"].tolist() == [True, False, False, False]
