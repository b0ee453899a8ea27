"""PLY reading and writing.

Reading parses the header itself and loads the ``vertex`` element with one
vectorised numpy call (``np.fromfile`` for binary, ``np.loadtxt`` for ASCII),
stopping there: faces and other elements after the vertices are never read, so
a large mesh costs no more than its vertices. Layouts this fast path does not
handle (a list property in the vertex element, or a list element stored before
the vertices in a binary file) fall back to plyfile, which reads everything.
Binary writing is a header and one write of the vertex table's bytes, the bytes
plyfile writes (a test compares them), without importing plyfile (a few
milliseconds of every ``rocksight segment``); ASCII uses plyfile's header plus
``write_rows`` (plyfile's own ASCII writer calls ``np.savetxt`` once per row).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rocksight.cloud import COLOUR_SEEN, ColoredCloud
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

_PLY_TYPES = {
    "char": "i1", "int8": "i1",
    "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4",
    "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4",
    "double": "f8", "float64": "f8",
}  # fmt: skip
_MAX_HEADER_LINES = 100_000
# numpy type code -> the PLY type name plyfile writes for it
_PLY_NAMES = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort", "i4": "int", "u4": "uint", "f4": "float",
              "f8": "double"}
_COMMENT = "written by rocksight"


class _Element:
    def __init__(self, name: str, count: int):
        self.name = name
        self.count = count
        self.properties: list[tuple[str, str]] = []  # (name, numpy type code)
        self.has_list = False


def _parse_header(f, path: Path) -> tuple[str, list[_Element], int]:
    """Read the header from binary file ``f``; return (format, elements, header line count)."""
    first = f.readline(64)
    if first.strip() != b"ply":
        raise InputError("not a PLY file (it does not start with 'ply')", path)
    fmt = None
    elements: list[_Element] = []
    for n_lines in range(2, _MAX_HEADER_LINES):
        raw = f.readline(1 << 16)
        if not raw:
            raise InputError("truncated PLY header (no 'end_header')", path)
        try:
            words = raw.decode("ascii").split()
        except UnicodeDecodeError:
            raise InputError(f"corrupt PLY header (non-ASCII bytes on line {n_lines})", path) from None
        if not words or words[0] in ("comment", "obj_info"):
            continue
        key = words[0]
        if key == "format" and len(words) >= 2:
            fmt = words[1]
            if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise InputError(f"unknown PLY format {fmt!r}", path)
        elif key == "element" and len(words) == 3:
            try:
                count = int(words[2])
            except ValueError:
                raise InputError(f"bad element count on header line {n_lines}: {raw.strip()!r}", path) from None
            if count < 0:
                raise InputError(f"negative element count on header line {n_lines}", path)
            elements.append(_Element(words[1], count))
        elif key == "property" and elements:
            if len(words) == 5 and words[1] == "list":
                elements[-1].has_list = True
                elements[-1].properties.append((words[4], "list"))
            elif len(words) == 3 and words[1] in _PLY_TYPES:
                elements[-1].properties.append((words[2], _PLY_TYPES[words[1]]))
            else:
                raise InputError(f"bad property on header line {n_lines}: {raw.strip()!r}", path)
        elif key == "end_header":
            if fmt is None:
                raise InputError("PLY header has no 'format' line", path)
            return fmt, elements, n_lines
        else:
            raise InputError(f"unexpected PLY header line {n_lines}: {raw.strip()[:60]!r}", path)
    raise InputError("PLY header too long (no 'end_header')", path)


def _read_vertices(path: Path) -> np.ndarray:
    """The vertex element as a structured array (native byte order not guaranteed)."""
    try:
        return _read_vertices_fast(path)
    except InputError:
        raise
    except (ValueError, TypeError, OSError, EOFError, MemoryError) as error:
        raise InputError(f"cannot read PLY file: {one_line(error)}", path) from None


def _read_vertices_fast(path: Path) -> np.ndarray:
    with open(path, "rb") as f:
        fmt, elements, n_header_lines = _parse_header(f, path)
        names = [e.name for e in elements]
        if "vertex" not in names:
            raise InputError(f"PLY file has no 'vertex' element (elements: {', '.join(names) or 'none'})", path)
        index = names.index("vertex")
        vertex = elements[index]
        before = elements[:index]
        if vertex.has_list or (fmt != "ascii" and any(e.has_list for e in before)):
            return _read_vertices_plyfile(path)
        if vertex.count == 0:
            return np.empty(0, dtype=[(n, t) for n, t in vertex.properties])
        if fmt == "ascii":
            return _read_ascii(f, vertex, sum(e.count for e in before), path)
        order = "<" if fmt == "binary_little_endian" else ">"
        offset = sum(e.count * _dtype(e, order).itemsize for e in before)
        dtype = _dtype(vertex, order)
        f.seek(offset, 1)
        data = np.fromfile(f, dtype=dtype, count=vertex.count)
        if len(data) < vertex.count:
            raise InputError(
                f"truncated PLY file: header declares {vertex.count} vertices, the file holds {len(data)}", path
            )
        return data


def _dtype(element: _Element, order: str) -> np.dtype:
    return np.dtype([(name, order + code) for name, code in element.properties])


def _read_ascii(f, vertex: _Element, skip_lines: int, path: Path) -> np.ndarray:
    """ASCII vertex rows: one row per line; rows of preceding elements are skipped."""
    import io

    text = io.TextIOWrapper(f, encoding="ascii", errors="replace")
    try:
        table = np.loadtxt(
            text, dtype=np.float64, comments=None, skiprows=skip_lines, max_rows=vertex.count, ndmin=2
        )
    except ValueError as error:
        raise InputError(f"malformed PLY vertex data: {one_line(error)}", path) from None
    finally:
        text.detach()
    if len(table) < vertex.count:
        raise InputError(
            f"truncated PLY file: header declares {vertex.count} vertices, the file holds {len(table)}", path
        )
    if table.shape[1] != len(vertex.properties):
        raise InputError(
            f"malformed PLY vertex data: {table.shape[1]} values per line, header declares "
            f"{len(vertex.properties)} properties",
            path,
        )
    data = np.empty(vertex.count, dtype=_dtype(vertex, "="))
    for j, (name, _) in enumerate(vertex.properties):
        data[name] = table[:, j]
    return data


def _read_vertices_plyfile(path: Path) -> np.ndarray:
    """Fallback for layouts the fast path skips; list properties of the vertex element are dropped."""
    import plyfile

    try:
        ply = plyfile.PlyData.read(str(path))
    except (plyfile.PlyParseError, ValueError, TypeError, OSError, EOFError, MemoryError) as error:
        raise InputError(f"cannot read PLY file: {one_line(error)}", path) from None
    data = ply["vertex"].data
    keep = [p.name for p in ply["vertex"].properties if not isinstance(p, plyfile.PlyListProperty)]
    return data[keep]


def _float64_columns(data: np.ndarray, names) -> np.ndarray:
    """(N, len(names)) float64: the fields ``names`` of the structured ``data``, each cast into its column.

    The values of ``column_stack`` of each field's ``astype(float64)``, without the per-field copies."""
    out = np.empty((len(data), len(names)))
    for j, name in enumerate(names):
        out[:, j] = data[name]
    return out


def read_ply(path: Path) -> ColoredCloud:
    """Read a PLY point cloud (ASCII, binary little- or big-endian).

    ``x y z`` -> xyz (float64); ``red green blue`` (or ``r g b``,
    ``diffuse_red ...``) -> rgb, scaled to 8 bit if stored as ushort or float;
    ``nx ny nz`` -> normals; every other scalar vertex property -> an attribute
    with the file's dtype, in file order. Other elements (faces, ...) are ignored.
    A ``colour_seen`` property (uchar, 0 = no camera saw the point) is the
    per-point colour-known mask (:attr:`ColoredCloud.colour_known`); without one,
    float colour channels with a NaN/inf value in a row mark that row unknown
    (``colour_seen`` 0, its non-finite channels 0). No other colour value (black, grey) is
    read as unknown: it is a colour.
    """
    data = _read_vertices(path)
    names = list(data.dtype.names or ())
    xyz_names = find_triplet(names, (("x", "y", "z"),))
    if xyz_names is None:
        raise InputError(f"PLY vertex element has no x, y, z properties (found: {', '.join(names)})", path)
    xyz = _float64_columns(data, xyz_names)
    used = set(xyz_names)
    rgb = normals = None
    extra = {}
    color_names = find_triplet(names, COLOR_NAMES)
    if color_names is not None:
        used.update(color_names)
        channels = np.column_stack([data[n] for n in color_names])
        rgb = rgb_from_channels(channels)
        if rgb is not None and channels.dtype.kind == "f" and COLOUR_SEEN not in names:
            # float colour with NaN/inf: unambiguously unknown there (not black) -> the colour_seen mask
            known = np.isfinite(channels).all(axis=1)
            if not known.all():
                extra[COLOUR_SEEN] = known.astype(np.uint8)
    normal_names = find_triplet(names, NORMAL_NAMES)
    if normal_names is not None:
        used.update(normal_names)
        normals = _float64_columns(data, normal_names)
    attributes = {n: native(data[n]) for n in names if n not in used}
    return make_cloud(path, xyz, rgb, normals, {**attributes, **extra})


def write_ply(path: Path, cloud: ColoredCloud, *, binary: bool = True) -> None:
    """Write ``cloud`` as PLY (binary little-endian, or ASCII).

    Properties, in order: ``x y z`` (float32, or double when float32 would lose
    more than 0.1 mm or |coord| > 1e4 m), ``red green blue`` uchar, ``nx ny nz``
    float32, then each attribute in its own dtype (see ``narrow_for_file``);
    an (N, k) attribute becomes ``name_0 .. name_{k-1}``.
    """
    reserved = ["x", "y", "z"]
    fields: list[tuple[str, np.ndarray]] = []
    coord_type = coordinate_dtype(cloud.xyz)
    for j, name in enumerate("xyz"):
        fields.append((name, cloud.xyz[:, j].astype(coord_type)))
    if cloud.rgb is not None:
        reserved += ["red", "green", "blue"]
        fields += [(name, cloud.rgb[:, j]) for j, name in enumerate(("red", "green", "blue"))]
    if cloud.normals is not None:
        reserved += ["nx", "ny", "nz"]
        fields += [(name, cloud.normals[:, j].astype(np.float32)) for j, name in enumerate(("nx", "ny", "nz"))]
    fields += attribute_columns(cloud, path, "PLY", reserved)
    for name, _ in fields:
        if not name.isascii():
            raise InputError(f"attribute name {name!r} is not ASCII, which PLY requires", path)

    table = np.empty(len(cloud), dtype=[(name, "<" + values.dtype.str[1:]) for name, values in fields])
    for name, values in fields:
        table[name] = values
    names = [_PLY_NAMES.get(table.dtype[name].str[1:]) for name in table.dtype.names]
    if binary and all(names):  # plyfile's header and bytes
        header = ["ply", "format binary_little_endian 1.0", f"comment {_COMMENT}", f"element vertex {len(table)}"]
        header += [f"property {kind} {name}" for kind, name in zip(names, table.dtype.names)]
        with open(path, "wb") as f:
            f.write(("\n".join([*header, "end_header"]) + "\n").encode("ascii"))
            f.write(table.view(np.uint8))  # its bytes, not a copy of them
        return
    import plyfile

    element = plyfile.PlyElement.describe(table, "vertex")
    ply = plyfile.PlyData([element], text=not binary, byte_order="<", comments=[_COMMENT])
    if binary:
        ply.write(str(path))
        return
    formats = [float_format(values) for _, values in fields]
    with open(path, "w", encoding="ascii", newline="\n") as f:
        f.write(ply.header + "\n")
        write_rows(f, table, formats)
