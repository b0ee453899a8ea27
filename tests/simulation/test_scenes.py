"""Scene geometry: terrain, rocks resting in it, hard soil, colours, determinism."""

import numpy as np
import pytest

from rocksight.simulation import Semantic, preset_spec
from rocksight.simulation.materials import LITHOLOGIES, chromaticity
from rocksight.simulation.noise import NoiseField
from rocksight.simulation.scenes import Heightfield, build_scene

SPEC = preset_spec("S1").replace(extent=(5.0, 5.0), n_trees=(1, 1), n_hard_soil=(2, 2), n_gravel_piles=(1, 1),
                                 trees_inside=1.0)


@pytest.fixture(scope="module")
def scene():
    return build_scene(np.random.default_rng(7), SPEC)


def test_heightfield_matches_its_grid():
    z = np.random.default_rng(0).normal(size=(5, 6))
    hf = Heightfield(-1.0, 2.0, 0.5, z)
    nodes = hf.grid_points()
    np.testing.assert_allclose(hf.height(nodes[:, :2]), nodes[:, 2], atol=1e-12)
    # linear inside each triangle: the midpoint of a cell diagonal is the mean of its ends
    mid = np.array([[-1.0 + 0.25, 2.0 + 0.25]])
    assert hf.height(mid)[0] == pytest.approx(0.5 * (z[0, 0] + z[1, 1]))


def test_faces_and_classes(scene):
    assert scene.faces.shape[1] == 3 and scene.faces.max() < len(scene.vertices)
    assert len(scene.face_semantic) == len(scene.faces) == len(scene.face_normals)
    for cls in (Semantic.SOIL, Semantic.ROCK, Semantic.HARD_SOIL, Semantic.VEGETATION, Semantic.TRUNK,
                Semantic.GRAVEL):
        assert (scene.face_semantic == cls).any(), cls
    rock = scene.face_semantic == Semantic.ROCK
    assert (scene.face_instance[rock] >= 0).all() and (scene.face_instance[~rock] == -1).all()
    ids = np.unique(scene.face_instance[rock])
    np.testing.assert_array_equal(ids, np.arange(len(scene.rocks)))
    assert scene.vertex_albedo.min() > 0 and scene.vertex_albedo.max() < 1
    np.testing.assert_allclose(np.linalg.norm(scene.face_normals, axis=1), 1.0, atol=1e-6)


def test_rocks_are_partly_buried_not_floating(scene):
    rock = scene.face_semantic == Semantic.ROCK
    for r in scene.rocks:
        faces = scene.faces[rock & (scene.face_instance == r["id"])]
        v = scene.vertices[np.unique(faces)]
        above = v[:, 2] - scene.terrain.height(v[:, :2])
        assert above.min() < -0.005, r  # some of the rock is below the ground
        assert above.max() > 0.05, r  # and it sticks out


def test_hard_soil_is_flat_raised_crust(scene):
    hard = scene.face_semantic == Semantic.HARD_SOIL
    centroid = scene.vertices[scene.faces[hard]].mean(axis=1)
    above = centroid[:, 2] - scene.terrain.height(centroid[:, :2])
    visible = above > 0  # the patch mesh dips under the soil outside its outline
    assert visible.mean() > 0.5
    assert np.median(scene.face_normals[hard][visible, 2]) > 0.9  # flat
    assert 0.005 < np.median(above[visible]) < 0.1  # a few cm proud of the soil


def test_soil_like_rock_knob_sets_soil_chromaticity():
    spec = SPEC.replace(soil_color=(0.3, 0.22, 0.15), soil_rock_similarity=1.0, lithologies=("basalt",),
                        lithologies_per_scene=(1, 1))
    sc = build_scene(np.random.default_rng(1), spec)
    rock = np.array(LITHOLOGIES["basalt"].albedo) * np.array(sc.info["rock_tint"])  # the scene's basalt
    np.testing.assert_allclose(chromaticity(np.array(sc.info["soil_albedo"])), chromaticity(rock), atol=1e-9)
    far = build_scene(np.random.default_rng(1), spec.replace(soil_rock_similarity=0.0))
    np.testing.assert_allclose(far.info["soil_albedo"], (0.3, 0.22, 0.15))


def test_build_is_deterministic(scene):
    again = build_scene(np.random.default_rng(7), SPEC)
    np.testing.assert_array_equal(again.vertices, scene.vertices)
    np.testing.assert_array_equal(again.vertex_albedo, scene.vertex_albedo)
    other = build_scene(np.random.default_rng(8), SPEC)
    assert other.n_faces != scene.n_faces or not np.array_equal(other.vertices, scene.vertices)


def test_noise_field_statistics():
    f = NoiseField.random(np.random.default_rng(0), 0.5, dim=3, octaves=3)
    x = np.random.default_rng(1).uniform(-20, 20, (50000, 3))
    v = f(x)
    assert abs(v.mean()) < 0.1 and 0.8 < v.std() < 1.2
    np.testing.assert_array_equal(v, f(x))
    # smooth: nearby points have close values, far ones do not
    near = f(x + 0.005)
    assert np.corrcoef(v, near)[0, 1] > 0.98
