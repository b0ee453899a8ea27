"""Plain-text point clouds: ``.xyz``, ``.txt``, ``.xyzrgb``, ``.csv``.

One point per line, values separated by whitespace, commas or semicolons (taken
from the first data line). Lines before the first all-numeric line are header
lines and are skipped (``#`` and ``//`` lines among them); after that, lines
starting with ``#`` are comments. If the last header line has one name per
column (``x y z r g b``, CloudCompare's ``//X,Y,Z,R,G,B,Nx,Ny,Nz,...``) the columns are taken by name:
``x y z``, colour ``red green blue`` / ``r g b``, normals ``nx ny nz`` /
``normal_x ...``, any other column an attribute of that name. Without names:
columns 0-2 are x y z; columns 3-5, then 6-8, are normals when (for 90 % of
rows) they are unit vectors, else colour when they all lie in 0..255 and are
integers or all lie in 0..1; any other column ``i`` becomes attribute ``col{i}``.
Colour given as 0-1 floats is scaled to 0-255. Attribute columns whose values
are all integers that fit int32 are stored as int32, others as float64.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from rocksight.cloud import ColoredCloud
from rocksight.errors import InputError
from rocksight.io._common import (
    COLOR_NAMES,
    NORMAL_NAMES,
    XYZ_NAMES,
    attribute_columns,
    find_triplet,
    float_format,
    make_cloud,
    one_line,
    rgb_from_channels,
    write_rows,
)

_MAX_HEADER_LINES = 200
_COMMENTS = ("#", "//")  # header/comment prefixes; in the data only "#" (numpy's fast path)
_SPLIT = re.compile(r"[,;\s]+")


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def load_table(path: Path) -> tuple[np.ndarray, list[str] | None]:
    """The numeric table of a text file, (rows, columns) float64, and the header's column names if it has them."""
    try:
        with open(path, encoding="utf-8-sig") as f:
            header_lines = 0
            last_header = None
            first_data = None
            at_end = False
            for _ in range(_MAX_HEADER_LINES):
                line = f.readline()
                if not line:
                    at_end = True
                    break
                stripped = line.strip()
                tokens = [t for t in _SPLIT.split(stripped) if t]
                if tokens and not stripped.startswith(_COMMENTS) and all(_is_number(t) for t in tokens):
                    first_data = stripped
                    break
                header_lines += 1
                if tokens:
                    last_header = stripped
    except UnicodeDecodeError:
        raise InputError("not a text point cloud (the file holds non-text bytes)", path) from None
    except OSError as error:
        raise InputError(f"cannot read file: {one_line(error)}", path) from None
    if first_data is None:
        if at_end:
            raise InputError("contains no points", path)
        raise InputError(f"no numeric data line in the first {_MAX_HEADER_LINES} lines", path)

    delimiter = "," if "," in first_data else (";" if ";" in first_data else None)
    try:
        table = np.loadtxt(
            path,
            dtype=np.float64,
            delimiter=delimiter,
            comments="#",
            skiprows=header_lines,
            ndmin=2,
            encoding="utf-8-sig",
        )
    except (ValueError, UnicodeDecodeError) as error:
        raise InputError(f"malformed text data: {one_line(error)}", path) from None

    names = None
    if last_header is not None:
        text = last_header.lstrip("#/ \t")
        tokens = [t.strip().strip("\"'") for t in (text.split(delimiter) if delimiter else text.split())]
        tokens = [t for t in tokens if t]
        if len(tokens) == table.shape[1] and not all(_is_number(t) for t in tokens):
            names = tokens
    return table, names


def read_text(path: Path) -> ColoredCloud:
    """Read a text point cloud (see the module docstring for the column rules)."""
    table, names = load_table(path)
    ncols = table.shape[1]
    if ncols < 3:
        raise InputError(f"a text point cloud needs at least 3 columns (x y z), found {ncols}", path)

    rgb = normals = None
    attributes: dict[str, np.ndarray] = {}
    if names is not None:
        index = {name: j for j, name in enumerate(names)}
        xyz_names = find_triplet(names, XYZ_NAMES) or tuple(names[:3])
        used = [index[n] for n in xyz_names]
        color_names = find_triplet(names, COLOR_NAMES)
        if color_names is not None:
            color_cols = [index[n] for n in color_names]
            used += color_cols
            rgb = rgb_from_channels(table[:, color_cols])
        normal_names = find_triplet(names, NORMAL_NAMES)
        if normal_names is not None:
            normal_cols = [index[n] for n in normal_names]
            used += normal_cols
            normals = table[:, normal_cols]
        xyz = table[:, [index[n] for n in xyz_names]]
        for j, name in enumerate(names):
            if j not in used:
                attributes[name] = _attribute(table[:, j])
    else:
        xyz = table[:, :3]
        used = [0, 1, 2]
        # up to two triples after x y z, each normals (unit vectors, tested first:
        # 0-1 colour is almost never of unit length) or colour
        for start in (3, 6):
            if ncols < start + 3 or used[-1] != start - 1:
                break
            block = table[:, start : start + 3]
            if normals is None and _looks_like_normals(block):
                normals = block
            elif rgb is None and _looks_like_color(block):
                rgb = rgb_from_channels(block)
            else:
                break
            used += [start, start + 1, start + 2]
        for j in range(ncols):
            if j not in used:
                attributes[f"col{j}"] = _attribute(table[:, j])
    return make_cloud(path, xyz, rgb, normals, attributes)


def _looks_like_color(values: np.ndarray) -> bool:
    finite = values[np.isfinite(values)]
    if finite.size == 0 or finite.min() < 0 or finite.max() > 255:
        return False
    return bool(finite.max() <= 1.0 or np.all(finite == np.rint(finite)))


def _looks_like_normals(values: np.ndarray) -> bool:
    finite = values[np.isfinite(values).all(axis=1)]
    if len(finite) == 0:
        return False
    length = np.linalg.norm(finite, axis=1)
    return bool(np.mean(np.abs(length - 1.0) < 1e-2) > 0.9)


def _attribute(column: np.ndarray) -> np.ndarray:
    if (
        column.size
        and np.isfinite(column).all()
        and np.all(column == np.rint(column))
        and np.abs(column).max() <= np.iinfo(np.int32).max
    ):
        return column.astype(np.int32)
    return column.copy()


def write_text(path: Path, cloud: ColoredCloud, *, delimiter: str = " ") -> None:
    """Write ``cloud`` as text: a ``# x y z [red green blue] [nx ny nz] attrs...`` header, one point per line.

    Floats are written with enough digits to read back exactly (9 significant
    digits for values that are exact float32, 17 otherwise); NaN as ``nan``.
    A comma-separated file (``delimiter=","``) gets a header line without ``#``.
    """
    names = ["x", "y", "z"]
    columns = [cloud.xyz[:, j] for j in range(3)]
    if cloud.rgb is not None:
        names += ["red", "green", "blue"]
        columns += [cloud.rgb[:, j] for j in range(3)]
    if cloud.normals is not None:
        names += ["nx", "ny", "nz"]
        columns += [cloud.normals[:, j] for j in range(3)]
    for name, values in attribute_columns(cloud, path, "text", names):
        names.append(name)
        columns.append(values)
    formats = [float_format(c) for c in columns]
    table = np.empty(len(cloud), dtype=[(f"f{j}", c.dtype) for j, c in enumerate(columns)])
    for j, c in enumerate(columns):
        table[f"f{j}"] = c
    header = delimiter.join(names) if delimiter == "," else "# " + delimiter.join(names)
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(header + "\n")
        write_rows(f, table, formats, delimiter)
