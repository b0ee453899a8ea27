"""Bad bags and calibrations: one line InputError naming the bag (and topic, index) and the problem."""

from __future__ import annotations

import numpy as np
import pytest
from _seqbags import image_msg, imu_msg, pointcloud2, random_scan, ros2_store, write_ros2

from rocksight.errors import InputError
from rocksight.io.sequences import CameraCalibration, LidarScan, RigCalibration, open_sequence
from rocksight.io.sequences.rosbag import write_rosbag2

PC2 = "sensor_msgs/msg/PointCloud2"
RIG = RigCalibration()


def _scan_msg(store, rng, stamp_ns, n=100):
    xyz, offsets, intensity = random_scan(rng, n)
    return pointcloud2(store, stamp_ns, {"x": xyz[:, 0].astype("f4"), "y": xyz[:, 1].astype("f4"),
                                         "z": xyz[:, 2].astype("f4"), "intensity": intensity,
                                         "t": np.rint(offsets * 1e9).astype("u4")})


def _error(path, **kwargs) -> str:
    with pytest.raises(InputError) as info:
        seq = open_sequence(path, **kwargs)
        list(seq)
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(path))
    return message


def test_no_lidar_topic(tmp_path):
    store = ros2_store()
    bag = write_ros2(tmp_path / "bag", store, [("/imu", "sensor_msgs/msg/Imu", 10, imu_msg(store, 5, (0, 0, 0), (0, 0, 9.8)))])
    assert "no LiDAR topic" in _error(bag, calibration=RIG) and "/imu (sensor_msgs/msg/Imu)" in _error(bag, calibration=RIG)


def test_two_lidar_topics_and_choosing_one(tmp_path, rng):
    store = ros2_store()
    items = [("/front", PC2, 10, _scan_msg(store, rng, 5)), ("/rear", PC2, 11, _scan_msg(store, rng, 6))]
    bag = write_ros2(tmp_path / "bag", store, items)
    message = _error(bag, calibration=RIG)
    assert "several lidar topics (/front, /rear)" in message and "topic" in message
    scans = list(open_sequence(bag, calibration=RIG, lidar_topic="/rear"))
    assert len(scans) == 1 and scans[0].topic == "/rear"
    assert "topic /side is not in the bag" in _error(bag, calibration=RIG, lidar_topic="/side")


def test_backwards_stamps(tmp_path, rng):
    store = ros2_store()
    stamps = [1_000_000_000, 1_100_000_000, 1_050_000_000, 1_300_000_000]
    items = [("/points", PC2, s + 150_000_000 + k, _scan_msg(store, rng, s)) for k, s in enumerate(stamps)]
    items[2] = ("/points", PC2, 1_250_000_001, items[2][3])  # logged in order, stamped backwards
    bag = write_ros2(tmp_path / "bag", store, items)
    message = _error(bag, calibration=RIG)
    assert "topic /points: stamp goes backwards at message 2" in message


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_truncated_bag(tmp_path, rng, storage):
    scans = [LidarScan(1.0 + 0.1 * k, rng.normal(size=(2000, 3)), offsets=np.linspace(0, 0.09, 2000)) for k in range(8)]
    write_rosbag2(tmp_path / "bag", scans, RIG, storage=storage)
    (data,) = [p for p in (tmp_path / "bag").iterdir() if p.suffix in (".db3", ".mcap")]
    raw = data.read_bytes()
    data.write_bytes(raw[: len(raw) // 2])
    message = _error(tmp_path / "bag", calibration=RIG)
    assert "truncated or corrupt" in message


def test_calibration_problems(tmp_path, rng):
    scans = [LidarScan(1.0, rng.normal(size=(50, 3)))]
    write_rosbag2(tmp_path / "bag", scans, RIG)
    assert "no calibration: pass --calibration FILE" in _error(tmp_path / "bag")
    bad = tmp_path / "bad.yaml"
    bad.write_text("lidar:\n  T_imu_lidar: [[1,0.3,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\n")
    with pytest.raises(InputError, match=r"bad.yaml: lidar.T_imu_lidar is not a rigid transform"):
        open_sequence(tmp_path / "bag", calibration=bad)


def test_unsupported_image_encoding(tmp_path, rng):
    store = ros2_store()
    items = [("/points", PC2, 200, _scan_msg(store, rng, 100)),
             ("/cam", "sensor_msgs/msg/Image", 50,
              image_msg(store, 40, rng.integers(0, 255, (4, 4), dtype=np.uint8), "bayer_rggb8"))]
    bag = write_ros2(tmp_path / "bag", store, items)
    assert len(list(open_sequence(bag, calibration=RIG))) == 1  # no camera calibrated: images not read
    rig = RigCalibration(camera=CameraCalibration())
    message = _error(bag, calibration=rig)
    assert "topic /cam message 0: unsupported image encoding 'bayer_rggb8'" in message


def test_cloud_without_xyz_and_short_data(tmp_path, rng):
    store = ros2_store()
    msg = pointcloud2(store, 5, {"range": np.arange(10, dtype="f4"), "t": np.arange(10, dtype="u4")})
    bag = write_ros2(tmp_path / "bag", store, [("/points", PC2, 10, msg)])
    assert "message 0: PointCloud2 has no x, y, z fields" in _error(bag, calibration=RIG)
    msg = _scan_msg(store, rng, 5)
    msg.data = msg.data[:-7]
    (tmp_path / "b").mkdir()
    bag = write_ros2(tmp_path / "b" / "bag", store, [("/points", PC2, 10, msg)])
    assert "data has" in _error(bag, calibration=RIG)


def test_not_a_sequence(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(InputError, match="not a recognised sequence"):
        open_sequence(tmp_path)
    with pytest.raises(InputError, match="no such file"):
        open_sequence(tmp_path / "missing.bag")
