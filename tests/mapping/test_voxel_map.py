import numpy as np
from scipy.spatial.transform import Rotation

from rocksight.mapping.voxel_map import VoxelMap, point_covariances, voxel_keys


def noisy_returns(rng, truth, sensor, range_noise=0.02, bearing_noise=0.002):
    """Measured points: each true point moved by a draw of its own range/bearing covariance."""
    cov = point_covariances(truth - sensor, range_noise, bearing_noise)
    noise = np.einsum("nij,nj->ni", np.linalg.cholesky(cov + 1e-15 * np.eye(3)), rng.normal(size=truth.shape))
    return truth + noise, cov


def test_planes_recovered_with_consistent_covariance():
    rng = np.random.default_rng(0)
    normal = Rotation.from_euler("xy", [0.3, -0.2]).apply([0.0, 0.0, 1.0])
    e1 = np.cross(normal, [1.0, 0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    origin = np.array([0.3, -0.2, -1.5])
    sensor = np.zeros(3)
    uv = rng.uniform(-4, 4, size=(40000, 2))
    truth = origin + uv[:, :1] * e1 + uv[:, 1:] * e2
    xyz, cov = noisy_returns(rng, truth, sensor)
    vmap = VoxelMap(root_size=1.0, max_levels=3, min_points=5, max_points=50, max_thickness=0.05)
    for chunk in np.array_split(np.arange(len(xyz)), 8):   # incremental, as scans arrive
        vmap.insert(xyz[chunk], cov[chunk])
    n, q, S, size = vmap.planes()
    assert len(n) > 50
    sign = np.sign(n @ normal)
    n = n * sign[:, None]
    angle = np.arccos(np.clip(n @ normal, -1, 1))
    assert np.degrees(np.median(angle)) < 1.0
    # a voxel the plane only clips holds a narrow sliver of few points: a poor normal, but one
    # its covariance knows about (every error within 4 of its own sigmas)
    sigma = np.sqrt(np.trace(S[:, :3, :3], axis1=1, axis2=2))
    assert np.all(angle < 4 * sigma)
    # consistency: the errors are as large as the covariances say (normalised squared errors ~ 1)
    offset = (q - origin) @ normal                            # centre's distance to the true plane
    var_offset = np.einsum("i,kij,j->k", normal, S[:, 3:, 3:], normal)
    nees_offset = np.mean(offset**2 / var_offset)
    dn = n - normal
    nees_normal = np.mean(np.einsum("ki,ki->k", dn, dn) / np.trace(S[:, :3, :3], axis1=1, axis2=2))
    assert 0.7 < nees_offset < 1.4, nees_offset
    assert 0.7 < nees_normal < 1.4, nees_normal


def corner_points(rng, n=60000, extent=3.0):
    """Floor z=0 and walls x=0, y=0 of a room corner, true points with their face's normal."""
    face = rng.integers(0, 3, n)
    uv = rng.uniform(0.0, extent, size=(n, 2))
    pts = np.zeros((n, 3))
    for k, (a, b) in enumerate([(1, 2), (0, 2), (0, 1)]):   # face k has x_k = 0
        m = face == k
        pts[m, a], pts[m, b] = uv[m, 0], uv[m, 1]
    return pts + 1e-3, np.eye(3)[face]


def test_corner_splits_into_planes():
    rng = np.random.default_rng(1)
    truth, face_normal = corner_points(rng)
    xyz, cov = noisy_returns(rng, truth, np.array([2.0, 2.0, 1.5]), range_noise=0.01, bearing_noise=0.001)
    vmap = VoxelMap(root_size=1.0, max_levels=3, max_points=80, max_thickness=0.03)
    vmap.insert(xyz, cov)
    n, q, S, size = vmap.planes()
    # the planes are the three faces, and the edges forced splits; a few of the smallest voxels
    # straddling an edge (few points, bent by less than max_thickness) pass as planes, as in VoxelMap
    best = np.degrees(np.arccos(np.clip(np.abs(n @ np.eye(3)).max(axis=1), -1, 1)))
    assert np.mean(best < 5.0) > 0.95
    assert np.all(best[size == 1.0] < 2.0)
    assert np.any(size < 1.0)
    # points match the plane of their own face; those in the smallest voxels along the three edges
    # (0.25 m either side of 3 m edges: 4.5 of 27 m^2) have none
    m = vmap.match(truth)
    agree = np.abs(np.einsum("ki,ki->k", m.normal, face_normal[m.index])) > np.cos(np.radians(5))
    assert len(m.index) > 0.8 * len(truth)
    assert agree.mean() > 0.995


def test_memory_bounded_under_a_moving_window():
    rng = np.random.default_rng(2)
    vmap = VoxelMap(root_size=1.0)
    sizes, nbytes = [], []
    for step in range(60):                          # 60 scans along a 120 m corridor
        x0 = 2.0 * step
        u = rng.uniform(-10, 10, 6000)
        side = rng.integers(0, 3, 6000)
        pts = np.stack([x0 + u, rng.uniform(-2, 2, 6000), rng.uniform(0, 3, 6000)], axis=1)
        pts[side == 0, 2] = 0.0                     # floor
        pts[side == 1, 1] = -2.0                    # two walls
        pts[side == 2, 1] = 2.0
        sensor = np.array([x0, 0, 1.0])
        xyz, cov = noisy_returns(rng, pts, sensor)
        vmap.insert(xyz, cov)
        vmap.remove_far(sensor, 15.0)
        sizes.append(len(vmap))
        nbytes.append(vmap.nbytes)
        # nothing is kept beyond the window
        n, q, *_ = vmap.planes()
        assert np.all(np.linalg.norm(q - sensor, axis=1) < 15.0 + 1.0)
    assert max(sizes[30:]) < 1.3 * max(sizes[10:20])
    assert max(nbytes[30:]) <= 2 * max(nbytes[10:20])
    assert vmap.n_planes > 100


def test_a_voxel_cap_drops_the_least_recently_seen_octrees_and_keeps_the_current_ones():
    rng = np.random.default_rng(5)
    vmap, uncapped = VoxelMap(root_size=1.0, max_voxels=150), VoxelMap(root_size=1.0)
    sizes = []
    for step in range(40):                          # a corridor walked out and back: every scan sees new ground
        x0 = 2.0 * (step if step < 20 else 39 - step)
        pts = np.stack([x0 + rng.uniform(-6, 6, 6000), rng.uniform(-2, 2, 6000), np.zeros(6000)], axis=1)
        sensor = np.array([x0, 0, 1.0])
        xyz, cov = noisy_returns(rng, pts, sensor)
        vmap.insert(xyz, cov)
        uncapped.insert(xyz, cov)
        sizes.append(len(vmap))
        # the root voxels the scan just reached are all still there
        assert np.all(vmap._lookup(voxel_keys(xyz, 1.0)) >= 0)
        # a dropped root takes its whole octree: every voxel's root is in the map
        assert np.all(np.isin(vmap._root_keys(), vmap.nodes.key[vmap.nodes.level == 0]))
    assert max(sizes) <= 150 and min(sizes[20:]) >= 0.9 * 150 - 10     # bounded, and the cap is used
    assert len(uncapped) > 3 * 150                  # (without it the map grows with the corridor)
    # what was dropped is what no scan saw for longest: the far end of the corridor (out to x = 44 m)
    centres = vmap.planes()[1]
    assert centres[:, 0].max() < 25.0 and centres[:, 0].min() < -5.0
