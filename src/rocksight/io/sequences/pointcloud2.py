"""``sensor_msgs/PointCloud2`` <-> arrays, by field name and offset.

A cloud is parsed with one ``np.frombuffer`` through a structured dtype built
from the message's field list (names, offsets, datatypes, counts, point_step,
endianness), so padding, unaligned offsets and extra driver fields cost
nothing and nothing depends on field positions. Organised clouds (height > 1)
mark a missing return with NaN or an all-zero point: both are dropped.

Per-point times (:func:`offsets_from_field`) may be relative to the header
stamp or absolute, in s, µs or ns: the unit is the one that makes the sweep's
span closest to a nominal 0.1 s sweep (units are 1000x apart, so the choice is
clear for any sweep between ~3 ms and ~3 s); relative versus absolute is
decided by which reference (0 or the header stamp) the first or last point
lies nearest to.
"""

from __future__ import annotations

import numpy as np

__all__ = ["DATATYPES", "TIME_FIELDS", "INTENSITY_FIELDS", "cloud_arrays", "offsets_from_field",
           "pointcloud2_fields"]

#: PointField datatype -> numpy type (sensor_msgs/PointField constants 1..8).
DATATYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
_DATATYPE_OF = {np.dtype(v).str[1:]: k for k, v in DATATYPES.items()}

#: Field names carrying per-point time, in order of preference.
TIME_FIELDS = ("t", "time", "timestamp", "offset_time", "time_stamp")
#: Field names carrying intensity, in order of preference.
INTENSITY_FIELDS = ("intensity", "reflectivity", "i")

_NOMINAL_SWEEP = 0.1  # s, a 10 Hz sweep
_UNITS = (1.0, 1.0e-6, 1.0e-9)  # s, us, ns
_UNIT_NS = {1.0: 1_000_000_000, 1.0e-6: 1_000, 1.0e-9: 1}


class CloudFormatError(ValueError):
    """A PointCloud2 whose layout cannot be parsed (the caller adds the bag and topic)."""


def cloud_arrays(fields, width: int, height: int, point_step: int, row_step: int, data: np.ndarray,
                 is_bigendian: bool) -> dict[str, np.ndarray]:
    """Every named field of a PointCloud2 as an (N,) (or (N, count)) array, N = width * height.

    ``fields`` are objects with ``name``, ``offset``, ``datatype``, ``count``.
    Fields of an unknown datatype are skipped; duplicate names keep the first.

    Raises
    ------
    CloudFormatError
        When a field lies outside ``point_step``, rows do not fit ``row_step``
        or the data is shorter than ``height * row_step``.
    """
    order = ">" if is_bigendian else "<"
    names, formats, offsets = [], [], []
    for f in fields:
        if f.name in names or f.datatype not in DATATYPES or not f.name:
            continue
        base = np.dtype(order + DATATYPES[f.datatype])
        count = max(int(f.count), 1)
        if f.offset + base.itemsize * count > point_step:
            raise CloudFormatError(f"field {f.name!r} (offset {f.offset}) lies outside point_step {point_step}")
        names.append(f.name)
        formats.append(base if count == 1 else (base, (count,)))
        offsets.append(int(f.offset))
    if point_step <= 0:
        raise CloudFormatError(f"point_step {point_step} is not positive")
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})
    n = width * height
    if n == 0:
        return {name: np.zeros((0,) + dtype[name].shape, dtype=dtype[name].base.newbyteorder("=")) for name in names}
    if row_step < width * point_step:
        raise CloudFormatError(f"row_step {row_step} is shorter than width x point_step = {width * point_step}")
    data = np.asarray(data, dtype=np.uint8).reshape(-1)
    if len(data) < height * row_step - (row_step - width * point_step):
        raise CloudFormatError(f"data has {len(data)} bytes, the header needs {height * row_step}")
    if row_step != width * point_step and height > 1:
        # Padded rows: drop the padding of each row (one reshape, no loop over points).
        if len(data) < height * row_step:
            data = np.concatenate([data, np.zeros(height * row_step - len(data), dtype=np.uint8)])
        data = data[:height * row_step].reshape(height, row_step)[:, :width * point_step]
    records = np.frombuffer(np.ascontiguousarray(data), dtype=dtype, count=n)
    out = {}
    for name in names:
        column = records[name]
        out[name] = column.astype(column.dtype.newbyteorder("="), copy=True)
    return out


def pointcloud2_fields(xyz_dtype: str = "f4", extra: tuple[tuple[str, str], ...] = ()) -> tuple[list[tuple[str, int, int]], int]:
    """The (name, offset, datatype) layout x y z intensity + ``extra`` fields, packed, and its point_step."""
    layout, offset = [], 0
    for name, kind in (("x", xyz_dtype), ("y", xyz_dtype), ("z", xyz_dtype), ("intensity", "f4"), *extra):
        layout.append((name, offset, _DATATYPE_OF[np.dtype(kind).str[1:]]))
        offset += np.dtype(kind).itemsize
    return layout, offset


def offsets_from_field(values: np.ndarray, stamp_ns: int) -> tuple[np.ndarray, str]:
    """Per-point times (any unit, relative or absolute) -> s relative to the header stamp.

    Parameters
    ----------
    values : (N,) numeric, the raw time field
    stamp_ns : the header stamp, ns

    Returns
    -------
    offsets : (N,) float64, s, ``point time - header stamp``
    how : a short description of what was detected (e.g. ``"relative ns"``)
    """
    values = np.asarray(values)
    if len(values) == 0:
        return np.zeros(0), "empty"
    integer = values.dtype.kind in "iu"
    v = values.astype(np.float64)
    lo, hi = float(v.min()), float(v.max())
    span = hi - lo
    stamp = stamp_ns * 1e-9
    if span > 0:
        unit = min(_UNITS, key=lambda u: abs(np.log10(span * u / _NOMINAL_SWEEP)))
    else:  # one point or all at one time: floats are seconds, integers nanoseconds
        unit = 1.0e-9 if integer else 1.0
    relative_gap = min(abs(lo * unit), abs(hi * unit))
    absolute_gap = min(abs(lo * unit - stamp), abs(hi * unit - stamp))
    name = {1.0: "s", 1.0e-6: "us", 1.0e-9: "ns"}[unit]
    if relative_gap <= absolute_gap:
        return v * unit, f"relative {name}"
    if integer:
        # Subtract the stamp in integer units first: no float rounding of 1e18 ns.
        unit_ns = _UNIT_NS[unit]
        ref, rest = divmod(stamp_ns, unit_ns)
        return (values.astype(np.int64) - ref).astype(np.float64) * unit - rest * 1e-9, f"absolute {name}"
    return v * unit - stamp, f"absolute {name}"
