"""Source ``simulated``: a folder written by ``rocksight simulate sequence``.

``DIR/bag`` (a ROS 2 bag), ``DIR/calibration.yaml`` and, when present,
``DIR/groundtruth.tum`` (the IMU/body frame's poses in the gravity-aligned
world frame), which the sequence carries as :attr:`groundtruth`, and
``DIR/exposure.csv`` (the true exposure time of each image, which a ROS image
message cannot carry), which fills :attr:`CameraImage.exposure`. Other files
of the folder (scene meshes, ...) are not read here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from rocksight.errors import InputError
from rocksight.io.sequences.base import CameraImage, Message, RigCalibration, SequenceSource, register_source
from rocksight.io.sequences.calibration import CALIBRATION_FILE

__all__ = ["BAG_DIR", "GROUNDTRUTH_FILE", "SimulatedFolderSequence"]

BAG_DIR = "bag"
GROUNDTRUTH_FILE = "groundtruth.tum"
EXPOSURE_FILE = "exposure.csv"
# An image takes the exposure of the row stamped within this of it (s): the file keeps 1 us.
_EXPOSURE_MATCH = 1.0e-4


def _is_simulated(path: Path) -> bool:
    return path.is_dir() and (path / BAG_DIR).is_dir() and (path / CALIBRATION_FILE).is_file()


def _open(path: Path, calibration: Any = None, **options: Any) -> SimulatedFolderSequence:
    return SimulatedFolderSequence(path, calibration=calibration, **options)


# A simulated folder holds a bag (and a scene PLY): its priority puts it before
# the bag and scan-folder sources.
register_source(SequenceSource("simulated", "a folder written by 'rocksight simulate sequence' (bag/, "
                               "calibration.yaml, groundtruth.tum)", _is_simulated, _open, priority=10))

from rocksight.io.sequences.rosbag import RosbagSequence  # noqa: E402


class SimulatedFolderSequence(RosbagSequence):
    """The bag of a simulated sequence folder, with the folder's calibration and ground truth.

    Parameters
    ----------
    folder : the folder ``rocksight simulate sequence -o`` wrote
    calibration : overrides ``folder/calibration.yaml`` when given
    options : as for :class:`RosbagSequence` (topics, reorder window)
    """

    def __init__(self, folder: str | Path, *, calibration: str | Path | RigCalibration | None = None,
                 **options: Any):
        from rocksight.io.trajectory import read_tum

        folder = Path(folder)
        if not _is_simulated(folder):
            raise InputError(f"not a simulated sequence folder (needs {BAG_DIR}/ and {CALIBRATION_FILE})", folder)
        super().__init__(folder / BAG_DIR, calibration=calibration or folder / CALIBRATION_FILE, **options)
        self.name = folder.name
        self.folder = folder
        truth = folder / GROUNDTRUTH_FILE
        self.groundtruth = read_tum(truth) if truth.exists() else None
        self._exposure = _read_exposures(folder / EXPOSURE_FILE)

    def __iter__(self) -> Iterator[Message]:
        stamps, values = self._exposure
        for message in super().__iter__():
            if isinstance(message, CameraImage) and len(stamps):
                k = int(np.clip(np.searchsorted(stamps, message.stamp), 1, len(stamps) - 1)) if len(stamps) > 1 else 0
                k = k - 1 if k > 0 and abs(stamps[k - 1] - message.stamp) < abs(stamps[k] - message.stamp) else k
                if abs(stamps[k] - message.stamp) <= _EXPOSURE_MATCH:
                    message = dataclasses.replace(message, exposure=float(values[k]))
            yield message


def _read_exposures(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(stamps, exposure times) of ``exposure.csv`` (``t exposure_s ...`` per line), empty when absent."""
    if not path.exists():
        return np.zeros(0), np.zeros(0)
    try:
        rows = np.loadtxt(path, comments="#", ndmin=2)
    except ValueError as exc:
        raise InputError(f"not a table of 't exposure_s ...' rows: {exc}", path) from None
    if rows.size == 0:
        return np.zeros(0), np.zeros(0)
    if rows.shape[1] < 2 or not np.all(np.isfinite(rows[:, :2])) or np.any(np.diff(rows[:, 0]) <= 0):
        raise InputError("needs increasing stamps and finite exposure times in its first two columns", path)
    return rows[:, 0], rows[:, 1]

