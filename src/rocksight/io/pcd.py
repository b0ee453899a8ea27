"""PCD (Point Cloud Library) reading and writing via pypcd4.

Reading handles ``ascii``, ``binary`` and ``binary_compressed`` data: pypcd4
parses the header and decodes binary data; ASCII data is parsed here (any
whitespace between values, packed colour kept exact). A packed
``rgb`` or ``rgba`` field (float32 or uint32 holding ``0xAARRGGBB`` bits, PCL's
convention) is unpacked to uint8 RGB; the alpha byte is dropped. Separate
``r g b`` / ``red green blue`` fields are scaled like PLY colour.
``normal_x normal_y normal_z`` become normals; every other field (``curvature``,
``intensity``, ``label`` ...) becomes an attribute; a field with COUNT k > 1
becomes an (N, k) attribute; PCL padding fields named ``_`` are skipped.
Organised clouds (HEIGHT > 1) are read in row-major order, NaN padding kept.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pypcd4 import Encoding, MetaData, PointCloud

from rocksight.cloud import ColoredCloud
from rocksight.errors import InputError
from rocksight.io._common import (
    COLOR_NAMES,
    NORMAL_NAMES,
    attribute_columns,
    coordinate_dtype,
    find_triplet,
    float_format,
    make_cloud,
    native,
    one_line,
    rgb_from_channels,
    write_rows,
)

_PACKED_COLOR = ("rgb", "rgba")
_PADDING_PREFIX = "#$%&~~"  # pypcd4's internal name for PCL's "_" padding fields


def read_pcd(path: Path) -> ColoredCloud:
    """Read a PCD file (ascii, binary or binary_compressed)."""
    meta, header_end = _read_header(path)
    if meta.data == Encoding.ASCII:
        columns = _read_ascii(path, meta, header_end)
    else:
        columns = _read_binary(path, meta, header_end)

    xyz_names = find_triplet(columns, (("x", "y", "z"),))
    if xyz_names is None:
        raise InputError(f"PCD file has no x, y, z fields (found: {', '.join(columns)})", path)
    n = meta.points
    xyz = np.column_stack([columns[c].astype(np.float64) for c in xyz_names]) if n else np.empty((0, 3))
    used = set(xyz_names)

    rgb = None
    packed = next((c for c in columns if c.lower() in _PACKED_COLOR and columns[c].ndim == 1), None)
    if packed is not None:
        used.add(packed)
        rgb = _unpack_rgb(columns[packed])
    else:
        color_names = find_triplet(columns, COLOR_NAMES)
        if color_names is not None:
            used.update(color_names)
            rgb = rgb_from_channels(np.column_stack([columns[c] for c in color_names]))

    normals = None
    normal_names = find_triplet(columns, NORMAL_NAMES)
    if normal_names is not None:
        used.update(normal_names)
        normals = np.column_stack([columns[c].astype(np.float64) for c in normal_names])

    attributes = {c: native(v) for c, v in columns.items() if c not in used}
    return make_cloud(path, xyz, rgb, normals, attributes)


def _read_header(path: Path) -> tuple[MetaData, int]:
    """The parsed header and the byte offset where the data starts."""
    lines: list[str] = []
    with open(path, "rb") as f:
        while True:
            raw = f.readline(1 << 16)
            if not raw:
                raise InputError("not a PCD file (no DATA line in the header)", path)
            try:
                line = raw.decode("ascii").strip()
            except UnicodeDecodeError:
                raise InputError("not a PCD file (binary bytes in the header)", path) from None
            if line and not line.startswith("#"):
                lines.append(line)
            if line.upper().startswith("DATA"):
                break
            if len(lines) > 30:
                raise InputError("not a PCD file (no DATA line in the header)", path)
        end = f.tell()
    try:
        meta = MetaData.parse_header(lines)
    except Exception as error:  # pydantic.ValidationError, KeyError, ValueError
        detail = one_line(error)
        errors = getattr(error, "errors", None)
        if callable(errors):  # pydantic: name the header keys at fault
            try:
                keys = sorted({str(e["loc"][0]).upper() for e in errors() if e.get("loc")})
                detail = "missing or invalid " + ", ".join(keys)
            except Exception:
                pass
        raise InputError(f"corrupt PCD header: {detail}", path) from None
    if not (len(meta.fields) == len(meta.size) == len(meta.type) == len(meta.count)):
        raise InputError("corrupt PCD header: FIELDS, SIZE, TYPE and COUNT have different lengths", path)
    try:
        meta.build_dtype()
    except KeyError as error:
        raise InputError(f"corrupt PCD header: unsupported TYPE/SIZE {error}", path) from None
    return meta, end


def _read_binary(path: Path, meta: MetaData, header_end: int) -> dict[str, np.ndarray]:
    if meta.data == Encoding.BINARY:
        itemsize = meta.build_dtype().itemsize
        held = (path.stat().st_size - header_end) // max(itemsize, 1)
        if held < meta.points:
            raise InputError(f"truncated PCD file: header declares {meta.points} points, the file holds {held}", path)
    try:
        pc = PointCloud.from_path(path)
    except Exception as error:  # pypcd4 raises lzf, struct, numpy and RuntimeError alike
        raise InputError(f"corrupt or truncated PCD data: {one_line(error)}", path) from None
    data = pc.pc_data
    if len(data) != meta.points:
        raise InputError(
            f"truncated PCD file: header declares {meta.points} points, the file holds {len(data)}", path
        )
    columns: dict[str, np.ndarray] = {}
    for name, count in zip(meta.fields, meta.count):
        if name.startswith(_PADDING_PREFIX):
            continue
        if count == 1:
            columns[name] = data[name]
        else:
            columns[name] = np.column_stack([data[f"{name}__{i:04d}"] for i in range(count)])
    return columns


def _read_ascii(path: Path, meta: MetaData, header_end: int) -> dict[str, np.ndarray]:
    """ASCII data parsed as float64 (any whitespace between values), then cast to the declared types.

    A packed colour field is kept as float64 so ``_unpack_rgb`` can tell an
    integer-printed ``0xAARRGGBB`` (what PCL writes) from a float-printed one.
    """
    import io

    width = sum(meta.count)
    try:
        with open(path, "rb") as f:
            f.seek(header_end)
            text = io.TextIOWrapper(f, encoding="ascii")
            table = np.loadtxt(text, dtype=np.float64, comments=None, ndmin=2, max_rows=meta.points)
    except (ValueError, UnicodeDecodeError) as error:
        raise InputError(f"malformed PCD ascii data: {one_line(error)}", path) from None
    if meta.points and len(table) < meta.points:
        raise InputError(
            f"truncated PCD file: header declares {meta.points} points, the file holds {len(table)}", path
        )
    if meta.points and table.shape[1] != width:
        raise InputError(
            f"malformed PCD ascii data: {table.shape[1]} values per line, the header declares {width}", path
        )
    table = table.reshape(meta.points, width)
    columns: dict[str, np.ndarray] = {}
    j = 0
    for name, kind, size, count in zip(meta.fields, meta.type, meta.size, meta.count):
        block = table[:, j : j + count]
        j += count
        if name.startswith(_PADDING_PREFIX):
            continue
        if name.lower() in _PACKED_COLOR and count == 1:
            columns[name] = block[:, 0]
            continue
        dtype = np.dtype(f"{kind.lower()}{size}")
        values = block.astype(dtype) if kind == "F" else np.rint(np.nan_to_num(block)).astype(dtype)
        columns[name] = values[:, 0] if count == 1 else values
    return columns


def _unpack_rgb(packed: np.ndarray) -> np.ndarray:
    """(N,) packed 0xAARRGGBB -> (N, 3) uint8.

    float32/uint32/int32 fields read from binary data hold the bits directly.
    float64 columns come from ASCII files: integer values are the packed
    integer, other values are the float whose bits hold the colour.
    """
    packed = native(packed)
    if packed.dtype == np.float64:
        finite = np.isfinite(packed)
        vals = np.where(finite, packed, 0.0)
        if np.all(vals == np.rint(vals)) and vals.max(initial=0.0) >= 1.0:
            bits = np.clip(vals, 0, 2**32 - 1).astype(np.uint64).astype(np.uint32)
        else:
            bits = vals.astype(np.float32).view(np.uint32)
    elif packed.dtype.itemsize == 4:
        bits = packed.view(np.uint32)
    else:  # an unusual 1/2/8-byte field: use its integer value
        bits = packed.astype(np.uint64).astype(np.uint32)
    rgb = np.empty((len(bits), 3), dtype=np.uint8)
    rgb[:, 0] = (bits >> 16) & 0xFF
    rgb[:, 1] = (bits >> 8) & 0xFF
    rgb[:, 2] = bits & 0xFF
    return rgb


def write_pcd(path: Path, cloud: ColoredCloud, *, binary: bool = True, compress: bool = False) -> None:
    """Write ``cloud`` as PCD: DATA ascii (``binary=False``), binary, or binary_compressed (``compress=True``).

    Fields: ``x y z`` (F4, or F8 for large coordinates as in PLY), ``rgb``
    (packed 0x00RRGGBB: F4 bits in binary data, PCL's PointXYZRGB convention;
    U4 integer in ascii data), ``normal_x normal_y normal_z`` (F4),
    then the attributes in their own dtypes.
    """
    coord_type = coordinate_dtype(cloud.xyz)
    arrays = [cloud.xyz[:, j].astype(coord_type) for j in range(3)]
    names = ["x", "y", "z"]
    if cloud.rgb is not None:
        rgb = cloud.rgb.astype(np.uint32)
        names.append("rgb")
        packed = (rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]
        # binary: F4 bits (PCL's PointXYZRGB); ascii: the U4 integer, since a
        # float-printed packed colour loses its bits
        arrays.append(packed.view(np.float32) if binary else packed)
    if cloud.normals is not None:
        names += ["normal_x", "normal_y", "normal_z"]
        arrays += [cloud.normals[:, j].astype(np.float32) for j in range(3)]
    for name, values in attribute_columns(cloud, path, "PCD", names + ["rgba"]):
        if values.dtype.kind not in "iuf":
            raise InputError(f"attribute {name!r} has dtype {values.dtype}, which PCD cannot store", path)
        names.append(name)
        arrays.append(values)
    bad = [n for n in names if not n.isascii() or not n.isprintable()]
    if bad:
        raise InputError(f"attribute name {bad[0]!r} cannot be written to a PCD header", path)
    pc = PointCloud.from_points(arrays, names, [a.dtype for a in arrays])
    if binary:
        pc.save(path, encoding=Encoding.BINARY_COMPRESSED if compress else Encoding.BINARY)
        return
    # pypcd4 prints floats as %.10f, which loses small values: print them exactly instead
    formats = [float_format(a) for a in arrays]
    with open(path, "w", encoding="ascii", newline="\n") as f:
        f.write(pc.metadata.compose_header(data=Encoding.ASCII))
        write_rows(f, pc.pc_data, formats)
