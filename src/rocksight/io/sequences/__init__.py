"""Sensor sequences: LiDAR scans, IMU samples and camera images with the rig
calibration, from ROS 1/2 bags, folders of scans or the simulator, behind one
protocol (:class:`Sequence`) and a name registry (:func:`open_sequence`)."""

from rocksight.io.sequences.base import (
    CameraCalibration,
    CameraImage,
    ImuCalibration,
    ImuSample,
    LidarCalibration,
    LidarScan,
    Message,
    RigCalibration,
    Sequence,
    SequenceSource,
    Trajectory,
    open_sequence,
    register_source,
    source_names,
)
from rocksight.io.sequences.calibration import load_calibration, write_calibration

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
    "load_calibration",
    "open_sequence",
    "register_source",
    "source_names",
    "write_calibration",
]
