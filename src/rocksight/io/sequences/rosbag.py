"""ROS bags: write a sequence as a ROS 2 bag, read ROS 1 and ROS 2 bags as sequences.

No ROS install is needed: ``rosbags`` does the storage (ROS 1 ``.bag``, ROS 2
sqlite3 and MCAP) and serialisation. Sources registered here:

- ``rosbag2``: a ROS 2 bag folder (with ``metadata.yaml``) or a ``.db3`` / ``.mcap`` file;
- ``rosbag1``: a ROS 1 ``.bag`` file.

Times. A message's header stamp is the sensor's clock; the sequence's time is
the IMU clock: ``time = stamp + calibration.<sensor>.time_offset``. The bag's
log time (when a message arrived) only orders the reading: messages come out
by :attr:`Message.time` through a reorder buffer that holds about
``reorder_window`` seconds of log time, so memory does not grow with the bag.
"""

from __future__ import annotations

import contextlib
import heapq
import io
import math
import os
import shutil
import struct
import tempfile
import warnings
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from rocksight.errors import InputError
from rocksight.io._common import one_line
from rocksight.io.sequences.base import (
    CameraImage,
    ImuSample,
    LidarScan,
    Message,
    RigCalibration,
    SequenceSource,
    Trajectory,
    register_source,
)
from rocksight.io.sequences.calibration import resolve_calibration
from rocksight.io.sequences.pointcloud2 import (
    INTENSITY_FIELDS,
    TIME_FIELDS,
    CloudFormatError,
    cloud_arrays,
    offsets_from_field,
    pointcloud2_fields,
)
from rocksight.io.sequences.ros_messages import LIVOX_TYPES, decode_livox, encode_livox_cdr, typestore

__all__ = ["RosbagSequence", "write_rosbag2", "DEFAULT_TOPICS", "LIDAR_TYPES", "IMU_TYPES", "CAMERA_TYPES"]

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
IMU = "sensor_msgs/msg/Imu"
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
LIDAR_TYPES = (POINTCLOUD2, *LIVOX_TYPES)
IMU_TYPES = (IMU,)
CAMERA_TYPES = (IMAGE, COMPRESSED)

#: Topics the writer uses when the calibration names none.
DEFAULT_TOPICS = {"lidar": "/lidar/points", "livox": "/livox/lidar", "imu": "/imu/data",
                  "camera": "/camera/image", "compressed": "/camera/image/compressed"}

# Writer: when a message "arrives" after it is complete (s). Log order then differs
# from stamp order, as in a recorded bag.
_LATENCY = {"lidar": 0.012, "imu": 0.001, "camera": 0.025}
_FRAME_IDS = {"lidar": "lidar", "imu": "imu", "camera": "camera"}
_JPEG_QUALITY = 92
_POINTFIELD_KINDS = ("i1", "u1", "i2", "u2", "i4", "u4", "f4", "f8")

# Reader: a stamp may go back this much within one topic before it is an error (s).
_BACKWARDS_TOL = 1.0e-3
# |accel| mean below this (over the first IMU samples) means the driver reports g, not m/s^2.
_ACCEL_IN_G_BELOW = 3.0
_ACCEL_PROBE = 200

_NS = 1_000_000_000


# =========================================================================== writer


def write_rosbag2(path: str | Path, messages: Iterable[Message], calibration: RigCalibration, *,
                  storage: str = "sqlite3", lidar_format: str = "pointcloud2", image_format: str = "raw") -> dict:
    """Write messages (IMU clock) as a ROS 2 bag folder of standard message types.

    Parameters
    ----------
    path : the bag folder to create (replaced atomically if it is an existing bag)
    messages : LidarScan / ImuSample / CameraImage in ``message.time`` order,
        consumed lazily (the sequence is never held in memory)
    calibration : gives topics (``<sensor>.topic``, else :data:`DEFAULT_TOPICS`)
        and time offsets: ``header stamp = time - <sensor>.time_offset``
    storage : ``"sqlite3"`` or ``"mcap"``
    lidar_format : ``"pointcloud2"`` (x y z intensity float32 + ``t`` uint32 ns
        after the stamp, Ouster-style, plus any extra 1-D numeric ``scan.fields``)
        or ``"livox"`` (``livox_ros_driver2/msg/CustomMsg``; reflectivity is the
        intensity rounded to 0..255, scaled by 255 first if it is 0..1)
    image_format : ``"raw"`` (``sensor_msgs/Image`` rgb8/mono8), ``"jpeg"`` or
        ``"png"`` (``sensor_msgs/CompressedImage``)

    Returns
    -------
    dict : topic -> number of messages written

    Notes
    -----
    A scan with negative offsets is stamped at its earliest point instead. Log
    time = the message's completion time + a small per-sensor latency. Stamps
    are kept to 1 ns when times are small (float64 seconds since the sequence
    start); epoch-sized float seconds carry only ~0.2 us.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugins = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}
    if storage not in plugins:
        raise ValueError(f"storage must be one of {sorted(plugins)}, got {storage!r}")
    if lidar_format not in ("pointcloud2", "livox"):
        raise ValueError(f"lidar_format must be 'pointcloud2' or 'livox', got {lidar_format!r}")
    if image_format not in ("raw", "jpeg", "png"):
        raise ValueError(f"image_format must be 'raw', 'jpeg' or 'png', got {image_format!r}")
    encoder = _Encoder(calibration, lidar_format, image_format)
    counts: dict[str, int] = {}
    with _atomic_folder(path) as tmp:
        writer = Writer(tmp, version=9, storage_plugin=plugins[storage])
        store = typestore()
        connections: dict[str, Any] = {}
        pending: list[tuple[int, int, str, str, bytes]] = []  # (log ns, order, topic, type, data)
        with writer:
            for order, message in enumerate(messages):
                topic, msgtype, data, log_ns = encoder.encode(message)
                heapq.heappush(pending, (log_ns, order, topic, msgtype, data))
                # Every later message completes at or after this one, so arrives after now.
                now = int(round(message.time * _NS))
                while pending and pending[0][0] <= now:
                    _write_one(writer, store, connections, counts, heapq.heappop(pending))
            while pending:
                _write_one(writer, store, connections, counts, heapq.heappop(pending))
    return counts


def _write_one(writer: Any, store: Any, connections: dict, counts: dict, item: tuple) -> None:
    log_ns, _, topic, msgtype, data = item
    if topic not in connections:
        connections[topic] = writer.add_connection(topic, msgtype, typestore=store)
    writer.write(connections[topic], max(log_ns, 0), data)
    counts[topic] = counts.get(topic, 0) + 1


class _Encoder:
    """Message -> (topic, type, CDR bytes, log time ns), with the calibration's topics and offsets."""

    def __init__(self, calibration: RigCalibration, lidar_format: str, image_format: str):
        self.calibration = calibration
        self.lidar_format = lidar_format
        self.image_format = image_format
        self.store = typestore()
        t = self.store.types
        self.Header, self.Time = t["std_msgs/msg/Header"], t["builtin_interfaces/msg/Time"]
        lidar_default = DEFAULT_TOPICS["livox" if lidar_format == "livox" else "lidar"]
        camera_default = DEFAULT_TOPICS["camera" if image_format == "raw" else "compressed"]
        self.topics = {"lidar": calibration.lidar.topic or lidar_default,
                       "imu": calibration.imu.topic or DEFAULT_TOPICS["imu"],
                       "camera": (calibration.camera.topic if calibration.camera else "") or camera_default}

    def header(self, stamp_ns: int, sensor: str) -> Any:
        sec, nsec = divmod(int(stamp_ns), _NS)
        return self.Header(stamp=self.Time(sec=sec, nanosec=nsec), frame_id=_FRAME_IDS[sensor])

    def encode(self, message: Message) -> tuple[str, str, bytes, int]:
        if isinstance(message, LidarScan):
            topic, msgtype, data = self.topics["lidar"], *self.lidar(message)
            sensor = "lidar"
        elif isinstance(message, ImuSample):
            topic, msgtype, data = self.topics["imu"], IMU, self.imu(message)
            sensor = "imu"
        elif isinstance(message, CameraImage):
            topic, msgtype, data = self.topics["camera"], *self.image(message)
            sensor = "camera"
        else:
            raise TypeError(f"not a sequence message: {type(message).__name__}")
        return topic, msgtype, data, int(round((message.time + _LATENCY[sensor]) * _NS))

    def lidar(self, scan: LidarScan) -> tuple[str, bytes]:
        stamp = scan.stamp - self.calibration.lidar.time_offset
        offsets = scan.offsets
        if offsets is not None and len(offsets) and offsets.min() < 0:
            stamp, offsets = stamp + float(offsets.min()), offsets - offsets.min()
        stamp_ns = int(round(stamp * _NS))
        t_ns = None if offsets is None else np.rint(offsets * _NS).astype(np.uint32)
        intensity = np.zeros(len(scan), np.float32) if scan.intensity is None else scan.intensity
        if self.lidar_format == "livox":
            if stamp_ns < 0:
                raise ValueError(f"a Livox timebase cannot be negative (scan at {scan.stamp} s, LiDAR time offset "
                                 f"{self.calibration.lidar.time_offset} s): start the sequence later")
            refl = intensity.astype(np.float64)
            if len(refl) and refl.max() <= 1.0:
                refl = refl * 255.0
            data = encode_livox_cdr(stamp_ns, _FRAME_IDS["lidar"], stamp_ns,
                                    np.zeros(len(scan), np.uint32) if t_ns is None else t_ns,
                                    scan.xyz, np.clip(np.rint(refl), 0, 255).astype(np.uint8),
                                    tag=scan.fields.get("tag"), line=scan.fields.get("line"))
            return "livox_ros_driver2/msg/CustomMsg", data
        extra = [] if t_ns is None else [("t", "u4")]
        columns = {"t": t_ns}
        for name, values in scan.fields.items():
            values = np.asarray(values)
            kind = values.dtype.str[1:]
            # Only what a PointField can carry (datatypes 1..8): no 64-bit integers, no float16.
            if values.ndim == 1 and kind in _POINTFIELD_KINDS and name not in ("x", "y", "z", "intensity", "t"):
                extra.append((name, kind))
                columns[name] = values
        layout, step = pointcloud2_fields("f4", tuple(extra))
        dtype = np.dtype({"names": [n for n, _, _ in layout],
                          "formats": ["<f4"] * 4 + ["<" + k for _, k in extra],
                          "offsets": [o for _, o, _ in layout], "itemsize": step})
        records = np.empty(len(scan), dtype=dtype)
        records["x"], records["y"], records["z"] = scan.xyz[:, 0], scan.xyz[:, 1], scan.xyz[:, 2]
        records["intensity"] = intensity
        for name, _ in extra:
            records[name] = columns[name]
        PointField = self.store.types["sensor_msgs/msg/PointField"]
        msg = self.store.types[POINTCLOUD2](
            header=self.header(stamp_ns, "lidar"), height=1, width=len(scan),
            fields=[PointField(name=n, offset=o, datatype=d, count=1) for n, o, d in layout],
            is_bigendian=False, point_step=step, row_step=step * len(scan),
            data=records.view(np.uint8).reshape(-1), is_dense=True)
        return POINTCLOUD2, self.store.serialize_cdr(msg, POINTCLOUD2)

    def imu(self, sample: ImuSample) -> bytes:
        t = self.store.types
        V3, Q = t["geometry_msgs/msg/Vector3"], t["geometry_msgs/msg/Quaternion"]
        c = self.calibration.imu
        no_orientation = np.zeros(9)
        no_orientation[0] = -1.0  # REP 145: orientation not estimated
        msg = t[IMU](header=self.header(int(round(sample.stamp * _NS)), "imu"),
                     orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=no_orientation,
                     angular_velocity=V3(x=sample.gyro[0], y=sample.gyro[1], z=sample.gyro[2]),
                     angular_velocity_covariance=np.eye(3).reshape(-1) * c.gyro_noise_density ** 2,
                     linear_acceleration=V3(x=sample.accel[0], y=sample.accel[1], z=sample.accel[2]),
                     linear_acceleration_covariance=np.eye(3).reshape(-1) * c.acc_noise_density ** 2)
        return self.store.serialize_cdr(msg, IMU)

    def image(self, frame: CameraImage) -> tuple[str, bytes]:
        offset = self.calibration.camera.time_offset if self.calibration.camera else 0.0
        header = self.header(int(round((frame.stamp - offset) * _NS)), "camera")
        image = np.ascontiguousarray(frame.image, dtype=np.uint8)
        if image.ndim == 3 and image.shape[2] == 1:
            image = image[:, :, 0]
        if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
            raise ValueError(f"camera image must be (H, W, 3) RGB or (H, W) grey, got {image.shape}")
        if self.image_format == "raw":
            h, w = image.shape[:2]
            channels = 1 if image.ndim == 2 else 3
            msg = self.store.types[IMAGE](header=header, height=h, width=w,
                                          encoding="mono8" if channels == 1 else "rgb8", is_bigendian=0,
                                          step=w * channels, data=image.reshape(-1))
            return IMAGE, self.store.serialize_cdr(msg, IMAGE)
        from PIL import Image

        buffer = io.BytesIO()
        pil = Image.fromarray(image)
        if self.image_format == "jpeg":
            pil.save(buffer, format="JPEG", quality=_JPEG_QUALITY)
        else:
            pil.save(buffer, format="PNG", compress_level=1)
        encoding = "mono8" if image.ndim == 2 else "rgb8"
        msg = self.store.types[COMPRESSED](header=header, format=f"{encoding}; {self.image_format} compressed {encoding}",
                                           data=np.frombuffer(buffer.getvalue(), dtype=np.uint8))
        return COMPRESSED, self.store.serialize_cdr(msg, COMPRESSED)


@contextlib.contextmanager
def _atomic_folder(path: str | Path) -> Iterator[Path]:
    """Yield a fresh folder path beside ``path``; move it onto ``path`` on success.

    An existing ``path`` is replaced only if it is a bag folder (has a
    ``metadata.yaml``) or empty; anything else is an InputError, so a typo can
    never delete a folder of other files.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError("output folder does not exist", parent)
    if path.exists() and not (path.is_dir() and ((path / "metadata.yaml").exists() or not any(path.iterdir()))):
        raise InputError("exists and is not a ROS 2 bag folder: will not replace it", path)
    staging = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent))
    try:
        target = staging / path.name  # rosbags names the storage file after the folder
        yield target
        if path.exists():
            old = staging / (path.name + ".old")
            os.replace(path, old)
        os.replace(target, path)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


# =========================================================================== reader


class RosbagSequence:
    """A ROS 1 or ROS 2 bag read as a :class:`~rocksight.io.sequences.base.Sequence`.

    Parameters
    ----------
    path : a ROS 2 bag folder, ``.db3`` / ``.mcap`` file, or ROS 1 ``.bag`` file
    calibration : ``calibration.yaml`` path or :class:`RigCalibration`; ``None``
        looks for ``calibration.yaml`` in the bag's folder, then its parent
    lidar_topic, imu_topic, camera_topic : override the calibration's topics;
        with neither, each is auto-detected by message type (exactly one
        candidate topic, else an error naming them). Images are read only
        when the calibration has a ``camera`` section.
    reorder_window : s of log time the reorder buffer spans (bounds memory;
        must exceed the spread of sensor latencies)

    Attributes
    ----------
    topics : dict sensor -> topic (``lidar`` always; ``imu``/``camera`` when present)
    has_imu, has_camera : bool
    accel_scale : 1.0, or g when the IMU reports acceleration in g
    """

    groundtruth: Trajectory | None = None

    def __init__(self, path: str | Path, *, calibration: str | Path | RigCalibration | None = None,
                 lidar_topic: str | None = None, imu_topic: str | None = None, camera_topic: str | None = None,
                 reorder_window: float = 1.0):
        self.path = Path(path)
        if not self.path.exists():
            raise InputError("no such bag file or folder", self.path)
        folder = self.path if self.path.is_dir() else self.path.parent
        self.calibration, self.calibration_path = resolve_calibration(calibration, [folder, folder.parent], self.path)
        self.name = self.path.stem if self.path.is_file() else self.path.name
        self.reorder_window = float(reorder_window)
        cam = self.calibration.camera
        wanted = {"lidar": lidar_topic or self.calibration.lidar.topic,
                  "imu": imu_topic or self.calibration.imu.topic,
                  "camera": camera_topic or (cam.topic if cam else "")}
        with self._open() as reader:
            available = {}
            for c in reader.connections:
                available.setdefault(c.topic, c.msgtype)
            counts: dict[str, int] = {}
            for c in reader.connections:
                counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
            self.topics = {}
            for sensor, types, required in (("lidar", LIDAR_TYPES, True), ("imu", IMU_TYPES, False),
                                            ("camera", CAMERA_TYPES, False)):
                if sensor == "camera" and cam is None:
                    continue  # no camera in the calibration (no intrinsics): images are not read
                topic = self._choose_topic(sensor, types, wanted[sensor], available, required)
                if topic is not None:
                    self.topics[sensor] = topic
            self.msgtypes = {sensor: available[topic] for sensor, topic in self.topics.items()}
            self.message_counts = {sensor: counts.get(topic, 0) for sensor, topic in self.topics.items()}
            if self.message_counts["lidar"] == 0:
                raise InputError(f"LiDAR topic {self.topics['lidar']} has no messages", self.path)
            self.accel_scale = self._probe_accel_units(reader) if "imu" in self.topics else 1.0

    # ----------------------------------------------------------------- set-up

    @property
    def has_imu(self) -> bool:
        return "imu" in self.topics

    @property
    def has_camera(self) -> bool:
        return "camera" in self.topics

    @contextlib.contextmanager
    def _open(self) -> Iterator[Any]:
        from rosbags.highlevel import AnyReader

        try:
            reader = AnyReader([self.path], default_typestore=typestore())
            reader.open()
        except InputError:
            raise
        except Exception as exc:  # rosbags, sqlite3, mcap and struct errors of a broken file
            raise InputError(f"cannot read bag (truncated or corrupt?): {one_line(exc)}", self.path) from None
        try:
            yield reader
        finally:
            with contextlib.suppress(Exception):
                reader.close()

    def _choose_topic(self, sensor: str, types: tuple[str, ...], wanted: str, available: dict[str, str],
                      required: bool) -> str | None:
        listing = ", ".join(f"{t} ({m})" for t, m in sorted(available.items())) or "none"
        if wanted:
            if wanted not in available:
                raise InputError(f"{sensor} topic {wanted} is not in the bag; its topics: {listing}", self.path)
            if available[wanted] not in types:
                raise InputError(f"{sensor} topic {wanted} has type {available[wanted]}, expected one of "
                                 f"{', '.join(types)}", self.path)
            return wanted
        candidates = sorted(t for t, m in available.items() if m in types)
        if len(candidates) == 1:
            return candidates[0]
        if len(candidates) > 1:
            raise InputError(f"several {sensor} topics ({', '.join(candidates)}): set {sensor}.topic in the "
                             f"calibration or pass the {sensor} topic", self.path)
        if required:
            raise InputError(f"no LiDAR topic (PointCloud2 or Livox CustomMsg) in the bag; its topics: {listing}",
                             self.path)
        return None

    def _probe_accel_units(self, reader: Any) -> float:
        """g when the first IMU samples' mean |accel| is about 1 (drivers that report g), else 1."""
        conns = [c for c in reader.connections if c.topic == self.topics["imu"]]
        norms = []
        try:
            for k, (conn, _, raw) in enumerate(reader.messages(connections=conns)):
                msg = reader.deserialize(raw, conn.msgtype)
                a = msg.linear_acceleration
                norms.append(math.sqrt(a.x * a.x + a.y * a.y + a.z * a.z))
                if k + 1 >= _ACCEL_PROBE:
                    break
        except Exception as exc:
            raise InputError(f"cannot read bag (truncated or corrupt?): {one_line(exc)}", self.path) from None
        if norms and 0.0 < float(np.mean(norms)) < _ACCEL_IN_G_BELOW:
            warnings.warn(f"{self.path}: IMU {self.topics['imu']} reports acceleration in g "
                          f"(mean |a| = {np.mean(norms):.3f}); scaling by {self.calibration.imu.gravity} m/s^2",
                          stacklevel=3)
            return float(self.calibration.imu.gravity)
        return 1.0

    # ----------------------------------------------------------------- reading

    def __iter__(self) -> Iterator[Message]:
        sensors = {topic: sensor for sensor, topic in self.topics.items()}
        window = self.reorder_window
        with self._open() as reader:
            conns = [c for c in reader.connections if c.topic in sensors]
            stream = reader.messages(connections=conns)
            heap: list[tuple[float, int, Message]] = []
            last: dict[str, float] = {}
            index: dict[str, int] = {}
            min_delay = math.inf
            order = 0
            while True:
                try:
                    conn, log_ns, raw = next(stream)
                except StopIteration:
                    break
                except Exception as exc:
                    raise InputError(f"cannot read bag (truncated or corrupt?): {one_line(exc)}", self.path) from None
                topic = conn.topic
                k = index.get(topic, 0)
                index[topic] = k + 1
                message = self._decode(reader, sensors[topic], conn, raw, k)
                stamp = message.stamp
                if topic in last and stamp < last[topic] - _BACKWARDS_TOL:
                    raise InputError(f"topic {topic}: stamp goes backwards at message {k} "
                                     f"({stamp:.9f} s after {last[topic]:.9f} s)", self.path)
                last[topic] = max(stamp, last.get(topic, -math.inf))
                log = log_ns * 1e-9
                min_delay = min(min_delay, log - message.time)
                heapq.heappush(heap, (message.time, order, message))
                order += 1
                # A message logged later completes no earlier than log - min_delay - window.
                ready = log - min_delay - window
                while heap and heap[0][0] <= ready:
                    yield heapq.heappop(heap)[2]
            while heap:
                yield heapq.heappop(heap)[2]

    def _decode(self, reader: Any, sensor: str, conn: Any, raw: bytes, k: int) -> Message:
        where = f"topic {conn.topic} message {k}"
        if sensor == "lidar" and conn.msgtype in LIVOX_TYPES:
            try:
                scan = decode_livox(raw, ros2=reader.is2)
            except (ValueError, IndexError, struct.error) as exc:
                raise InputError(f"{where}: cannot decode Livox CustomMsg: {one_line(exc)}", self.path) from None
            return _livox_scan(scan, conn.topic, self.calibration.lidar.time_offset)
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception as exc:
            raise InputError(f"{where}: cannot decode {conn.msgtype} (corrupt?): {one_line(exc)}", self.path) from None
        stamp_ns = int(msg.header.stamp.sec) * _NS + int(msg.header.stamp.nanosec)
        if sensor == "lidar":
            try:
                return _pointcloud2_scan(msg, stamp_ns, conn.topic, self.calibration.lidar.time_offset)
            except CloudFormatError as exc:
                raise InputError(f"{where}: {exc}", self.path) from None
        if sensor == "imu":
            w, a = msg.angular_velocity, msg.linear_acceleration
            s = self.accel_scale
            return ImuSample(stamp=stamp_ns * 1e-9, gyro=(w.x, w.y, w.z), accel=(a.x * s, a.y * s, a.z * s),
                             topic=conn.topic)
        offset = self.calibration.camera.time_offset if self.calibration.camera else 0.0
        try:
            image = _image_array(msg) if conn.msgtype == IMAGE else _compressed_array(msg)
        except ValueError as exc:
            raise InputError(f"{where}: {exc}", self.path) from None
        return CameraImage(stamp=stamp_ns * 1e-9 + offset, image=image, topic=conn.topic)


# --------------------------------------------------------------------------- decoders


def _pointcloud2_scan(msg: Any, stamp_ns: int, topic: str, time_offset: float) -> LidarScan:
    arrays = cloud_arrays(msg.fields, int(msg.width), int(msg.height), int(msg.point_step), int(msg.row_step),
                          msg.data, bool(msg.is_bigendian))
    if not all(k in arrays and arrays[k].ndim == 1 for k in ("x", "y", "z")):
        raise CloudFormatError(f"PointCloud2 has no x, y, z fields (fields: {', '.join(arrays) or 'none'})")
    x, y, z = arrays["x"], arrays["y"], arrays["z"]
    # No return: NaN/inf in organised clouds, or an all-zero point. One pass over
    # |p|^2 (float64, so no overflow): NaN fails both tests, inf the second.
    r2 = np.square(x, dtype=np.float64) + np.square(y, dtype=np.float64) + np.square(z, dtype=np.float64)
    valid = (r2 > 0.0) & (r2 < np.inf)
    keep = None if valid.all() else valid
    pick = (lambda a: a) if keep is None else (lambda a: a[keep])
    xyz = np.empty((int(valid.sum()), 3))
    xyz[:, 0], xyz[:, 1], xyz[:, 2] = pick(x), pick(y), pick(z)
    time_name = next((n for n in TIME_FIELDS if n in arrays and arrays[n].ndim == 1), None)
    offsets = None if time_name is None else offsets_from_field(pick(arrays[time_name]), stamp_ns)[0]
    intensity_name = next((n for n in INTENSITY_FIELDS if n in arrays and arrays[n].ndim == 1), None)
    intensity = None if intensity_name is None else pick(arrays[intensity_name]).astype(np.float32)
    used = {"x", "y", "z", time_name, intensity_name}
    fields = {n: pick(a) for n, a in arrays.items() if n not in used}
    return LidarScan(stamp=stamp_ns * 1e-9 + time_offset, xyz=xyz, offsets=offsets, intensity=intensity,
                     fields=fields, topic=topic)


def _livox_scan(scan: Any, topic: str, time_offset: float) -> LidarScan:
    p = scan.points
    x, y, z = (p[k].astype(np.float64) for k in ("x", "y", "z"))
    r2 = x * x + y * y + z * z
    valid = (r2 > 0.0) & (r2 < np.inf)  # drops NaN, inf and all-zero (no return) points
    if not valid.all():
        x, y, z = x[valid], y[valid], z[valid]
        p = p[valid]
    xyz = np.empty((len(x), 3))
    xyz[:, 0], xyz[:, 1], xyz[:, 2] = x, y, z
    # Point time = timebase + offset_time (ns); offsets are relative to the header stamp.
    offsets = (p["offset_time"].astype(np.int64) + (scan.timebase - scan.stamp_ns)) * 1e-9
    return LidarScan(stamp=scan.stamp_ns * 1e-9 + time_offset, xyz=xyz, offsets=offsets,
                     intensity=p["reflectivity"].astype(np.float32),
                     fields={"tag": p["tag"].copy(), "line": p["line"].copy()}, topic=topic)


_ENCODINGS = {  # encoding -> (channels, bytes per channel, channel order to RGB)
    "rgb8": (3, 1, (0, 1, 2)), "bgr8": (3, 1, (2, 1, 0)), "rgba8": (4, 1, (0, 1, 2)), "bgra8": (4, 1, (2, 1, 0)),
    "mono8": (1, 1, None), "8uc1": (1, 1, None), "8uc3": (3, 1, (2, 1, 0)), "mono16": (1, 2, None),
    "16uc1": (1, 2, None),
}


def _image_array(msg: Any) -> np.ndarray:
    """sensor_msgs/Image -> (H, W, 3) RGB or (H, W) grey uint8 (mono16: the high byte)."""
    encoding = str(msg.encoding).lower()
    if encoding not in _ENCODINGS:
        raise ValueError(f"unsupported image encoding {msg.encoding!r} (supported: rgb8, bgr8, rgba8, bgra8, "
                         f"mono8, mono16)")
    channels, depth, order = _ENCODINGS[encoding]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    row = w * channels * depth
    data = np.asarray(msg.data, dtype=np.uint8)
    if step < row or len(data) < (h - 1) * step + row:
        raise ValueError(f"image data ({len(data)} bytes, step {step}) too short for {w}x{h} {msg.encoding}")
    if len(data) < h * step:
        data = np.concatenate([data, np.zeros(h * step - len(data), np.uint8)])
    rows = data[:h * step].reshape(h, step)
    if step != row:
        rows = rows[:, :row]
    if depth == 2:
        values = np.ascontiguousarray(rows).view(">u2" if msg.is_bigendian else "<u2").reshape(h, w)
        return (values >> 8).astype(np.uint8)
    pixels = rows.reshape(h, w, channels)
    if order is None:
        return np.ascontiguousarray(pixels[:, :, 0])
    if channels == 3 and order == (0, 1, 2):
        return np.ascontiguousarray(pixels)  # a view of the message buffer when rows are unpadded
    out = np.empty((h, w, 3), dtype=np.uint8)
    for k, c in enumerate(order):  # three channel copies: faster than fancy indexing
        out[:, :, k] = pixels[:, :, c]
    return out


def _compressed_array(msg: Any) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(np.asarray(msg.data, dtype=np.uint8).tobytes())) as pil:
            pil.load()
            if pil.mode in ("L", "1"):
                return np.asarray(pil.convert("L"))
            if pil.mode.startswith("I;16") or pil.mode == "I":
                return (np.asarray(pil).astype(np.uint32) >> 8).astype(np.uint8)
            return np.asarray(pil if pil.mode == "RGB" else pil.convert("RGB"))
    except (UnidentifiedImageError, OSError) as exc:
        raise ValueError(f"cannot decode compressed image ({msg.format!r}): {one_line(exc)}") from None


# --------------------------------------------------------------------------- sources


def _is_rosbag2(path: Path) -> bool:
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix.lower() in (".db3", ".mcap")


def _is_rosbag1(path: Path) -> bool:
    return path.is_file() and path.suffix.lower() == ".bag"


def _open_rosbag2(path: Path, calibration: Any = None, **options: Any) -> RosbagSequence:
    if not _is_rosbag2(path):
        raise InputError("not a ROS 2 bag (a folder with metadata.yaml, or a .db3 / .mcap file)", path)
    return RosbagSequence(path, calibration=calibration, **options)


def _open_rosbag1(path: Path, calibration: Any = None, **options: Any) -> RosbagSequence:
    if not _is_rosbag1(path):
        raise InputError("not a ROS 1 bag (.bag file)", path)
    return RosbagSequence(path, calibration=calibration, **options)


register_source(SequenceSource("rosbag2", "ROS 2 bag: a folder with metadata.yaml, or a .db3 / .mcap file",
                               _is_rosbag2, _open_rosbag2, priority=20))
register_source(SequenceSource("rosbag1", "ROS 1 bag (.bag file)", _is_rosbag1, _open_rosbag1, priority=20))
