"""Small helpers for drawing spec ranges and random geometry from a Generator."""

from __future__ import annotations

import numpy as np


def uniform(rng: np.random.Generator, bounds: tuple[float, float], size=None):
    lo, hi = bounds
    return rng.uniform(lo, hi, size=size) if hi > lo else (np.full(size, lo) if size is not None else lo)


def loguniform(rng: np.random.Generator, bounds: tuple[float, float], size=None):
    lo, hi = bounds
    return np.exp(uniform(rng, (np.log(lo), np.log(hi)), size=size))


def integers(rng: np.random.Generator, bounds: tuple[int, int]) -> int:
    """An integer in [lo, hi], both included."""
    lo, hi = bounds
    return int(rng.integers(lo, hi + 1))


def unit_vectors(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3, 3) uniformly distributed rotation matrices (from unit quaternions)."""
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=1,
    )


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation about a unit ``axis``."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)
