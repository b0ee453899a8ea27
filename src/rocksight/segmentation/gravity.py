"""Gravity, not guesses: where the segmenter's "up" comes from (DESIGN §6.2 item 7).

In order of precedence:

``camera_pose``
    A cloud given with ``T_world_cam`` (``--camera-pose``) is in the world
    frame, which is gravity-aligned (z up): up = the world's +z.
``hand_eye``
    A camera-frame cloud with the hand-eye ``T_base_cam`` (``--hand-eye``):
    the arm base's up (``gravity.base_up``, +z for a base level on the body)
    expressed in the camera frame, ``R_base_cam^T base_up``.
``cloud_frame`` (the caller's)
    A cloud the caller knows to be gravity-aligned (a map rocksight built, a
    simulated scene; ``resolve(world=True)``): +z.
``cloud_up``
    Gravity's up given in the cloud's own frame (``gravity.cloud_up``: a
    tilted or inverted sensor's frame, its up from the IMU).
``cloud_frame`` (the config's)
    A cloud the config says is gravity-aligned (``gravity.cloud_frame =
    "world"``: a map): +z.
``estimated``
    Nothing says it: the segmenter guesses from the data
    (``segmentation.ground.up_direction``).
"""

from __future__ import annotations

import numpy as np

UP_SOURCES = ("camera_pose", "hand_eye", "cloud_frame", "cloud_up", "estimated")
CLOUD_FRAMES = ("auto", "world")


class GravityFrame:
    """Resolves "up" in a cloud's frame from what is known about that frame.

    Parameters
    ----------
    cloud_frame : "auto" | "world"
        The frame of a cloud given with no pose: "world" = gravity-aligned,
        z up; "auto" = unknown (up is estimated from the data).
    base_up : 3 floats
        Gravity's up in the arm base frame.
    cloud_up : 3 floats
        Gravity's up in the frame of a cloud given with no pose, when known;
        all zero = not known.
    """

    def __init__(self, *, cloud_frame: str = "auto", base_up=(0.0, 0.0, 1.0), cloud_up=(0.0, 0.0, 0.0)) -> None:
        if cloud_frame not in CLOUD_FRAMES:
            raise ValueError(f"cloud_frame must be one of {', '.join(CLOUD_FRAMES)}, got {cloud_frame!r}")
        b = np.asarray(base_up, dtype=np.float64).reshape(-1)
        if b.size != 3 or not np.all(np.isfinite(b)) or np.linalg.norm(b) == 0:
            raise ValueError(f"base_up must be 3 finite numbers, not all zero; got {base_up!r}")
        c = np.asarray(cloud_up, dtype=np.float64).reshape(-1)
        if c.size != 3 or not np.all(np.isfinite(c)):
            raise ValueError(f"cloud_up must be 3 finite numbers (all zero: not known); got {cloud_up!r}")
        self.cloud_frame = cloud_frame
        self.base_up = b / np.linalg.norm(b)
        self.cloud_up = c / np.linalg.norm(c) if np.linalg.norm(c) > 0 else None

    @classmethod
    def from_config(cls, cfg) -> GravityFrame:
        """From a :class:`rocksight.config.GravityConfig` (every field, by name)."""
        from rocksight.segmentation.factory import kwargs_from_config

        return cls(**kwargs_from_config(cfg))

    def resolve(self, *, T_base_cam=None, T_world_cam=None, world: bool = False) -> tuple[np.ndarray | None, str]:
        """(up (3,) unit or None, source): see the module docstring for the order.

        Parameters
        ----------
        T_base_cam : (4, 4), optional: the hand-eye, for a cloud in the camera frame
        T_world_cam : (4, 4), optional: the camera pose, for a cloud in the world frame
        world : bool: the caller knows the cloud is gravity-aligned (z up)
        """
        z = np.array([0.0, 0.0, 1.0])
        if T_world_cam is not None:
            return z, "camera_pose"
        if T_base_cam is not None:
            R = np.asarray(T_base_cam, dtype=np.float64)[:3, :3]
            up = R.T @ self.base_up
            return up / np.linalg.norm(up), "hand_eye"
        if world:
            return z, "cloud_frame"
        if self.cloud_up is not None:
            return self.cloud_up.copy(), "cloud_up"
        if self.cloud_frame == "world":
            return z, "cloud_frame"
        return None, "estimated"
