"""LiDAR-visual-inertial odometry: the LIO core plus the camera's photometric update (paper §2.1, DESIGN §6.1).

``LVIOdometry.register_frame(scan, imus, image)`` runs the LIO step (IMU
propagation, deskew, point-to-plane ESIKF update) and then, with an image, the
photometric ESIKF update of pose and inverse exposure on the visual map, which it
then maintains (references renewed, dead points dropped, new points from this
scan's plane points); the scan goes into the voxel map last, at the pose both
updates gave (FAST-LIVO2's order; the LIO core's own insert is deferred to then). The image need not be synchronous with the scan: its
camera pose is the scan-end state moved by the IMU's motion between the two (the
propagation track), so the update acts on the scan-end state with an effective
extrinsic ``T_end_cam``.

Every image's camera pose and inverse exposure are recorded (``camera_track``),
so :func:`colour_views` can stream a sequence's images a second time as
:class:`~rocksight.mapping.colouring.ColourView` objects for
:func:`~rocksight.mapping.colouring.colour_map`.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from rocksight.io.sequences.base import (
    CameraImage,
    ImuSample,
    LidarScan,
    RigCalibration,
    Sequence,
)
from rocksight.mapping.camera_model import PinholeRadTan
from rocksight.mapping.colouring import ColourView
from rocksight.mapping.odometry import FrameResult, LIOdometry, _StageClock
from rocksight.mapping.photometric import (
    ImagePyramid,
    PhotometricUpdate,
    linearise_image,
)
from rocksight.mapping.state import EXPO
from rocksight.mapping.visual_map import VisualMap

__all__ = ["CameraTrack", "LVIOFrameResult", "LVIOdometry", "colour_views", "run_lvio"]


@dataclass(frozen=True, eq=False)
class LVIOFrameResult(FrameResult):
    """A :class:`FrameResult` with the camera's part.

    inv_exposure : the estimated inverse exposure tau (relative to the first image's)
    n_visual : visual map points tried in this image; n_inliers : those kept
    photometric_iterations : Gauss-Newton iterations of the photometric update (0: no update)
    """

    inv_exposure: float = 1.0
    n_visual: int = 0
    n_inliers: int = 0
    photometric_iterations: int = 0


@dataclass
class CameraTrack:
    """Per image: stamp (s), T_world_cam (4, 4) and inverse exposure, as estimated."""

    stamps: list
    T_world_cam: list
    inv_exposure: list

    def lookup(self, stamp: float, tolerance: float = 1e-6) -> tuple[np.ndarray, float] | None:
        i = int(np.searchsorted(self.stamps, stamp))
        for j in (i - 1, i):
            if 0 <= j < len(self.stamps) and abs(self.stamps[j] - stamp) <= tolerance:
                return self.T_world_cam[j], self.inv_exposure[j]
        return None


class LVIOdometry(LIOdometry):
    """:class:`LIOdometry` with the camera (see the module docstring).

    Parameters (beyond LIOdometry's)
    ----------
    photometric : the photometric ESIKF update
    visual_map : the visual map
    gamma : camera response, linear = (I / 255)^gamma
    exposure_walk : relative standard deviation of the inverse exposure's change from image to image
    min_visual_points : fewer visible visual points: no photometric update for this image
    """

    def __init__(self, calibration: RigCalibration, *, photometric: PhotometricUpdate, visual_map: VisualMap,
                 gamma: float = 2.2, exposure_walk: float = 0.1, min_visual_points: int = 20, **lio):
        super().__init__(calibration, **lio)
        if calibration.camera is None:
            raise ValueError("LVIOdometry needs a camera in the calibration")
        self.camera = PinholeRadTan.from_calibration(calibration.camera)
        self.T_imu_cam = np.asarray(calibration.camera.T_imu_cam, dtype=np.float64)
        self.photometric = photometric
        self.visual_map = visual_map
        self.gamma = float(gamma)
        self.exposure_walk = float(exposure_walk)
        self.min_visual_points = int(min_visual_points)
        self.max_candidates = 3000
        self.camera_track = CameraTrack([], [], [])
        self._track = None
        self._inserted = np.zeros((0, 3))
        self._defer, self._pending = False, None
        self.colourer = None   # e.g. a colouring.KeyframeColourer: receives every image with its pose and tau

    @classmethod
    def from_config(cls, config, calibration: RigCalibration) -> LVIOdometry:
        """Built from a :class:`rocksight.config.MappingConfig` and the rig's calibration."""
        lio = LIOdometry.from_config(config, calibration)
        c = config
        return cls(calibration,
                   photometric=PhotometricUpdate(levels=c.photometric_levels, iterations=c.photometric_iterations,
                                                 pixel_sigma=c.pixel_sigma, huber=c.photometric_huber,
                                                 outlier_factor=c.patch_outlier_factor,
                                                 min_points=c.min_visual_points),
                   visual_map=VisualMap(levels=c.photometric_levels, grid=c.visual_grid,
                                        min_gradient=c.visual_min_gradient, max_points=c.visual_max_points,
                                        max_view_angle=np.radians(c.visual_max_view_angle)),
                   gamma=c.camera_gamma, exposure_walk=c.exposure_walk, min_visual_points=c.min_visual_points,
                   voxel_map=lio.map, propagator=lio.propagator, update=lio.update, downsample=lio.downsample,
                   map_downsample=lio.map_downsample, min_range=lio.min_range, max_range=lio.max_range,
                   bearing_noise=lio.bearing_noise, gate_sigmas=lio.gate_sigmas, map_radius=lio.map_radius,
                   init_duration=lio.init_duration, min_matches=lio.min_matches, init_sigmas=lio.init_sigmas)

    # ------------------------------------------------------------------ the method

    def register_frame(self, scan: LidarScan, imus: Iterable[ImuSample],
                       image: CameraImage | None = None) -> LVIOFrameResult:
        """Register one sweep (and the image taken during it, if any)."""
        self._defer = image is not None and self.state is not None           # the map waits for the camera
        try:
            lio = super().register_frame(scan, imus)                          # IMU + LiDAR update
        finally:
            self._defer = False
        base = {k: getattr(lio, k) for k in FrameResult.__dataclass_fields__}
        if image is None or lio.status not in ("tracking", "imu-only") or self._track is None:
            self._insert_deferred()
            return LVIOFrameResult(**base, inv_exposure=self.state.inv_exposure if self.state else 1.0)
        clock = _StageClock()
        pyramid = ImagePyramid(linearise_image(image.image, self.gamma), self.camera,
                               self.visual_map.levels)                         # linear grey pyramid
        T_end_cam = self._camera_in_end_frame(image.stamp)                    # the image's camera, scan-end body
        self.P[EXPO, EXPO] += (self.exposure_walk * self.state.inv_exposure) ** 2   # exposure random walk
        T_wc = self.state.T_world_body @ T_end_cam
        index = self.visual_map.visible(self.camera, T_wc)                    # visual points in view
        n_in, iters = 0, 0
        if len(index) >= self.min_visual_points:
            result = self.photometric.update(self.state, self.P, self.visual_map.residuals(pyramid, T_end_cam, index))
            if result.iterations:                                             # ESIKF photometric update
                self.state, self.P = result.state, result.P
            iters, n_in = result.iterations, len(result.inliers)
            inlier = np.zeros(len(index), bool)
            inlier[result.inliers] = True
            clock.lap("photometric")
            T_wc = self.state.T_world_body @ T_end_cam
            self.visual_map.observe(pyramid, T_wc, self.state.inv_exposure, index, inlier)   # renew, prune
        else:
            clock.lap("photometric")
        self._insert_deferred()                                               # map update at the final pose
        clock.lap("map")
        if iters or not len(index):                                           # tau known (or the first image)
            points, normals = self._plane_points()
            self.visual_map.add(pyramid, T_wc, self.state.inv_exposure, points, normals)   # new visual points
        clock.lap("visual_map")
        if self.colourer is not None:                                         # keyframes for the map's colours
            self.colourer.add_frame(image, T_world_cam=T_wc, inv_exposure=float(self.state.inv_exposure))
        self.camera_track.stamps.append(float(image.stamp))
        self.camera_track.T_world_cam.append(T_wc)
        self.camera_track.inv_exposure.append(float(self.state.inv_exposure))
        base["T_world_body"] = self.state.T_world_body
        base["timings"] = {**lio.timings, **clock.laps, "map": lio.timings.get("map", 0.0) + clock.laps["map"]}
        return LVIOFrameResult(**base, inv_exposure=float(self.state.inv_exposure), n_visual=len(index),
                               n_inliers=n_in, photometric_iterations=iters)

    # ------------------------------------------------------------------ steps and hooks

    @property
    def last_scan_world(self) -> np.ndarray:
        """(N, 3) the last scan's map-resolution points in the world at the final (camera-updated) state."""
        R_il, t_il = self.T_imu_lidar[:3, :3], self.T_imu_lidar[:3, 3]
        return (self._inserted @ R_il.T + t_il) @ self.state.R.T + self.state.p

    def _deskew(self, scan, track):
        self._track = track                                                   # kept: the image's pose
        return super()._deskew(scan, track)

    def _insert(self, xyz_lidar):
        self._inserted = xyz_lidar                                            # kept: visual map candidates
        if self._defer:
            self._pending = xyz_lidar                                         # inserted after the camera update
            return
        super()._insert(xyz_lidar)

    def _insert_deferred(self) -> None:
        if self._pending is not None:
            pending, self._pending = self._pending, None
            super()._insert(pending)

    def _camera_in_end_frame(self, stamp: float) -> np.ndarray:
        """(4, 4) the camera at ``stamp`` in the body frame at the scan's end, by the IMU's relative motion."""
        R, p = self._track.poses_at(np.array([stamp, self.state.stamp]))
        T_rel = np.eye(4)
        T_rel[:3, :3] = R[1].T @ R[0]
        T_rel[:3, 3] = R[1].T @ (p[0] - p[1])
        return T_rel @ self.T_imu_cam

    def _plane_points(self) -> tuple[np.ndarray, np.ndarray]:
        """This scan's points that lie on a map plane, with its normal (world)."""
        world = self.last_scan_world
        if len(world) > self.max_candidates:                                  # ~1 per grid cell is taken
            world = world[:: int(np.ceil(len(world) / self.max_candidates))]
        m = self.map.match(world)
        n = m.normal
        near = np.abs(np.einsum("ki,ki->k", world[m.index] - m.centre, n)) < 0.03
        return world[m.index[near]], n[near]


def run_lvio(sequence: Sequence, odometry: LVIOdometry, on_frame=None) -> list[LVIOFrameResult]:
    """Run the LVIO over a sequence: each scan with the IMU since the last and the newest image up to its end."""
    pending: list[ImuSample] = []
    image: CameraImage | None = None
    results = []
    for message in sequence:
        if isinstance(message, ImuSample):
            pending.append(message)
        elif isinstance(message, CameraImage):
            image = message
        elif isinstance(message, LidarScan):
            result = odometry.register_frame(message, pending, image)
            pending, image = [], None
            results.append(result)
            if on_frame is not None:
                on_frame(result)
    return results


def colour_views(sequence: Sequence, track: CameraTrack, *, exposure: bool = True, every: int = 1,
                 ) -> Iterator[ColourView]:
    """The sequence's images again, with their estimated camera poses and (``exposure``) inverse exposures,
    every ``every``-th of those the odometry registered."""
    k = 0
    for message in sequence:
        if isinstance(message, CameraImage):
            found = track.lookup(message.stamp)
            if found is None:
                continue
            k += 1
            if (k - 1) % every:
                continue
            T_wc, tau = found
            yield ColourView(message.image, T_wc, tau if exposure else 1.0)
