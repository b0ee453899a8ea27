"""calibration.yaml: round trip, defaults, warnings and one-line errors naming the file."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rocksight.errors import InputError
from rocksight.io.sequences import (
    CameraCalibration,
    ImuCalibration,
    LidarCalibration,
    RigCalibration,
    load_calibration,
    write_calibration,
)
from rocksight.io.sequences.calibration import check_calibration, resolve_calibration


def _transform(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rng.normal(scale=0.2, size=3)).as_matrix()
    T[:3, 3] = rng.normal(scale=0.05, size=3)
    return T


def _rig() -> RigCalibration:
    return RigCalibration(
        imu=ImuCalibration(topic="/imu", acc_noise_density=1.5e-3, gyro_noise_density=1.7e-4, acc_random_walk=4e-4,
                           gyro_random_walk=3e-5, gravity=9.80665),
        lidar=LidarCalibration(topic="/points", T_imu_lidar=_transform(1), time_offset=0.0031, range_noise=0.015),
        camera=CameraCalibration(topic="/cam", T_imu_cam=_transform(2), width=320, height=256,
                                 intrinsics=(251.5, 250.25, 160.5, 127.75), distortion=(-0.11, 0.023, 1e-4, -2e-4),
                                 time_offset=-0.0047),
    )


def test_round_trip_is_exact(tmp_path):
    rig = _rig()
    write_calibration(tmp_path / "calibration.yaml", rig)
    back = load_calibration(tmp_path / "calibration.yaml")
    assert back.imu == rig.imu
    np.testing.assert_array_equal(back.lidar.T_imu_lidar, rig.lidar.T_imu_lidar)
    np.testing.assert_array_equal(back.camera.T_imu_cam, rig.camera.T_imu_cam)
    for name in ("topic", "time_offset", "range_noise"):
        assert getattr(back.lidar, name) == getattr(rig.lidar, name)
    for name in ("topic", "width", "height", "intrinsics", "distortion", "time_offset"):
        assert getattr(back.camera, name) == getattr(rig.camera, name)


def test_no_camera_and_defaults(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("lidar:\n  time_offset: 0.002\n")
    rig = load_calibration(path)
    assert rig.camera is None
    assert rig.imu == ImuCalibration()
    assert rig.lidar.time_offset == 0.002 and rig.lidar.range_noise == LidarCalibration().range_noise
    np.testing.assert_array_equal(rig.lidar.T_imu_lidar, np.eye(4))


def test_six_decimal_rotation_is_reorthonormalised(tmp_path):
    T = _transform(3)
    rows = "\n".join("  - [" + ", ".join(f"{v:.6f}" for v in row) + "]" for row in T)
    path = tmp_path / "c.yaml"
    path.write_text(f"lidar:\n  T_imu_lidar:\n{rows}\n")
    R = load_calibration(path).lidar.T_imu_lidar[:3, :3]
    assert np.abs(R.T @ R - np.eye(3)).max() < 1e-12
    assert np.abs(R - T[:3, :3]).max() < 2e-6


def test_unknown_keys_warn(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("imu:\n  gravity: 9.8\n  colour: red\nwheels: {}\n")
    with pytest.warns(UserWarning) as record:
        rig = load_calibration(path)
    text = " ".join(str(w.message) for w in record)
    assert "imu.colour" in text and "wheels" in text
    assert rig.imu.gravity == 9.8


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("lidar:\n  T_imu_lidar: [[1,0,0,0],[0,2,0,0],[0,0,1,0],[0,0,0,1]]\n", "lidar.T_imu_lidar is not a rigid"),
        ("lidar:\n  T_imu_lidar: [[-1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\n", "not a rigid"),  # reflection
        ("lidar:\n  T_imu_lidar: [[1,0,0],[0,1,0],[0,0,1]]\n", "4x4"),
        ("lidar:\n  T_imu_lidar: [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,1,1]]\n", "last row"),
        ("imu:\n  acc_noise_density: -1e-3\n", "imu.acc_noise_density must not be negative"),
        ("imu:\n  gravity: fast\n", "imu.gravity must be a number"),
        ("imu:\n  gravity: true\n", "imu.gravity must be a number"),
        ("camera:\n  intrinsics: [500, 500, 320]\n", "camera.intrinsics must be a list of 4 numbers"),
        ("camera:\n  width: 640\n", "camera.intrinsics missing"),
        ("camera:\n  intrinsics: [500, 500, 320, 256]\n  height: -3\n", "camera.height must be a positive"),
        ("lidar: [1, 2]\n", "section 'lidar' must be a mapping"),
        ("lidar:\n  time_offset: [1\n", "YAML syntax error at line"),
        ("", "empty"),
        ("- 1\n- 2\n", "must be a mapping"),
    ],
)
def test_bad_files_give_one_line_errors(tmp_path, text, needle):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        load_calibration(path)
    message = str(info.value)
    assert needle in message
    assert str(path) in message and "\n" not in message


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="calibration file not found"):
        load_calibration(tmp_path / "nope.yaml")


def test_resolve_and_check(tmp_path):
    with pytest.raises(InputError, match="no calibration: pass --calibration FILE"):
        resolve_calibration(None, [tmp_path], tmp_path / "bag")
    write_calibration(tmp_path / "calibration.yaml", _rig())
    rig, source = resolve_calibration(None, [tmp_path / "sub", tmp_path], tmp_path / "bag")
    assert source == tmp_path / "calibration.yaml" and rig.lidar.time_offset == 0.0031
    bad = RigCalibration(lidar=LidarCalibration(T_imu_lidar=np.diag([1.0, 1.0, 1.1, 1.0])))
    with pytest.raises(InputError, match="not a rigid transform"):
        check_calibration(bad)
