"""The decision over the per-cluster feature table: each criterion on hand-made tables (one row that must
pass it, one that must fail it), and the table measured on made-up clusters."""

import numpy as np
import pytest

from rocksight.segmentation.decision import (COLUMNS, CRITERIA, DecisionThresholds, cluster_table, decide,
                                             failing, grains_unresolved, table_rows)

T = DecisionThresholds(min_protrusion=0.06, max_base_height=0.5, turn_limit_deg=20.0, ground_turn_deg=6.0,
                       max_cylinder_axial=0.08, min_cylinder_roundness=0.3, max_trunk_axis_angle=25.0,
                       min_trunk_slenderness=2.0, min_log_slenderness=3.5, min_steep_fraction=0.12, heap_min_slope=15.0,
                       heap_max_base_ratio=0.5, max_round_axial=0.012, max_circle_rms=0.06,
                       max_circle_noise=2.0, heap_max_color_overlap=0.5, swell_min_color_overlap=0.9,
                       swell_max_flank_slope=20.0)

# a boulder: 0.4 m high, 1 m wide, faces at every slope, a coherent surface
BOULDER = dict(points=2000.0, area=0.8, h05=0.02, rest_h05=0.02, h50=0.2, h90=0.38, height_extent=0.4, width=1.0, depth=0.8,
               tilt2_mean=0.45, top_share=0.4, steep_share=0.45, slope_median_deg=48.0, slope_p10_deg=15.0,
               slope_p90_deg=80.0, slope_flank_deg=40.0, slope_crown_deg=30.0, normal_eig1=0.5,
               normal_eig2=0.3, normal_eig3=0.2, normal_axis_up_deg=30.0, cylinder_axis_up_deg=60.0,
               facing=0.6, axis_length=0.8, cross_width=1.0, cross_depth=0.4, roundness=0.45, residual_rel=1.0,
               turn_median_deg=8.0, chroma_r=0.34, chroma_g=0.33, chroma_spread=0.01,
               trimmed_axial=0.04, trimmed_axis_up_deg=60.0, trimmed_length=0.7, trimmed_width=0.9,
               trimmed_roundness=0.45, trimmed_radius=0.5, trimmed_circle_rms=0.12,
               trimmed_circle_noise=10.0, ground_color_overlap=0.9)


def table(*rows):
    assert all(set(r) == set(COLUMNS) for r in rows)
    return {name: np.array([float(r[name]) for r in rows]) for name in COLUMNS}


def variant(**changes):
    return {**BOULDER, **changes}


def cylinder(axial, roundness, axis_up_deg, *, width, length):
    """The boulder with the normal structure of a cylinder: smallest normal eigenvalue ``axial``, the share
    ``roundness`` round the axis, the axis ``axis_up_deg`` from up, ``width`` across and ``length`` along it."""
    return variant(normal_eig3=axial, roundness=roundness, cylinder_axis_up_deg=axis_up_deg, cross_width=width,
                   axis_length=length)


# a gently sloping cluster with no steep part (a soil swell, a low slab's top): the boulder's slopes are steeper
GENTLE = dict(steep_share=0.02, slope_median_deg=10.0)

# criterion -> (a row that passes it, a row that fails it); each differs from the boulder only where it matters
CASES = {
    "not_protruding": (variant(h90=0.07), variant(h90=0.04)),  # a flat patch of rock-coloured soil
    "floating": (variant(h05=0.45, rest_h05=0.45), variant(h05=2.0, rest_h05=2.0, h50=2.3, h90=2.6)),  # a canopy 2 m up
    # an outcrop's upper tier, 1.2 m above the support surface but resting on a ledge (a raised island), rests;
    # a canopy 2 m above that ledge does not
    "floating_ledge": (variant(h05=1.2, rest_h05=0.03, h50=1.5, h90=1.9),
                       variant(h05=3.2, rest_h05=2.0, h50=3.5, h90=3.8)),
    "incoherent": (variant(turn_median_deg=19.0), variant(turn_median_deg=35.0)),  # grass, twigs
    # an upright trunk: normals perpendicular to a vertical axis and round it, 0.35 m wide, 2 m tall; a tall
    # boulder seen only from the side is as round, but wider than tall
    "cylinder": (cylinder(0.02, 0.55, 3.0, width=1.2, length=0.7),
                 cylinder(0.02, 0.55, 3.0, width=0.35, length=2.0)),
    # a log: a lying cylinder 8 x as long as wide; an elongated boulder lying down (2.7 : 1) is not one
    "cylinder_lying": (cylinder(0.03, 0.5, 83.0, width=0.4, length=1.07),
                       cylinder(0.01, 0.57, 85.0, width=0.19, length=1.58)),
    # a log with a branch stub: the whole cluster's normals fit no cylinder (0.15), three quarters of them one log
    # 3.9 x as long as wide; an elongated boulder whose flat top and two flanks fit one (2.7 : 1) is not a log
    "cylinder_trimmed": (variant(normal_eig3=0.15, trimmed_axial=0.01, trimmed_axis_up_deg=85.0, trimmed_length=1.1,
                                 trimmed_width=0.4, trimmed_roundness=0.5),
                         variant(normal_eig3=0.15, trimmed_axial=0.01, trimmed_axis_up_deg=85.0, trimmed_length=1.6,
                                 trimmed_width=0.41, trimmed_roundness=0.5)),
    # a long wall face: lying, 15 x as long as high, but flat (normals all one way); a log of that length is round
    "cylinder_faces": (cylinder(0.01, 0.02, 88.0, width=1.0, length=15.0),
                       cylinder(0.01, 0.5, 88.0, width=1.0, length=15.0)),
    # standing, the section does not matter: a strip of bark seen from one side is flat
    "cylinder_strip": (cylinder(0.02, 0.02, 8.0, width=0.44, length=0.8),
                       cylinder(0.02, 0.02, 8.0, width=0.44, length=2.3)),
    # a stump: standing, three quarters of it round at one radius (0.45 m across, 0.3 m tall: no slenderness);
    # a rounded boulder whose upright trimmed fit is as tight and round has a radius that changes with height
    "cylinder_stump": (variant(trimmed_axial=0.005, trimmed_axis_up_deg=8.0, trimmed_length=0.5, trimmed_width=0.6,
                               trimmed_roundness=0.9, trimmed_radius=0.32, trimmed_circle_rms=0.126,
                               trimmed_circle_noise=6.6),
                       variant(trimmed_axial=0.004, trimmed_axis_up_deg=2.0, trimmed_length=0.3, trimmed_width=0.45,
                               trimmed_roundness=0.55, trimmed_radius=0.24, trimmed_circle_rms=0.038,
                               trimmed_circle_noise=1.8)),
    # a small stump in a noisy scan: off its circle by 0.15 of its radius, but that is 1.6 x the ground's noise
    "cylinder_stumpnoisy": (variant(trimmed_axial=0.005, trimmed_axis_up_deg=2.0, trimmed_length=0.4,
                                    trimmed_width=0.3, trimmed_roundness=0.5, trimmed_radius=0.15,
                                    trimmed_circle_rms=0.15, trimmed_circle_noise=2.3),
                            variant(trimmed_axial=0.005, trimmed_axis_up_deg=2.0, trimmed_length=0.4,
                                    trimmed_width=0.3, trimmed_roundness=0.5, trimmed_radius=0.15,
                                    trimmed_circle_rms=0.15, trimmed_circle_noise=1.6)),
    # a boulder seen side-on with a standing trimmed fit round at one radius but not tight (0.023)
    "cylinder_stumploose": (variant(trimmed_axial=0.023, trimmed_axis_up_deg=9.0, trimmed_length=0.22,
                                    trimmed_width=0.38, trimmed_roundness=0.53, trimmed_radius=0.17,
                                    trimmed_circle_rms=0.039, trimmed_circle_noise=1.3),
                            variant(trimmed_axial=0.007, trimmed_axis_up_deg=9.0, trimmed_length=0.22,
                                    trimmed_width=0.38, trimmed_roundness=0.53, trimmed_radius=0.17,
                                    trimmed_circle_rms=0.039)),
    # a gravel heap at its angle of repose: no steep flank, mostly flank (median slope 30 deg) ...
    "heap": (variant(steep_share=0.03, slope_median_deg=6.0, tilt2_mean=0.97),  # ... a slab: flat top, short flanks
             variant(steep_share=0.03, slope_median_deg=30.0, tilt2_mean=0.75)),
    # ... with straight flanks (its lower flank no steeper than its crown by more than heap_max_steepening): a
    # rounded rock seen from above, its slope steepening from 20 deg at its crown to 45 deg down its flank, is not
    # loose material; a cone whose flank is 33 deg and whose crown is 28 deg is
    "heap_convex": (variant(steep_share=0.03, slope_median_deg=30.0, slope_flank_deg=45.0, slope_crown_deg=20.0),
                    variant(steep_share=0.03, slope_median_deg=30.0, slope_flank_deg=33.0, slope_crown_deg=28.0)),
    # ... of its ground's colour (a soil mound, the bed's own gravel): a low rounded rock of another colour than the
    # ground round it is not that ground's loose material
    "heap_colour": (variant(steep_share=0.03, slope_median_deg=30.0, ground_color_overlap=0.2),
                    variant(steep_share=0.03, slope_median_deg=30.0, ground_color_overlap=0.85)),
    # ... or of another colour but no rigid body: a mat of vegetation, far rougher than the ground
    "heap_colourmat": (variant(steep_share=0.03, slope_median_deg=30.0, ground_color_overlap=0.2, residual_rel=1.4),
                       variant(steep_share=0.03, slope_median_deg=30.0, ground_color_overlap=0.2, residual_rel=2.8)),
    # ... and a rock's top seen above flanks cut off clear of the ground is not loose material
    "heap_base": (variant(steep_share=0.03, slope_median_deg=30.0, h05=0.3),
                  variant(steep_share=0.03, slope_median_deg=30.0, h05=0.1)),
    # a swell of the ground: its colour (overlap 0.97) and no edge, its lower flank at 9 deg, nothing steep (soil
    # relief a stereo view's ground fit went under); a rock of the soil's colour has a foot steeper than that
    "ground_swell": (variant(**GENTLE, ground_color_overlap=0.97, slope_flank_deg=35.0),
                     variant(**GENTLE, ground_color_overlap=0.97, slope_flank_deg=9.0)),
    # ... and a low slab without an edge is kept when its colour is its own
    "ground_swell_colour": (variant(**GENTLE, ground_color_overlap=0.6, slope_flank_deg=9.0),
                            variant(**GENTLE, ground_color_overlap=0.95, slope_flank_deg=9.0)),
    # ... and so is a tilted slab of the soil's colour: its lower flank (on its top) is gentle, but its rim stands
    # steep (29 % of its normals beyond steep_angle); a swell has no steep part
    "ground_swell_rim": (variant(**{**GENTLE, "steep_share": 0.29}, ground_color_overlap=0.93, slope_flank_deg=5.5),
                         variant(**GENTLE, ground_color_overlap=0.93, slope_flank_deg=5.5)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_each_criterion_passes_one_row_and_fails_the_other(case):
    criterion = ("ground_swell" if case.startswith("ground_swell")
                 else case.split("_")[0] if case.startswith(("heap", "cylinder", "floating")) else case)
    good, bad = CASES[case]
    t = table(BOULDER, good, bad)
    fails = failing(t, T)
    assert fails[criterion].tolist() == [False, False, True]
    for other in CRITERIA:  # the rows differ only in what this criterion tests
        if other != criterion:
            assert not fails[other].any(), other
    keep, reason = decide(t, T)
    assert keep.tolist() == [True, True, False] and reason == [None, None, criterion]


def test_the_first_failing_criterion_is_the_reason_and_rows_are_json_ready():
    t = table(variant(h90=0.01, turn_median_deg=40.0), BOULDER)
    keep, reason = decide(t, T)
    assert reason == ["not_protruding", None]
    rows = table_rows(t, keep, reason, ids=np.array([4, 7]))
    assert [r["id"] for r in rows] == [4, 7] and rows[0]["keep"] is False and rows[1]["reason"] is None
    assert set(rows[0]) == set(COLUMNS) | {"id", "keep", "reason"}


def test_a_wide_old_trunk_is_a_cylinder_and_a_lying_block_is_not():
    """A 0.7 m trunk with its root flare, 3 m tall, is a cylinder; a wide low block (normals round a lying
    axis on its rounded edge, 1.6 : 1) is not; the same lying body at 5 : 1 (a log) is."""
    wide_trunk = variant(normal_eig3=0.04, roundness=0.5, cylinder_axis_up_deg=5.0, cross_width=0.7, axis_length=3.0)
    block = variant(normal_eig3=0.05, roundness=0.45, cylinder_axis_up_deg=80.0, cross_width=0.75, axis_length=1.2)
    log = variant(normal_eig3=0.05, roundness=0.45, cylinder_axis_up_deg=80.0, cross_width=0.3, axis_length=1.5)
    assert failing(table(wide_trunk, block, log), T)["cylinder"].tolist() == [True, False, True]


def test_heap_test_off_and_unmeasured_turn_never_fails():
    off = DecisionThresholds(**{**T.as_dict(), "min_steep_fraction": 0.0})
    heap = CASES["heap"][1]
    assert decide(table(heap), off)[0].tolist() == [True]
    assert decide(table(variant(turn_median_deg=np.nan)), T)[0].tolist() == [True]


def test_a_swell_of_unknown_colour_or_flank_is_kept_and_the_swell_test_can_be_off():
    swell = CASES["ground_swell"][1]
    unknown = [{**swell, "ground_color_overlap": np.nan}, {**swell, "slope_flank_deg": np.nan}]
    assert decide(table(*unknown), T)[0].tolist() == [True, True]  # no colour (or no ground round it): no evidence
    off = DecisionThresholds(**{**T.as_dict(), "swell_min_color_overlap": 1.0})
    assert decide(table(swell), off)[0].tolist() == [True]


def test_the_whole_heap_test_applies_only_where_the_grains_are_not_resolved():
    """A smooth rounded body at 25-30 deg with no steep flank is a heap at a field map's 1-2 cm resolution (its
    2 cm grains are under three steps), and one body at a close-range camera's 3 mm (grains there span seven
    steps: separate pebbles, not one smooth cluster); the slope band (scree seen in part) is not gated."""
    assert grains_unresolved(0.0095, 0.02) and grains_unresolved(0.007, 0.02)
    assert not grains_unresolved(0.003, 0.02) and not grains_unresolved(0.0053, 0.02)
    assert grains_unresolved(0.003, 0.0) and grains_unresolved(float("nan"), 0.02)  # off / spacing unknown
    dome = CASES["heap"][1]
    scree = variant(steep_share=0.3, slope_p10_deg=28.0, slope_median_deg=34.0, slope_p90_deg=55.0, width=1.5, h05=0.05)
    band = {"heap_band_min_slope": 25.0, "heap_band_max_slope": 62.0, "heap_band_min_width": 1.0}
    for spacing, dome_fails in ((0.012, True), (0.003, False), (float("nan"), True)):
        t = DecisionThresholds(**{**T.as_dict(), **band, "heap_grain_size": 0.02, "resolution": spacing})
        assert failing(table(dome, scree), t)["heap"].tolist() == [dome_fails, True], spacing
    off = DecisionThresholds(**{**T.as_dict(), "heap_grain_size": 0.0, "resolution": 0.003})
    assert failing(table(dome), off)["heap"].tolist() == [True]


def test_table_measures_a_cylinder_and_a_dome():
    rng = np.random.default_rng(0)
    # a vertical trunk: 0.3 m wide (visible half), 2 m tall, normals horizontal
    theta = rng.uniform(-np.pi / 2, np.pi / 2, 3000)
    z = rng.uniform(0, 2, 3000)
    trunk = np.column_stack([0.15 * np.cos(theta), 0.15 * np.sin(theta), z])
    trunk_n = np.column_stack([np.cos(theta), np.sin(theta), np.zeros(3000)])
    # a dome: a spherical cap of radius 0.5 m, slopes 0-40 deg (a heap's envelope)
    v = rng.normal(size=(3000, 3))
    v[:, 2] = np.abs(v[:, 2])
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    v = v[v[:, 2] >= np.cos(np.radians(40.0))][:1500]
    dome = 0.5 * v + [3.0, 0.0, -0.25]
    xyz = np.vstack([trunk, dome])
    normals = np.vstack([trunk_n, v])
    clusters = np.r_[np.zeros(3000, int), np.ones(len(v), int)]
    height = xyz[:, 2] - np.r_[np.zeros(3000), np.full(len(v), 0.0)]
    t = cluster_table(clusters, xyz=xyz, height=height, normals=normals, up=np.array([0.0, 0.0, 1.0]), plane=xyz[:, :2],
                      pairs=np.zeros((0, 2), np.int64), color=None, weights=None, spacing=0.01,
                      steep_angle=np.radians(50.0))
    assert t["tilt2_mean"][0] < 1e-12 and t["cylinder_axis_up_deg"][0] < 1.0
    # the trunk's normals turn evenly round its axis (half the uniform angles fall between 22.5 and 67.5 deg
    # of the two main directions); it is 1.8 m long along the axis and 0.3 m across
    assert 0.45 < t["roundness"][0] < 0.55 and 1.7 < t["axis_length"][0] < 1.95 and 0.25 < t["cross_width"][0] < 0.32
    assert t["facing"][1] < 0.1  # the dome's slopes face every way
    assert np.isnan(t["residual_rel"]).all()  # no residuals given
    assert 0.25 < t["width"][0] < 0.32 and 1.7 < t["height_extent"][0] < 1.95
    assert t["steep_share"][1] == 0 and 25 < t["slope_median_deg"][1] < 31  # median cos 0.883: 28 deg
    assert np.isnan(t["turn_median_deg"]).all() and np.isnan(t["chroma_r"]).all()  # no pairs, no colour
    assert t["points"].tolist() == [3000, len(v)] and t["area"][0] == pytest.approx(0.3)


def test_table_measures_a_facet_facing_one_way_and_roughness_against_the_ground():
    """A tilted plane (a rock's top facet at 30 deg) faces one way (facing 1); its residuals, 3 x the
    ground's, give residual_rel 3; a cylinder lying along x has its axis horizontal and is 5.7 x as long as wide: a log."""
    rng = np.random.default_rng(1)
    n = 2000
    uv = rng.uniform(-0.5, 0.5, (n, 2))
    tilt = np.radians(30.0)
    facet_n = np.tile([np.sin(tilt), 0.0, np.cos(tilt)], (n, 1))
    facet = np.column_stack([uv[:, 0] * np.cos(tilt), uv[:, 1], -uv[:, 0] * np.sin(tilt) + 0.3])
    phi = rng.uniform(0.0, np.pi, n)  # the upper half of a log of radius 0.1 m, 1.2 m long
    log_n = np.column_stack([np.zeros(n), np.cos(phi), np.sin(phi)])
    log = np.column_stack([rng.uniform(0.0, 1.2, n) + 3.0, 0.1 * np.cos(phi), 0.1 * np.sin(phi) + 0.1])
    xyz = np.vstack([facet, log])
    t = cluster_table(np.r_[np.zeros(n, int), np.ones(n, int)], xyz=xyz, height=xyz[:, 2],
                      normals=np.vstack([facet_n, log_n]), up=np.array([0.0, 0.0, 1.0]), plane=xyz[:, :2],
                      pairs=np.zeros((0, 2), np.int64), color=None, weights=None, spacing=0.01,
                      steep_angle=np.radians(50.0), residual=np.r_[np.full(n, 0.006), np.full(n, 0.002)],
                      ground_residual=0.002)
    assert t["facing"][0] == pytest.approx(1.0) and t["residual_rel"].tolist() == pytest.approx([3.0, 1.0])
    assert t["cylinder_axis_up_deg"][1] > 89.0 and t["normal_eig3"][1] < 1e-12
    assert 1.0 < t["axis_length"][1] < 1.1 and 0.17 < t["cross_width"][1] < 0.2 and 0.4 < t["roundness"][1] < 0.6
    assert failing(t, T)["cylinder"].tolist() == [False, True]


def test_percentiles_match_sorted_ranks_for_large_and_small_labels():
    """Selection (labels of >= _SELECT_MIN values) and sorting (the others) give numpy's lower quantiles, NaN last."""
    from rocksight.segmentation import decision as dm

    rng = np.random.default_rng(3)
    sizes = [dm._SELECT_MIN + 17, 5, 0, 1, 2 * dm._SELECT_MIN, 40]
    labels = rng.permutation(np.repeat(np.arange(len(sizes)), sizes))
    values = rng.normal(size=labels.size)
    values[rng.choice(labels.size, 50, replace=False)] = np.nan
    qs = (0.05, 0.5, 0.9)
    got = dm.percentiles(values, labels, qs, len(sizes))
    for g, n in enumerate(sizes):
        v = values[labels == g]
        if n == 0:
            assert np.isnan(got[:, g]).all()
            continue
        s = np.sort(v)  # NaN last, as the quantiles' ranks count them
        for j, q in enumerate(qs):
            expect = s[int(np.floor(q * (n - 1)))]
            assert (np.isnan(expect) and np.isnan(got[j, g])) or got[j, g] == expect
