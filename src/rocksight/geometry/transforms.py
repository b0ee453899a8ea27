"""SO(3) / SE(3) helpers on plain numpy arrays.

Convention (DESIGN §3): ``T_a_b`` is a 4x4 float64 homogeneous transform that
maps coordinates in frame ``b`` into frame ``a``: ``p_a = T_a_b @ p_b``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rocksight.errors import InputError

__all__ = [
    "check_transform",
    "is_rigid",
    "invert",
    "make_transform",
    "transform_points",
    "rotate_vectors",
    "rotation_angle",
    "rotation_about",
    "look_at",
    "read_transform",
    "format_transform",
]


def is_rigid(T: np.ndarray, tol: float = 1e-6) -> bool:
    """True when ``T`` is a 4x4 proper rigid transform (R^T R = I, det R = +1, last row 0 0 0 1)."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return False
    R = T[:3, :3]
    return bool(
        np.allclose(R.T @ R, np.eye(3), atol=tol)
        and abs(np.linalg.det(R) - 1.0) < tol
        and np.allclose(T[3], (0.0, 0.0, 0.0, 1.0), atol=tol)
    )


def check_transform(T: np.ndarray, name: str = "transform", tol: float = 1e-6) -> np.ndarray:
    """Validate a 4x4 rigid transform and return it as a float64 copy.

    Raises
    ------
    ValueError
        If ``T`` is not 4x4, not finite, or its rotation block is not a proper
        rotation within ``tol``.
    """
    T = np.array(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"{name} must be 4x4, got shape {T.shape}")
    if not is_rigid(T, tol):
        raise ValueError(f"{name} is not a rigid transform (rotation not orthonormal with det +1, or last row not 0 0 0 1)")
    return T


def make_transform(R: np.ndarray | None = None, t: np.ndarray | None = None) -> np.ndarray:
    """4x4 transform from a rotation (3, 3) and a translation (3,)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if t is not None:
        T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform: ``T_b_a`` from ``T_a_b`` (exact, no matrix inversion)."""
    T = np.asarray(T, dtype=np.float64)
    R = T[:3, :3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply ``T`` to points: (N, 3) or (3,) -> same shape.

    One matrix-vector product per output axis: a tall (N, 3) x (3, 3) product
    goes through a multithreaded BLAS kernel that costs several times more on
    a large cloud (about 50 ms against 6 ms for 100k points on a busy machine).
    """
    T = np.asarray(T, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    out = np.empty(p.shape)
    for k in range(3):
        out[..., k] = p @ T[k, :3] + T[k, 3]
    return out


def rotate_vectors(T: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Rotate direction vectors by the rotation block of ``T`` (or a 3x3 rotation)."""
    T = np.asarray(T, dtype=np.float64)
    return np.asarray(vectors, dtype=np.float64) @ T[:3, :3].T


def rotation_angle(R: np.ndarray) -> float:
    """Angle (rad) of a rotation matrix, in [0, pi]."""
    R = np.asarray(R, dtype=np.float64)[:3, :3]
    c = 0.5 * (np.trace(R) - 1.0)
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """(3, 3) rotation of ``angle`` rad about ``axis`` (Rodrigues)."""
    k = np.asarray(axis, dtype=np.float64)
    k = k / np.linalg.norm(k)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Pose ``T_world_cam`` of an optical camera (x right, y down, z forward) at ``eye`` looking at ``target``.

    ``up`` is the world direction that should appear up in the image; it must
    not be parallel to the viewing direction.
    """
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: up is parallel to the viewing direction")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_transform(np.column_stack([x, y, z]), eye)


def read_transform(path: str | Path, tol: float = 1e-4) -> np.ndarray:
    """Read a 4x4 rigid transform from a text file of 4 rows of 4 numbers.

    Whitespace or commas separate the numbers; lines starting with ``#`` are
    comments. The rotation block must be orthonormal within ``tol`` (files
    written with 6 decimals pass); it is then re-orthonormalised (SVD) so the
    result is rigid to machine precision.

    Raises
    ------
    InputError
        Missing file, unreadable content, wrong shape, non-finite numbers or a
        block that is not a rotation; the message names the file.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("transform file not found", path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read transform file: {exc}", path) from None
    rows = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        try:
            rows.append([float(v) for v in line.replace(",", " ").replace(";", " ").split()])
        except ValueError:
            raise InputError(f"not a number in transform row {line!r}", path) from None
    if len(rows) != 4 or any(len(r) != 4 for r in rows):
        raise InputError(f"expected 4 rows of 4 numbers, got {[len(r) for r in rows]}", path)
    T = np.array(rows, dtype=np.float64)
    if not np.all(np.isfinite(T)):
        raise InputError("transform has non-finite numbers", path)
    if not np.allclose(T[3], (0.0, 0.0, 0.0, 1.0), atol=tol):
        raise InputError(f"last row must be 0 0 0 1, got {T[3].tolist()}", path)
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=tol) or np.linalg.det(R) < 0:
        raise InputError("rotation block is not a proper rotation (orthonormal, det +1)", path)
    U, _, Vt = np.linalg.svd(R)
    T[:3, :3] = U @ Vt
    T[3] = (0.0, 0.0, 0.0, 1.0)
    return T


def format_transform(T: np.ndarray) -> str:
    """4 lines of 4 numbers, the format ``read_transform`` reads."""
    return "\n".join(" ".join(f"{v:.12g}" for v in row) for row in np.asarray(T, dtype=np.float64)) + "\n"
