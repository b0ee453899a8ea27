"""NPZ (numpy archive) reading and writing.

An NPZ cloud holds ``xyz`` (N, 3), optionally ``rgb`` (N, 3) or (N, 4) (alpha
dropped; uint8, or any numeric type scaled as in ``rgb_from_channels``) and
``normals`` (N, 3). Every other array whose first dimension is N becomes an
attribute, in archive order; arrays of any other shape (metadata, scalars) are
ignored. Pickled object arrays are refused.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from rocksight.cloud import ColoredCloud
from rocksight.errors import InputError
from rocksight.io._common import make_cloud, native, one_line, rgb_from_channels

_CORE = ("xyz", "rgb", "normals")


def read_npz(path: Path) -> ColoredCloud:
    """Read a cloud from an ``.npz`` archive."""
    with open(path, "rb") as f:
        magic = f.read(6)
    if magic == b"\x93NUMPY":
        raise InputError("is a single .npy array, not an .npz archive with an 'xyz' array", path)
    if not magic.startswith(b"PK"):
        raise InputError("not an NPZ file (not a zip archive)", path)
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except Exception as error:  # BadZipFile, ValueError (pickles, bad headers), EOFError, OSError
        raise InputError(f"cannot read NPZ file: {one_line(error)}", path) from None
    if "xyz" not in arrays:
        raise InputError(f"NPZ file has no 'xyz' array (arrays: {', '.join(arrays) or 'none'})", path)
    xyz = arrays["xyz"]
    if xyz.ndim != 2 or xyz.shape[1] != 3 or xyz.dtype.kind not in "iuf":
        raise InputError(f"'xyz' must be a numeric (N, 3) array, got {xyz.dtype} {xyz.shape}", path)
    n = len(xyz)

    rgb = None
    if "rgb" in arrays:
        raw = arrays["rgb"]
        if raw.ndim != 2 or raw.shape[0] != n or raw.shape[1] not in (3, 4) or raw.dtype.kind not in "biuf":
            raise InputError(f"'rgb' must be a numeric ({n}, 3) array, got {raw.dtype} {raw.shape}", path)
        rgb = rgb_from_channels(raw[:, :3])
    normals = None
    if "normals" in arrays:
        raw = arrays["normals"]
        if raw.shape != (n, 3) or raw.dtype.kind not in "iuf":
            raise InputError(f"'normals' must be a numeric ({n}, 3) array, got {raw.dtype} {raw.shape}", path)
        normals = raw
    attributes = {
        name: native(values)
        for name, values in arrays.items()
        if name not in _CORE and values.ndim >= 1 and values.shape[0] == n
    }
    return make_cloud(path, xyz, rgb, normals, attributes)


def write_npz(path: Path, cloud: ColoredCloud, *, compress: bool = False) -> None:
    """Write ``cloud`` as ``.npz``: ``xyz`` float64, ``rgb`` uint8, ``normals`` float64, attributes as-is.

    Written entry by entry with ``np.lib.format.write_array`` (what ``np.savez``
    does), so attribute names such as ``file`` cannot clash with keyword arguments.
    """
    arrays: dict[str, np.ndarray] = {"xyz": cloud.xyz}
    if cloud.rgb is not None:
        arrays["rgb"] = cloud.rgb
    if cloud.normals is not None:
        arrays["normals"] = cloud.normals
    for name, values in cloud.attributes.items():
        if name in _CORE:
            raise InputError(f"attribute {name!r} has the name of a core NPZ array; rename it", path)
        if np.asarray(values).dtype.kind == "O":
            raise InputError(f"attribute {name!r} is an object array, which NPZ stores only as a pickle", path)
        arrays[name] = values
    compression = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(path, mode="w", compression=compression, allowZip64=True) as zf:
        for name, values in arrays.items():
            with zf.open(f"{name}.npy", mode="w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.ascontiguousarray(values), allow_pickle=False)
