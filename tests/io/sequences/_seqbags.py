"""Builders of recorded-style bags, written with rosbags directly (not with rocksight's writer)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rocksight.io.sequences.ros_messages import LIVOX_CUSTOM_MSG, LIVOX_POINT_MSG

PF = {"i1": 1, "u1": 2, "i2": 3, "u2": 4, "i4": 5, "u4": 6, "f4": 7, "f8": 8}


def ros2_store():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    types.update(get_types_from_msg(LIVOX_POINT_MSG, "livox_ros_driver2/msg/CustomPoint"))
    types.update(get_types_from_msg(LIVOX_CUSTOM_MSG, "livox_ros_driver2/msg/CustomMsg"))
    store.register(types)
    return store


def ros1_store():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    types = {}
    types.update(get_types_from_msg(LIVOX_POINT_MSG, "livox_ros_driver/msg/CustomPoint"))
    types.update(get_types_from_msg(LIVOX_CUSTOM_MSG, "livox_ros_driver/msg/CustomMsg"))
    store.register(types)
    return store


def header(store, stamp_ns: int, ros1: bool = False, seq: int = 0):
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    t = store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    if ros1:
        return store.types["std_msgs/msg/Header"](seq=seq, stamp=t, frame_id="sensor")
    return store.types["std_msgs/msg/Header"](stamp=t, frame_id="sensor")


def pointcloud2(store, stamp_ns, columns, *, offsets=None, point_step=None, width=None, height=1, row_pad=0,
                bigendian=False, ros1=False, seq=0):
    """A PointCloud2 from named columns {name: (N,) array with its dtype}, at given byte offsets."""
    names = list(columns)
    kinds = [np.asarray(columns[n]).dtype.str[1:] for n in names]
    if offsets is None:
        offsets, pos = [], 0
        for k in kinds:
            offsets.append(pos)
            pos += np.dtype(k).itemsize
        point_step = point_step or pos
    order = ">" if bigendian else "<"
    dtype = np.dtype({"names": names, "formats": [order + k for k in kinds], "offsets": offsets,
                      "itemsize": point_step})
    n = len(next(iter(columns.values())))
    width = width or n // height
    rec = np.zeros(n, dtype=dtype)
    for name in names:
        rec[name] = columns[name]
    rows = rec.view(np.uint8).reshape(height, width * point_step)
    rows = np.concatenate([rows, np.full((height, row_pad), 0xAB, np.uint8)], axis=1)
    PointField = store.types["sensor_msgs/msg/PointField"]
    return store.types["sensor_msgs/msg/PointCloud2"](
        header=header(store, stamp_ns, ros1, seq), height=height, width=width,
        fields=[PointField(name=nm, offset=o, datatype=PF[k], count=1) for nm, o, k in zip(names, offsets, kinds)],
        is_bigendian=bigendian, point_step=point_step, row_step=width * point_step + row_pad,
        data=rows.reshape(-1), is_dense=False)


def imu_msg(store, stamp_ns, gyro, accel, ros1=False, seq=0):
    V3, Q = store.types["geometry_msgs/msg/Vector3"], store.types["geometry_msgs/msg/Quaternion"]
    return store.types["sensor_msgs/msg/Imu"](
        header=header(store, stamp_ns, ros1, seq), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.zeros(9), angular_velocity=V3(x=gyro[0], y=gyro[1], z=gyro[2]),
        angular_velocity_covariance=np.zeros(9), linear_acceleration=V3(x=accel[0], y=accel[1], z=accel[2]),
        linear_acceleration_covariance=np.zeros(9))


def image_msg(store, stamp_ns, pixels, encoding, step=None, ros1=False, seq=0, bigendian=0):
    h, w = pixels.shape[:2]
    row = pixels.reshape(h, -1).view(np.uint8) if pixels.dtype != np.uint8 else pixels.reshape(h, -1)
    step = step or row.shape[1]
    data = np.zeros((h, step), np.uint8)
    data[:, :row.shape[1]] = row
    return store.types["sensor_msgs/msg/Image"](header=header(store, stamp_ns, ros1, seq), height=h, width=w,
                                                encoding=encoding, is_bigendian=bigendian, step=step,
                                                data=data.reshape(-1))


def write_ros2(path: Path, store, items, storage: str = "sqlite3"):
    """items: (topic, msgtype, log_ns, message) in any order; written in log order."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    conns = {}
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        for topic, msgtype, log_ns, msg in sorted(items, key=lambda x: x[2]):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], log_ns, store.serialize_cdr(msg, msgtype))
    return path


def write_ros1(path: Path, store, items):
    from rosbags.rosbag1 import Writer

    conns = {}
    with Writer(path) as writer:
        for topic, msgtype, log_ns, msg in sorted(items, key=lambda x: x[2]):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], log_ns, store.serialize_ros1(msg, msgtype))
    return path


def random_scan(rng, n):
    """xyz (N,3) float32-exact, sorted offsets in [0, 0.1) s, intensity."""
    xyz = rng.uniform(-20, 20, size=(n, 3)).astype(np.float32).astype(np.float64)
    offsets = np.sort(rng.uniform(0.0, 0.0999, n))
    intensity = rng.uniform(0, 200, n).astype(np.float32)
    return xyz, offsets, intensity
