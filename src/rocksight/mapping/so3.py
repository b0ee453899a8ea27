"""SO(3) on plain numpy arrays: hat/vee, exp/log and the right Jacobian.

Every function broadcasts over leading axes: ``phi`` is ``(..., 3)`` and a
rotation is ``(..., 3, 3)``. Rotation vectors are in radians.

Perturbations are on the right (body side), as in FAST-LIO / FAST-LIVO2:
``R_true = R @ exp(dtheta)``; then

    exp(phi + d) ~= exp(phi) @ exp(J_r(phi) @ d)
    log(exp(phi) @ exp(d)) ~= phi + J_r(phi)^-1 @ d

Small angles use Taylor series so nothing divides by zero.
"""

from __future__ import annotations

import numpy as np

__all__ = ["hat", "vee", "exp", "log", "right_jacobian", "right_jacobian_inv", "left_jacobian"]

_SMALL = 1e-6  # rad: below this the closed forms are replaced by their Taylor series


def hat(phi: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) skew matrix with ``hat(a) @ b == cross(a, b)``."""
    phi = np.asarray(phi, dtype=np.float64)
    out = np.zeros(phi.shape[:-1] + (3, 3))
    x, y, z = phi[..., 0], phi[..., 1], phi[..., 2]
    out[..., 0, 1], out[..., 0, 2] = -z, y
    out[..., 1, 0], out[..., 1, 2] = z, -x
    out[..., 2, 0], out[..., 2, 1] = -y, x
    return out


def vee(S: np.ndarray) -> np.ndarray:
    """(..., 3, 3) skew matrix -> (..., 3) vector (the antisymmetric part of a non-skew input)."""
    S = np.asarray(S, dtype=np.float64)
    return 0.5 * np.stack([S[..., 2, 1] - S[..., 1, 2], S[..., 0, 2] - S[..., 2, 0], S[..., 1, 0] - S[..., 0, 1]], axis=-1)


def _angle_coefficients(phi: np.ndarray):
    """theta, theta^2 and safe copies for the closed forms."""
    theta2 = np.einsum("...i,...i->...", phi, phi)
    theta = np.sqrt(theta2)
    small = theta < _SMALL
    safe = np.where(small, 1.0, theta)
    return theta, theta2, small, safe


def exp(phi: np.ndarray) -> np.ndarray:
    """Rodrigues: (..., 3) rotation vector -> (..., 3, 3) rotation matrix."""
    phi = np.asarray(phi, dtype=np.float64)
    theta, theta2, small, safe = _angle_coefficients(phi)
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    K = hat(phi)
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def log(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrix -> (..., 3) rotation vector with angle in [0, pi].

    Near pi the axis comes from the symmetric part ``(R + I) / 2 = a a^T``
    (the antisymmetric part vanishes there), its sign from the antisymmetric part.
    """
    R = np.asarray(R, dtype=np.float64)
    cos = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) * 0.5, -1.0, 1.0)
    w = vee(R)  # = sin(theta) * axis
    theta = np.arctan2(np.linalg.norm(w, axis=-1), cos)  # accurate at 0 and pi, unlike arccos
    small = theta < _SMALL
    near_pi = theta > np.pi - 1e-6
    safe_sin = np.where(small | near_pi, 1.0, np.sin(theta))
    factor = np.where(small, 1.0 + theta**2 / 6.0, theta / safe_sin)
    out = factor[..., None] * w
    if np.any(near_pi):
        B = 0.5 * (R[near_pi] + np.eye(3))  # = a a^T + (1 + cos) / 2 (I - a a^T)
        col = np.argmax(np.diagonal(B, axis1=-2, axis2=-1), axis=-1)
        axis = np.take_along_axis(B, col[:, None, None], axis=-1)[..., 0]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        sign = np.sign(np.einsum("ki,ki->k", axis, w[near_pi]))
        axis *= np.where(sign == 0, 1.0, sign)[:, None]
        out[near_pi] = axis * theta[near_pi][:, None]
    return out


def right_jacobian(phi: np.ndarray) -> np.ndarray:
    """J_r(phi) = I - (1 - cos t)/t^2 [phi]x + (t - sin t)/t^3 [phi]x^2, (..., 3) -> (..., 3, 3)."""
    phi = np.asarray(phi, dtype=np.float64)
    theta, theta2, small, safe = _angle_coefficients(phi)
    a = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    b = np.where(small, 1.0 / 6.0 - theta2 / 120.0, (safe - np.sin(safe)) / safe**3)
    K = hat(phi)
    return np.eye(3) - a[..., None, None] * K + b[..., None, None] * (K @ K)


def left_jacobian(phi: np.ndarray) -> np.ndarray:
    """J_l(phi) = J_r(-phi) = integral_0^1 exp(s phi) ds."""
    return right_jacobian(-np.asarray(phi, dtype=np.float64))


def right_jacobian_inv(phi: np.ndarray) -> np.ndarray:
    """J_r(phi)^-1 = I + [phi]x / 2 + (1/t^2 - (1 + cos t) / (2 t sin t)) [phi]x^2 (valid for t < 2 pi)."""
    phi = np.asarray(phi, dtype=np.float64)
    theta, theta2, small, safe = _angle_coefficients(phi)
    c = np.where(small, 1.0 / 12.0 + theta2 / 720.0,
                 1.0 / safe**2 - (1.0 + np.cos(safe)) / (2.0 * safe * np.where(small, 1.0, np.sin(safe))))
    K = hat(phi)
    return np.eye(3) + 0.5 * K + c[..., None, None] * (K @ K)
