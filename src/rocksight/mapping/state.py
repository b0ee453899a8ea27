"""The filter's state on SO(3) x R^n and its 19-dimensional error state (DESIGN §6.1).

Error-state layout (FAST-LIVO2's 19 dimensions, in DESIGN's order)::

    0:3  rotation  dtheta   rad, on the right: R_true = R @ exp(dtheta)
    3:6  position  dp       m, world
    6:9  velocity  dv       m/s, world
    9:12 gyro bias dbg      rad/s
    12:15 accel bias dba    m/s^2
    15:18 gravity  dg       m/s^2, world
    18   inverse exposure time dtau   (the photometric update's; 1/s up to scale)
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from rocksight.mapping import so3

__all__ = ["NavState", "ROT", "POS", "VEL", "BG", "BA", "GRAV", "EXPO", "POSE", "DIM"]

ROT = slice(0, 3)
POS = slice(3, 6)
VEL = slice(6, 9)
BG = slice(9, 12)
BA = slice(12, 15)
GRAV = slice(15, 18)
EXPO = 18
POSE = slice(0, 6)  # rotation then position: the block the LiDAR observes
DIM = 19


def _vec(value) -> np.ndarray:
    return np.asarray(value, dtype=np.float64).reshape(3).copy()


@dataclass(frozen=True, eq=False)
class NavState:
    """The nominal state at time ``stamp``: the IMU/body frame ``I`` in the world ``G``.

    Attributes
    ----------
    stamp : float, s, IMU clock
    R : (3, 3) float64, R_world_body
    p : (3,) float64, m, body origin in the world
    v : (3,) float64, m/s, world
    bg, ba : (3,) float64, gyro (rad/s) and accelerometer (m/s^2) biases
    g : (3,) float64, m/s^2, gravity in the world (about (0, 0, -9.81))
    inv_exposure : float, the inverse exposure time tau of the photometric model
    """

    stamp: float = 0.0
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    p: np.ndarray = field(default_factory=lambda: np.zeros(3))
    v: np.ndarray = field(default_factory=lambda: np.zeros(3))
    bg: np.ndarray = field(default_factory=lambda: np.zeros(3))
    ba: np.ndarray = field(default_factory=lambda: np.zeros(3))
    g: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))
    inv_exposure: float = 1.0

    def __post_init__(self) -> None:
        R = np.asarray(self.R, dtype=np.float64).reshape(3, 3).copy()
        object.__setattr__(self, "R", R)
        for name in ("p", "v", "bg", "ba", "g"):
            object.__setattr__(self, name, _vec(getattr(self, name)))

    @property
    def T_world_body(self) -> np.ndarray:
        """(4, 4) pose of the body in the world."""
        T = np.eye(4)
        T[:3, :3] = self.R
        T[:3, 3] = self.p
        return T

    def boxplus(self, dx: np.ndarray) -> "NavState":
        """The state moved by an error-state vector ``dx`` (19,)."""
        dx = np.asarray(dx, dtype=np.float64)
        return replace(self, R=self.R @ so3.exp(dx[ROT]), p=self.p + dx[POS], v=self.v + dx[VEL],
                       bg=self.bg + dx[BG], ba=self.ba + dx[BA], g=self.g + dx[GRAV],
                       inv_exposure=self.inv_exposure + float(dx[EXPO]))

    def boxminus(self, other: "NavState") -> np.ndarray:
        """(19,) error state ``dx`` with ``other.boxplus(dx) == self``."""
        dx = np.empty(DIM)
        dx[ROT] = so3.log(other.R.T @ self.R)
        dx[POS] = self.p - other.p
        dx[VEL] = self.v - other.v
        dx[BG] = self.bg - other.bg
        dx[BA] = self.ba - other.ba
        dx[GRAV] = self.g - other.g
        dx[EXPO] = self.inv_exposure - other.inv_exposure
        return dx
