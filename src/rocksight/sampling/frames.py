"""Tool frame and target pose (paper 2.21).

Tool z is the approach direction (into the rock, = -outward normal); x is the
fixed reference v_ref = (1, 0, 0) made orthogonal to z by Gram-Schmidt; y = z x x.
When the approach is (anti)parallel to v_ref, Gram-Schmidt has nothing to work
with and the fallback reference (0, 1, 0) is used instead.
"""

from __future__ import annotations

import numpy as np

__all__ = ["V_REF", "V_REF_FALLBACK", "tool_rotation", "target_transform", "standoff_transform"]

V_REF = np.array([1.0, 0.0, 0.0])
V_REF_FALLBACK = np.array([0.0, 1.0, 0.0])


def tool_rotation(approach: np.ndarray, v_ref: np.ndarray = V_REF, fallback: np.ndarray = V_REF_FALLBACK,
                  parallel_tol: float = 1e-6) -> np.ndarray:
    """Rotation (3, 3) whose columns are the tool axes x, y, z in the base frame.

    Parameters
    ----------
    approach : (3,) direction of tool z (normalised here)
    v_ref, fallback : (3,) reference for tool x, and the one used when
        ``|v_ref x z| < parallel_tol`` (approach parallel to v_ref)
    """
    z = np.asarray(approach, dtype=np.float64).reshape(3)
    norm = np.linalg.norm(z)
    if not np.isfinite(norm) or norm < 1e-12:
        raise ValueError("approach direction must be a non-zero finite vector")
    z = z / norm
    ref = np.asarray(v_ref, dtype=np.float64)
    ref = ref / np.linalg.norm(ref)
    if np.linalg.norm(np.cross(ref, z)) < parallel_tol:
        ref = np.asarray(fallback, dtype=np.float64)
        ref = ref / np.linalg.norm(ref)
    x = ref - (ref @ z) * z
    x /= np.linalg.norm(x)
    # Second Gram-Schmidt pass: orthogonality to ~1e-16 even for a nearly parallel reference.
    x -= (x @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def target_transform(point_base: np.ndarray, approach_base: np.ndarray, **kw) -> np.ndarray:
    """T_target (2.21): [R_tool | P_base; 0 0 0 1], tool z = approach, origin = the sampling point."""
    T = np.eye(4)
    T[:3, :3] = tool_rotation(approach_base, **kw)
    T[:3, 3] = np.asarray(point_base, dtype=np.float64).reshape(3)
    return T


def standoff_transform(T_target: np.ndarray, distance: float) -> np.ndarray:
    """The same tool orientation ``distance`` metres back along the normal (= -tool z)."""
    T = np.array(T_target, dtype=np.float64)
    T[:3, 3] = T[:3, 3] - distance * T[:3, 2]
    return T
