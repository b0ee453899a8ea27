"""``read_cloud`` / ``write_cloud``: pick the format from the file extension."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from rocksight.cloud import ColoredCloud
from rocksight.errors import InputError
from rocksight.io._common import one_line
from rocksight.io.atomic import atomic_path

_TEXT = (".xyz", ".txt", ".xyzrgb", ".csv")
_EXTENSIONS = (".ply", ".pcd", ".las", ".laz", ".npz", *_TEXT)


def supported_extensions() -> tuple[str, ...]:
    """File extensions (lower case, with the dot) that ``read_cloud`` and ``write_cloud`` accept."""
    return _EXTENSIONS


def _extension(path: Path) -> str:
    ext = path.suffix.lower()
    if ext not in _EXTENSIONS:
        shown = repr(ext) if ext else "no extension"
        raise InputError(
            f"unsupported point-cloud file type ({shown}); supported: {', '.join(_EXTENSIONS)}", path
        )
    return ext


def _reader(ext: str) -> Callable[[Path], ColoredCloud]:
    if ext == ".ply":
        from rocksight.io.ply import read_ply

        return read_ply
    if ext == ".pcd":
        from rocksight.io.pcd import read_pcd

        return read_pcd
    if ext in (".las", ".laz"):
        from rocksight.io.las import read_las

        return read_las
    if ext == ".npz":
        from rocksight.io.npz import read_npz

        return read_npz
    from rocksight.io.text import read_text

    return read_text


def check_readable(path: str | Path) -> Path:
    """``path`` as a Path, or InputError if it is missing or not a regular file."""
    path = Path(path)
    if not path.exists():
        raise InputError("file not found", path)
    if path.is_dir():
        raise InputError("is a directory, not a file", path)
    if path.stat().st_size == 0:
        raise InputError("file is empty (0 bytes)", path)
    return path


def read_cloud(path: str | Path) -> ColoredCloud:
    """Read a point cloud, choosing the reader by extension (case-insensitive).

    Parameters
    ----------
    path : str or Path
        ``.ply`` (ascii/binary), ``.pcd`` (ascii/binary/binary_compressed),
        ``.las``/``.laz``, ``.npz``, or text ``.xyz``/``.txt``/``.xyzrgb``/``.csv``.

    Returns
    -------
    ColoredCloud
        Every point of the file in file order, non-finite points included;
        ``xyz`` (N, 3) float64 in the file's units (metres), ``rgb`` (N, 3)
        uint8 or ``None`` when the file has no colour, ``normals`` (N, 3)
        float64 or ``None``, other per-point fields in ``attributes``.

    Raises
    ------
    InputError
        File missing, unsupported extension, unreadable/corrupt/truncated,
        no points, or no point with finite coordinates.
    """
    path = Path(path)
    ext = _extension(path)
    check_readable(path)
    reader = _reader(ext)
    try:
        return reader(path)
    except InputError:
        raise
    except (OSError, ValueError, MemoryError) as error:
        raise InputError(f"cannot read file: {one_line(error)}", path) from None


def write_cloud(path: str | Path, cloud: ColoredCloud, *, binary: bool = True, compress: bool = False) -> None:
    """Write ``cloud`` in the format given by the extension, atomically.

    The data goes to a temporary file beside ``path`` that is renamed onto it
    only when complete, so a failure never leaves a partial file.

    Parameters
    ----------
    path : str or Path
        ``.ply``, ``.pcd``, ``.las``, ``.laz``, ``.npz``, ``.xyz``, ``.txt``,
        ``.xyzrgb`` (space-separated text) or ``.csv`` (comma-separated).
    cloud : ColoredCloud
    binary : bool
        PLY and PCD: binary (default) or ASCII. Ignored by other formats.
    compress : bool
        PCD: ``binary_compressed`` data; NPZ: deflate. LAZ is chosen by the
        ``.laz`` extension.

    Raises
    ------
    InputError
        Unsupported extension, missing output folder, unwritable file, or a
        cloud the format cannot hold (e.g. non-finite points in LAS).
    """
    path = Path(path)
    ext = _extension(path)
    if not isinstance(cloud, ColoredCloud):
        raise TypeError(f"write_cloud expects a ColoredCloud, got {type(cloud).__name__}")
    try:
        with atomic_path(path) as tmp:
            if ext == ".ply":
                from rocksight.io.ply import write_ply

                write_ply(tmp, cloud, binary=binary)
            elif ext == ".pcd":
                from rocksight.io.pcd import write_pcd

                write_pcd(tmp, cloud, binary=binary, compress=compress)
            elif ext in (".las", ".laz"):
                from rocksight.io.las import write_las

                write_las(tmp, cloud, compress=ext == ".laz")
            elif ext == ".npz":
                from rocksight.io.npz import write_npz

                write_npz(tmp, cloud, compress=compress)
            else:
                from rocksight.io.text import write_text

                write_text(tmp, cloud, delimiter="," if ext == ".csv" else " ")
    except InputError as error:
        # writers name the temporary file in their messages: name the target instead
        if error.path is not None and Path(error.path).name.startswith(f".{path.name}."):
            raise InputError(error.problem, path) from None
        raise
    except OSError as error:
        raise InputError(f"cannot write file: {one_line(error)}", path) from None
