"""Issue 9's lost domes and kept stumps as our simulator now makes them: the domes preset's low rounded boulders
sunk past their equator, and the forest presets' leaning, split, flared stumps grown into litter."""

import numpy as np
import pytest

from rocksight.simulation import Semantic, preset_spec
from rocksight.simulation.scenes import build_scene

FOREST = preset_spec("forest").replace(extent=(8.0, 8.0), n_stumps=(5, 5), n_logs=(1, 1), n_soil_mounds=(1, 1),
                                       n_trees=(1, 1), n_shrubs=(2, 2), n_rocks=(2, 3), grass_density=3.0,
                                       stump_split=0.5, stump_tilt_deg=(5.0, 20.0), stump_collar=(0.05, 0.2))
PLAIN = FOREST.replace(stump_tilt_deg=(0.0, 0.0), stump_collar=(0.0, 0.0), stump_split=0.0,
                       stump_flare_gain=(1.0, 1.0))


@pytest.fixture(scope="module")
def domes():
    return build_scene(np.random.default_rng(0), preset_spec("domes"))


def _dome_flanks(scene, rock):
    """The visible part of a dome: its width across (m) and the 95th percentile of its faces' slope (deg)."""
    faces = np.flatnonzero(scene.face_instance == rock["id"])
    centre = scene.vertices[scene.faces[faces]].mean(axis=1)
    up = centre[:, 2] > scene.terrain.height(centre[:, :2]) + 0.01
    slope = np.degrees(np.arccos(np.clip(np.abs(scene.face_normals[faces[up], 2]), 0.0, 1.0)))
    width = float(np.hypot(*np.ptp(centre[up, :2], axis=0)))
    return width, float(np.percentile(slope, 95))


def test_domes_are_low_rounded_boulders_sunk_deep(domes):
    kinds = [r["kind"] for r in domes.rocks]
    assert kinds.count("dome") >= 0.5 * (kinds.count("dome") + kinds.count("loose"))
    flanks = []
    for r in domes.rocks:
        if r["kind"] != "dome":
            continue
        width, p95 = _dome_flanks(domes, r)
        # the visible part is 0.05-0.35 x as high as wide (a field team's dome: 0.15-0.4 with its buried edge)
        assert r["height_above_ground"] <= 0.35 * width
        flanks.append(p95)
    # many have no flank steeper than the heap test's steep angle (50 deg) anywhere but their last 5 %
    assert np.mean(np.array(flanks) <= 50.0) >= 0.3


def test_the_paper_presets_draw_no_dome():
    for name in ("S1", "S2", "S3"):
        assert preset_spec(name).dome_share == (0.0, 0.0)
    scene = build_scene(np.random.default_rng(3), preset_spec("S1"))
    assert "dome" not in {r["kind"] for r in scene.rocks}


@pytest.fixture(scope="module")
def forests():
    return build_scene(np.random.default_rng(5), FOREST), build_scene(np.random.default_rng(5), PLAIN)


def test_widened_stumps_keep_their_place_size_and_kind(forests):
    wide, plain = forests
    assert len(wide.info["stumps"]) == len(plain.info["stumps"]) == 5
    for a, b in zip(wide.info["stumps"], plain.info["stumps"]):
        for key in ("x", "y", "radius", "height", "kind", "weathered"):
            assert a[key] == b[key]
    # everything else in the scene is drawn as before (the widening has a stream of its own)
    rock_w, rock_p = wide.faces_of(Semantic.ROCK), plain.faces_of(Semantic.ROCK)
    np.testing.assert_array_equal(wide.vertices[wide.faces[rock_w]], plain.vertices[plain.faces[rock_p]])


def test_widened_stumps_lean_split_and_stand_in_litter(forests):
    wide, plain = forests
    stumps = wide.info["stumps"]
    assert all(5.0 <= s["lean_deg"] <= 20.0 for s in stumps)
    assert any(s["split"] for s in stumps)
    for s in stumps:
        r = s["radius"] * (1 + s["flare"])
        # the stump's top leans away from its foot by about height x tan(lean)
        faces = wide.faces_of(Semantic.TRUNK)
        centre = wide.vertices[wide.faces[faces]].mean(axis=1)
        near = np.hypot(centre[:, 0] - s["x"], centre[:, 1] - s["y"]) < r + 0.5
        top = centre[near][centre[near, 2] >= np.percentile(centre[near, 2], 90)]
        shift = float(np.hypot(top[:, 0].mean() - s["x"], top[:, 1].mean() - s["y"]))
        assert shift >= 0.3 * s["height"] * np.tan(np.radians(s["lean_deg"]))
        # litter and soil (class soil) rise round its foot, higher than the bare ground there
        soil = wide.faces_of(Semantic.SOIL)
        sc = wide.vertices[wide.faces[soil]].mean(axis=1)
        ring = np.hypot(sc[:, 0] - s["x"], sc[:, 1] - s["y"]) < r + 0.1
        rise = sc[ring, 2] - wide.terrain.height(sc[ring, :2])
        assert rise.max() >= 0.5 * s["collar"]
