"""LAS / LAZ reading and writing via laspy (LAZ through the lazrs backend).

Coordinates are computed in float64 from the stored integers, scale and
offset (``X * scale + offset``), so state-plane / UTM coordinates of 1e5-1e6 m
keep their full stored precision. Colour is 16-bit in LAS; files whose colour
never exceeds 255 are taken to store 8-bit values in the 16-bit fields (many
writers do this), otherwise values are divided by 257. A point format with
colour fields that are zero everywhere is read as colourless. Standard
dimensions other than coordinates and colour (``intensity``, ``classification``,
``return_number``, ``gps_time`` ...) become attributes unless they are zero for
every point (i.e. not recorded); extra-bytes dimensions always do, except
``nx ny nz`` / ``normal_x ...`` extra dimensions, which become normals.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rocksight.cloud import ColoredCloud
from rocksight.errors import InputError
from rocksight.io._common import (
    NORMAL_NAMES,
    attribute_columns,
    find_triplet,
    make_cloud,
    native,
    one_line,
    rgb_from_channels,
)

_COORDS = ("X", "Y", "Z")
_COLOR = ("red", "green", "blue")
# finest power-of-ten scale (m) used when writing, and the coarsest
_FINEST_SCALE_EXP = -6
_COARSEST_SCALE_EXP = 0
_INT32_SPAN = 2**31 - 1


def read_las(path: Path) -> ColoredCloud:
    """Read a LAS or LAZ file."""
    import laspy

    # laspy raises LaspyException, lazrs errors, ValueError and struct errors alike
    try:
        with laspy.open(path) as reader:
            header = reader.header
    except Exception as error:
        raise InputError(f"not a valid LAS/LAZ file: {one_line(error)}", path) from None
    declared = header.point_count
    if not header.are_points_compressed:
        record = header.point_format.size
        held = max(path.stat().st_size - header.offset_to_point_data, 0) // max(record, 1)
        if held < declared:
            raise InputError(f"truncated LAS file: header declares {declared} points, the file holds {held}", path)
    try:
        las = laspy.read(path)
    except Exception as error:
        raise InputError(f"corrupt or truncated LAS/LAZ data: {one_line(error)}", path) from None
    header = las.header
    n = len(las.points)
    if n < declared:
        raise InputError(f"truncated LAS file: header declares {declared} points, the file holds {n}", path)
    scales = np.asarray(header.scales, dtype=np.float64)
    offsets = np.asarray(header.offsets, dtype=np.float64)
    xyz = np.empty((n, 3), dtype=np.float64)
    for j, name in enumerate(_COORDS):
        xyz[:, j] = np.asarray(las[name], dtype=np.float64) * scales[j] + offsets[j]

    dim_names = list(las.point_format.dimension_names)
    extra = set(las.point_format.extra_dimension_names)
    rgb = None
    if all(c in dim_names for c in _COLOR):
        channels = np.column_stack([np.asarray(las[c]) for c in _COLOR])
        if channels.any():
            rgb = rgb_from_channels(channels)

    normals = None
    normal_names = find_triplet(extra, NORMAL_NAMES)
    used = set(_COORDS) | set(_COLOR)
    if normal_names is not None:
        used.update(normal_names)
        normals = np.column_stack([np.asarray(las[c], dtype=np.float64) for c in normal_names])

    attributes: dict[str, np.ndarray] = {}
    for name in dim_names:
        if name in used:
            continue
        values = native(np.asarray(las[name]))
        if name in extra or values.any():
            attributes[name] = values
    return make_cloud(path, xyz, rgb, normals, attributes)


def _scale_and_offset(xyz: np.ndarray, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Per axis: a power-of-ten scale (1e-6 m when the extent allows) and an integer-metre offset at the centre."""
    lo = xyz.min(axis=0)
    hi = xyz.max(axis=0)
    offsets = np.round((lo + hi) / 2.0)
    half_span = np.maximum(np.abs(hi - offsets), np.abs(lo - offsets))
    scales = np.empty(3)
    for j in range(3):
        for exp in range(_FINEST_SCALE_EXP, _COARSEST_SCALE_EXP + 1):
            scale = 10.0**exp
            if half_span[j] / scale < 0.99 * _INT32_SPAN:
                scales[j] = scale
                break
        else:
            raise InputError(f"coordinates span {2 * half_span[j]:.3g} m, too wide for LAS integers", path)
    return scales, offsets


def write_las(path: Path, cloud: ColoredCloud, *, compress: bool) -> None:
    """Write ``cloud`` as LAS 1.4 (point format 7 with colour, 6 without), LAZ when ``compress``.

    The scale is the finest power of ten (at most 1e-6 m) that fits the cloud's
    extent in LAS's int32 coordinates, so a 4 km wide cloud keeps 1 um
    resolution. Colour is written as 16-bit (value * 257). Normals go to extra
    dimensions ``nx ny nz`` (float32). Attributes named like a standard
    dimension of the point format (``intensity``, ``classification`` ...) fill
    it; the others become extra-bytes dimensions.

    Raises
    ------
    InputError
        If any point has non-finite coordinates (LAS stores integers), or an
        attribute does not fit the standard dimension it names.
    """
    import laspy

    bad = ~cloud.finite
    if bad.any():
        raise InputError(
            f"LAS cannot store non-finite coordinates ({int(bad.sum())} of {len(cloud)} points); "
            "drop them first or write PLY/PCD/NPZ",
            path,
        )
    point_format = 7 if cloud.rgb is not None else 6
    header = laspy.LasHeader(point_format=point_format, version="1.4")
    scales, offsets = _scale_and_offset(cloud.xyz, path)
    header.scales = scales
    header.offsets = offsets
    standard = set(header.point_format.dimension_names)
    reserved = [*_COORDS, "x", "y", "z", *_COLOR] + (["nx", "ny", "nz"] if cloud.normals is not None else [])
    columns = attribute_columns(cloud, path, "LAS", reserved)

    extra_columns: list[tuple[str, np.ndarray]] = []
    if cloud.normals is not None:
        extra_columns += [(c, cloud.normals[:, j].astype(np.float32)) for j, c in enumerate(("nx", "ny", "nz"))]
    standard_columns: list[tuple[str, np.ndarray]] = []
    for name, values in columns:
        (standard_columns if name in standard else extra_columns).append((name, values))
    for name, _ in extra_columns:
        if len(name.encode("utf-8")) > 32:
            raise InputError(f"attribute name {name!r} is longer than LAS's 32-byte limit", path)
    if extra_columns:
        header.add_extra_dims([laspy.ExtraBytesParams(name=c, type=v.dtype) for c, v in extra_columns])

    las = laspy.LasData(header)
    integer = np.empty((len(cloud), 3), dtype=np.int32)
    for j in range(3):
        integer[:, j] = np.rint((cloud.xyz[:, j] - offsets[j]) / scales[j]).astype(np.int32)
    las.X, las.Y, las.Z = integer[:, 0], integer[:, 1], integer[:, 2]
    if cloud.rgb is not None:
        rgb16 = cloud.rgb.astype(np.uint16) * np.uint16(257)
        las.red, las.green, las.blue = rgb16[:, 0], rgb16[:, 1], rgb16[:, 2]
    for name, values in standard_columns:
        target = np.asarray(las[name]).dtype
        if values.dtype.kind == "f" and target.kind in "iu" and not np.all(np.equal(np.mod(values, 1), 0)):
            raise InputError(f"attribute {name!r} has non-integer values; LAS {name} is an integer field", path)
        try:
            las[name] = values.astype(target) if _fits(values, target) else _raise_range(name, target, path)
        except InputError:
            raise
        except Exception as error:  # laspy rejects values too wide for a bit field
            raise InputError(f"attribute {name!r} does not fit LAS {name}: {one_line(error)}", path) from None
    for name, values in extra_columns:
        las[name] = values
    las.write(str(path), do_compress=compress)


def _fits(values: np.ndarray, target: np.dtype) -> bool:
    if target.kind == "f" or values.size == 0:
        return True
    info = np.iinfo(target)
    return bool(np.isfinite(values).all()) and values.min() >= info.min and values.max() <= info.max


def _raise_range(name: str, target: np.dtype, path: Path) -> np.ndarray:
    info = np.iinfo(target)
    raise InputError(f"attribute {name!r} has values outside LAS {name}'s range {info.min}..{info.max}", path)
