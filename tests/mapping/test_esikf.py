import numpy as np
from scipy.spatial.transform import Rotation

from rocksight.mapping import so3
from rocksight.mapping.esikf import IteratedUpdate
from rocksight.mapping.lidar_update import PointToPlane
from rocksight.mapping.state import DIM, POS, ROT, NavState
from rocksight.mapping.voxel_map import VoxelMap, point_covariances

RANGE_NOISE, BEARING_NOISE = 0.01, 0.001


def sample_planes(rng, n, planes):
    """Points on axis-aligned rectangles: (axis, value, (lo, hi) of the other two coordinates)."""
    which = rng.integers(0, len(planes), n)
    pts = np.empty((n, 3))
    for k, (axis, value, lo, hi) in enumerate(planes):
        m = which == k
        pts[m] = rng.uniform(lo, hi, size=(m.sum(), 3))
        pts[m, axis] = value
    return pts


def measure(rng, world, R, p):
    """The scan a sensor at pose (R, p) sees: body-frame points with range/bearing noise."""
    body = (world - p) @ R
    cov = point_covariances(body, RANGE_NOISE, BEARING_NOISE)
    noise = np.einsum("nij,nj->ni", np.linalg.cholesky(cov), rng.normal(size=body.shape))
    return body + noise, cov


def build(planes, R_true, p_true, seed, n_map=60000, n_scan=4000):
    rng = np.random.default_rng(seed)
    vmap = VoxelMap(root_size=1.0, max_levels=3, max_points=100, max_thickness=0.03)
    body, cov = measure(rng, sample_planes(rng, n_map, planes), R_true, p_true)
    vmap.insert(body @ R_true.T + p_true, np.einsum("ij,njk,lk->nil", R_true, cov, R_true))
    scan, scan_cov = measure(rng, sample_planes(rng, n_scan, planes), R_true, p_true)
    return vmap, scan, scan_cov


def prior_covariance(rot_sigma=0.05, pos_sigma=0.1):
    P = np.eye(DIM) * 1e-4
    P[ROT, ROT] = np.eye(3) * rot_sigma**2
    P[POS, POS] = np.eye(3) * pos_sigma**2
    return P


def errors(state, R_true, p_true):
    return (np.linalg.norm(state.p - p_true),
            np.degrees(np.linalg.norm(so3.log(R_true.T @ state.R))))


def test_three_planes_converge_to_the_true_pose():
    # (off the voxel boundaries: a plane on a boundary is cut into two half-noise slivers)
    room = [(2, 0.37, (0, 0, 0), (10, 10, 0)),     # floor
            (0, 0.41, (0, 0, 0), (0, 10, 3)),      # wall x = 0.41
            (1, 0.23, (0, 0, 0), (10, 0, 3))]      # wall y = 0.23
    R_true = Rotation.from_euler("xyz", [0.02, -0.03, 0.8]).as_matrix()
    p_true = np.array([4.0, 3.5, 1.2])
    vmap, scan, scan_cov = build(room, R_true, p_true, seed=0)
    d_rot = np.radians(2.0) * np.array([0.6, -0.48, 0.64])
    d_pos = 0.05 * np.array([0.36, 0.48, -0.8])
    prior = NavState(R=R_true @ so3.exp(d_rot), p=p_true + d_pos)
    result = IteratedUpdate(max_iterations=8).update(prior, prior_covariance(), PointToPlane(vmap, scan, scan_cov))
    e_pos, e_rot = errors(result.state, R_true, p_true)
    assert e_pos < 0.002 and e_rot < 0.05, (e_pos, e_rot, result.iterations)
    assert result.converged
    assert result.n_measurements > 0.8 * len(scan)
    assert len(result.degenerate) == 0
    # the posterior is much tighter than the prior and still covers the error
    sd = np.sqrt(np.diag(result.P))
    assert np.all(sd[POS] < 0.005) and np.all(sd[ROT] < np.radians(0.1))


def test_single_plane_leaves_in_plane_directions_at_their_prior():
    floor = [(2, 0.37, (-8, -8, 0), (8, 8, 0))]
    R_true = Rotation.from_euler("z", 0.3).as_matrix()
    p_true = np.array([0.0, 0.0, 1.4])
    vmap, scan, scan_cov = build(floor, R_true, p_true, seed=1)
    # errors in every direction: z, roll, pitch are observable, x, y and yaw are not
    d_rot = np.radians([0.8, -0.6, 2.0])
    d_pos = np.array([0.05, -0.04, 0.03])
    prior = NavState(R=so3.exp(d_rot) @ R_true, p=p_true + d_pos)   # world-frame rotation error
    P = prior_covariance()
    result = IteratedUpdate().update(prior, P, PointToPlane(vmap, scan, scan_cov))
    post = result.state
    # observable directions corrected
    assert abs(post.p[2] - p_true[2]) < 0.002
    tilt = so3.log(post.R @ R_true.T)
    assert np.degrees(np.abs(tilt[:2])).max() < 0.05
    # unobservable directions keep the prior's estimate (its 5 cm and 2 deg errors are not
    # "corrected" into anything: they move by the map normals' noise only) and its covariance
    assert np.abs(post.p[:2] - prior.p[:2]).max() < 0.002
    assert np.degrees(abs(tilt[2] - so3.log(prior.R @ R_true.T)[2])) < 0.02
    yaw_world = np.concatenate([prior.R.T @ [0, 0, 1.0], np.zeros(3)])   # yaw about world z, body coords
    for direction in (np.r_[0, 0, 0, 1.0, 0, 0], np.r_[0, 0, 0, 0, 1.0, 0], yaw_world):
        d = np.zeros(DIM)
        d[:6] = direction
        assert abs(d @ result.P @ d - d @ P @ d) < 1e-3 * (d @ P @ d)
    assert len(result.degenerate) == 3
    # without the degeneracy guard the weak directions follow the noise of the map's normals
    free = IteratedUpdate(min_information=0.0, min_information_ratio=0.0).update(
        prior, P, PointToPlane(vmap, scan, scan_cov))
    assert len(free.degenerate) == 0
    free_yaw = so3.log(free.state.R @ R_true.T)[2]
    assert np.degrees(abs(free_yaw - so3.log(prior.R @ R_true.T)[2])) > 0.1
    assert result.P[5, 5] < 1e-3 * P[5, 5]
