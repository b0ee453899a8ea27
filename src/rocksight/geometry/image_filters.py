"""scipy.ndimage's grid filters the support surface uses, through scipy's own compiled kernels.

``import scipy.ndimage._filters`` (even alone, see
``neighbors.scipy_submodule``) imports ``scipy._lib._util`` and with it
numpy.testing, numpy.f2py, unittest and more: about 0.2 s of CPU in every
``rocksight segment`` process, for filters on grids of a few hundred cells a
side. Each function here is the argument handling of the scipy function of
that name (scipy 1.17) for the cases rocksight calls, calling the same
compiled kernel (``_nd_image``, ``_ni_label``), so the results are scipy's,
bit for bit (``tests/geometry/test_image_filters.py``). Any other case, and
any other name of ``scipy.ndimage``, is passed to scipy itself.
"""

from __future__ import annotations

import numpy as np

from rocksight.geometry.neighbors import PRIVATE_KERNELS, scipy_submodule

# None on a scipy the fast path was not checked against (neighbors.CHECKED_SCIPY): every call is scipy's own
_nd_image = scipy_submodule("scipy.ndimage", "_nd_image") if PRIVATE_KERNELS else None
_ni_label = scipy_submodule("scipy.ndimage", "_ni_label") if PRIVATE_KERNELS else None

# scipy.ndimage._ni_support._extend_mode_to_code, the modes handled here
_MODE_CODES = {"nearest": 0, "wrap": 1, "reflect": 2, "grid-mirror": 2, "mirror": 3, "constant": 4}
_REAL = "biuf"  # numpy kinds handled here (complex inputs go to scipy)


def _scipy(name: str):
    """``scipy.ndimage``'s function ``name`` (importing scipy.ndimage then)."""
    import scipy.ndimage

    return getattr(scipy.ndimage, name)


def __getattr__(name: str):
    # every other scipy.ndimage name: scipy's own
    if name.startswith("__"):
        raise AttributeError(name)
    return _scipy(name)


def _gaussian_kernel1d(sigma: float, radius: int) -> np.ndarray:
    """scipy.ndimage._filters._gaussian_kernel1d, order 0."""
    sigma2 = sigma * sigma
    x = np.arange(-radius, radius + 1)
    phi_x = np.exp(-0.5 / sigma2 * x**2)
    return phi_x / phi_x.sum()


def gaussian_filter(input, sigma, order=0, output=None, mode="reflect", cval=0.0, truncate=4.0, *, radius=None,
                    axes=None):
    """``scipy.ndimage.gaussian_filter`` (one scalar sigma, order 0, a new output array; otherwise scipy's)."""
    input = np.asarray(input)
    if (_nd_image is None or order != 0 or output is not None or radius is not None or axes is not None or np.iterable(sigma)
            or not isinstance(mode, str) or mode not in _MODE_CODES or input.dtype.kind not in _REAL
            or np.iscomplexobj(cval)):
        return _scipy("gaussian_filter")(input, sigma, order, output, mode, cval, truncate, radius=radius, axes=axes)
    output = np.zeros(input.shape, dtype=input.dtype.name)
    if not sigma > 1e-15:
        output[...] = input[...]
        return output
    sd = float(sigma)
    lw = int(truncate * sd + 0.5)
    if lw < 0:
        raise ValueError("Radius must be a nonnegative integer.")
    # gaussian_filter1d along each axis in turn (correlate1d with the reversed kernel), each into `output`
    weights = np.ascontiguousarray(_gaussian_kernel1d(sigma, lw)[::-1], dtype=np.float64)
    for axis in range(input.ndim):
        _nd_image.correlate1d(input, weights, axis, output, _MODE_CODES[mode], cval, 0)
        input = output
    return output


def uniform_filter1d(input, size, axis=-1, output=None, mode="reflect", cval=0.0, origin=0):
    """``scipy.ndimage.uniform_filter1d`` (a real input, a new output; otherwise scipy's)."""
    input = np.asarray(input)
    if (_nd_image is None or output is not None or not isinstance(mode, str) or mode not in _MODE_CODES
            or input.dtype.kind not in _REAL or np.iscomplexobj(cval) or origin != 0 or int(size) < 1):
        return _scipy("uniform_filter1d")(input, size, axis, output, mode, cval, origin)
    axis = int(axis) % input.ndim
    output = np.zeros(input.shape, dtype=input.dtype.name)
    _nd_image.uniform_filter1d(input, int(size), axis, output, _MODE_CODES[mode], cval, 0)
    return output


def convolve(input, weights, output=None, mode="reflect", cval=0.0, origin=0, *, axes=None):
    """``scipy.ndimage.convolve`` (odd-sized weights of the input's rank, origin 0, a new output; else scipy's)."""
    input = np.asarray(input)
    weights = np.asarray(weights)
    if (_nd_image is None or output is not None or axes is not None or origin != 0 or not isinstance(mode, str) or mode not in _MODE_CODES
            or input.dtype.kind not in _REAL or weights.dtype.kind not in _REAL or weights.ndim != input.ndim
            or any(w % 2 == 0 for w in weights.shape) or np.iscomplexobj(cval)):
        return _scipy("convolve")(input, weights, output, mode, cval, origin, axes=axes)
    weights = np.asarray(weights, dtype=np.float64)[(slice(None, None, -1),) * weights.ndim]  # convolution: flipped
    if not weights.flags.contiguous:
        weights = weights.copy()
    output = np.zeros(input.shape, dtype=input.dtype.name)
    _nd_image.correlate(input, weights, output, _MODE_CODES[mode], cval, [0] * input.ndim)
    return output


def distance_transform_edt(input, sampling=None, return_distances=True, return_indices=False, distances=None,
                           indices=None):
    """``scipy.ndimage.distance_transform_edt`` (the indices alone, unit sampling; otherwise scipy's)."""
    if _nd_image is None or sampling is not None or return_distances or not return_indices or distances is not None or indices is not None:
        return _scipy("distance_transform_edt")(input, sampling, return_distances, return_indices, distances,
                                                indices)
    input = np.atleast_1d(np.where(input, 1, 0).astype(np.int8))
    ft = np.zeros((input.ndim,) + input.shape, dtype=np.int32)
    _nd_image.euclidean_feature_transform(input, None, ft)
    return ft


def label(input, structure=None, output=None):
    """``scipy.ndimage.label`` (a given 3^D structure, a new int32 output, a non-empty real input; else scipy's)."""
    input = np.asarray(input)
    if (_ni_label is None or structure is None or output is not None or input.ndim == 0 or input.size == 0
            or input.size >= 2**31 - 2 or input.dtype.kind not in _REAL):
        return _scipy("label")(input, structure, output)
    structure = np.asarray(structure, dtype=bool)
    if structure.ndim != input.ndim:
        raise RuntimeError("structure and input must have equal rank")
    if any(side != 3 for side in structure.shape):
        raise ValueError("structure dimensions must be equal to 3")
    output = np.empty(input.shape, np.int32)
    max_label = _ni_label._label(input, structure, output)
    return output, max_label
