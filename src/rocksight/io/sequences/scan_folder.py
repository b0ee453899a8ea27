"""Source ``scans``: a folder of PLY/PCD files, one LiDAR scan each.

Scan times, in order of preference:

1. ``times.txt`` in the folder: one time (s) per line, as many as scans;
2. numeric file names (``1692000000.123456.pcd``, ``1692000000123456789.ply``):
   decimal names are seconds; integer names take the unit (s, ms, us, ns) that
   makes the median scan period closest to 0.1 s, except consecutive small
   integers (``000000.pcd``, ``000001.pcd``, ...), which are frame numbers;
3. otherwise 10 Hz from 0.

Scans come in sorted file-name order (numeric names by value). LiDAR only; the
calibration is optional (identity extrinsic; a ``calibration.yaml`` in the
folder is used when present). Per-point times come from a ``t`` / ``time`` /
``timestamp`` / ``offset_time`` attribute when a file has one (any unit,
relative or absolute, see :func:`~rocksight.io.sequences.pointcloud2.offsets_from_field`).
Points with non-finite coordinates are dropped.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from rocksight.errors import InputError
from rocksight.io.sequences.base import LidarScan, RigCalibration, SequenceSource, Trajectory, register_source
from rocksight.io.sequences.calibration import CALIBRATION_FILE, resolve_calibration
from rocksight.io.sequences.pointcloud2 import INTENSITY_FIELDS, TIME_FIELDS, offsets_from_field

__all__ = ["ScanFolderSequence", "SCAN_EXTENSIONS", "TIMES_FILE", "scan_times"]

SCAN_EXTENSIONS = (".ply", ".pcd")
TIMES_FILE = "times.txt"
_DEFAULT_RATE = 10.0  # Hz, when nothing gives the times
_NOMINAL_PERIOD = 0.1  # s
_NUMBER = re.compile(r"^\d+(\.\d+)?$")


def _scan_files(folder: Path) -> list[Path]:
    files = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in SCAN_EXTENSIONS
             and not p.name.startswith(".")]
    if files and all(_NUMBER.match(p.stem) for p in files):
        return sorted(files, key=lambda p: (float(p.stem), p.name))
    return sorted(files, key=lambda p: p.name)


def scan_times(folder: Path, files: list[Path]) -> tuple[np.ndarray, str]:
    """(M,) scan times in s, and where they came from (``times.txt``, ``file names``, ``10 Hz``)."""
    times_file = folder / TIMES_FILE
    if times_file.is_file():
        values = []
        for number, line in enumerate(times_file.read_text(encoding="utf-8").splitlines(), start=1):
            line = line.split("#", 1)[0].strip()
            if not line:
                continue
            try:
                values.append(float(line.split()[0]))
            except ValueError:
                raise InputError(f"line {number}: not a time in seconds: {line!r}", times_file) from None
        times = np.array(values)
        if len(times) != len(files):
            raise InputError(f"has {len(times)} times but the folder has {len(files)} scan files", times_file)
        if not np.isfinite(times).all() or (np.diff(times) <= 0).any():
            k = int(np.argmax(~np.isfinite(times[1:]) | (np.diff(times) <= 0))) + 1 if len(times) > 1 else 0
            raise InputError(f"time {k + 1} ({times[k]!r}) is not finite or not after the previous one", times_file)
        return times, TIMES_FILE
    stems = [p.stem for p in files]
    if stems and all(_NUMBER.match(s) for s in stems):
        if any("." in s for s in stems):
            return np.array([float(s) for s in stems]), "file names (s)"
        ints = np.array([int(s) for s in stems], dtype=np.int64)
        steps = np.diff(ints)
        frame_numbers = len(ints) == 1 or (np.all(steps == 1) and ints[0] < 1_000_000)
        if not frame_numbers and np.all(steps > 0):
            period = float(np.median(steps))
            unit = min((1.0, 1e-3, 1e-6, 1e-9), key=lambda u: abs(np.log10(period * u / _NOMINAL_PERIOD)))
            name = {1.0: "s", 1e-3: "ms", 1e-6: "us", 1e-9: "ns"}[unit]
            base = int(ints[0])
            return (ints - base).astype(np.float64) * unit + base * unit, f"file names ({name})"
    return np.arange(len(files)) / _DEFAULT_RATE, f"{_DEFAULT_RATE:g} Hz (no times.txt, no numeric names)"


class ScanFolderSequence:
    """A folder of PLY/PCD scans as a LiDAR-only :class:`~rocksight.io.sequences.base.Sequence`.

    Attributes
    ----------
    files : list of Path, in scan order
    stamps : (M,) float64, s (IMU clock: file time + ``lidar.time_offset``)
    times_source : where the times came from
    has_imu, has_camera : always False
    """

    groundtruth: Trajectory | None = None
    has_imu = False
    has_camera = False

    def __init__(self, folder: str | Path, *, calibration: str | Path | RigCalibration | None = None, **options: Any):
        folder = Path(folder)
        if options:
            raise InputError(f"a scan folder takes no options {sorted(options)}", folder)
        if not folder.is_dir():
            raise InputError("not a folder of scans", folder)
        self.folder = folder
        self.name = folder.name
        self.files = _scan_files(folder)
        if not self.files:
            raise InputError(f"no scan files ({', '.join(SCAN_EXTENSIONS)}) in the folder", folder)
        if calibration is None and not (folder / CALIBRATION_FILE).is_file():
            self.calibration = RigCalibration()
        else:
            self.calibration, _ = resolve_calibration(calibration, [folder], folder)
        times, self.times_source = scan_times(folder, self.files)
        self.stamps = times + self.calibration.lidar.time_offset

    def __len__(self) -> int:
        return len(self.files)

    def __iter__(self) -> Iterator[LidarScan]:
        from rocksight.io import read_cloud

        for path, stamp in zip(self.files, self.stamps):
            cloud = read_cloud(path)
            finite = np.isfinite(cloud.xyz).all(axis=1)
            attrs = {k: v[finite] for k, v in cloud.attributes.items()}
            lower = {k.lower(): k for k in attrs}
            offsets = None
            time_key = next((lower[n] for n in TIME_FIELDS if n in lower and attrs[lower[n]].ndim == 1), None)
            if time_key is not None:
                stamp_ns = int(round(stamp * 1e9))
                offsets = offsets_from_field(attrs.pop(time_key), stamp_ns)[0]
            intensity_key = next((lower[n] for n in INTENSITY_FIELDS if n in lower and attrs[lower[n]].ndim == 1),
                                 None)
            intensity = None if intensity_key is None else attrs.pop(intensity_key).astype(np.float32)
            fields = {k: v for k, v in attrs.items() if v.ndim == 1}
            if cloud.rgb is not None:
                fields["rgb"] = cloud.rgb[finite]
            yield LidarScan(stamp=float(stamp), xyz=cloud.xyz[finite], offsets=offsets, intensity=intensity,
                            fields=fields, topic="scans")


def _is_scan_folder(path: Path) -> bool:
    if not path.is_dir() or (path / "metadata.yaml").exists():
        return False
    return any(p.suffix.lower() in SCAN_EXTENSIONS for p in path.iterdir() if p.is_file())


def _open(path: Path, calibration: Any = None, **options: Any) -> ScanFolderSequence:
    return ScanFolderSequence(path, calibration=calibration, **options)


register_source(SequenceSource("scans", "a folder of PLY/PCD files, one scan each (times from times.txt, "
                               "numeric file names, or 10 Hz)", _is_scan_folder, _open, priority=40))
