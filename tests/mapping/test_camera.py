import numpy as np

from rocksight.io.sequences.base import CameraCalibration
from rocksight.mapping.camera_model import PinholeRadTan
from rocksight.simulation.camera import CameraModel

CALIB = CameraCalibration(width=512, height=384, intrinsics=(360.0, 355.0, 255.5, 191.5),
                          distortion=(-0.06, 0.012, 0.0002, -0.00015))


def _points(rng, n=2000):
    cam = PinholeRadTan.from_calibration(CALIB)
    uv = rng.uniform([0, 0], [cam.width - 1, cam.height - 1], size=(n, 2))
    return cam.unproject(uv) * rng.uniform(0.5, 20.0, size=(n, 1)), uv


def test_projection_agrees_with_the_simulators_camera_and_unprojection_inverts_it():
    rng = np.random.default_rng(0)
    cam = PinholeRadTan.from_calibration(CALIB)
    P, uv = _points(rng)
    got, valid = cam.project(P)
    assert valid.all()
    assert np.abs(got - uv).max() < 1e-9                       # unproject then project: the same pixel
    ref, ref_valid = CameraModel(CALIB).project(P)             # an independent implementation
    assert ref_valid.all() and np.abs(got - ref).max() < 1e-9
    behind = cam.project(-P[:10])[1]
    assert not behind.any()


def test_projection_jacobian_matches_finite_differences():
    rng = np.random.default_rng(1)
    cam = PinholeRadTan.from_calibration(CALIB)
    P, _ = _points(rng, 500)
    _, J, valid = cam.project_jacobian(P)
    assert valid.all()
    h = 1e-6
    num = np.empty_like(J)
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        num[:, :, k] = (cam.project(P + d)[0] - cam.project(P - d)[0]) / (2 * h)
    rel = np.abs(J - num).max() / np.abs(num).max()
    assert rel < 1e-6, rel


def test_pyramid_level_keeps_pixel_centres():
    cam = PinholeRadTan.from_calibration(CALIB)
    half = cam.scaled(0.5)
    P = np.array([[0.3, -0.2, 2.0], [-1.0, 0.5, 4.0]])
    u1 = cam.project(P)[0]
    u2 = half.project(P)[0]
    assert np.allclose(u2, 0.5 * (u1 + 0.5) - 0.5)
