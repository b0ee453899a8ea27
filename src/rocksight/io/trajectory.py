"""Trajectories in TUM format: ``t x y z qx qy qz qw`` per line (the format ``evo`` reads).

``t`` in seconds, position in metres, the unit quaternion (scalar last) of the
rotation of ``T_world_body``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rocksight.errors import InputError
from rocksight.io._common import read_text_file
from rocksight.io.atomic import atomic_path
from rocksight.io.sequences.base import Trajectory

__all__ = ["read_tum", "write_tum"]

# |q| may differ from 1 by this much (rounded text files); beyond it the line is an error.
_QUATERNION_TOL = 1.0e-3


def read_tum(path: str | Path) -> Trajectory:
    """Read a TUM trajectory file.

    Lines starting with ``#`` (and text after a ``#``) are comments; blank
    lines are skipped. Quaternions within 1e-3 of unit length are normalised.

    Raises
    ------
    InputError
        Missing file, a line without 8 numbers, non-finite values, a quaternion
        far from unit length, stamps that are not strictly increasing (unsorted
        or duplicate), or no pose at all; the message names the file and line.
    """
    from scipy.spatial.transform import Rotation

    path = Path(path)
    text = read_text_file(path, "trajectory")
    rows: list[list[float]] = []
    line_numbers: list[int] = []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").split()
        if len(parts) != 8:
            raise InputError(f"line {number}: expected 8 numbers (t x y z qx qy qz qw), got {len(parts)}", path)
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            raise InputError(f"line {number}: not a number in {line!r}", path) from None
        line_numbers.append(number)
    if not rows:
        raise InputError("trajectory file holds no pose", path)
    data = np.array(rows)
    lines = np.array(line_numbers)
    bad = ~np.isfinite(data).all(axis=1)
    if bad.any():
        raise InputError(f"line {lines[np.argmax(bad)]}: non-finite value", path)
    stamps = data[:, 0]
    back = np.diff(stamps) <= 0
    if back.any():
        k = int(np.argmax(back)) + 1
        what = "duplicate" if stamps[k] == stamps[k - 1] else "unsorted"
        raise InputError(f"line {lines[k]}: {what} stamp {stamps[k]!r} (after {stamps[k - 1]!r}); "
                         "stamps must be strictly increasing", path)
    q = data[:, 4:8]
    norm = np.linalg.norm(q, axis=1)
    far = np.abs(norm - 1.0) > _QUATERNION_TOL
    if far.any():
        k = int(np.argmax(far))
        raise InputError(f"line {lines[k]}: quaternion norm {norm[k]:.6g} is not 1", path)
    T = np.zeros((len(data), 4, 4))
    T[:, :3, :3] = Rotation.from_quat(q / norm[:, None]).as_matrix()
    T[:, :3, 3] = data[:, 1:4]
    T[:, 3, 3] = 1.0
    return Trajectory(stamps=stamps, T=T)


def write_tum(path: str | Path, traj: Trajectory, *, header: str | None = None) -> None:
    """Write ``traj`` as a TUM file (atomically).

    Stamps get 9 decimals (ns), positions and quaternions 10 significant
    digits. ``header`` (optional) is written as ``#`` comment lines first.
    """
    from scipy.spatial.transform import Rotation

    if len(traj) == 0:
        raise ValueError("cannot write an empty trajectory")
    q = Rotation.from_matrix(traj.rotations).as_quat()  # (x, y, z, w)
    q[q[:, 3] < 0] *= -1.0  # one sign per rotation: w >= 0
    table = np.column_stack([traj.stamps, traj.positions, q])
    lines = [] if header is None else [f"# {h}" for h in header.splitlines()]
    lines.append("# t x y z qx qy qz qw")
    body = "\n".join(f"{r[0]:.9f} {r[1]:.10g} {r[2]:.10g} {r[3]:.10g} {r[4]:.10g} {r[5]:.10g} {r[6]:.10g} {r[7]:.10g}"
                     for r in table.tolist())
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n" + body + "\n", encoding="utf-8")
