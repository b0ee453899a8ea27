"""Sensor sequences: the messages a robot records, the rig calibration, and
the one small protocol every source (ROS 1/2 bags, a folder of scans, the
simulator) implements.

A *sequence* yields time-ordered messages: :class:`LidarScan`,
:class:`ImuSample`, :class:`CameraImage`. Every time is in seconds on the IMU
clock: a source adds the calibration's ``time_offset`` of the sensor to its
header stamps (the sensor's stamp, never the bag's log time, which is when a
message arrived). Messages come in the order of :attr:`Message.time`, the
moment a message is complete: for an IMU sample or an image its stamp, for a
LiDAR scan the time of its last point. So when a scan arrives, every IMU
sample up to the end of its sweep has already arrived, which is what
deskewing needs.

Sources register themselves by name (:func:`register_source`) with a test
that recognises a path; :func:`open_sequence` picks the source by name or by
that test.

Frames follow DESIGN §3: world ``G`` (z up), IMU/body ``I``, LiDAR ``L``,
camera ``C`` (optical); ``T_a_b`` maps ``b`` into ``a``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from rocksight.errors import InputError

__all__ = [
    "CameraCalibration",
    "CameraImage",
    "ImuCalibration",
    "ImuSample",
    "LidarCalibration",
    "LidarScan",
    "Message",
    "RigCalibration",
    "Sequence",
    "SequenceSource",
    "Trajectory",
    "open_sequence",
    "register_source",
    "source_names",
]


# --------------------------------------------------------------------------- messages


@dataclass(frozen=True, eq=False)
class LidarScan:
    """One LiDAR sweep, in the LiDAR frame.

    Attributes
    ----------
    stamp : float
        s, IMU clock: the scan's reference time (header stamp + time offset),
        normally the start of the sweep.
    xyz : (N, 3) float64, metres, LiDAR frame; only returns (no-return points
        of organised clouds, zeros and NaNs, are dropped by the reader)
    offsets : (N,) float64 or None
        s, each point's time relative to ``stamp`` (``stamp + offsets`` is the
        point's time); ``None`` when the source has no per-point times.
    intensity : (N,) float32 or None
    fields : dict of str -> (N,) array
        Any other per-point field the source carried (``ring``, ``tag``, ...).
    topic : str
    """

    stamp: float
    xyz: np.ndarray
    offsets: np.ndarray | None = None
    intensity: np.ndarray | None = None
    fields: dict[str, np.ndarray] = field(default_factory=dict)
    topic: str = ""

    def __post_init__(self) -> None:
        xyz = np.ascontiguousarray(self.xyz, dtype=np.float64)
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise ValueError(f"scan xyz must be (N, 3), got {xyz.shape}")
        object.__setattr__(self, "xyz", xyz)
        n = len(xyz)
        if self.offsets is not None:
            offsets = np.ascontiguousarray(self.offsets, dtype=np.float64)
            if offsets.shape != (n,):
                raise ValueError(f"scan offsets must be ({n},), got {offsets.shape}")
            object.__setattr__(self, "offsets", offsets)
        if self.intensity is not None:
            intensity = np.ascontiguousarray(self.intensity, dtype=np.float32)
            if intensity.shape != (n,):
                raise ValueError(f"scan intensity must be ({n},), got {intensity.shape}")
            object.__setattr__(self, "intensity", intensity)

    def __len__(self) -> int:
        return len(self.xyz)

    @property
    def end(self) -> float:
        """s, IMU clock: the time of the last point (``stamp`` without per-point times)."""
        if self.offsets is None or len(self.offsets) == 0:
            return float(self.stamp)
        return float(self.stamp + self.offsets.max())

    @property
    def time(self) -> float:
        """When the message is complete: the end of the sweep."""
        return self.end

    @property
    def times(self) -> np.ndarray | None:
        """(N,) float64 absolute point times (s, IMU clock), or ``None``."""
        return None if self.offsets is None else self.stamp + self.offsets


@dataclass(frozen=True, eq=False)
class ImuSample:
    """One IMU reading in the IMU frame.

    Attributes
    ----------
    stamp : float, s, IMU clock
    gyro : (3,) float64, rad/s, angular rate
    accel : (3,) float64, m/s^2, specific force (a - g: +9.81 along +z when level and still)
    """

    stamp: float
    gyro: np.ndarray
    accel: np.ndarray
    topic: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "gyro", np.asarray(self.gyro, dtype=np.float64).reshape(3))
        object.__setattr__(self, "accel", np.asarray(self.accel, dtype=np.float64).reshape(3))

    @property
    def time(self) -> float:
        return float(self.stamp)


@dataclass(frozen=True, eq=False)
class CameraImage:
    """One camera frame (not undistorted).

    Attributes
    ----------
    stamp : float, s, IMU clock (the middle of the exposure)
    image : (H, W, 3) uint8 RGB or (H, W) uint8 grey
    exposure : float or None, s, exposure time when the source knows it
    """

    stamp: float
    image: np.ndarray
    exposure: float | None = None
    topic: str = ""

    @property
    def time(self) -> float:
        return float(self.stamp)

    @property
    def shape(self) -> tuple[int, int]:
        return self.image.shape[:2]


Message = LidarScan | ImuSample | CameraImage


# --------------------------------------------------------------------------- calibration

_IDENTITY = ((1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0))


@dataclass(frozen=True)
class ImuCalibration:
    """The IMU's topic and noise model (continuous-time densities)."""

    topic: str = ""
    acc_noise_density: float = 2.0e-3  # m/s^2/sqrt(Hz)
    gyro_noise_density: float = 2.0e-4  # rad/s/sqrt(Hz)
    acc_random_walk: float = 3.0e-4  # m/s^3/sqrt(Hz)
    gyro_random_walk: float = 2.0e-5  # rad/s^2/sqrt(Hz)
    gravity: float = 9.81  # m/s^2


@dataclass(frozen=True, eq=False)
class LidarCalibration:
    """The LiDAR's topic, extrinsic and clock offset.

    T_imu_lidar : (4, 4) float64, maps LiDAR coordinates into the IMU frame
    time_offset : s, added to LiDAR stamps to reach IMU time
    range_noise : m, 1-sigma range noise (used to weight residuals)
    """

    topic: str = ""
    T_imu_lidar: np.ndarray = field(default_factory=lambda: np.array(_IDENTITY))
    time_offset: float = 0.0
    range_noise: float = 0.02


@dataclass(frozen=True, eq=False)
class CameraCalibration:
    """A pinhole camera with radial-tangential distortion.

    T_imu_cam : (4, 4) float64, maps camera (optical) coordinates into the IMU frame
    intrinsics : (fx, fy, cx, cy), pixels
    distortion : (k1, k2, p1, p2)
    time_offset : s, added to image stamps to reach IMU time
    """

    topic: str = ""
    T_imu_cam: np.ndarray = field(default_factory=lambda: np.array(_IDENTITY))
    width: int = 640
    height: int = 512
    intrinsics: tuple[float, float, float, float] = (500.0, 500.0, 320.0, 256.0)
    distortion: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    time_offset: float = 0.0

    @property
    def K(self) -> np.ndarray:
        """(3, 3) camera matrix."""
        fx, fy, cx, cy = self.intrinsics
        return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class RigCalibration:
    """Everything a sequence needs to put its sensors in one frame and one clock.

    ``camera`` is ``None`` for a rig without a camera.
    """

    imu: ImuCalibration = field(default_factory=ImuCalibration)
    lidar: LidarCalibration = field(default_factory=LidarCalibration)
    camera: CameraCalibration | None = None


# --------------------------------------------------------------------------- trajectories


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Stamped poses ``T_world_body`` (the IMU/body frame in a gravity-aligned world, z up).

    Attributes
    ----------
    stamps : (M,) float64, s, strictly increasing
    T : (M, 4, 4) float64
    """

    stamps: np.ndarray
    T: np.ndarray

    def __post_init__(self) -> None:
        stamps = np.ascontiguousarray(self.stamps, dtype=np.float64)
        T = np.ascontiguousarray(self.T, dtype=np.float64)
        if stamps.ndim != 1 or T.shape != (len(stamps), 4, 4):
            raise ValueError(f"a trajectory needs (M,) stamps and (M, 4, 4) poses, got {stamps.shape} and {T.shape}")
        object.__setattr__(self, "stamps", stamps)
        object.__setattr__(self, "T", T)

    def __len__(self) -> int:
        return len(self.stamps)

    @property
    def positions(self) -> np.ndarray:
        """(M, 3) metres."""
        return self.T[:, :3, 3]

    @property
    def rotations(self) -> np.ndarray:
        """(M, 3, 3)."""
        return self.T[:, :3, :3]

    def interpolate(self, t: np.ndarray) -> np.ndarray:
        """(K, 4, 4) poses at times ``t`` (clamped to the span): positions linear, rotations slerp."""
        from scipy.spatial.transform import Rotation, Slerp

        t = np.clip(np.atleast_1d(np.asarray(t, dtype=np.float64)), self.stamps[0], self.stamps[-1])
        out = np.zeros((len(t), 4, 4))
        out[:, 3, 3] = 1.0
        if len(self.stamps) == 1:
            out[:] = self.T[0]
            return out
        out[:, :3, :3] = Slerp(self.stamps, Rotation.from_matrix(self.rotations))(t).as_matrix()
        for k in range(3):
            out[:, k, 3] = np.interp(t, self.stamps, self.positions[:, k])
        return out


# --------------------------------------------------------------------------- the protocol


@runtime_checkable
class Sequence(Protocol):
    """A recorded or simulated run of the rig.

    Iterating yields :data:`Message` objects ordered by ``message.time``
    (streamed: memory does not grow with the sequence's length). Iterating
    again starts again from the beginning.
    """

    name: str
    calibration: RigCalibration
    groundtruth: Trajectory | None

    def __iter__(self) -> Iterator[Message]: ...


@dataclass(frozen=True)
class SequenceSource:
    """A registered kind of sequence.

    ``recognises(path)`` says whether a path looks like this source;
    ``open(path, calibration=..., **options)`` returns a :class:`Sequence`.
    When several sources recognise a path, the lowest ``priority`` wins (a
    simulated folder holds a bag and a scene PLY: it is a simulated folder
    first), whatever the order the sources were registered in.
    """

    name: str
    description: str
    recognises: Callable[[Path], bool]
    open: Callable[..., Sequence]
    priority: int = 50


_SOURCES: dict[str, SequenceSource] = {}

#: Modules that register the built-in sources.
_SOURCE_MODULES: tuple[str, ...] = (
    "rocksight.io.sequences.simulated",
    "rocksight.io.sequences.rosbag",
    "rocksight.io.sequences.scan_folder",
    "rocksight.io.sequences.simulator",
)


def register_source(source: SequenceSource) -> SequenceSource:
    """Add a source to the registry (a later one of the same name replaces it)."""
    _SOURCES[source.name] = source
    return source


def _load_builtin_sources() -> None:
    # Importing a source module registers it. The order is the guessing order:
    # a simulated folder holds a bag, so it is recognised before the bag.
    import importlib

    for module in _SOURCE_MODULES:
        importlib.import_module(module)


def source_names() -> list[str]:
    """Registered source names, in the order :func:`open_sequence` prefers them."""
    _load_builtin_sources()
    return [s.name for s in sorted(_SOURCES.values(), key=lambda s: s.priority)]


def open_sequence(path: str | Path, *, source: str | None = None, calibration: str | Path | RigCalibration | None = None,
                  **options: Any) -> Sequence:
    """Open a sequence by source name, or by guessing the source from ``path``.

    Parameters
    ----------
    path : a bag file or folder, a folder of scans, or a simulated sequence folder
    source : a registered name (``source_names()``); ``None`` guesses from the path
    calibration : a ``calibration.yaml`` path or a :class:`RigCalibration`; ``None``
        uses the one the sequence folder carries (an error if it has none and needs one)
    options : passed to the source (topics, ...)
    """
    _load_builtin_sources()
    path = Path(path)
    if source is not None:
        if source not in _SOURCES:
            raise InputError(f"unknown sequence source {source!r}: choose one of {', '.join(_SOURCES)}")
        chosen = _SOURCES[source]
    else:
        matches = [s for s in _SOURCES.values() if s.recognises(path)]
        if not matches and not path.exists():  # a source may name things that are not files (sim:PRESET)
            raise InputError("no such file or folder", path)
        if not matches:
            raise InputError("not a recognised sequence (a ROS 1 .bag, a ROS 2 bag folder, a folder of PLY/PCD "
                             "scans, or a folder written by 'rocksight simulate sequence')", path)
        chosen = min(matches, key=lambda s: s.priority)
    return chosen.open(path, calibration=calibration, **options)
