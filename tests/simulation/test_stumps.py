"""Tree stumps (class trunk) in the forest preset and the river_bar preset's driftwood (issue 9's wood confusers)."""

import numpy as np
import pytest

from rocksight.simulation import PRESETS, Semantic, preset_spec
from rocksight.simulation.materials import Material
from rocksight.simulation.scenes import build_scene

SPEC = preset_spec("forest").replace(extent=(8.0, 8.0), n_stumps=(4, 4), n_logs=(1, 1), n_soil_mounds=(1, 1),
                                     n_trees=(1, 1), n_shrubs=(2, 2), n_rocks=(2, 3), grass_density=3.0)


@pytest.fixture(scope="module")
def scenes():
    return build_scene(np.random.default_rng(11), SPEC), build_scene(np.random.default_rng(11),
                                                                    SPEC.replace(n_stumps=(0, 0)))


def _near(scene, s, semantic, pad=0.05):
    faces = scene.faces_of(semantic)
    centre = scene.vertices[scene.faces[faces]].mean(axis=1)
    inside = np.hypot(centre[:, 0] - s["x"], centre[:, 1] - s["y"]) < s["radius"] * (1 + s["flare"]) + pad
    return faces[inside], centre[inside]


def test_stumps_stand_upright_in_the_ground_at_their_drawn_size(scenes):
    scene, _ = scenes
    stumps = scene.info["stumps"]
    assert len(stumps) == 4
    for s in stumps:
        assert SPEC.stump_diameter[0] <= 2 * s["radius"] <= SPEC.stump_diameter[1]
        assert SPEC.stump_height[0] <= s["height"] <= SPEC.stump_height[1]
        faces, centre = _near(scene, s, Semantic.TRUNK)
        ground = float(scene.terrain.height(np.array([[s["x"], s["y"]]]))[0])
        nrm = scene.face_normals[faces]
        side = np.abs(nrm[:, 2]) < 0.5
        radial = centre[side, :2] - [s["x"], s["y"]]
        # the side faces outward and stands: normals horizontal and away from the axis
        assert np.mean(np.einsum("ij,ij->i", nrm[side, :2], radial) > 0) > 0.9
        assert np.median(np.abs(nrm[side, 2])) < 0.15
        # its foot is sunk in the ground, its cut stands at the drawn height: the rim within the cut's tilt
        # (8 deg at most) of it, a broken top's splinters higher, a rotted top dished below it
        assert centre[:, 2].min() < ground
        rim = np.percentile(centre[:, 2], 99) - ground
        assert s["height"] - 0.15 * s["radius"] - 0.02 < rim < s["height"] + 0.7 * s["radius"] + 0.02
        cut = centre[nrm[:, 2] > 0.8, 2] - ground
        if s["kind"] == "sawn":
            assert abs(np.median(cut) - s["height"]) < 0.15 * s["radius"] + 0.02


def test_stumps_leave_every_other_draw_alone_and_no_blade_grows_through_one(scenes):
    with_stumps, without = scenes
    for semantic in (Semantic.SOIL, Semantic.ROCK, Semantic.GRAVEL, Semantic.HARD_SOIL):
        a, b = with_stumps.faces_of(semantic), without.faces_of(semantic)
        assert len(a) == len(b)
        assert np.array_equal(with_stumps.vertices[with_stumps.faces[a]], without.vertices[without.faces[b]])
    assert with_stumps.info["trees"] == without.info["trees"] and with_stumps.info["logs"] == without.info["logs"]
    assert "stumps" not in without.info  # the key exists only where stumps are asked for (S1-S3 meta unchanged)
    blades = with_stumps.faces_of(Semantic.VEGETATION)
    assert len(blades) < len(without.faces_of(Semantic.VEGETATION))  # the blades under the stumps went
    for s in with_stumps.info["stumps"]:
        faces, _ = _near(with_stumps, s, Semantic.VEGETATION, pad=-0.02)
        assert Material.GRASS not in with_stumps.face_material[faces]  # no grass inside


def test_river_bar_is_a_preset_of_grey_driftwood_and_cobbles():
    assert "river_bar" in PRESETS
    spec = preset_spec("river_bar")
    assert spec.log_weathering[0] >= 0.85 and spec.log_length[0] <= 0.5 and spec.scattered_gravel[0] >= 20
    scene = build_scene(np.random.default_rng(3), spec.replace(extent=(7.0, 7.0), n_rocks=(3, 3), n_logs=(3, 3)))
    assert len(scene.info["logs"]) == 3 and all(log["weathered"] >= 0.85 for log in scene.info["logs"])
    wood = scene.vertex_albedo[np.unique(scene.faces[scene.faces_of(Semantic.TRUNK)])]
    rock = scene.vertex_albedo[np.unique(scene.faces[scene.faces_of(Semantic.ROCK)])]
    # pale grey wood: its mean chromaticity within 0.05 of the rocks' (shape, not colour, must tell them apart)
    chroma = lambda a: (a / a.sum(axis=1, keepdims=True)).mean(axis=0)  # noqa: E731
    assert np.abs(chroma(wood) - chroma(rock)).max() < 0.05
