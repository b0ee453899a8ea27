"""PCA features (2.8-2.10) and chromaticity on shapes with known answers."""

import numpy as np
import pytest

from rocksight.geometry.features import (
    chromaticity,
    covariance_features,
    symmetric_eigen3,
)
from rocksight.geometry.neighbors import radius_graph


def _grid(n=60, h=0.01):
    u = (np.arange(n) - n / 2) * h
    x, y = np.meshgrid(u, u)
    return np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])


def _rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_plane_roughness_zero_and_normal_is_plane_normal():
    rng = np.random.default_rng(1)
    R = _rotation(rng)
    xyz = _grid() @ R.T + np.array([3.0, -2.0, 1.0])
    f = covariance_features(xyz, 0.035)
    assert np.max(f.roughness) < 1e-12
    expected = R[:, 2] * np.sign(R[2, 2])  # plane normal, signed n_z >= 0
    assert np.min(np.abs(f.normals @ expected)) > 1 - 1e-9
    assert np.all(f.normals[:, 2] >= 0)
    np.testing.assert_allclose(np.linalg.norm(f.normals, axis=1), 1.0, atol=1e-12)
    assert np.all(f.eigenvalues[:, 0] >= f.eigenvalues[:, 1]) and np.all(f.eigenvalues[:, 1] >= f.eigenvalues[:, 2])


def test_large_coordinates_keep_precision():
    # State-plane-like offsets (6e5 m, 5e6 m) must not turn a plane rough.
    xyz = _grid() + np.array([6.0e5, 5.0e6, 120.0])
    f = covariance_features(xyz, 0.035)
    assert np.max(f.roughness) < 1e-8
    assert np.min(np.abs(f.normals[:, 2])) > 1 - 1e-6


def test_uniform_grid_density_matches_disc_area():
    h, r = 0.01, 0.0505  # not exactly on lattice distances (5h = |(3h, 4h)|)
    xyz = _grid(n=80, h=h)
    f = covariance_features(xyz, r)
    inner = np.all(np.abs(xyz[:, :2]) < 0.8 * 0.4 - r, axis=1)
    expected = np.pi * r**2 / h**2  # pi r^2 x areal density, itself included
    assert abs(np.mean(f.density[inner]) - expected) / expected < 0.05
    # exact lattice count: points of the grid within r of an inner point
    u = np.arange(-5, 6)
    exact = int(np.sum((u[:, None] ** 2 + u[None, :] ** 2) * h**2 <= r**2))
    assert np.all(f.density[inner] == exact)


def test_sphere_normals_radial_and_roughness_known():
    rng = np.random.default_rng(2)
    R, r = 1.0, 0.1
    v = rng.normal(size=(60000, 3))
    xyz = v / np.linalg.norm(v, axis=1, keepdims=True) * R
    f = covariance_features(xyz, r)
    radial = xyz / R
    assert np.min(np.abs(np.sum(f.normals * radial, axis=1))) > 0.999
    # Cap of chord radius r on a sphere: roughness ~ r^2 / (24 R^2) for r << R (uniform areal sampling).
    expected = r**2 / (24 * R**2)
    assert abs(np.median(f.roughness) - expected) / expected < 0.15


def test_line_and_degenerate_neighbourhoods():
    xyz = np.column_stack([np.arange(10) * 0.01, np.zeros(10), np.zeros(10)])
    f = covariance_features(xyz, 0.015)
    assert np.all(f.roughness == 0)
    assert np.all(f.linearity[f.density >= 2] > 0.99)
    single = covariance_features(np.array([[1.0, 2.0, 3.0]]), 0.1)
    assert single.density.tolist() == [1]
    assert single.roughness.tolist() == [0.0]
    assert single.normals.tolist() == [[0.0, 0.0, 1.0]]
    assert not single.valid[0]
    empty = covariance_features(np.zeros((0, 3)), 0.1)
    assert empty.density.shape == (0,) and empty.normals.shape == (0, 3)


def test_graph_reuse_matches_and_is_checked():
    xyz = np.random.default_rng(3).uniform(0, 1, (500, 3))
    g = radius_graph(xyz, 0.2)
    a = covariance_features(xyz, 0.2)
    b = covariance_features(xyz, 0.2, graph=g)
    np.testing.assert_array_equal(a.density, b.density)
    np.testing.assert_allclose(a.eigenvalues, b.eigenvalues)
    with pytest.raises(ValueError):
        covariance_features(xyz[:10], 0.2, graph=g)


def test_chromaticity_sums_to_one_and_handles_black():
    rgb = np.array([[255, 0, 0], [10, 20, 30], [0, 0, 0], [100, 100, 100]], dtype=np.uint8)
    c = chromaticity(rgb)
    np.testing.assert_allclose(c.sum(axis=1), 1.0)
    np.testing.assert_allclose(c[0], [1, 0, 0])
    np.testing.assert_allclose(c[1], [1 / 6, 2 / 6, 3 / 6])
    np.testing.assert_allclose(c[2], [1 / 3, 1 / 3, 1 / 3])
    # shading invariance: half the brightness, same chromaticity
    np.testing.assert_allclose(chromaticity(np.array([[50.0, 100.0, 150.0]])), chromaticity(np.array([[25, 50, 75]])))


def test_chromaticity_of_8_bit_colour_is_the_float_paths_bits():
    rng = np.random.default_rng(8)
    rgb = rng.integers(0, 256, (5000, 3)).astype(np.uint8)
    rgb[::7] = 0  # black: the neutral grey
    rgb[::11, 1:] = 0
    fast, general = chromaticity(rgb), chromaticity(rgb.astype(np.float64))  # the uint8 path and the other
    np.testing.assert_array_equal(fast.view(np.uint64), general.view(np.uint64))
    np.testing.assert_array_equal(fast[::7], np.full((len(fast[::7]), 3), 1.0 / 3.0))


def test_closed_form_eigen_matches_eigh_including_degenerate_matrices():
    rng = np.random.default_rng(4)
    a = rng.normal(size=(2000, 3, 3))
    cov = a @ a.transpose(0, 2, 1)
    R = np.stack([_rotation(rng) for _ in range(4)])
    special = np.stack([np.zeros((3, 3)), np.eye(3), np.diag([1.0, 1.0, 0.0]),  # zero, isotropic, plane
                        R[0] @ np.diag([1.0, 0.0, 0.0]) @ R[0].T,  # a line: lambda2 = lambda3
                        R[1] @ np.diag([2.0, 1e-9, 1e-9]) @ R[1].T, R[2] @ np.diag([1.0, 1.0, 1e-6]) @ R[2].T,
                        np.diag([1e-4, 1e-4, 1e-4]) + 1e-12 * R[3]])
    special = 0.5 * (special + special.transpose(0, 2, 1))
    cov = np.concatenate([cov, special])
    values, v3 = symmetric_eigen3(cov)
    w = np.linalg.eigh(cov)[0][:, ::-1]
    scale = np.maximum(w[:, :1], 1e-300)
    # the trigonometric solution loses half the digits where two eigenvalues coincide (the line)
    assert np.max(np.abs(values - w) / scale) < 1e-7
    assert np.median(np.abs(values - w) / scale) < 1e-14
    np.testing.assert_allclose(np.linalg.norm(v3, axis=1), 1.0, atol=1e-12)
    # v3 is an eigenvector of the smallest eigenvalue (any one, where it is repeated)
    residual = np.einsum("nij,nj->ni", cov, v3) - values[:, 2:] * v3
    assert np.max(np.linalg.norm(residual, axis=1) / scale[:, 0]) < 1e-6
