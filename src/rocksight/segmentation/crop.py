"""Crop to the arm's work radius around the robot (paper 2.7)."""

from __future__ import annotations

import numpy as np

from rocksight.cloud import ColoredCloud
from rocksight.errors import InputError


def work_mask(cloud: ColoredCloud, center=None, radius=None) -> np.ndarray:
    """(N,) bool: finite points, within ``radius`` (m) of ``center`` (3,) when both are given."""
    keep = cloud.finite
    if center is None and radius is None:
        return keep
    if center is None or radius is None or not radius > 0:
        raise InputError("cropping needs both center (3 values) and radius > 0")
    c = np.asarray(center, dtype=np.float64).reshape(3)
    d2 = np.full(len(cloud), np.inf)
    d2[keep] = ((cloud.xyz[keep] - c) ** 2).sum(axis=1)
    return keep & (d2 <= float(radius) ** 2)
