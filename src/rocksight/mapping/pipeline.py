"""The mapping pipeline: a sequence in, the map (2.6) and the trajectory out (``rocksight map``).

:class:`MappingPipeline` owns what is around the odometry (STYLE item 2): it
iterates the sequence, feeds each scan to the mode's odometry, watches the
track (:class:`~rocksight.mapping.odometry.TrackMonitor`), accumulates the
output map, times every stage, reports progress, and writes the map, the TUM
trajectory and the summary, each atomically and only when the run succeeded.

The output map is :class:`OutputMap`: a voxel grid (``output_voxel``, ~1.5 cm)
of averaged world points, with a normal from the voxel map's plane at the
point (a PCA normal of the map's own neighbours where the voxel map holds no
plane), oriented towards the sensor positions that saw it, and a colour slot
filled by a colourer when a camera is used. Memory is bounded by a map radius
(``output_radius``): voxels farther from the robot are dropped.

Colour: in the LiDAR+IMU+camera mode (``lvio``) the LVIO odometry hands each
image with its estimated camera pose and exposure to a
:class:`~rocksight.mapping.colouring.VoxelColourer`, and the pipeline every
registered scan's world points (``add_points``), so the output map's voxels are
coloured while the run goes (the ``colour`` stage) and the end of the run only
looks them up; the other modes have no camera and the map no colour (the summary
says so). A colourer is any object with ``add_frame(...)``, optionally
``add_points(points_world, normals)``, and ``colours(points, normals) -> (N, 3)
uint8 | None`` (:class:`NullColourer` is the no-camera one; a
:class:`~rocksight.mapping.colouring.KeyframeColourer` colours the whole map at
the end instead).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from rocksight.errors import InputError
from rocksight.io.sequences.base import CameraImage, ImuSample, LidarScan, Sequence, Trajectory
from rocksight.mapping.odometry import FrameResult, LIOdometry, LOdometry, TrackLost, TrackMonitor, UNCONSTRAINED

__all__ = ["MappingPipeline", "MappingProgress", "OutputMap", "NullColourer", "MODES", "resolve_mode"]

MODES = ("auto", "lio", "lo", "lvio")

#: scans without any IMU sample after which the LiDAR+IMU mode gives up (the IMU topic is empty)
_IMU_WAIT_SCANS = 20


def resolve_mode(mode: str, sequence: Sequence) -> str:
    """The mode a run uses: ``auto`` is LiDAR+IMU+camera when the sequence has an IMU and a calibrated
    camera, LiDAR+IMU when it has an IMU, LiDAR only otherwise."""
    if mode not in MODES:
        raise InputError(f"unknown mode {mode!r}: choose one of {', '.join(MODES)}")
    has_imu = bool(getattr(sequence, "has_imu", True))
    calibrated = sequence.calibration.camera is not None      # a source that does not say has a camera if calibrated
    has_camera = bool(getattr(sequence, "has_camera", calibrated)) and calibrated
    if mode == "auto":
        return ("lvio" if has_camera else "lio") if has_imu else "lo"
    if mode == "lvio" and not (has_imu and has_camera):
        raise InputError("mode lvio needs an IMU and a camera with its calibration (intrinsics, T_imu_cam); "
                         f"the sequence has {'an' if has_imu else 'no'} IMU and {'a' if has_camera else 'no'} camera",
                         getattr(sequence, "path", None))
    if mode == "lio" and not has_imu:
        raise InputError("mode lio needs an IMU but the sequence has none: use --mode lo (LiDAR only)",
                         getattr(sequence, "path", None))
    return mode


class NullColourer:
    """The colourer of a run without a camera: images are ignored and the map has no colour."""

    available = False

    def add_frame(self, image: CameraImage, T_world_body: np.ndarray) -> None:
        pass

    def colours(self, points: np.ndarray, normals: np.ndarray) -> np.ndarray | None:
        return None


class OutputMap:
    """The output map (2.6) as a bounded voxel grid of averaged world points.

    Parameters
    ----------
    voxel : m, edge of the grid: each occupied voxel gives one point, the mean of its returns
    radius : m, voxels farther than this from the robot are dropped (bounded memory)
    normal_radius : m, neighbourhood of the PCA normal of points whose voxel map voxel holds no plane
    tail_ratio : a voxel holding fewer returns than this fraction of the count a return typically
        finds in its neighbourhood (within ``tail_cell``) is left out of the map (0: keep every
        voxel); see below
    tail_cell : m, cell edge of that neighbourhood (3 x 3 x 3 cells around the voxel's), default 3 voxels

    Range noise larger than the voxel spreads the returns of one surface over a slab of voxels
    several voxels thick (2 cm noise in 1.5 cm voxels: 5-8 cm of ground, a third of the voxels
    holding one return, median 1.1 cm from the surface, and flat patches of the slab's top
    segmented as rock). Along the normal the returns per voxel follow the noise's bell: the
    voxels on the surface hold many, the tails few. The count a return typically finds around
    it is the count-weighted mean count of the neighbourhood, sum(c^2) / sum(c); a voxel below
    ``tail_ratio`` of it is a tail and is left out, so the map keeps the slab's core (on the
    short preset: median 0.73 cm, 90 % within 1.6 cm). The test is relative, so a surface seen
    rarely (far, at the edge of a scan) keeps most voxels. What it costs: on a surface with few
    returns per voxel the Poisson-low voxels go too (mean 8: about 10 % of them, spread out, so
    the density drops without holes; mean 2: the one-return voxels); what would fool it is a
    neighbourhood whose observation count changes several-fold within ``tail_cell`` across the
    surface (the edge of a much more observed patch), whose thinly observed side loses voxels.

    Per voxel it keeps the sum of the points, their count, the sum of the unit view
    directions (point -> sensor) and the sum of the voxel map's plane normals, each
    oriented towards its sensor. The voxels live in sorted tables of geometrically growing
    sizes (a log-structured merge: a new scan's voxels are a new small table, merged with the
    previous one while it is at least half its size), so an insert costs a binary search per
    table (O(log M) tables) and each voxel is re-sorted O(log M) times over a run.
    """

    def __init__(self, *, voxel: float = 0.015, radius: float = 60.0, normal_radius: float = 0.06,
                 tail_ratio: float = 0.5, tail_cell: float | None = None):
        if voxel <= 0:
            raise ValueError("voxel must be positive")
        if not 0 <= tail_ratio < 1:
            raise ValueError("tail_ratio must be in [0, 1)")
        self.voxel = float(voxel)
        self.radius = float(radius)
        self.normal_radius = float(normal_radius)
        self.tail_ratio = float(tail_ratio)
        self.tail_cell = 3.0 * self.voxel if tail_cell is None else float(tail_cell)
        self._levels: list[tuple[np.ndarray, np.ndarray]] = []   # sorted tables, largest first
        # remove_far's cheap schedule: no voxel mean is farther than _reach from _anchor (a bound kept by
        # insert), so a pass whose centre is within radius - _reach of the anchor would drop nothing
        self._anchor: np.ndarray | None = None
        self._reach = 0.0

    @classmethod
    def from_config(cls, config) -> OutputMap:
        """Built from a :class:`rocksight.config.MappingConfig` (its ``output_*`` parameters)."""
        return cls(voxel=config.output_voxel, radius=config.output_radius, normal_radius=config.output_normal_radius,
                   tail_ratio=config.output_tail_ratio, tail_cell=config.output_tail_cell * config.output_voxel)

    # a table is (keys (M,) int64 sorted, values (M, 10) float64): one array per table, so a lookup adds and a
    # merge gathers all of a voxel's sums at once; counts are float64 (exact below 2^53)
    _SUM, _COUNT, _VIEW, _NORMAL = slice(0, 3), 3, slice(4, 7), slice(7, 10)

    @staticmethod
    def _empty() -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(0, np.int64), np.zeros((0, 10))

    def __len__(self) -> int:
        return sum(len(keys) for keys, _ in self._levels)

    @property
    def nbytes(self) -> int:
        return sum(keys.nbytes + values.nbytes for keys, values in self._levels)

    def insert(self, points_world: np.ndarray, sensor_world: np.ndarray,
               plane_normals: np.ndarray | None = None) -> dict[str, np.ndarray] | None:
        """Add world points (N, 3) seen from ``sensor_world`` (3,), with their voxel-map normals (N, 3) or zeros;
        returns this scan's voxels (sorted ``key``, and per voxel the points' ``count``, ``sum``, ``view`` and
        sensor-facing ``normal`` sums; None for no points)."""
        from rocksight.mapping.voxel_map import voxel_keys

        points_world = np.asarray(points_world, dtype=np.float64)
        if len(points_world) == 0:
            return None
        n = len(points_world)
        keys = voxel_keys(points_world, self.voxel)
        order = np.argsort(keys, kind="stable")                         # group this scan's points by voxel
        keys = keys[order]
        sensor_world = np.asarray(sensor_world, dtype=np.float64)
        per_point = np.empty((n, 10))                                   # sum, count, view, normal columns
        per_point[:, self._SUM] = points_world
        per_point[:, self._COUNT] = 1.0
        view = per_point[:, self._VIEW]
        np.subtract(sensor_world, points_world, out=view)
        dist = np.sqrt(np.einsum("ij,ij->i", view, view))              # |sensor - point|
        if self._anchor is None:
            self._anchor = sensor_world.copy()
        self._reach = max(self._reach, float(np.linalg.norm(sensor_world - self._anchor)) + float(dist.max()))
        view /= np.maximum(dist, 1e-9)[:, None]
        if plane_normals is None:
            per_point[:, self._NORMAL] = 0.0
        else:                                                           # oriented towards the sensor that saw it
            plane_normals = np.asarray(plane_normals, dtype=np.float64)
            sign = np.where(np.einsum("ij,ij->i", plane_normals, view) < 0, -1.0, 1.0)
            np.multiply(plane_normals, sign[:, None], out=per_point[:, self._NORMAL])
        per_point = np.take(per_point, order, axis=0)                   # np.take: faster than a fancy index
        starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
        batch = (keys[starts], np.add.reduceat(per_point, starts, axis=0))
        k, v = batch[0], batch[1].copy()                               # the map's tables are added into in place
        scan_voxels = {"key": k, "sum": v[:, self._SUM], "count": v[:, self._COUNT].astype(np.int64),
                       "view": v[:, self._VIEW], "normal": v[:, self._NORMAL]}
        for table in self._levels:                                      # voxels already in the map
            batch = self._accumulate(table, batch)
        self._levels.append(batch)                                      # new voxels: a new small table
        while len(self._levels) > 1 and 2 * len(self._levels[-1][0]) >= len(self._levels[-2][0]):
            last = self._levels.pop()
            self._levels[-1] = self._merge(self._levels[-1], last)
        return scan_voxels

    @staticmethod
    def _accumulate(table: tuple, batch: tuple) -> tuple:
        """Add the batch's voxels found in ``table`` into it; returns the batch's other voxels."""
        (t_keys, t_values), (b_keys, b_values) = table, batch
        if len(t_keys) == 0 or len(b_keys) == 0:
            return batch
        i = np.minimum(np.searchsorted(t_keys, b_keys), len(t_keys) - 1)
        found = t_keys[i] == b_keys
        hit = np.flatnonzero(found)
        rows = i[hit]                                                   # unique: batch keys are unique
        t_values[rows] = np.take(t_values, rows, axis=0) + np.take(b_values, hit, axis=0)
        if not found.any():
            return batch
        rest = np.flatnonzero(~found)
        return b_keys[rest], np.take(b_values, rest, axis=0)

    @staticmethod
    def _merge(a: tuple, b: tuple) -> tuple:
        if len(b[0]) == 0:
            return a
        if len(a[0]) == 0:
            return b
        keys = np.concatenate([a[0], b[0]])
        order = np.argsort(keys, kind="stable")
        return keys[order], np.take(np.concatenate([a[1], b[1]]), order, axis=0)

    def remove_far(self, centre: np.ndarray, radius: float | None = None) -> int:
        """Drop voxels farther than ``radius`` (default: the map's) from ``centre`` (3,); returns how many.

        A pass over the map runs only when a voxel can be beyond the radius: every voxel's mean is within
        a bound (``_reach``, kept by :meth:`insert` from its sensor positions and ranges) of the last
        pass's centre."""
        radius = self.radius if radius is None else float(radius)
        centre = np.asarray(centre, dtype=np.float64)
        if self._anchor is None:
            return 0                                                          # empty
        if self._reach + float(np.linalg.norm(centre - self._anchor)) < radius * (1.0 - 1e-9):
            return 0                                                          # every voxel is within reach
        dropped, reach = 0, 0.0
        for j, (keys, values) in enumerate(self._levels):
            if len(keys) == 0:
                continue
            d = values[:, self._SUM] / values[:, self._COUNT, None] - centre
            dist = np.sqrt(np.einsum("ij,ij->i", d, d))                        # |mean - centre|
            keep = dist <= radius
            dropped += int(np.count_nonzero(~keep))
            if not keep.all():
                self._levels[j] = (keys[keep], np.compress(keep, values, axis=0))
            if keep.any():
                reach = max(reach, float(dist[keep].max()))
        self._anchor, self._reach = centre.copy(), reach
        return dropped

    def points(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The map: points (M, 3) m, unit normals (M, 3), and whether each normal came from a plane (M,) bool."""
        if len(self) == 0:
            return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, bool)
        keys = np.concatenate([k for k, _ in self._levels])       # a voxel is in one table: one sort of all
        values = np.take(np.concatenate([v for _, v in self._levels]), np.argsort(keys, kind="stable"), axis=0)
        count = values[:, self._COUNT]
        xyz = values[:, self._SUM] / count[:, None]
        if self.tail_ratio > 0:                             # the range noise's tails off the surface
            keep = count >= self.tail_ratio * typical_counts(xyz, count, self.tail_cell)
            values, count, xyz = np.compress(keep, values, axis=0), count[keep], np.compress(keep, xyz, axis=0)
        normal_sum = values[:, self._NORMAL]
        normal_len = np.linalg.norm(normal_sum, axis=1)
        from_plane = normal_len > 0.5 * count               # most of its returns fell in a plane voxel
        normals = np.zeros_like(xyz)
        normals[from_plane] = normal_sum[from_plane] / normal_len[from_plane, None]
        rest = np.flatnonzero(~from_plane)
        if len(rest):
            pca = neighbourhood_normals(xyz, rest, self.normal_radius)
            flip = np.einsum("ij,ij->i", pca, values[rest, self._VIEW]) < 0       # towards the sensors that saw it
            pca[flip] *= -1.0
            normals[rest] = pca
        return xyz, normals, from_plane


def block_sums(cell_keys: np.ndarray, values: np.ndarray, query_keys: np.ndarray) -> np.ndarray:
    """(Q, k) the sums of ``values`` (C, k), one row per occupied cell whose sorted keys
    (:func:`~rocksight.mapping.voxel_map.voxel_keys`) are ``cell_keys`` (C,), over the 3x3x3 block of
    cells around each query cell ``query_keys`` (Q,): 27 binary-searched lookups of the shifted keys
    (a neighbour's key is the key plus the shift in its packed coordinates; queries in key order, so the
    searches stay local), cells that are not occupied add nothing."""
    from rocksight.mapping.voxel_map import _BITS

    order = np.argsort(query_keys, kind="stable")
    k0 = np.take(query_keys, order)
    padded = np.concatenate([values, np.zeros((1, values.shape[1]))])   # row C: an empty cell adds 0
    total = np.zeros((len(k0), values.shape[1]))
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            for dz in (-1, 0, 1):
                k = k0 + ((dx << (2 * _BITS)) + (dy << _BITS) + dz)
                i = np.minimum(np.searchsorted(cell_keys, k), len(cell_keys) - 1)
                i[np.take(cell_keys, i) != k] = len(cell_keys)
                total += np.take(padded, i, axis=0)
    out = np.empty_like(total)
    out[order] = total
    return out


def typical_counts(xyz: np.ndarray, count: np.ndarray, cell: float) -> np.ndarray:
    """(N,) the count-weighted mean count, sum(c^2) / sum(c), of the points in the 3x3x3 block of cells
    of edge ``cell`` (m) around each point of ``xyz`` (N, 3) m (itself included): the count of the voxel
    a return near it typically fell in. O(N log N): the cells' sums by one sort, then 27 lookups per
    occupied cell (a shifted copy of the sorted cell keys is sorted too, so the lookups stay local)."""
    from rocksight.mapping.voxel_map import voxel_keys

    local = xyz - xyz.min(axis=0)
    keys = voxel_keys(local, cell)
    cell_keys, inverse = np.unique(keys, return_inverse=True)
    c = np.asarray(count, dtype=np.float64)
    sums = np.column_stack([np.bincount(inverse, c, len(cell_keys)), np.bincount(inverse, c * c, len(cell_keys))])
    total = block_sums(cell_keys, sums, cell_keys)                       # per occupied cell
    return (total[:, 1] / np.maximum(total[:, 0], 1e-12))[inverse]


def neighbourhood_normals(xyz: np.ndarray, index: np.ndarray, radius: float) -> np.ndarray:
    """(K, 3) PCA normals (unsigned) of the points ``xyz[index]`` from their neighbours in ``xyz`` (N, 3), m.

    The neighbourhood is the 3x3x3 block of cells of edge ``radius / 2`` around each point's cell (a cube
    of half-width 0.75 ``radius``): the moments (count, sum, sum of outer products) of every cell are
    summed once by sort, then 27 lookups per point add its block's. Memory is O(N), unlike a radius graph
    over a map of millions of points. A point whose block holds fewer than 3 points gets (0, 0, 1).
    """
    from rocksight.geometry.features import symmetric_eigen3
    from rocksight.mapping.voxel_map import voxel_keys

    cell = radius / 2.0
    origin = xyz.min(axis=0)
    local = xyz - origin                                   # centred: small numbers in the moments
    keys = voxel_keys(local, cell)
    order = np.argsort(keys, kind="stable")
    k_sorted = keys[order]
    starts = np.flatnonzero(np.r_[True, k_sorted[1:] != k_sorted[:-1]])
    cell_keys = k_sorted[starts]
    p = local[order]
    m = np.concatenate([np.ones((len(p), 1)), p, (p[:, :, None] * p[:, None, :]).reshape(-1, 9)], axis=1)
    moments = np.add.reduceat(m, starts, axis=0)           # (C, 13): count, sum, sum of outer products
    total = block_sums(cell_keys, moments, np.take(keys, index))
    n = np.maximum(total[:, 0], 1.0)
    mean = total[:, 1:4] / n[:, None]
    cov = total[:, 4:].reshape(-1, 3, 3) / n[:, None, None] - mean[:, :, None] * mean[:, None, :]
    _, normals = symmetric_eigen3(cov)
    return np.where((total[:, 0] >= 3)[:, None], normals, [0.0, 0.0, 1.0])


@dataclass
class MappingProgress:
    """What a progress display shows after each scan."""

    frames: int
    sensor_seconds: float      # s of the sequence covered (IMU clock, since its first scan)
    wall_seconds: float        # s of processing so far
    status: str                # the last scan's status

    @property
    def real_time_factor(self) -> float:
        """Sensor time per wall time: above 1 is faster than real time."""
        return self.sensor_seconds / self.wall_seconds if self.wall_seconds > 0 else float("inf")


@dataclass
class _Run:
    """The state of one run (what the summary reports)."""

    stamps: list[float] = field(default_factory=list)
    poses: list[np.ndarray] = field(default_factory=list)
    statuses: Counter = field(default_factory=Counter)
    stage_seconds: Counter = field(default_factory=Counter)
    frames: int = 0
    degenerate_frames: int = 0
    first_stamp: float | None = None
    last_stamp: float | None = None
    imu_seen: bool = False
    images: int = 0
    nis: list[float] = field(default_factory=list)


class MappingPipeline:
    """Map a sequence: odometry over every scan, the output map, the trajectory, the summary.

    Parameters
    ----------
    sequence : any :class:`~rocksight.io.sequences.base.Sequence`
    config : a :class:`rocksight.config.RocksightConfig` (its ``mapping`` section is used and
        the whole is written into the summary)
    mode : ``auto``, ``lvio`` (LiDAR+IMU+camera), ``lio`` (LiDAR+IMU) or ``lo`` (LiDAR only)
    map_path : the output map (.ply binary with normals, .pcd, or any cloud format) or None
    trajectory_path : the TUM trajectory (IMU/body frame, sensor time) or None
    summary_path : the summary JSON or None
    on_progress : called with a :class:`MappingProgress` after every scan
    max_frames : stop after this many scans (0: all)
    colourer : the colouring of map points from the images (default: a VoxelColourer in the lvio
        mode, :class:`NullColourer` otherwise)
    """

    def __init__(self, sequence: Sequence, config, *, mode: str = "auto", map_path: Path | None = None,
                 trajectory_path: Path | None = None, summary_path: Path | None = None,
                 on_progress: Callable[[MappingProgress], None] | None = None, max_frames: int = 0,
                 colourer=None):
        self.sequence = sequence
        self.config = config
        self.mode = resolve_mode(mode, sequence)
        self.map_path = None if map_path is None else Path(map_path)
        self.trajectory_path = None if trajectory_path is None else Path(trajectory_path)
        self.summary_path = None if summary_path is None else Path(summary_path)
        self.on_progress = on_progress or (lambda progress: None)
        self.max_frames = int(max_frames)
        c = config.mapping
        if self.mode == "lvio":
            from rocksight.mapping.colouring import VoxelColourer
            from rocksight.mapping.lvio import LVIOdometry

            self.odometry = LVIOdometry.from_config(c, sequence.calibration)
            self.colourer = colourer if colourer is not None else VoxelColourer(
                self.odometry.camera, self.odometry.T_imu_cam, voxel=c.output_voxel, window=c.colour_window,
                min_motion=(c.colour_keyframe_motion, c.colour_keyframe_angle), radius=c.output_radius,
                gamma=c.camera_gamma, max_views=c.colour_max_views)
            self.odometry.colourer = self.colourer          # gets each image with its estimated pose and exposure
        else:
            self.odometry = (LOdometry if self.mode == "lo" else LIOdometry).from_config(c, sequence.calibration)
            self.colourer = colourer if colourer is not None else NullColourer()
        self.monitor = TrackMonitor(max_frames=c.lost_frames, max_nis=c.lost_nis)
        self.output = OutputMap.from_config(c)
        self.trajectory: Trajectory | None = None
        self.cloud = None
        self.summary: dict = {}
        self._inserts = 0

    def run(self) -> dict:
        """Map the sequence and write the outputs; returns the summary (``status`` ok or lost)."""
        run, t0 = _Run(), time.perf_counter()
        try:
            self._iterate(run, t0)                          # odometry and map over every scan
        except TrackLost as lost:
            self.summary = self._summary(run, time.perf_counter() - t0, status="lost", message=str(lost))
            self._write_summary()                           # the map and trajectory are not written
            return self.summary
        self._check_tracked(run)
        self.trajectory = Trajectory(np.array(run.stamps), np.array(run.poses))
        self.cloud = self._build_cloud(run)                 # averaged points, normals, colours
        t = time.perf_counter()
        self._write_outputs()                               # map, trajectory (atomic)
        run.stage_seconds["write"] += time.perf_counter() - t
        self.summary = self._summary(run, time.perf_counter() - t0, status="ok")
        self._write_summary()
        return self.summary

    # ------------------------------------------------------------------ steps

    def _iterate(self, run: _Run, t0: float) -> None:
        pending: list[ImuSample] = []
        image: CameraImage | None = None
        use_imu = self.mode != "lo"
        t_read = time.perf_counter()
        for message in self.sequence:
            if isinstance(message, ImuSample):
                if use_imu:
                    pending.append(message)
                    run.imu_seen = True
                continue
            if isinstance(message, CameraImage):
                run.images += 1
                image = message                              # the newest image goes with the next scan
                continue
            if not isinstance(message, LidarScan):
                continue
            run.stage_seconds["read"] += time.perf_counter() - t_read
            if self.mode == "lvio":
                result = self.odometry.register_frame(message, pending, image)
            else:
                result = self.odometry.register_frame(message, pending)
            pending, image = [], None
            self._record(run, result)
            self.monitor.check(result)                       # a lost track stops the run
            t = time.perf_counter()
            added = self._add_to_map(result)
            run.stage_seconds["map output"] += time.perf_counter() - t
            if added is not None and hasattr(self.colourer, "add_points"):
                t = time.perf_counter()
                self._colour_scan(*added)                     # colours the map near the camera
                run.stage_seconds["colour"] += time.perf_counter() - t
            if use_imu and not run.imu_seen and run.frames >= _IMU_WAIT_SCANS:
                raise InputError(f"no IMU messages in the first {run.frames} scans: the LiDAR+IMU mode needs "
                                 "them (give --imu-topic, or --mode lo for LiDAR only)",
                                 getattr(self.sequence, "path", None))
            self.on_progress(MappingProgress(run.frames, run.last_stamp - run.first_stamp,
                                             time.perf_counter() - t0, result.status))
            if self.max_frames and run.frames >= self.max_frames:
                break
            t_read = time.perf_counter()

    def _record(self, run: _Run, result: FrameResult) -> None:
        run.frames += 1
        run.statuses[result.status] += 1
        run.first_stamp = result.stamp if run.first_stamp is None else run.first_stamp
        run.last_stamp = result.stamp
        for stage, seconds in result.timings.items():
            run.stage_seconds[stage] += seconds
        if len(result.degenerate):
            run.degenerate_frames += 1
        if np.isfinite(result.nis):
            run.nis.append(float(result.nis))
        if result.status != "initialising" and (not run.stamps or result.stamp > run.stamps[-1]):
            run.stamps.append(result.stamp)
            run.poses.append(result.T_world_body)

    def _add_to_map(self, result: FrameResult) -> tuple[np.ndarray, np.ndarray, dict | None] | None:
        """Insert the scan into the output map; returns its world points, plane normals (zeros: none) and its
        output-map voxels (see :meth:`OutputMap.insert`)."""
        if result.scan_body is None or result.status in UNCONSTRAINED:
            return None                                     # an unconstrained pose would smear the map
        T = result.T_world_body
        world = result.scan_body @ T[:3, :3].T + T[:3, 3]
        voxel_map = self.odometry.map
        rows = voxel_map.leaf_rows(world)
        normals = np.zeros_like(world)
        has = rows >= 0
        normals[has] = voxel_map.nodes.normal[rows[has]]
        sensor = T[:3, :3] @ self.odometry.T_imu_lidar[:3, 3] + T[:3, 3]
        voxels = self.output.insert(world, sensor, normals)
        self._inserts += 1
        if self._inserts % 10 == 0:                          # bounded memory: the map radius (a pass over the
            self.output.remove_far(T[:3, 3])                # whole map when a voxel can be beyond it)
        return world, normals, voxels

    def _colour_scan(self, world: np.ndarray, normals: np.ndarray, voxels: dict | None) -> None:
        """Hand the scan to the colourer: as the output map's voxels when it takes them (the same grid), else
        as points."""
        if voxels is not None and hasattr(self.colourer, "add_voxels") and \
                getattr(self.colourer, "voxel", None) == self.output.voxel:
            self.colourer.add_voxels(voxels["key"], voxels["count"], voxels["sum"], voxels["normal"])
        else:
            self.colourer.add_points(world, normals)

    def _check_tracked(self, run: _Run) -> None:
        if run.frames == 0:
            raise InputError("the sequence has no LiDAR scans", getattr(self.sequence, "path", None))
        if len(run.stamps) == 0 or run.statuses.get("tracking", 0) == 0 and run.statuses.get("initialised", 0) == 0:
            raise InputError(f"no scan could be registered ({dict(run.statuses)}): the IMU never gave a still "
                             "start, or the scans are empty", getattr(self.sequence, "path", None))

    def _build_cloud(self, run: _Run):
        from rocksight.cloud import COLOUR_SEEN, ColoredCloud

        t = time.perf_counter()
        xyz, normals, from_plane = self.output.points()
        run.stage_seconds["map output"] += time.perf_counter() - t
        t = time.perf_counter()
        attributes = {"plane_normal": from_plane.astype(np.uint8)}
        if len(xyz) and hasattr(self.colourer, "coloured"):   # which points a view saw: colour_seen (1/0)
            coloured = self.colourer.coloured(xyz, normals)
            rgb = None if coloured is None else coloured.rgb
            if coloured is not None:
                attributes[COLOUR_SEEN] = (coloured.n_views > 0).astype(np.uint8)
        else:
            rgb = self.colourer.colours(xyz, normals) if len(xyz) else None
        run.stage_seconds["colour"] += time.perf_counter() - t
        return ColoredCloud(xyz, rgb, normals, attributes=attributes)

    def _write_outputs(self) -> None:
        from rocksight.io import write_cloud
        from rocksight.io.trajectory import write_tum

        if self.map_path is not None:
            write_cloud(self.map_path, self.cloud)
        if self.trajectory_path is not None:
            write_tum(self.trajectory_path, self.trajectory,
                      header=f"rocksight map ({self.mode}): T_world_body, IMU/body frame, sensor time")

    def _summary(self, run: _Run, wall: float, *, status: str, message: str = "") -> dict:
        sensor = (run.last_stamp - run.first_stamp) if run.frames else 0.0
        colour = self.cloud is not None and self.cloud.rgb is not None
        summary = {
            "status": status,
            "message": message,
            "sequence": str(getattr(self.sequence, "path", getattr(self.sequence, "name", ""))),
            "mode": self.mode,
            "frames": run.frames,
            "statuses": dict(run.statuses),
            "degenerate_frames": run.degenerate_frames,
            "median_nis": float(np.median(run.nis)) if run.nis else None,
            "images": run.images,
            "sensor_seconds": sensor,
            "wall_seconds": wall,
            "real_time_factor": sensor / wall if wall > 0 else None,
            "stage_seconds": {k: float(v) for k, v in run.stage_seconds.items()},
            "stage_ms_per_frame": {k: 1e3 * float(v) / max(run.frames, 1) for k, v in run.stage_seconds.items()},
            "map": None if self.cloud is None else {
                "path": None if self.map_path is None else str(self.map_path),
                "points": len(self.cloud), "voxel": self.output.voxel, "bounded_by": "output_radius",
                "radius": self.output.radius,
                "normals_from_planes": float(np.mean(self.cloud.attributes["plane_normal"])) if len(self.cloud) else 0.0,
                "colour": colour,
                "colour_note": None if colour else ("no colour: no image was kept for colouring" if self.mode == "lvio"
                                                    else "no colour: this mode has no camera (LiDAR+IMU or LiDAR only)"),
            },
            "trajectory": None if self.trajectory is None else {
                "path": None if self.trajectory_path is None else str(self.trajectory_path),
                "poses": len(self.trajectory), "frame": "IMU/body", "clock": "sensor (IMU) time",
                "world": "gravity-aligned, the first pose" if self.mode != "lo" else "the first scan's body frame",
            },
            "config": asdict(self.config),
        }
        return summary

    def _write_summary(self) -> None:
        from rocksight.io.atomic import write_json_atomic

        if self.summary_path is not None:
            write_json_atomic(self.summary_path, self.summary)
