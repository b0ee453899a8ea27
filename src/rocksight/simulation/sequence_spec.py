"""SequenceSpec: every knob of a simulated field traverse, and the named presets.

A traverse is a quadruped walking a closed loop through a field scene
(:func:`~rocksight.simulation.scenes.build_scene`), carrying a LiDAR, a
camera and an IMU (the body frame). The spec states the rig (extrinsics,
clock offsets, intrinsics, noise) exactly as ``calibration.yaml`` will.

Presets
-------
short
    ~5 s (2 s standing, then walking off), small scene: for tests.
traverse
    60 s loop through an S1-like rock field with pauses in front of rocks:
    for benchmarks and the mapper.
flat
    20 s over open, nearly flat ground with few rocks and no trees: a
    degenerate case (little structure along the direction of travel).

LiDAR patterns: ``avia`` (Livox-Avia-like non-repetitive rosette, 70.4° x
77.2°, 10 Hz, 240k points/s), ``spinning16`` (16 beams, ±15°),
``spinning32`` (32 beams, -25°..+15°), both 360° at 10 Hz.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from rocksight.simulation.spec import SceneSpec, preset_spec

__all__ = ["LIDAR_PATTERNS", "SEQUENCE_PRESETS", "SequenceSpec", "Mount", "sequence_preset"]

LIDAR_PATTERNS = ("avia", "spinning16", "spinning32")

# camera optical axes (x right, y down, z forward) in a body frame (x forward, y left, z up)
R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rz(yaw) Ry(pitch) Rx(roll), radians."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


@dataclass(frozen=True)
class Mount:
    """A sensor's pose on the body: translation (m, IMU frame) and roll/pitch/yaw (deg).

    Positive pitch tips the sensor's forward axis down. For a camera the
    angles rotate the optical frame after it is aligned with the body
    (optical z forward, x right, y down).
    """

    xyz: tuple[float, float, float]
    rpy_deg: tuple[float, float, float]

    def transform(self, optical: bool = False) -> np.ndarray:
        """(4, 4) ``T_imu_sensor``."""
        T = np.eye(4)
        R = _rpy(*np.deg2rad(self.rpy_deg))
        T[:3, :3] = R @ R_BODY_OPTICAL if optical else R
        T[:3, 3] = self.xyz
        return T


@dataclass(frozen=True)
class SequenceSpec:
    """Parameters of a simulated traverse (units in the field comments)."""

    name: str = "custom"
    duration: float = 60.0  # s
    start_time: float = 1.0  # s, IMU clock at the first sample (header stamps stay >= 0 after the time offsets)
    scene: SceneSpec = dataclasses.field(default_factory=lambda: preset_spec("S1"))  # extent adapted to the path
    scene_margin: float = 3.0  # m, terrain beyond the loop on every side
    # --- path and gait -----------------------------------------------------------
    still: float = 2.0  # s, standing still at the start (IMU initialisation)
    speed: float = 0.6  # m/s, nominal walking speed (the loop's shape varies it by ~±20 %)
    loop_radius: tuple[float, float] = (2.5, 6.0)  # m, clipped range; the loop is sized to the walk
    loop_wobble: float = 0.12  # relative amplitude of the loop's harmonics (turns)
    n_pauses: int = 3  # stops in front of rocks
    pause_duration: float = 3.0  # s
    ramp: float = 1.0  # s, to speed up from rest or stop
    body_height: float = 0.45  # m, IMU above the (smoothed) terrain
    terrain_smoothing: float = 1.2  # m, shortest terrain wavelength the body follows
    gait_frequency: float = 2.0  # Hz, trot: bounce and pitch at this rate, roll at half
    bounce: float = 0.02  # m, vertical amplitude while walking
    roll_sway_deg: float = 1.5  # deg amplitude
    pitch_sway_deg: float = 0.8  # deg amplitude
    vibration_frequency: tuple[float, float] = (27.0, 34.0)  # Hz, two motor/foot-impact tones
    vibration: float = 1.5e-4  # m, amplitude per tone
    vibration_deg: float = 0.03  # deg, amplitude per tone
    # --- LiDAR ---------------------------------------------------------------------
    lidar: str = "avia"  # one of LIDAR_PATTERNS
    lidar_rate: float = 10.0  # Hz, sweeps per second
    lidar_points_per_second: float = 240_000.0  # rays per second (avia); spinning: beams x 1800 per rev
    lidar_mount: Mount | None = None  # None: the pattern's default mount (avia pitched down, spinning level)
    lidar_time_offset: float = 0.0035  # s, added to LiDAR stamps to reach IMU time
    range_noise: float = 0.02  # m, 1-sigma
    min_range: float = 0.5  # m
    max_range: float = 40.0  # m
    dropout_reflectance: float = 0.08  # albedo x cos(incidence) x (10 m / r)^2 returning 50 % (dark/grazing drop)
    # --- IMU -------------------------------------------------------------------------
    imu_rate: float = 200.0  # Hz
    acc_noise_density: float = 2.0e-3  # m/s^2/sqrt(Hz)
    gyro_noise_density: float = 2.0e-4  # rad/s/sqrt(Hz)
    acc_random_walk: float = 3.0e-4  # m/s^3/sqrt(Hz)
    gyro_random_walk: float = 2.0e-5  # rad/s^2/sqrt(Hz)
    acc_bias: float = 0.03  # m/s^2, std of the initial bias per axis
    gyro_bias: float = 2.0e-3  # rad/s, std of the initial bias per axis
    gravity: float = 9.81  # m/s^2
    imu_noise: bool = True  # False: exact readings (tests)
    # --- camera ------------------------------------------------------------------------
    camera_rate: float = 10.0  # Hz
    width: int = 512
    height: int = 384
    intrinsics: tuple[float, float, float, float] = (360.0, 360.0, 255.5, 191.5)  # fx fy cx cy, px
    distortion: tuple[float, float, float, float] = (-0.06, 0.012, 2.0e-4, -1.5e-4)  # k1 k2 p1 p2
    camera_mount: Mount = Mount((0.14, -0.03, 0.06), (0.4, 22.0, -0.6))
    camera_time_offset: float = -0.006  # s, added to image stamps to reach IMU time
    exposure_target: float = 0.18  # linear mean brightness the auto exposure chases
    exposure_gain: float = 0.5  # fraction of the log error corrected per frame
    exposure_range: tuple[float, float] = (2.0e-4, 0.03)  # s, shortest / longest exposure
    sensitivity: float = 180.0  # 1/s, linear signal = radiance x exposure x sensitivity
    cloud_shadow: float = 0.5  # max fraction of sunlight a passing cloud takes away
    cloud_period: float = 12.0  # s, typical time a cloud takes to pass
    sensor_noise: float = 1.0  # scale of read + shot noise (0: none)
    motion_blur: bool = False  # sample the pose across the exposure time
    sky_rays: int = 6  # rays per vertex for the baked sky visibility

    def __post_init__(self) -> None:
        if isinstance(self.scene, dict):
            object.__setattr__(self, "scene", SceneSpec.from_dict(self.scene))
        for name in ("lidar_mount", "camera_mount"):
            value = getattr(self, name)
            if isinstance(value, dict):
                object.__setattr__(self, name, Mount(tuple(value["xyz"]), tuple(value["rpy_deg"])))
            elif isinstance(value, Mount):
                object.__setattr__(self, name, Mount(tuple(map(float, value.xyz)), tuple(map(float, value.rpy_deg))))
        for name in ("loop_radius", "vibration_frequency", "intrinsics", "distortion", "exposure_range"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        self._check()

    def _check(self) -> None:
        if self.lidar not in LIDAR_PATTERNS:
            raise ValueError(f"lidar must be one of {LIDAR_PATTERNS}, got {self.lidar!r}")
        if self.start_time < 0.1:
            raise ValueError("start_time must be >= 0.1 s (stamps minus time offsets must stay positive)")
        if not self.duration > 0 or not 0 <= self.still < self.duration:
            raise ValueError("need duration > 0 and 0 <= still < duration")
        if not 0.05 <= self.speed <= 2.0:
            raise ValueError(f"speed must be in [0.05, 2] m/s, got {self.speed}")
        if self.ramp <= 0 or self.pause_duration < 0 or self.n_pauses < 0:
            raise ValueError("ramp must be > 0, pause_duration and n_pauses >= 0")
        lo, hi = self.loop_radius
        if not 0 < lo <= hi:
            raise ValueError("loop_radius must be (lo, hi) with 0 < lo <= hi")
        if not 0 <= self.loop_wobble <= 0.25:
            raise ValueError("loop_wobble must be in [0, 0.25] (a larger one can make the loop cross itself)")
        for name in ("lidar_rate", "lidar_points_per_second", "imu_rate", "camera_rate", "gait_frequency",
                     "body_height", "terrain_smoothing", "sensitivity"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive")
        if self.width < 8 or self.height < 8:
            raise ValueError("the image must be at least 8 x 8 pixels")
        if not 0 < self.min_range < self.max_range:
            raise ValueError("need 0 < min_range < max_range")
        if not 0 <= self.range_noise <= 0.2:
            raise ValueError("range_noise must be in [0, 0.2] m")
        if not 0 < self.exposure_range[0] < self.exposure_range[1]:
            raise ValueError("exposure_range must be (shortest, longest) > 0")
        if not 0 <= self.cloud_shadow < 1:
            raise ValueError("cloud_shadow must be in [0, 1)")
        if self.sky_rays < 0:
            raise ValueError("sky_rays must be >= 0")

    # --- derived ---------------------------------------------------------------------

    @property
    def mount_lidar(self) -> Mount:
        """The LiDAR mount in use (the pattern's default unless given)."""
        if self.lidar_mount is not None:
            return self.lidar_mount
        if self.lidar == "avia":  # on the front, looking forward-down like the camera
            return Mount((0.18, 0.02, 0.08), (-0.5, 20.0, 0.8))
        return Mount((0.02, 0.0, 0.16), (0.3, -0.4, 0.0))  # spinning: on top, level

    @property
    def T_imu_lidar(self) -> np.ndarray:
        return self.mount_lidar.transform()

    @property
    def T_imu_cam(self) -> np.ndarray:
        return self.camera_mount.transform(optical=True)

    def replace(self, **changes: Any) -> SequenceSpec:
        """A copy with some knobs changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (nested scene spec, mounts as dicts)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, SceneSpec):
                value = value.to_dict()
            elif isinstance(value, Mount):
                value = {"xyz": list(value.xyz), "rpy_deg": list(value.rpy_deg)}
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SequenceSpec:
        """Inverse of :meth:`to_dict`; unknown keys raise ValueError."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown SequenceSpec keys: {unknown}")
        return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()})


# --------------------------------------------------------------------------- presets

_S1 = preset_spec("S1")

_PRESETS: dict[str, SequenceSpec] = {
    "short": SequenceSpec(
        name="short", duration=5.0, n_pauses=0, loop_radius=(2.5, 2.5), ramp=0.8,
        scene=_S1.replace(name="short", n_trees=(1, 1), trees_inside=1.0, n_gravel_piles=(1, 1),
                          n_hard_soil=(1, 1), n_shrubs=(1, 2)),
        scene_margin=2.5, sky_rays=4,
    ),
    "traverse": SequenceSpec(name="traverse", duration=60.0,
                             scene=_S1.replace(name="traverse", n_trees=(1, 2), trees_inside=0.6)),
    "flat": SequenceSpec(
        name="flat", duration=20.0, n_pauses=1,
        scene=_S1.replace(name="flat", terrain_relief=(0.005, 0.015), terrain_slope=(0.0, 0.005),
                          rock_cover=(0.0, 0.01), n_rocks=(1, 3), n_outcrops=(0, 0), n_trees=(0, 0),
                          n_shrubs=(0, 1), n_gravel_piles=(0, 0), n_hard_soil=(0, 1), grass_density=(0.2, 0.6),
                          meadow_cover=(0.0, 0.0), scattered_gravel=(0.0, 0.5)),
    ),
}

SEQUENCE_PRESETS: list[str] = list(_PRESETS)


def sequence_preset(name: str, *, lidar: str | None = None) -> SequenceSpec:
    """The SequenceSpec of a named preset, optionally with another LiDAR pattern."""
    try:
        spec = _PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown sequence preset {name!r}; known: {', '.join(SEQUENCE_PRESETS)}") from None
    if lidar is not None:
        spec = spec.replace(lidar=lidar)
    return spec
