"""rocksight.geometry.image_filters gives scipy.ndimage's results bit for bit, and passes other cases to scipy."""

import numpy as np
import pytest
import scipy.ndimage as ndi

from rocksight.geometry import image_filters as f


def _grid(seed, shape=(37, 52)):
    rng = np.random.default_rng(seed)
    values = rng.normal(0.0, 1.0, shape) * 10.0 ** rng.uniform(-3, 3)
    return values, rng.random(shape) < 0.6


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("mode", ["nearest", "reflect", "constant"])
@pytest.mark.parametrize("sigma", [0.0, 0.7, 1.5, 4.0])
def test_gaussian_filter_is_scipys(seed, mode, sigma):
    values, valid = _grid(seed)
    for x in (values, valid.astype(np.float64), np.where(valid, values, 0.0)):
        ours, theirs = f.gaussian_filter(x, sigma, mode=mode), ndi.gaussian_filter(x, sigma, mode=mode)
        assert ours.dtype == theirs.dtype
        np.testing.assert_array_equal(ours, theirs)


@pytest.mark.parametrize("seed", range(4))
def test_convolve_is_scipys(seed):
    _, valid = _grid(seed)
    for mode in ("constant", "nearest"):
        ours = f.convolve(valid.astype(np.int8), np.ones((3, 3), np.int8), mode=mode)
        theirs = ndi.convolve(valid.astype(np.int8), np.ones((3, 3), np.int8), mode=mode)
        assert ours.dtype == theirs.dtype
        np.testing.assert_array_equal(ours, theirs)
    w = np.random.default_rng(seed).normal(size=(3, 5))
    values = _grid(seed)[0]
    np.testing.assert_array_equal(f.convolve(values, w, mode="reflect"), ndi.convolve(values, w, mode="reflect"))


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("size", [1, 4, 9, 71])
def test_uniform_filter1d_is_scipys(seed, size):
    values, valid = _grid(seed)
    stack = np.stack([values, valid.astype(np.float64)])
    for axis in (1, 2, -1):
        for mode in ("constant", "nearest"):
            ours = f.uniform_filter1d(stack, size, axis=axis, mode=mode)
            theirs = ndi.uniform_filter1d(stack, size, axis=axis, mode=mode)
            assert ours.dtype == theirs.dtype
            np.testing.assert_array_equal(ours, theirs)


@pytest.mark.parametrize("seed", range(4))
def test_distance_transform_indices_and_label_are_scipys(seed):
    _, valid = _grid(seed)
    hole = ~valid
    np.testing.assert_array_equal(
        f.distance_transform_edt(hole, return_distances=False, return_indices=True),
        ndi.distance_transform_edt(hole, return_distances=False, return_indices=True))
    for structure in (np.ones((3, 3), dtype=int), ndi.generate_binary_structure(2, 1)):
        ours, theirs = f.label(valid, structure=structure), ndi.label(valid, structure=structure)
        assert ours[1] == theirs[1] and ours[1] > 1
        np.testing.assert_array_equal(ours[0], theirs[0])


def test_other_cases_and_names_are_scipys():
    values, valid = _grid(0)
    np.testing.assert_array_equal(f.gaussian_filter(values, (1.0, 2.0)), ndi.gaussian_filter(values, (1.0, 2.0)))
    np.testing.assert_array_equal(f.gaussian_filter(values, 1.0, order=1), ndi.gaussian_filter(values, 1.0, order=1))
    d, i = f.distance_transform_edt(~valid, return_indices=True)
    d2, i2 = ndi.distance_transform_edt(~valid, return_indices=True)
    np.testing.assert_array_equal(d, d2)
    np.testing.assert_array_equal(i, i2)
    np.testing.assert_array_equal(f.label(valid)[0], ndi.label(valid)[0])
    np.testing.assert_array_equal(f.binary_erosion(valid), ndi.binary_erosion(valid))
    with pytest.raises(ValueError):
        f.label(valid, structure=np.ones((3, 4)))
