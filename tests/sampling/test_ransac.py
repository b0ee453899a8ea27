import numpy as np
import pytest

from rocksight.geometry.ransac import fit_plane_lsq, fit_plane_ransac


def _angle_deg(a, b):
    return np.degrees(np.arccos(min(1.0, abs(a @ b) / np.linalg.norm(a) / np.linalg.norm(b))))


@pytest.mark.parametrize("seed", range(5))
def test_ransac_plane_with_noise_and_outliers(seed):
    rng = np.random.default_rng(seed)
    n_true = rng.normal(size=3)
    n_true /= np.linalg.norm(n_true)
    a = np.cross(n_true, [1.0, 0, 0]) if abs(n_true[0]) < 0.9 else np.cross(n_true, [0, 1.0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(n_true, a)
    uv = rng.uniform(-0.015, 0.015, (600, 2))
    centre = rng.uniform(-1, 1, 3)
    inl = centre + uv[:, :1] * a + uv[:, 1:] * b + rng.normal(0, 0.001, (600, 1)) * n_true
    out = centre + rng.uniform(-0.02, 0.02, (300, 3)) + 0.01 * n_true  # 33 % gross outliers
    pts = np.vstack([inl, out])
    fit = fit_plane_ransac(pts, 0.003, iterations=200, rng=np.random.default_rng(seed))
    # 1 mm noise over a 3 cm patch of 600 points: the normal is good to well under a degree.
    assert _angle_deg(fit.normal, n_true) < 0.6
    assert abs(np.linalg.norm(fit.normal) - 1) < 1e-12
    assert fit.inliers[:600].mean() > 0.95
    assert fit.inliers[600:].mean() < 0.45
    assert abs(fit.distance(centre[None])[0]) < 0.001
    # A plain least-squares fit is dragged off by the outliers.
    n_lsq, _ = fit_plane_lsq(pts)
    assert _angle_deg(n_lsq, n_true) > _angle_deg(fit.normal, n_true)


def test_ransac_is_deterministic_and_validates():
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(size=(100, 2)), 0.001 * rng.normal(size=100)])
    f1 = fit_plane_ransac(pts, 0.003, rng=np.random.default_rng(7))
    f2 = fit_plane_ransac(pts, 0.003, rng=np.random.default_rng(7))
    np.testing.assert_array_equal(f1.normal, f2.normal)
    exact = fit_plane_ransac(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]]), 0.01, rng=rng)
    assert abs(abs(exact.normal[2]) - 1) < 1e-12
    with pytest.raises(ValueError):
        fit_plane_ransac(pts[:2], 0.003, rng=rng)
    with pytest.raises(ValueError):
        fit_plane_ransac(pts, 0.0, rng=rng)
