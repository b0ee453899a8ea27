"""``read_labels``: per-point integer labels (ground truth or predictions)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rocksight.errors import InputError
from rocksight.io._common import one_line

#: Field names accepted as the label field, in order of preference
#: (``scalar_label`` is how CloudCompare saves a scalar field called ``label``).
LABEL_NAMES = ("label", "scalar_label", "labels")
_EXTENSIONS = (".npy", ".npz", ".ply", ".txt", ".csv", ".labels", ".label", ".pcd", ".las", ".laz", ".xyz", ".xyzrgb")


def read_labels(path: str | Path, n_points: int | None = None) -> np.ndarray:
    """Read per-point labels as (N,) uint8.

    Parameters
    ----------
    path : str or Path
        ``.npy`` (a 1-D array); ``.npz`` with a ``label`` array; ``.ply`` (or
        any point-cloud format) with a ``label`` property (``scalar_label`` and
        ``labels`` are accepted too); text (``.txt``, ``.csv``, ``.labels``)
        with one integer per line, or a table whose header names a ``label``
        column.
    n_points : int, optional
        Expected number of labels (the cloud's point count).

    Raises
    ------
    InputError
        Missing file, no label field, non-integer or out-of-range (0..255)
        values, or a count different from ``n_points``.
    """
    from rocksight.io.clouds import check_readable

    path = check_readable(path)
    ext = path.suffix.lower()
    if ext not in _EXTENSIONS:
        raise InputError(f"unsupported label file type ({ext!r}); supported: {', '.join(_EXTENSIONS)}", path)
    if ext == ".npy":
        try:
            values = np.load(path, allow_pickle=False)
        except Exception as error:
            raise InputError(f"cannot read NPY file: {one_line(error)}", path) from None
        if values.ndim == 2 and values.shape[1] == 1:
            values = values[:, 0]
        if values.ndim != 1:
            raise InputError(f"labels must be a 1-D array, got shape {values.shape}", path)
    elif ext == ".npz":
        try:
            with np.load(path, allow_pickle=False) as archive:
                name = next((n for n in LABEL_NAMES if n in archive.files), None)
                if name is None:
                    found = ", ".join(archive.files) or "none"
                    raise InputError(f"NPZ file has no 'label' array (arrays: {found})", path)
                values = archive[name]
        except InputError:
            raise
        except Exception as error:
            raise InputError(f"cannot read NPZ file: {one_line(error)}", path) from None
    elif ext in (".txt", ".csv", ".labels", ".label"):
        values = _labels_from_text(path)
    else:
        from rocksight.io.clouds import read_cloud

        attributes = read_cloud(path).attributes
        name = next((n for n in LABEL_NAMES if n in attributes), None)
        if name is None:
            raise InputError(f"no 'label' field (fields: {', '.join(attributes) or 'none'})", path)
        values = attributes[name]
    labels = _as_uint8(np.asarray(values), path)
    if n_points is not None and len(labels) != n_points:
        raise InputError(f"has {len(labels)} labels but the cloud has {n_points} points", path)
    return labels


def _labels_from_text(path: Path) -> np.ndarray:
    from rocksight.io.text import load_table

    table, names = load_table(path)
    if table.shape[1] == 1:
        return table[:, 0]
    if names is not None:
        lower = [n.lower() for n in names]
        for candidate in LABEL_NAMES:
            if candidate in lower:
                return table[:, lower.index(candidate)]
    raise InputError(
        f"expected one integer label per line, found {table.shape[1]} columns and no 'label' column", path
    )


def _as_uint8(values: np.ndarray, path: Path) -> np.ndarray:
    if values.ndim != 1:
        raise InputError(f"labels must be one value per point, got shape {values.shape}", path)
    if len(values) == 0:
        raise InputError("contains no labels", path)
    if values.dtype.kind == "b":
        return values.astype(np.uint8)
    if values.dtype.kind not in "iuf":
        raise InputError(f"labels must be integers, got dtype {values.dtype}", path)
    if values.dtype.kind == "f":
        if not np.isfinite(values).all():
            raise InputError(f"{int((~np.isfinite(values)).sum())} labels are not finite numbers", path)
        if not np.all(values == np.rint(values)):
            raise InputError("labels must be integers, found fractional values", path)
    lo, hi = values.min(), values.max()
    if lo < 0 or hi > 255:
        raise InputError(f"labels must lie in 0..255, found {lo:g}..{hi:g}", path)
    return values.astype(np.uint8)
