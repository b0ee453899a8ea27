"""``calibration.yaml``: read and write the rig calibration (DESIGN §4).

The file has ``imu``, ``lidar`` and (optional) ``camera`` sections. Transforms
are 4x4 row-major lists, ``T_a_b`` maps ``b`` into ``a``. Missing optional keys
take the defaults of the dataclasses in :mod:`rocksight.io.sequences.base`;
unknown keys give a warning; anything else wrong is an :class:`InputError`
naming the file and the key.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from rocksight.errors import InputError
from rocksight.io._common import read_text_file
from rocksight.io.atomic import write_text_atomic
from rocksight.io.sequences.base import (
    CameraCalibration,
    ImuCalibration,
    LidarCalibration,
    RigCalibration,
)

__all__ = ["CALIBRATION_FILE", "calibration_from_dict", "calibration_to_dict", "calibration_yaml", "check_calibration",
           "load_calibration", "resolve_calibration",
           "write_calibration"]

#: The file name a sequence folder carries its calibration under.
CALIBRATION_FILE = "calibration.yaml"

# Rotation blocks must be orthonormal to this tolerance (files written with 6
# decimals pass); they are then re-orthonormalised to machine precision.
_ROTATION_TOL = 1.0e-4

_NONNEGATIVE = {"acc_noise_density", "gyro_noise_density", "acc_random_walk", "gyro_random_walk", "range_noise"}
_POSITIVE = {"gravity"}
_SECTIONS = {"imu": ImuCalibration, "lidar": LidarCalibration, "camera": CameraCalibration}


def load_calibration(path: str | Path) -> RigCalibration:
    """Read a ``calibration.yaml``.

    Raises
    ------
    InputError
        Missing or unreadable file, YAML syntax error, a section or value of the
        wrong type or shape, a negative noise, a ``T_*`` that is not a rigid
        transform, camera intrinsics that are not 4 numbers; the message names
        the file and the key.
    """
    import yaml

    path = Path(path)
    text = read_text_file(path, "calibration")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise InputError(f"YAML syntax error{where}: {problem}", path) from None
    return calibration_from_dict(data, path)


def write_calibration(path: str | Path, calib: RigCalibration) -> None:
    """Write ``calib`` as a ``calibration.yaml`` (atomically) that :func:`load_calibration` reads back exactly."""
    write_text_atomic(path, calibration_yaml(calib))


def calibration_yaml(calib: RigCalibration) -> str:
    """The YAML text of ``calib``: floats in shortest round-trip form, one transform row per line."""
    import yaml

    class _Dumper(yaml.SafeDumper):
        pass

    def _list(dumper: yaml.SafeDumper, value: list) -> yaml.Node:
        # A list of numbers (a transform row, intrinsics) on one line; a list of rows in block style.
        flow = all(not isinstance(v, (list, dict)) for v in value)
        return dumper.represent_sequence("tag:yaml.org,2002:seq", value, flow_style=flow)

    _Dumper.add_representer(list, _list)
    header = "# rocksight rig calibration (DESIGN.md section 4). T_a_b maps b into a; times in s.\n"
    return header + yaml.dump(calibration_to_dict(calib), Dumper=_Dumper, sort_keys=False, width=200)


def calibration_to_dict(calib: RigCalibration) -> dict[str, Any]:
    """Plain-Python (YAML/JSON-ready) form of ``calib``."""
    out: dict[str, Any] = {}
    for name in ("imu", "lidar", "camera"):
        section = getattr(calib, name)
        if section is None:
            continue
        out[name] = {f.name: _plain(getattr(section, f.name)) for f in fields(section)}
    return out


def calibration_from_dict(data: Any, path: str | Path | None = None) -> RigCalibration:
    """Validate a parsed calibration mapping (see :func:`load_calibration`)."""
    if data is None:
        raise InputError("calibration file is empty", path)
    if not isinstance(data, dict):
        raise InputError(f"calibration must be a mapping with imu/lidar/camera sections, got {type(data).__name__}",
                         path)
    for key in data:
        if key not in _SECTIONS:
            warnings.warn(f"{path}: unknown calibration section {key!r} ignored", stacklevel=3)
    sections: dict[str, Any] = {}
    for name, cls in _SECTIONS.items():
        raw = data.get(name)
        if raw is None:
            sections[name] = None if name == "camera" else cls()
            continue
        if not isinstance(raw, dict):
            raise InputError(f"calibration section {name!r} must be a mapping, got {type(raw).__name__}", path)
        if name == "camera" and "intrinsics" not in raw:
            raise InputError("camera.intrinsics missing: give [fx, fy, cx, cy] in pixels", path)
        sections[name] = _section(name, cls, raw, path)
    return RigCalibration(imu=sections["imu"], lidar=sections["lidar"], camera=sections["camera"])


# --------------------------------------------------------------------------- helpers


def _section(name: str, cls: type, raw: dict, path: str | Path | None) -> Any:
    known = {f.name: f for f in fields(cls)}
    values: dict[str, Any] = {}
    for key, value in raw.items():
        where = f"{name}.{key}"
        if key not in known:
            warnings.warn(f"{path}: unknown calibration key {where!r} ignored", stacklevel=4)
            continue
        if key == "topic":
            if value is None:
                value = ""
            if not isinstance(value, str):
                raise InputError(f"{where} must be a topic name (text), got {value!r}", path)
            values[key] = value
        elif key.startswith("T_"):
            values[key] = _transform(value, where, path)
        elif key in ("width", "height"):
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise InputError(f"{where} must be a positive integer (pixels), got {value!r}", path)
            values[key] = int(value)
        elif key in ("intrinsics", "distortion"):
            numbers = _numbers(value, 4, where, path)
            if key == "intrinsics" and (numbers[0] <= 0 or numbers[1] <= 0):
                raise InputError(f"{where}: focal lengths fx, fy must be positive, got {numbers[:2]}", path)
            values[key] = numbers
        else:
            number = _number(value, where, path)
            if key in _NONNEGATIVE and number < 0:
                raise InputError(f"{where} must not be negative, got {number}", path)
            if key in _POSITIVE and number <= 0:
                raise InputError(f"{where} must be positive, got {number}", path)
            values[key] = number
    return cls(**values)


def _number(value: Any, where: str, path: str | Path | None) -> float:
    if isinstance(value, str):
        # YAML 1.1 (PyYAML) reads exponents without a dot, like 1e-3, as text.
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{where} must be a number, got {value!r}", path)
    number = float(value)
    if not math.isfinite(number):
        raise InputError(f"{where} must be finite, got {value!r}", path)
    return number


def _numbers(value: Any, count: int, where: str, path: str | Path | None) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != count:
        raise InputError(f"{where} must be a list of {count} numbers, got {value!r}", path)
    return tuple(_number(v, f"{where}[{i}]", path) for i, v in enumerate(value))


def _transform(value: Any, where: str, path: str | Path | None) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != 4 or any(
            not isinstance(row, (list, tuple)) or len(row) != 4 for row in value):
        raise InputError(f"{where} must be a 4x4 list of rows (row-major)", path)
    T = np.array([[_number(v, f"{where}[{i}][{j}]", path) for j, v in enumerate(row)] for i, row in enumerate(value)])
    if not np.allclose(T[3], (0.0, 0.0, 0.0, 1.0), atol=_ROTATION_TOL):
        raise InputError(f"{where}: last row must be 0 0 0 1, got {T[3].tolist()}", path)
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=_ROTATION_TOL) or np.linalg.det(R) < 0:
        raise InputError(f"{where} is not a rigid transform: its rotation block is not a rotation "
                         f"(orthonormal, det +1)", path)
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-12, rtol=0.0):
        U, _, Vt = np.linalg.svd(R)
        T[:3, :3] = U @ Vt
    T[3] = (0.0, 0.0, 0.0, 1.0)
    return T


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def check_calibration(calib: RigCalibration, path: str | Path | None = None) -> RigCalibration:
    """Raise InputError if a transform of ``calib`` (built in code, not read from a file) is not rigid."""
    from rocksight.geometry.transforms import is_rigid

    transforms = [("lidar.T_imu_lidar", calib.lidar.T_imu_lidar)]
    if calib.camera is not None:
        transforms.append(("camera.T_imu_cam", calib.camera.T_imu_cam))
    for name, T in transforms:
        if not is_rigid(T, _ROTATION_TOL):
            raise InputError(f"calibration {name} is not a rigid transform (rotation not orthonormal with det +1)",
                             path)
    return calib


def resolve_calibration(calibration: str | Path | RigCalibration | None, search: list[Path],
                        path: str | Path) -> tuple[RigCalibration, Path | None]:
    """The calibration a sequence uses, and the file it came from.

    ``calibration`` given (a file or a :class:`RigCalibration`) wins; else the
    first ``calibration.yaml`` found in the ``search`` folders.

    Raises
    ------
    InputError
        "no calibration: pass --calibration FILE" (naming ``path``) when there is none.
    """
    if isinstance(calibration, RigCalibration):
        return check_calibration(calibration), None
    if calibration is not None:
        return load_calibration(calibration), Path(calibration)
    for folder in search:
        candidate = folder / CALIBRATION_FILE
        if candidate.is_file():
            return load_calibration(candidate), candidate
    raise InputError("no calibration: pass --calibration FILE (or put a calibration.yaml beside the bag)", path)
