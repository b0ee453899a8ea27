"""Bags as drivers record them, built with rosbags directly: PointCloud2 layouts, time fields, Livox, ROS 1."""

from __future__ import annotations

import numpy as np
import pytest
from _seqbags import (
    header,
    image_msg,
    imu_msg,
    pointcloud2,
    random_scan,
    ros1_store,
    ros2_store,
    write_ros1,
    write_ros2,
)

from rocksight.io.sequences import CameraCalibration, CameraImage, ImuSample, LidarScan, RigCalibration, open_sequence

PC2 = "sensor_msgs/msg/PointCloud2"
STAMP0 = 1_692_000_000_123_456_789  # ns, an epoch-sized header stamp
RIG = RigCalibration()


def _one_scan_bag(tmp_path, msg, storage="sqlite3"):
    store = ros2_store()
    return write_ros2(tmp_path / "bag", store, [("/points", PC2, STAMP0 + 120_000_000, msg)], storage=storage)


def _read_single_scan(path) -> LidarScan:
    scans = list(open_sequence(path, calibration=RIG))
    assert len(scans) == 1 and isinstance(scans[0], LidarScan)
    return scans[0]


# (field name, dtype, values from the true offsets in s and the header stamp in ns)
TIME_VARIANTS = {
    "ouster t relative ns u4": ("t", "u4", lambda o, h: np.rint(o * 1e9)),
    "livox offset_time relative ns u4": ("offset_time", "u4", lambda o, h: np.rint(o * 1e9)),
    "relative us u4": ("t", "u4", lambda o, h: np.rint(o * 1e6)),
    "velodyne time relative s f4": ("time", "f4", lambda o, h: o),
    "relative s f8": ("time", "f8", lambda o, h: o),
    "velodyne stamp-at-end negative s f4": ("time", "f4", lambda o, h: o - 0.1),
    "hesai timestamp absolute s f8": ("timestamp", "f8", lambda o, h: h * 1e-9 + o),
    "relative ns i4": ("t", "i4", lambda o, h: np.rint(o * 1e9)),
    "absolute us f8": ("timestamp", "f8", lambda o, h: h * 1e-3 + o * 1e6),
}
# How closely each variant can give the offsets back (the field's own resolution).
TIME_TOL = {"u4": 1e-6, "i4": 1e-9, "f4": 1e-7, "f8": 1e-6}


@pytest.mark.parametrize("variant", list(TIME_VARIANTS))
def test_time_fields(tmp_path, rng, variant):
    name, kind, make = TIME_VARIANTS[variant]
    xyz, offsets, intensity = random_scan(rng, 800)
    values = np.asarray(make(offsets, STAMP0)).astype(kind)
    store = ros2_store()
    msg = pointcloud2(store, STAMP0, {"x": xyz[:, 0].astype("f4"), "y": xyz[:, 1].astype("f4"),
                                      "z": xyz[:, 2].astype("f4"), "intensity": intensity, name: values})
    scan = _read_single_scan(_one_scan_bag(tmp_path, msg))
    np.testing.assert_array_equal(scan.xyz, xyz)
    expected = offsets - 0.1 if "negative" in variant else offsets
    tol = 5e-6 if "absolute s" in variant else TIME_TOL[kind]  # f8 seconds since 1970 hold ~0.2 us
    assert np.abs(scan.offsets - expected).max() < tol
    assert abs(scan.stamp - STAMP0 * 1e-9) < 1e-6


def test_padded_extra_fields_and_unaligned_offsets(tmp_path, rng):
    xyz, offsets, intensity = random_scan(rng, 600)
    store = ros2_store()
    n = len(xyz)
    # Ouster-like: x y z at 0 4 8, 4 pad bytes, intensity at 16, t at 20, reflectivity u2 24, ring u1 26,
    # ambient u2 28, range u4 32; point_step 48 (padded).
    cols = {"x": xyz[:, 0].astype("f4"), "y": xyz[:, 1].astype("f4"), "z": xyz[:, 2].astype("f4"),
            "intensity": intensity, "t": np.rint(offsets * 1e9).astype("u4"),
            "reflectivity": rng.integers(0, 900, n).astype("u2"), "ring": rng.integers(0, 128, n).astype("u1"),
            "ambient": rng.integers(0, 60000, n).astype("u2"), "range": rng.integers(0, 10**6, n).astype("u4")}
    msg = pointcloud2(store, STAMP0, cols, offsets=[0, 4, 8, 16, 20, 24, 26, 28, 32], point_step=48)
    scan = _read_single_scan(_one_scan_bag(tmp_path, msg))
    np.testing.assert_array_equal(scan.xyz, xyz)
    np.testing.assert_array_equal(scan.intensity, intensity)  # 'intensity' wins over 'reflectivity'
    for name in ("reflectivity", "ring", "ambient", "range"):
        np.testing.assert_array_equal(scan.fields[name], cols[name])
    assert np.abs(scan.offsets - offsets).max() < 1e-9

    # Unaligned, reordered fields (time first, a float64 at an odd offset), no intensity but reflectivity.
    refl = rng.integers(0, 255, n).astype("u1")
    cols = {"time": offsets.astype("f8"), "reflectivity": refl, "z": xyz[:, 2].astype("f4"),
            "x": xyz[:, 0].astype("f4"), "y": xyz[:, 1].astype("f4")}
    msg = pointcloud2(store, STAMP0, cols, offsets=[1, 9, 10, 14, 18], point_step=23)
    (tmp_path / "b2").mkdir()
    scan = _read_single_scan(write_ros2(tmp_path / "b2" / "bag", store, [("/points", PC2, STAMP0 + 200_000_000, msg)]))
    np.testing.assert_array_equal(scan.xyz, xyz)
    np.testing.assert_array_equal(scan.intensity, refl.astype(np.float32))
    assert np.abs(scan.offsets - offsets).max() < 1e-12


@pytest.mark.parametrize("bigendian", [False, True])
def test_organised_cloud_with_holes_and_row_padding(tmp_path, rng, bigendian):
    height, width = 16, 64
    n = height * width
    xyz, offsets, intensity = random_scan(rng, n)
    hole_nan = rng.random(n) < 0.15
    hole_zero = ~hole_nan & (rng.random(n) < 0.15)
    xyz_wire = xyz.copy()
    xyz_wire[hole_nan] = np.nan
    xyz_wire[hole_zero] = 0.0
    store = ros2_store()
    cols = {"x": xyz_wire[:, 0].astype("f4"), "y": xyz_wire[:, 1].astype("f4"), "z": xyz_wire[:, 2].astype("f4"),
            "intensity": intensity, "t": np.rint(offsets * 1e9).astype("u4"), "ring": (np.arange(n) // width).astype("u2")}
    msg = pointcloud2(store, STAMP0, cols, height=height, width=width, row_pad=12, bigendian=bigendian)
    scan = _read_single_scan(_one_scan_bag(tmp_path, msg, storage="mcap"))
    keep = ~(hole_nan | hole_zero)
    np.testing.assert_array_equal(scan.xyz, xyz[keep])
    np.testing.assert_array_equal(scan.intensity, intensity[keep])
    np.testing.assert_array_equal(scan.fields["ring"], (np.arange(n) // width)[keep])
    assert np.abs(scan.offsets - offsets[keep]).max() < 1e-9


def _livox_points(store, package, xyz, offsets, refl):
    Point = store.types[f"{package}/msg/CustomPoint"]
    return [Point(offset_time=int(o), x=float(p[0]), y=float(p[1]), z=float(p[2]), reflectivity=int(r), tag=16,
                  line=int(k % 6)) for k, (p, o, r) in enumerate(zip(xyz, offsets, refl))]


def test_livox_v2_ros2_and_v1_ros1(tmp_path, rng):
    xyz, offsets, _ = random_scan(rng, 300)
    refl = rng.integers(0, 256, len(xyz))
    offset_ns = np.rint(offsets * 1e9).astype(np.int64)
    # Livox driver 2, ROS 2: timebase 2 ms after the header stamp.
    store = ros2_store()
    msg = store.types["livox_ros_driver2/msg/CustomMsg"](
        header=header(store, STAMP0), timebase=STAMP0 + 2_000_000, point_num=len(xyz), lidar_id=0,
        rsvd=np.zeros(3, np.uint8), points=_livox_points(store, "livox_ros_driver2", xyz, offset_ns, refl))
    path = write_ros2(tmp_path / "bag", store, [("/livox/lidar", "livox_ros_driver2/msg/CustomMsg", STAMP0 + 200_000_000, msg)])
    scan = _read_single_scan(path)
    np.testing.assert_array_equal(scan.xyz, xyz)
    np.testing.assert_array_equal(scan.intensity, refl.astype(np.float32))
    np.testing.assert_array_equal(scan.fields["line"], np.arange(len(xyz)) % 6)
    assert np.abs(scan.offsets - (offsets + 0.002)).max() < 1e-9
    # Livox driver 1, ROS 1 bag (header with seq).
    store1 = ros1_store()
    msg1 = store1.types["livox_ros_driver/msg/CustomMsg"](
        header=header(store1, STAMP0, ros1=True, seq=5), timebase=STAMP0, point_num=len(xyz), lidar_id=1,
        rsvd=np.zeros(3, np.uint8), points=_livox_points(store1, "livox_ros_driver", xyz, offset_ns, refl))
    bag1 = write_ros1(tmp_path / "livox.bag", store1, [("/livox/lidar", "livox_ros_driver/msg/CustomMsg",
                                                        STAMP0 + 200_000_000, msg1)])
    scan = _read_single_scan(bag1)
    np.testing.assert_array_equal(scan.xyz, xyz)
    assert np.abs(scan.offsets - offsets).max() < 1e-9


def test_ros1_bag_with_imu_in_g_and_bgr_mono16_images(tmp_path, rng):
    store = ros1_store()
    items = []
    accel_true, images = [], []
    for k in range(40):  # IMU 200 Hz, reporting g (as Livox's built-in IMU does)
        stamp = STAMP0 + k * 5_000_000
        a = np.array([0.01, -0.02, 1.0]) + rng.normal(0, 0.001, 3)
        accel_true.append(a * 9.81)
        items.append(("/livox/imu", "sensor_msgs/msg/Imu", stamp + 1_000_000,
                      imu_msg(store, stamp, (0.0, 0.0, 0.1), a, ros1=True, seq=k)))
    xyz, offsets, intensity = random_scan(rng, 200)
    scan_msg = pointcloud2(store, STAMP0, {"x": xyz[:, 0].astype("f4"), "y": xyz[:, 1].astype("f4"),
                                           "z": xyz[:, 2].astype("f4"), "intensity": intensity,
                                           "t": np.rint(offsets * 1e9).astype("u4")}, ros1=True)
    items.append(("/points", PC2, STAMP0 + 110_000_000, scan_msg))
    rgb = rng.integers(0, 256, (6, 10, 3), dtype=np.uint8)
    items.append(("/cam/image_raw", "sensor_msgs/msg/Image", STAMP0 + 40_000_000,
                  image_msg(store, STAMP0 + 10_000_000, rgb[:, :, ::-1].copy(), "bgr8", step=32, ros1=True)))
    grey16 = rng.integers(0, 65536, (6, 10), dtype=np.uint16)
    items.append(("/cam/image_raw", "sensor_msgs/msg/Image", STAMP0 + 90_000_000,
                  image_msg(store, STAMP0 + 60_000_000, grey16, "mono16", ros1=True)))
    bag = write_ros1(tmp_path / "rec.bag", store, items)
    rig = RigCalibration(camera=CameraCalibration(intrinsics=(10.0, 10.0, 5.0, 3.0), time_offset=0.001))
    with pytest.warns(UserWarning, match="reports acceleration in g"):
        seq = open_sequence(bag, calibration=rig)
    assert seq.has_imu and seq.has_camera and seq.topics["camera"] == "/cam/image_raw"
    out = list(seq)
    imus = [m for m in out if isinstance(m, ImuSample)]
    cams = [m for m in out if isinstance(m, CameraImage)]
    assert np.abs(np.array([m.accel for m in imus]) - np.array(accel_true)).max() < 1e-9
    np.testing.assert_array_equal(cams[0].image, rgb)
    np.testing.assert_array_equal(cams[1].image, (grey16 >> 8).astype(np.uint8))
    assert abs(cams[0].stamp - (STAMP0 * 1e-9 + 0.011)) < 1e-6
    times = [m.time for m in out]
    assert times == sorted(times)
