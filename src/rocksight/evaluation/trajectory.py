"""Trajectory accuracy: absolute and relative pose errors after alignment.

The field's usual definitions (Sturm et al. 2012, the TUM RGB-D benchmark;
the ``evo`` package), so figures compare with published ones:

- poses are associated by time stamp (nearest reference stamp within
  ``max_diff`` seconds);
- ATE: the estimate is aligned to the reference with the least-squares
  rigid (SE(3)) or similarity (Sim(3)) transform of Umeyama (1991) over the
  associated positions, then the error of each pose is the distance between
  the aligned and the reference position;
- RPE: for pose pairs ``(i, j)`` a fixed step apart (frames, seconds or
  metres travelled), the error of the relative motion
  ``E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)``: its translation norm and its rotation
  angle. RPE needs no alignment (it is invariant to a global SE(3)).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from rocksight.io.sequences.base import Trajectory

__all__ = ["AteResult", "RpeResult", "absolute_trajectory_error", "align_umeyama", "associate",
           "relative_pose_error"]


def associate(est_stamps: np.ndarray, ref_stamps: np.ndarray, max_diff: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs ``(i_est, i_ref)``: each estimate stamp with its nearest reference stamp.

    Pairs further apart than ``max_diff`` (s) are dropped; a reference pose is
    used at most once (the nearest estimate keeps it).
    """
    est = np.asarray(est_stamps, dtype=np.float64)
    ref = np.asarray(ref_stamps, dtype=np.float64)
    if len(est) == 0 or len(ref) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    right = np.clip(np.searchsorted(ref, est), 1, len(ref) - 1) if len(ref) > 1 else np.zeros(len(est), np.int64)
    left = np.maximum(right - 1, 0)
    pick = np.where(np.abs(ref[left] - est) <= np.abs(ref[right] - est), left, right)
    diff = np.abs(ref[pick] - est)
    i_est = np.flatnonzero(diff <= max_diff)
    i_ref = pick[i_est]
    # one estimate per reference pose: the nearest
    order = np.lexsort((diff[i_est], i_ref))
    i_est, i_ref = i_est[order], i_ref[order]
    first = np.ones(len(i_ref), bool)
    first[1:] = i_ref[1:] != i_ref[:-1]
    i_est, i_ref = i_est[first], i_ref[first]
    order = np.argsort(i_est)
    return i_est[order], i_ref[order]


def align_umeyama(source: np.ndarray, target: np.ndarray, with_scale: bool = False) -> tuple[np.ndarray, float]:
    """The transform ``T`` (4, 4) and scale ``s`` minimising sum |s R source + t - target|^2.

    Umeyama (1991); ``with_scale=False`` fixes ``s = 1`` (SE(3)). Needs at least
    three non-collinear points for a unique rotation.
    """
    src = np.asarray(source, dtype=np.float64)
    dst = np.asarray(target, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3 or len(src) < 3:
        raise ValueError(f"alignment needs two (N >= 3, 3) point sets, got {src.shape} and {dst.shape}")
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - mu_s, dst - mu_d
    cov = b.T @ a / len(src)
    U, D, Vt = np.linalg.svd(cov)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    scale = float(np.trace(np.diag(D) @ S) / np.mean(np.sum(a * a, axis=1))) if with_scale else 1.0
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = mu_d - scale * R @ mu_s
    return T, scale


def _stats(errors: np.ndarray) -> dict[str, float]:
    if len(errors) == 0:
        return {k: float("nan") for k in ("rmse", "mean", "median", "std", "min", "max")}
    return {"rmse": float(np.sqrt(np.mean(errors ** 2))), "mean": float(np.mean(errors)),
            "median": float(np.median(errors)), "std": float(np.std(errors)),
            "min": float(np.min(errors)), "max": float(np.max(errors))}


@dataclass(frozen=True)
class AteResult:
    """Absolute trajectory error (metres) after ``alignment``."""

    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float
    pairs: int
    alignment: str
    scale: float
    T_ref_est: list  # 4x4, the alignment applied to the estimate

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class RpeResult:
    """Relative pose error over pose pairs ``delta`` ``unit`` apart: translation (m), rotation (deg)."""

    trans_rmse: float
    trans_mean: float
    trans_median: float
    trans_max: float
    rot_rmse_deg: float
    rot_mean_deg: float
    rot_max_deg: float
    pairs: int
    delta: float
    unit: str

    def as_dict(self) -> dict:
        return asdict(self)


def _matched(est: Trajectory, ref: Trajectory, max_diff: float) -> tuple[np.ndarray, np.ndarray]:
    i_est, i_ref = associate(est.stamps, ref.stamps, max_diff)
    if len(i_est) < 3:
        raise ValueError(f"only {len(i_est)} poses of the estimate have a reference pose within "
                         f"{max_diff} s: check that both trajectories use the same clock")
    return est.T[i_est], ref.T[i_ref]


def absolute_trajectory_error(est: Trajectory, ref: Trajectory, *, alignment: str = "se3",
                              max_diff: float = 0.01) -> AteResult:
    """ATE of ``est`` against ``ref``.

    alignment : "se3" (Umeyama, rigid), "sim3" (with scale), "origin" (the
        first associated poses made equal) or "none".
    """
    P, Q = _matched(est, ref, max_diff)
    scale = 1.0
    if alignment in ("se3", "sim3"):
        T, scale = align_umeyama(P[:, :3, 3], Q[:, :3, 3], with_scale=alignment == "sim3")
    elif alignment == "origin":
        T = Q[0] @ np.linalg.inv(P[0])
    elif alignment == "none":
        T = np.eye(4)
    else:
        raise ValueError(f"unknown alignment {alignment!r}: se3, sim3, origin or none")
    aligned = scale * np.einsum("ij,nj->ni", T[:3, :3], P[:, :3, 3]) + T[:3, 3]
    errors = np.linalg.norm(aligned - Q[:, :3, 3], axis=1)
    return AteResult(**_stats(errors), pairs=len(errors), alignment=alignment, scale=scale, T_ref_est=T.tolist())


def _rotation_angle(R: np.ndarray) -> np.ndarray:
    cos = (np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def relative_pose_error(est: Trajectory, ref: Trajectory, *, delta: float = 1.0, unit: str = "frames",
                        all_pairs: bool = False, max_diff: float = 0.01) -> RpeResult:
    """RPE of ``est`` against ``ref`` over pose pairs ``delta`` apart.

    unit : "frames" (associated poses ``delta`` apart, an integer), "s"
        (the first pose at least ``delta`` seconds later) or "m" (the first
        pose at least ``delta`` metres further along the reference path).
    all_pairs : every pose starts a pair; otherwise (evo's default) consecutive
        pairs, each starting where the last ended.
    """
    P, Q = _matched(est, ref, max_diff)
    n = len(P)
    if unit == "frames":
        step = int(round(delta))
        if step < 1:
            raise ValueError(f"delta must be at least 1 frame, got {delta}")
        i = np.arange(0, max(n - step, 0), 1 if all_pairs else step)
        j = i + step
    elif unit in ("s", "m"):
        if unit == "s":
            i_est, _ = associate(est.stamps, ref.stamps, max_diff)
            axis = est.stamps[i_est]
        else:
            axis = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Q[:, :3, 3], axis=0), axis=1))])
        nxt = np.searchsorted(axis, axis + delta - 1e-9)
        if all_pairs:
            i = np.flatnonzero(nxt < n)
        else:
            chain = [0]
            while nxt[chain[-1]] < n:
                chain.append(int(nxt[chain[-1]]))
            i = np.asarray(chain[:-1], dtype=np.int64)
        j = nxt[i]
    else:
        raise ValueError(f"unknown RPE unit {unit!r}: frames, s or m")
    if len(i) == 0:
        raise ValueError(f"no pose pairs {delta} {unit} apart")
    inv = np.linalg.inv
    rel_est = inv(P[i]) @ P[j]
    rel_ref = inv(Q[i]) @ Q[j]
    E = inv(rel_ref) @ rel_est
    trans = np.linalg.norm(E[:, :3, 3], axis=1)
    rot = np.rad2deg(_rotation_angle(E[:, :3, :3]))
    return RpeResult(trans_rmse=float(np.sqrt(np.mean(trans ** 2))), trans_mean=float(trans.mean()),
                     trans_median=float(np.median(trans)), trans_max=float(trans.max()),
                     rot_rmse_deg=float(np.sqrt(np.mean(rot ** 2))), rot_mean_deg=float(rot.mean()),
                     rot_max_deg=float(rot.max()), pairs=len(i), delta=float(delta), unit=unit)
