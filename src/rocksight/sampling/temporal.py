"""Temporal filter of the sampling point over a stream of frames (paper 2.17).

Per frame t the raw sampling point p_t joins a history H_t of the last N points;
its mean p̄_t is compared with the stable point:

- first frame: p_stable = p_t (a single frame passes through unchanged);
- |p̄_t - p_stable| <= delta: p_stable <- beta p_stable + (1 - beta) p̄_t (2.17);
- a point farther than delta from p_stable is a *jump*. It is held aside, not
  put in H (else one outlier would drag the mean for N frames). If the next
  point is back near p_stable the jump was a one-off and is forgotten; if
  ``relock_frames`` consecutive jumps agree with each other (within delta of
  their mean), the target really moved: the filter re-locks there
  (H = the jumped points, p_stable = their mean).

Points are in whatever fixed frame the caller uses (the map/world frame for a
walking robot, the camera frame for a static one).
"""

from __future__ import annotations

from collections import deque

import numpy as np

__all__ = ["TemporalFilter"]


class TemporalFilter:
    """Sliding mean + EMA with jump rejection and re-locking.

    Parameters
    ----------
    window : int
        N, history length (frames).
    beta : float in [0, 1)
        EMA weight of the previous stable point.
    delta : float, metres
        Jump threshold.
    relock_frames : int
        Consecutive, mutually consistent jumps that re-lock the filter.
    """

    def __init__(self, window: int = 5, beta: float = 0.8, delta: float = 0.05, relock_frames: int = 3):
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        if not 0.0 <= beta < 1.0:
            raise ValueError(f"beta must be in [0, 1), got {beta}")
        if delta <= 0:
            raise ValueError(f"delta must be > 0, got {delta}")
        if relock_frames < 1:
            raise ValueError(f"relock_frames must be >= 1, got {relock_frames}")
        self.window = int(window)
        self.beta = float(beta)
        self.delta = float(delta)
        self.relock_frames = int(relock_frames)
        self.reset()

    @classmethod
    def from_config(cls, cfg) -> TemporalFilter:
        """From a ``SamplingConfig``."""
        return cls(cfg.filter_window, cfg.filter_beta, cfg.filter_delta, cfg.filter_relock_frames)

    def reset(self) -> None:
        """Forget everything (the next point passes through unchanged)."""
        self._history: deque[np.ndarray] = deque(maxlen=self.window)
        self._pending: list[np.ndarray] = []
        self._stable: np.ndarray | None = None
        self.jumps_ignored = 0
        self.relocks = 0

    @property
    def stable(self) -> np.ndarray | None:
        """(3,) current stable point, or None before the first update."""
        return None if self._stable is None else self._stable.copy()

    def update(self, point: np.ndarray) -> np.ndarray:
        """Feed this frame's raw sampling point (3,); return the stable point (3,)."""
        p = np.asarray(point, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(p)):
            raise ValueError("sampling point is not finite")
        if self._stable is None:
            self._history.append(p)
            self._stable = p.copy()
            return self._stable.copy()
        if np.linalg.norm(p - self._stable) > self.delta:
            # A jump: hold it aside until it proves persistent.
            if self._pending and np.linalg.norm(p - np.mean(self._pending, axis=0)) > self.delta:
                self._pending = []  # jumps that disagree with each other: start counting again
            self._pending.append(p)
            if len(self._pending) >= self.relock_frames:
                self._history = deque(self._pending, maxlen=self.window)
                self._stable = np.mean(self._pending, axis=0)
                self._pending = []
                self.relocks += 1
            return self._stable.copy()
        if self._pending:
            self.jumps_ignored += 1
            self._pending = []
        self._history.append(p)
        mean = np.mean(self._history, axis=0)
        if np.linalg.norm(mean - self._stable) <= self.delta:
            self._stable = self.beta * self._stable + (1.0 - self.beta) * mean
        return self._stable.copy()
