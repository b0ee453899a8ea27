import numpy as np

from rocksight.io.sequences.base import CameraCalibration
from rocksight.mapping.camera_model import PinholeRadTan
from rocksight.mapping.colouring import ColourView, MapColourer, colour_map

CAM = PinholeRadTan.from_calibration(CameraCalibration(width=256, height=192, intrinsics=(180.0, 180.0, 127.5, 95.5),
                                                        distortion=(-0.05, 0.01, 0.0002, -0.0001)))
GAMMA = 2.2
PLATE = (np.array([0.0, 0.0]), np.array([0.8, 0.8]), 0.4)     # a square plate at z = 0.4 over the ground


def ground_colour(x, y):
    return np.stack([0.30 + 0.10 * np.sin(5 * x), 0.25 + 0.10 * np.cos(4 * y), 0.20 + 0.05 * np.sin(3 * x + 2 * y)],
                    axis=-1)


PLATE_COLOUR = np.array([0.6, 0.08, 0.08])


def render(T_world_cam, exposure, rng):
    v, u = np.mgrid[0:CAM.height, 0:CAM.width].astype(np.float64)
    d = CAM.unproject(np.column_stack([u.ravel(), v.ravel()])) @ T_world_cam[:3, :3].T
    o = T_world_cam[:3, 3]
    s_ground = -o[2] / d[:, 2]
    s_plate = (PLATE[2] - o[2]) / d[:, 2]
    X = o + d * s_plate[:, None]
    on_plate = (s_plate > 0) & (X[:, :2] >= PLATE[0]).all(axis=1) & (X[:, :2] <= PLATE[1]).all(axis=1)
    G = o + d * s_ground[:, None]
    L = np.where(on_plate[:, None], PLATE_COLOUR, ground_colour(G[:, 0], G[:, 1])) * exposure
    signal = np.clip(L, 0, 1) ** (1 / GAMMA) * 255 + 0.5 * rng.standard_normal(L.shape)
    return np.clip(np.rint(signal), 0, 255).astype(np.uint8).reshape(CAM.height, CAM.width, 3)


def look_at(eye, target):
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = eye
    return T


def _views(rng, n=8):
    views = []
    for k in range(n):
        a = 2 * np.pi * k / n
        T = look_at(np.array([1.1 * np.cos(a) + 0.4, 1.1 * np.sin(a) + 0.4, 1.6]), [0.4, 0.4, 0.0])
        exposure = 0.5 + k % 4 * 0.3                       # 0.5 .. 1.4: the auto-exposure's swings
        views.append((T, exposure, render(T, exposure, rng)))
    return views


def _map():
    g = np.mgrid[-0.6:1.0:0.02, -0.6:1.0:0.02].reshape(2, -1).T
    ground = np.column_stack([g, np.zeros(len(g))])
    p = np.mgrid[0.01:0.8:0.02, 0.01:0.8:0.02].reshape(2, -1).T
    plate = np.column_stack([p, np.full(len(p), PLATE[2])])
    points = np.concatenate([ground, plate])
    normals = np.tile([0.0, 0.0, 1.0], (len(points), 1))
    truth = np.concatenate([ground_colour(ground[:, 0], ground[:, 1]), np.tile(PLATE_COLOUR, (len(plate), 1))])
    return points, normals, truth, len(ground)


def test_colours_are_exposure_compensated_occlusion_checked_medians():
    rng = np.random.default_rng(0)
    views = _views(rng)
    points, normals, truth, n_ground = _map()
    # the plate's own points occlude; the ground under and behind it must not take its red
    compensated = colour_map(points, normals, (ColourView(img, T, 1.0 / e) for T, e, img in views), CAM, gamma=GAMMA)
    naive = colour_map(points, normals, (ColourView(img, T, 1.0) for T, e, img in views), CAM, gamma=GAMMA)
    seen = compensated.n_views >= 3
    assert seen.mean() > 0.7
    rel = np.abs(compensated.linear[seen] - truth[seen]) / truth[seen]
    rel_naive = np.abs(naive.linear[seen] - truth[seen]) / truth[seen]
    # measured: median 0.2 %, 99th percentile 1 %; ignoring the exposure: median 10 %
    assert np.median(rel) < 0.02 and np.percentile(rel, 99) < 0.15, (np.median(rel), np.percentile(rel, 99))
    assert np.median(rel_naive) > 5 * np.median(rel)
    # under the plate: ground points hidden in most views; none is coloured red
    under = np.flatnonzero((np.arange(len(points)) < n_ground) & (np.abs(points[:, :2] - 0.4) < 0.3).all(axis=1) & seen)
    red = compensated.linear[:, 0] > 2.5 * compensated.linear[:, 1]
    assert len(under) > 50 and not red[under].any()
    # without the depth test (tolerance beyond the scene) the plate leaks onto them
    leaky = colour_map(points, normals, (ColourView(img, T, 1.0 / e) for T, e, img in views), CAM, gamma=GAMMA,
                       depth_tolerance=(100.0, 0.0))
    leak_red = leaky.linear[:, 0] > 2.5 * leaky.linear[:, 1]
    assert leak_red[np.flatnonzero((np.arange(len(points)) < n_ground) & (np.abs(points[:, :2] - 0.4) < 0.3).all(axis=1))].sum() > 20


def test_incremental_colourer_keeps_the_best_views():
    rng = np.random.default_rng(1)
    views = _views(rng, n=8)
    points, normals, truth, _ = _map()
    colourer = MapColourer(CAM, len(points), gamma=GAMMA, max_views=3)
    for T, e, img in views:
        colourer.add_view(ColourView(img, T, 1.0 / e), points, normals)
    out = colourer.result()
    assert out.n_views.max() == 3
    seen = out.n_views >= 2
    rel = np.abs(out.linear[seen] - truth[seen]) / truth[seen]
    assert np.median(rel) < 0.02
    assert out.rgb.dtype == np.uint8 and out.rgb.shape == (len(points), 3)


def test_keyframe_colourer_keeps_spread_views_and_colours_like_colour_map():
    from rocksight.mapping.colouring import KeyframeColourer

    rng = np.random.default_rng(2)
    views = _views(rng, n=8)
    points, normals, _, _ = _map()
    colourer = KeyframeColourer(CAM, np.eye(4), min_motion=(0.3, 10.0), max_images=4, gamma=GAMMA)
    for T, e, img in views:
        assert colourer.add_frame(img, T_world_cam=T, inv_exposure=1.0 / e)
        assert not colourer.add_frame(img, T_world_cam=T, inv_exposure=1.0 / e)    # it has not moved
    assert len(colourer.views) <= 4
    rgb = colourer.colours(points, normals)
    direct = colour_map(points, normals, colourer.views, CAM, gamma=GAMMA).rgb
    assert rgb.dtype == np.uint8 and np.array_equal(rgb, direct)
    assert KeyframeColourer(CAM, np.eye(4)).colours(points) is None


def _voxel_colourer(window=3, **options):
    from rocksight.mapping.colouring import VoxelColourer

    return VoxelColourer(CAM, np.eye(4), voxel=0.015, window=window, min_motion=(0.05, 2.0), gamma=GAMMA, **options)


def test_voxel_colourer_colours_the_window_as_keyframes_come():
    rng = np.random.default_rng(3)
    views = _views(rng)
    points, normals, truth, n_ground = _map()
    colourer, naive = _voxel_colourer(), _voxel_colourer()
    for T, e, img in views:                  # each "scan" sees the whole map; the image comes with it
        assert colourer.add_frame(img, T_world_cam=T, inv_exposure=1.0 / e)
        naive.add_frame(img, T_world_cam=T, inv_exposure=1.0)
        colourer.add_points(points, normals)
        naive.add_points(points, normals)
    assert colourer.keyframes == len(views)
    out, out_naive = colourer.result(points), naive.result(points)
    seen = out.n_views >= 3
    assert seen.mean() > 0.7 and out.n_views.max() == 8
    rel = np.abs(out.linear[seen] - truth[seen]) / truth[seen]
    rel_naive = np.abs(out_naive.linear[seen] - truth[seen]) / truth[seen]
    # measured: median 0.2 %, 99th percentile 1.6 %; ignoring the exposure: median 10 %
    assert np.median(rel) < 0.02 and np.percentile(rel, 99) < 0.15, (np.median(rel), np.percentile(rel, 99))
    assert np.median(rel_naive) > 5 * np.median(rel)
    # occlusion: the depth buffer of the window's own voxels hides the ground under the plate
    under = np.flatnonzero((np.arange(len(points)) < n_ground) & (np.abs(points[:, :2] - 0.4) < 0.3).all(axis=1) & seen)
    red = out.linear[:, 0] > 2.5 * out.linear[:, 1]
    assert len(under) > 50 and not red[under].any()
    assert np.array_equal(colourer.colours(points, normals), out.rgb)
    assert _voxel_colourer().colours(points) is None                          # no keyframe: no colour


def test_voxel_colourer_settles_voxels_that_leave_the_window_and_keeps_the_better_visit():
    rng = np.random.default_rng(4)
    views = _views(rng, n=8)
    points, normals, truth, n_ground = _map()
    ground = np.arange(len(points)) < n_ground
    colourer = _voxel_colourer(window=2)
    # first visit: the plate only; then the ground only for 3 scans (the plate leaves the window and is
    # settled); then the plate again, seen from views that are as good: the colour stays right
    for k, (T, e, img) in enumerate(views[:4]):
        colourer.add_frame(img, T_world_cam=T, inv_exposure=1.0 / e)
        colourer.add_points(points[~ground] if k == 0 else points[ground], normals[~ground] if k == 0 else normals[ground])
    settled = len(colourer) - colourer.n_live
    assert settled >= (~ground).sum() * 0.7                                     # the plate is settled
    for T, e, img in views[4:]:
        colourer.add_frame(img, T_world_cam=T, inv_exposure=1.0 / e)
        colourer.add_points(points[~ground], normals[~ground])
    out = colourer.result(points)
    plate = ~ground & (out.n_views > 0)
    assert plate.sum() > 0.7 * (~ground).sum()
    rel = np.abs(out.linear[plate] - truth[plate]) / truth[plate]
    assert np.median(rel) < 0.02
    assert colourer.n_live == 0                                       # result() settled all
    # bounded: settled voxels beyond the radius from the camera are dropped
    colourer.radius = 1.0
    colourer._drop_far(np.array([50.0, 0.0, 0.0]))
    assert len(colourer) == 0 and np.isnan(colourer.result(points).linear).all()


def test_voxel_colourer_takes_the_output_maps_voxels_as_its_points():
    from rocksight.mapping.pipeline import OutputMap

    rng = np.random.default_rng(5)
    views = _views(rng, n=4)
    points, normals, _, _ = _map()
    points = points + rng.normal(0.0, 0.002, points.shape)              # several returns per voxel, some split
    by_points, by_voxels = _voxel_colourer(), _voxel_colourer()
    output = OutputMap(voxel=0.015)
    for T, e, img in views:
        by_points.add_frame(img, T_world_cam=T, inv_exposure=1.0 / e)
        by_voxels.add_frame(img, T_world_cam=T, inv_exposure=1.0 / e)
        by_points.add_points(points, normals)
        v = output.insert(points, T[:3, 3], normals)
        by_voxels.add_voxels(v["key"], v["count"], v["sum"], v["normal"])
    xyz = output.points()[0]
    a, b = by_points.result(xyz), by_voxels.result(xyz)
    assert (a.n_views > 0).mean() > 0.7
    assert np.array_equal(a.n_views, b.n_views) and np.allclose(a.linear, b.linear, equal_nan=True, atol=1e-6)
