"""Which map points a camera saw: the colourers' ``coloured`` (n_views), the pipeline's ``colour_seen``."""

import numpy as np

from .test_colouring import CAM, GAMMA, _map, _views


def test_voxel_colourer_reports_the_points_no_view_saw():
    from rocksight.mapping.colouring import KeyframeColourer, VoxelColourer

    rng = np.random.default_rng(3)
    points, normals, _, _ = _map()
    far = np.array([[30.0, 30.0, 0.0], [-20.0, 5.0, 0.0]])      # behind / outside every view
    points = np.concatenate([points, far])
    normals = np.concatenate([normals, [[0.0, 0.0, 1.0]] * 2])
    colourer = VoxelColourer(CAM, np.eye(4), voxel=0.015, window=3, min_motion=(0.05, 2.0), gamma=GAMMA)
    assert colourer.coloured(points) is None                                   # no keyframe: no colour
    for T, e, img in _views(rng):
        colourer.add_frame(img, T_world_cam=T, inv_exposure=1.0 / e)
        colourer.add_points(points, normals)
    out = colourer.coloured(points, normals)
    seen = out.n_views > 0
    assert not seen[-2:].any() and seen.mean() > 0.7
    np.testing.assert_array_equal(out.rgb[~seen], 128)                        # the placeholder
    assert np.isnan(out.linear[~seen]).all() and np.isfinite(out.linear[seen]).all()
    np.testing.assert_array_equal(colourer.colours(points, normals), out.rgb)
    assert KeyframeColourer(CAM, np.eye(4)).coloured(points) is None
