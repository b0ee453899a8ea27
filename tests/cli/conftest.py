import numpy as np
import pytest

from rocksight.cloud import ColoredCloud


def boulder_field(seed: int = 0, n_ground: int = 12000) -> tuple[ColoredCloud, np.ndarray]:
    """Brown rough ground (z ~ 0) with three grey rough boulders (hemispheres) on it.

    Returns the cloud and its truth labels (1 on boulders).
    """
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-2.0, 2.0, size=(n_ground, 2))
    centres = np.array([[-1.0, -0.8, 0.0], [0.9, 0.6, 0.0], [-0.4, 1.1, 0.0]])
    radii = np.array([0.45, 0.35, 0.3])
    d = np.linalg.norm(xy[:, None, :] - centres[None, :, :2], axis=2)
    xy = xy[(d > radii[None, :] + 0.01).all(axis=1)]
    ground = np.column_stack([xy, 0.004 * rng.standard_normal(len(xy))])
    parts, labels = [ground], [np.zeros(len(ground), np.uint8)]
    for c, r in zip(centres, radii):
        m = int(9000 * r * r / 0.2)
        v = rng.standard_normal((m, 3))
        v[:, 2] = np.abs(v[:, 2])
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        bumps = 1.0 + 0.03 * np.sin(7 * v[:, 0]) * np.cos(5 * v[:, 1])
        parts.append(c + r * bumps[:, None] * v + 0.002 * rng.standard_normal((m, 3)))
        labels.append(np.ones(m, np.uint8))
    xyz = np.concatenate(parts)
    label = np.concatenate(labels)
    base = np.where(label[:, None] == 1, [120, 118, 112], [150, 110, 70]).astype(float)
    rgb = np.clip(base * rng.uniform(0.8, 1.15, (len(xyz), 1)) + rng.normal(0, 4, (len(xyz), 3)), 0, 255)
    order = rng.permutation(len(xyz))
    return ColoredCloud(xyz[order], rgb[order].astype(np.uint8)), label[order]


@pytest.fixture(scope="session")
def boulders():
    return boulder_field()
