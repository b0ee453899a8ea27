"""Issue 9's field confusers: scree fans with boulders on them, fallen logs, soil mounds (presets scree, forest)."""

import numpy as np
import pytest

from rocksight.simulation import PRESETS, Semantic, preset_spec
from rocksight.simulation.scenes import build_scene


def test_paper_presets_draw_nothing_new():
    """The confuser knobs are off in S1-S3: their scenes are the ones every figure so far was measured on
    (face count and vertex / albedo sums pinned from the code before the confusers existed)."""
    pinned = {"S1": (200745, 400830.4651520181, 120481.07529602572),
              "S2": (419247, 373927.66594797163, 267982.9907020945)}
    for name, (faces, vsum, asum) in pinned.items():
        scene = build_scene(np.random.default_rng(3), preset_spec(name))
        assert scene.n_faces == faces
        assert float(scene.vertices.sum()) == vsum
        assert float(scene.vertex_albedo.astype(np.float64).sum()) == asum
        assert not scene.info["scree_fans"] and not scene.info["logs"] and not scene.info["soil_mounds"]


def _areas_normals(scene, faces):
    tri = scene.vertices[scene.faces[faces]]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    return area, scene.face_normals[faces]


@pytest.fixture(scope="module")
def scree_scene():
    spec = preset_spec("scree").replace(n_scree_fans=(1, 1), scree_boulders=(3, 3), n_rocks=(2, 3),
                                        n_gravel_piles=(0, 0), n_shrubs=(0, 0), n_trees=(0, 0), grass_density=0.0)
    stand = np.array([[-2.5, -2.0], [0.0, -3.0], [2.5, -2.0]])
    return build_scene(np.random.default_rng(5), spec, keep_clear_xy=stand), spec, stand


def test_scree_fan_lies_at_its_angle_of_repose(scree_scene):
    scene, spec, stand = scree_scene
    (fan,) = scene.info["scree_fans"]
    assert spec.scree_repose_deg[0] <= fan["slope_deg"] <= spec.scree_repose_deg[1]
    assert fan["stones"] > 2000 and fan["boulders"] == 3
    # the bed of fines (gravel class, up-facing grid) slopes at the repose angle where it stands clear of
    # the terrain: area-weighted median slope within 6 deg of it (lumps and the lobed toe spread it)
    bed = np.flatnonzero((scene.face_semantic == Semantic.GRAVEL) & (scene.face_material == 7))
    area, nrm = _areas_normals(scene, bed)
    centre = scene.vertices[scene.faces[bed]].mean(axis=1)
    raised = centre[:, 2] - scene.terrain.height(centre[:, :2]) > 0.3
    slope = np.degrees(np.arccos(np.clip(nrm[raised, 2], -1, 1)))
    order = np.argsort(slope)
    median = slope[order][np.searchsorted(np.cumsum(area[raised][order]), 0.5 * area[raised].sum())]
    assert abs(median - fan["slope_deg"]) < 6.0
    # its apex lies away from the robot, and its toe stops short of every stand point
    apex = np.asarray(fan["apex"])
    assert apex @ (-stand.mean(axis=0)) > 0
    gravel = scene.vertices[scene.faces[bed]].reshape(-1, 3)
    high = gravel[gravel[:, 2] - scene.terrain.height(gravel[:, :2]) > 0.02]
    assert np.min(np.hypot(*(high[:, None, :2] - stand[None]).transpose(2, 0, 1))) > 0.7


def test_boulders_rest_on_the_scree_and_are_rock(scree_scene):
    scene, _, _ = scree_scene
    rock_v = scene.vertices[scene.faces[scene.face_semantic == Semantic.ROCK]].reshape(-1, 3)
    on_fan = [r for r in scene.rocks if r["center"][2] > float(scene.terrain.height(np.array([r["center"][:2]]))[0]) + 0.2]
    assert len(on_fan) >= 3  # the three boulders sit well above the terrain: on the fan
    for r in on_fan:
        v = rock_v[np.hypot(rock_v[:, 0] - r["center"][0], rock_v[:, 1] - r["center"][1]) < 0.5 * max(r["size"])]
        assert len(v) > 0 and np.ptp(v[:, 2]) > 0.2 * r["size"][2]


@pytest.fixture(scope="module")
def forest_scene():
    spec = preset_spec("forest").replace(extent=(10.0, 10.0), n_logs=(3, 3), log_radius=(0.08, 0.3),
                                         log_length=(1.5, 4.0), n_soil_mounds=(3, 3),
                                         soil_mound_max_slope_deg=33.0, soil_mound_clods=(0.003, 0.008), n_trees=(1, 1),
                                         n_shrubs=(2, 2), n_rocks=(2, 3), grass_density=0.5, meadow_cover=0.0)
    return build_scene(np.random.default_rng(2), spec), spec


def test_logs_lie_on_the_ground(forest_scene):
    scene, spec = forest_scene
    logs = scene.info["logs"]
    assert len(logs) == 3
    trunk = scene.vertices[scene.faces[scene.face_semantic == Semantic.TRUNK]].reshape(-1, 3)
    for log in logs:
        axis = np.array([np.cos(log["yaw"]), np.sin(log["yaw"])])
        d = trunk[:, :2] - [log["x"], log["y"]]
        along, across = d @ axis, d @ np.array([-axis[1], axis[0]])
        mine = (np.abs(along) < 0.5 * log["length"] - 0.05) & (np.abs(across) < 1.2 * log["radius"])
        body = trunk[mine]
        # lying: its principal axis is within 10 deg of horizontal, and about that axis its vertices spread
        # like a circle's (std of z about the axis line r / sqrt 2; branch stubs add a little), not a trunk's
        c = body - body.mean(axis=0)
        axis3 = np.linalg.svd(c, full_matrices=False)[2][0]
        assert abs(axis3[2]) < np.sin(np.radians(10.0))
        t = c @ axis3
        assert np.std(c[:, 2] - t * axis3[2]) < 0.95 * log["radius"]
        # a straight rigid log touches the ground somewhere (over hollows it bridges them)
        above = body[:, 2] - scene.terrain.height(body[:, :2])
        assert np.min(above) < 0.3 * log["radius"] + 0.03
        assert np.ptp(along[mine]) > 0.8 * log["length"]


def test_soil_mounds_are_smooth_soil_domes(forest_scene):
    scene, spec = forest_scene
    mounds = scene.info["soil_mounds"]
    assert len(mounds) == 3
    soil = np.flatnonzero(scene.face_semantic == Semantic.SOIL)
    area, nrm = _areas_normals(scene, soil)
    centre = scene.vertices[scene.faces[soil]].mean(axis=1)
    rise = centre[:, 2] - scene.terrain.height(centre[:, :2])
    for m in mounds:
        near = np.hypot(centre[:, 0] - m["x"], centre[:, 1] - m["y"]) < 1.3 * m["radius"]
        assert spec.soil_mound_height[0] - 0.02 < rise[near].max() < m["height"] + 0.03
        # smooth: 95 % of its 3 cm facets under 55 deg (dome plus clods), their area-weighted mean under 38 deg
        up = near & (rise > 0.02)
        slope = np.degrees(np.arccos(np.clip(nrm[up, 2], -1, 1)))
        order = np.argsort(slope)
        assert slope[order][np.searchsorted(np.cumsum(area[up][order]), 0.95 * area[up].sum())] < 55.0
        assert np.average(slope, weights=area[up]) < 38.0


def test_presets_listed():
    assert "scree" in PRESETS and "forest" in PRESETS


@pytest.mark.parametrize("max_slope", [28.0, 40.0])
def test_soil_mound_flanks_keep_under_their_steepest_slope(max_slope):
    spec = preset_spec("forest").replace(extent=(8.0, 8.0), n_logs=(0, 0), n_soil_mounds=(3, 3), n_trees=(0, 0),
                                         n_shrubs=(0, 0), n_rocks=(1, 2), soil_mound_max_slope_deg=max_slope,
                                         grass_density=0.0, meadow_cover=0.0)
    scene = build_scene(np.random.default_rng(4), spec)
    mounds = scene.info["soil_mounds"]
    assert mounds
    for m in mounds:  # the raised cosine's steepest flank, pi H / 2 R (before the crown's small shift)
        assert 0.5 * np.pi * m["height"] / m["radius"] <= np.tan(np.radians(max_slope)) + 1e-9


def test_talus_blocks_sink_into_the_scree_by_their_burial():
    """The talus preset's knob: the same draws with 40 % instead of 5 % of each block's height sunk leave the
    blocks on the fan standing out of it by 0.6 / 0.95 of what they did."""
    assert "talus" in PRESETS
    spec = preset_spec("talus").replace(n_scree_fans=(1, 1), scree_boulders=(4, 4), n_rocks=(2, 2),
                                        n_gravel_piles=(0, 0), n_shrubs=(0, 0), n_trees=(0, 0), grass_density=0.0)
    assert 20.0 <= spec.scree_repose_deg[0] and spec.scree_boulder_size[1] >= 1.5
    stand = np.array([[-2.5, -2.0], [0.0, -3.0], [2.5, -2.0]])
    heights = {}
    for burial in (0.05, 0.4):
        scene = build_scene(np.random.default_rng(7), spec.replace(scree_boulder_burial=(burial, burial + 1e-4)),
                            keep_clear_xy=stand)
        (fan,) = scene.info["scree_fans"]
        assert spec.scree_repose_deg[0] <= fan["slope_deg"] <= spec.scree_repose_deg[1] and fan["boulders"] == 4
        heights[burial] = np.array([r["height_above_ground"] for r in scene.rocks[:4]])  # the fan comes first
    ratio = heights[0.4] / heights[0.05]
    assert np.all(ratio < 0.85) and np.all(ratio > 0.4)
    with pytest.raises(ValueError):
        spec.replace(scree_boulder_burial=(0.5, 1.0))
