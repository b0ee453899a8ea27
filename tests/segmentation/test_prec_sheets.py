"""Loose material at its angle of repose (issue 9's precision): the scree sheet taken out of a cluster that holds
the boulders resting on it, and the heap test's slope band (off by default), on made-up clusters."""

import dataclasses

import numpy as np
import pytest

from rocksight.segmentation.decision import failing, split_loose_sheets

from tests.segmentation.test_decision import BOULDER, T, table, variant

UP = np.array([0.0, 0.0, 1.0])


def _sheet(rng, slope_deg, width=2.6, length=2.0, grain=0.02, spacing=0.025):
    """Points on a plane rising at ``slope_deg`` along +y, ``width`` along x, ``length`` up the slope, with
    grain-scale relief (stones: std ``grain``)."""
    x, y = np.meshgrid(np.arange(-width / 2, width / 2, spacing), np.arange(0.0, length, spacing))
    x, y = x.ravel() + rng.uniform(-0.4, 0.4, x.size) * spacing, y.ravel()
    z = np.tan(np.radians(slope_deg)) * y + grain * rng.standard_normal(x.size)
    return np.column_stack([x, y, z])


def _boulder(rng, centre, radius, spacing=0.025):
    """The upper half of a sphere of ``radius`` standing on ``centre`` (x, y, z of its base)."""
    n = int(2 * np.pi * radius**2 / spacing**2)
    d = rng.standard_normal((n, 3))
    d[:, 2] = np.abs(d[:, 2])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.asarray(centre) + radius * d + 0.005 * rng.standard_normal((n, 3))


def _split(xyz, clusters, **kw):
    args = dict(slope_band=(25.0, 42.0), min_width=1.0, min_body_points=100.0)
    args.update(kw)
    return split_loose_sheets(clusters, xyz=xyz, up=UP, plane=xyz[:, :2], **args)


def test_scree_sheet_leaves_the_boulders_on_it():
    rng = np.random.default_rng(0)
    sheet = _sheet(rng, 33.0)
    rise = np.tan(np.radians(33.0))
    boulders = [_boulder(rng, (x, y, rise * y), r) for x, y, r in ((-0.6, 0.8, 0.35), (0.7, 1.3, 0.3))]
    boulders = [p[p[:, 2] > rise * p[:, 1]] for p in boulders]  # the part above the sheet (the rest is buried)
    xyz = np.vstack([sheet] + boulders)
    is_rock = np.r_[np.zeros(len(sheet), bool), np.ones(sum(map(len, boulders)), bool)]
    # a second cluster: a rock dome on flat ground, 1.2 m wide (its own fit has a flat top: never a sheet)
    dome = _boulder(rng, (5.0, 0.0, 0.0), 0.6)
    xyz = np.vstack([xyz, dome])
    clusters = np.r_[np.zeros(len(is_rock), np.int64), np.ones(len(dome), np.int64)]
    out, n = _split(xyz, clusters)
    assert n == 1
    kept = out[: len(is_rock)] == 0
    assert np.mean(kept[~is_rock]) < 0.03  # the sheet has left the cluster
    # the boulders stay rock, all but the part of their foot within the sheet's band (3 sigma of ~2 cm)
    assert np.mean(kept[is_rock]) > 0.85
    assert (out[len(is_rock):] == 1).all()  # the dome is untouched


@pytest.mark.parametrize("case", ["flat", "steep", "narrow", "no_bodies", "off"])
def test_what_is_not_a_loose_sheet_with_rocks_on_it(case):
    rng = np.random.default_rng(1)
    slope = {"flat": 8.0, "steep": 55.0}.get(case, 33.0)
    narrow = case == "narrow"  # a rock's inclined facet under a metre across, a cobble on it
    sheet = _sheet(rng, slope, width=0.8 if narrow else 2.6, length=0.9 if narrow else 2.0)
    rise = np.tan(np.radians(slope))
    y0, r = (0.45, 0.2) if narrow else (1.0, 0.3)
    body = _boulder(rng, (0.0, y0, rise * y0), r)
    parts = [sheet] if case == "no_bodies" else [sheet, body[body[:, 2] > rise * body[:, 1]]]
    xyz = np.vstack(parts)
    clusters = np.zeros(len(xyz), np.int64)
    out, n = _split(xyz, clusters, min_width=0.0 if case == "off" else 1.0)
    assert n == 0 and np.array_equal(out, clusters)


def test_heap_slope_band_catches_a_scree_row_not_a_boulder():
    # a patch of scree seen from below: every normal 30-58 deg from up (no flat part, no steep flank), but
    # the grains' scatter puts 30 % of them beyond the steep angle, so the whole-heap test misses it
    scree = variant(steep_share=0.3, slope_median_deg=41.0, slope_p10_deg=30.0, slope_p90_deg=58.0, h05=0.04,
                    h90=0.4)
    rock = variant(h05=0.04, h90=0.4)  # a boulder: flat top and steep flanks (10th 15 deg, 90th 80 deg)
    t = table(BOULDER, scree, rock)
    assert not failing(t, T)["heap"].any()  # the band off (DecisionThresholds' own default)
    on = dataclasses.replace(T, heap_band_min_slope=25.0, heap_band_max_slope=62.0)
    assert failing(t, on)["heap"].tolist() == [False, True, False]
    narrow = dataclasses.replace(on, heap_band_min_width=1.5)  # the row is 1 m wide: a rock's one inclined facet
    assert not failing(t, narrow)["heap"].any()
    far = table(variant(steep_share=0.3, slope_median_deg=41.0, slope_p10_deg=30.0, slope_p90_deg=58.0, h05=0.3,
                        h90=0.4))  # ... clear of the ground: a rock's facet above cut-off flanks
    assert not failing(far, on)["heap"].any()
