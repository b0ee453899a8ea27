"""Source ``simulated``: a folder written by ``rocksight simulate sequence``.

``DIR/bag`` (a ROS 2 bag), ``DIR/calibration.yaml`` and, when present,
``DIR/groundtruth.tum`` (the IMU/body frame's poses in the gravity-aligned
world frame), which the sequence carries as :attr:`groundtruth`. Other files
of the folder (scene meshes, ...) are not read here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rocksight.errors import InputError
from rocksight.io.sequences.base import RigCalibration, SequenceSource, register_source
from rocksight.io.sequences.calibration import CALIBRATION_FILE

__all__ = ["BAG_DIR", "GROUNDTRUTH_FILE", "SimulatedFolderSequence"]

BAG_DIR = "bag"
GROUNDTRUTH_FILE = "groundtruth.tum"


def _is_simulated(path: Path) -> bool:
    return path.is_dir() and (path / BAG_DIR).is_dir() and (path / CALIBRATION_FILE).is_file()


def _open(path: Path, calibration: Any = None, **options: Any) -> SimulatedFolderSequence:
    return SimulatedFolderSequence(path, calibration=calibration, **options)


# Registered before the bag sources (imported below) so a simulated folder is
# recognised as such first: it holds a bag.
register_source(SequenceSource("simulated", "a folder written by 'rocksight simulate sequence' (bag/, "
                               "calibration.yaml, groundtruth.tum)", _is_simulated, _open))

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

