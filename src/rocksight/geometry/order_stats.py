"""Medians, percentiles and distinct values of 1-D arrays: numpy's values, without numpy's masked-array module.

``np.median``, ``np.percentile`` and a plain ``np.unique`` ask ``np.ma`` whether
their input is masked, and the first such call in a process imports
``numpy.ma`` (~11 ms on the project's 2-core machine, about 2 % of a whole
``rocksight segment`` run). These give the same values by the same arithmetic
(a partition, then numpy's mean of the middle pair or its linear
interpolation), tested bit for bit against numpy.
"""

from __future__ import annotations

import math

import numpy as np


def median(a) -> float:
    """``float(np.median(a))``: the middle element, or the mean of the middle two; NaN when a value is NaN or none."""
    a = np.asarray(a).ravel()
    if a.dtype.kind != "f":
        a = a.astype(np.float64)
    n = a.size
    if n == 0:
        return math.nan
    h = n // 2
    part = np.partition(a, [h - 1, h, n - 1] if n % 2 == 0 else [h, n - 1])
    if math.isnan(part[-1]):  # NaN sorts last
        return math.nan
    return float(part[h]) if n % 2 else float((part[h - 1] + part[h]) / 2.0)


def percentile(a, q: float) -> float:
    """``float(np.percentile(a, q))`` for one ``q`` in [0, 100] (numpy's default, linear interpolation)."""
    a = np.asarray(a).ravel()
    if a.dtype.kind != "f":
        a = a.astype(np.float64)
    n = a.size
    if n == 0 or not 0.0 <= q <= 100.0:
        raise ValueError(f"percentile of {n} values at q = {q}: need values and q in [0, 100]")
    v = (n - 1) * (q / 100.0)  # numpy's virtual index for the linear method
    if v >= n - 1:  # numpy's "above bounds": both ends the largest
        lo = hi = n - 1
        gamma = v - (-1.0)
    else:
        lo = int(math.floor(v))
        hi = lo + 1
        gamma = v - float(lo)
    part = np.partition(a, sorted({0, lo, hi, n - 1}))
    if math.isnan(part[-1]):
        return math.nan
    x, y = float(part[lo]), float(part[hi])
    diff = y - x  # numpy's _lerp
    return y - diff * (1.0 - gamma) if gamma >= 0.5 else x + diff * gamma


def unique(values) -> np.ndarray:
    """``np.unique(values)`` of a 1-D array with no NaN: its distinct values, sorted."""
    s = np.sort(np.asarray(values).ravel())
    return s[np.concatenate(([True], s[1:] != s[:-1]))] if s.size else s
