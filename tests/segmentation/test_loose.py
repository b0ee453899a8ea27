"""segmentation.loose: a sheet of resolved grains against one rock body, measured on synthetic surfaces."""

import numpy as np
import pytest

from rocksight.geometry.features import covariance_features
from rocksight.geometry.neighbors import radius_pairs
from rocksight.segmentation.loose import (
    LooseMaterial,
    lowpass_normals,
    pair_curvature,
)

SPACING = 0.015  # m, a field map's
RADIUS = 0.05  # m, the neighbourhood
NOISE = 0.003  # m, range noise along z


def _grid(rng, size, offset):
    n = int(size / SPACING)
    u, v = np.meshgrid(np.arange(n) * SPACING, np.arange(n) * SPACING)
    uv = np.column_stack([u.ravel(), v.ravel()]) + rng.uniform(-0.3, 0.3, (n * n, 2)) * SPACING
    return uv + offset


def _scene(seed=0):
    """Four parts side by side: 0 a gravel sheet at 30 deg (grains 4-9 cm), 1 a boulder (a half ellipsoid on the
    ground), 2 a smooth rock facet at 30 deg, 3 a flat slab top; and flat ground (-1) for the noise floor."""
    rng = np.random.default_rng(seed)
    tilt = np.tan(np.radians(30.0))
    parts, labels, base = [], [], []
    # 0: grains: spheres of radius 2-4.5 cm on a jittered 7 cm lattice, their tops over the inclined plane
    uv = _grid(rng, 1.2, (0.0, 0.0))
    cu, cv = np.meshgrid(np.arange(0.0, 1.25, 0.07), np.arange(0.0, 1.25, 0.07))
    centres = np.column_stack([cu.ravel(), cv.ravel()]) + rng.uniform(-0.015, 0.015, (cu.size, 2))
    r = rng.uniform(0.02, 0.045, len(centres))
    d2 = ((uv[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2)
    bump = np.sqrt(np.clip(r[None, :] ** 2 - d2, 0.0, None)).max(axis=1)
    z = uv[:, 0] * tilt + bump
    parts.append(np.column_stack([uv, z])); labels.append(np.zeros(len(uv), int)); base.append(bump)
    # 1: a boulder 0.6 x 0.5 m, 0.3 m high
    uv = _grid(rng, 0.7, (2.0, 0.0))
    e = ((uv[:, 0] - 2.35) / 0.3) ** 2 + ((uv[:, 1] - 0.35) / 0.25) ** 2
    inside = e < 1.0
    uv = uv[inside]
    z = 0.3 * np.sqrt(1.0 - e[inside])
    parts.append(np.column_stack([uv, z])); labels.append(np.ones(len(uv), int)); base.append(z)
    # 2: a smooth facet at 30 deg, as wide as the sheet
    uv = _grid(rng, 1.2, (3.5, 0.0))
    z = (uv[:, 0] - 3.5) * tilt
    parts.append(np.column_stack([uv, z])); labels.append(np.full(len(uv), 2)); base.append(np.linspace(0, 0.1, len(uv)))
    # 3: a flat slab top, 0.15 m up
    uv = _grid(rng, 1.0, (5.5, 0.0))
    parts.append(np.column_stack([uv, np.full(len(uv), 0.15)])); labels.append(np.full(len(uv), 3))
    base.append(np.linspace(0.0, 0.15, len(uv)))
    # ground
    uv = _grid(rng, 1.5, (0.0, 2.0))
    parts.append(np.column_stack([uv, np.zeros(len(uv))])); labels.append(np.full(len(uv), -1))
    base.append(np.zeros(len(uv)))
    xyz = np.concatenate(parts)
    xyz[:, 2] += rng.normal(0.0, NOISE, len(xyz))
    return xyz, np.concatenate(labels), np.concatenate(base)


def ground_turn(normals, pairs, support, sample=100_000):
    """Radians: the median angle between the normals of the support's neighbour pairs (an even sample of at most
    ``sample``), the noise floor of the normals' turn: RockSegmenter._thresholds' ground_turn_deg, which the
    segmenter hands LooseMaterial."""
    both = np.flatnonzero(support[pairs[:, 0]] & support[pairs[:, 1]])
    both = both[::max(1, both.size // sample)]
    cos = np.abs(np.einsum("ij,ij->i", normals[pairs[both, 0]], normals[pairs[both, 1]]))
    return float(np.median(np.arccos(np.clip(cos, 0.0, 1.0))))


@pytest.fixture(scope="module")
def scene():
    xyz, labels, height = _scene()
    feats = covariance_features(xyz, RADIUS)
    pairs = radius_pairs(xyz, RADIUS)
    return xyz, labels, height, feats.normals, pairs


def test_columns_tell_the_grains_from_one_body(scene):
    xyz, labels, height, normals, pairs = scene
    lm = LooseMaterial()
    t = lm.columns(labels, xyz=xyz, normals=normals, up=np.array([0.0, 0.0, 1.0]), pairs=pairs, height=height)
    gt = np.degrees(ground_turn(normals, pairs, labels < 0))
    # the sheet: low-passed at its 30 deg and nowhere steep, no net convexity, rougher than the ground
    assert t["lowpass_steep_share"][0] == pytest.approx(0.0, abs=0.02)
    assert 25.0 < t["lowpass_slope_deg"][0] < 36.0
    assert t["convexity"][0] < 0.5  # creases between the grains outweigh their tops: no one convex body
    assert t["turn_median_deg"][0] > 1.5 * gt
    # the boulder is one convex body (curvature ~ 1/0.3 m and more) with steep flanks at 0.3 m cells
    assert t["convexity"][1] > 1.5
    assert t["lowpass_steep_share"][1] > 0.15
    # the facet is as smooth as the ground; the slab is flat
    assert t["turn_median_deg"][2] < 1.2 * gt
    assert t["lowpass_slope_deg"][3] < 5.0
    fails = lm.failing(t, gt)
    assert fails.tolist() == [True, False, False, False]


def test_reject_keeps_the_decision_of_every_other_cluster(scene):
    xyz, labels, height, normals, pairs = scene
    lm = LooseMaterial()
    gt = np.degrees(ground_turn(normals, pairs, labels < 0))
    keep = np.array([True, True, True, False])
    reason = [None, None, None, "heap"]
    k2, r2 = lm.reject(labels, keep, reason, xyz=xyz, normals=normals, up=np.array([0.0, 0.0, 1.0]), pairs=pairs,
                       height=height, ground_turn_deg=gt)
    assert k2.tolist() == [False, True, True, False]
    assert r2 == ["loose", None, None, "heap"]
    assert reason == [None, None, None, "heap"]  # the caller's list is not changed
    off = LooseMaterial(cell=0.0).reject(labels, keep, reason, xyz=xyz, normals=normals, up=np.array([0.0, 0.0, 1.0]),
                                         pairs=pairs, height=height, ground_turn_deg=gt)
    assert off[0].tolist() == keep.tolist()
    # a sheet standing clear of the ground (its lowest points far above its 90th percentile's half) is not loose
    lifted = height + np.where(labels == 0, 1.0, 0.0)
    k3, _ = lm.reject(labels, keep, reason, xyz=xyz, normals=normals, up=np.array([0.0, 0.0, 1.0]), pairs=pairs,
                      height=lifted, ground_turn_deg=gt)
    assert k3.tolist() == keep.tolist()


def test_lowpass_normals_are_cell_planes():
    rng = np.random.default_rng(1)
    xyz = np.column_stack([rng.uniform(0, 1, 4000), rng.uniform(0, 1, 4000), np.zeros(4000)])
    xyz[:, 2] = 0.5 * xyz[:, 0]  # a plane of slope atan(0.5)
    labels = np.zeros(4000, int)
    labels[:5] = -1
    n, ok = lowpass_normals(xyz, labels, 0.25)
    assert not ok[:5].any() and ok[5:].all()
    slope = np.degrees(np.arccos(np.abs(n[ok, 2])))
    np.testing.assert_allclose(slope, np.degrees(np.arctan(0.5)), atol=1e-6)


def test_pair_curvature_sign_and_size():
    # a sphere of radius 0.5 seen from above: convex, (n_b - n_a) . d / |d|^2 = 1 / R exactly; its inside: concave
    rng = np.random.default_rng(2)
    p = rng.normal(size=(500, 3))
    p[:, 2] = np.abs(p[:, 2]) + 0.5
    p /= np.linalg.norm(p, axis=1)[:, None]
    pairs = np.column_stack([np.arange(0, 499), np.arange(1, 500)])
    up = np.array([0.0, 0.0, 1.0])
    kap, ok = pair_curvature(0.5 * p, p, up, pairs, 0.0)
    np.testing.assert_allclose(kap[ok], 2.0, rtol=1e-9)
    kap2, _ = pair_curvature(0.5 * p * np.array([1, 1, -1]), p * np.array([1, 1, -1]), up, pairs, 0.0)
    np.testing.assert_allclose(kap2, -2.0, rtol=1e-9)


def test_the_segmenter_builds_the_test_from_its_keys_and_has_it_off_by_default():
    from rocksight.segmentation.multimodal import RockSegmenter

    assert RockSegmenter().loose_grains.cell == 0.0  # off: the judged sets lose rocks with it on (loose.py)
    seg = RockSegmenter(loose_grain_cell=0.3, loose_grain_max_steep=0.1, loose_grain_max_convexity=0.4,
                        loose_grain_min_slope=10.0, loose_grain_min_turn_ratio=1.3, loose_grain_min_points=50,
                        steep_angle=np.radians(45.0), heap_max_base_ratio=0.4)
    assert seg.loose_grains == LooseMaterial(cell=0.3, steep_angle=np.radians(45.0), max_steep_share=0.1,
                                             max_convexity=0.4, min_slope_deg=10.0, min_turn_ratio=1.3,
                                             max_base_ratio=0.4, min_points=50)
