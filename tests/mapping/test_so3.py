import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rocksight.mapping import so3


@pytest.fixture
def phis():
    rng = np.random.default_rng(0)
    axes = rng.normal(size=(200, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([rng.uniform(0, np.pi - 1e-2, 190), [0.0, 1e-9, 1e-7, 1e-5, 1e-3, np.pi - 1e-4,
                                                                 np.pi - 1e-6, np.pi, 3.0, 0.5]])
    return axes * angles[:, None]


def test_exp_matches_scipy_and_log_inverts(phis):
    R = so3.exp(phis)
    assert np.allclose(R, Rotation.from_rotvec(phis).as_matrix(), atol=1e-12)
    assert np.allclose(so3.exp(so3.log(R)), R, atol=1e-9)
    # log is the inverse on angles < pi (at pi the sign of the axis is arbitrary)
    inside = np.linalg.norm(phis, axis=1) < np.pi - 1e-3
    assert np.allclose(so3.log(R[inside]), phis[inside], atol=1e-9)


def test_hat_vee():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(2, 50, 3))
    assert np.allclose(np.einsum("nij,nj->ni", so3.hat(a), b), np.cross(a, b))
    assert np.allclose(so3.vee(so3.hat(a)), a)


def test_right_jacobian_against_finite_differences(phis):
    eps = 1e-6
    for phi in phis[np.linalg.norm(phis, axis=1) < 3.0][::10]:
        R = so3.exp(phi)
        numeric = np.empty((3, 3))
        for k in range(3):
            d = np.zeros(3)
            d[k] = eps
            # exp(phi + d) = exp(phi) exp(J_r d)  ->  column k of J_r
            numeric[:, k] = so3.log(R.T @ so3.exp(phi + d)) / eps
        assert np.allclose(so3.right_jacobian(phi), numeric, atol=1e-5)
        # and its inverse: log(exp(phi) exp(d)) = phi + J_r^-1 d
        numeric_inv = np.stack([(so3.log(R @ so3.exp(np.eye(3)[k] * eps)) - phi) / eps for k in range(3)], axis=1)
        assert np.allclose(so3.right_jacobian_inv(phi), numeric_inv, atol=1e-5)


def test_right_jacobian_inverse_is_inverse(phis):
    small = phis[np.linalg.norm(phis, axis=1) < 3.0]
    product = so3.right_jacobian(small) @ so3.right_jacobian_inv(small)
    assert np.allclose(product, np.eye(3), atol=1e-10)
    assert np.allclose(so3.left_jacobian(small), np.swapaxes(so3.right_jacobian(small), 1, 2), atol=1e-12)
