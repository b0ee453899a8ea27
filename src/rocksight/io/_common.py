"""Helpers shared by the format readers and writers: colour scaling, field-name
lookup, dtype narrowing and the checks every reader applies."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from rocksight.cloud import ColoredCloud
from rocksight.errors import InputError

#: Property-name triplets recognised as colour, in order of preference.
COLOR_NAMES: tuple[tuple[str, str, str], ...] = (
    ("red", "green", "blue"),
    ("r", "g", "b"),
    ("diffuse_red", "diffuse_green", "diffuse_blue"),
)
#: Property-name triplets recognised as normals.
NORMAL_NAMES: tuple[tuple[str, str, str], ...] = (
    ("nx", "ny", "nz"),
    ("normal_x", "normal_y", "normal_z"),
)
#: Property-name triplets recognised as coordinates.
XYZ_NAMES: tuple[tuple[str, str, str], ...] = (("x", "y", "z"),)

# Largest |coordinate| written as float32, and the float32 rounding error (m)
# above which a writer switches to float64.
FLOAT32_MAX_COORD = 1.0e4
FLOAT32_MAX_ERROR = 1.0e-4

_INT32 = np.iinfo(np.int32)
_UINT32 = np.iinfo(np.uint32)


def read_text_file(path: Path, kind: str) -> str:
    """The UTF-8 text of ``path``, or an InputError naming it: not found, a folder, unreadable.

    ``kind`` names what the file should be ("calibration", "trajectory") in the message.
    """
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{kind} file not found", path) from None
    except IsADirectoryError:
        raise InputError(f"is a directory, not a {kind} file", path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read {kind} file: {exc}", path) from None


def find_triplet(names: Iterable[str], candidates: Sequence[tuple[str, str, str]]) -> tuple[str, str, str] | None:
    """The first candidate triplet present in ``names`` (case-insensitive), spelled as in ``names``."""
    lower = {}
    for name in names:
        lower.setdefault(name.lower(), name)
    for triplet in candidates:
        if all(t in lower for t in triplet):
            return tuple(lower[t] for t in triplet)  # type: ignore[return-value]
    return None


def native(values: np.ndarray) -> np.ndarray:
    """A contiguous copy of ``values`` in native byte order (file data may be big-endian or memory-mapped)."""
    values = np.asarray(values)
    dtype = values.dtype
    if dtype.byteorder not in ("=", "|"):
        dtype = dtype.newbyteorder("=")
    return np.array(values, dtype=dtype, copy=True, order="C")


def rgb_from_channels(values: np.ndarray) -> np.ndarray | None:
    """Colour channels of any numeric type -> (N, 3) uint8, or ``None`` when no value is usable.

    The scale is decided once per file from the largest finite value:

    - floats whose maximum is <= 1 are 0-1 colour and are multiplied by 255;
    - values up to 255 are 8-bit colour (this also catches 8-bit colour stored
      in 16-bit fields, common in LAS and PLY ``ushort`` files);
    - larger values are 16-bit colour and are divided by 257 (65535 -> 255).

    Values are then rounded and clipped to 0..255. Non-finite values (NaN, inf)
    become 0; if no value at all is finite the colour is treated as missing.

    Parameters
    ----------
    values : (N, 3) numeric array
    """
    values = np.asarray(values)
    if values.dtype == np.uint8:
        return np.ascontiguousarray(values)
    if values.size == 0:
        return np.zeros(values.shape, dtype=np.uint8)
    is_float = values.dtype.kind == "f"
    v = values.astype(np.float64)
    if is_float:
        finite = np.isfinite(v)
        if not finite.any():
            return None
        if not finite.all():
            v = np.where(finite, v, 0.0)
    top = float(v.max())
    if is_float and top <= 1.0:
        v = v * 255.0
    elif top > 255.0:
        v = v / 257.0
    return np.clip(np.rint(v), 0, 255).astype(np.uint8)


def make_cloud(
    path: Path,
    xyz: np.ndarray,
    rgb: np.ndarray | None = None,
    normals: np.ndarray | None = None,
    attributes: dict[str, np.ndarray] | None = None,
) -> ColoredCloud:
    """Build a ColoredCloud from reader output and apply the checks every reader shares.

    Raises
    ------
    InputError
        If the cloud has no points, or no point with three finite coordinates.
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    n = len(xyz)
    if n == 0:
        raise InputError("contains no points", path)
    ok = np.isfinite(xyz)
    if not (ok[:, 0] & ok[:, 1] & ok[:, 2]).any():  # (column by column: all(axis=1) of (N, 3) is ~4x slower)
        raise InputError(f"all {n} points have non-finite coordinates", path)
    try:
        return ColoredCloud(xyz=xyz, rgb=rgb, normals=normals, attributes=attributes or {})
    except InputError as error:
        raise InputError(error.problem, path) from None


def coordinate_dtype(xyz: np.ndarray) -> type[np.floating]:
    """float32 when it keeps the coordinates to ~0.1 mm, otherwise float64.

    float64 is chosen when any finite |coordinate| exceeds 1e4 m or rounding to
    float32 would move any coordinate by more than 1e-4 m.
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    ok = np.isfinite(xyz)
    finite = xyz.reshape(-1) if ok.all() else xyz[ok]  # (a view when all are finite)
    if finite.size == 0:
        return np.float32
    if max(finite.max(), -finite.min()) > FLOAT32_MAX_COORD:  # max |coordinate|, without an |x| array
        return np.float64
    moved = finite.astype(np.float32) - finite  # float64: the rounding of each coordinate
    return np.float64 if max(moved.max(), -moved.min()) > FLOAT32_MAX_ERROR else np.float32


def narrow_for_file(values: np.ndarray, name: str, path: Path, fmt: str) -> np.ndarray:
    """A 1-D attribute column in a dtype PLY/PCD/LAS can store.

    bool -> uint8; int64/uint64 -> int32 or uint32 when the values fit, else
    float64; float16 -> float32; integers and float32/float64 unchanged.

    Raises
    ------
    InputError
        For non-numeric attributes (strings, objects, complex).
    """
    a = native(values)
    kind = a.dtype.kind
    if kind == "b":
        return a.astype(np.uint8)
    if kind in "iu":
        if a.dtype.itemsize <= 4:
            return a
        if a.size == 0:
            return a.astype(np.int32)
        lo, hi = int(a.min()), int(a.max())
        if _INT32.min <= lo and hi <= _INT32.max:
            return a.astype(np.int32)
        if lo >= 0 and hi <= _UINT32.max:
            return a.astype(np.uint32)
        return a.astype(np.float64)
    if kind == "f":
        if a.dtype.itemsize < 4:
            return a.astype(np.float32)
        if a.dtype.itemsize > 8:
            return a.astype(np.float64)
        return a
    raise InputError(f"attribute {name!r} has dtype {a.dtype}, which {fmt} cannot store", path)


def attribute_columns(
    cloud: ColoredCloud, path: Path, fmt: str, reserved: Iterable[str]
) -> list[tuple[str, np.ndarray]]:
    """Flatten the cloud's attributes into named 1-D columns, in attribute order.

    An (N, k) attribute ``name`` becomes columns ``name_0`` .. ``name_{k-1}``.
    Whitespace in names is replaced by ``_``.

    Raises
    ------
    InputError
        If a column name collides with a core field the writer emits
        (``reserved``) or with another column.
    """
    reserved = {r.lower() for r in reserved}
    seen: set[str] = set()
    columns: list[tuple[str, np.ndarray]] = []
    for name, values in cloud.attributes.items():
        values = np.asarray(values)
        base = "_".join(str(name).split()) or "attribute"
        if values.ndim == 1:
            parts = [(base, values)]
        else:
            flat = values.reshape(len(values), -1)
            parts = [(f"{base}_{j}", flat[:, j]) for j in range(flat.shape[1])]
        for col_name, col in parts:
            key = col_name.lower()
            if key in reserved:
                raise InputError(
                    f"attribute {col_name!r} has the name of a field {fmt} output already writes; rename it", path
                )
            if key in seen:
                raise InputError(f"two attributes would both be written as {col_name!r}", path)
            seen.add(key)
            columns.append((col_name, narrow_for_file(col, col_name, path, fmt)))
    return columns


def float_format(values: np.ndarray) -> str:
    """A printf format that reads back exactly: ``%d`` for integers, 9 significant
    digits for values that are exact float32, 17 otherwise."""
    if values.dtype.kind in "iub":
        return "%d"
    as_f64 = values.astype(np.float64)
    finite = as_f64[np.isfinite(as_f64)]
    exact32 = values.dtype.itemsize <= 4 or np.array_equal(finite.astype(np.float32).astype(np.float64), finite)
    return "%.9g" if exact32 else "%.17g"


def write_rows(f, table: np.ndarray, formats: Sequence[str], delimiter: str = " ", chunk: int = 65536) -> None:
    """Write a structured array as text, one row per line (about 3x faster than ``np.savetxt``)."""
    row = delimiter.join(formats) + "\n"
    for start in range(0, len(table), chunk):
        f.write("".join([row % values for values in table[start : start + chunk].tolist()]))


def one_line(error: BaseException) -> str:
    """The first non-empty line of an exception's message, prefixed with its type when the message is bare."""
    text = str(error).strip()
    first = text.splitlines()[0] if text else ""
    return first if first else type(error).__name__
