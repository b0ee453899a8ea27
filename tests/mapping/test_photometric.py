import numpy as np

from rocksight.io.sequences.base import CameraCalibration
from rocksight.mapping import so3
from rocksight.mapping.camera_model import PinholeRadTan
from rocksight.mapping.photometric import (
    ImagePyramid,
    PhotometricUpdate,
    linearise_image,
)
from rocksight.mapping.state import DIM, EXPO, NavState
from rocksight.mapping.visual_map import VisualMap

CAM = PinholeRadTan.from_calibration(CameraCalibration(width=320, height=240, intrinsics=(230.0, 230.0, 159.5, 119.5),
                                                        distortion=(-0.05, 0.01, 0.0002, -0.0001)))
T_IMU_CAM = np.eye(4)
T_IMU_CAM[:3, :3] = so3.exp(np.array([0.1, -0.05, 0.2]))
T_IMU_CAM[:3, 3] = [0.1, -0.03, 0.05]
GAMMA = 2.2


def texture(x, y):
    """Smooth albedo-like radiance on the plane z = 0 (wavelengths 15-60 cm: 20-90 px at level 0)."""
    return (0.45 + 0.12 * np.sin(17 * x + 2.0) * np.cos(13 * y) + 0.08 * np.sin(31 * x - 23 * y)
            + 0.06 * np.cos(41 * x + 9 * y + 1.0) + 0.05 * np.sin(9 * y - 5 * x))


def render_linear(T_world_cam, exposure):
    """(H, W) linear intensity of the textured plane z = 0 at ``exposure`` (1 = the reference frame's)."""
    v, u = np.mgrid[0:CAM.height, 0:CAM.width].astype(np.float64)
    rays = CAM.unproject(np.column_stack([u.ravel(), v.ravel()])) @ T_world_cam[:3, :3].T
    o = T_world_cam[:3, 3]
    s = -o[2] / rays[:, 2]
    X = o + rays * s[:, None]
    return (texture(X[:, 0], X[:, 1]) * exposure).reshape(CAM.height, CAM.width)


def render(T_world_cam, exposure, rng, noise=0.5):
    """uint8 RGB image of the plane: tone curve, sensor noise, quantisation."""
    L = render_linear(T_world_cam, exposure).ravel()
    signal = np.clip(L, 0, 1) ** (1 / GAMMA) * 255 + noise * rng.standard_normal(len(L))
    grey = np.clip(np.rint(signal), 0, 255).astype(np.uint8).reshape(CAM.height, CAM.width)
    return np.repeat(grey[:, :, None], 3, axis=2)


def camera_pose(p, rpy):
    """A camera at p looking down (optical z towards -z world), turned by small angles rpy."""
    T = np.eye(4)
    T[:3, :3] = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]]) @ so3.exp(np.asarray(rpy))
    T[:3, 3] = p
    return T


def body_state(T_world_cam, tau):
    T_wb = T_world_cam @ np.linalg.inv(T_IMU_CAM)
    return NavState(R=T_wb[:3, :3], p=T_wb[:3, 3], inv_exposure=tau)


def _scene(rng):
    T_ref = camera_pose([0.0, 0.0, 1.5], [0.15, -0.1, 0.0])
    pyr_ref = ImagePyramid(linearise_image(render(T_ref, 1.0, rng), GAMMA), CAM)
    vmap = VisualMap(grid=16, min_gradient=0.002)
    g = np.mgrid[-0.8:0.8:0.01, -0.8:0.8:0.01].reshape(2, -1).T
    pts = np.column_stack([g, np.zeros(len(g))])
    normals = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    vmap.add(pyr_ref, T_ref, 1.0, pts, normals)
    return T_ref, vmap


def test_photometric_jacobian_matches_finite_differences():
    rng = np.random.default_rng(0)
    _, vmap = _scene(rng)
    assert len(vmap) > 100
    T_cur = camera_pose([0.05, -0.03, 1.45], [0.17, -0.08, 0.03])
    # unquantised: the slope of an 8-bit image between two pixels is mostly quantisation noise
    pyr = ImagePyramid(render_linear(T_cur, 0.8), CAM)
    state = body_state(T_cur, 1.25)
    model = vmap.residuals(pyr, T_IMU_CAM, vmap.visible(CAM, T_cur))
    A = model.warps(state)
    for level in (0,):
        r, H = model.evaluate(state, level, A)
        ok = np.isfinite(r) & np.isfinite(H).all(axis=2)
        num = np.zeros_like(H)
        for k, i in enumerate([0, 1, 2, 3, 4, 5, EXPO]):
            h = 1e-6
            dx = np.zeros(DIM)
            dx[i] = h
            rp, _ = model.evaluate(state.boxplus(dx), level, A, jacobian=False)
            rm, _ = model.evaluate(state.boxplus(-dx), level, A, jacobian=False)
            num[..., k] = (rp - rm) / (2 * h)
        ok &= np.isfinite(num).all(axis=2)
        assert ok.sum() > 5000
        # the analytic Jacobian takes central-difference image gradients, the finite difference the
        # bilinear interpolant's slope between pixels: they agree to a few percent (measured 3-5 %;
        # a wrong sign, frame or lever arm is off by 100 %), the exposure column exactly
        for k in range(7):
            err = np.linalg.norm(H[ok][:, k] - num[ok][:, k]) / np.linalg.norm(num[ok][:, k])
            assert err < (0.06 if k < 6 else 1e-6), (level, k, err)


def test_photometric_update_recovers_pose_and_exposure_ratio():
    rng = np.random.default_rng(1)
    _, vmap = _scene(rng)
    T_true = camera_pose([0.08, 0.05, 1.40], [0.12, -0.14, 0.05])
    tau_true = 1 / 0.7                                               # the exposure fell to 70 %
    pyr = ImagePyramid(linearise_image(render(T_true, 0.7, rng), GAMMA), CAM)
    truth = body_state(T_true, tau_true)
    # the prior: 2 cm and ~0.6 deg off, exposure unknown (tau 1)
    dx = np.zeros(DIM)
    dx[0:3] = np.radians([0.4, -0.3, 0.3])
    dx[3:6] = [0.015, -0.012, 0.008]
    prior = truth.boxplus(dx)
    prior = NavState(R=prior.R, p=prior.p, inv_exposure=1.0)
    P = np.eye(DIM) * 1e-4
    P[0:3, 0:3] = np.eye(3) * np.radians(1.0) ** 2
    P[3:6, 3:6] = np.eye(3) * 0.03**2
    P[EXPO, EXPO] = 0.3**2
    model = vmap.residuals(pyr, T_IMU_CAM, vmap.visible(CAM, T_true))
    res = PhotometricUpdate(pixel_sigma=0.01).update(prior, P, model)
    err = res.state.boxminus(truth)
    before = np.linalg.norm(dx[3:6])
    assert np.linalg.norm(err[3:6]) < 0.002 < before, err
    assert np.degrees(np.linalg.norm(err[0:3])) < 0.05, err
    assert abs(res.state.inv_exposure / tau_true - 1) < 0.01, res.state.inv_exposure
    assert len(res.inliers) > 0.9 * len(model.points)
    # the patches' mean ratios at the true pose give the true exposure ratio too
    ratios = model.patch_ratios(truth, 0, model.warps(truth))
    assert abs(np.nanmedian(ratios) / tau_true - 1) < 0.005
    # the posterior is more certain than the prior in what the camera saw
    assert np.all(np.diag(res.P)[[0, 1, 2, 3, 4, 5, EXPO]] < np.diag(P)[[0, 1, 2, 3, 4, 5, EXPO]])


def test_normal_equations_without_the_jacobian_match_the_explicit_sum():
    rng = np.random.default_rng(5)
    _, vmap = _scene(rng)
    T_cur = camera_pose([0.04, -0.02, 1.46], [0.16, -0.09, 0.02])
    pyr = ImagePyramid(linearise_image(render(T_cur, 0.8, rng), GAMMA), CAM)
    state = body_state(T_cur, 1.2)
    model = vmap.residuals(pyr, T_IMU_CAM, vmap.visible(CAM, T_cur))
    A_warp = model.warps(state)
    update = PhotometricUpdate(pixel_sigma=0.004, huber=1.5)       # some pixels beyond the Huber corner
    for level in (0, 2):
        r, H = model.evaluate(state, level, A_warp)
        ok = np.isfinite(r) & np.isfinite(H).all(axis=2)
        ok[::3] = False                                             # a third of the points out
        rr, HH = r[ok], H[ok]
        a = np.abs(rr) / update.pixel_sigma
        w = np.where(a <= update.huber, 1.0, update.huber / a) / update.pixel_sigma**2
        assert (a > update.huber).mean() > 0.05
        r2, I, gu, gv, du_dx = model.parts(state, level, A_warp)
        A, b, nis = update._normal_equations(r2, I, gu, gv, du_dx, ok, state.inv_exposure)
        A_ref, b_ref = HH.T @ (w[:, None] * HH), HH.T @ (w * rr)
        assert np.allclose(A, A_ref, rtol=1e-9, atol=1e-9 * np.abs(A_ref).max())
        assert np.allclose(b, b_ref, rtol=1e-9, atol=1e-9 * np.abs(b_ref).max())
        assert np.isclose(nis, np.mean(rr**2) / update.pixel_sigma**2)
