"""Shared fixtures for the I/O tests."""

from __future__ import annotations

import numpy as np
import pytest

from rocksight.cloud import ColoredCloud


def _make_cloud(n: int = 500, *, seed: int = 0, offset=(0.0, 0.0, 0.0), color: bool = True, normals: bool = True):
    """A random cloud with colour, unit normals and uchar/int32/float32 attributes."""
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(-5.0, 5.0, size=(n, 3)) + np.asarray(offset, dtype=np.float64)
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    return ColoredCloud(
        xyz=xyz,
        rgb=rng.integers(0, 256, size=(n, 3), dtype=np.uint8) if color else None,
        normals=nrm if normals else None,
        attributes={
            "label": rng.integers(0, 2, n).astype(np.uint8),
            "cluster": rng.integers(-1, 40, n).astype(np.int32),
            "roughness": rng.random(n).astype(np.float32),
        },
    )


@pytest.fixture
def make_cloud():
    """Factory: ``make_cloud(n, seed=, offset=, color=, normals=)``."""
    return _make_cloud


@pytest.fixture
def cloud() -> ColoredCloud:
    return _make_cloud()


@pytest.fixture(scope="session")
def real_dir():
    """The shared real-data folder (``<repo>/../shared/data/real``); skips the test when absent."""
    from pathlib import Path

    repo_root = Path(__file__).resolve().parents[2]
    folder = repo_root.parent / "shared" / "data" / "real"
    if not folder.is_dir():
        pytest.skip(f"real data folder not found: {folder}")
    return folder
