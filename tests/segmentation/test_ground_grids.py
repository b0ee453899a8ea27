"""The grid kernels made faster for `rocksight segment` give exactly what the slower forms gave."""

import numpy as np
import pytest

from rocksight.segmentation.ground import _cell_major_order
from rocksight.segmentation.seeds import local_reference_density


@pytest.mark.parametrize("n_cells", [200, 40_000, 3_000_000])  # int16, int32 and int64 keys
def test_cell_major_order_sorts_like_lexsort(n_cells):
    rng = np.random.default_rng(3)
    n = 50_000
    cell = rng.integers(0, n_cells, n)
    z = np.round(rng.normal(0.0, 0.3, n), 3)  # rounded: many equal heights within a cell
    order = _cell_major_order(cell, z, n_cells)
    ref = np.lexsort((z, cell))
    assert sorted(order.tolist()) == list(range(n))  # a permutation
    assert np.array_equal(cell[order], cell[ref])
    assert np.array_equal(z[order], z[ref])  # the same sorted heights in every cell (ties may swap points)


def _reference_density_by_unique(xyz, density, window):
    """local_reference_density as it was written first (np.unique over (N, 3) cells)."""
    rho = np.asarray(density, dtype=np.float64)
    lo = xyz.min(axis=0)
    out = np.zeros(len(xyz))
    for shift in (0.0, 0.5):
        cells = np.floor((xyz - lo) / window + shift).astype(np.int64)
        cells -= cells.min(axis=0)
        dims = cells.max(axis=0) + 1
        key = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
        _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
        out += np.bincount(inverse, weights=rho)[inverse] / counts[inverse]
    return np.maximum(out / 2.0, 1.0)


@pytest.mark.parametrize("window", [0.7, 0.004])  # a dense grid of cells, and too many cells for one
def test_reference_density_is_bit_identical_to_the_unique_form(window):
    rng = np.random.default_rng(4)
    xyz = rng.uniform([-5.0, -3.0, 0.0], [5.0, 3.0, 1.5], (20_000, 3))
    density = rng.integers(1, 60, len(xyz))
    got = local_reference_density(xyz, density, window)
    assert np.array_equal(got, _reference_density_by_unique(xyz, density, window))
