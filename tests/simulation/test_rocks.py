"""rock_mesh: watertight, sized, centred, deterministic, roughness does what it says."""

import numpy as np
import pytest

from rocksight.simulation.rocks import rock_mesh


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_rock_is_watertight_and_sized(seed):
    size = (1.2, 0.8, 0.5)
    mesh = rock_mesh(np.random.default_rng(seed), size, subdivisions=4)
    assert mesh.is_watertight
    assert mesh.is_winding_consistent
    assert mesh.volume > 0  # outward normals
    np.testing.assert_allclose(mesh.extents, size, rtol=1e-9)
    np.testing.assert_allclose(mesh.bounds.mean(axis=0), 0.0, atol=1e-9)
    # a rock fills a good part of its box but is not a box
    box = np.prod(size)
    assert 0.25 * box < mesh.volume < 0.75 * box


def test_scalar_size_and_subdivisions():
    mesh = rock_mesh(np.random.default_rng(5), 0.3, subdivisions=3)
    np.testing.assert_allclose(mesh.extents, 0.3)
    assert len(mesh.faces) == 20 * 4**3


def test_deterministic_given_rng():
    a = rock_mesh(np.random.default_rng(7), 0.5)
    b = rock_mesh(np.random.default_rng(7), 0.5)
    c = rock_mesh(np.random.default_rng(8), 0.5)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    assert not np.allclose(a.vertices, c.vertices)


def _bump_amplitude(mesh):
    # high-frequency part of the radius: deviation of each vertex radius from its neighbours' mean
    r = np.linalg.norm(mesh.vertices, axis=1)
    edges = mesh.edges_unique
    sums = np.zeros(len(r))
    counts = np.zeros(len(r))
    np.add.at(sums, edges[:, 0], r[edges[:, 1]])
    np.add.at(sums, edges[:, 1], r[edges[:, 0]])
    np.add.at(counts, edges.ravel(), 1)
    return np.std(r - sums / counts) / r.mean()


def test_roughness_scales_small_bumps():
    kw = dict(subdivisions=5, facets=0, cracks=0)
    smooth = _bump_amplitude(rock_mesh(np.random.default_rng(3), 1.0, roughness=0.0, **kw))
    rough = _bump_amplitude(rock_mesh(np.random.default_rng(3), 1.0, roughness=0.04, **kw))
    rougher = _bump_amplitude(rock_mesh(np.random.default_rng(3), 1.0, roughness=0.08, **kw))
    assert smooth < 0.3 * rough
    assert 1.5 < rougher / rough < 2.5


def test_bad_size_rejected():
    with pytest.raises(ValueError):
        rock_mesh(np.random.default_rng(0), (1.0, -1.0, 1.0))
