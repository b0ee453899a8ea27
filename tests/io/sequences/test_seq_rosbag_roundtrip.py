"""write_rosbag2 -> open_sequence gives back the messages, stamps, points, images and calibration."""

from __future__ import annotations

import numpy as np
import pytest

from rocksight.io.sequences import (
    CameraCalibration,
    CameraImage,
    ImuCalibration,
    ImuSample,
    LidarCalibration,
    LidarScan,
    RigCalibration,
    open_sequence,
    write_calibration,
)
from rocksight.io.sequences.rosbag import RosbagSequence, write_rosbag2

LIDAR_OFFSET, CAMERA_OFFSET = 0.0043, -0.0021


def _rig(topic_lidar: str = "") -> RigCalibration:
    T = np.eye(4)
    T[:3, 3] = (0.05, 0.0, 0.08)
    return RigCalibration(imu=ImuCalibration(topic=""), lidar=LidarCalibration(topic=topic_lidar, T_imu_lidar=T,
                                                                               time_offset=LIDAR_OFFSET),
                          camera=CameraCalibration(width=48, height=32, time_offset=CAMERA_OFFSET))


def _image(rng, k):
    """A smooth colour image (JPEG-friendly) with some texture."""
    y, x = np.mgrid[0:32, 0:48]
    base = np.stack([120 + 60 * np.sin(x / 7 + k), 100 + 50 * np.cos(y / 5), 80 + 0.5 * (x + y)], axis=-1)
    return np.clip(base + rng.normal(0, 2, base.shape), 0, 255).astype(np.uint8)


def _messages(rng, seconds=1.0):
    """IMU 200 Hz, LiDAR 10 Hz (scan time = end of sweep), camera 20 Hz, ordered by message.time."""
    out = []
    t0 = 2.0
    for k in range(int(seconds * 200)):
        out.append(ImuSample(t0 + k * 0.005, rng.normal(0, 0.1, 3), rng.normal(0, 0.2, 3) + (0, 0, 9.81)))
    for k in range(int(seconds * 10)):
        n = 500 + 10 * k
        xyz = rng.uniform(-10, 10, size=(n, 3))
        offsets = np.sort(rng.uniform(0, 0.099, n))
        out.append(LidarScan(t0 + 0.1 * k, xyz, offsets=offsets, intensity=rng.uniform(0, 1, n).astype(np.float32),
                             fields={"ring": rng.integers(0, 16, n).astype(np.uint16)}))
    for k in range(int(seconds * 20)):
        out.append(CameraImage(t0 + 0.05 * k + 0.0123, _image(rng, k)))  # no ties with IMU times
    out.sort(key=lambda m: m.time)
    return out


@pytest.mark.parametrize(("storage", "lidar_format", "image_format"),
                         [("sqlite3", "pointcloud2", "raw"), ("mcap", "livox", "png"), ("mcap", "pointcloud2", "jpeg")])
def test_round_trip(tmp_path, rng, storage, lidar_format, image_format):
    rig = _rig()
    messages = _messages(rng)
    counts = write_rosbag2(tmp_path / "bag", iter(messages), rig,
                           storage=storage, lidar_format=lidar_format, image_format=image_format)
    assert sum(counts.values()) == len(messages)
    write_calibration(tmp_path / "calibration.yaml", rig)
    seq = open_sequence(tmp_path / "bag")  # calibration found beside the bag
    assert isinstance(seq, RosbagSequence) and seq.has_imu and seq.has_camera
    assert seq.calibration.lidar.time_offset == LIDAR_OFFSET
    np.testing.assert_array_equal(seq.calibration.lidar.T_imu_lidar, rig.lidar.T_imu_lidar)
    back = list(seq)
    assert [type(m) for m in back] == [type(m) for m in messages]
    times = np.array([m.time for m in back])
    assert np.all(np.diff(times) >= 0)
    for a, b in zip(messages, back):
        assert abs(a.stamp - b.stamp) < 1e-9  # offsets applied once each way
        if isinstance(a, ImuSample):
            np.testing.assert_array_equal(a.gyro, b.gyro)
            np.testing.assert_array_equal(a.accel, b.accel)
        elif isinstance(a, LidarScan):
            assert np.abs(a.xyz - b.xyz).max() < 1e-5  # float32 on the wire
            assert np.abs(a.offsets - b.offsets).max() < 1e-9
            if lidar_format == "pointcloud2":
                np.testing.assert_array_equal(a.intensity, b.intensity)
                np.testing.assert_array_equal(a.fields["ring"], b.fields["ring"])
            else:  # reflectivity: 0..1 scaled to 0..255 and rounded
                assert np.abs(a.intensity * 255 - b.intensity).max() <= 0.5 + 1e-4
        else:
            if image_format == "jpeg":
                assert np.abs(a.image.astype(float) - b.image).mean() < 3.0
            else:
                np.testing.assert_array_equal(a.image, b.image)


def test_header_stamps_are_sensor_clock_and_log_order_differs(tmp_path, rng):
    from rosbags.highlevel import AnyReader

    rig = _rig()
    messages = _messages(rng, seconds=0.5)
    write_rosbag2(tmp_path / "bag", messages, rig)
    lidar_stamps, kinds = [], []
    with AnyReader([tmp_path / "bag"]) as reader:
        for conn, log_ns, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            kinds.append(conn.topic)
            if conn.msgtype.endswith("PointCloud2"):
                lidar_stamps.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
                assert log_ns * 1e-9 > lidar_stamps[-1] + LIDAR_OFFSET + 0.099  # arrives after its sweep
    truth = [m.stamp - LIDAR_OFFSET for m in messages if isinstance(m, LidarScan)]
    assert np.abs(np.array(lidar_stamps) - truth).max() < 1e-9
    sensor_order = [m.topic or type(m).__name__ for m in messages]
    topic_of = {"LidarScan": "/lidar/points", "ImuSample": "/imu/data", "CameraImage": "/camera/image"}
    assert kinds != [topic_of[k] for k in sensor_order]  # log order is not message-time order


def test_reorder_buffer_is_bounded(tmp_path, rng):
    """The buffer never holds more than ~ the reorder window of messages."""
    rig = _rig()
    messages = _messages(rng, seconds=3.0)
    write_rosbag2(tmp_path / "bag", messages, rig, storage="mcap")
    seq = RosbagSequence(tmp_path / "bag", calibration=rig, reorder_window=0.2)
    it = iter(seq)
    frame = it.gi_frame
    most = 0
    count = 0
    for _ in it:
        most = max(most, len(frame.f_locals["heap"]))
        count += 1
    assert count == len(messages)
    # 0.2 s window + latencies ~ 0.35 s of messages = ~70 IMU + 4 scans + 7 images.
    assert most < 120


def test_replacing_a_bag_and_refusing_other_folders(tmp_path, rng):
    rig = _rig()
    messages = _messages(rng, seconds=0.2)
    write_rosbag2(tmp_path / "bag", messages, rig)
    first_scan = next(k for k, m in enumerate(messages) if isinstance(m, LidarScan))
    write_rosbag2(tmp_path / "bag", messages[:first_scan + 1], rig)  # replaced atomically
    assert len(list(RosbagSequence(tmp_path / "bag", calibration=rig))) == first_scan + 1
    (tmp_path / "photos").mkdir()
    (tmp_path / "photos" / "a.jpg").write_bytes(b"x")
    from rocksight.errors import InputError

    with pytest.raises(InputError, match="not a ROS 2 bag folder"):
        write_rosbag2(tmp_path / "photos", messages, rig)
    assert (tmp_path / "photos" / "a.jpg").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag", "photos"]  # no staging folder left


def test_simulated_folder_carries_groundtruth(tmp_path, rng):
    from rocksight.io.sequences import Trajectory
    from rocksight.io.sequences.simulated import SimulatedFolderSequence
    from rocksight.io.trajectory import write_tum

    rig = _rig()
    messages = _messages(rng, seconds=0.3)
    folder = tmp_path / "sim"
    folder.mkdir()
    write_rosbag2(folder / "bag", messages, rig, storage="mcap")
    write_calibration(folder / "calibration.yaml", rig)
    stamps = np.arange(0.0, 3.0, 0.01)
    T = np.repeat(np.eye(4)[None], len(stamps), axis=0)
    T[:, 0, 3] = 0.5 * stamps
    write_tum(folder / "groundtruth.tum", Trajectory(stamps, T))
    seq = open_sequence(folder)
    assert isinstance(seq, SimulatedFolderSequence) and seq.name == "sim"
    assert np.abs(seq.groundtruth.positions[:, 0] - 0.5 * stamps).max() < 1e-9
    assert len(list(seq)) == len(messages)
