"""Talus (issue 9's recall on loose slopes): blocks partly sunk in a scree sheet whose surface one quadric does
not follow stay rock when the sheet is taken out (``split_loose_sheets`` measures bodies against the sheet's
local planes), on made-up clusters with known truth."""

import numpy as np
import pytest

from rocksight.segmentation.decision import LOCAL_SHEET_MIN_POINTS, _stands_out_locally, split_loose_sheets

UP = np.array([0.0, 0.0, 1.0])
SLOPE = 32.0


def _surface(x, y):
    """A fan at SLOPE deg along +y with lobes and lumps a quadric cannot follow (6 cm, 1.6-2.2 m wavelengths)."""
    return np.tan(np.radians(SLOPE)) * y + 0.06 * np.sin(2 * np.pi * x / 1.6) + 0.05 * np.cos(2 * np.pi * y / 2.2)


def _talus(seed, burial=0.4, grain=0.012, spacing=0.025):
    """(xyz, is_rock): a 3.2 x 2.6 m scree sheet (grain relief ``grain`` m) with four blocks of 0.5-0.7 m sunk
    ``burial`` of their height into it, only their parts above the sheet seen."""
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.arange(-1.6, 1.6, spacing), np.arange(0.0, 2.6, spacing))
    x, y = x.ravel() + rng.uniform(-0.4, 0.4, x.size) * spacing, y.ravel()
    sheet = np.column_stack([x, y, _surface(x, y) + grain * rng.standard_normal(x.size)])
    blocks = []
    for bx, by, r in ((-1.0, 0.7, 0.3), (0.3, 0.9, 0.25), (1.1, 1.8, 0.35), (-0.4, 1.9, 0.28)):
        n = int(4 * np.pi * r**2 / spacing**2)
        d = rng.standard_normal((n, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        c = np.array([bx, by, _surface(np.array([bx]), np.array([by]))[0] + r * (1 - 2 * burial)])
        p = c + r * d * np.array([1.0, 1.0, 0.8]) + 0.004 * rng.standard_normal((n, 3))
        p = p[p[:, 2] > _surface(p[:, 0], p[:, 1]) + 0.01]  # the part above the sheet (the rest is buried)
        p = p[(p - c)[:, 1] < 0.6 * r]  # seen from below: the far side is out of view
        blocks.append(p)
    # the sheet under the blocks is hidden by them
    under = np.zeros(len(sheet), bool)
    for p in blocks:
        c = p[:, :2].mean(axis=0)
        under |= np.hypot(*(sheet[:, :2] - c).T) < 0.8 * np.ptp(p[:, 0]) / 2
    xyz = np.vstack([sheet[~under]] + blocks)
    is_rock = np.r_[np.zeros(int((~under).sum()), bool), np.ones(sum(map(len, blocks)), bool)]
    return xyz, is_rock


def _split(xyz, **kw):
    clusters = np.zeros(len(xyz), np.int64)
    return split_loose_sheets(clusters, xyz=xyz, up=UP, plane=xyz[:, :2], slope_band=(25.0, 42.0), min_width=1.0,
                              min_body_points=100.0, **kw)


@pytest.mark.parametrize("seed", [0, 1])
def test_sunk_blocks_stay_rock_where_one_quadric_misses_the_sheet(seed):
    xyz, is_rock = _talus(seed)
    out, n = _split(xyz)
    assert n == 1
    kept = out == 0
    assert np.mean(kept[is_rock]) > 0.8  # the blocks, all but their feet within the grains' scatter
    assert np.mean(kept[~is_rock]) < 0.02  # the sheet has left
    # the quadric alone (no local planes: the session-6 rule) lets the sheet take the blocks' lower parts
    old, n_old = _split(xyz, sheet_tile=0.0)
    assert n_old == 1
    assert np.mean(old[is_rock] == 0) < np.mean(kept[is_rock]) - 0.1


def test_which_clusters_split_is_unchanged_by_the_local_planes():
    # two clusters in one call: a talus (split, its bodies measured against the local planes when they are on) and
    # a sheet with no boulders beside it (no bodies: left to the decision); the quadric alone decides which split,
    # and the local planes touch only the split cluster's points
    talus, is_rock = _talus(0)
    bare, bare_rock = _talus(2)
    bare = bare[~bare_rock] + [6.0, 0.0, 0.0]
    xyz = np.vstack([talus, bare])
    clusters = np.r_[np.zeros(len(talus), np.int64), np.ones(len(bare), np.int64)]
    for tile in (0.0, 1.0):
        out, n = split_loose_sheets(clusters, xyz=xyz, up=UP, plane=xyz[:, :2], slope_band=(25.0, 42.0),
                                    min_width=1.0, min_body_points=100.0, sheet_tile=tile)
        assert n == 1
        assert (out[len(talus):] == 1).all()
        assert np.mean(out[:len(talus)][~is_rock] == -1) > 0.98


def test_stands_out_locally_on_a_tilted_plane_with_a_step():
    rng = np.random.default_rng(3)
    uv = rng.uniform(0.0, 2.0, (4000, 2))
    r = 0.1 * uv[:, 0] - 0.05 * uv[:, 1] + 0.01 * rng.standard_normal(4000)  # a plane per tile, 1 cm scatter
    bump = np.hypot(*(uv - 0.5).T) < 0.15  # a body 8 cm proud in the first tile
    r[bump] += 0.08
    keep = ~bump | (rng.uniform(size=4000) < 0.5)  # the quadric's trimming left half the bump in
    has, out = _stands_out_locally(uv, r, keep, 3.0, 1.0)
    assert has.all()
    assert out[bump].mean() > 0.95 and out[~bump].mean() < 0.01
    # a tile holding fewer than LOCAL_SHEET_MIN_POINTS inliers has no plane: nothing stands out there
    sparse = np.r_[np.arange(LOCAL_SHEET_MIN_POINTS - 1)]
    has2, out2 = _stands_out_locally(uv[sparse] * 0.1, r[sparse], np.ones(len(sparse), bool), 3.0, 1.0)
    assert not has2.any() and not out2.any()
